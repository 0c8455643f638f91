"""Rigorous elementary functions over arrays of intervals: Taylor series in outward-rounded float arithmetic.

Each function here takes the endpoints ``lo, hi`` of many intervals (NumPy arrays) and returns
endpoints of intervals that hold the function's exact values over them. The method, per point:
an argument reduction done in interval arithmetic (``x - k ln 2``, ``x - k pi/2``, ``x = 2^e m``),
a Taylor series of the reduced argument evaluated by Horner's rule in intervals whose every
operation is rounded to nearest and then moved one ulp outward, plus a bound of the series'
remainder. The constants (``1/j!``, ``ln 2``, ``pi/2``) are intervals computed once in Arb
(python-flint). Monotone functions are bounded by their values at the two ends; ``sin`` and
``cos`` also by +-1 where an extremum may lie inside. Nothing is trusted to the platform's
libm: only ``+ - * /`` (correctly rounded in IEEE 754) and exact operations (``ldexp``,
``frexp``, ``sqrt``'s correct rounding).

An argument outside a function's domain, or a result beyond the float range, gives the whole
line (or the side that is unbounded): read as "not proven" by a caller.
"""

from __future__ import annotations

from functools import cache

import numpy as np

_INF = np.inf
Pair = tuple[np.ndarray, np.ndarray]


#: Outward rounding by a relative 2^-51 (at least twice the float spacing, so that the rounding of the
#: subtraction itself cannot undo it) plus an absolute 2^-1000 (subnormal spacing; no subnormal arithmetic, which is
#: slow): x - d is below every real that rounds to nearest to x. Ten times faster than np.nextafter.
ULP2 = 2.0**-51
TINY = 2.0**-1000


def down(x: np.ndarray) -> np.ndarray:
    """A float at or below every real whose round-to-nearest is ``x`` (NaN for x = +inf)."""
    return x - (np.abs(x) * ULP2 + TINY)


def up(x: np.ndarray) -> np.ndarray:
    """A float at or above every real whose round-to-nearest is ``x`` (NaN for x = -inf)."""
    return x + (np.abs(x) * ULP2 + TINY)


_dn, _up = down, up


def add(a: Pair, b: Pair) -> Pair:
    """[a] + [b], outward."""
    return _dn(a[0] + b[0]), _up(a[1] + b[1])


def sub(a: Pair, b: Pair) -> Pair:
    """[a] - [b], outward."""
    return _dn(a[0] - b[1]), _up(a[1] - b[0])


def mul(a: Pair, b: Pair) -> Pair:
    """[a] * [b], outward (finite operands)."""
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return _dn(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))), _up(
        np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    )


def div(a: Pair, b: Pair) -> Pair:
    """[a] / [b] for a [b] that excludes 0, outward."""
    q = (a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1])
    return _dn(np.minimum(np.minimum(q[0], q[1]), np.minimum(q[2], q[3]))), _up(
        np.maximum(np.maximum(q[0], q[1]), np.maximum(q[2], q[3]))
    )


def _const(x: np.ndarray, c: tuple[float, float]) -> Pair:
    return c[0], c[1]  # NumPy broadcasts the scalars


@cache
def _constants() -> dict[str, tuple[float, float]]:
    """Float intervals around the exact constants, from Arb at 200 bits (rounded outward once more)."""
    from flint import arb, ctx

    old = ctx.prec
    ctx.prec = 200
    try:

        def iv(b) -> tuple[float, float]:  # noqa: ANN001 - a flint.arb
            return float(np.nextafter(float(b.lower()), -_INF)), float(np.nextafter(float(b.upper()), _INF))

        out = {"ln2": iv(arb(2).log()), "pi_2": iv(arb.pi() / 2), "inv_pi_2": iv(2 / arb.pi())}
        fact = arb(1)
        for j in range(0, 40):
            if j:
                fact = fact * j
            out[f"f{j}"] = iv(1 / fact)  # 1/j!
        for j in range(0, 40):
            out[f"o{j}"] = iv(arb(1) / (2 * j + 1))  # 1/(2j+1)
        return out
    finally:
        ctx.prec = old


def _horner(r: Pair, coeffs: list[tuple[float, float]]) -> Pair:
    """sum_j c_j r^j by Horner's rule in intervals (coeffs lowest order first)."""
    acc = _const(r[0], coeffs[-1])
    for c in reversed(coeffs[:-1]):
        acc = add(mul(acc, r), _const(r[0], c))
    return acc


def _mag(p: Pair) -> np.ndarray:
    return np.maximum(np.abs(p[0]), np.abs(p[1]))


def _pow_up(m: np.ndarray, n: int) -> np.ndarray:
    """An upper bound of m^n for m >= 0 (products rounded up; no libm pow)."""
    out = np.ones_like(m)
    for _ in range(n):
        out = _up(out * m)
    return out


def _widen(p: Pair, e: np.ndarray) -> Pair:
    return _dn(p[0] - e), _up(p[1] + e)


# ------------------------------------------------------------------------------------------------------------ exp
EXP_TERMS = 15  # |r| <= 0.36: |r|^15 / 15! e^0.36 < 2e-19 (a relative 1e-18)


def _exp_reduced(r: Pair) -> Pair:
    """exp(r) for |r| <= ~0.36: the Taylor polynomial and its Lagrange remainder |r|^N/N! e^|r| (e^|r| < 2)."""
    c = _constants()
    poly = _horner(r, [c[f"f{j}"] for j in range(EXP_TERMS)])
    m = _mag(r)
    rem = _up(_pow_up(m, EXP_TERMS) * c[f"f{EXP_TERMS}"][1] * 2.0)
    return _widen(poly, rem)


def exp_points(x: np.ndarray) -> Pair:
    """An interval holding exp(x) at each point x."""
    x = np.asarray(x, dtype=float)
    c = _constants()
    with np.errstate(all="ignore"):
        k = np.round(x * (1.0 / c["ln2"][0]))
        k = np.where(np.isfinite(k), np.clip(k, -1100, 1100), 0.0)
        kl = mul((k, k), _const(x, c["ln2"]))
        r = sub((x, x), kl)
        e = _exp_reduced(r)
        ki = k.astype(np.int64)
        lo, hi = np.ldexp(e[0], ki), np.ldexp(e[1], ki)
        lo = np.where(lo < 2.3e-308, 0.0, _dn(lo))  # ldexp into the subnormals may round: outward
        hi = _up(hi)
        lo = np.where(x > 709.0, np.where(np.isfinite(lo), lo, np.finfo(float).max), lo)
        hi = np.where(x > 709.0, _INF, hi)
        lo = np.where(x < -745.0, 0.0, lo)
        hi = np.where(x < -745.0, 5e-324, hi)
        bad = np.isnan(x)
        lo = np.where(x == _INF, np.finfo(float).max, np.where(x == -_INF, 0.0, lo))
        hi = np.where(x == -_INF, 5e-324, hi)
    return np.where(bad, -_INF, lo), np.where(bad, _INF, hi)


def expm1_points(x: np.ndarray) -> Pair:
    """An interval holding exp(x) - 1: its own series near 0 (no cancellation), exp - 1 elsewhere."""
    x = np.asarray(x, dtype=float)
    c = _constants()
    small = np.abs(x) <= 0.35
    near = far = (x, x)  # each branch evaluated only where some point takes it: the other's values are not read
    if np.any(small):
        xs = np.where(small, x, 0.0)
        r = (xs, xs)
        poly = mul(_horner(r, [c[f"f{j + 1}"] for j in range(EXP_TERMS - 1)]), r)  # x (1 + x/2 + ...)
        rem = _up(_pow_up(np.abs(xs), EXP_TERMS) * c[f"f{EXP_TERMS}"][1] * 2.0)
        near = _widen(poly, rem)
    if not np.all(small):
        e = exp_points(np.where(small, 0.0, x))
        far = _dn(e[0] - 1.0), _up(e[1] - 1.0)
    lo = np.where(small, near[0], np.maximum(far[0], -1.0))
    hi = np.where(small, near[1], far[1])
    return lo, hi


# ------------------------------------------------------------------------------------------------------------ log
ATANH_TERMS = 11  # |s| <= 0.1716: s^23 / (23 (1 - s^2)) < 1e-19


def _atanh_series(s: Pair) -> Pair:
    """2 atanh(s) = 2 sum s^(2j+1)/(2j+1) for |s| <= 0.18, with the remainder of the geometric tail."""
    c = _constants()
    s2 = mul(s, s)
    s2 = np.maximum(s2[0], 0.0), s2[1]
    poly = mul(_horner(s2, [c[f"o{j}"] for j in range(ATANH_TERMS)]), s)
    m = _mag(s)
    rem = _up(_pow_up(m, 2 * ATANH_TERMS + 1) / ((2 * ATANH_TERMS + 1) * (1.0 - 0.04)))
    p = _widen(poly, rem)
    return 2.0 * p[0], 2.0 * p[1]  # exact


def log_points(x: np.ndarray) -> Pair:
    """An interval holding log(x) (x > 0; the whole line elsewhere, -inf..inf)."""
    x = np.asarray(x, dtype=float)
    c = _constants()
    ok = (x > 0.0) & np.isfinite(x)
    xs = np.where(ok, x, 1.0)
    m, e = np.frexp(xs)  # xs = m 2^e, m in [1/2, 1)
    big = m >= 0.7071067811865476
    m = np.where(big, m, 2.0 * m)  # m in [0.707, 1.414)
    e = np.where(big, e, e - 1).astype(float)
    num = (m - 1.0, m - 1.0)  # exact (Sterbenz)
    den = _dn(m + 1.0), _up(m + 1.0)
    s = div(num, den)
    lm = _atanh_series(s)
    out = add(mul((e, e), _const(x, c["ln2"])), lm)
    lo = np.where(ok, out[0], np.where(x == _INF, np.finfo(float).max, -_INF))
    hi = np.where(ok, out[1], _INF)
    return lo, hi


def log1p_points(x: np.ndarray) -> Pair:
    """An interval holding log(1 + x) (x > -1): 2 atanh(x / (2 + x)) near 0, log(1 + x) elsewhere."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) <= 0.25
    near = onep = a = b = (x, x)  # each branch evaluated only where some point takes it (as in expm1_points)
    if np.any(small):
        xs = np.where(small, x, 0.0)
        s = div((xs, xs), (_dn(2.0 + xs), _up(2.0 + xs)))
        near = _atanh_series(s)
    if not np.all(small):
        # 1 + x rounded: an interval [1 + x]; log is increasing
        xo = np.where(small, 1.0, x)
        onep = _dn(1.0 + xo), _up(1.0 + xo)
        a, b = log_points(onep[0]), log_points(onep[1])
    lo = np.where(small, near[0], np.where(onep[0] > 0.0, a[0], -_INF))
    hi = np.where(small, near[1], b[1])
    bad = np.isnan(x) | (x <= -1.0)
    return np.where(bad, -_INF, lo), np.where(bad, _INF, hi)


# ----------------------------------------------------------------------------------------------------- sin, cos
SIN_TERMS = 10  # |r| <= 0.8: r^21 / 21! < 2e-22
_TRIG_MAX = 1.0e8  # beyond: [-1, 1] (the reduction by k pi/2 would lose its digits)


def sincos_points(x: np.ndarray) -> tuple[Pair, Pair]:
    """Intervals holding sin(x) and cos(x) at each point (|x| <= 1e8; [-1, 1] beyond)."""
    x = np.asarray(x, dtype=float)
    c = _constants()
    ok = np.abs(x) <= _TRIG_MAX
    xs = np.where(ok, x, 0.0)
    k = np.round(xs * c["inv_pi_2"][0])
    r = sub((xs, xs), mul((k, k), _const(xs, c["pi_2"])))
    r2 = mul(r, r)
    r2 = np.maximum(r2[0], 0.0), r2[1]
    # sin r = r sum (-1)^j r^2j/(2j+1)!, cos r = sum (-1)^j r^2j/(2j)!
    sin_c = [
        (-c[f"f{2 * j + 1}"][1], -c[f"f{2 * j + 1}"][0]) if j % 2 else c[f"f{2 * j + 1}"] for j in range(SIN_TERMS)
    ]
    cos_c = [(-c[f"f{2 * j}"][1], -c[f"f{2 * j}"][0]) if j % 2 else c[f"f{2 * j}"] for j in range(SIN_TERMS)]
    m = _mag(r)
    s = _widen(mul(_horner(r2, sin_c), r), _up(_pow_up(m, 2 * SIN_TERMS + 1) * c[f"f{2 * SIN_TERMS + 1}"][1]))
    co = _widen(_horner(r2, cos_c), _up(_pow_up(m, 2 * SIN_TERMS) * c[f"f{2 * SIN_TERMS}"][1]))
    q = np.mod(k, 4.0)
    neg_s, neg_c = (-s[1], -s[0]), (-co[1], -co[0])
    sin_lo = np.select([q == 0, q == 1, q == 2], [s[0], co[0], neg_s[0]], neg_c[0])
    sin_hi = np.select([q == 0, q == 1, q == 2], [s[1], co[1], neg_s[1]], neg_c[1])
    cos_lo = np.select([q == 0, q == 1, q == 2], [co[0], neg_s[0], neg_c[0]], s[0])
    cos_hi = np.select([q == 0, q == 1, q == 2], [co[1], neg_s[1], neg_c[1]], s[1])
    clip = (lambda v: np.where(ok, np.maximum(v, -1.0), -1.0)), (lambda v: np.where(ok, np.minimum(v, 1.0), 1.0))
    return (clip[0](sin_lo), clip[1](sin_hi)), (clip[0](cos_lo), clip[1](cos_hi))


def _holds_point(lo: np.ndarray, hi: np.ndarray, offset: float, period: float) -> np.ndarray:
    """Whether [lo, hi] may hold a point offset + m period (m whole): True when unsure."""
    with np.errstate(all="ignore"):
        a = (lo - offset) / period
        b = (hi - offset) / period
        a = a - np.abs(a) * 1e-15 - 1e-15
        b = b + np.abs(b) * 1e-15 + 1e-15
        return np.floor(b) >= np.ceil(a)


def sin(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """sin over [lo, hi]."""
    return _trig(lo, hi, 0)


def cos(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """cos over [lo, hi]."""
    return _trig(lo, hi, 1)


def _trig(lo: np.ndarray, hi: np.ndarray, which: int) -> Pair:
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    both = sincos_points(np.concatenate([lo.ravel(), hi.ravel()]))[which]  # both ends in one series
    k = lo.size
    fa = both[0][:k].reshape(lo.shape), both[1][:k].reshape(lo.shape)
    fb = both[0][k:].reshape(hi.shape), both[1][k:].reshape(hi.shape)
    out_lo = np.minimum(fa[0], fb[0])
    out_hi = np.maximum(fa[1], fb[1])
    tau = 2.0 * np.pi
    top, bottom = (0.5 * np.pi, -0.5 * np.pi) if which == 0 else (0.0, np.pi)
    # the extrema sit at offset + 2 pi m; the float offsets and period are within an ulp of the true ones, which
    # the tolerance of _holds_point (a relative 1e-15 plus an absolute 1e-15 of m) covers for |x| <= 1e8
    whole = (
        ~(np.isfinite(lo) & np.isfinite(hi)) | (hi - lo >= 6.2) | (np.abs(lo) > _TRIG_MAX) | (np.abs(hi) > _TRIG_MAX)
    )
    out_hi = np.where(_holds_point(lo - 1e-7, hi + 1e-7, top, tau) | whole, 1.0, out_hi)
    out_lo = np.where(_holds_point(lo - 1e-7, hi + 1e-7, bottom, tau) | whole, -1.0, out_lo)
    return out_lo, out_hi


# ---------------------------------------------------------------------------------------------------------- tanh
def tanh_points(x: np.ndarray) -> Pair:
    """An interval holding tanh(x): E / (E + 2), E = expm1(2x), increasing in E; +-(1 - 2^-52, 1) beyond 20."""
    x = np.asarray(x, dtype=float)
    xs = np.clip(np.where(np.isnan(x), 0.0, x), -20.0, 20.0)
    e = expm1_points(2.0 * xs)  # 2x exact
    lo = div((e[0], e[0]), (_dn(e[0] + 2.0), _up(e[0] + 2.0)))[0]
    hi = div((e[1], e[1]), (_dn(e[1] + 2.0), _up(e[1] + 2.0)))[1]
    near_one = 1.0 - 2.0**-52
    lo = np.where(x >= 20.0, near_one, np.where(x <= -20.0, -1.0, lo))
    hi = np.where(x >= 20.0, 1.0, np.where(x <= -20.0, -near_one, hi))
    lo, hi = np.maximum(lo, -1.0), np.minimum(hi, 1.0)
    bad = np.isnan(x)
    return np.where(bad, -1.0, lo), np.where(bad, 1.0, hi)


# --------------------------------------------------------------------------------------------- interval versions
def monotone(points):  # noqa: ANN001, ANN201 - a point enclosure -> an interval function
    """The interval function of an increasing function given by its point enclosure: [f(lo)_lo, f(hi)_hi]."""

    def f(lo: np.ndarray, hi: np.ndarray) -> Pair:
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        a, b = points(np.concatenate([lo.ravel(), hi.ravel()]))  # both ends in one series
        k = lo.size
        return a[:k].reshape(lo.shape), b[k:].reshape(hi.shape)

    return f


exp = monotone(exp_points)
expm1 = monotone(expm1_points)
log = monotone(log_points)
log1p = monotone(log1p_points)
tanh = monotone(tanh_points)


def sqrt(lo: np.ndarray, hi: np.ndarray) -> Pair:
    """sqrt over [lo, hi] (lo >= 0; the whole line otherwise): IEEE sqrt is correctly rounded."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    ok = lo >= 0.0
    with np.errstate(invalid="ignore"):
        a = np.maximum(_dn(np.sqrt(np.where(ok, lo, 0.0))), 0.0)
        b = _up(np.sqrt(np.where(ok, hi, 0.0)))
    return np.where(ok, a, -_INF), np.where(ok, b, _INF)


__all__ = ["cos", "exp", "expm1", "log", "log1p", "sin", "sincos_points", "sqrt", "tanh"]
