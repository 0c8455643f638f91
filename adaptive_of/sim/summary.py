"""Numbers of a simulated run: peaks, saturation, settling, final errors and estimates, and the report's claims."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import plants
from ..core import JSONObject, Result, escape, map_positions, positions
from ..plants import Claim, not_yet, shrinking
from . import requirements
from .requirements import RequirementResult
from .twin import DIVERGED

SETTLING_BAND = 0.02  # settled: stays within 2 % of the signal's peak from then on


def settling_time(t: np.ndarray, e: np.ndarray, band: float = SETTLING_BAND) -> float | None:
    """Last time |e| leaves the band ``band * max|e|`` (None if it never settles before the end)."""
    peak = float(np.max(np.abs(e)))
    if peak == 0.0:
        return 0.0
    outside = np.nonzero(np.abs(e) > band * peak)[0]
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


@dataclass(frozen=True)
class FinalEstimate(Result):
    """An estimate at the run's end, its true value and their relative error."""

    estimate: float
    true: float
    rel_error: float


@dataclass(frozen=True)
class RunUnits(Result):
    """The units of a run's position, velocity and control."""

    position: str
    velocity: str
    control: str


@dataclass(frozen=True)
class Decimation(Result):
    """Every how many samples a row was kept, and what that means for the numbers."""

    every: int
    note: str


@dataclass(frozen=True, kw_only=True)
class RunSummary(Result):
    """The numbers of one run: peaks, saturation, settling, final errors and estimates, requirements and claims.

    :meth:`as_dict` is the run's ``summary.json`` (``diverged_signal`` only when a state or the command diverged
    after the loop's own check); the settling times and final errors are keyed by error signal (``e1``, ``e2`` ..),
    the final estimates by estimate column (``est_1`` ..). ``requirements`` and ``claims`` are typed
    (:class:`RequirementResult`, :class:`~adaptive_of.plants.Claim`).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> s = aof.simulate("scalar_stabilization", t_end=1.0).summary()
    >>> s.mode, s.samples > 0, s.as_dict()["units"]["position"] == s.units.position
    ('continuous', True, True)
    """

    design: str
    mode: str
    t_end: float
    samples: int
    peak_abs_u: float
    saturated_samples: int
    u_max: float | None
    u_min: float | None
    settling_time_s: Mapping[str, float | None]
    settling_band: float
    final_errors: Mapping[str, float]
    final_estimates: Mapping[str, FinalEstimate]
    V_initial: float
    V_final: float
    V_monotone: bool
    V_max_increase: float
    units: RunUnits
    decimation: Decimation
    diverged: bool
    diverged_at: float | None
    diverged_reason: str | None
    excitation: Mapping[str, float | str | None]
    unproven: bool
    diverged_signal: str | None = None
    requirements_source: str = ""
    requirements: tuple[RequirementResult, ...] = ()
    claims: tuple[Claim, ...] = ()

    def as_dict(self) -> JSONObject:
        """summary.json of the run."""
        out = super().as_dict()
        if self.diverged_signal is None:
            del out["diverged_signal"]
        return out

    def rows(self) -> list[JSONObject]:
        """One row per requirement and claim (``kind``, ``name``, ``status``, ``value``): the run's verdicts."""
        rows: list[JSONObject] = [{"kind": "requirement", "name": r.requirement, "status": r.status,
                                   "value": r.measured} for r in self.requirements]  # fmt: skip
        return rows + [{"kind": "claim", "name": c.claim, "status": c.status, "value": c.value} for c in self.claims]

    def _repr_markdown_(self) -> str:
        md = escape.markdown
        lines = [f"**{md(self.design)}** ({md(self.mode)}{', UNPROVEN' if self.unproven else ''}): "
                 f"{self.samples} samples to t = {self.t_end:g} s, peak \\|u\\| {self.peak_abs_u:.6g}", "",
                 "| claim | holds | value |", "|---|---|---|"]  # fmt: skip
        lines += [f"| {md(c.claim)} | {'yes' if c.holds else 'NO'} | {md(c.value)} |" for c in self.claims]
        return "\n".join(lines)


def summarize(traj: Any) -> RunSummary:
    """summary.json of a run."""
    c, t = traj.columns, traj.columns["t"]
    us = traj.series("u")
    stats = traj.stats
    unsat = traj.series("u_unsat") or us
    full = traj.every_sample
    if stats is not None and stats.peak_abs_u is not None:  # the loop's full-rate figures, whatever the decimation
        peak_u, saturated = float(stats.peak_abs_u), int(stats.saturated)
    elif full is not None and full.peak_abs_u is not None:  # the continuous run's every output point
        peak_u, saturated = float(full.peak_abs_u), int(full.saturated or 0)
    else:
        peak_u = max(float(np.max(np.abs(u))) for u in unsat)
        lo, hi = traj.u_range or (-np.inf, np.inf)
        saturated = int(sum(np.sum((u > hi) | (u < lo)) for u in unsat))
    errs = traj.errors()
    V = c["V"]
    dV = np.diff(V)
    scale = max(float(np.max(np.abs(V))), 1e-300)
    finals = {}
    for k, true in traj.truth.items():
        est = float(c[k][-1])
        finals[k] = FinalEstimate(est, true, abs(est - true) / max(abs(true), 1e-300))
    summary = RunSummary(
        design=traj.design,
        mode=traj.mode,
        t_end=float(t[-1]),
        samples=len(t),
        peak_abs_u=peak_u,
        saturated_samples=saturated,
        u_max=traj.u_max,
        u_min=None if traj.u_range is None else traj.u_range[0],
        settling_time_s={k: settling_time(t, v) for k, v in errs.items()},
        settling_band=SETTLING_BAND,
        final_errors={k: float(v[-1]) for k, v in errs.items()},
        final_estimates=finals,
        V_initial=float(V[0]),
        V_final=float(V[-1]),
        V_monotone=bool(np.all(dV <= 1e-9 * scale)),
        V_max_increase=float(max(np.max(dV), 0.0)) if dV.size else 0.0,  # one row: a run that failed at once
        units=RunUnits(*traj.units),
        decimation=Decimation(
            traj.every,
            "one row kept every `every` samples; peak |u| and saturated samples are counted at the full rate"
            if traj.every > 1
            else "every sample kept",
        ),
        diverged=bool(stats is not None and stats.diverged),
        diverged_at=None if stats is None else stats.diverged_at,
        diverged_reason=None if stats is None else stats.why,  # a stop that is not a state beyond 1e12
        excitation=dict(traj.excitation),
        unproven=traj.unproven,
    )
    summary = _divergence(traj, summary)
    wanted, source, saturation = requirements.asked_of(traj.spec)
    summary = replace(summary, requirements_source=source, requirements=tuple(
        requirements.evaluate(traj, summary.peak_abs_u, summary.saturated_samples, wanted, saturation)))  # fmt: skip
    claims = plants.claims_of(traj.spec, traj, summary)
    if traj.certificate is not None and positions(traj.columns)[1]:  # the quantised loops: what was certified
        claims.append(certificate_claim(traj))
    return replace(summary, claims=tuple(claims))


def certificate_claim(traj: Any) -> Claim:
    """The run stays within its certificate's bounds (position counts, velocity, command) after settling.

    Measured over the run's last quarter as deviations from the certified operating point, in the
    certificate's own convention (:func:`adaptive_of.core.signals.map_positions`: the true position in
    counts, less r1's counts only where the step tracks r1 in counts); a certificate that did not pass,
    and a bound that is infinite or absent, are no claim (not applicable); the bounds are ultimate
    (after the transients): a deviation beyond its bound is not yet met while it shrinks, and
    contradicts the certificate once it no longer does (the settled loop is beyond it).
    """
    cert = traj.certificate
    t = traj.columns["t"]
    late = t >= t[-1] - 0.25 * (t[-1] - t[0])
    c, cpu = traj.columns, traj.counts_per_unit
    claim = "the quantised loop stays within its certified bounds (measured / certified, over the last quarter)"
    positions = map_positions(c, cpu, cert.pos_relative_to_r1)
    pos = np.max(np.vstack([np.abs(p - cert.pos_operating[i]) for i, p in enumerate(positions)]), axis=0)
    vel = np.max(np.vstack([np.abs(x - cert.x2_operating[i]) for i, x in enumerate(traj.series("x2"))]), axis=0)
    cmd = np.max(np.vstack([np.abs(u - cert.u_operating[i]) for i, u in enumerate(traj.series("u"))]), axis=0)
    if not cert.certified:  # its operating point and bounds are those of a loop it could not certify
        return Claim(claim, False, f"the loop is not certified ({cert.reason or 'no reason given'}): nothing "
                     "to check the run against", "not applicable")  # fmt: skip
    bounds = {k: _bound(v) for k, v in cert.bounds.items()}
    measured = {"position_counts": pos, "velocity": vel, "command": cmd}
    finite = {k: b for k, b in bounds.items() if b is not None and math.isfinite(b)}
    if not finite:
        shown = ", ".join(f"{k} {v}" for k, v in cert.bounds.items())
        return Claim(claim, False, f"no finite certified bound ({shown}): nothing to check the run against",
                     "not applicable")  # fmt: skip
    parts, over = [], []
    for key, series in measured.items():
        m = float(np.max(series[late]))
        if key not in finite:
            parts.append(f"{key} {m:.4g} / {cert.bounds.get(key)} (not applicable)")
            continue
        parts.append(f"{key} {m:.4g} / {finite[key]:.4g}")
        if not m <= finite[key]:
            over.append(key)
    value = ", ".join(parts)
    if not over:
        return Claim(claim, True, value)
    # a bound on the settled loop: beyond it while still shrinking is a transient (not yet met); beyond it and no
    # longer shrinking, the settled loop contradicts the certificate
    worst = max(over, key=lambda k: float(np.max(measured[k][late])) / finite[k])
    value += f"; beyond: {', '.join(over)}"
    if all(shrinking(t, measured[k]) for k in over):
        return Claim(claim, False, value + "; " + not_yet(t, measured[worst] / finite[worst], 1.0,
                                                         f"x the bound ({worst})"), "not yet met")  # fmt: skip
    return Claim(claim, False, value + "; settled beyond the bound: contradicted", "fails")


def _bound(v: Any) -> float | None:
    """A certified bound as a number (a certificate as JSON writes infinity as the string "inf")."""
    if v is None:
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _divergence(traj: Any, summary: RunSummary) -> RunSummary:
    """A run diverged when a state, of the plant or of the controller, or the command is non-finite or
    beyond 1e12 (the loops stop on the plant's; a command of 5e230 behind a saturated DAC counts too)."""
    if summary.diverged:
        return summary
    peak = summary.peak_abs_u
    bad = [k for k, v in traj.columns.items() if k != "V" and not np.all(np.isfinite(v) & (np.abs(v) <= DIVERGED))]
    if not math.isfinite(peak) or peak > DIVERGED or bad:
        what = bad[0] if bad else "the unsaturated command"
        t = traj.columns["t"]
        at = (
            float(t[np.argmax(~(np.isfinite(traj.columns[what]) & (np.abs(traj.columns[what]) <= DIVERGED)))])
            if bad
            else None
        )
        return replace(summary, diverged=True, diverged_at=at, diverged_signal=what)
    return summary
