"""The generated step's round-off against the exact law: a sound bound per output and precision, and measured maxima.

What is bounded. One call of ``NAME_step`` from a state of prove-c's envelope, as compiled:
the position error formed in integers and converted (``(real)e - r1_frac``), CasADi's law
(every instruction of :class:`~adaptive_of.proof.program.Program`, in the C type: float
literals are the double ones rounded to float, the float libm functions), the Kahan update of
each state, the projection's clamp, the flush of tiny states, the position reference's
advance, and the DAC's rounding ``floor(u + 0.5)`` outside the step. The exact law is
:func:`adaptive_of.codegen.exact_step.exact_step`: the proof's SymPy expressions with exact
numbers, evaluated at the exact inputs. The controller's state is what the Kahan pair
represents, ``x - comp`` (the compensation is the part of the sum the stored ``x`` lost), so
that the exact next value is ``(x - comp) + T f(x - comp, y)`` and the C's is ``x' - comp'``.

Outputs: ``u`` (each command the step returns, DAC codes before the DAC rounds it), ``u_dac``
(after ``floor(u + 0.5)``), each controller state's next value, and ``r1`` (the position
reference of a velocity loop, counts).

The bound (:func:`bound`) has two terms. The round-off: :func:`adaptive_of.proof.roundoff.propagate`
on the law's program over the envelope split into sub-boxes, against the same program with each
literal read as its double exactly (what the C computes in real arithmetic), with the inputs'
errors (the conversion of y, the compensation), followed by the update's few operations bounded
by hand below. The representation of the law's numbers (:func:`_representation`): that program's
distance to the proven law, from each literal's distance to the number it stands for
(:func:`~adaptive_of.codegen.exact_step.literal_value`) and, where no reading of the literals
gives the law (a float-derived number of the law CasADi folded, a coefficient that is not the
law's), the difference of the two expressions enclosed in Arb. Their sum on each sub-box bounds
|C - proven law|. :func:`measure` evaluates the exact law in Arb (160 bits) against the compiled
step (:file:`codegen/harness/points.c`) at random points of the envelope and along the C loop.
"""

from __future__ import annotations

import math
import subprocess
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import sympy as sp

from .. import plants
from ..codegen import (
    FLUSH,
    LITERAL_ULPS,
    OUTPUTS,
    ExactStep,
    Step,
    build_loop,
    build_step,
    exact_step,
    generate,
    law_numbers,
    literal_value,
)
from ..core import AdaptiveOfError, JSONObject, Result, plain
from ..proof import LIBM, Box, FloatModel, Program, compile_sympy, producers, program_sympy, propagate, to_arb, walk
from .gappa import GappaBound, cross_check
from .step_errors import StepErrors

#: The libm contract: |f~(x) - f(x)| <= ULPS[f] ulp(f(x)) for the functions the step calls, in both precisions.
#: glibc's documented maxima on x86-64 are within these; tests/verify/test_accuracy.py measures glibc and newlib
#: where the built-ins' steps call them (measured: glibc at most 0.78 ulp, newlib's cosf 1.04 ulp, hence 2 for
#: sin and cos).
LIBM_ULPS = {"expm1": 1.0, "log1p": 1.0, "exp": 1.0, "log": 1.0, "sin": 2.0, "cos": 2.0, "tan": 2.0, "tanh": 2.0,
             "atan": 1.0, "asinh": 2.0, "sinh": 2.0, "cosh": 2.0, "pow": 1.0}  # fmt: skip
UNIT = {"double": 2.0**-53, "float": 2.0**-24}
TINY = {"double": 2.0**-1075, "float": 2.0**-150}
MANTISSA = {"double": 53, "float": 24}
#: Sub-boxes the envelope is split into for the bound (more: tighter, slower).
BOXES = 2048
POINTS = 100_000  # random envelope points of the measurement
LOOP_POINTS = 20_000  # steps of the C loop (evenly spaced over its horizon) in the measurement
ASSUMPTIONS = (
    "IEEE 754 binary64 (double) or binary32 (float), round to nearest, every operation in the C type "
    "(FLT_EVAL_METHOD 0: x86-64 SSE, Cortex-M; the float build is -Wdouble-promotion clean)",
    "no fused multiply-add: the strict flags carry -ffp-contract=off",
    "the libm within LIBM_ULPS ulps of the exact function (measured for the host glibc and for newlib)",
    "the inputs in prove-c's envelope: states, Kahan compensations within 2 eps |state|, positions, "
    "encoder changes, r1_frac in [0, 1)",
    "the round-off is against the step's graph with each literal read as its double, exactly (float: the "
    "double's rounding to float is charged); that graph's distance to the proven law is the representation term, "
    f"added: each literal's distance to the law's number it stands for (within {LITERAL_ULPS} ulps, the readings "
    "checked at 160 bits), and where no reading makes the graph the law, their difference enclosed in Arb",
)


class AccuracyError(AdaptiveOfError):
    """The round-off could not be bounded (a range not finite, a difference from the law with no enclosure)."""


@dataclass(frozen=True)
class OutputError(Result):
    """One output's bound of |C - exact law| over the envelope, its measured maximum and unit.

    ``bound`` is at most ``roundoff + representation`` (their sum on each sub-box, at its largest).
    """

    bound: float
    unit: str
    measured: float | None = None
    dominant: tuple[str, ...] = ()
    #: the bound's two terms: |C - graph with its literals' doubles exact| and |that graph - proven law|
    roundoff: float | None = None
    representation: float | None = None

    @property
    def ratio(self) -> float | None:
        """bound / measured (how loose the bound is); None before a measurement or with none measured."""
        if self.measured is None or not self.measured > 0.0:
            return None
        return self.bound / self.measured

    def as_dict(self) -> JSONObject:
        """JSON-ready (the ratio included)."""
        return {"bound": self.bound, "measured": self.measured, "unit": self.unit, "ratio": self.ratio,
                "roundoff": self.roundoff, "representation": self.representation,
                "dominant": list(self.dominant)}  # fmt: skip


@dataclass(frozen=True)
class LiteralReading(Result):
    """One literal of the step: the number the C holds (``repr``), the law's number it stands for (SymPy text),
    the round-off's error of that literal and its double's distance to the law's number (the representation)."""

    literal: str
    exact: str
    error: float
    representation: float


@dataclass(frozen=True)
class IdentityCheck(Result):
    """The program, its literals read as the law's numbers, against the exact law at ``points`` random points:
    the worst relative difference overall and per output element, whether it is below :data:`IDENTICAL`, and the
    elements that differ."""

    points: int
    worst_relative: float
    ok: bool
    outputs: dict[str, float]  # output element ("dxc[2]") -> worst relative difference
    differ: tuple[str, ...]


@dataclass(frozen=True)
class Representation(Result):
    """How the representation term was made: what the literals are read against, the output elements whose graph
    still differs from the law (bounded in Arb), the time taken."""

    literals: str
    residual: tuple[str, ...]
    seconds: float


@dataclass(frozen=True)
class Roundoff(Result):
    """The round-off of a design's step in one precision: :meth:`as_dict` is ``prove-c --roundoff``'s ``roundoff``."""

    design: str
    real: str
    outputs: dict[str, OutputError]
    boxes: int
    constants: tuple[LiteralReading, ...]
    identity: IdentityCheck
    seconds: dict[str, float]
    points: dict[str, int] = field(default_factory=dict)
    assumptions: tuple[str, ...] = ASSUMPTIONS
    libm_ulps: dict[str, float] = field(default_factory=lambda: dict(LIBM_ULPS))
    #: per libm function, the range of the arguments the C passes it over the envelope (where the contract is needed)
    libm_arguments: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: Gappa's bound beside ours on the law's polynomial outputs (:mod:`adaptive_of.verify.gappa`), or why none
    gappa: tuple[GappaBound, ...] | str = ()

    @property
    def sound(self) -> bool:
        """Every measured error within its bound."""
        return all(o.measured is None or o.measured <= o.bound for o in self.outputs.values())

    def as_dict(self) -> JSONObject:
        """JSON-ready: per output, its bound, measurement and terms (:meth:`model`: how it was made)."""
        return {k: v.as_dict() for k, v in self.outputs.items()}

    def model(self) -> JSONObject:
        """How the bound was made: assumptions, libm contract, sub-boxes, the literals, the identity check, times."""
        return {"real": self.real, "assumptions": list(self.assumptions), "libm_ulps": self.libm_ulps,
                "libm_arguments": {k: list(v) for k, v in self.libm_arguments.items()},
                "gappa": self.gappa if isinstance(self.gappa, str) else [g.as_dict() for g in self.gappa],
                "boxes": self.boxes, "constants": plain(self.constants), "identity": self.identity.as_dict(),
                "points": self.points, "seconds": self.seconds}  # fmt: skip

    def step_errors(self) -> StepErrors:
        """The bounds as the certificate's bounded errors: each command before the DAC, each state's next value.

        ``aof.certify(d, step_errors=aof.prove_c(d, "float", roundoff=True).roundoff.step_errors())``
        certifies the float C. The position reference's advance (``r1``, a velocity loop's) has no slot
        there: its bound is in the report only.
        """
        nu = sum(1 for k in self.outputs if k == "u" or k.startswith("u["))
        command = (self.outputs["u"].bound,) if nu == 1 else tuple(self.outputs[f"u[{i + 1}]"].bound
                                                                    for i in range(nu))  # fmt: skip
        states = {k: o.bound for k, o in self.outputs.items() if not k.startswith("u") and k != "r1"}
        source = (f"the round-off of the {self.real} C step: its sound bound over prove-c's envelope "
                  f"({self.boxes} sub-boxes; libm within {max(self.libm_ulps.values()):g} ulp)")  # fmt: skip
        return StepErrors(command=command, states=states, source=source)

    def text(self) -> str:
        rows = [f"  round-off ({self.real}, {self.boxes} sub-boxes; measured at {self.points.get('envelope', 0)} "
                f"envelope points and {self.points.get('loop', 0)} loop steps):"]  # fmt: skip
        for k, o in self.outputs.items():
            m = "not measured" if o.measured is None else f"measured {o.measured:.3g}"
            r = "" if o.ratio is None else f" (bound/measured {o.ratio:.3g})"
            rows.append(f"    {k}: bound {o.bound:.3g} {o.unit}, {m}{r}")
            if o.roundoff is not None and o.representation is not None:
                rows.append(f"      round-off {o.roundoff:.3g} + representation of the law's numbers "
                            f"{o.representation:.3g} {o.unit}")  # fmt: skip
        if isinstance(self.gappa, str):
            rows.append(f"    Gappa cross-check: none ({self.gappa})")
        elif self.gappa:
            rows.append("    Gappa cross-check (ours / Gappa's, same operations and box): "
                        + ", ".join(f"{g.output} {g.ratio:.3g}" for g in self.gappa))  # fmt: skip
        return "\n".join(rows)


# ------------------------------------------------------------------------------------------- the model
def model_of(real: str, ulps: dict[str, float] | None = None) -> FloatModel:
    """The arithmetic of the C in ``real``, with the libm contract."""
    return FloatModel(real, UNIT[real], TINY[real], dict(LIBM_ULPS if ulps is None else ulps))


def c_value(value: float, real: str) -> float:
    """The number a literal of ``value`` is in the C of ``real`` (float: the double rounded to float)."""
    return float(np.float32(value)) if real == "float" else float(value)


def constants(program: Program, real: str, numbers: frozenset = frozenset()
              ) -> tuple[dict[int, float], list[LiteralReading], dict[int, Any]]:  # fmt: skip
    """Per literal (by instruction index): the round-off's error, a table row, and the law's number as an arb.

    The round-off is bounded against the step's graph with each literal read as its double, exactly:
    the first map is the distance from the literal the C holds (in float, the double rounded to
    float) to that double (0 in double). The law's number is what the literal stands for
    (:func:`~adaptive_of.codegen.exact_step.literal_value`, a number of the law's own ``numbers``
    first); the double's distance to it (the row's ``representation``, :func:`_reading_errors`) is
    what the representation term carries (:func:`_representation`).
    """
    import flint

    errors: dict[int, float] = {}
    table: dict[float, LiteralReading] = {}
    exact: dict[int, Any] = {}
    old = flint.ctx.prec
    flint.ctx.prec = 200
    try:
        for ins in program.instructions:
            if ins.name != "const":
                continue
            k = ins.const
            c = literal_value(k, numbers)
            ball = to_arb(c)
            exact[ins.index] = ball
            errors[ins.index] = _upper(abs(flint.arb(c_value(k, real)) - flint.arb(k)))
            if k not in table:
                table[k] = LiteralReading(
                    repr(c_value(k, real)), sp.sstr(c), errors[ins.index], _upper(abs(flint.arb(k) - ball))
                )
    finally:
        flint.ctx.prec = old
    return errors, list(table.values()), exact


def _reading_errors(program: Program, exact: dict[int, Any]) -> dict[int, float]:
    """Per literal: the distance from its double, read exactly, to the law's number it stands for (``exact``)."""
    import flint

    old = flint.ctx.prec
    flint.ctx.prec = 200
    try:
        return {i.index: _upper(abs(flint.arb(i.const) - exact[i.index])) for i in program.instructions
                if i.name == "const"}  # fmt: skip
    finally:
        flint.ctx.prec = old


def _upper(d: Any) -> float:
    """A float at or above a non-negative arb."""
    return float(np.nextafter(float(d.upper()), np.inf)) if d.upper() > 0 else 0.0


#: The step Function's outputs the identity compares (the others hold constants only), and their index in it.
_COMPARED = ("u", "u_sat", "dxc", "est", "beta", "dr1", "xc_lo", "xc_hi")


def identity(program: Program, law: ExactStep, exact_constants: dict[int, Any], points: int = 6,
             seed: int = 3, clamped: bool = False) -> IdentityCheck:  # fmt: skip
    """The program with its literals read as exact numbers against the exact law at random points, 160 bits.

    A literal read wrongly (or a law that is not the program's) shows as a relative difference near
    1e-16 or more; agreement to 1e-30 says the reading is right. Returns the worst relative difference,
    overall and per output element (``"dxc[2]"``), and the elements that differ (``differ``). The
    clamp's bounds are compared only for a ``clamped`` step (otherwise the C never reads them).
    """
    import flint

    compared = _COMPARED if clamped else _COMPARED[:-2]
    outs = [e for name in compared for e in law.outputs[name]]
    f = compile_sympy(law.inputs, outs)
    sizes = program.input_sizes
    rng = np.random.default_rng(seed)
    worst: dict[str, float] = {}
    offsets = {name: OUTPUTS.index(name) for name in compared}
    for _ in range(points):
        vals = [float(v) for v in rng.uniform(-3.0, 3.0, sum(sizes))]
        args = [flint.arb(v) for v in vals]
        ref = f(*args)
        got = walk(program, [args[: sizes[0]], args[sizes[0] :]], exact_constants)
        k = 0
        for name in compared:
            for j in range(len(law.outputs[name])):
                a, b = ref[k], got[offsets[name]][j]
                k += 1
                scale = max(abs(float(a.mid())), 1e-300)
                key = f"{name}[{j}]"
                worst[key] = max(worst.get(key, 0.0), float(abs(a - b).upper()) / scale)
    top = max(worst.values(), default=0.0)
    return IdentityCheck(points, top, top < IDENTICAL, worst, tuple(sorted(k for k, v in worst.items()
                                                                           if not v < IDENTICAL)))  # fmt: skip


#: Relative agreement at 160 bits below which the program (literals read as the law's numbers) is the law.
IDENTICAL = 1e-30


# ------------------------------------------------------------------------------------------- the representation
@dataclass(frozen=True)
class _Exact:
    """No arithmetic error: :func:`propagate` then carries the literals' distances alone."""

    name: str = "exact"

    def bound(self, ins: Any, args: Any, value: Box) -> np.ndarray:
        return np.zeros_like(value.magnitude)


def _representation(program: Program, step: Step, law: ExactStep, ident: IdentityCheck, reading: dict[int, float],
                    lo: np.ndarray, hi: np.ndarray) -> tuple[dict[str, np.ndarray], Representation]:  # fmt: skip
    """The representation term: |graph with the C's literals exact - the proven law| on each box, per output.

    In two parts, both sound over the boxes. (1) Each literal's distance to the number of the law it
    stands for (``reading``), carried through the graph by :func:`propagate` with every operation
    exact (first order and the remainder, over the perturbed ranges). (2) Where the graph with the
    literals read as those numbers is still not the law (``ident["differ"]``: a number of the law
    CasADi folded into a literal that no reading recovers, or a literal that is not the law's at
    all), the difference itself: the graph as an exact SymPy expression minus the law, expanded
    (a saturated command through its saturation, which is 1-Lipschitz), enclosed in Arb on each box.
    Elsewhere (2) is 0, as the identity check at 160 bits (and WP) says.
    """
    t0 = time.perf_counter()
    ny = step.ny
    lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
    inputs = [Box(lo[:ny], hi[:ny]), Box(lo[ny:], hi[ny:])]
    prop = propagate(program, inputs, _Exact(), None, reading)
    per = {name: prop.bounds[OUTPUTS.index(name)].copy() for name in ("u_sat", "dxc", "dr1", "xc_lo", "xc_hi")}
    # a command that differs differs saturated too (the identity's points may all saturate it)
    differ = sorted({k.replace("u[", "u_sat[") if k.startswith("u[") else k for k in ident.differ})
    differ = [k for k in differ if k.split("[")[0] in per]
    if differ:
        for key, b in _residual(program, law, differ, lo, hi).items():
            name, j = key
            per[name][j] = per[name][j] + b
    out: dict[str, np.ndarray] = {}
    names = ["u"] if step.nu == 1 else [f"u[{i + 1}]" for i in range(step.nu)]
    for i, key in enumerate(names):
        out[key] = out[key.replace("u", "u_dac", 1)] = per["u_sat"][i]
    for j, name in enumerate(step.state_names):  # clamp(x + dxc, lo, hi) is 1-Lipschitz in each argument
        e = per["dxc"][j]
        out[name] = np.maximum(np.maximum(e, per["xc_lo"][j]), per["xc_hi"][j]) if step.clamped else e
    if step.r1_tracked:
        out["r1"] = per["dr1"][0]
    info = Representation(
        "each literal's double, read exactly, against the number of the law it stands for",
        tuple(differ),
        time.perf_counter() - t0,
    )
    return {k: _up_arr(v) for k, v in out.items()}, info


def _residual(program: Program, law: ExactStep, differ: list[str], lo: np.ndarray, hi: np.ndarray
              ) -> dict[tuple[str, int], np.ndarray]:  # fmt: skip
    """Per differing output element: a bound on each box of |graph (literals as the law's numbers) - law|."""
    import flint

    numbers = law_numbers(law)
    readings = {ins.index: literal_value(ins.const, numbers) for ins in program.instructions if ins.name == "const"}
    sizes = program.input_sizes
    graph = program_sympy(program, [law.inputs[: sizes[0]], law.inputs[sizes[0] :]], readings)
    keys, diffs = [], []
    for key in differ:
        name, j = key.split("[")[0], int(key[key.index("[") + 1 : -1])
        g, w = graph[OUTPUTS.index(name)][j], law.outputs[name][j]
        if name == "u_sat":  # both saturate their command alike: the difference of the commands bounds it
            gu, wu = graph[OUTPUTS.index("u")][j], law.outputs["u"][j]
            lim = law.numbers["u_max"]
            if g == sp.Min(sp.Max(gu, -lim), lim) and w == sp.Min(sp.Max(wu, -lim), lim):
                g, w = gu, wu
        keys.append((name, j))
        diffs.append(sp.expand(g - w))
    try:
        f = compile_sympy(law.inputs, diffs)
    except ValueError as err:
        raise AccuracyError(f"the representation of {', '.join(differ)} has no Arb enclosure: {err}") from None
    out = {k: np.empty(lo.shape[1]) for k in keys}
    for b in range(lo.shape[1]):
        args = [flint.arb(float(a)).union(flint.arb(float(c))) for a, c in zip(lo[:, b], hi[:, b], strict=True)]
        for k, v in zip(keys, f(*args), strict=True):
            out[k][b] = _upper(abs(v)) if v.is_finite() else np.inf
    return out


# ------------------------------------------------------------------------------------------- the bound
def _ranges(step: Step, env: Any, real: str) -> tuple[list[tuple[float, float]], list[str]]:
    """The exact input ranges of the law's program: y (counts), then the represented states ``x - comp``."""
    lo_hi, names = [], []
    for i in range(step.ny):
        plo, phi = env.position[i]
        lo, hi = plo - env.max_change[i], phi + env.max_change[i]
        if step.r1_tracked:
            lo -= 1.0  # y = e - r1_frac, r1_frac in [0, 1)
        lo_hi.append((float(lo), float(hi)))
        names.append(f"y[{i + 1}]")
    for name in step.state_names:
        lo, hi = env.states[name]
        cm = _comp_factor(real) * max(abs(lo), abs(hi))
        lo_hi.append((lo - cm, hi + cm))
        names.append(name)
    return lo_hi, names


def _comp_factor(real: str) -> float:
    """|comp| <= this times |x - comp|: the envelope's 2 eps |x|, with |x| <= |x - comp| / (1 - 2 eps)."""
    eps2 = 4.0 * UNIT[real]
    return eps2 / (1.0 - eps2) * (1.0 + 1e-12)


def _input_errors(step: Step, lo: np.ndarray, hi: np.ndarray, real: str) -> np.ndarray:
    """Per input and box: how far the C's input may be from the exact one (y's conversion, the compensation)."""
    u = UNIT[real]
    big = 2.0 ** MANTISSA[real]
    mag = np.maximum(np.abs(lo), np.abs(hi))
    out = np.empty_like(lo)
    ny = step.ny
    m = mag[:ny] + 1.0  # |e| <= |y| + 1
    conv = np.where(m <= big, 0.0, u * m)  # (real)e: exact below 2^p
    out[:ny] = _up_arr(conv + (u * (m + conv) if step.r1_tracked else 0.0))  # then - r1_frac, rounded
    out[ny:] = _up_arr(_comp_factor(real) * mag[ny:])
    return out


def _up_arr(x: np.ndarray) -> np.ndarray:
    return np.nextafter(np.asarray(x, dtype=float), np.inf)


def _grid(lo_hi: list[tuple[float, float]], pieces: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper ends (inputs x boxes) of the product of each range cut into its pieces."""
    axes = [np.linspace(lo, hi, p + 1) for (lo, hi), p in zip(lo_hi, pieces, strict=True)]
    idx = np.array(np.meshgrid(*[np.arange(p) for p in pieces], indexing="ij")).reshape(len(pieces), -1)
    lo = np.array([a[i] for a, i in zip(axes, idx, strict=True)])
    hi = np.array([a[i + 1] for a, i in zip(axes, idx, strict=True)])
    return lo, hi


def _boxes_bound(program: Program, step: Step, lo: np.ndarray, hi: np.ndarray, model: FloatModel,
                 const_err: dict[int, float], real: str) -> tuple[dict[str, np.ndarray], Any]:  # fmt: skip
    """Every output's bound on each box (an array over the boxes), and the law's propagation."""
    ny = step.ny
    # cut points are floats: widen each box by an ulp so that neighbours overlap and the boxes cover
    lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
    inputs = [Box(lo[:ny], hi[:ny]), Box(lo[ny:], hi[ny:])]
    e = _input_errors(step, lo, hi, real)
    prop = propagate(program, inputs, model, [e[:ny], e[ny:]], const_err)
    return _per_box(step, prop, inputs, e, real), prop


def _pieces(sensitivity: np.ndarray, budget: int) -> list[int]:
    """Pieces per input axis: doubling the axis of largest sensitivity per piece until the budget is spent."""
    pieces = [1] * len(sensitivity)
    while True:
        score = [s / p if s > 0 else -1.0 for s, p in zip(sensitivity, pieces, strict=True)]
        i = int(np.argmax(score))
        if score[i] <= 0 or math.prod(pieces) * 2 > budget:
            return pieces
        pieces[i] *= 2


def _sensitivity(program: Program, step: Step, lo_hi: list[tuple[float, float]], model: FloatModel,
                 const_err: dict[int, float], real: str) -> np.ndarray:  # fmt: skip
    """Per input axis: how much halving it lowers the bounds (the largest relative drop over the outputs)."""
    lo = np.array([[a] for a, _ in lo_hi])
    hi = np.array([[b] for _, b in lo_hi])
    base, _ = _boxes_bound(program, step, lo, hi, model, const_err, real)
    out = np.zeros(len(lo_hi))
    for i, (a, b) in enumerate(lo_hi):
        if not b > a:
            continue
        l2, h2 = np.repeat(lo, 2, axis=1), np.repeat(hi, 2, axis=1)
        h2[i, 0] = l2[i, 1] = 0.5 * (a + b)
        split, _ = _boxes_bound(program, step, l2, h2, model, const_err, real)
        gains = [1.0 - np.max(split[k]) / base[k][0] for k in base if base[k][0] > 0 and np.isfinite(base[k][0])]
        out[i] = max([g for g in gains if np.isfinite(g)] or [0.0])
    return out


@dataclass(frozen=True)
class BoundBasis:
    """What a round-off bound rests on (:func:`bound`): the boxes evaluated and kept, the pieces per input, the
    literals, the identity check, the representation term, the arguments libm is called with, Gappa's
    cross-check and the time taken."""

    boxes: int
    evaluated: int
    rounds: int
    pieces: dict[str, int]
    constants: tuple[LiteralReading, ...]
    identity: IdentityCheck
    representation: Representation
    libm_arguments: dict[str, tuple[float, float]]
    gappa: tuple[GappaBound, ...] | str
    seconds: float


def bound(d: Any, real: str, env: Any, boxes: int = BOXES, ulps: dict[str, float] | None = None,
          step: Step | None = None) -> tuple[dict[str, OutputError], BoundBasis]:  # fmt: skip
    """The sound bound of every output (see the module's description) and what it rests on.

    The envelope is cut into a grid (the axes that lower the bounds most cut most), then the boxes
    whose bound is within :data:`REFINE` of an output's largest are halved, round after round, until
    ``boxes`` boxes have been evaluated or the largest bounds stop falling. On each final box (they
    cover the envelope) the round-off, |C - graph with its literals' doubles exact|, and the
    representation term, |that graph - the proven law| (:func:`_representation`), are added; each
    output's bound is the largest sum, a bound of |C - proven law|.

    ``step`` is the step the C is generated from (default: the design's own); the law is the design's.

    Raises
    ------
    AccuracyError
        When a bound is not finite.
    """
    t0 = time.perf_counter()
    step = step if step is not None else build_step(d.design)
    program = Program.of(step.function)
    law = exact_step(d.design, step)
    model = model_of(real, ulps)
    const_err, table, exact_consts = constants(program, real, law_numbers(law))
    reading = _reading_errors(program, exact_consts)
    ident = identity(program, law, exact_consts, clamped=step.clamped)
    lo_hi, names = _ranges(step, env, real)
    sens = _sensitivity(program, step, lo_hi, model, const_err, real)
    pieces = _pieces(sens, max(1, boxes // 4))
    lo, hi = _grid(lo_hi, pieces)
    per, prop = _boxes_bound(program, step, lo, hi, model, const_err, real)
    arguments = libm_arguments(program, prop)  # the first grid covers the envelope: where the contract must hold
    evaluated = lo.shape[1]
    weight = np.array([s if s > 0 else 0.0 for s in sens]) + 1e-9
    span = np.array([max(b - a, 1e-300) for a, b in lo_hi])
    rounds = 0
    while evaluated < boxes:
        worst = {k: float(np.max(v)) for k, v in per.items()}
        score = np.max([per[k] / worst[k] for k in per if worst[k] > 0 and math.isfinite(worst[k])], axis=0)
        pick = np.argsort(-score)[: max(1, min(lo.shape[1], (boxes - evaluated) // 2))]
        pick = pick[score[pick] >= REFINE]
        if not len(pick):
            break
        # halve each picked box along the axis of largest sensitivity times relative width
        axis = np.argmax(weight[:, None] * (hi[:, pick] - lo[:, pick]) / span[:, None], axis=0)
        mid = 0.5 * (lo[axis, pick] + hi[axis, pick])
        l1, h1 = lo[:, pick].copy(), hi[:, pick].copy()
        l2, h2 = l1.copy(), h1.copy()
        h1[axis, np.arange(len(pick))] = mid
        l2[axis, np.arange(len(pick))] = mid
        new_lo, new_hi = np.concatenate([l1, l2], axis=1), np.concatenate([h1, h2], axis=1)
        new, _ = _boxes_bound(program, step, new_lo, new_hi, model, const_err, real)
        evaluated += new_lo.shape[1]
        keep = np.ones(lo.shape[1], dtype=bool)
        keep[pick] = False
        lo = np.concatenate([lo[:, keep], new_lo], axis=1)
        hi = np.concatenate([hi[:, keep], new_hi], axis=1)
        per = {k: np.concatenate([per[k][keep], new[k]]) for k in per}
        rounds += 1
        fell = max(1.0 - float(np.max(per[k])) / worst[k] for k in per if worst[k] > 0 and math.isfinite(worst[k]))
        if fell < 1e-3 and rounds > 3:
            break
    dominant = _dominant(program, prop, {n: i for i, n in enumerate(step.function.name_out())}, step)
    rep, rep_info = _representation(program, step, law, ident, reading, lo, hi)
    outputs = {}
    for k, v in per.items():
        b = _up(float(np.max(v + rep[k])))
        r, p = _up(float(np.max(v))), _up(float(np.max(rep[k])))
        if k.startswith("u_dac"):
            b = float(math.ceil(b)) if b > 0 else 0.0
        if not math.isfinite(b):
            what = "round-off" if not math.isfinite(r) else "representation of the law's numbers"
            raise AccuracyError(f"{d.spec.name} ({real}): the {what} of {k} is not bounded over the envelope")
        outputs[k] = OutputError(b, _unit(k), dominant=dominant.get(_source(k, step), ()), roundoff=r,
                                 representation=p)  # fmt: skip
    gappa = cross_check(program, step, lo_hi, model, real)
    info = BoundBasis(int(lo.shape[1]), int(evaluated), rounds, dict(zip(names, pieces, strict=True)), tuple(table),
                      ident, rep_info, arguments, gappa, time.perf_counter() - t0)  # fmt: skip
    return outputs, info


def libm_arguments(program: Program, prop: Any) -> dict[str, tuple[float, float]]:
    """Per libm function the step calls, the range of the arguments the C passes it (exact range widened by its error).

    The contract of :data:`LIBM_ULPS` is needed there only; tests/verify/test_libm_contract.py measures it there.
    """
    made_by = producers(program)
    out: dict[str, tuple[float, float]] = {}
    for ins in program.instructions:
        if ins.name not in LIBM or ins.name == "constpow":
            continue
        p = made_by[ins.index][0]
        r, e = prop.ranges[p], prop.errors[p]
        lo, hi = float(np.min(r.lo - e)), float(np.max(r.hi + e))
        if ins.name in out:
            lo, hi = min(lo, out[ins.name][0]), max(hi, out[ins.name][1])
        out[ins.name] = (lo, hi)
    return out


#: A box whose bound is at least this fraction of an output's largest is halved in the refinement.
REFINE = 0.7


def _unit(name: str) -> str:
    if name.startswith("u"):
        return "DAC codes"
    if name == "r1":
        return "counts"
    return f"unit of {name}"


def _source(name: str, step: Step) -> tuple[str, int]:
    """The step Function's output (and nonzero) an output's bound comes from, for its dominant shares."""
    if name.startswith("u"):
        return ("u_sat", int(name[name.index("[") + 1 : -1]) - 1 if "[" in name else 0)
    if name == "r1":
        return ("dr1", 0)
    return ("dxc", step.state_names.index(name))


def _hull(b: Box) -> tuple[float, float]:
    return float(np.min(b.lo)), float(np.max(b.hi))


def _up(x: float) -> float:
    return float(np.nextafter(x, np.inf))


def _per_box(step: Step, prop: Any, inputs: list[Box], errs: np.ndarray, real: str) -> dict[str, np.ndarray]:
    """The outputs' bounds on each box: the law's, then the Kahan update, clamp, flush, r1 and the DAC."""
    u = UNIT[real]
    ny = step.ny
    out_index = {name: i for i, name in enumerate(step.function.name_out())}
    b_sat = prop.bounds[out_index["u_sat"]]
    b_dxc = prop.bounds[out_index["dxc"]]
    dxc_r = prop.outputs[out_index["dxc"]]
    out: dict[str, np.ndarray] = {}
    names = ["u"] if step.nu == 1 else [f"u[{i + 1}]" for i in range(step.nu)]
    for i, key in enumerate(names):
        out[key] = b_sat[i]
    dac_max = float(step.u_max)
    for i, key in enumerate(names):
        out[key.replace("u", "u_dac", 1)] = b_sat[i] + 2.0**-53 * (dac_max + 0.5)  # floor(u + 0.5) in double
    X = inputs[1]
    for j, name in enumerate(step.state_names):
        # the C: d = fl(dxc - comp), t = fl(x + d), c' = fl(fl(t - x) - d); represented t - c'
        cm = errs[ny + j]
        x_mag = np.maximum(np.abs(X.lo[j]), np.abs(X.hi[j])) + cm  # the stored x = (x - comp) + comp
        e_dxc = b_dxc[j]
        dmag = np.maximum(np.abs(dxc_r.lo[j]), np.abs(dxc_r.hi[j])) + e_dxc + cm  # |dxc~ - comp|
        d_mag = dmag * (1.0 + u)  # |d|
        sum_mag = x_mag + d_mag  # |x + d|
        e = e_dxc + u * dmag + u * (1.0 + u) * d_mag + u * u * (2.0 + u) * sum_mag
        near_zero = (X.lo[j] - cm - d_mag < FLUSH) & (X.hi[j] + cm + d_mag > -FLUSH)
        e = e + np.where(near_zero, 2.0 * FLUSH, 0.0)
        if step.clamped:
            e_lo = prop.bounds[out_index["xc_lo"]][j]
            e_hi = prop.bounds[out_index["xc_hi"]][j]
            c_max = u * (1.0 + u) * (sum_mag * (1.0 + u) + d_mag)
            e = np.maximum(np.maximum(e, e_lo), e_hi) + c_max
        out[name] = _up_arr(e * (1.0 + 1e-12))
    if step.r1_tracked:
        e_dr1 = prop.bounds[out_index["dr1"]][0]
        r = prop.outputs[out_index["dr1"]]
        mag = 1.0 + np.maximum(np.abs(r.lo[0]), np.abs(r.hi[0])) + e_dr1  # |r1_frac + dr1|
        neg = r.lo[0] - e_dr1 < 0.0  # frac - floor(frac) may round for frac < 0
        out["r1"] = _up_arr((e_dr1 + u * mag + np.where(neg, u, 0.0)) * (1.0 + 1e-12))
    return out


def _dominant(program: Program, prop: Any, out_index: dict[str, int], step: Step) -> dict[tuple[str, int], tuple]:
    """The three largest shares of each output's bound, named by operation and instruction, or by input."""
    by_index = {ins.index: ins for ins in program.instructions}
    out: dict[tuple[str, int], tuple] = {}
    for name, o in out_index.items():
        for j in range(program.output_sizes[o]):
            label = []
            for k, v in prop.dominant(o, j):
                if isinstance(k, tuple):
                    what = f"y[{k[2] + 1}]" if k[1] == 0 else step.state_names[k[2]]
                    label.append(f"input {what}: {v:.3g}")
                else:
                    label.append(f"{by_index[k].name} #{k}: {v:.3g}")
            out[(name, j)] = tuple(label)
    return out


# ------------------------------------------------------------------------------------------- the measurement
def _points_exe(d: Any, step: Step, real: str) -> str:
    model = plants.get(d.spec.plant_class).model(d.spec)
    return str(build_loop(generate(step, d.spec, real, model), program="points"))


def _call(exe: str, args: list[str], data: np.ndarray, width: int) -> np.ndarray:
    res = subprocess.run([exe, *args], input=np.ascontiguousarray(data, dtype=np.float64).tobytes(),
                         capture_output=True)  # fmt: skip
    if res.returncode != 0:
        raise AccuracyError(f"the step's measurement program failed: {res.stderr.decode(errors='replace')[:200]}")
    return np.frombuffer(res.stdout, dtype=np.float64).reshape(-1, width)


def _as_c(x: np.ndarray, real: str) -> np.ndarray:
    return x.astype(np.float32).astype(np.float64) if real == "float" else x


def sample(step: Step, env: Any, real: str, n: int, seed: int = 0) -> np.ndarray:
    """``n`` random step inputs of the envelope (points.c's input records): states, compensations, r1, counts."""
    rng = np.random.default_rng(seed)
    eps = 2.0 * UNIT[real]
    cols = []
    for name in step.state_names:
        lo, hi = env.states[name]
        x = _as_c(rng.uniform(lo, hi, n), real)
        cols.append(np.clip(x, _as_c(np.array([lo]), real)[0], hi) if real == "double" else x)
    for j in range(step.nx):
        cm = 2.0 * eps * np.abs(cols[j])  # the envelope's compensation: within 2 eps |x|
        cols.append(np.clip(_as_c(rng.uniform(-1.0, 1.0, n) * cm, real), -cm, cm))
    frac = _as_c(rng.uniform(0.0, 1.0, n), real) if step.r1_tracked else np.zeros(n)
    cols.append(np.where(frac >= 1.0, 0.0, frac))
    for i in range(step.ny):
        a, b = env.position[i]
        cols.append((env.r1_int + rng.integers(a, b + 1, n)).astype(np.float64))
    cols.append(np.full(n, float(env.r1_int)))
    for i in range(step.ny):
        m = env.max_change[i]
        cols.append(rng.integers(-m, m + 1, n).astype(np.float64))
    return np.column_stack(cols)


def loop_records(d: Any, step: Step, real: str, horizon_s: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """About ``n`` steps of the nominal C loop (``real``) over ``horizon_s``: their input records and results."""
    from ..sim import c_program

    exe = str(c_program(d.design, real, "loop"))
    res = subprocess.run([exe, "--t-end", repr(float(horizon_s)), "--every", "1", "--binary"], capture_output=True)
    if res.returncode != 0:
        raise AccuracyError(f"the C loop failed: {res.stderr.decode(errors='replace')[:200]}")
    header, _, body = res.stdout.partition(b"\n")
    names = header.decode().split(",")
    data = np.frombuffer(body, dtype=np.float64).reshape(-1, len(names))
    cols = ["counts"] if step.ny == 1 else [f"counts_{i + 1}" for i in range(step.ny)]
    counts = np.column_stack([data[:, names.index(c)] for c in cols])
    del data, body
    every = max(1, len(counts) // max(n, 1))
    width_in = 2 * step.nx + 2 + 2 * step.ny
    both = _call(_points_exe(d, step, real), ["sequence", str(every)], counts, width_in + 2 * step.nu + 2 * step.nx + 3)
    return both[:, :width_in], both[:, width_in:]


def _exact_law(law: ExactStep, step: Step):  # noqa: ANN202 - a compiled function
    outs = [*law.outputs["u_sat"], *law.outputs["dxc"], *law.outputs["dr1"]]
    if step.clamped:
        outs += [*law.outputs["xc_lo"], *law.outputs["xc_hi"]]
    return compile_sympy(law.inputs, outs)


def errors_at(step: Step, law: ExactStep, records: np.ndarray, results: np.ndarray,
              f: Any = None) -> dict[str, np.ndarray]:  # fmt: skip
    """|C - exact law| of every output at each record (the exact law in Arb at 160 bits)."""
    import flint

    from ..proof import PRECISION

    f = f if f is not None else _exact_law(law, step)
    nx, ny, nu = step.nx, step.ny, step.nu
    n = len(records)
    names = ["u"] if nu == 1 else [f"u[{i + 1}]" for i in range(nu)]
    dacs = ["u_dac"] if nu == 1 else [f"u_dac[{i + 1}]" for i in range(nu)]
    out = {k: np.zeros(n) for k in [*names, *dacs, *step.state_names, *(["r1"] if step.r1_tracked else [])]}
    old = flint.ctx.prec
    flint.ctx.prec = PRECISION
    arb = flint.arb
    try:
        for p in range(n):
            rec, res = records[p], results[p]
            xc = [arb(float(v)) for v in rec[:nx]]
            comp = [arb(float(v)) for v in rec[nx : 2 * nx]]
            frac = arb(float(rec[2 * nx]))
            pos = rec[2 * nx + 1 : 2 * nx + 1 + ny]
            r1_int = int(rec[2 * nx + 1 + ny])
            change = rec[2 * nx + 2 + ny : 2 * nx + 2 + 2 * ny]
            after = [int(a) + int(c) for a, c in zip(pos, change, strict=True)]
            if step.r1_tracked:
                y = [arb(after[0] - r1_int) - frac]
            else:
                y = [arb(v) for v in after]
            X = [a - b for a, b in zip(xc, comp, strict=True)]
            vals = f(*y, *X)
            usat, dxc, dr1 = vals[:nu], vals[nu : nu + nx], vals[nu + nx]
            for i in range(nu):
                c = float(res[i])
                out[names[i]][p] = float(abs(arb(c) - usat[i]).upper())
                code_c = math.floor(c + 0.5)
                code_e = math.floor(float((usat[i] + arb(0.5)).mid()))
                out[dacs[i]][p] = abs(code_c - code_e)
            xn = res[2 * nu : 2 * nu + nx]
            cn = res[2 * nu + nx : 2 * nu + 2 * nx]
            for j, name in enumerate(step.state_names):
                nxt = X[j] + dxc[j]
                if step.clamped:
                    lo_, hi_ = vals[nu + nx + 1 + j], vals[nu + 2 * nx + 1 + j]
                    nxt = lo_ if nxt < lo_ else hi_ if nxt > hi_ else nxt
                got = arb(float(xn[j])) - arb(float(cn[j]))
                out[name][p] = float(abs(got - nxt).upper())
            if step.r1_tracked:
                got = arb(int(res[2 * nu + 2 * nx])) + arb(float(res[2 * nu + 2 * nx + 1]))
                want = arb(r1_int) + frac + dr1
                out["r1"][p] = float(abs(got - want).upper())
    finally:
        flint.ctx.prec = old
    return out


def measure(d: Any, real: str, env: Any, points: int = POINTS, loop_points: int = LOOP_POINTS,
            seed: int = 0, step: Step | None = None) -> tuple[dict[str, float], dict[str, int], float]:  # fmt: skip
    """The largest |C - exact law| of each output at ``points`` envelope points and ``loop_points`` loop steps.

    ``step``: the step whose C is measured (default the design's own), against the design's law.
    """
    t0 = time.perf_counter()
    own = build_step(d.design)
    law = exact_step(d.design, own)
    step = step if step is not None else own
    f = _exact_law(law, step)
    worst: dict[str, float] = {}
    counts = {"envelope": 0, "loop": 0}
    batches = []
    if points:
        rec = sample(step, env, real, points, seed)
        res = _call(_points_exe(d, step, real), ["points"], rec, 2 * step.nu + 2 * step.nx + 3)
        batches.append(("envelope", rec, res))
    if loop_points:
        rec, res = loop_records(d, step, real, env.horizon_s, loop_points)
        batches.append(("loop", rec, res))
    for which, rec, res in batches:
        ok = res[:, -1] == 0.0  # a faulted step (none expected inside the envelope) says nothing of round-off
        if not np.all(ok):
            raise AccuracyError(f"{d.spec.name} ({real}): the step faulted at {int(np.sum(~ok))} {which} point(s)")
        errs = errors_at(step, law, rec, res, f)
        counts[which] = len(rec)
        for k, v in errs.items():
            worst[k] = max(worst.get(k, 0.0), float(np.max(v)) if len(v) else 0.0)
    return worst, counts, time.perf_counter() - t0


def roundoff(d: Any, real: str, env: Any, boxes: int = BOXES, points: int = POINTS,
             loop_points: int = LOOP_POINTS, ulps: dict[str, float] | None = None,
             step: Step | None = None) -> Roundoff:  # fmt: skip
    """The bound of every output beside its measured maximum (``points = loop_points = 0``: the bound only).

    ``step``: the step the C is generated from (default the design's; the loop is measured for that one only).
    """
    outputs, info = bound(d, real, env, boxes, ulps, step)
    seconds = {"bound": info.seconds}
    counts = {"envelope": 0, "loop": 0}
    if points or loop_points:
        worst, counts, secs = measure(d, real, env, points, 0 if step is not None else loop_points, step=step)
        seconds["measure"] = secs
        outputs = {k: replace(o, measured=worst.get(k)) for k, o in outputs.items()}
    return Roundoff(d.spec.name, real, outputs, info.boxes, info.constants, info.identity,
                    seconds, counts, ASSUMPTIONS, dict(LIBM_ULPS if ulps is None else ulps),
                    info.libm_arguments, info.gappa)  # fmt: skip


__all__ = [
    "ASSUMPTIONS",
    "LIBM_ULPS",
    "AccuracyError",
    "BoundBasis",
    "OutputError",
    "Roundoff",
    "bound",
    "measure",
    "roundoff",
]
