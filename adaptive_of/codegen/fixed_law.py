"""The law in integers: the step's instruction list lowered to fixed-point operations, its formats and errors proven.

:func:`lower` walks the decoded instructions of the step's SX Function
(:class:`adaptive_of.proof.program.Program`: the statements CasADi's C writes) and gives every
value a Q format (a 32-bit word and a number of fraction bits) from its proven range over the
input boxes: the enclosure of the exact value (:func:`adaptive_of.proof.enclosure.ranges`)
widened by a sound bound of the fixed-point error carried to it. Each instruction becomes one
integer kernel of :mod:`fixed_ops`: products exact for short constants, else three-product high
parts, then rounding shifts; sums aligned by rounding shifts; each elementary function a
:class:`adaptive_of.codegen.elementary.Table`; a division by a constant a product with its
reciprocal. Constants are folded into the operations that use them, in the format each needs.

The errors are bounded by the project's one error propagation,
:func:`adaptive_of.proof.roundoff.propagate`, with the arithmetic of :class:`FixedErrors`: each
operation's local error (its rounding shift, a product kernel's interval, a constant's rounding,
a table's proven error) from the ranges of its arguments. It runs on the whole envelope (box 0:
the formats, what Eva sees) and on a cover of sub-boxes (each output's bound the largest over the
cover, within box 0's). Formats and errors depend on each other: the walk is repeated with the
last propagation's error bounds until the formats no longer change. A value whose range needs
more than the word's integer bits is refused, naming the instruction, its expression and its range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np

from ..core import AdaptiveOfError
from ..proof import OPERATORS, Box, Instruction, Program, propagate, ranges, run_program
from . import elementary, fixed_ops

MARGIN = 2.0**-16  # relative headroom of every format over its proven range
MAX_FRAC = 62
#: Function targets: the largest table error, in units of the function's output format (2^8 LSB).
TABLE_SLACK_BITS = 8
#: Walks at most: formats from the last propagation's errors until they settle.
PASSES = 8


class FixedPointError(AdaptiveOfError):
    """The law cannot be carried out in the fixed-point words asked (a range too wide, an operation without a kernel).

    Parameters
    ----------
    node : str
        The instruction and its expression.
    value_range : tuple of float or None
        The proven range that does not fit.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> issubclass(aof.FixedPointError, aof.AdaptiveOfError)   # a value of the law beyond its word
    True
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
    - ``lin``: ``terms`` plus the constant ``const`` (raw, in this node's format; it stands for ``exact``);
    - ``mulhi``: ``mulhi32(a, b)`` (``b`` a slot, or the constant ``const`` standing for ``exact``, or for
      ``1 / divisor``, when ``args`` has one slot), then ``rshift(., shift)`` (floored when ``floor``);
    - ``sqhi``: ``sqhi32(a)`` then ``rshift(., shift)``;
    - ``mulc``: ``round(a * const / 2^shift)``, exactly, ``|const| < 2^15``;
    - ``abs``; ``min`` and ``max``: of the ``terms`` (aligned), or of one term and ``const`` (for ``exact``);
    - ``func``: ``table(terms[0])`` then clamped to ``clamp``.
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
    floor: bool = False
    table: str = ""
    clamp: tuple[int, int] | None = None
    arg: tuple[int, int] = (0, 0)
    exact: float = 0.0
    divisor: float | None = None
    const_frac: int = 0  # a constant product's: the constant's fraction bits
    operand: int = 0  # a constant product's: the position of its variable among the instruction's arguments
    text: str = ""


@dataclass(frozen=True)
class Value:
    """What a slot holds during the walk: a variable (a node's result) or a constant (exact real ``const``)."""

    frac: int = 0
    raw: tuple[int, int] = (0, 0)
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


# the law's elementary functions, as the tables know them (1/x is a division of the law, not a call)
_NUMPY = {name: f for name, f in elementary._NUMPY.items() if name != "inv"}
_FUNCS = frozenset(_NUMPY)


def horner_error(t: elementary.Table) -> float:
    """A bound of the integer evaluation's rounding (beyond the polynomial's own error), in the function's unit."""
    total = 0.0
    for j in range(t.degree - 1, -1, -1):
        # a_j = rshift(mulhi(a_(j+1), u), s_j) + c_j: the product's rounding (in a_(j+1)'s unit) and the
        # shift's; each later multiplied by |u|^j <= 2^-j
        lsb_prod = 2.0 ** -(t.coeff_frac[j + 1] + t.u_frac - t.word)
        mul_err = max(abs(v) for v in fixed_ops.ERRORS["mulhi32"]) * lsb_prod
        shift_err = 0.5 * 2.0 ** -t.coeff_frac[j] if t.coeff_frac[j + 1] > t.coeff_frac[j] else 0.0
        total += (mul_err + shift_err) * 2.0**-j
    return float(np.nextafter(total * (1 + 2.0**-30), math.inf))


def table_error(t: elementary.Table) -> float:
    """Everything a table may be off by in its domain: the polynomial, the clamped tails, the integer rounding."""
    return t.approx_error + t.tail_error + horner_error(t)


def _table(name: str, word: int, frac: int, lo: int, hi: int) -> elementary.Table:
    """The table of one function over a raw argument range, its target from the output's format."""
    x_lo, x_hi = lo * 2.0**-frac, hi * 2.0**-frac
    # the output's scale, for the target's units: the function's magnitude over the range (sampled: a scale only)
    with np.errstate(all="ignore"):
        f_mag = float(np.nanmax(np.abs(_NUMPY[name](np.clip(np.linspace(x_lo, x_hi, 257), -700, 700)))))
    out_frac = frac_for(max(f_mag, 2.0**-30) * 1.5, word)
    target = 2.0 ** -(out_frac - TABLE_SLACK_BITS)
    try:
        return elementary.build_table(name, word, frac, lo, hi, target)
    except elementary.ApproximationError as exc:  # the design's range, not the tool's fault: a refusal
        raise FixedPointError(f"no fixed-point table: {exc} (a table needs a short argument range; "
                              f"this design's step is for real = \"double\" or \"float\")",
                              node=name, value_range=(x_lo, x_hi)) from exc  # fmt: skip


def expressions(f: ca.Function, names: Sequence[Sequence[str]]) -> list[str]:
    """A short text of each instruction's value in terms of the inputs (for the messages)."""
    syms = [[ca.SX.sym(n) for n in row] for row in names]
    ops = {
        **OPERATORS,
        "sq": lambda a: a * a,
        "fabs": ca.fabs,
        "sign": ca.sign,
        **{n: getattr(ca, n) for n in _FUNCS},
        "fmin": ca.fmin,
        "fmax": ca.fmax,
    }
    texts: dict[int, str] = {}

    def apply(ins: Instruction, args: list[ca.SX]) -> ca.SX:
        # an operation the messages need not spell out: a name of its own
        v = ops[ins.name](*args) if ins.name in ops else ca.SX.sym(f"{ins.name}_{ins.index}")
        text = str(v)
        texts[ins.index] = text[:69] + "..." if len(text) > 72 else text
        return v

    program = Program.of(f)
    run_program(program, syms, lambda ins: ca.SX(ins.const), apply, ca.SX(0))
    return [texts.get(ins.index, "") for ins in program.instructions]


# ----------------------------------------------------------------------------------- the walk
@dataclass
class _Walk:
    """One pass of the lowering: the formats of every value from its exact range and its error bound ``E``."""

    program: Program
    word: int
    X: dict[int, Box]  # the exact value's enclosure, per instruction index
    E: dict[int, np.ndarray]  # a bound of |fixed - exact| per instruction index (the last propagation's)
    texts: list[str]
    tables: dict[str, elementary.Table]
    arg_ranges: dict[str, list[tuple[int, int, int]]] = field(default_factory=dict)
    slots: dict[int, Value] = field(default_factory=dict)
    nodes: list[Node] = field(default_factory=list)
    stores: list[tuple[Instruction, Value, int]] = field(default_factory=list)  # each output: its value, nodes before
    #: per instruction, the finest format an earlier pass gave it: a format only ever gets coarser, so the
    #: passes settle (a finer format has smaller errors, which could ask for a finer one again)
    cap: dict[int, int] = field(default_factory=dict)

    @property
    def int_max(self) -> int:
        return (1 << (self.word - 1)) - 1

    def refuse(self, index: int, why: str, rng: tuple[float, float] | None = None) -> FixedPointError:
        text = self.texts[index] if index < len(self.texts) else ""
        where = f"instruction {index} ({self.program.instructions[index].name}{': ' + text if text else ''})"
        return FixedPointError(f"the q{self.word - 1} law cannot hold {where}: {why}", where, rng)

    def fixed_range(self, index: int) -> tuple[float, float]:
        """[lo, hi] of the fixed value over the envelope (box 0): the exact range widened by the error bound."""
        X = self.X[index]
        e = float(self.E[index][0]) if index in self.E else 0.0
        return float(X.lo[0]) - e, float(X.hi[0]) + e

    def fmt(self, index: int, lo: float | None = None, hi: float | None = None) -> tuple[int, tuple[int, int]]:
        """The format of instruction ``index``'s value (or of [lo, hi]): finest that holds it, a margin kept."""
        if lo is None or hi is None:
            lo, hi = self.fixed_range(index)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise self.refuse(index, f"its range is not bounded ([{lo:.6g}, {hi:.6g}])", (lo, hi))
        m = max(abs(lo), abs(hi))
        f = min(frac_for(m * (1.0 + MARGIN) + 2.0**-MAX_FRAC, self.word), self.cap.get(index, MAX_FRAC))
        if f < 0:
            raise self.refuse(
                index,
                f"its proven range [{lo:.6g}, {hi:.6g}] needs {self.word - f} bits, more than the {self.word}-bit word",
                (lo, hi),
            )
        while True:  # a few units for the rounding of this very operation
            raw = _raw_range(lo, hi, f)
            if max(-raw[0], raw[1]) + 4 <= self.int_max:
                return f, raw
            f -= 1

    def var(self, slot: int) -> Value:
        return self.slots[slot]

    def emit(self, ins: Instruction, kind: str, frac: int, raw: tuple[int, int] | None = None, **kw: Any) -> None:
        lo, hi = self.fixed_range(ins.index)
        raw = raw if raw is not None else _raw_range(lo, hi, frac)
        if max(-raw[0], raw[1]) > self.int_max:
            raise self.refuse(ins.index, f"its range overflows Q{frac} in {self.word} bits", (lo, hi))
        self.nodes.append(Node(ins.index, kind, ins.out[0], frac, raw, text=self.texts[ins.index], **kw))
        self.slots[ins.out[0]] = Value(frac, raw, None, len(self.nodes) - 1)

    def term(self, v: Value, slot: int, sign: int, frac: int) -> Term:
        """``v`` moved to Q frac: exact when finer, rounded (floored where adding the half could overflow)."""
        shift = v.frac - frac
        if shift <= 0:
            return Term(slot, sign, shift)
        return Term(slot, sign, shift, max(-v.raw[0], v.raw[1]) + (1 << (shift - 1)) > self.int_max)

    def post_floor(self, mid_raw: int, shift: int) -> bool:
        """Must a product's rounding shift be a floor (the high part plus one half could overflow)?"""
        return shift > 0 and mid_raw + (1 << (shift - 1)) > self.int_max

    # --- operations ---------------------------------------------------------------------
    def lin(self, ins: Instruction, parts: list[tuple[int, int]]) -> None:
        """sign_a a + sign_b b with a, b slots (variables or constants)."""
        c = 0.0
        var_parts = []
        for slot, sign in parts:
            v = self.var(slot)
            if v.const is not None:
                c += sign * v.const
            else:
                var_parts.append((slot, sign, v))
        if not var_parts:
            self.slots[ins.out[0]] = Value(const=c)
            return
        frac, _ = self.fmt(ins.index)
        # every operand must fit the word in the format of the sum (1 - cos x: the sum is small, the terms are not)
        for _, _, v in var_parts:
            frac = min(frac, frac_for((max(-v.raw[0], v.raw[1]) + 2) * 2.0**-v.frac * (1 + MARGIN), self.word))
        if c != 0.0:
            frac = min(frac, frac_for(abs(c) * (1 + MARGIN) + 2.0**-MAX_FRAC, self.word))
        terms = tuple(self.term(v, slot, sign, frac) for slot, sign, v in var_parts)
        self.emit(ins, "lin", frac, terms=terms, const=int(round(c * 2.0**frac)), exact=c,
                  args=tuple(t.slot for t in terms))  # fmt: skip

    def mul(self, ins: Instruction) -> None:
        a, b = ins.args
        va, vb = self.var(a), self.var(b)
        if va.const is not None and vb.const is not None:
            self.slots[ins.out[0]] = Value(const=va.const * vb.const)
            return
        operand = 0
        if va.const is not None:
            a, b, va, vb = b, a, vb, va
            operand = 1
        if vb.const is not None:
            self.mul_const(ins, a, va, vb.const, operand=operand)
            return
        if a == b:
            self.square(ins, a, va)
            return
        self.product(ins, "mulhi", va.frac + vb.frac - 32, args=(a, b))

    def product(self, ins: Instruction, kind: str, mid: int, **kw: Any) -> None:
        """A high-part product in Q mid, then shifted to the format of its range (no finer than mid)."""
        frac, _ = self.fmt(ins.index)
        shift = max(0, mid - frac)
        frac = mid - shift
        lo, hi = self.fixed_range(ins.index)
        mid_raw = max(abs(lo), abs(hi)) * 2.0**mid + 4
        self.emit(ins, kind, frac, shift=shift, floor=self.post_floor(math.ceil(mid_raw), shift), **kw)

    def square(self, ins: Instruction, a: int, va: Value) -> None:
        self.product(ins, "sqhi", 2 * va.frac - 32, args=(a,))

    def mul_const(
        self, ins: Instruction, a: int, va: Value, c: float, divisor: float | None = None, operand: int = 0
    ) -> None:
        if c == 0.0:
            self.slots[ins.out[0]] = Value(const=0.0)
            return
        m, q = _short(c, 15) if divisor is None else (None, 0)
        if m is not None and abs(m) == 1:  # a power of two: a sign and a shift
            self.scaled(ins, a, va, m, q)
            return
        if m is not None:  # exactly m 2^-q with |m| < 2^15: the exact product, rounded once
            frac, _ = self.fmt(ins.index)
            shift = va.frac + q - frac
            if shift < 0:
                shift, frac = 0, va.frac + q
            self.emit(ins, "mulc", frac, args=(a,), const=m, shift=shift, exact=c)
            return
        # a long constant (or a reciprocal): C 2^-fc with |C| < 2^(word-1), rounded once
        fc = frac_for(abs(c) * (1 + 2.0**-40), self.word)
        C = int(round(c * 2.0**fc))
        if abs(C) > self.int_max:
            fc -= 1
            C = int(round(c * 2.0**fc))
        self.product(ins, "mulhi", va.frac + fc - 32, args=(a,), const=C, exact=c, divisor=divisor, const_frac=fc,
                     operand=operand)  # fmt: skip

    def scaled(self, ins: Instruction, a: int, va: Value, sign: int, q: int) -> None:
        """``sign 2^-q a``: a change of format (exact) when the range allows, else a rounding shift."""
        frac = va.frac + q
        f2, _ = self.fmt(ins.index)
        if f2 >= frac:  # the same integer, read in another format
            self.emit(ins, "lin", frac, terms=(Term(a, sign, 0),), args=(a,))
            return
        self.emit(ins, "lin", f2, terms=(self.term(va, a, sign, f2 - q),), args=(a,))

    def minmax(self, ins: Instruction, kind: str) -> None:
        a, b = ins.args
        va, vb = self.var(a), self.var(b)
        if va.const is not None and vb.const is not None:
            self.slots[ins.out[0]] = Value(const=min(va.const, vb.const) if kind == "min" else max(va.const, vb.const))
            return
        if va.const is not None:
            a, b, va, vb = b, a, vb, va
        if vb.const is not None:
            # the format of the variable, coarser where the result (the constant, a bound beyond the
            # variable's range: fmax(x, 100) with x in [0, 1]) needs it
            frac = min(va.frac, self.fmt(ins.index)[0])
            craw = int(round(vb.const * 2.0**frac))
            craw = max(min(craw, self.int_max), -self.int_max)  # a bound beyond the word: the value is on one side
            self.emit(ins, kind, frac, terms=(self.term(va, a, 1, frac),), const=craw, exact=vb.const, args=(a,))
            return
        frac = min(va.frac, vb.frac)
        self.emit(ins, kind, frac, terms=(self.term(va, a, 1, frac), self.term(vb, b, 1, frac)), args=(a, b))

    def absolute(self, ins: Instruction) -> None:
        (a,) = ins.args
        va = self.var(a)
        if va.const is not None:
            self.slots[ins.out[0]] = Value(const=abs(va.const))
            return
        self.emit(ins, "abs", va.frac, args=(a,))

    def function(self, ins: Instruction, name: str, a: int) -> None:
        va = self.var(a)
        if va.const is not None:  # CasADi folds these when it builds a graph; kept for completeness
            self.slots[ins.out[0]] = Value(const=float(_NUMPY[name](va.const)))
            return
        self.arg_ranges.setdefault(name, []).append((va.frac, va.raw[0], va.raw[1]))
        table = self.tables.get(name)
        if table is None:  # the first pass: a table for this call alone (its argument's range)
            table = _table(name, self.word, va.frac, va.raw[0], va.raw[1])
        term = self.term(va, a, 1, table.x_frac)
        frac = table.coeff_frac[0]
        eps = table_error(table)
        f_lo, f_hi = table.f_range
        clamp = (math.floor((f_lo - eps) * 2.0**frac) - 1, math.ceil((f_hi + eps) * 2.0**frac) + 1)
        # the table's value lies in f_range +- eps: the clamp never acts, and bounds the value for what follows
        lo, hi = self.fixed_range(ins.index)
        raw = _raw_range(max(lo, f_lo - eps), min(hi, f_hi + eps), frac)
        raw = (max(raw[0], clamp[0]), min(raw[1], clamp[1]))
        self.emit(ins, "func", frac, raw=raw, args=(a,), terms=(term,), shift=term.shift, table=name, clamp=clamp)

    def divide(self, ins: Instruction) -> None:
        """x / y: by a constant, a product with its reciprocal."""
        a, b = ins.args
        va, vb = self.var(a), self.var(b)
        if vb.const is None:
            raise self.refuse(ins.index, "a division by a variable has no integer kernel (only by a constant)")
        if vb.const == 0.0:
            raise self.refuse(ins.index, "a division by the constant 0")
        if va.const is not None:
            self.slots[ins.out[0]] = Value(const=va.const / vb.const)
            return
        self.mul_const(ins, a, va, 1.0 / vb.const, divisor=vb.const)


# ----------------------------------------------------------------------------------- the errors
def _kernel(name: str) -> float:
    lo, hi = fixed_ops.ERRORS[name]
    return max(-lo, hi)


def _term_error(t: Term, frac: int) -> float:
    """What aligning one term to Q frac may add: half a unit rounded, a unit floored, nothing when exact."""
    if t.shift <= 0:
        return 0.0
    return (1.0 if t.floor else 0.5) * 2.0**-frac


def _const_error(raw: int, frac: int, exact: float) -> float:
    """|raw 2^-frac - exact|, exactly (rationals), rounded up."""
    return float(np.nextafter(float(abs(Fraction(raw, 1 << frac) - Fraction(exact))), math.inf)) if frac >= 0 else (
        float(abs(Fraction(raw * (1 << -frac)) - Fraction(exact))))  # fmt: skip


@dataclass(frozen=True)
class FixedErrors:
    """The fixed-point arithmetic of a lowered law, as :class:`adaptive_of.proof.roundoff.LocalErrors`.

    For each instruction the bound of ``|computed - op(computed arguments)|``: a product's kernel
    interval and its rounding shift, a sum's alignments and its constant's rounding, a long
    constant's rounding times its operand's range, a table's proven error plus what rounding its
    argument costs through the function's slope. An instruction without a node (constants folded,
    an exact change of format) adds nothing but the double rounding of a folded constant.
    """

    nodes: dict[int, Node]
    tables: dict[str, elementary.Table]
    name: str = "q31"

    def bound(self, ins: Instruction, args: Sequence[Box], value: Box) -> np.ndarray:
        n = self.nodes.get(ins.index)
        if n is None:
            if ins.name in ("input", "const", "output"):
                return np.zeros_like(value.lo)
            # constants folded in double (CasADi leaves few): half an ulp of the value
            return np.nextafter(value.magnitude * 2.0**-53, math.inf)
        lsb = 2.0**-n.frac
        k = n.kind
        if k == "lin":
            e = sum(_term_error(t, n.frac) for t in n.terms) + (_const_error(n.const, n.frac, n.exact) if n.const or
                                                                  n.exact else 0.0)  # fmt: skip
            return np.full_like(value.lo, e)
        if k in ("mulhi", "sqhi"):
            mid = n.frac + n.shift
            e = _kernel("mulhi32" if k == "mulhi" else "sqhi32") * 2.0**-mid
            e += (1.0 if n.floor else 0.5) * lsb if n.shift > 0 else 0.0
            out = np.full_like(value.lo, e)
            if k == "mulhi" and len(n.args) == 1:  # a constant: its rounding times the operand
                target = Fraction(1) / Fraction(n.divisor) if n.divisor is not None else Fraction(n.exact)
                ec = float(abs(Fraction(n.const, 1 << n.const_frac) - target))
                out = out + args[n.operand].magnitude * ec * (1 + 2.0**-40)
            return np.nextafter(out, math.inf)
        if k == "mulc":
            return np.full_like(value.lo, 0.5 * lsb if n.shift > 0 else 0.0)
        if k == "abs":
            return np.zeros_like(value.lo)
        if k in ("min", "max"):
            e = max([_term_error(t, n.frac) for t in n.terms] + ([_const_error(n.const, n.frac, n.exact)]
                                                                  if len(n.terms) == 1 else []))  # fmt: skip
            return np.full_like(value.lo, e)
        if k == "func":
            t = self.tables[n.table]
            out = np.full_like(value.lo, table_error(t))
            ea = _term_error(n.terms[0], t.x_frac)
            if ea:
                a = args[0]
                slope = np.empty_like(a.lo)
                for i in np.ndindex(a.lo.shape):
                    lo, hi = elementary.slope(n.table, float(a.lo[i]) - ea, float(a.hi[i]) + ea)
                    slope[i] = max(abs(lo), abs(hi))
                out = out + slope * ea
            return np.nextafter(out, math.inf)
        return np.full_like(value.lo, math.inf)


# ----------------------------------------------------------------------------------- lowering
def lower(
    f: ca.Function,
    boxes: Sequence[Box],
    input_fracs: Sequence[Sequence[int]],
    input_errors: Sequence[Sequence[float]],
    word: int = 32,
    names: Sequence[Sequence[str]] | None = None,
    skip_outputs: Sequence[int] = (),
) -> FixedLaw:
    """The law of ``f`` in ``word``-bit integers over the input boxes, with its proven output errors.

    Parameters
    ----------
    f : casadi.Function
        The step's SX Function.
    boxes : sequence of Box
        One per input (first axis its nonzeros, then one entry per box: box 0 the whole envelope,
        the others a cover of it).
    input_fracs : sequence of sequence of int
        Each input nonzero's Q format (fraction bits).
    input_errors : sequence of sequence of float
        Each input nonzero's bound of ``|fixed - exact|`` (the rounding that formed it).
    word : {32}
        The word length (q31; the kernels are those of 32-bit words).
    names : sequence of sequence of str, optional
        The inputs' names, for the messages (``y``, ``theta_hat_2``, ...).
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
    X = ranges(program, boxes)
    for ins in program.instructions:  # the inputs' own ranges, for the walk
        if ins.name == "input":
            k, j = ins.args
            X[ins.index] = Box(boxes[k].lo[j], boxes[k].hi[j])
    names = names or [[f"{f.name_in(k)}_{j + 1}" for j in range(f.nnz_in(k))] for k in range(f.n_in())]
    texts = expressions(f, names)
    errors = [np.asarray(e, dtype=float) for e in input_errors]
    E: dict[int, np.ndarray] = {}
    for ins in program.instructions:
        if ins.name == "input":
            E[ins.index] = np.full(boxes[0].lo.shape[1:], float(errors[ins.args[0]][ins.args[1]]))
    tables: dict[str, elementary.Table] = {}
    cap: dict[int, int] = {}
    previous = None
    for _ in range(PASSES):
        walk = _Walk(program, word, X, E, texts, tables, cap=cap)
        _walk(walk, input_fracs, skip_outputs)
        wanted = _shared_tables(walk)
        if not all(n in tables and _covers(tables[n], fr, lo, hi) for n, (fr, lo, hi) in wanted.items()):
            # the next pass with one table per function over the union of its calls' ranges
            tables = {n: _table(n, word, fr, lo - 64, hi + 64) for n, (fr, lo, hi) in wanted.items()}
            walk.tables = tables
            _walk_again(walk, input_fracs, skip_outputs)
        prop = _propagation(walk, boxes, errors)
        E = {k: v for k, v in prop.errors.items()}
        for n in walk.nodes:
            cap[n.index] = min(cap.get(n.index, MAX_FRAC), n.frac)
        # the discrete choices: formats, shifts, floors, constants (the ranges follow the errors continuously)
        signature = [(n.index, n.kind, n.frac, n.shift, n.floor, n.terms, n.const) for n in walk.nodes]
        if signature == previous:
            return _law(f, walk, input_fracs, prop)
        previous = signature
    raise FixedPointError(f"the formats of {f.name()} did not settle in {PASSES} passes")


def _walk_again(walk: _Walk, input_fracs: Sequence[Sequence[int]], skip_outputs: Sequence[int]) -> None:
    walk.slots, walk.nodes, walk.arg_ranges, walk.stores = {}, [], {}, []
    _walk(walk, input_fracs, skip_outputs)


def _covers(t: elementary.Table, frac: int, lo: int, hi: int) -> bool:
    """Does table ``t`` take every argument of [lo, hi] (Q frac) within the domain its error is proven on?"""
    return t.x_frac == frac and t.domain[0] <= lo and hi <= t.domain[1]


def _shared_tables(walk: _Walk) -> dict[str, tuple[int, int, int]]:
    """Per function, the coarsest argument format of its calls and the union of their raw ranges in it."""
    out = {}
    for name, calls in walk.arg_ranges.items():
        fr = min(c[0] for c in calls)
        lo = min(c[1] >> (c[0] - fr) for c in calls)
        hi = max(-((-c[2]) >> (c[0] - fr)) for c in calls)
        out[name] = (fr, lo, hi)
    return out


def _walk(walk: _Walk, input_fracs: Sequence[Sequence[int]], skip_outputs: Sequence[int]) -> None:
    for ins in walk.program.instructions:
        name = ins.name
        if name == "input":
            k, j = ins.args
            frac = input_fracs[k][j]
            lo, hi = walk.fixed_range(ins.index)
            raw = _raw_range(lo, hi, frac)
            walk.nodes.append(Node(ins.index, "input", ins.out[0], frac, raw, arg=(k, j), text=f"input {k}[{j}]"))
            walk.slots[ins.out[0]] = Value(frac, raw, None, len(walk.nodes) - 1)
        elif name == "const":
            walk.slots[ins.out[0]] = Value(const=float(ins.const))
        elif name == "output":
            if ins.out[0] not in skip_outputs:
                walk.stores.append((ins, walk.var(ins.args[0]), len(walk.nodes)))
        elif name in ("add", "sub"):
            a, b = ins.args
            walk.lin(ins, [(a, 1), (b, 1 if name == "add" else -1)])
        elif name == "neg":
            walk.lin(ins, [(ins.args[0], -1)])
        elif name == "assign":
            walk.lin(ins, [(ins.args[0], 1)])
        elif name == "twice":
            a = ins.args[0]
            va = walk.var(a)
            if va.const is not None:
                walk.slots[ins.out[0]] = Value(const=2.0 * va.const)
            else:
                walk.scaled(ins, a, va, 1, -1)
        elif name == "mul":
            walk.mul(ins)
        elif name == "sq":
            a = ins.args[0]
            va = walk.var(a)
            if va.const is not None:
                walk.slots[ins.out[0]] = Value(const=va.const * va.const)
            else:
                walk.square(ins, a, va)
        elif name == "div":
            walk.divide(ins)
        elif name in ("fmin", "fmax"):
            walk.minmax(ins, "min" if name == "fmin" else "max")
        elif name == "fabs":
            walk.absolute(ins)
        elif name in _FUNCS:
            walk.function(ins, name, ins.args[0])
        else:
            raise walk.refuse(ins.index, f"the operation {name} has no integer kernel")


def _propagation(walk: _Walk, boxes: Sequence[Box], errors: Sequence[np.ndarray]) -> Any:
    """The error bounds of this pass's formats: roundoff's propagation with this law's local errors."""
    model = FixedErrors({n.index: n for n in walk.nodes if n.kind != "input"}, dict(walk.tables))
    return propagate(walk.program, boxes, model, list(errors))


def _law(f: ca.Function, walk: _Walk, input_fracs: Sequence[Sequence[int]], prop: Any) -> FixedLaw:
    """The law of the last pass, its outputs as the walk stored them, with their proven bounds."""
    outputs: list[list[Output | None]] = [[None] * f.nnz_out(k) for k in range(f.n_out())]
    for ins, v, count in walk.stores:
        k, j = ins.out
        if v.const is not None:
            c = v.const
            fr = frac_for(abs(c) * (1 + MARGIN), walk.word)
            if fr < 0:
                raise walk.refuse(ins.index, f"the constant output {c:.6g} does not fit", (c, c))
            raw = int(round(c * 2.0**fr))
            e = abs(raw * 2.0**-fr - c)
            outputs[k][j] = Output(None, raw, fr, (raw, raw), (-e, e), (c, c), count)
            continue
        bound = prop.bounds[k][j]
        b0 = float(bound[0])
        b = min(b0, float(np.max(bound[1:]))) if bound.size > 1 else b0
        lo, hi = float(prop.outputs[k].lo[j][0]), float(prop.outputs[k].hi[j][0])
        outputs[k][j] = Output(ins.args[0], 0, v.frac, v.raw, (-b, b), (lo, hi), count)
    return FixedLaw(f.name(), walk.word, tuple(tuple(r) for r in input_fracs), tuple(walk.nodes),
                    tuple(tuple(o) for o in outputs), dict(walk.tables),
                    max([n.slot for n in walk.nodes] + [0]) + 1)  # fmt: skip


__all__ = ["FixedErrors", "FixedLaw", "FixedPointError", "Node", "Output", "Term", "expressions", "frac_for", "lower"]
