"""Sound enclosures of a CasADi SX Function over boxes: its instructions walked in outward-rounded intervals.

:func:`enclose` evaluates a :class:`~adaptive_of.proof.program.Program` (the decoded
instruction list of an SX Function, interpreted by :func:`~adaptive_of.proof.program.run_program`)
over boxes in interval arithmetic
whose endpoints are floats rounded outward: ``+ - * /`` are rounded to nearest and then moved
outward by more than an ulp (a correctly rounded result is within half an ulp of the exact one;
:func:`adaptive_of.proof.elementary.down`), and ``exp expm1 log log1p sqrt tanh sin cos`` are
bounded by the rigorous Taylor series of :mod:`adaptive_of.proof.elementary` (vectorised; the
tests check them against Arb), the other elementary functions at the endpoints in Arb ball
arithmetic (python-flint), whose rigorous balls are then rounded outward. Many boxes are
evaluated at once: every endpoint is a NumPy array. The walk goes by levels: the operations of one
kind whose arguments are all known are evaluated in one NumPy call over their stacked arguments
(every operation is elementwise, so each value is the one the walk in instruction order gives, to
the bit; a test compares the two), which takes the Python overhead per instruction off a program
of 10^4 instructions over a few boxes.

An enclosure that is not finite (a division by an interval holding 0, ``log`` of one reaching
0, an overflow) is returned as such: a caller reads it as "not proven", never as a value.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from . import elementary
from .program import Instruction, Program, run_program

_INF = np.inf


@dataclass(frozen=True)
class Box:
    """Intervals ``[lo, hi]`` with float endpoints, elementwise over arrays of one shape (many boxes at once)."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of(cls, lo: float | np.ndarray, hi: float | np.ndarray | None = None) -> Box:
        lo_ = np.asarray(lo, dtype=float)
        hi_ = lo_ if hi is None else np.asarray(hi, dtype=float)
        lo_, hi_ = np.broadcast_arrays(lo_, hi_)
        return cls(lo_.copy(), hi_.copy())

    @property
    def finite(self) -> np.ndarray:
        return np.isfinite(self.lo) & np.isfinite(self.hi)

    @property
    def magnitude(self) -> np.ndarray:
        """max |x| over the interval (inf where an end is not finite; nan endpoints count as inf)."""
        m = np.maximum(np.abs(self.lo), np.abs(self.hi))
        return np.where(np.isnan(m), _INF, m)

    def contains(self, x: float | np.ndarray) -> np.ndarray:
        return (self.lo <= x) & (x <= self.hi)

    def hull(self) -> tuple[float, float]:
        """The smallest interval holding every box of the array."""
        return float(np.min(self.lo)), float(np.max(self.hi))


# The hot operations of the walk: NumPy's floating-point warnings are off for the whole walk (:func:`enclose`), and
# a NaN end (inf - inf, 0 * inf) is handled where it can arise.
def _down(x: np.ndarray) -> np.ndarray:
    d = elementary.down(x)
    return np.where(d != d, -_INF, d)  # +inf - inf: an overflowed end, no lower bound


def _up(x: np.ndarray) -> np.ndarray:
    u = elementary.up(x)
    return np.where(u != u, _INF, u)


def _outward(x: np.ndarray, lower: bool) -> np.ndarray:
    """``_down(x)`` (``lower``) or ``_up(x)`` written over ``x``, a fresh array of the caller's: the same operations
    (elementary.down's and up's) with one temporary instead of five, for the walk's large arrays."""
    if not isinstance(x, np.ndarray) or x.ndim == 0:  # a NumPy scalar: not writable
        return _down(x) if lower else _up(x)
    t = np.abs(x)
    t *= elementary.ULP2
    t += elementary.TINY
    if lower:
        np.subtract(x, t, out=x)
    else:
        np.add(x, t, out=x)
    np.copyto(x, -_INF if lower else _INF, where=x != x)
    return x


def _add(a: Box, b: Box) -> Box:
    # _down and _up leave no NaN end: the sum is an interval as it stands
    return Box(_outward(a.lo + b.lo, True), _outward(a.hi + b.hi, False))


def _sub(a: Box, b: Box) -> Box:
    return Box(_outward(a.lo - b.hi, True), _outward(a.hi - b.lo, False))


def _products(a: Box, b: Box) -> tuple[np.ndarray, np.ndarray]:
    p1, p2, p3, p4 = a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi
    # fmin/fmax skip a NaN (0 * inf: the exact 0 end of a closed interval times any real is 0, and a 0 end gives a
    # 0 product among the others); all four NaN stays NaN, which the outward rounding makes the whole line
    if not (isinstance(p1, np.ndarray) and p1.ndim):  # NumPy scalars
        return np.fmin(np.fmin(p1, p2), np.fmin(p3, p4)), np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))
    lo = np.fmin(p1, p2)
    np.fmin(lo, np.fmin(p3, p4), out=lo)
    np.fmax(p1, p2, out=p1)  # the maxima over the products' own arrays
    np.fmax(p3, p4, out=p3)
    return lo, np.fmax(p1, p3, out=p1)


def _exact(a: Box) -> np.ndarray:
    return a.lo == a.hi


def _mul(a: Box, b: Box) -> Box:
    lo, hi = _products(a, b)
    return Box(_outward(lo, True), _outward(hi, False))


def _div(a: Box, b: Box) -> Box:
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q = np.stack([a.lo / b.lo, a.lo / b.hi, a.hi / b.lo, a.hi / b.hi])
    bad = np.isnan(q).any(axis=0)  # inf / inf: no bound on that side
    lo = np.where(bad, -_INF, _down(np.where(np.isnan(q), 0.0, q).min(axis=0)))
    hi = np.where(bad, _INF, _up(np.where(np.isnan(q), 0.0, q).max(axis=0)))
    zero = (b.lo <= 0.0) & (b.hi >= 0.0)
    return Box(np.where(zero, -_INF, lo), np.where(zero, _INF, hi))


def _sq(a: Box) -> Box:
    with np.errstate(over="ignore"):
        l2, h2 = a.lo * a.lo, a.hi * a.hi
    span = (a.lo <= 0.0) & (a.hi >= 0.0)
    lo = np.where(span, 0.0, _down(np.minimum(l2, h2)))
    return Box(np.maximum(lo, 0.0), _up(np.maximum(l2, h2)))


def _fabs(a: Box) -> Box:
    span = (a.lo <= 0.0) & (a.hi >= 0.0)
    lo = np.where(span, 0.0, np.minimum(np.abs(a.lo), np.abs(a.hi)))
    return Box(lo, np.maximum(np.abs(a.lo), np.abs(a.hi)))


def _sign(a: Box) -> Box:
    return Box(np.sign(a.lo), np.sign(a.hi))


def _indicator(true: np.ndarray, false: np.ndarray) -> Box:
    """1 where certainly true, 0 where certainly false, [0, 1] where undecided."""
    return Box(np.where(true, 1.0, 0.0), np.where(false, 0.0, 1.0))


# ------------------------------------------------------------------------------------- elementary functions
def _arb(x: float):  # noqa: ANN202 - a flint.arb
    from flint import arb

    return arb(float(x))


def _float_down(x) -> float:  # noqa: ANN001 - an exact flint.arb point (an endpoint)
    v = float(x)
    return float(np.nextafter(v, -_INF)) if np.isfinite(v) else v


def _float_up(x) -> float:  # noqa: ANN001
    v = float(x)
    return float(np.nextafter(v, _INF)) if np.isfinite(v) else v


def _point(fun: str, x: float) -> tuple[float, float]:
    """A float interval holding ``fun(x)`` exactly (Arb at 53 bits and more, then outward)."""
    if not np.isfinite(x):
        return -_INF, _INF
    from flint import ctx

    old = ctx.prec
    ctx.prec = 80
    try:
        ball = getattr(_arb(x), fun)()
        if not ball.is_finite():
            return -_INF, _INF
        return _float_down(ball.lower()), _float_up(ball.upper())
    finally:
        ctx.prec = old


def _values(fun: str, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float bounds of ``fun`` at each ``x`` (Arb at 80 bits, then outward), once per distinct value."""
    import flint

    flat = np.asarray(xs, dtype=float).ravel()
    uniq, inv = np.unique(flat, return_inverse=True)
    lo = np.full(uniq.shape, -_INF)
    hi = np.full(uniq.shape, _INF)
    arb = flint.arb
    old = flint.ctx.prec
    flint.ctx.prec = 80
    try:
        for i, x in enumerate(uniq.tolist()):
            if not np.isfinite(x):
                continue
            ball = getattr(arb(x), fun)()
            if ball.is_finite():
                lo[i], hi[i] = float(ball.lower()), float(ball.upper())
    finally:
        flint.ctx.prec = old
    lo = np.where(np.isfinite(lo), np.nextafter(lo, -_INF), lo)
    hi = np.where(np.isfinite(hi), np.nextafter(hi, _INF), hi)
    return lo[inv].reshape(np.shape(xs)), hi[inv].reshape(np.shape(xs))


def _monotone(fun: str, domain_lo: float = -_INF, strict_lo: bool = False) -> Callable[[Box], Box]:
    """An increasing function on [domain_lo, inf): its values at the ends; outside the domain, the whole line."""

    def enclose(a: Box) -> Box:
        bad = (a.lo < domain_lo) | np.isnan(a.lo) | np.isnan(a.hi)
        if strict_lo:
            bad |= a.lo == domain_lo
        lo = _values(fun, np.where(bad, 0.0, a.lo))[0]
        hi = _values(fun, np.where(bad, 0.0, a.hi))[1]
        return Box(np.where(bad, -_INF, lo), np.where(bad, _INF, hi))

    return enclose


def _vector(fun: Callable, domain_lo: float = -_INF, strict_lo: bool = False) -> Callable[[Box], Box]:
    """An elementary function of :mod:`elementary` on boxes; below its domain (or NaN), the whole line."""

    def enclose(a: Box) -> Box:
        with np.errstate(all="ignore"):
            bad = (a.lo < domain_lo) | (strict_lo & (a.lo == domain_lo)) | np.isnan(a.lo) | np.isnan(a.hi)
            lo, hi = fun(np.where(bad, 1.0, a.lo), np.where(bad, 1.0, a.hi))
            lo = np.where(np.isnan(lo), -_INF, lo)
            hi = np.where(np.isnan(hi), _INF, hi)
        return Box(np.where(bad, -_INF, lo), np.where(bad, _INF, hi))

    return enclose


def _cosh(a: Box) -> Box:
    m = _fabs(a)
    return _monotone("cosh")(m)


UNARY: dict[str, Callable[[Box], Box]] = {
    "neg": lambda a: Box(-a.hi, -a.lo),
    "twice": lambda a: Box(2.0 * a.lo, 2.0 * a.hi),  # exact in binary floating point (or an infinite end)
    "assign": lambda a: a,
    "sq": _sq,
    "fabs": _fabs,
    "sign": _sign,
    "exp": _vector(elementary.exp),
    "expm1": _vector(elementary.expm1),
    "log": _vector(elementary.log, 0.0, strict_lo=True),
    "log1p": _vector(elementary.log1p, -1.0, strict_lo=True),
    "sqrt": _vector(elementary.sqrt, 0.0),
    "tanh": _vector(elementary.tanh),
    "atan": _monotone("atan"),
    "asinh": _monotone("asinh"),
    "sinh": _monotone("sinh"),
    "cosh": _cosh,
    "sin": _vector(elementary.sin),
    "cos": _vector(elementary.cos),
    "tan": lambda a: _div(_vector(elementary.sin)(a), _vector(elementary.cos)(a)),  # a pole inside: no bound
    "inv": lambda a: _div(Box.of(np.ones_like(a.lo)), a),
    "not": lambda a: _indicator((a.lo == 0.0) & (a.hi == 0.0), (a.lo > 0.0) | (a.hi < 0.0)),
}

BINARY: dict[str, Callable[[Box, Box], Box]] = {
    "add": _add,
    "sub": _sub,
    "mul": _mul,
    "div": _div,
    "fmin": lambda a, b: Box(np.minimum(a.lo, b.lo), np.minimum(a.hi, b.hi)),
    "fmax": lambda a, b: Box(np.maximum(a.lo, b.lo), np.maximum(a.hi, b.hi)),
    "le": lambda a, b: _indicator(a.hi <= b.lo, a.lo > b.hi),
    "lt": lambda a, b: _indicator(a.hi < b.lo, a.lo >= b.hi),
    "eq": lambda a, b: _indicator(_exact(a) & _exact(b) & (a.lo == b.lo), (a.hi < b.lo) | (a.lo > b.hi)),
    "ne": lambda a, b: _indicator((a.hi < b.lo) | (a.lo > b.hi), _exact(a) & _exact(b) & (a.lo == b.lo)),
    "and": lambda a, b: _indicator(
        ((a.lo > 0) | (a.hi < 0)) & ((b.lo > 0) | (b.hi < 0)),
        ((a.lo == 0) & (a.hi == 0)) | ((b.lo == 0) & (b.hi == 0)),
    ),
    "or": lambda a, b: _indicator(
        (a.lo > 0) | (a.hi < 0) | (b.lo > 0) | (b.hi < 0), (a.lo == 0) & (a.hi == 0) & (b.lo == 0) & (b.hi == 0)
    ),
    # if_else_zero(c, x): x where c != 0, 0 where c == 0; undecided c: the hull of x and 0
    "if_else_zero": lambda c, x: _if_else_zero(c, x),
    "constpow": lambda a, b: _constpow(a, b),
}


def _if_else_zero(c: Box, x: Box) -> Box:
    zero = (c.lo == 0.0) & (c.hi == 0.0)
    nonzero = (c.lo > 0.0) | (c.hi < 0.0)
    lo = np.where(zero, 0.0, np.where(nonzero, x.lo, np.minimum(x.lo, 0.0)))
    hi = np.where(zero, 0.0, np.where(nonzero, x.hi, np.maximum(x.hi, 0.0)))
    return Box(lo, hi)


def _constpow(a: Box, b: Box) -> Box:
    """x**n for an exact integer n >= 0 by repeated squaring in intervals; any other exponent: refused (whole line)."""
    n = b.lo
    if not (np.all(b.lo == b.hi) and np.all(n == np.round(n)) and np.all(n >= 0)):
        return Box(np.full_like(a.lo, -_INF), np.full_like(a.hi, _INF))
    out = Box.of(np.ones_like(a.lo))
    for k in np.unique(n):
        base, e, acc = a, int(k), Box.of(np.ones_like(a.lo))
        while e:
            if e & 1:
                acc = _mul(acc, base)
            e >>= 1
            if e:
                base = _sq(base)
        sel = n == k
        out = Box(np.where(sel, acc.lo, out.lo), np.where(sel, acc.hi, out.hi))
    return out


def enclose(
    program: Program,
    inputs: Sequence[Box],
    record: Callable[[Instruction, Box], None] | None = None,
) -> list[Box]:
    """Enclosures of every output of ``program`` over the input boxes.

    Parameters
    ----------
    program : Program
        The decoded function.
    inputs : sequence of Box
        One per input; each endpoint array has the input's number of nonzeros as its first axis
        (further axes: many boxes at once, broadcast alike for every input).
    record : callable, optional
        Called as ``record(instruction, box)`` for the value of every instruction that computes
        (the ranges of the intermediates, for round-off and fixed-point analyses).

    Returns
    -------
    list of Box
        One per output, the first axis its nonzeros.

    Examples
    --------
    >>> import casadi as ca
    >>> x = ca.SX.sym("x")
    >>> p = Program.of(ca.Function("f", [x], [x * x - 2 * x]))
    >>> lo, hi = enclose(p, [Box.of([0.0], [3.0])])[0].hull()
    >>> lo <= -1.0 and hi >= 3.0
    True
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        return _enclose(program, inputs, record)


def _enclose(program: Program, inputs: Sequence[Box], record: Callable[[Instruction, Box], None] | None) -> list[Box]:
    shape = np.broadcast_shapes(*(b.lo.shape[1:] for b in inputs)) if inputs else ()
    sched = _schedule(program)
    size = int(np.prod(shape, dtype=np.int64))
    if record is not None and sched.n_slots * size > _BATCH_FLOATS:  # a watch sees whole arrays: not cut in chunks
        return _enclose_in_order(program, inputs, record, shape)
    level0 = [np.empty((sched.n_level0, size)), np.empty((sched.n_level0, size))]
    for k, js, rows in sched.inputs:
        for side, ends in zip(level0, (inputs[k].lo, inputs[k].hi), strict=True):
            side[rows] = np.broadcast_to(ends[list(js)], (len(js), *shape)).reshape(len(js), size)
    for side in level0:
        side[sched.const_rows] = sched.const_values[:, None]
    chunk = max(1, _BATCH_FLOATS // max(sched.n_slots, 1))
    parts = [_walk_levels(sched, level0[0][:, a : a + chunk], level0[1][:, a : a + chunk], shape, record)
             for a in range(0, max(size, 1), chunk)]  # fmt: skip
    outs = []
    for o, n in enumerate(program.output_sizes):
        lo = np.concatenate([part[o][0] for part in parts], axis=1)
        hi = np.concatenate([part[o][1] for part in parts], axis=1)
        # a structural zero of an output is never written: exactly 0
        outs.append(Box(np.where(np.isnan(lo), 0.0, lo).reshape(n, *shape),
                        np.where(np.isnan(hi), 0.0, hi).reshape(n, *shape)))  # fmt: skip
    return outs


def _enclose_in_order(program: Program, inputs: Sequence[Box], record: Callable[[Instruction, Box], None] | None,
                      shape: tuple[int, ...]) -> list[Box]:  # fmt: skip
    """The walk one instruction at a time (the batched walk's reference, and a watched walk too large to batch)."""

    def apply(ins: Instruction, args: list[Box]) -> Box:
        v = BINARY[ins.name](*args) if ins.name in BINARY else UNARY[ins.name](*args)
        if record is not None:
            record(ins, v)
        return v

    boxes = [[Box(np.broadcast_to(b.lo[j], shape), np.broadcast_to(b.hi[j], shape)) for j in range(b.lo.shape[0])]
             for b in inputs]  # fmt: skip
    outs = run_program(program, boxes, lambda ins: Box.of(np.full(shape, ins.const)), apply, None)
    # a structural zero of an output is never written: exactly 0
    return [_stacked(out, shape) for out in outs]


#: The batched walk's work arrays hold at most this many floats per end (a larger set of boxes is walked in chunks).
_BATCH_FLOATS = 1 << 22


@dataclass(frozen=True, eq=False)
class _Schedule:
    """A program's instructions grouped by level (the longest chain of operations behind each value) and operation:
    every operation of a group reads values of lower levels only, so the group is one elementwise NumPy evaluation
    over the stacked arguments. Each value has a row of the work arrays, reused once its last reader has run."""

    n_slots: int
    n_level0: int  # the inputs and constants: rows 0 .. n_level0 - 1
    inputs: tuple[tuple[int, tuple[int, ...], np.ndarray], ...]  # (input, its nonzeros, their rows)
    const_rows: np.ndarray
    const_values: np.ndarray
    groups: tuple[tuple[str, tuple[Instruction, ...], tuple[np.ndarray, ...], np.ndarray], ...]  # name, ins, args, out
    outputs: tuple[tuple[np.ndarray, np.ndarray], ...]  # per output: the nonzeros written and their rows
    output_sizes: tuple[int, ...]


_SCHEDULES: dict[int, tuple[Program, _Schedule]] = {}


def _schedule(program: Program) -> _Schedule:
    hit = _SCHEDULES.get(id(program))
    if hit is not None and hit[0] is program:
        return hit[1]
    if len(_SCHEDULES) > 256:
        _SCHEDULES.clear()
    sched = _make_schedule(program)
    _SCHEDULES[id(program)] = (program, sched)
    return sched


def _make_schedule(program: Program) -> _Schedule:
    level: list[int] = []  # per value
    where: dict[int, int] = {}  # work slot -> the value it holds
    inputs: dict[int, list[tuple[int, int]]] = {}  # input -> (nonzero, value)
    consts: list[tuple[int, float]] = []
    ops: list[tuple[Instruction, tuple[int, ...], int]] = []  # (instruction, argument values, its value)
    outs: list[dict[int, int]] = [{} for _ in program.output_sizes]
    for ins in program.instructions:
        if ins.name == "output":
            outs[ins.out[0]][ins.out[1]] = where[ins.args[0]]
            continue
        v = len(level)
        if ins.name == "input":
            inputs.setdefault(ins.args[0], []).append((ins.args[1], v))
            level.append(0)
        elif ins.name == "const":
            consts.append((v, float(ins.const)))
            level.append(0)
        else:
            args = tuple(where[s] for s in ins.args)
            ops.append((ins, args, v))
            level.append(1 + max((level[a] for a in args), default=0))
        where[ins.out[0]] = v
    # the groups, in level order; constpow alone (its exponent is checked over the whole array)
    keyed: dict[tuple, list[tuple[Instruction, tuple[int, ...], int]]] = {}
    for op in ops:
        ins = op[0]
        keyed.setdefault((level[op[2]], ins.name, ins.index if ins.name == "constpow" else -1), []).append(op)
    order = sorted(keyed, key=lambda k: (k[0], keyed[k][0][0].index))
    last = {}  # value -> the last group that reads it
    for g, key in enumerate(order):
        for _, args, _ in keyed[key]:
            for a in args:
                last[a] = g
    kept = {v for out in outs for v in out.values()}
    row: dict[int, int] = {}
    level0 = [v for v in range(len(level)) if level[v] == 0]
    for v in level0:
        row[v] = len(row)
    free: list[int] = [row[v] for v in level0 if v not in kept and v not in last]
    n_slots = len(row)
    groups = []
    for g, key in enumerate(order):
        members = keyed[key]
        out_rows = []
        for _, _, v in members:
            if free:
                row[v] = free.pop()
            else:
                row[v] = n_slots
                n_slots += 1
            out_rows.append(row[v])
        args = tuple(np.array([row[m[1][i]] for m in members]) for i in range(len(members[0][1])))
        groups.append((key[1], tuple(m[0] for m in members), args, np.array(out_rows)))
        done = {a for _, args, _ in members for a in args if last[a] == g}
        done |= {v for _, _, v in members if v not in last}  # read by nothing
        free += sorted(row[a] for a in done if a not in kept)
    return _Schedule(
        n_slots,
        len(level0),
        tuple((k, tuple(j for j, _ in pairs), np.array([row[v] for _, v in pairs])) for k, pairs in inputs.items()),
        np.array([row[v] for v, _ in consts], dtype=int),
        np.array([c for _, c in consts], dtype=float),
        tuple(groups),
        tuple((np.array(list(o.keys()), dtype=int), np.array([row[v] for v in o.values()], dtype=int)) for o in outs),
        program.output_sizes,
    )


def _walk_levels(sched: _Schedule, lo0: np.ndarray, hi0: np.ndarray, shape: tuple[int, ...],
                 record: Callable[[Instruction, Box], None] | None) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """The schedule's groups over columns of boxes (level-0 rows given); per output, its ends (NaN: not written)."""
    width = lo0.shape[1]
    lo, hi = np.empty((sched.n_slots, width)), np.empty((sched.n_slots, width))
    lo[: sched.n_level0], hi[: sched.n_level0] = lo0, hi0
    for name, members, args, out in sched.groups:
        fun = BINARY[name] if name in BINARY else UNARY[name]
        v = fun(*[Box(lo[a], hi[a]) for a in args])
        lo[out], hi[out] = v.lo, v.hi
        if record is not None:
            for j, ins in enumerate(members):
                record(ins, Box(v.lo[j].reshape(shape), v.hi[j].reshape(shape)))
    outs = []
    for (nz, rows), n in zip(sched.outputs, sched.output_sizes, strict=True):
        o_lo, o_hi = np.full((n, width), np.nan), np.full((n, width), np.nan)
        o_lo[nz], o_hi[nz] = lo[rows], hi[rows]
        outs.append((o_lo, o_hi))
    return outs


def _stacked(values: list[Box | None], shape: tuple[int, ...]) -> Box:
    """One output's nonzeros as one Box (first axis the nonzeros); a structural zero (None, or a NaN end) is 0."""
    lo, hi = np.full((len(values), *shape), np.nan), np.full((len(values), *shape), np.nan)
    for j, v in enumerate(values):
        if v is not None:
            lo[j], hi[j] = v.lo, v.hi
    return Box(np.where(np.isnan(lo), 0.0, lo), np.where(np.isnan(hi), 0.0, hi))


def ranges(program: Program, inputs: Sequence[Box]) -> dict[int, Box]:
    """The enclosure of every computing instruction's value over the boxes, by instruction index."""
    out: dict[int, Box] = {}

    def keep(ins: Instruction, box: Box) -> None:
        out[ins.index] = box

    enclose(program, inputs, keep)
    return out
