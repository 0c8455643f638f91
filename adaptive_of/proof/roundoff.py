"""Sound bounds of a program's evaluation error over boxes (floating or fixed point): one error propagation for all.

The C that CasADi writes for an SX Function performs the instructions of its
:class:`~adaptive_of.proof.program.Program` one by one. Each computing instruction ``k``
returns the exact operation of the values it was given plus a **local error** ``eta_k``
(IEEE binary arithmetic: ``fl(a op b) = (a op b)(1 + d) + e``; a libm call: within its ulp
contract; a fixed-point format: its rounding step), each constant carries the distance from its
literal to the exact number it stands for, each input the error it arrives with. The computed
output is then a function ``G(x, eta)`` of the exact inputs and of all these perturbations, and
``G(x, 0)`` is the exact output. By the mean-value theorem,

    |G(x, eta) - G(x, 0)| <= sum_k  sup |dG/d eta_k| * |eta_k|,

the supremum over every ``x`` of the box and every perturbation between 0 and ``eta``. The
derivatives ``dG/d eta_k`` are the adjoints of the program, and :func:`propagate` encloses
them by a reverse pass in interval arithmetic **over the perturbed ranges** (each intermediate
widened by a sound bound of its own error, from a first forward pass): first-order terms and
second-order remainder are bounded together, with no separate Taylor remainder to estimate.
Kinks (``fabs``, ``fmin``, ``fmax``) have derivative intervals that hold both sides (the map is
Lipschitz). The one jump the generated step has, ``sign(a)`` times a ``q`` that vanishes with
``a`` (the shared-expm1 tanh, :mod:`adaptive_of.codegen.shared_exp`), is frozen at the exact
sign, and the jump it may make when ``|a|`` is within its error of 0 is charged to the product,
at most ``2 |q|`` with ``q`` enclosed on that set only. Any other discontinuous operation is
charged its full jump where it can switch.

Everything is vectorised over boxes (a NumPy axis, as in :func:`enclosure.enclose`), so the
envelope is split into many sub-boxes at once. :class:`FloatModel` is IEEE binary32/binary64
with round to nearest and no contraction; a fixed-point analysis supplies its own
:class:`LocalErrors` (the bound of one instruction's local error from the ranges of its
arguments and of its exact result) and reuses :func:`propagate` unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .enclosure import BINARY, UNARY, Box, Instruction, Program, _add, _div, _mul, _sq, _sub

_INF = np.inf


class LocalErrors(Protocol):
    """The arithmetic's error model: a bound of each instruction's local error."""

    name: str

    def bound(self, ins: Instruction, args: Sequence[Box], value: Box) -> np.ndarray:
        """Upper bound of ``|computed - op(args)|`` for instruction ``ins``, per box.

        ``args`` enclose the (computed) arguments, ``value`` the exact operation on them.
        """
        ...


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(np.asarray(x, dtype=float), _INF)


#: The libm functions of the generated step and the operations computed exactly (no local error).
EXACT_OPS = frozenset({"neg", "fabs", "twice", "fmin", "fmax", "sign", "assign", "le", "lt", "eq", "ne", "not",
                       "and", "or", "if_else_zero"})  # fmt: skip
CORRECTLY_ROUNDED = frozenset({"add", "sub", "mul", "div", "sq", "inv", "sqrt"})
LIBM = frozenset({"exp", "expm1", "log", "log1p", "sin", "cos", "tan", "tanh", "atan", "asinh", "sinh", "cosh",
                  "constpow"})  # fmt: skip


@dataclass(frozen=True)
class FloatModel:
    """IEEE binary arithmetic, round to nearest, no fused multiply-add, and a libm within stated ulps.

    Parameters
    ----------
    name : str
        ``"double"`` or ``"float"``.
    unit : float
        The unit round-off u (2^-53, 2^-24): ``|fl(x) - x| <= u |x|`` for a result in the normal range.
    tiny : float
        Half the smallest subnormal (2^-1075, 2^-150): the absolute error of an underflowing product
        or quotient (a sum that underflows is exact).
    ulps : mapping
        Per libm function (``expm1``, ``log1p``, ``tanh``, ``sin``, ...), the contract
        ``|f~(x) - f(x)| <= ulps * ulp(f(x))``; a function not named has no contract (infinite).
    """

    name: str
    unit: float
    tiny: float
    ulps: Mapping[str, float] = field(default_factory=dict)

    def bound(self, ins: Instruction, args: Sequence[Box], value: Box) -> np.ndarray:
        op = ins.name
        mag = value.magnitude
        if op in EXACT_OPS:
            return np.zeros_like(mag)
        if op in ("add", "sub"):
            return _up(self.unit * mag)
        if op in CORRECTLY_ROUNDED:
            return _up(self.unit * mag + self.tiny)
        if op in LIBM:
            k = self.ulps.get("pow" if op == "constpow" else op, _INF)
            # ulp(v) <= 2 u |v| in the normal range, the smallest subnormal (2 tiny) below it
            return _up(k * (2.0 * self.unit * mag + 2.0 * self.tiny))
        return np.full_like(mag, _INF)


def _where(mask: np.ndarray, a: Box, b: Box) -> Box:
    return Box(np.where(mask, a.lo, b.lo), np.where(mask, a.hi, b.hi))


def _const(shape: tuple[int, ...], lo: float, hi: float | None = None) -> Box:
    return Box(np.full(shape, float(lo)), np.full(shape, float(lo if hi is None else hi)))


def _widen(b: Box, e: np.ndarray) -> Box:
    with np.errstate(invalid="ignore", over="ignore"):
        lo, hi = np.nextafter(b.lo - e, -_INF), np.nextafter(b.hi + e, _INF)
    return Box(np.where(np.isnan(lo), -_INF, lo), np.where(np.isnan(hi), _INF, hi))


def _intersect(a: Box, b: Box) -> Box:
    return Box(np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi))


def _unary(name: str) -> Callable[[Box], Box]:
    return UNARY[name]


def _derivatives(op: str, args: Sequence[Box]) -> list[Box]:
    """Enclosures of the partial derivatives of ``op`` over the argument boxes (kinks: both sides)."""
    a = args[0]
    one = Box.of(np.ones_like(a.lo))
    zero = Box.of(np.zeros_like(a.lo))
    if op == "add":
        return [one, one]
    if op == "sub":
        return [one, Box.of(-np.ones_like(a.lo))]
    if op == "mul":
        return [args[1], a]
    if op == "div":
        b = args[1]
        inv = _div(one, b)
        return [inv, UNARY["neg"](_mul(_div(a, b), inv))]
    if op == "neg":
        return [Box.of(-np.ones_like(a.lo))]
    if op == "twice":
        return [Box.of(np.full_like(a.lo, 2.0))]
    if op == "assign":
        return [one]
    if op == "sq":
        return [UNARY["twice"](a)]
    if op == "inv":
        return [UNARY["neg"](_div(one, _sq(a)))]
    if op == "fabs":
        return [Box(np.where(a.lo >= 0.0, 1.0, -1.0), np.where(a.hi <= 0.0, -1.0, 1.0))]
    if op in ("fmin", "fmax"):
        b = args[1]
        first = (a.hi < b.lo) if op == "fmin" else (a.lo > b.hi)
        second = (a.lo > b.hi) if op == "fmin" else (a.hi < b.lo)
        da = Box(np.where(first, 1.0, 0.0), np.where(second, 0.0, 1.0))
        db = Box(np.where(second, 1.0, 0.0), np.where(first, 0.0, 1.0))
        return [da, db]
    if op in ("exp", "expm1"):
        return [UNARY["exp"](a)]
    if op == "log":
        return [_div(one, a)]
    if op == "log1p":
        return [_div(one, _add(one, a))]
    if op == "sqrt":
        return [_div(one, UNARY["twice"](UNARY["sqrt"](a)))]
    if op == "sin":
        return [UNARY["cos"](a)]
    if op == "cos":
        return [UNARY["neg"](UNARY["sin"](a))]
    if op == "tan":
        return [_add(one, _sq(UNARY["tan"](a)))]
    if op == "tanh":
        return [_sub(one, _sq(UNARY["tanh"](a)))]
    if op == "atan":
        return [_div(one, _add(one, _sq(a)))]
    if op == "asinh":
        return [_div(one, UNARY["sqrt"](_add(one, _sq(a))))]
    if op == "sinh":
        return [UNARY["cosh"](a)]
    if op == "cosh":
        return [UNARY["sinh"](a)]
    if op == "constpow":
        n = args[1]
        if not (np.all(n.lo == n.hi) and np.all(n.lo == np.round(n.lo))):
            return [Box(np.full_like(a.lo, -_INF), np.full_like(a.lo, _INF)), zero]
        return [_mul(n, BINARY["constpow"](a, Box(n.lo - 1.0, n.hi - 1.0))), zero]
    if op == "if_else_zero":
        return [zero, args[0]]  # the condition frozen (its switch is charged as a jump)
    # sign and the comparisons: piecewise constant (a switch is charged as a jump)
    return [zero for _ in args]


#: Operations that are piecewise constant: frozen at the exact value; a possible switch is a jump.
JUMPS = frozenset({"sign", "le", "lt", "eq", "ne", "not", "and", "or"})


@dataclass(frozen=True)
class Propagation:
    """The outcome of :func:`propagate`.

    ``bounds[o]``: per output ``o`` an array (its nonzeros x boxes) bounding ``|computed - exact|``.
    ``outputs[o]``: the exact output's enclosure (a Box, nonzeros x boxes). ``ranges[k]`` and
    ``errors[k]``: per computing instruction index, the exact value's enclosure and the forward
    (first-pass) error bound. ``shares[key]``: each instruction's (or input's, ``("input", i, j)``)
    part of the bound, an array (all outputs' nonzeros in order x boxes).
    """

    bounds: list[np.ndarray]
    outputs: list[Box]
    ranges: dict[int, Box]
    errors: dict[int, np.ndarray]
    shares: dict[object, np.ndarray]

    def dominant(self, output: int, nonzero: int, count: int = 3) -> list[tuple[object, float]]:
        """The ``count`` largest shares of one output's bound (their largest over the boxes), largest first."""
        row = sum(b.shape[0] for b in self.bounds[:output]) + nonzero
        shares = ((k, float(np.max(v[row]))) for k, v in self.shares.items())
        return sorted((kv for kv in shares if kv[1] > 0), key=lambda kv: -kv[1])[:count]


@dataclass
class _Pass:
    """Per computing instruction (by index): exact range, forward error bound, perturbed range, the perturbed
    argument boxes and their derivative enclosures, and the local error bound."""

    ranges: dict[int, Box] = field(default_factory=dict)
    errors: dict[int, np.ndarray] = field(default_factory=dict)
    perturbed: dict[int, Box] = field(default_factory=dict)
    args: dict[int, list[Box]] = field(default_factory=dict)
    derivatives: dict[int, list[Box]] = field(default_factory=dict)
    local: dict[int, np.ndarray] = field(default_factory=dict)


def producers(program: Program) -> dict[int, list[int]]:
    """Per instruction, the index of the instruction that produced each argument slot."""
    latest: dict[int, int] = {}
    out: dict[int, list[int]] = {}
    for ins in program.instructions:
        if ins.name not in ("input", "const"):
            out[ins.index] = [latest[s] for s in ins.args]
        if ins.name != "output":
            latest[ins.out[0]] = ins.index
    return out


def _step(ins: Instruction, st: _Pass, prod: Sequence[int], model: LocalErrors, shape: tuple[int, ...],
          extra: np.ndarray | float = 0.0) -> None:  # fmt: skip
    """One computing instruction of a forward pass, its arguments read from their producers in ``st``."""
    k, name = ins.index, ins.name
    ra = [st.ranges[p] for p in prod]
    ea = [st.errors[p] for p in prod]
    pa = [st.perturbed[p] for p in prod]
    fun = BINARY[name] if name in BINARY else UNARY[name]
    r = fun(*ra)
    if name in JUMPS:
        # frozen at the exact value; a switch it may make is a jump (charged here or where it lands)
        eta = np.zeros(shape) + extra
        e, p = eta, _widen(r, eta)
        ders = [Box.of(np.zeros_like(x.lo)) for x in pa]
    else:
        v = fun(*pa)
        eta = np.asarray(model.bound(ins, pa, v), dtype=float) + extra
        ders = _derivatives(name, pa)
        spread = np.zeros(shape)
        for d, ek in zip(ders, ea, strict=True):
            with np.errstate(invalid="ignore", over="ignore"):
                term = np.where((ek == 0.0), 0.0, d.magnitude * ek)
            spread = spread + np.where(np.isnan(term), _INF, term)
        e = _up(spread + eta)
        p = _intersect(_widen(r, e), _widen(v, eta))
    st.ranges[k], st.errors[k], st.perturbed[k] = r, e, p
    st.args[k], st.derivatives[k], st.local[k] = pa, ders, eta


def _jumps(program: Program) -> dict[int, tuple[int, int, list[int]]]:
    """The shared-expm1 tanh pattern: product index -> (sign index, the sign's argument, the other factor's
    slice: the instructions between the argument and the other factor that depend on the argument)."""
    prod = producers(program)
    by_index = {ins.index: ins for ins in program.instructions}
    users: dict[int, list[int]] = {}
    for k, ps in prod.items():
        for q in ps:
            users.setdefault(q, []).append(k)
    out: dict[int, tuple[int, int, list[int]]] = {}
    for ins in program.instructions:
        if ins.name != "sign":
            continue
        s, a = ins.index, prod[ins.index][0]
        mine = [c for c in users.get(s, []) if by_index[c].name != "output"]
        if not mine or not all(by_index[c].name == "mul" and prod[c].count(s) == 1 for c in mine):
            continue
        for c in mine:
            q = next(x for x in prod[c] if x != s)
            # the instructions q depends on that depend on a (recomputed on the set where the sign can switch)
            depends: dict[int, bool] = {a: True}
            for j in sorted(k for k in prod if a < k <= q and by_index[k].name != "output"):
                depends[j] = any(depends.get(x, False) for x in prod[j])
            out[c] = (s, a, [j for j in sorted(depends) if j != a and depends[j] and j <= q])
    return out


def _forward(program: Program, inputs: Sequence[Box], input_errors: Sequence[np.ndarray], model: LocalErrors,
             constant_errors: Mapping[int, float]) -> _Pass:  # fmt: skip
    """The forward pass: ranges, error bounds and perturbed ranges; jumps charged as they are met."""
    shape = np.broadcast_shapes(*(b.lo.shape[1:] for b in inputs)) if inputs else ()
    prod = producers(program)
    pattern = _jumps(program)
    st = _Pass()
    for ins in program.instructions:
        k, name = ins.index, ins.name
        if name == "output":
            continue
        if name == "input":
            i, j = ins.args
            src = inputs[i]
            r = Box(np.broadcast_to(src.lo[j], shape).copy(), np.broadcast_to(src.hi[j], shape).copy())
            e = np.broadcast_to(np.asarray(input_errors[i], dtype=float)[j], shape).copy()
            st.ranges[k], st.errors[k], st.perturbed[k] = r, e, _widen(r, e)
            continue
        if name == "const":
            r = _const(shape, ins.const)
            e = np.full(shape, float(constant_errors.get(k, 0.0)))
            st.ranges[k], st.errors[k], st.perturbed[k], st.local[k] = r, e, _widen(r, e), e
            continue
        extra: np.ndarray | float = 0.0
        if name in JUMPS and not any(v[0] == k for v in pattern.values()):
            # a switch anywhere else: the full jump at the op itself (0/1 indicators by 1, sign by 2)
            can = _switches(name, [st.perturbed[p] for p in prod[k]])
            extra = np.where(can, 2.0 if name == "sign" else 1.0, 0.0)
        elif k in pattern:
            s, a, chain = pattern[k]
            can = _switches("sign", [st.perturbed[a]])
            if np.any(can):
                # sign(a~) != sign(a) only where a and a~ straddle 0, so |a| + |a~| <= |a~ - a| <= its error:
                # enclose the other factor with both the exact and the computed a in [-err, err]
                near = Box(-st.errors[a], st.errors[a].copy())
                sub = _Pass(dict(st.ranges), dict(st.errors), dict(st.perturbed))
                sub.ranges[a] = _intersect(st.ranges[a], near)
                sub.perturbed[a] = _intersect(st.perturbed[a], near)
                by_index = {i.index: i for i in program.instructions}
                for j in chain:
                    _step(by_index[j], sub, prod[j], model, shape)
                q = next(x for x in prod[k] if x != s)
                extra = np.where(can, _up(2.0 * sub.perturbed[q].magnitude * (1.0 + 1e-6)), 0.0)
        _step(ins, st, prod[k], model, shape, extra)
    return st


def _switches(op: str, args: Sequence[Box]) -> np.ndarray:
    """Where the computed arguments may switch the value of a piecewise-constant op (per box)."""
    a = args[0]
    if op in ("sign", "not"):
        return (a.lo <= 0.0) & (a.hi >= 0.0)
    b = args[1]
    if op in ("and", "or"):
        return ((a.lo <= 0.0) & (a.hi >= 0.0)) | ((b.lo <= 0.0) & (b.hi >= 0.0))
    return ~((a.hi < b.lo) | (a.lo > b.hi))


def propagate(
    program: Program,
    inputs: Sequence[Box],
    model: LocalErrors,
    input_errors: Sequence[np.ndarray] | None = None,
    constant_errors: Mapping[int, float] | None = None,
) -> Propagation:
    """Bound ``|computed - exact|`` of every output of ``program`` over the boxes.

    Parameters
    ----------
    program : Program
        The decoded SX Function (the instructions the C performs, in order).
    inputs : sequence of Box
        The exact inputs: one Box per input, first axis its nonzeros, further axes the boxes.
    model : LocalErrors
        The arithmetic (:class:`FloatModel`, or a fixed-point model).
    input_errors : sequence of arrays, optional
        Per input, per nonzero (broadcast over the boxes): how far the computed input may be from the
        exact one (default 0).
    constant_errors : mapping, optional
        Instruction index of a ``const`` -> the distance from the value the C uses to the exact number
        (default 0: the constant is exact).

    Returns
    -------
    Propagation
        ``bounds`` per output (nonzeros x boxes); infinite where nothing is proven (a range that is
        not finite, a function without contract).
    """
    shape = np.broadcast_shapes(*(b.lo.shape[1:] for b in inputs)) if inputs else ()
    if input_errors is None:
        input_errors = [np.zeros(b.lo.shape[0]) for b in inputs]
    constant_errors = dict(constant_errors or {})
    st = _forward(program, inputs, input_errors, model, constant_errors)
    # reverse pass: the adjoint of every output at once (first axis: the flattened outputs)
    offsets = np.cumsum([0, *program.output_sizes])
    n_out = int(offsets[-1])
    zero = np.zeros((n_out, *shape))
    adj: dict[int, Box] = {}
    total = np.zeros((n_out, *shape))
    terms: dict[object, np.ndarray] = {}

    def take(slot: int) -> Box:
        return adj.pop(slot, None) or Box(zero.copy(), zero.copy())

    def add(slot: int, b: Box) -> None:
        adj[slot] = _add(adj[slot], b) if slot in adj else b

    for ins in reversed(program.instructions):
        name = ins.name
        if name == "output":
            o, j = ins.out
            unit = np.zeros((n_out, *shape))
            unit[offsets[o] + j] = 1.0
            add(ins.args[0], Box(unit, unit.copy()))
            continue
        a = take(ins.out[0])
        if name == "input":
            i, j = ins.args
            m, ei = a.magnitude, np.broadcast_to(np.asarray(input_errors[i], dtype=float)[j], shape)
            with np.errstate(invalid="ignore", over="ignore"):
                share = np.where((m == 0.0) | (ei == 0.0), 0.0, m * ei)
            share = np.where(np.isnan(share), _INF, share)
            total = total + share
            terms[("input", i, j)] = share
            continue
        eta = st.local.get(ins.index)
        if eta is not None:
            m = a.magnitude
            with np.errstate(invalid="ignore", over="ignore"):
                share = np.where((m == 0.0) | (eta == 0.0), 0.0, m * eta)
            share = np.where(np.isnan(share), _INF, share)
            total = total + share
            terms[ins.index] = share
        if name == "const":
            continue
        for s, d in zip(ins.args, st.derivatives[ins.index], strict=True):
            add(s, _mul(a, Box(d.lo[None], d.hi[None])))
    total = _up(total * (1.0 + 1e-12))  # the float sums and products of the bound itself
    bounds = [total[offsets[o] : offsets[o + 1]] for o in range(len(program.output_sizes))]
    return Propagation(bounds, _output_ranges(program, st.ranges, shape), st.ranges, st.errors, terms)


def _output_ranges(program: Program, ranges: Mapping[int, Box], shape: tuple[int, ...]) -> list[Box]:
    """The exact enclosure of each output (a structural zero: exactly 0)."""
    los = [np.zeros((n, *shape)) for n in program.output_sizes]
    his = [np.zeros((n, *shape)) for n in program.output_sizes]
    latest: dict[int, int] = {}
    consts: dict[int, float] = {}
    for ins in program.instructions:
        if ins.name == "output":
            o, j = ins.out
            k = latest.get(ins.args[0])
            if k in ranges:
                los[o][j], his[o][j] = ranges[k].lo, ranges[k].hi
            elif k in consts:
                los[o][j], his[o][j] = consts[k], consts[k]
            continue
        latest[ins.out[0]] = ins.index
        if ins.name == "const":
            consts[ins.index] = float(ins.const)
    return [Box(lo, hi) for lo, hi in zip(los, his, strict=True)]


DOUBLE = FloatModel("double", 2.0**-53, 2.0**-1075)
FLOAT = FloatModel("float", 2.0**-24, 2.0**-150)

__all__ = ["DOUBLE", "FLOAT", "LIBM", "FloatModel", "LocalErrors", "Propagation", "producers", "propagate"]
