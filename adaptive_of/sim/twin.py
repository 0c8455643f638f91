"""The quantised fixed-step target loop, once for every plant and controller: encoder, controller, DAC, RK4 plant.

This is the Python twin of ``adaptive_of/harness/loop.c``: the same operations in the same
order (the plant is the very CasADi Function whose C the harness links), so the two agree
sample by sample. A controller is anything with :class:`LoopController`'s methods: the
generated step's twin (:class:`DesignController`) or a baseline law.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..codegen import SUBSTEPS, Controller, FixedController, FixedStep, Step, plant_function, plant_substeps
from ..core import beyond, dac
from ..plants import PlantModel
from ..spec import Spec, Target
from .schema import LoopStats, indexed, state_column

DIVERGED = 1e12  # a state beyond this magnitude (or non-finite) ends the run as diverged
MASK64 = 0xFFFFFFFFFFFFFFFF
TWO_PI = 6.283185307179586  # the literal of harness/loop.c, so that both round the same product
# longer runs are decimated to about this many rows (memory does not grow with t_end); 20 s at 1 kHz stay whole
MAX_ROWS = 25_000


class LoopController(Protocol):
    """A controller in the loop: raw counters in, a command in DAC counts out, log values around it.

    ``quantize`` False feeds the true position (``x1_counts``) and skips the DAC's rounding:
    a reference run without encoder and DAC. ``x2`` is the true velocity, for the baselines
    that are given it.
    """

    quantize: bool

    def command(self, raw: list[int], counts: list[int], x2: list[float], x1_counts: list[float]) -> list[float]:
        """The command of this sample in DAC counts (saturated or not; the DAC saturates)."""

    def before(self) -> dict[str, float]:
        """Values logged before the step (references, states)."""

    def after(self) -> dict[str, float]:
        """Values logged after the step: ``u_unsat`` (DAC counts), estimates, ..."""


class PlantSim:
    """The plant integrated by the generated RK4 Function (``substeps`` steps a sample, u held), as the C loop's."""

    def __init__(self, model: PlantModel, x1: list[float], x2: list[float], p: list[float] | None = None,
                 substeps: int = SUBSTEPS):  # fmt: skip
        self.n, self.nu = model.n, model.nu
        self.fun = plant_function(model, "plant", substeps=substeps)
        self.p = list(model.p_values if p is None else p)
        self.x = [float(v) for v in (*x1, *x2)]

    @property
    def x1(self) -> list[float]:
        return self.x[: self.n]

    @property
    def x2(self) -> list[float]:
        return self.x[self.n :]

    def step(self, u: list[float], dt: float) -> None:
        self.x = np.asarray(self.fun(self.x, u, self.p, dt)).ravel().tolist()


def encoder(x1: float, counts_per_unit: float) -> int:
    """The floor encoder: whole counts of the true position, as read_encoder() in harness/loop.c."""
    return math.floor(x1 * counts_per_unit)


class Noise:
    """Encoder noise of harness/loop.c, draw for draw: splitmix64 and Box-Muller (cosine branch).

    The integer arithmetic is masked to 64 bits as C's ``uint64_t`` wraps, and the doubles go
    through the same operations in the same order (``math.log``/``math.cos`` call the same C
    library the loop links), so that a noisy run of the twin equals the C loop's bit for bit.
    """

    def __init__(self, sigma: float, seed: int = 0):
        self.sigma = float(sigma)
        self.state = int(seed) & MASK64

    def _next(self) -> int:
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        return z ^ (z >> 31)

    def gauss(self) -> float:
        """One standard normal draw: u1 in (0, 1] (log(u1) finite), u2 in [0, 1)."""
        u1 = float((self._next() >> 11) + 1) * 2.0**-53
        u2 = float(self._next() >> 11) * 2.0**-53
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)

    def counts(self) -> int:
        """The noise of one reading, rounded to whole counts (0 without noise, and no draw)."""
        if self.sigma > 0.0:
            return math.floor(self.sigma * self.gauss() + 0.5)
        return 0


@dataclass(frozen=True)
class Disturbance:
    """Plant parameters, encoder noise and command delay for every :func:`run` inside :func:`disturbed`.

    For callers that reach the loop through code that does not pass them on: a plant class's
    baseline runners (``run(t_end, progress)``) in a Monte Carlo campaign.
    """

    p: tuple[float, ...] | None = None
    noise_counts: float = 0.0
    delay_samples: int = 0
    seed: int = 0


_DISTURBANCE: ContextVar[Disturbance | None] = ContextVar("adaptive_of_loop_disturbance", default=None)


@contextmanager
def disturbed(disturbance: Disturbance) -> Iterator[None]:
    """Run the loops of this block with ``disturbance`` where :func:`run`'s caller leaves the defaults."""
    token = _DISTURBANCE.set(disturbance)
    try:
        yield
    finally:
        _DISTURBANCE.reset(token)


def wrap32(counts: int, mask: int = 0xFFFFFFFF) -> int:
    """The hardware counter's raw value: the low bits of the count, as a signed 32-bit integer."""
    return (((counts & mask) & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000


@dataclass
class DesignController:
    """The generated step's Python twin in the loop (``fixed``: the fixed-point step's, integer for integer)."""

    step_: Step
    ctl: Controller = field(init=False)
    quantize: bool = True
    fixed: FixedStep | None = None

    def __post_init__(self) -> None:
        self.ctl = Controller.start(self.step_) if self.fixed is None else FixedController.start(self.fixed)
        if self.fixed is not None and not self.quantize:
            raise ValueError("the fixed-point step reads the encoder's counts: it has no unquantised run")

    def command(self, raw: list[int], counts: list[int], x2: list[float], x1_counts: list[float]) -> list[float]:
        if self.quantize:
            return list(self.ctl.step(raw)) if self.step_.ny > 1 else [self.ctl.step(raw[0])]
        out = self.ctl.step_real(x1_counts)
        return list(out) if isinstance(out, list) else [out]

    def before(self) -> dict[str, float]:
        """The sample's reference and states before the step advances them."""
        r1, r2 = self.ctl.reference()
        row = {"r1": r1, "r2": r2}
        row.update({state_column(n): v for n, v in zip(self.step_.state_names, self.ctl.xc, strict=True)})
        return row

    def after(self) -> dict[str, float]:
        row = {}
        for i, v in enumerate(self.ctl.u):
            row[indexed("u_unsat", i, self.step_.nu)] = v
        for i, v in enumerate(self.ctl.est):
            row[f"est_{i + 1}"] = v
        for i, v in enumerate(self.ctl.beta):
            row[f"beta_{i + 1}"] = v
        row["fault"] = float(self.ctl.fault)
        return row


#: Rows a :func:`run`'s sink gets at a time.
SINK_ROWS = 4096


def _columns(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Rows of one loop as columns."""
    return {name: np.array([r[name] for r in rows]) for name in rows[0]}


def decimation(t_end: float, rate: float, max_rows: int = MAX_ROWS) -> int:
    """Every how many samples a row is kept so that a run has at most about ``max_rows`` rows."""
    n = int(math.floor(t_end * rate + 0.5)) + 1
    return max(1, math.ceil(n / max_rows))


def run(
    controller: LoopController,
    model: PlantModel,
    spec: Spec,
    t_end: float,
    every: int | None = None,
    progress: Callable[[float], None] | None = None,
    p: list[float] | None = None,
    noise_counts: float = 0.0,
    delay_samples: int = 0,
    seed: int = 0,
    deadline: float | None = None,
    sink: Callable[[dict[str, np.ndarray]], None] | None = None,
) -> tuple[dict[str, np.ndarray], LoopStats]:
    """Run the loop; the columns of harness/loop.c's CSV as arrays, and the full-rate stats.

    ``deadline``: a ``time.monotonic()`` past which the run stops where it is (its stats say why).

    ``noise_counts`` (standard deviation, counts) adds Gaussian noise rounded to whole counts
    to each encoder reading (the ``counts`` column is the noisy reading), ``delay_samples``
    applies each command that many samples late (zero before; the ``u`` column is what the
    plant gets), and ``seed`` seeds the noise: harness/loop.c's ``--noise-counts``,
    ``--delay-samples`` and ``--seed``, with the same draws. Both off: the loop of before.
    ``sink``: every sample's row, kept or not, in chunks of :data:`SINK_ROWS` (the columns below), as
    the loop goes (what measures a run on every sample).

    Columns per sample (``_i`` suffixes when there are several positions): ``t, counts, x1,
    x2, u`` (applied, plant unit), ``u_cmd`` (DAC counts), ``u_unsat``, ``est_j``, ``beta_j``,
    ``r1, r2`` (counts), ``fault`` and ``xc_<state>`` (before the step).
    """
    target: Target = spec.target
    rate = target.rate_hz
    cpu = target.counts_per_position_unit
    dac_max, dac_min = float(target.dac_max), float(target.dac_min)
    x1_0 = spec.initial["x1"] if isinstance(spec.initial["x1"], tuple) else (spec.initial["x1"],)
    x2_0 = spec.initial["x2"] if isinstance(spec.initial["x2"], tuple) else (spec.initial["x2"],)
    ctx = _DISTURBANCE.get()
    if ctx is not None:  # a disturbed block: its values where the call left the defaults
        p = list(ctx.p) if p is None and ctx.p is not None else p
        noise_counts = noise_counts or ctx.noise_counts
        delay_samples = delay_samples or ctx.delay_samples
        seed = seed or ctx.seed
    plant = PlantSim(model, list(x1_0), list(x2_0), p, plant_substeps(model, spec).n)
    ny, nu = plant.n, plant.nu
    n = int(math.floor(t_end * rate + 0.5))
    every = every or decimation(t_end, rate)
    if not (noise_counts >= 0.0 and math.isfinite(noise_counts)) or delay_samples < 0:
        raise ValueError(f"noise_counts {noise_counts!r} and delay_samples {delay_samples!r} must be >= 0")
    noise = Noise(noise_counts, seed)
    pending = deque([[0.0] * nu for _ in range(delay_samples)])  # commands on their way to the plant
    rows: list[dict[str, float]] = []
    pending_rows: list[dict[str, float]] = []  # for the sink
    saturated, peak, diverged_at, why = 0, 0.0, None, None
    for k in range(n + 1):
        t = k / rate
        if k % 1000 == 0:
            if progress is not None:
                progress(t)
            if deadline is not None and k and time.monotonic() > deadline:
                diverged_at, why = t, "the run's time budget ran out"
                break
        counts = [encoder(v, cpu) + noise.counts() for v in plant.x1]
        raw = [wrap32(c) for c in counts]
        before = controller.before()
        cmd = controller.command(raw, counts, plant.x2, [v * cpu for v in plant.x1])
        codes = [dac(c, dac_max, dac_min) if controller.quantize else min(max(c, dac_min), dac_max) for c in cmd]
        u = [c * target.u_per_dac_count for c in codes]
        if delay_samples:
            pending.append(u)
            u = pending.popleft()
        after = controller.after()
        for i in range(nu):
            un = after[indexed("u_unsat", i, nu)]
            saturated += beyond(un, dac_max, dac_min)
            peak = max(peak, abs(un))
        if k % every == 0 or sink is not None:
            row = {"t": t}
            for i in range(ny):
                row[indexed("counts", i, ny)] = float(counts[i])
            for i in range(ny):
                row[indexed("x1", i, ny)] = plant.x1[i]
            for i, v in enumerate(plant.x2):
                row[indexed("x2", i, len(plant.x2))] = v
            for i in range(nu):
                row[indexed("u", i, nu)] = u[i]
            for i in range(nu):
                row[indexed("u_cmd", i, nu)] = cmd[i]
            row.update(after)
            row.update(before)
            if k % every == 0:
                rows.append(row)
            if sink is not None:
                pending_rows.append(row)
                if len(pending_rows) == SINK_ROWS:
                    sink(_columns(pending_rows))
                    pending_rows = []
        if not all(math.isfinite(v) and abs(v) <= DIVERGED for v in plant.x):
            diverged_at = t
            break
        plant.step(u, 1.0 / rate)
    if progress is not None:
        progress(t_end)
    if sink is not None and pending_rows:
        sink(_columns(pending_rows))
    cols = _columns(rows)
    stats = LoopStats(k + 1, every, int(saturated), float(peak), diverged_at is not None, diverged_at, why=why)
    return cols, stats
