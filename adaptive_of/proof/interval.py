"""Exact interval arithmetic over SymPy expressions: sound enclosures from known bounds, one implementation."""

from __future__ import annotations

import sympy as sp

Interval = tuple[sp.Expr, sp.Expr]


def _imul(a: Interval, b: Interval) -> Interval:
    # 0 * oo = 0: the endpoints of closed intervals of reals (an exact 0 times any real is 0)
    prods = [sp.S.Zero if (x == 0 or y == 0) else x * y for x in a for y in b]
    return min(prods), max(prods)


def interval(expr: sp.Expr, box: dict[sp.Symbol, Interval], zero_ends_open: bool = False) -> Interval | None:
    """An enclosure ``[lo, hi]`` of ``expr`` over ``box`` by exact interval arithmetic; None if unsupported.

    Symbols not in ``box`` range over all reals. Rationals stay exact; tanh, sin, cos and erf
    are enclosed in [-1, 1]. The enclosure is an upper bound of the range, not always tight.
    A reciprocal over an interval that holds 0 is refused, unless ``zero_ends_open`` and 0 is
    only an end (a known sign, ``m >= 0``, of a parameter that divides: 1/m over m > 0 is
    ``[1/hi, oo)``).
    """
    if expr.is_number:
        v = sp.nsimplify(expr) if expr.is_Float else expr
        return (v, v) if v.is_real else None
    if expr.is_Symbol:
        return box.get(expr, (-sp.oo, sp.oo))
    parts = [interval(a, box, zero_ends_open) for a in expr.args]
    if any(p is None for p in parts):
        return None
    if expr.is_Add:
        return sum((p[0] for p in parts), sp.S.Zero), sum((p[1] for p in parts), sp.S.Zero)
    if expr.is_Mul:
        out: Interval = (sp.S.One, sp.S.One)
        for p in parts:
            out = _imul(out, p)
        return out
    if expr.is_Pow:
        (lo, hi), n = parts[0], expr.args[1]
        if not n.is_Integer:
            return None
        if n < 0:
            if lo <= 0 <= hi and not (zero_ends_open and (lo < 0) != (hi > 0)):
                return None  # 1/x over an interval that holds 0
            # 0 at an end: 1/x is unbounded on that side (x = 0 itself has no value)
            if lo >= 0:
                lo, hi = (sp.S.Zero if hi == sp.oo else 1 / hi), (sp.oo if lo == 0 else 1 / lo)
            else:
                lo, hi = (-sp.oo if hi == 0 else 1 / hi), (sp.S.Zero if lo == -sp.oo else 1 / lo)
            n = -n
        cands = [lo**n, hi**n]
        if n % 2 == 0 and lo <= 0 <= hi:
            return sp.S.Zero, max(cands)
        return min(cands), max(cands)
    if expr.func in (sp.tanh, sp.sin, sp.cos, sp.erf):
        return sp.S.NegativeOne, sp.S.One
    if isinstance(expr, sp.Abs):
        lo, hi = parts[0]
        if lo <= 0 <= hi:
            return sp.S.Zero, max(-lo, hi)
        return min(abs(lo), abs(hi)), max(abs(lo), abs(hi))
    return None
