"""The fixed-point controller step: its formats over an envelope, its error bounds, and its bit-exact Python twin.

:func:`plan` makes a :class:`FixedStep` from a :class:`adaptive_of.codegen.step.Step` and the
:class:`Ranges` it must hold (prove-c's envelope): the law in integers
(:func:`adaptive_of.codegen.fixed_law.lower`) and around it, what the generated C does:

- the position (or the position error ``e1 = (counts - r1_int) - r1_frac``, formed in int64
  counts with ``r1_frac`` a 32-bit binary fraction) is saturated at the envelope's ends and
  rounded into its Q format;
- each controller state is an int64 accumulator with enough fraction bits for both its value and
  its increment, so that ``x + dxc`` is exact (no Kahan summation, no flush: integers do not
  lose small increments); the law reads it rounded to a 32-bit word; after the update it is
  saturated at the envelope's box (and clamped to the projection box where the design has one),
  so that every call of the law starts inside the envelope its formats are proven for;
- the commands leave in one Q format (``u_frac``), the DAC rounding them to whole codes.

Inside the envelope nothing saturates and the step computes the exact law to within the proven
errors of :attr:`FixedStep.errors`; outside, the saturations keep it defined (and counted in the
state's ``saturated``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core import JSONObject, Result
from ..proof import Box
from . import fixed_ops
from .fixed_eval import evaluate
from .fixed_law import MARGIN, FixedLaw, FixedPointError, frac_for, lower
from .step import OUTPUTS, Step, read_counters

WORDS = {"q31": 32}
#: Significant decimal digits the envelope's bounds are rounded outward to (:func:`outward_ranges`).
DIGITS = 3
#: The sub-boxes of the error analysis: each of the widest dimensions cut in two, at most this many.
COVER_DIMS = 8
FRAC_BITS = 32  # r1_frac: a 32-bit binary fraction


@dataclass(frozen=True)
class Ranges:
    """The inputs a fixed-point step is built for (prove-c's envelope).

    ``states``: each controller state's [lo, hi]; ``position``: per measured position, the
    position (the position error of a tracked reference) in counts before a sample;
    ``max_change``: the largest encoder change in one sample, counts.
    """

    states: dict[str, tuple[float, float]]
    position: tuple[tuple[int, int], ...]
    max_change: tuple[int, ...]
    source: str = ""


def _outward(lo: float, hi: float) -> tuple[float, float]:
    """[lo, hi] widened to DIGITS significant digits at its larger end's scale."""
    m = max(abs(lo), abs(hi))
    if m == 0.0:
        return lo, hi
    q = 10.0 ** (math.floor(math.log10(m)) - DIGITS + 1)
    return math.floor(lo / q) * q, math.ceil(hi / q) * q


def outward_ranges(states: dict[str, tuple[float, float]], position: Sequence[tuple[int, int]],
                   max_change: Sequence[int], source: str = "") -> Ranges:  # fmt: skip
    """Ranges with each state's bounds rounded outward to DIGITS significant digits.

    An envelope comes from simulations; rounded, its last bits (another machine's libm) do not
    reach the formats and tables, so that the same spec gives the same C everywhere.
    """
    return Ranges({k: _outward(*v) for k, v in states.items()}, tuple(tuple(p) for p in position),
                  tuple(max_change), source)  # fmt: skip


@dataclass(frozen=True)
class StateFormat:
    """One controller state: the law reads ``round(acc / 2^shift)`` (Q ``view``); ``acc`` is Q ``frac`` in int64.

    ``dxc_shift`` aligns the law's increment (``acc += dxc * 2^dxc_shift``); ``box`` is the
    envelope's range as raw accumulator values (the saturation); ``x0`` the initial value.
    """

    name: str
    view: int
    frac: int
    dxc_shift: int
    box: tuple[int, int]
    x0: int

    @property
    def shift(self) -> int:
        return self.frac - self.view


@dataclass(frozen=True, eq=False)
class FixedStep:
    """A design's fixed-point step: the integer law, the formats around it and the proven errors.

    Attributes
    ----------
    step : Step
        The floating-point step it implements (the same graph).
    real : str
        ``q31`` (32-bit words).
    law : FixedLaw
        The integer law.
    y_frac : tuple of int
        The law's input y, per position: its Q format.
    y_clamp : tuple of (int, int)
        The counts the position (error) is saturated to.
    states : tuple of StateFormat
    u_frac : int
        The commands' Q format (saturated and not).
    errors : dict
        Output name -> per entry, the proven bound of |fixed - exact law| over the envelope, in
        the output's unit (DAC counts for ``u`` and ``u_sat``).
    ranges : Ranges
        What the step was built for.
    """

    step: Step
    real: str
    law: FixedLaw
    y_frac: tuple[int, ...]
    y_clamp: tuple[tuple[int, int], ...]
    states: tuple[StateFormat, ...]
    u_frac: int
    dr1_frac: int
    errors: dict[str, tuple[float, ...]]
    ranges: Ranges
    boxes: int = 1

    @property
    def word(self) -> int:
        return WORDS[self.real]

    def out_frac(self, name: str) -> tuple[int, ...]:
        """The Q format of each entry of a law output."""
        k = OUTPUTS.index(name)
        return tuple(0 if o is None else o.frac for o in self.law.outputs[k])

    def summary(self) -> JSONObject:
        """prove-c's JSON section of the step: formats, tables and error bounds."""
        t = self.law.tables
        return {
            "real": self.real,
            "word_bits": self.word,
            "y_frac": list(self.y_frac),
            "y_saturation_counts": [list(c) for c in self.y_clamp],
            "states": {
                s.name: {"view_frac": s.view, "accumulator_frac": s.frac, "accumulator_bits": 64} for s in self.states
            },
            "u_frac": self.u_frac,
            "nodes": len(self.law.nodes),
            "tables": {
                n: {
                    "degree": v.degree,
                    "segments": v.segments,
                    "bytes": v.bytes,
                    "x_frac": v.x_frac,
                    "proven_error": v.approx_error + v.tail_error,
                }
                for n, v in sorted(t.items())
            },  # fmt: skip
            "error_bounds": {k: list(v) for k, v in self.errors.items()},
            "cover_boxes": self.boxes,
        }


def _y_range(step: Step, ranges: Ranges) -> tuple[list[tuple[int, int]], list[tuple[float, float]]]:
    """Per position: the counts it is saturated to, and the real range of the law's y."""
    clamp, real = [], []
    for (lo, hi), d in zip(ranges.position, ranges.max_change, strict=True):
        a, b = int(lo) - int(d), int(hi) + int(d)
        clamp.append((a, b))
        real.append((a - 1.0, float(b)) if step.r1_tracked else (float(a), float(b)))
    return clamp, real


def _cover(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box 0 (the whole) then a cover: the COVER_DIMS relatively widest dimensions cut in two."""
    width = (hi - lo) / (np.abs(lo) + np.abs(hi) + 1e-300)
    dims = sorted(np.argsort(-width)[: min(COVER_DIMS, len(lo))].tolist())
    L, H = [lo], [hi]
    for cell in itertools.product((0, 1), repeat=len(dims)):
        a, b = lo.copy(), hi.copy()
        for d, half in zip(dims, cell, strict=True):
            m = 0.5 * (lo[d] + hi[d])
            if half:
                a[d] = m
            else:
                b[d] = m
        L.append(a)
        H.append(b)
    return np.array(L).T, np.array(H).T


def plan(step: Step, ranges: Ranges, real: str = "q31") -> FixedStep:
    """The fixed-point step of ``step`` over ``ranges``.

    Raises
    ------
    FixedPointError
        When a value of the law (or a state, or the position) does not fit the word, naming it and its range.
    """
    if real not in WORDS:
        raise ValueError(real)
    word = WORDS[real]
    graph = step.graph if step.graph is not None else step.function
    clamp, yr = _y_range(step, ranges)
    y_frac = []
    for i, (lo, hi) in enumerate(yr):
        f = frac_for(max(abs(lo), abs(hi)) * (1 + MARGIN), word)
        if f < 0:
            raise FixedPointError(f"the position {i + 1}'s range [{lo:g}, {hi:g}] counts needs more than {word} bits",
                                  f"position {i + 1}", (lo, hi))  # fmt: skip
        y_frac.append(f)
    views = []
    for name in step.state_names:
        lo, hi = ranges.states[name]
        f = frac_for(max(abs(lo), abs(hi)) * (1 + MARGIN), word)
        if f < 0:
            raise FixedPointError(f"the state {name}'s range [{lo:.6g}, {hi:.6g}] needs more than {word} bits",
                                  name, (lo, hi))  # fmt: skip
        views.append(f)
    lo = np.array([a for a, _ in yr] + [ranges.states[n][0] for n in step.state_names], dtype=float)
    hi = np.array([b for _, b in yr] + [ranges.states[n][1] for n in step.state_names], dtype=float)
    L, H = _cover(lo, hi)
    ny = step.ny
    boxes = [Box.of(L[:ny], H[:ny]), Box.of(L[ny:], H[ny:])]
    shape = L.shape[1:]
    ey = [2.0 ** -(f + 1) if step.r1_tracked else 0.0 for f in y_frac]
    ex = [2.0 ** -(f + 1) for f in views]
    names = [[f"y_{i + 1}" if ny > 1 else "y" for i in range(ny)], list(step.state_names)]
    skip = () if step.clamped else (OUTPUTS.index("xc_lo"), OUTPUTS.index("xc_hi"))
    law = lower(graph, boxes, [y_frac, views], [ey, ex], word, names, skip)
    states = _states(step, ranges, law, views, word)
    k_u, k_sat = OUTPUTS.index("u"), OUTPUTS.index("u_sat")
    u_frac = min(o.frac for o in (*law.outputs[k_u], *law.outputs[k_sat]) if o is not None)
    errors = {}
    for k, name in enumerate(OUTPUTS):
        if k in skip:
            continue
        bounds = law.output_error(k)
        if name in ("u", "u_sat"):  # aligned to the common command format: one more rounding where it moves
            bounds = [b + (0.5 * 2.0**-u_frac if o is not None and o.frac != u_frac else 0.0)
                      for b, o in zip(bounds, law.outputs[k], strict=True)]  # fmt: skip
        if name == "dxc":  # aligned to the accumulator (exact unless the accumulator is coarser)
            bounds = [b + (0.5 * 2.0**-s.frac if s.dxc_shift < 0 else 0.0)
                      for b, s in zip(bounds, states, strict=True)]  # fmt: skip
        errors[name] = tuple(bounds)
    dr1 = law.outputs[OUTPUTS.index("dr1")][0]
    dr1_frac = dr1.frac if dr1 is not None else 0
    return FixedStep(step, real, law, tuple(y_frac), tuple(clamp), states, u_frac, dr1_frac, errors, ranges,
                     shape[0])  # fmt: skip


def _states(step: Step, ranges: Ranges, law: FixedLaw, views: list[int], word: int) -> tuple[StateFormat, ...]:
    out = []
    dxc = law.outputs[OUTPUTS.index("dxc")]
    lo_out = law.outputs[OUTPUTS.index("xc_lo")] if step.clamped else [None] * step.nx
    hi_out = law.outputs[OUTPUTS.index("xc_hi")] if step.clamped else [None] * step.nx
    for j, name in enumerate(step.state_names):
        lo, hi = ranges.states[name]
        d = dxc[j]
        fd = d.frac if d is not None else views[j]
        fr = max(views[j], fd, *(o.frac for o in (lo_out[j], hi_out[j]) if o is not None))
        # room in int64 for the box plus one increment: at most 62 bits of magnitude
        span = max(abs(lo), abs(hi)) + (max(abs(d.value_range[0]), abs(d.value_range[1])) if d is not None else 0.0)
        cap = 62 - (math.floor(math.log2(span * (1 + MARGIN))) + 1 if span > 0 else 0)
        fr = min(fr, cap)
        if fr < views[j]:
            raise FixedPointError(f"the state {name} and its increment need more than 64 bits", name, (lo, hi))
        box = (math.ceil(lo * 2.0**fr), math.floor(hi * 2.0**fr))
        x0 = int(round(step.x0[j] * 2.0**fr))
        x0 = min(max(x0, box[0]), box[1])
        out.append(StateFormat(name, views[j], fr, fr - fd, box, x0))
    return tuple(out)


# ----------------------------------------------------------------------------------- the twin
def _rs64(x: int, s: int) -> int:
    return fixed_ops.rshift(x, s)


@dataclass
class FixedController:
    """The fixed-point step in Python, integer for integer: the generated q31 C's twin.

    The same interface as :class:`adaptive_of.codegen.step.Controller` for the loop: :meth:`step`
    takes the raw counters and returns the commands as DAC counts (floats, ``raw * 2^-u_frac``);
    ``raw_u`` keeps the integers the C returns.
    """

    fx: FixedStep
    acc: list[int] = field(default_factory=list)
    position: list[int] = field(default_factory=list)
    last_counts: list[int] = field(default_factory=list)
    started: bool = False
    r1_int: int = 0
    r1_frac: int = 0  # Q0.32
    fault: bool = False
    saturated: int = 0
    counter_mask: int = 0xFFFFFFFF
    raw_u: list[int] = field(default_factory=list)  # the saturated commands, Q u_frac
    raw_unsat: list[int] = field(default_factory=list)
    raw_est: list[int] = field(default_factory=list)
    raw_beta: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        s = self.fx.step
        if not self.acc:
            self.acc = [st.x0 for st in self.fx.states]
        self.position = list(self.position) or list(s.position0)
        self.last_counts = list(self.last_counts) or [0] * s.ny
        self.raw_u = self.raw_u or [0] * s.nu
        self.raw_unsat = self.raw_unsat or [0] * s.nu
        self.raw_est = self.raw_est or [0] * len(s.est_names)
        self.raw_beta = self.raw_beta or [0] * s.function.size1_out("beta")

    @classmethod
    def start(cls, fx: FixedStep) -> FixedController:
        return cls(fx)

    # --- what the loop logs, in real numbers
    @property
    def xc(self) -> list[float]:
        return [a * 2.0**-st.frac for a, st in zip(self.acc, self.fx.states, strict=True)]

    @property
    def u(self) -> list[float]:
        return [v * 2.0**-self.fx.u_frac for v in self.raw_unsat]

    @property
    def est(self) -> tuple[float, ...]:
        return tuple(v * 2.0**-f for v, f in zip(self.raw_est, self.fx.out_frac("est"), strict=True))

    @property
    def beta(self) -> tuple[float, ...]:
        return tuple(v * 2.0**-f for v, f in zip(self.raw_beta, self.fx.out_frac("beta"), strict=True))

    def reference(self) -> tuple[float, float]:
        names = self.fx.step.state_names
        r2 = 0.0
        if "r2_dev" in names:
            r2 = self.fx.step.r2_offset + self.xc[names.index("r2_dev")]
        return float(self.r1_int) + self.r1_frac * 2.0**-FRAC_BITS, r2

    def step(self, counts: int | Sequence[int]) -> float | list[float]:
        """One sample, as the C: unwrap, form y, law, update; the commands in DAC counts."""
        s = self.fx.step
        one = read_counters(self, s, counts)
        if self.fault:
            self.raw_u = [0] * s.nu
            return self._out(one)
        self._evaluate()
        return self._out(one)

    def _out(self, one: bool) -> float | list[float]:
        out = [v * 2.0**-self.fx.u_frac for v in self.raw_u]
        return out[0] if one else out

    def inputs(self) -> tuple[list[int], list[int], bool]:
        """The law's raw inputs from the state (positions saturated, states rounded to their views)."""
        fx = self.fx
        sat = False
        ys = []
        for i, (lo, hi) in enumerate(fx.y_clamp):
            e = self.position[i] - self.r1_int if fx.step.r1_tracked else self.position[i]
            if e < lo or e > hi:
                sat = True
                e = min(max(e, lo), hi)
            f = fx.y_frac[i]
            y = e * (1 << f)
            if fx.step.r1_tracked:
                y -= fixed_ops.rshift(self.r1_frac, FRAC_BITS - f)
            ys.append(y)
        xs = [_rs64(a, st.shift) for a, st in zip(self.acc, fx.states, strict=True)]
        return ys, xs, sat

    def _evaluate(self) -> None:
        fx = self.fx
        ys, xs, sat = self.inputs()
        out = evaluate(fx.law, [ys, xs])
        k = {n: OUTPUTS.index(n) for n in OUTPUTS}
        u_sat = [_align(v, o.frac, fx.u_frac) for v, o in zip(out[k["u_sat"]], fx.law.outputs[k["u_sat"]], strict=True)]
        u_un = [_align(v, o.frac, fx.u_frac) for v, o in zip(out[k["u"]], fx.law.outputs[k["u"]], strict=True)]
        for j, st in enumerate(fx.states):
            d = out[k["dxc"]][j]
            t = self.acc[j] + (d * (1 << st.dxc_shift) if st.dxc_shift >= 0 else fixed_ops.rshift(d, -st.dxc_shift))
            if fx.step.clamped:
                lo_o, hi_o = fx.law.outputs[k["xc_lo"]][j], fx.law.outputs[k["xc_hi"]][j]
                lo_v = _align(out[k["xc_lo"]][j], lo_o.frac, st.frac)
                hi_v = _align(out[k["xc_hi"]][j], hi_o.frac, st.frac)
                t = lo_v if t < lo_v else hi_v if t > hi_v else t
            if t < st.box[0] or t > st.box[1]:
                sat = True
                t = min(max(t, st.box[0]), st.box[1])
            self.acc[j] = t
        if fx.step.r1_tracked:
            dr1 = out[k["dr1"]][0]
            total = self.r1_frac + _align(dr1, fx.dr1_frac, FRAC_BITS)
            self.r1_int += total >> FRAC_BITS
            self.r1_frac = total & 0xFFFFFFFF
        self.saturated += int(sat)
        self.raw_u, self.raw_unsat = u_sat, u_un
        self.raw_est = [int(v) for v in out[k["est"]]]
        self.raw_beta = [int(v) for v in out[k["beta"]]]


def _align(v: int, frac: int, to: int) -> int:
    """``v`` (Q frac) in Q ``to``: exact when finer, rounded half up when coarser."""
    return v * (1 << (to - frac)) if to >= frac else fixed_ops.rshift(v, frac - to)


# ----------------------------------------------------------------------------------- measurement
def measure(fx: FixedStep, n: int = 100_000, seed: int = 0) -> dict[str, tuple[float, ...]]:
    """The largest |fixed - exact| of every output at ``n`` random points of the envelope.

    Each point is a state of the step (accumulators uniform in the box, the position (error) in
    whole counts, ``r1_frac`` a random 32-bit fraction); the fixed outputs come from the twin,
    the exact ones from the step's graph in double precision at the same real inputs (the
    accumulators' values, ``e1 - r1_frac``), whose own rounding is below 1e-9 of these errors.
    """
    rng = np.random.default_rng(seed)
    step = fx.step
    graph = step.graph if step.graph is not None else step.function
    ys_raw, ys_real = [], []
    frac = rng.integers(0, 2**32, n, dtype=np.int64) if step.r1_tracked else np.zeros(n, dtype=np.int64)
    for i, (lo, hi) in enumerate(fx.y_clamp):
        e = rng.integers(lo, hi + 1, n, dtype=np.int64)
        f = fx.y_frac[i]
        y = e * (1 << f)
        real = e.astype(np.float64)
        if step.r1_tracked:
            y = y - fixed_ops.rshift(frac, FRAC_BITS - f)
            real = real - frac * 2.0**-FRAC_BITS
        ys_raw.append(y)
        ys_real.append(real)
    acc = [rng.integers(st.box[0], st.box[1] + 1, n, dtype=np.int64) for st in fx.states]
    xs_raw = [fixed_ops.rshift(a, st.shift) for a, st in zip(acc, fx.states, strict=True)]
    xs_real = [a.astype(np.float64) * 2.0**-st.frac for a, st in zip(acc, fx.states, strict=True)]
    out = evaluate(fx.law, [ys_raw, xs_raw])
    exact = graph.map(n)(np.array(ys_real), np.array(xs_real))
    result = {}
    for k, name in enumerate(OUTPUTS):
        if name not in fx.errors:
            continue
        ex = np.asarray(exact[k])
        worst = []
        for j, o in enumerate(fx.law.outputs[k]):
            if o is None:
                worst.append(0.0)
                continue
            v = np.asarray(out[k][j], dtype=np.float64)
            if name in ("u", "u_sat"):
                v = np.asarray(_align_array(np.asarray(out[k][j], dtype=np.int64), o.frac, fx.u_frac), dtype=np.float64)
                v = v * 2.0**-fx.u_frac
            else:
                v = v * 2.0**-o.frac
            worst.append(float(np.max(np.abs(v - ex[j]))))
        result[name] = tuple(worst)
    return result


@dataclass(frozen=True)
class OutputBounds(Result):
    """One output of the fixed-point step: the proven bound of |fixed - exact law| per element beside the measured
    maximum, their ratio (None where nothing was measured) and the output's unit."""

    bound: tuple[float, ...]
    measured: tuple[float, ...]
    ratio: tuple[float | None, ...]
    unit: str


def error_table(fx: FixedStep, points: int = 100_000, seed: int = 0) -> dict[str, OutputBounds]:
    """Per output, the proven ``bound`` of |fixed - exact law| over the envelope beside the ``measured`` maximum.

    ``measured`` is :func:`measure` at ``points`` random envelope points; ``ratio`` is bound over measured
    (how loose the bound is); ``unit`` the output's.
    """
    measured = measure(fx, points, seed)
    units = {"u": "DAC counts", "u_sat": "DAC counts", "dr1": "counts per sample", "dxc": "state unit per sample"}
    out = {}
    for name, bounds in fx.errors.items():
        m = measured[name]
        ratio = tuple(b / v if v > 0 else None for b, v in zip(bounds, m, strict=True))
        out[name] = OutputBounds(tuple(bounds), tuple(m), ratio, units.get(name, ""))
    return out


def _align_array(v: np.ndarray, frac: int, to: int) -> np.ndarray:
    return v * (1 << (to - frac)) if to >= frac else fixed_ops.rshift(v, frac - to)


__all__ = ["FixedController", "FixedStep", "Ranges", "StateFormat", "measure", "plan"]
