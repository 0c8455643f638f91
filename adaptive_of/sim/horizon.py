"""The design's own run length, long enough for its nominal loop to settle: what run, simulate, montecarlo, tune use.

The nominal quantised C loop (the continuous run without a [target]) is run for growing
horizons until it settles in the first half of one: every position error (the velocity error of
a velocity reference) stays, from some time on, within its band of its own final value (so that
a loop that ends at an offset, a quaternion at its set-point, or in a small limit cycle settles
too): the position band the requirements ask, else :data:`SETTLE_COUNTS` counts (the certificate's
settled loop); the velocity band. The run length is 4/3 of that time (its last quarter settled,
where the claims look for a trend), rounded up to a round number (:func:`nice_ceil`), and at
least :data:`MIN_RUN_S` (or :data:`MIN_RUN_SAMPLES` samples where that is shorter) and twice the
settling time the requirements ask.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core import AdaptiveOfError, positions, reference, stacked
from . import requirements

MIN_RUN_S = 20.0  # the shortest default run (the report's figures are 20 s) ...
MIN_RUN_SAMPLES = 20_000  # ... or this many samples, where that is shorter (a 40 kHz loop: 0.5 s)
GROWTH = 5.0  # each longer look is this many times the last
MAX_S = 3600.0  # the longest horizon looked at ...
MAX_SAMPLES = 2e7  # ... and the most samples of one look (4 s of the C loop)
SETTLED_SHARE = 0.1  # a signal's final value: its median over the last tenth of the look
SETTLE_COUNTS = 10.0  # settled, without a position band asked: within this of the final value (certify's)
SETTLED_PART = 0.25  # the run's last quarter settled
ROUND = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


@dataclass(frozen=True)
class RunLength:
    """How long the design's runs last by default, and why (``settled_at`` None: not seen to settle)."""

    seconds: float
    settled_at: float | None
    looked_s: float
    mode: str

    def text(self) -> str:
        """One line for the terminal."""
        if self.settled_at is None:
            return (f"run length {self.seconds:g} s: the nominal {self.mode} loop did not settle within "
                    f"{self.looked_s:g} s")  # fmt: skip
        return (f"run length {self.seconds:g} s (the design's own: the nominal {self.mode} loop settles by "
                f"{self.settled_at:.3g} s; its last quarter settled, at least {MIN_RUN_S:g} s or "
                f"{MIN_RUN_SAMPLES} samples)")  # fmt: skip


def nice_ceil(x: float) -> float:
    """The smallest of :data:`ROUND` times a power of ten at least ``x``."""
    if x <= 0:
        return 0.0
    k = math.floor(math.log10(x))
    for m in ROUND:
        v = m * 10.0**k
        if v >= x * (1 - 1e-12):
            return float(f"{v:.12g}")
    return 10.0 ** (k + 1)


def settled_at(cols: dict[str, np.ndarray], cpu: float, band_counts: float, velocity_band: float | None,
               velocity: bool) -> float | None:  # fmt: skip
    """The time from which every settle signal stays within its band of its own final value (None: it does not,
    within this run): the position error in counts (true or the encoder's), or the velocity error."""
    t = np.asarray(cols["t"], dtype=float)
    if velocity:
        x2 = stacked(cols, "x2")
        sig, band = x2 - reference(cols, "r2", x2.shape[0]), velocity_band or requirements.DEFAULT_BAND_COUNTS
    else:
        pos, in_counts = positions(cols)
        ref = reference(cols, "r1", pos.shape[0])
        sig = pos - np.floor(ref * cpu) if in_counts else (pos - ref) * cpu
        band = band_counts
    tail = t >= t[-1] - SETTLED_SHARE * (t[-1] - t[0])
    final = np.median(sig[:, tail], axis=1, keepdims=True)
    outside = np.nonzero(np.any(~(np.abs(sig - final) <= band), axis=0))[0]
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


def run_length(design: object) -> RunLength:
    """The design's own run length (see the module's docstring)."""
    from .runs import simulate

    spec = design.spec
    wanted, _, _ = requirements.asked_of(spec)
    target = spec.target
    mode = "C" if target is not None else "continuous"
    rate = target.rate_hz if target is not None else 100.0
    floor = max(min(MIN_RUN_S, MIN_RUN_SAMPLES / rate), 2.0 * wanted.get("settling_time", 0.0))
    cpu = target.counts_per_position_unit if target is not None else 1.0
    asked = "position_band" in wanted or "position_band_counts" in wanted
    band = requirements.position_band_counts(wanted, cpu) if asked else SETTLE_COUNTS
    longest = min(MAX_S, MAX_SAMPLES / rate)
    horizon, found = min(floor, longest), None
    while True:
        try:
            traj = simulate(design, "c" if target is not None else "continuous", horizon)
        except AdaptiveOfError:
            if mode != "C":
                raise
            mode = "continuous"  # no C toolchain here: the continuous run says it
            traj = simulate(design, "continuous", horizon)
        diverged = traj.stats is not None and traj.stats.diverged
        if not diverged:
            found = settled_at(traj.columns, cpu, band, wanted.get("velocity_band"), spec.reference.velocity)
        if diverged or (found is not None and found <= 0.5 * horizon) or horizon >= longest:
            break
        horizon = min(horizon * GROWTH, longest)
    if found is None:
        return RunLength(floor, None, horizon, mode)
    return RunLength(max(floor, nice_ceil(found / (1.0 - SETTLED_PART))), found, horizon, mode)
