"""Exact Laurent polynomials over the rationals in SymPy atoms: the fast path of the zero test."""

from __future__ import annotations

from fractions import Fraction

import sympy as sp

from ..core import VerificationError

#: A monomial: (atom index, non-zero integer exponent) pairs sorted by index; () is 1.
Monomial = tuple[tuple[int, int], ...]
#: A Laurent polynomial: monomial -> non-zero exact rational coefficient; {} is 0.
Laurent = dict[Monomial, Fraction]


def _mono_mul(a: Monomial, b: Monomial) -> Monomial:
    if not a:
        return b
    if not b:
        return a
    exps = dict(a)
    for g, e in b:
        e += exps.get(g, 0)
        if e:
            exps[g] = e
        else:
            del exps[g]
    return tuple(sorted(exps.items()))


def _accumulate(out: Laurent, m: Monomial, c: Fraction) -> None:
    """out[m] += c in place, the monomial dropped when its coefficient cancels to 0 (c is never 0)."""
    c += out.get(m, 0)
    if c:
        out[m] = c
    else:
        del out[m]


def add(p: Laurent, q: Laurent) -> Laurent:
    """p + q (new dict)."""
    if len(p) < len(q):
        p, q = q, p
    out = dict(p)
    for m, c in q.items():
        _accumulate(out, m, c)
    return out


def mul(p: Laurent, q: Laurent) -> Laurent:
    """p * q (new dict)."""
    out: Laurent = {}
    for m1, c1 in p.items():
        for m2, c2 in q.items():
            _accumulate(out, _mono_mul(m1, m2), c1 * c2)
    return out


def power(p: Laurent, k: int) -> Laurent:
    """p**k for an integer k >= 0, by repeated squaring."""
    out: Laurent = {(): Fraction(1)}
    while k:
        if k & 1:
            out = mul(out, p)
        k >>= 1
        if k:
            p = mul(p, p)
    return out


class NotExpandableError(VerificationError):
    """The expression holds something the ring rules do not apply to (oo, zoo, nan, 1/0, an unknown object)."""


#: Applications rebuilt on canonical arguments; a Piecewise (its arguments are (value, condition)
#: pairs) is kept whole. Any other kind of expression is refused (:class:`NotExpandableError`).
_REBUILT = (sp.Function, sp.Pow, sp.Max, sp.Min)


class Expander:
    r"""Multiplies SymPy expressions out into :data:`Laurent` polynomials, exactly.

    Sums, products and integer powers are expanded; a negative power of a single term is a
    monomial with negative exponents, so :math:`\gamma^{-1}\gamma = 1`. Everything else is an
    *atom*, an independent generator: a symbol, a finite number other than a rational (a Float,
    pi, I), a function application, Max, Min or a non-integer power (its arguments first brought
    to this canonical expanded form, so :math:`\sin(a(b + c))` and :math:`\sin(ab + ac)` are one
    atom), a Piecewise as it is, and a negative power of a sum (the sum is the atom).

    Soundness: every conversion step keeps the value wherever the expression is defined (an atom
    with a negative exponent only arises from a negative power of it, so it is non-zero there), and
    a Laurent polynomial that is 0 with its atoms as independent generators is 0 at any values of
    them. So a result of 0 proves the expression identically 0 where it is defined; a non-zero
    result proves nothing (e.g. :math:`\sin^2 + \cos^2 - 1` or :math:`(a - b)/(a - b) - 1` need
    more than expansion). Whatever the ring rules do not hold for is refused with
    :class:`NotExpandableError`: a non-commutative symbol, oo, zoo and nan, a negative power of a sum
    that expands to 0, and any kind of expression not listed above (Derivative, Integral, Order,
    AccumBounds, ...).

    One expander may be reused: atoms keep their index and converted subexpressions are
    memoised (SymPy shares them heavily).
    """

    def __init__(self) -> None:
        self._index: dict[sp.Expr, int] = {}
        self._atoms: list[sp.Expr] = []
        self._memo: dict[sp.Expr, Laurent] = {}
        self._denominators: set[int] = set()  # atoms that are sums under a negative power

    def _atom(self, e: sp.Expr, exponent: int = 1) -> Laurent:
        i = self._index.get(e)
        if i is None:
            i = self._index[e] = len(self._atoms)
            self._atoms.append(e)
        return {((i, exponent),): Fraction(1)}

    def convert(self, e: sp.Expr) -> Laurent:
        """The Laurent polynomial equal to ``e`` (do not mutate the result: it may be memoised).

        Raises :class:`NotExpandableError` for what the ring rules do not cover (see the class).
        """
        hit = self._memo.get(e)
        if hit is not None:
            return hit
        out = self._convert(e)
        self._memo[e] = out
        return out

    def _convert(self, e: sp.Expr) -> Laurent:
        if not isinstance(e, sp.Expr) or not e.is_commutative:
            raise NotExpandableError(f"{type(e).__name__}: not a commutative scalar expression")
        if e.is_Rational:
            return {(): Fraction(int(e.p), int(e.q))} if e != 0 else {}
        if e.is_Symbol:
            return self._atom(e)
        if e.is_Atom:  # a number or constant other than a rational: an atom when finite
            if e.is_finite is not True:  # oo - oo, zoo - zoo, nan - nan are not 0
                raise NotExpandableError(f"non-finite number {e}")
            return self._atom(e)
        if e.is_Add:
            out: Laurent = {}
            for a in e.args:
                out = add(out, self.convert(a))
            return out
        if e.is_Mul:  # every factor converted, none skipped after a 0: a 1/0 among them is refused
            out = {(): Fraction(1)}
            for a in e.args:
                out = mul(out, self.convert(a))
            return out
        if e.is_Pow and e.exp.is_Integer:
            k = int(e.exp)
            base = self.convert(e.base)
            if k >= 0:
                return power(base, k)
            if not base:
                raise NotExpandableError(f"a negative power {k} of an expression that expands to 0")
            if len(base) == 1:  # c * m to the power -|k|: (1/c^|k|) * m^k
                ((m, c),) = base.items()
                return {tuple((g, x * k) for g, x in m): Fraction(1) / c ** (-k)}
            out = self._atom(self.expr(base), k)
            self._denominators.add(next(iter(out))[0][0])
            return out
        if isinstance(e, sp.Piecewise):
            return self._atom(e)
        if isinstance(e, _REBUILT) and all(isinstance(a, sp.Expr) for a in e.args):
            return self._atom(e.func(*(self.expr(self.convert(a)) for a in e.args), evaluate=False))
        raise NotExpandableError(f"{type(e).__name__} is not expanded")

    def is_zero(self, e: sp.Expr) -> bool:
        r"""Is ``e`` identically 0 (True is a proof; False proves nothing), reading ``sign(u)`` as :math:`|u|/u`?

        Beyond the expansion (:meth:`convert`), three exact steps, each multiplying by something
        non-zero where e is defined, so that a 0 at the end is e = 0 there:

        - with :math:`S_i = \operatorname{sign} u_i` and :math:`S_i^2 = 1` (u_i non-zero), e is
          multilinear in the S_i, :math:`e = \sum_T P_T \prod_{i \in T} S_i`; times :math:`\prod_i u_i`
          every :math:`S_i u_i` is :math:`|u_i|`: :math:`\sum_T P_T \prod_{i \in T} |u_i| \prod_{i \notin T}
          u_i`, with no division (0 there is e = 0 wherever every u_i is non-zero, and by continuity
          everywhere: ``sign`` comes from differentiating :math:`|u|` in continuous expressions);
        - :math:`|u|^{2k + r} = (u^2)^k |u|^r` (the atoms stand for real signals);
        - every negative power :math:`D^{-k}` of a sum cleared by multiplying by :math:`D^K`, K its
          largest k, so that :math:`(a - b)/(a - b) - 1` is 0.

        SymPy's ``cancel`` after :math:`\operatorname{sign} u = |u|/u` gives the same answers at the cost
        of a common denominator of the whole expression (seconds for a tracking beta with ``x2*abs(x2)``).
        """
        p = self.convert(e)
        signs = {i: a for i, a in enumerate(self._atoms) if isinstance(a, sp.sign)}
        if signs:
            groups: dict[frozenset[int], Laurent] = {}
            for m, c in p.items():
                rest = tuple((g, x) for g, x in m if g not in signs)
                odd = frozenset(g for g, x in m if g in signs and x % 2)
                _accumulate(groups.setdefault(odd, {}), rest, c)
            p = {}
            for odd, part in groups.items():
                for i in sorted(signs):
                    u = signs[i].args[0]
                    part = mul(part, self.convert(sp.Abs(u)) if i in odd else self.convert(u))
                p = add(p, part)
        p = self._even_abs(p)
        if not p:
            return True
        for g in sorted(self._denominators):
            low = min((x for m in p for h, x in m if h == g), default=0)
            if low >= 0:
                continue
            base = self.convert(self._atoms[g])
            out: Laurent = {}
            for m, c in p.items():
                x = dict(m).get(g, 0)
                rest = {tuple((h, y) for h, y in m if h != g): c}
                out = add(out, mul(rest, power(base, x - low)))
            p = self._even_abs(out)
            if not p:
                return True
        return False

    def _even_abs(self, p: Laurent) -> Laurent:
        r""":math:`|u|^{2k + r} = (u^2)^k |u|^r` in every monomial (u real: the atoms stand for real signals)."""
        absolute = {i: a.args[0] for i, a in enumerate(self._atoms) if isinstance(a, sp.Abs)}
        if not p or not any(g in absolute and x >= 2 for m in p for g, x in m):
            return p
        out: Laurent = {}
        for m, c in p.items():
            term: Laurent = {tuple((g, x) for g, x in m if not (g in absolute and x >= 2)): c}
            for g, x in m:
                if g in absolute and x >= 2:
                    term = mul(term, power(self.convert(absolute[g]), 2 * (x // 2)))
                    if x % 2:
                        term = mul(term, {((g, 1),): Fraction(1)})
            out = add(out, term)
        return out

    def expr(self, p: Laurent) -> sp.Expr:
        """The SymPy expression of a Laurent polynomial (a sum of monomials)."""
        terms = []
        for m, c in p.items():
            factors = [self._atoms[g] ** x for g, x in m]
            terms.append(sp.Mul(sp.Rational(c.numerator, c.denominator), *factors))
        return sp.Add(*terms)
