"""Elementary functions for the fixed-point step: piecewise polynomials on a proven argument range, error proven by Arb.

A :class:`Table` replaces one unary function (``exp``, ``tanh``, ``sin``, ``1/x``, ...) on the
raw integer range its argument is proven to stay in. Where the function is flat to within a
fraction of the target at an end (``exp`` below -20, ``tanh`` beyond 10) the argument is clamped
there. The rest is cut into ``2^K`` raw units a segment; on each, ``f(m + w u)`` for the local
variable ``u`` in [-1/2, 1/2) is a polynomial of degree ``d`` fitted at Chebyshev nodes, its
coefficients rounded to integers in one Q format per degree (shared by the segments).

The error bound is proven, not sampled: on each segment, for the rounded coefficients exactly,
``sup |p(u) - f(m + w u)|`` over u in [-1/2, 1/2] is bounded by Taylor expansions of the
difference about the centres of small pieces of the segment, the remainder bounded by the
Taylor coefficient of ``f`` over the whole piece (Arb balls, :mod:`flint`), each term rounded
outward. The integer evaluation (Horner in :mod:`fixed_ops` kernels) adds its own bounded
rounding, which the fixed-point plan accounts for.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: The functions a Table can replace (CasADi's operation names), and which are monotone on their domain.
FUNCTIONS = ("exp", "expm1", "log", "log1p", "sqrt", "tanh", "sin", "cos", "atan", "sinh", "cosh", "inv")
MONOTONE = frozenset({"exp", "expm1", "log", "log1p", "sqrt", "tanh", "atan", "sinh", "inv"})
#: The open lower end of each function's domain (argument strictly above it), where there is one.
DOMAIN_LOWER = {"log": 0.0, "log1p": -1.0, "sqrt": 0.0}
DEGREES = (2, 3, 4, 5, 6, 7)
#: At most this many segments in one table (flash: (d + 1) words each).
MAX_SEGMENTS = 128
PIECES = 24  # Taylor pieces per segment in the proof
ORDER = 3  # Taylor terms beyond the degree in the proof
PREC = 128  # Arb working precision, bits

_NUMPY = {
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
    "inv": lambda x: 1.0 / x,
}


class ApproximationError(ValueError):
    """No table of at most MAX_SEGMENTS segments reaches the accuracy asked (a function singular in its range)."""


# ----------------------------------------------------------------------------------- Arb evaluations
def _arb():  # noqa: ANN202 - the flint module, imported when a table is first built
    import flint

    return flint


def value(name: str, x):  # noqa: ANN001, ANN201 - flint.arb in and out
    """``name(x)`` in Arb ball arithmetic (``x`` a ball: the result encloses the image)."""
    if name == "inv":
        return 1 / x
    return getattr(x, name)()


def series(name: str, x0, n: int) -> list:  # noqa: ANN001
    """Taylor coefficients ``f^(k)(x0) / k!``, ``k < n``, as Arb balls (``x0`` a ball: enclosures over it)."""
    fl = _arb()
    t = fl.arb_series([x0, 1], prec=n)
    if name in ("exp", "expm1"):
        c = t.exp().coeffs()
        if name == "expm1":
            c[0] = x0.expm1()
    elif name == "log":
        c = t.log().coeffs()
    elif name == "log1p":
        c = fl.arb_series([1 + x0, 1], prec=n).log().coeffs()
        c[0] = x0.log1p()
    elif name == "sqrt":
        c = t.sqrt().coeffs()
    elif name == "inv":
        c = t.inv().coeffs()
    elif name in ("sin", "cos", "atan"):
        c = getattr(t, name)().coeffs()
    elif name == "tanh":
        # tanh(x0 + s) = (T + tanh s) / (1 + T tanh s): the ball enters once, through T = tanh(x0)
        s = fl.arb_series([0, 1], prec=n)
        e = (2 * s).exp()
        th = (e - 1) / (e + 1)
        T = x0.tanh()
        c = ((th + T) / (T * th + 1)).coeffs()
    elif name in ("sinh", "cosh"):
        ep, em = t.exp(), (-t).exp()
        c = ((ep - em) / 2 if name == "sinh" else (ep + em) / 2).coeffs()
    else:
        raise ValueError(f"no series for {name}")
    c = list(c) + [fl.arb(0)] * (n - len(c))
    return c[:n]


def _up(x) -> float:  # noqa: ANN001 - an upper bound of a ball's magnitude, as a float rounded up
    v = float(x.abs_upper())
    return float(np.nextafter(v, math.inf)) if math.isfinite(v) else math.inf


def bound_on_segment(name: str, mid: float, w: float, coeffs: list, pieces: int = PIECES) -> float:
    """A proven upper bound of ``|p(u) - f(mid + w u)|`` for u in [-1/2, 1/2].

    ``coeffs`` are the exact coefficients of ``p`` in ``u`` (floats that are dyadic rationals:
    the rounded table entries over their scale), ``mid`` and ``w`` exact dyadics.
    """
    fl = _arb()
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        d = len(coeffs) - 1
        K = d + 1 + ORDER
        r = fl.arb(1) / (2 * pieces)
        worst = 0.0
        P = [fl.arb(c) for c in coeffs]
        for k in range(pieces):
            uc = fl.arb(-0.5) + (2 * k + 1) * r  # the piece's centre (exact)
            xc = fl.arb(mid) + fl.arb(w) * uc
            g = series(name, xc, K)
            Q = _taylor_shift(P, uc)  # p(uc + tau) = sum_j Q_j tau^j, exact
            total = fl.arb(0)
            for j in range(K):
                gj = g[j] * fl.arb(w) ** j
                qj = Q[j] if j <= d else fl.arb(0)
                total += (gj - qj).abs_upper() * r**j
            # the remainder: f's K-th Taylor coefficient over the whole piece
            ball = fl.arb(mid) + fl.arb(w) * fl.arb(uc.mid(), r)
            rem = series(name, ball, K + 1)[K].abs_upper() * (fl.arb(w) * r) ** K
            worst = max(worst, _up(total + rem))
        return worst
    finally:
        fl.ctx.prec = old


def _taylor_shift(P: list, c) -> list:  # noqa: ANN001
    """The coefficients of ``p(c + tau)`` in ``tau`` from those of ``p(u)`` (exact in Arb)."""
    Q = list(P)
    n = len(Q)
    for i in range(n - 1):
        for j in range(n - 2, i - 1, -1):
            Q[j] = Q[j] + c * Q[j + 1]
    return Q


# ----------------------------------------------------------------------------------- the tables
@dataclass(frozen=True)
class Table:
    """A piecewise polynomial replacing ``name`` on raw arguments in [lo, hi] (Q ``x_frac``).

    The argument is clamped to [``lo``, ``hi``] raw; segment ``i`` covers raw arguments
    ``lo + i 2^K`` up to the next, with local variable ``u = t / 2^K - 1/2`` (``t`` the offset in
    the segment) held in Q ``word`` (``u_frac``). ``coeffs[i][j]`` is coefficient j of segment i in
    Q ``coeff_frac[j]``, the format of Horner's accumulator at degree j (:func:`horner_fracs`).
    ``approx_error`` is the proven bound of ``|p - f|`` over every segment, ``tail_error`` what the
    clamps to [lo, hi] cost over ``domain`` (a flat tail's variation), in the function's unit.
    """

    name: str
    word: int
    x_frac: int
    lo: int
    hi: int
    K: int
    degree: int
    coeffs: tuple[tuple[int, ...], ...]
    coeff_frac: tuple[int, ...]
    approx_error: float
    tail_error: float
    f_range: tuple[float, float]  # an enclosure of f on [lo, hi] (real arguments)
    domain: tuple[int, int] = (0, 0)  # the raw arguments the error holds for (the clamps' tails included)

    @property
    def segments(self) -> int:
        return len(self.coeffs)

    @property
    def u_frac(self) -> int:
        """u in [-1/2, 1/2) uses the whole word: Q(word), 32 for q31."""
        return self.word

    @property
    def bytes(self) -> int:
        return self.segments * (self.degree + 1) * self.word // 8


def _frac_for(magnitude: float, word: int) -> int:
    """The most fraction bits a signed word of ``word`` bits can give a value of at most ``magnitude``."""
    if magnitude <= 0.0:
        return word + 30
    e = math.floor(math.log2(magnitude)) + 1  # 2^e > magnitude
    return word - 1 - e


def _chebyshev_fit(name: str, mid: np.ndarray, w: float, d: int) -> np.ndarray:
    """Monomial coefficients in u (u in [-1/2, 1/2]) of the degree-d interpolants at Chebyshev nodes, per segment."""
    k = np.arange(d + 1)
    nodes = 0.5 * np.cos((2 * k + 1) * np.pi / (2 * (d + 1)))  # in [-1/2, 1/2]
    V = np.vander(nodes, d + 1, increasing=True)
    with np.errstate(all="ignore"):
        vals = _NUMPY[name](mid[:, None] + w * nodes[None, :])
    return np.linalg.solve(V[None, :, :], vals[:, :, None])[:, :, 0]


def _arb_fit(name: str, mid: float, w: float, d: int) -> list:
    """The degree-d Chebyshev interpolant of ``f(mid + w u)`` on [-1/2, 1/2], monomial coefficients in u, in Arb.

    Deterministic on every machine (no LAPACK, no libm): the coefficients the table rounds to integers
    come from here, so that the same spec gives the same C everywhere.
    """
    fl = _arb()
    n = d + 1
    pi = fl.arb.pi()
    xs = [((2 * j + 1) * pi / (2 * n)).cos() for j in range(n)]  # nodes in [-1, 1]; u = x / 2
    fs = [value(name, fl.arb(mid) + fl.arb(w) * x / 2) for x in xs]
    # Chebyshev coefficients a_k = (2/n) sum_j f_j T_k(x_j), a_0 halved
    a = []
    for k in range(n):
        total = fl.arb(0)
        for x, f in zip(xs, fs, strict=True):
            total += f * (k * x.acos()).cos()
        a.append(total * 2 / n / (2 if k == 0 else 1))
    # T_k(2u) as monomials in u: T_0 = 1, T_1 = 2u, T_(k+1) = 4u T_k - T_(k-1)
    T = [[fl.arb(1)], [fl.arb(0), fl.arb(2)]]
    for k in range(1, n - 1):
        nxt = [fl.arb(0)] + [4 * c for c in T[k]]
        for i, c in enumerate(T[k - 1]):
            nxt[i] -= c
        T.append(nxt)
    coeffs = [fl.arb(0)] * n
    for k in range(n):
        for i, c in enumerate(T[k]):
            coeffs[i] += a[k] * c
    return coeffs


def _nearest(x) -> int:  # noqa: ANN001 - an Arb ball: the integer nearest its midpoint (half up)
    m = x.mid()
    f = m.floor()
    return int(f.unique_fmpz()) + (1 if m - f >= 0.5 else 0)


def _estimate(name: str, mid: np.ndarray, w: float, coeffs: np.ndarray) -> float:
    """The largest |p - f| on a fine grid (double precision): the search's estimate, not the proof."""
    u = np.linspace(-0.5, 0.5, 65)
    with np.errstate(all="ignore"):
        f = _NUMPY[name](mid[:, None] + w * u[None, :])
    p = np.polynomial.polynomial.polyval(u, coeffs.T)  # (segments, points)
    return float(np.max(np.abs(p - f)))


def _split(a: int, b: int, left: Callable[[int], bool]) -> tuple[int, int]:
    """Bisection on the integers of [a, b]: each midpoint m becomes the left end where ``left(m)``, else the right
    end; the adjacent pair the search ends on (for a predicate true up to a point: its last true and first false)."""
    while b - a > 1:
        m = (a + b) // 2
        if left(m):
            a = m
        else:
            b = m
    return a, b


def _tails(name: str, lo: int, hi: int, x_frac: int, eps: float) -> tuple[int, int, float]:
    """Raw [A, B] within [lo, hi] past which the (monotone) function moves by at most ``eps``; and that move."""
    if name not in MONOTONE:
        return lo, hi, 0.0
    fl = _arb()
    scale = fl.arb(2) ** (-x_frac)

    def f(raw: int):  # noqa: ANN202
        return value(name, fl.arb(raw) * scale)

    def move(a: int, b: int) -> float:
        return _up(f(a) - f(b))

    A, B = lo, hi
    # the lowest A with |f(lo) - f(A)| <= eps: bisect on the raw integers
    if move(lo, hi) > eps:
        A = _split(lo, hi, lambda m: move(lo, m) <= eps)[0]
        B = _split(A, hi, lambda m: move(m, hi) > eps)[1]
    else:
        A = B = lo  # flat over the whole range: a single value
    tail = max(move(lo, A), move(B, hi))
    return A, B, tail


@lru_cache(maxsize=256)
def build_table(name: str, word: int, x_frac: int, lo: int, hi: int, target: float) -> Table:
    """The cheapest table (fewest Horner steps, then fewest segments) whose proven error is within ``target``.

    Parameters
    ----------
    name : str
        One of :data:`FUNCTIONS`.
    word : {32}
        The word length of the coefficients and of the local variable.
    x_frac : int
        Fraction bits of the raw argument.
    lo, hi : int
        The raw argument's proven range (``lo <= hi``).
    target : float
        The largest error allowed, in the function's unit (approximation plus tails; the plan
        adds the integer evaluation's rounding).

    Raises
    ------
    ApproximationError
        When no table of at most :data:`MAX_SEGMENTS` segments reaches ``target`` (or the range
        leaves the function's domain), naming the function and the range.
    """
    if name not in FUNCTIONS:
        raise ApproximationError(f"{name} has no fixed-point table")
    x_lo, x_hi = lo * 2.0**-x_frac, hi * 2.0**-x_frac
    below = DOMAIN_LOWER.get(name)
    if (below is not None and not x_lo > below) or (name == "inv" and x_lo <= 0.0 <= x_hi):
        raise ApproximationError(f"{name} over [{x_lo:.6g}, {x_hi:.6g}] leaves its domain")
    A, B, tail = _tails(name, lo, hi, x_frac, target / 4.0)
    if (A - lo) + (hi - B) < (hi - lo) // 8:  # a clamp that saves less than an eighth of the range: none
        A, B, tail = lo, hi, 0.0
    span = B - A + 1
    best = None
    for d in DEGREES:
        for K in range(0, 64):
            n = -(-span // (1 << K))
            if n > MAX_SEGMENTS:
                continue
            if K > word - 1 + 31:  # a segment beyond what the local variable can resolve: not useful
                break
            starts = A + np.arange(n, dtype=np.float64) * float(1 << K)
            w = float(1 << K) * 2.0**-x_frac
            mid = starts * 2.0**-x_frac + w / 2.0
            c = _chebyshev_fit(name, mid, w, d)
            if not np.all(np.isfinite(c)):
                break
            est = _estimate(name, mid, w, c)
            if est + tail <= 0.5 * target:
                if best is None or (d, n) < (best[0], best[2]):
                    best = (d, K, n)
                continue
            break  # wider segments only get worse: next degree
        if best is not None and best[0] == d:
            break
    if best is None:
        raise ApproximationError(
            f"{name} over [{x_lo:.6g}, {x_hi:.6g}] needs more than {MAX_SEGMENTS} polynomial segments"
            f" for an error of {target:.3g}"
        )
    d, K, n = best
    # larger K (fewer segments) while the estimate allows, at this degree
    while K + 1 < 64:
        n2 = -(-span // (1 << (K + 1)))
        w2 = float(1 << (K + 1)) * 2.0**-x_frac
        mid2 = (A + np.arange(n2) * float(1 << (K + 1))) * 2.0**-x_frac + w2 / 2.0
        c2 = _chebyshev_fit(name, mid2, w2, d)
        if not (np.all(np.isfinite(c2)) and _estimate(name, mid2, w2, c2) + tail <= 0.5 * target):
            break
        K, n = K + 1, n2
    return _prove(name, word, x_frac, A, B, K, d, tail, target, (lo, hi))


def horner_fracs(maxima: list[float], word: int) -> tuple[int, ...]:
    """The Q format of each Horner accumulator ``a_j = c_j + u a_(j+1)`` (|u| <= 1/2), from the coefficients' maxima.

    The bound is the one a non-relational analysis (Eva) finds too: ``|a_j| <= max|c_j| + |a_(j+1)| / 2``
    plus a few units of rounding; the coefficients are stored in these formats, so that the
    evaluation adds each without a shift.
    """
    d = len(maxima) - 1
    out = [0] * (d + 1)
    bound = 0.0
    for j in range(d, -1, -1):
        bound = maxima[j] + bound / 2.0
        f = min(_frac_for(bound * (1 + 2.0**-16) + 4.0 * 2.0 ** -min(62, _frac_for(bound, word)), word), 62)
        out[j] = f
        bound += 3.0 * 2.0**-f  # the step's roundings, carried into the next bound
    return tuple(out)


def _prove(
    name: str, word: int, x_frac: int, A: int, B: int, K: int, d: int, tail: float, target: float,
    domain: tuple[int, int],
) -> Table:  # fmt: skip
    """Round the fitted coefficients and prove the error on every segment (raise if above ``target``)."""
    n = -(-(B - A + 1) // (1 << K))
    w = float(1 << K) * 2.0**-x_frac  # exact (a power of two)
    mids = [(A + i * (1 << K)) * 2.0**-x_frac + w / 2.0 for i in range(n)]  # exact dyadics (A, i, K integers)
    c = _chebyshev_fit(name, np.array(mids), w, d)
    fracs = horner_fracs([float(np.max(np.abs(c[:, j]))) for j in range(d + 1)], word)
    raw = tuple(tuple(int(round(c[i, j] * 2.0 ** fracs[j])) for j in range(d + 1)) for i in range(n))
    worst = 0.0
    for i in range(n):
        exact = [raw[i][j] * 2.0 ** -fracs[j] for j in range(d + 1)]  # dyadic: exact in double
        worst = max(worst, bound_on_segment(name, mids[i], w, exact))
    total = worst + tail
    if not total <= target:
        raise ApproximationError(
            f"{name} table over raw [{A}, {B}] (Q{x_frac}): proven error {total:.3g} above {target:.3g}"
        )
    fl = _arb()
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        scale = fl.arb(2) ** (-x_frac)
        if name in MONOTONE:
            ends = [value(name, fl.arb(A) * scale), value(name, fl.arb(B) * scale)]
            lo_f = min(float(e.lower()) for e in ends)
            hi_f = max(float(e.upper()) for e in ends)
        else:
            ball = value(name, (fl.arb(A) * scale).union(fl.arb(B) * scale))
            lo_f, hi_f = float(ball.lower()), float(ball.upper())
            if name in ("sin", "cos"):
                lo_f, hi_f = max(lo_f, -1.0), min(hi_f, 1.0)
    finally:
        fl.ctx.prec = old
    f_range = (float(np.nextafter(lo_f, -math.inf)), float(np.nextafter(hi_f, math.inf)))
    return Table(name, word, x_frac, A, B, K, d, raw, fracs, worst, tail, f_range, domain)


def _derivative(name: str, x):  # noqa: ANN001, ANN202 - an Arb ball of f' over the ball x (closed forms: tight)
    fl = _arb()
    if name in ("exp", "expm1"):
        return x.exp()
    if name == "log":
        return 1 / x
    if name == "log1p":
        return 1 / (1 + x)
    if name == "sqrt":
        return 1 / (2 * x.sqrt())
    if name == "tanh":  # 1 - tanh^2: from tanh at the ends (monotone), squared as an interval
        a, b = fl.arb(x.lower()).tanh(), fl.arb(x.upper()).tanh()
        hi = a * a if a.abs_upper() > b.abs_upper() else b * b
        lo = fl.arb(0) if x.lower() <= 0 <= x.upper() else (a * a if a.abs_upper() < b.abs_upper() else b * b)
        return 1 - lo.union(hi)
    if name == "sin":
        return x.cos()
    if name == "cos":
        return -x.sin()
    if name == "atan":
        return 1 / (1 + x * x)
    if name == "sinh":
        return x.cosh()
    if name == "cosh":
        return x.sinh()
    if name == "inv":
        return -1 / (x * x)
    raise ValueError(f"no derivative for {name}")


def slope(name: str, lo: float, hi: float) -> tuple[float, float]:
    """An enclosure of ``f'`` over [lo, hi] (the propagation of an argument's error), as floats rounded outward."""
    fl = _arb()
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return -math.inf, math.inf
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        c = _derivative(name, fl.arb(lo).union(fl.arb(hi)))
        a, b = float(c.lower()), float(c.upper())
    finally:
        fl.ctx.prec = old
    if not (math.isfinite(a) and math.isfinite(b)):
        return -math.inf, math.inf
    return float(np.nextafter(a, -math.inf)), float(np.nextafter(b, math.inf))
