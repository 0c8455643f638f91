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
evaluated at once: every endpoint is a NumPy array.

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


def _nan_to_whole(lo: np.ndarray, hi: np.ndarray) -> Box:
    bad = (lo != lo) | (hi != hi)
    return Box(np.where(bad, -_INF, lo), np.where(bad, _INF, hi))


def _add(a: Box, b: Box) -> Box:
    return _nan_to_whole(_down(a.lo + b.lo), _up(a.hi + b.hi))


def _sub(a: Box, b: Box) -> Box:
    return _nan_to_whole(_down(a.lo - b.hi), _up(a.hi - b.lo))


def _products(a: Box, b: Box) -> tuple[np.ndarray, np.ndarray]:
    p1, p2, p3, p4 = a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi
    # fmin/fmax skip a NaN (0 * inf: the exact 0 end of a closed interval times any real is 0, and a 0 end gives a
    # 0 product among the others); all four NaN stays NaN, which the outward rounding makes the whole line
    return np.fmin(np.fmin(p1, p2), np.fmin(p3, p4)), np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))


def _exact(a: Box) -> np.ndarray:
    return a.lo == a.hi


def _mul(a: Box, b: Box) -> Box:
    lo, hi = _products(a, b)
    return Box(_down(lo), _up(hi))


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
