"""The law in integers: the step's instruction list lowered to fixed-point operations, formats and errors proven.

:func:`lower` walks the decoded instructions of the step's SX Function
(:class:`adaptive_of.proof.enclosure.Program`: the statements CasADi's C writes) and gives every
value a Q format (a 32-bit word and a number of fraction bits) from its proven range over the
input boxes: the enclosure of the exact value (:func:`adaptive_of.proof.enclosure.ranges`)
widened by the enclosure of the fixed-point error carried so far. Each instruction becomes one
integer kernel of :mod:`fixed_ops`: products exact for short constants, else three-product high
parts, then rounding shifts; sums aligned by rounding shifts; each elementary function a
:class:`adaptive_of.codegen.elementary.Table`; a division by a constant a product with its
reciprocal. Constants are folded into the operations that use them, in the format each needs.

The error analysis runs alongside, in interval arithmetic on the quantisation steps: for each
value, ``E`` encloses ``fixed - exact`` for every input in a box, from its operands' ``E`` and
ranges and the kernel's own rounding interval. It runs on the whole envelope (box 0: the formats,
what Eva sees) and on a cover of sub-boxes (tighter bounds: each output's bound is the largest over
the cover, intersected with box 0's). A value whose range needs more than the word's integer bits
is refused, naming the instruction, its expression and its range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..core.errors import AdaptiveOfError
from ..proof.enclosure import BINARY, Box, Program, ranges
from . import elementary, fixed_ops

_add, _sub, _mul = BINARY["add"], BINARY["sub"], BINARY["mul"]
MARGIN = 2.0**-16  # relative headroom of every format over its proven range
MAX_FRAC = 62
#: Function targets: the largest table error, in units of the function's output format (2^8 LSB).
TABLE_SLACK_BITS = 8


class FixedPointError(AdaptiveOfError):
    """The law cannot be carried out in the fixed-point words asked (a range too wide, an operation without a kernel).

    Parameters
    ----------
    node : str
        The instruction and its expression.
    value_range : tuple of float or None
        The proven range that does not fit.
    """

    def __init__(self, message: str, node: str = "", value_range: tuple[float, float] | None = None):
        self.node = node
        self.value_range = value_range
        super().__init__(message)


@dataclass(frozen=True)
class Term:
    """One term of a sum: ``sign * rshift(a, shift)`` (rounded half up, or floored where that could overflow)."""

    slot: int
    sign: int
    shift: int
    floor: bool = False


@dataclass(frozen=True)
class Node:
    """One integer operation of the law: the C statement ``a<slot> = ...`` of instruction ``index``.

    ``kind`` and its fields:

    - ``input``: ``arg = (k, j)``, the j-th entry of input k;
    - ``lin``: ``terms`` plus the constant ``const`` (raw, in this node's format);
    - ``mulhi``: ``mulhi32(a, b)`` (``b`` a slot, or the constant ``const`` when ``args`` has one slot),
      then ``rshift(., shift)``;
    - ``sqhi``: ``sqhi32(a)`` then ``rshift(., shift)``;
    - ``mulc``: ``round(a * const / 2^shift)``, exactly, ``|const| < 2^15``;
    - ``abs``; ``min`` and ``max``: of the ``terms`` (aligned), or of one term and ``const``;
    - ``func``: ``table(rshift(a, shift))`` then clamped to ``clamp``.
    """

    index: int
    kind: str
    slot: int
    frac: int
    raw: tuple[int, int]
    args: tuple[int, ...] = ()
    terms: tuple[Term, ...] = ()
    const: int = 0
    shift: int = 0
    table: str = ""
    clamp: tuple[int, int] | None = None
    arg: tuple[int, int] = (0, 0)
    text: str = ""


@dataclass(frozen=True)
class Value:
    """What a slot holds during the walk: a variable (a node's result) or a constant (exact real ``value``)."""

    frac: int = 0
    raw: tuple[int, int] = (0, 0)
    X: Box | None = None  # the exact value's enclosure, per box
    E: Box | None = None  # fixed - exact, per box
    const: float | None = None
    node: int = -1  # index of the producing node in the law's list


@dataclass(frozen=True)
class Output:
    """One nonzero of one output: a slot read after ``after`` nodes, or a constant raw value; its format and error."""

    slot: int | None
    const: int
    frac: int
    raw: tuple[int, int]
    error: tuple[float, float]  # proven enclosure of fixed - exact over the envelope
    value_range: tuple[float, float]  # the exact value's enclosure over the envelope
    after: int  # number of nodes evaluated before it is read


@dataclass(frozen=True, eq=False)
class FixedLaw:
    """The law as integer operations: nodes in order, the formats of its inputs and outputs, its tables."""

    name: str
    word: int
    input_fracs: tuple[tuple[int, ...], ...]
    nodes: tuple[Node, ...]
    outputs: tuple[tuple[Output | None, ...], ...]
    tables: dict[str, elementary.Table] = field(default_factory=dict)
    n_slots: int = 0

    def output_error(self, k: int) -> list[float]:
        """Per nonzero of output k, the largest |fixed - exact| proven over the envelope (0 for a structural zero)."""
        return [0.0 if o is None else max(-o.error[0], o.error[1], 0.0) for o in self.outputs[k]]

    def evaluate(self, inputs: Sequence[Sequence[Any]]) -> list[list[Any]]:
        """The twin: every output's raw value from the inputs' raw values (ints, or int64 arrays of one shape).

        The operations are those of the generated C, in its order, on the same integers.
        """
        return evaluate(self, inputs)


# ----------------------------------------------------------------------------------- formats
def frac_for(magnitude: float, word: int) -> int:
    """Fraction bits of the finest signed ``word``-bit format holding every value of at most ``magnitude``."""
    if not magnitude > 0.0:
        return MAX_FRAC
    e = math.floor(math.log2(magnitude)) + 1  # 2^e > magnitude
    return min(MAX_FRAC, word - 1 - e)


def _raw_range(lo: float, hi: float, frac: int) -> tuple[int, int]:
    """The integers a value in [lo, hi] can be held as in Q frac after rounding (one unit outward)."""
    s = 2.0**frac
    return math.floor(lo * s) - 1, math.ceil(hi * s) + 1


def _hull(b: Box) -> tuple[float, float]:
    return float(np.min(b.lo)), float(np.max(b.hi))


def _point(v: float, shape: tuple[int, ...]) -> Box:
    return Box.of(np.full(shape, v))


def _interval(lo: float, hi: float, shape: tuple[int, ...]) -> Box:
    return Box.of(np.full(shape, lo), np.full(shape, hi))


def _scale(b: Box, s: float) -> Box:
    lo, hi = b.lo * s, b.hi * s
    return Box(np.minimum(lo, hi), np.maximum(lo, hi))


def _neg(b: Box) -> Box:
    return Box(-b.hi, -b.lo)


def _round_err(kernel: str, lsb: float, shape: tuple[int, ...]) -> Box:
    """The interval of ``result - exact`` of a kernel whose result has last place ``lsb``."""
    lo, hi = fixed_ops.ERRORS[kernel]
    return _interval(-hi * lsb, -lo * lsb, shape)


def _union(a: Box, b: Box) -> Box:
    return Box(np.minimum(a.lo, b.lo), np.maximum(a.hi, b.hi))


def _magnitude(b: Box) -> float:
    return float(np.max(np.maximum(np.abs(b.lo), np.abs(b.hi))))


# ----------------------------------------------------------------------------------- the walk
@dataclass
class _Walk:
    program: Program
    word: int
    X: dict[int, Box]
    shape: tuple[int, ...]
    texts: list[str]
    tables: dict[str, elementary.Table]
    arg_ranges: dict[str, list[tuple[int, int, int]]]  # function -> (frac, lo, hi) of each call's argument
    slots: dict[int, Value] = field(default_factory=dict)
    nodes: list[Node] = field(default_factory=list)

    @property
    def int_max(self) -> int:
        return (1 << (self.word - 1)) - 1

    # --- helpers -----------------------------------------------------------------------
    def refuse(self, index: int, why: str, rng: tuple[float, float] | None = None) -> FixedPointError:
        text = self.texts[index] if index < len(self.texts) else ""
        where = f"instruction {index} ({self.program.instructions[index].name}{': ' + text if text else ''})"
        return FixedPointError(f"the q{self.word - 1} law cannot hold {where}: {why}", where, rng)

    def fmt(self, index: int, X: Box, E: Box) -> tuple[int, tuple[int, int]]:
        """The format of a value from its fixed range X + E over the envelope (box 0)."""
        V = _add(X, E)
        lo, hi = float(V.lo[0]), float(V.hi[0])
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise self.refuse(index, f"its range is not bounded ([{lo:.6g}, {hi:.6g}])", (lo, hi))
        m = max(abs(lo), abs(hi))
        f = frac_for(m * (1.0 + MARGIN) + 2.0**-MAX_FRAC, self.word)
        if f < 0:
            raise self.refuse(
                index,
                f"its proven range [{lo:.6g}, {hi:.6g}] needs {self.word - f} bits, more than the {self.word}-bit word",
                (lo, hi),
            )
        # a few units for the rounding of this very operation
        while True:
            raw = _raw_range(lo, hi, f)
            if max(-raw[0], raw[1]) + 4 <= self.int_max:
                return f, raw
            f -= 1

    def var(self, slot: int) -> Value:
        return self.slots[slot]

    def emit(self, ins: Any, kind: str, X: Box, E: Box, frac: int, **kw: Any) -> None:
        raw = _raw_range(float(_add(X, E).lo[0]), float(_add(X, E).hi[0]), frac)
        if max(-raw[0], raw[1]) > self.int_max:
            raise self.refuse(ins.index, f"its range overflows Q{frac} in {self.word} bits", _hull(_add(X, E)))
        node = Node(ins.index, kind, ins.out[0], frac, raw, text=self.texts[ins.index], **kw)
        self.nodes.append(node)
        self.slots[ins.out[0]] = Value(frac, raw, X, E, None, len(self.nodes) - 1)

    def align_term(self, v: Value, slot: int, sign: int, frac: int) -> tuple[Term, Box]:
        """A term moving ``v`` to Q frac and the error it adds (rounded; floored where rounding could overflow)."""
        shift = v.frac - frac
        if shift <= 0:
            return Term(slot, sign, shift), _point(0.0, self.shape)
        if shift >= self.word + 1:
            # beyond the word: the term rounds to 0 or -1: kept (exact semantics), its error the value
            pass
        floor = max(-v.raw[0], v.raw[1]) + (1 << (shift - 1)) > self.int_max
        kernel = "floor" if floor else "round"
        return Term(slot, sign, shift, floor), _round_err(kernel, 2.0**-frac, self.shape)

    # --- operations ---------------------------------------------------------------------
    def lin(self, ins: Any, parts: list[tuple[int, int]], const: float) -> None:
        """sign_a a + sign_b b + const, with a, b slots (variables or constants)."""
        X = self.X[ins.index]
        E = _point(0.0, self.shape)
        c = const
        var_parts = []
        for slot, sign in parts:
            v = self.var(slot)
            if v.const is not None:
                c += sign * v.const
            else:
                var_parts.append((slot, sign, v))
                E = _add(E, v.E if sign > 0 else _neg(v.E))
        if not var_parts:
            self.slots[ins.out[0]] = Value(const=c)
            return
        frac, _ = self.fmt(ins.index, X, _add(E, _interval(-4.0 * 2.0**-MAX_FRAC, 4.0 * 2.0**-MAX_FRAC, self.shape)))
        # every operand must fit the word in the format of the sum (1 - cos x: the sum is small, the terms are not)
        for _, _, v in var_parts:
            frac = min(frac, frac_for((max(-v.raw[0], v.raw[1]) + 2) * 2.0**-v.frac * (1 + MARGIN), self.word))
        if c != 0.0:
            frac = min(frac, frac_for(abs(c) * (1 + MARGIN) + 2.0**-MAX_FRAC, self.word))
        for _ in range(4):  # the rounding of the terms may need one bit more
            terms, err = [], E
            for slot, sign, v in var_parts:
                t, e = self.align_term(v, slot, sign, frac)
                terms.append(t)
                err = _add(err, e)
            craw = int(round(c * 2.0**frac))
            err = _add(err, _point(craw * 2.0**-frac - c, self.shape))
            f2, _ = self.fmt(ins.index, X, err)
            if f2 >= frac:
                break
            frac = f2
        self.emit(ins, "lin", X, err, frac, terms=tuple(terms), const=craw, args=tuple(t.slot for t in terms))

    def mul(self, ins: Any) -> None:
        a, b = ins.args
        va, vb = self.var(a), self.var(b)
        X = self.X[ins.index]
        if va.const is not None and vb.const is not None:
            self.slots[ins.out[0]] = Value(const=va.const * vb.const)
            return
        if va.const is not None:
            a, b, va, vb = b, a, vb, va
        if vb.const is not None:
            self.mul_const(ins, a, va, vb.const, X)
            return
        if a == b:
            self.square(ins, a, va, X)
            return
        E = _add(_add(_mul(va.X, vb.E), _mul(vb.X, va.E)), _mul(va.E, vb.E))
        mid = va.frac + vb.frac - 32  # mulhi32's result format
        E = _add(E, _round_err("mulhi32", 2.0**-mid, self.shape))
        frac, _ = self.fmt(ins.index, X, E)
        shift = mid - frac
        if shift < 0:  # the high part is coarser than the range allows: keep the high part's format
            shift, frac = 0, mid
        if shift > 0:
            E = _add(E, _round_err("round", 2.0**-frac, self.shape))
        self.emit(ins, "mulhi", X, E, frac, args=(a, b), shift=shift)

    def square(self, ins: Any, a: int, va: Value, X: Box) -> None:
        E = _add(_scale(_mul(va.X, va.E), 2.0), _mul(va.E, va.E))
        mid = 2 * va.frac - 32
        E = _add(E, _round_err("sqhi32", 2.0**-mid, self.shape))
        frac, _ = self.fmt(ins.index, X, E)
        shift = mid - frac
        if shift < 0:
            shift, frac = 0, mid
        if shift > 0:
            E = _add(E, _round_err("round", 2.0**-frac, self.shape))
        self.emit(ins, "sqhi", X, E, frac, args=(a,), shift=shift)

    def mul_const(self, ins: Any, a: int, va: Value, c: float, X: Box) -> None:
        if c == 0.0:
            self.slots[ins.out[0]] = Value(const=0.0)
            return
        m, q = _short(c, 15)
        if m is not None and abs(m) == 1:  # a power of two: a sign and a shift
            self.lin_scaled(ins, a, va, m, q, X)
            return
        E0 = _scale(va.E, c)
        if m is not None:  # exactly m 2^-q with |m| < 2^15: the exact product, rounded once
            pfrac = va.frac + q
            frac, _ = self.fmt(ins.index, X, _add(E0, _round_err("round", 2.0 ** -min(pfrac, MAX_FRAC), self.shape)))
            shift = pfrac - frac
            E = E0 if shift <= 0 else _add(E0, _round_err("round", 2.0**-frac, self.shape))
            self.emit(ins, "mulc", X, E, frac, args=(a,), const=m, shift=shift)
            return
        # a long constant: C 2^-fc with |C| < 2^(word-1), rounded once
        fc = frac_for(abs(c) * (1 + 2.0**-40), self.word)
        C = int(round(c * 2.0**fc))
        Ec = _point(C * 2.0**-fc - c, self.shape)
        E = _add(E0, _mul(_add(va.X, va.E), Ec))  # (x + Ex)(c + Ec) - x c = c Ex + (x + Ex) Ec
        mid = va.frac + fc - 32
        E = _add(E, _round_err("mulhi32", 2.0**-mid, self.shape))
        frac, _ = self.fmt(ins.index, X, E)
        shift = mid - frac
        if shift < 0:
            shift, frac = 0, mid
        if shift > 0:
            E = _add(E, _round_err("round", 2.0**-frac, self.shape))
        self.emit(ins, "mulhi", X, E, frac, args=(a,), const=C, shift=shift)

    def lin_scaled(self, ins: Any, a: int, va: Value, sign: int, q: int, X: Box) -> None:
        """``sign 2^-q a``: a format change (exact) when the range allows, else a rounding shift."""
        E = _scale(va.E, sign * 2.0**-q)
        frac = va.frac + q
        f2, _ = self.fmt(ins.index, X, E)
        if f2 >= frac:  # the same integer, read in another format
            self.emit(ins, "lin", X, E, frac, terms=(Term(a, sign, 0),), args=(a,))
            return
        term, e = self.align_term(va, a, sign, f2 - q)
        self.emit(ins, "lin", X, _add(E, _scale(e, 2.0**-q)), f2, terms=(term,), args=(a,))

    def minmax(self, ins: Any, kind: str) -> None:
        a, b = ins.args
        va, vb = self.var(a), self.var(b)
        X = self.X[ins.index]
        if va.const is not None and vb.const is not None:
            self.slots[ins.out[0]] = Value(const=min(va.const, vb.const) if kind == "min" else max(va.const, vb.const))
            return
        if va.const is not None:
            a, b, va, vb = b, a, vb, va
        if vb.const is not None:
            frac = va.frac
            craw = int(round(vb.const * 2.0**frac))
            if abs(craw) > self.int_max:  # a bound beyond the word: the value is always on one side of it
                craw = self.int_max if craw > 0 else -self.int_max
            ec = _point(craw * 2.0**-frac - vb.const, self.shape)
            E = _union(va.E, ec)  # 1-Lipschitz in the sup norm
            self.emit(ins, kind, X, E, frac, terms=(Term(a, 1, 0),), const=craw, args=(a,))
            return
        frac = min(va.frac, vb.frac)
        ta, ea = self.align_term(va, a, 1, frac)
        tb, eb = self.align_term(vb, b, 1, frac)
        E = _union(_add(va.E, ea), _add(vb.E, eb))
        self.emit(ins, kind, X, E, frac, terms=(ta, tb), args=(a, b))

    def absolute(self, ins: Any) -> None:
        (a,) = ins.args
        va = self.var(a)
        X = self.X[ins.index]
        if va.const is not None:
            self.slots[ins.out[0]] = Value(const=abs(va.const))
            return
        m = np.maximum(np.abs(va.E.lo), np.abs(va.E.hi))
        self.emit(ins, "abs", X, Box(-m, m), va.frac, args=(a,))

    def function(self, ins: Any, name: str, a: int) -> None:
        va = self.var(a)
        X = self.X[ins.index]
        if va.const is not None:
            self.slots[ins.out[0]] = Value(const=float(_const_value(name, va.const)))
            return
        V = _add(va.X, va.E)
        lo, hi = va.raw
        self.arg_ranges.setdefault(name, []).append((va.frac, lo, hi))
        table = self.tables.get(name)
        if table is None:  # the first pass: a table for this call alone (its argument's range)
            table = _table(name, self.word, va.frac, lo, hi)
        shift = va.frac - table.x_frac
        e_arg = _point(0.0, self.shape)
        if shift > 0:
            e_arg = _round_err("round", 2.0**-table.x_frac, self.shape)
        elif shift < 0:
            shift = 0  # a table finer than the argument: never built (the shared table takes the coarsest)
        # f(x + Ex + Ea) - f(x) = f'(xi) (Ex + Ea): the slope over the hull of exact and fixed arguments
        H = _union(va.X, _add(V, e_arg))
        slo = np.empty_like(H.lo)
        shi = np.empty_like(H.hi)
        for k in np.ndindex(H.lo.shape):
            slo[k], shi[k] = elementary.slope(name, float(H.lo[k]), float(H.hi[k]))
        E = _mul(Box(slo, shi), _add(va.E, e_arg))
        eps = table.approx_error + table.tail_error + horner_error(table)
        E = _add(E, _interval(-eps, eps, self.shape))
        frac = table.coeff_frac[0]
        f_lo, f_hi = table.f_range
        clamp = (math.floor((f_lo - eps) * 2.0**frac) - 1, math.ceil((f_hi + eps) * 2.0**frac) + 1)
        # the table's value lies in f_range +- eps: the clamp never acts, and bounds the value for the next nodes
        Xc = Box(np.maximum(X.lo, f_lo), np.minimum(X.hi, f_hi))
        self.emit(ins, "func", Xc, E, frac, args=(a,), shift=shift, table=name, clamp=clamp)
        raw = self.nodes[-1].raw
        self.nodes[-1] = _replace_raw(self.nodes[-1], (max(raw[0], clamp[0]), min(raw[1], clamp[1])))


def _replace_raw(node: Node, raw: tuple[int, int]) -> Node:
    from dataclasses import replace

    return replace(node, raw=raw)


def _short(c: float, bits: int) -> tuple[int | None, int]:
    """``(m, q)`` with ``c = m 2^-q`` exactly and ``|m| < 2^bits`` (m odd), or ``(None, 0)``."""
    if not math.isfinite(c) or c == 0.0:
        return None, 0
    mant, exp = math.frexp(c)  # c = mant 2^exp, 0.5 <= |mant| < 1
    m = int(mant * 2**53)
    e = exp - 53
    while m % 2 == 0:
        m //= 2
        e += 1
    if abs(m) >= 1 << bits:
        return None, 0
    return m, -e


def _const_value(name: str, x: float) -> float:
    """A function of a constant (CasADi folds these when it builds a graph; kept for completeness), in double."""
    return float(_NUMPY_CONST[name](x))


_NUMPY_CONST = {
    "exp": np.exp,
    "expm1": np.expm1,
    "log": np.log,
    "log1p": np.log1p,
    "sqrt": np.sqrt,
    "tanh": np.tanh,
    "sin": np.sin,
    "cos": np.cos,
    "atan": np.arctan,
    "sinh": np.sinh,
    "cosh": np.cosh,
    "inv": lambda v: 1.0 / v,
}


def horner_error(t: elementary.Table) -> float:
    """A bound of the integer evaluation's rounding (beyond the polynomial's own error), in the function's unit."""
    total = 0.0
    for j in range(t.degree - 1, -1, -1):
        # a_j = rshift(mulhi(a_(j+1), u), s_j) + c_j: the product's rounding (in a_(j+1)'s unit when s_j = 0)
        # and the shift's; each later multiplied by |u|^j <= 2^-j
        lsb_prod = 2.0 ** -(t.coeff_frac[j + 1] + t.u_frac - t.word)
        mul_err = max(abs(v) for v in fixed_ops.ERRORS["mulhi32"]) * lsb_prod
        shift_err = 0.5 * 2.0 ** -t.coeff_frac[j] if t.coeff_frac[j + 1] + t.u_frac - t.word > t.coeff_frac[j] else 0.0
        total += (mul_err + shift_err) * 2.0**-j
    return float(np.nextafter(total * (1 + 2.0**-30), math.inf))


def _table(name: str, word: int, frac: int, lo: int, hi: int) -> elementary.Table:
    """The table of one function over a raw argument range, its target from the output's format."""
    x_lo, x_hi = lo * 2.0**-frac, hi * 2.0**-frac
    # the output's scale, for the target's units: the function's magnitude over the range (sampled: a scale only)
    with np.errstate(all="ignore"):
        f_mag = float(np.nanmax(np.abs(_NUMPY_CONST[name](np.clip(np.linspace(x_lo, x_hi, 257), -700, 700)))))
    out_frac = frac_for(max(f_mag, 2.0**-30) * 1.5, word)
    target = 2.0 ** -(out_frac - TABLE_SLACK_BITS)
    return elementary.build_table(name, word, frac, lo, hi, target)


# ----------------------------------------------------------------------------------- lowering
_FUNCS = {"exp", "expm1", "log", "log1p", "sqrt", "tanh", "sin", "cos", "atan", "sinh", "cosh"}


def expressions(f: ca.Function, names: Sequence[Sequence[str]]) -> list[str]:
    """A short text of each instruction's value in terms of the inputs (for messages and the C comments)."""
    syms = [[ca.SX.sym(n) for n in row] for row in names]
    work: dict[int, ca.SX] = {}
    out = []
    unary = {
        "neg": lambda a: -a,
        "sq": lambda a: a * a,
        "twice": lambda a: 2 * a,
        "fabs": ca.fabs,
        "inv": lambda a: 1 / a,
        "assign": lambda a: a,
        "sign": ca.sign,
        **{n: getattr(ca, n) for n in _FUNCS},
    }
    binary = {
        "add": lambda a, b: a + b,
        "sub": lambda a, b: a - b,
        "mul": lambda a, b: a * b,
        "div": lambda a, b: a / b,
        "fmin": ca.fmin,
        "fmax": ca.fmax,
    }
    prog = Program.of(f)
    for ins in prog.instructions:
        text = ""
        if ins.name == "input":
            work[ins.out[0]] = syms[ins.args[0]][ins.args[1]]
        elif ins.name == "const":
            work[ins.out[0]] = ca.SX(ins.const)
        elif ins.name == "output":
            pass
        elif ins.name in binary and all(a in work for a in ins.args):
            work[ins.out[0]] = binary[ins.name](work[ins.args[0]], work[ins.args[1]])
        elif ins.name in unary and ins.args[0] in work:
            work[ins.out[0]] = unary[ins.name](work[ins.args[0]])
        else:  # an operation the messages need not spell out: a name of its own
            work[ins.out[0]] = ca.SX.sym(f"{ins.name}_{ins.index}")
        if ins.name not in ("output",) and ins.out[0] in work and ins.name not in ("input", "const"):
            text = str(work[ins.out[0]])
            if len(text) > 72:
                text = text[:69] + "..."
        out.append(text)
    return out


def lower(
    f: ca.Function,
    boxes: Sequence[Box],
    input_fracs: Sequence[Sequence[int]],
    input_errors: Sequence[Box],
    word: int = 32,
    names: Sequence[Sequence[str]] | None = None,
    skip_outputs: Sequence[int] = (),
) -> FixedLaw:
    """The law of ``f`` in ``word``-bit integers over the input boxes.

    Parameters
    ----------
    f : casadi.Function
        The step's SX Function.
    boxes : sequence of Box
        One per input (first axis its nonzeros, then one entry per box: box 0 the whole envelope,
        the others a cover of it).
    input_fracs : sequence of sequence of int
        Each input nonzero's Q format (fraction bits).
    input_errors : sequence of Box
        Each input's ``fixed - exact`` enclosure (shaped as ``boxes``).
    word : {32}
        The word length (q31; the kernels are those of 32-bit words).
    names : sequence of sequence of str, optional
        The inputs' names, for the messages (``y_1``, ``theta_hat_2``, ...).
    skip_outputs : sequence of int
        Outputs not computed (``xc_lo``, ``xc_hi`` without projection).

    Raises
    ------
    FixedPointError
        When a value does not fit the word or an operation has no integer kernel.
    """
    if word != 32:
        raise ValueError(f"the integer kernels are those of 32-bit words, not {word}")
    program = Program.of(f)
    shape = boxes[0].lo.shape[1:]
    X = ranges(program, boxes)
    names = names or [[f"{f.name_in(k)}_{j + 1}" for j in range(f.nnz_in(k))] for k in range(f.n_in())]
    texts = expressions(f, names)
    tables: dict[str, elementary.Table] = {}
    law = None
    for _ in range(6):
        walk = _Walk(program, word, X, shape, texts, tables, {})
        law = _walk(walk, f, boxes, input_fracs, input_errors, skip_outputs)
        wanted = _shared_tables(walk, word)
        if all(n in tables and _covers(tables[n], fr, lo, hi) for n, (fr, lo, hi) in wanted.items()):
            return law
        # the next pass with one table per function over the union of its calls' ranges (widened a little)
        tables = {}
        for n, (fr, lo, hi) in wanted.items():
            pad = 16 + (hi - lo) // 4096  # room for the next pass's ranges, which move by rounding errors only
            tables[n] = _table(n, word, fr, lo - pad, hi + pad)
    raise FixedPointError(f"the tables of {f.name()} did not settle")


def _covers(t: elementary.Table, frac: int, lo: int, hi: int) -> bool:
    """Does table ``t`` take every argument of [lo, hi] (Q frac) without a clamp it did not prove?"""
    return t.x_frac == frac and t.domain[0] <= lo and hi <= t.domain[1]


def _shared_tables(walk: _Walk, word: int) -> dict[str, tuple[int, int, int]]:
    """Per function, the coarsest argument format of its calls and the union of their raw ranges in it."""
    out = {}
    for name, calls in walk.arg_ranges.items():
        fr = min(c[0] for c in calls)
        lo = min(c[1] >> (c[0] - fr) for c in calls)
        hi = max(-((-c[2]) >> (c[0] - fr)) for c in calls)
        out[name] = (fr, lo, hi)
    return out


def _walk(
    walk: _Walk,
    f: ca.Function,
    boxes: Sequence[Box],
    input_fracs: Sequence[Sequence[int]],
    input_errors: Sequence[Box],
    skip_outputs: Sequence[int],
) -> FixedLaw:
    program = walk.program
    outputs: list[list[Output | None]] = [[None] * f.nnz_out(k) for k in range(f.n_out())]
    for ins in program.instructions:
        name = ins.name
        if name == "input":
            k, j = ins.args
            frac = input_fracs[k][j]
            Xb = Box(boxes[k].lo[j], boxes[k].hi[j])
            Eb = Box(input_errors[k].lo[j], input_errors[k].hi[j])
            raw = _raw_range(float(_add(Xb, Eb).lo[0]), float(_add(Xb, Eb).hi[0]), frac)
            walk.nodes.append(Node(ins.index, "input", ins.out[0], frac, raw, arg=(k, j), text=f"input {k}[{j}]"))
            walk.slots[ins.out[0]] = Value(frac, raw, Xb, Eb, None, len(walk.nodes) - 1)
        elif name == "const":
            walk.slots[ins.out[0]] = Value(const=float(ins.const))
        elif name == "output":
            k, j = ins.out
            if k in skip_outputs:
                continue
            v = walk.var(ins.args[0])
            if v.const is not None:
                fr = frac_for(abs(v.const) * (1 + MARGIN), walk.word)
                if fr < 0:
                    raise walk.refuse(ins.index, f"the constant output {v.const:.6g} does not fit", (v.const, v.const))
                c = int(round(v.const * 2.0**fr))
                e = c * 2.0**-fr - v.const
                outputs[k][j] = Output(None, c, fr, (c, c), (e, e), (v.const, v.const), len(walk.nodes))
            else:
                err = _output_error(v.E)
                outputs[k][j] = Output(ins.args[0], 0, v.frac, v.raw, err, (float(v.X.lo[0]), float(v.X.hi[0])),
                                       len(walk.nodes))  # fmt: skip
        elif name in ("add", "sub"):
            a, b = ins.args
            walk.lin(ins, [(a, 1), (b, 1 if name == "add" else -1)], 0.0)
        elif name == "neg":
            walk.lin(ins, [(ins.args[0], -1)], 0.0)
        elif name == "assign":
            walk.lin(ins, [(ins.args[0], 1)], 0.0)
        elif name == "twice":
            a = ins.args[0]
            va = walk.var(a)
            if va.const is not None:
                walk.slots[ins.out[0]] = Value(const=2.0 * va.const)
            else:
                walk.lin_scaled(ins, a, va, 1, -1, walk.X[ins.index])
        elif name == "mul":
            walk.mul(ins)
        elif name == "sq":
            a = ins.args[0]
            va = walk.var(a)
            if va.const is not None:
                walk.slots[ins.out[0]] = Value(const=va.const * va.const)
            else:
                walk.square(ins, a, va, walk.X[ins.index])
        elif name == "div":
            _divide(walk, ins)
        elif name in ("fmin", "fmax"):
            walk.minmax(ins, "min" if name == "fmin" else "max")
        elif name == "fabs":
            walk.absolute(ins)
        elif name in _FUNCS:
            walk.function(ins, name, ins.args[0])
        else:
            raise walk.refuse(ins.index, f"the operation {name} has no integer kernel")
    return FixedLaw(
        f.name(),
        walk.word,
        tuple(tuple(r) for r in input_fracs),
        tuple(walk.nodes),
        tuple(tuple(o) for o in outputs),
        dict(walk.tables),
        max([n.slot for n in walk.nodes] + [0]) + 1,
    )


def _output_error(E: Box) -> tuple[float, float]:
    """An output's error over the envelope: the hull over the cover (boxes 1..), within box 0's (both sound)."""
    lo0, hi0 = float(E.lo[0]), float(E.hi[0])
    if E.lo.size > 1:
        lo, hi = float(np.min(E.lo[1:])), float(np.max(E.hi[1:]))
        return max(lo, lo0), min(hi, hi0)
    return lo0, hi0


def _divide(walk: _Walk, ins: Any) -> None:
    """x / y: by a constant, a product with its reciprocal; by a variable, x times the table of 1/y."""
    a, b = ins.args
    va, vb = walk.var(a), walk.var(b)
    X = walk.X[ins.index]
    if vb.const is not None:
        if vb.const == 0.0:
            raise walk.refuse(ins.index, "a division by the constant 0")
        if va.const is not None:
            walk.slots[ins.out[0]] = Value(const=va.const / vb.const)
            return
        walk.mul_const(ins, a, va, 1.0 / vb.const, X)
        # 1/c rounded to double is not 1/c: that double rounding is below 2^-53 relative, added here
        node = walk.nodes[-1] if walk.nodes and walk.nodes[-1].index == ins.index else None
        v = walk.slots[ins.out[0]]
        if node is not None:
            extra = _magnitude(X) * 2.0**-52
            walk.slots[ins.out[0]] = Value(v.frac, v.raw, v.X, _add(v.E, _interval(-extra, extra, walk.shape)),
                                           None, v.node)  # fmt: skip
        return
    raise walk.refuse(ins.index, "a division by a variable (planned: 1/y by a table) is not implemented yet")


# ----------------------------------------------------------------------------------- the twin
def _table_eval(t: elementary.Table, x: Any) -> Any:
    """The table's integer evaluation (as the C): clamp, segment, local variable, Horner."""
    xc = fixed_ops.clamp(x, t.lo, t.hi)
    d = xc - t.lo
    idx = d >> t.K
    off = d & ((1 << t.K) - 1)
    if t.K <= t.word - 1:
        u = (off * (1 << (t.word - 1 - t.K)) - (1 << (t.word - 2))) * 2
    else:
        u = fixed_ops.rshift(off, t.K - t.word + 1) * 2 - (1 << (t.word - 1))
    coeffs = np.asarray(t.coeffs, dtype=np.int64)
    acc = coeffs[idx, t.degree] if isinstance(idx, np.ndarray) else int(coeffs[idx, t.degree])
    for j in range(t.degree - 1, -1, -1):
        p = fixed_ops.mulhi32(acc, u)  # Q(f_(j+1) + 32 - 32)
        s = t.coeff_frac[j + 1] - t.coeff_frac[j]
        c = coeffs[idx, j] if isinstance(idx, np.ndarray) else int(coeffs[idx, j])
        acc = fixed_ops.rshift(p, s) + c
    return acc


_ON_INTS: dict[int, Any] = {}


def evaluate(law: FixedLaw, inputs: Sequence[Sequence[Any]]) -> list[list[Any]]:
    """Every output's raw value, running the law's nodes in order on the inputs' raw values."""
    if not any(isinstance(v, np.ndarray) for row in inputs for v in row):
        run = _ON_INTS.get(id(law))
        if run is None or run[0] is not law:
            run = (law, _on_ints(law))
            _ON_INTS[id(law)] = run
        return run[1](inputs)
    return _evaluate(law, inputs)


def _on_ints(law: FixedLaw) -> Any:
    """The law on Python ints, one closure a node (the loop's twin runs it a sample at a time: 20001 in a few s)."""
    steps = []
    for n in law.nodes:
        steps.append((n.slot, _closure(law, n)))
    reads: dict[int, list[tuple[int, int, Output]]] = {}
    for k, row in enumerate(law.outputs):
        for j, o in enumerate(row):
            if o is not None:
                reads.setdefault(o.after, []).append((k, j, o))
    shape = [len(o) for o in law.outputs]
    nslots = max(law.n_slots, 1)
    plan = []
    for i, (slot, f) in enumerate(steps):
        plan.append((reads.get(i, ()), slot, f))
    tail = reads.get(len(steps), ())

    def run(inputs: Sequence[Sequence[int]]) -> list[list[int]]:
        w = [0] * nslots
        outs = [[0] * m for m in shape]
        for rd, slot, f in plan:
            for k, j, o in rd:
                outs[k][j] = o.const if o.slot is None else w[o.slot]
            w[slot] = f(w, inputs)
        for k, j, o in tail:
            outs[k][j] = o.const if o.slot is None else w[o.slot]
        return outs

    return run


def _term_fn(t: Term) -> Any:
    a, s = t.slot, t.shift
    if s == 0:
        f = (lambda w: w[a]) if t.sign > 0 else (lambda w: -w[a])
    elif s < 0:
        m = 1 << -s
        f = (lambda w: w[a] * m) if t.sign > 0 else (lambda w: -(w[a] * m))
    elif t.floor:
        f = (lambda w: w[a] >> s) if t.sign > 0 else (lambda w: -(w[a] >> s))
    else:
        h = 1 << (s - 1)
        f = (lambda w: (w[a] + h) >> s) if t.sign > 0 else (lambda w: -((w[a] + h) >> s))
    return f


def _closure(law: FixedLaw, n: Node) -> Any:  # noqa: C901 - one branch per kind of node
    k = n.kind
    if k == "input":
        i, j = n.arg
        return lambda w, inp: inp[i][j]
    if k == "lin":
        fs = [_term_fn(t) for t in n.terms]
        c = n.const
        if len(fs) == 1:
            f0 = fs[0]
            return (lambda w, inp: f0(w)) if c == 0 else (lambda w, inp: f0(w) + c)
        f0, f1 = fs[0], fs[1]
        return lambda w, inp: f0(w) + f1(w) + c
    s = n.shift
    h = (1 << (s - 1)) if s > 0 else 0
    if k in ("mulhi", "sqhi", "mulc"):
        a = n.args[0]
        b = n.args[1] if len(n.args) > 1 else None
        C = n.const
        if k == "mulhi":
            hi32 = fixed_ops.mulhi32
            if b is None:
                prod = lambda w: hi32(w[a], C)  # noqa: E731
            else:
                prod = lambda w: hi32(w[a], w[b])  # noqa: E731
        elif k == "sqhi":
            sq32 = fixed_ops.sqhi32
            prod = lambda w: sq32(w[a])  # noqa: E731
        else:
            prod = (lambda w: w[a] * C) if b is None else (lambda w: w[a] * w[b])  # noqa: E731
        if s == 0:
            return lambda w, inp: prod(w)
        if s < 0:
            m = 1 << -s
            return lambda w, inp: prod(w) * m
        return lambda w, inp: (prod(w) + h) >> s
    if k == "abs":
        a = n.args[0]
        return lambda w, inp: abs(w[a])
    if k in ("min", "max"):
        fa = _term_fn(n.terms[0])
        if len(n.terms) > 1:
            fb = _term_fn(n.terms[1])
            return (lambda w, inp: min(fa(w), fb(w))) if k == "min" else (lambda w, inp: max(fa(w), fb(w)))
        c = n.const
        return (lambda w, inp: min(fa(w), c)) if k == "min" else (lambda w, inp: max(fa(w), c))
    if k == "func":
        t = law.tables[n.table]
        a, lo, hi = n.args[0], n.clamp[0], n.clamp[1]
        table = _table_fn(t)
        if s > 0:
            return lambda w, inp: min(max(table((w[a] + h) >> s), lo), hi)
        return lambda w, inp: min(max(table(w[a]), lo), hi)
    raise ValueError(f"unknown node kind {k}")


def _table_fn(t: elementary.Table) -> Any:
    """The table's evaluation on a Python int (the operations of :func:`_table_eval`)."""
    lo, hi, K, d = t.lo, t.hi, t.K, t.degree
    mask = (1 << K) - 1
    coeffs = [tuple(int(c) for c in row) for row in t.coeffs]
    hi32 = fixed_ops.mulhi32
    steps = []
    for j in range(d - 1, -1, -1):
        s = t.coeff_frac[j + 1] - t.coeff_frac[j]
        steps.append((j, s, (1 << (s - 1)) if s > 0 else 0))
    if K > t.word - 1:
        return lambda x: int(_table_eval(t, x))
    ushift = t.word - 1 - K

    def f(x: int) -> int:
        xc = lo if x < lo else hi if x > hi else x
        dd = xc - lo
        row = coeffs[dd >> K]
        u = ((dd & mask) * (1 << ushift) - 0x40000000) * 2
        acc = row[d]
        for j, s, h in steps:
            p = hi32(acc, u)
            acc = (((p + h) >> s) if s > 0 else p * (1 << -s)) + row[j]
        return acc

    return f


def _evaluate(law: FixedLaw, inputs: Sequence[Sequence[Any]]) -> list[list[Any]]:
    """Every output's raw value, running the law's nodes in order on the inputs' raw values (arrays)."""
    work: list[Any] = [0] * max(law.n_slots, 1)
    outs: list[list[Any]] = [[0] * len(o) for o in law.outputs]
    pending = sorted(
        ((o.after, k, j, o) for k, row in enumerate(law.outputs) for j, o in enumerate(row) if o is not None),
        key=lambda t: t[0],
    )
    p = 0
    for i, n in enumerate(law.nodes):
        while p < len(pending) and pending[p][0] == i:
            _, k, j, o = pending[p]
            outs[k][j] = o.const if o.slot is None else work[o.slot]
            p += 1
        work[n.slot] = _node(law, n, work, inputs)
    while p < len(pending):
        _, k, j, o = pending[p]
        outs[k][j] = o.const if o.slot is None else work[o.slot]
        p += 1
    return outs


def _term(t: Term, work: list[Any]) -> Any:
    v = fixed_ops.rshift_floor(work[t.slot], t.shift) if t.floor else fixed_ops.rshift(work[t.slot], t.shift)
    return v if t.sign > 0 else -v


def _node(law: FixedLaw, n: Node, work: list[Any], inputs: Sequence[Sequence[Any]]) -> Any:
    k = n.kind
    if k == "input":
        return inputs[n.arg[0]][n.arg[1]]
    if k == "lin":
        acc = n.const
        for t in n.terms:
            acc = acc + _term(t, work)
        return acc
    if k == "mulhi":
        a = work[n.args[0]]
        b = work[n.args[1]] if len(n.args) > 1 else n.const
        return fixed_ops.rshift(fixed_ops.mulhi32(a, b), n.shift)
    if k == "sqhi":
        return fixed_ops.rshift(fixed_ops.sqhi32(work[n.args[0]]), n.shift)
    if k == "mulc":
        a = work[n.args[0]]
        b = work[n.args[1]] if len(n.args) > 1 else n.const
        return fixed_ops.rshift(a * b, n.shift)
    if k == "abs":
        return fixed_ops.absolute(work[n.args[0]])
    if k in ("min", "max"):
        pick = fixed_ops.select_min if k == "min" else fixed_ops.select_max
        a = _term(n.terms[0], work)
        b = _term(n.terms[1], work) if len(n.terms) > 1 else n.const
        return pick(a, b)
    if k == "func":
        t = law.tables[n.table]
        x = fixed_ops.rshift(work[n.args[0]], n.shift)
        return fixed_ops.clamp(_table_eval(t, x), n.clamp[0], n.clamp[1])
    raise ValueError(f"unknown node kind {k}")


__all__ = ["FixedLaw", "FixedPointError", "Node", "Output", "Term", "evaluate", "expressions", "frac_for", "lower"]
