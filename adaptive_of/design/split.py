"""The Immersion-and-Invariance split of an estimate derivative into d/dt beta + a velocity-free rest.

Report eqs 2.30-2.38 and 4.32-4.40: the Lyapunov argument needs
``d/dt(theta_hat + beta) = N``, where N is affine in the unmeasured velocity x2,
``N = N0 + g * x2``. With ``beta = int_0^{e1} g(r1 + sigma, ...) d sigma`` (the other measured
signals frozen), ``d beta / d x1 = g`` and the velocity cancels from
``theta_hat_dot = N - d/dt beta``. In the vector case ``d beta / d x1 = g`` needs the
Jacobian of g to be symmetric: the integrability obstacle of report Ch. 3.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mpmath
import sympy as sp

from ..core import DesignError, lncosh

# Antiderivatives of h(q*e + c) in e, divided by q afterwards.
_ANTIDERIVATIVES = {
    sp.sin: lambda u: -sp.cos(u),
    sp.cos: sp.sin,
    sp.exp: sp.exp,
    sp.sinh: sp.cosh,
    sp.cosh: sp.sinh,
    sp.tanh: lncosh,
    sp.atan: lambda u: u * sp.atan(u) - sp.log(1 + u**2) / 2,
    sp.asinh: lambda u: u * sp.asinh(u) - sp.sqrt(1 + u**2),
}
# The functions the expression syntax (and C99) can write; an antiderivative may use only these.
_ALLOWED_FUNCS = (
    sp.sin,
    sp.cos,
    sp.tan,
    sp.exp,
    sp.log,
    sp.tanh,
    sp.sinh,
    sp.cosh,
    sp.Abs,
    sp.erf,
    sp.atan,
    sp.asinh,
    lncosh,
)


def _integrate_abs(rest: sp.Expr, var: sp.Symbol) -> sp.Expr | None:
    r"""An antiderivative of :math:`P(v)\,|u|` with P a polynomial and u linear in v, or None.

    SymPy leaves these unevaluated. With :math:`u = q (v - v_0)` and
    :math:`H(v) = \int_{v_0}^{v} P u`, which has a double root at :math:`v_0`, the
    antiderivative is :math:`|u|\, H / u`, a polynomial times :math:`|u|` (continuous at
    :math:`v_0`).
    """
    factors = sp.Mul.make_args(rest)
    absf = [f for f in factors if isinstance(f, sp.Abs)]
    if len(absf) != 1:
        return None
    u = absf[0].args[0]
    P = sp.Mul(*[f for f in factors if f is not absf[0]])
    if not P.is_polynomial(var) or not u.is_polynomial(var) or sp.degree(u, var) != 1:
        return None
    (v0,) = sp.solve(u, var)
    H = sp.integrate(P * u, var)
    Q = sp.cancel((H - H.subs(var, v0)) / u)
    if not Q.is_polynomial(var):
        return None
    return sp.Abs(u) * sp.expand(Q)


def _integrate_term(term: sp.Expr, var: sp.Symbol) -> sp.Expr:
    coeff, rest = term.as_independent(var, as_Add=False)
    if rest == 1:
        return coeff * var
    if rest.is_polynomial(var):
        return coeff * sp.integrate(rest, var)
    if rest.has(sp.Abs):
        F = _integrate_abs(rest, var)
        if F is not None:
            return coeff * F
    if isinstance(rest, sp.Function) and rest.func in _ANTIDERIVATIVES:
        arg = rest.args[0]
        q = sp.diff(arg, var)
        if not q.has(var) and q != 0:
            return coeff * _ANTIDERIVATIVES[rest.func](arg) / q
    result = sp.integrate(rest, var)
    bad = [f for f in result.atoms(sp.Function) if not isinstance(f, _ALLOWED_FUNCS)]
    if result.has(sp.Integral) or result.has(sp.Piecewise) or bad:
        raise DesignError(
            f"no closed-form antiderivative of {rest} in the expression syntax, so no I&I split (beta) exists"
        )
    return coeff * result


def antiderivative(integrand: sp.Expr, var: sp.Symbol) -> sp.Expr:
    r"""The definite integral :math:`\int_0^{v} h(\sigma)\, d\sigma` in closed form.

    Term by term: polynomials, :math:`h(q v + c)` for h in sin, cos, exp, sinh, cosh, tanh,
    abs (tanh gives the stable :math:`\ln\cosh`, abs :math:`u|u|/2`), else SymPy's
    ``integrate``, whose answer may use only functions the expression syntax writes
    (erf, atan, asinh among them). Coefficients stay exact rationals.

    Raises
    ------
    DesignError
        When no closed form in the expression syntax exists.
    """
    total = sp.S.Zero
    for term in sp.Add.make_args(sp.expand(integrand)):
        total += _integrate_term(term, var)
    at0 = total.subs(var, 0)
    if at0.has(sp.zoo, sp.oo, -sp.oo, sp.nan) or at0.is_finite is False:
        raise DesignError(
            f"the antiderivative {total} of {integrand} is not finite at 0, so beta (integrated from 0) does not exist"
        )
    return total - at0


def sign_as_abs(expr: sp.Expr) -> sp.Expr:
    r"""Write :math:`\operatorname{sign} u` as :math:`|u|/u`, so that :math:`u \operatorname{sign} u`
    (from :math:`(u|u|/2)' = |u|`) cancels to :math:`|u|`.

    The two agree for every :math:`u \ne 0`; the expressions this is used on are continuous,
    so an identity proved after the rewrite holds at :math:`u = 0` too.
    """
    if not expr.has(sp.sign):
        return expr
    args = {f.args[0] for f in expr.atoms(sp.sign)}
    out = expr.replace(sp.sign, lambda u: sp.Abs(u) / u)
    # SymPy's product rules cancel u**k * u**-1 of one u by themselves (the derivative of u**2*|u|); a 1/u
    # left over only cancels over a common denominator, which costs seconds on a large expression
    if any(out.has(1 / u) for u in args):
        return sp.cancel(out)
    return out


_TRIG = (sp.sin, sp.cos, sp.tan, sp.sinh, sp.cosh, sp.tanh)
#: The exponential rewrite is tried only on residuals of at most this many terms.
MAX_REWRITE_TERMS = 400


def _nonzero_somewhere(terms: tuple[sp.Expr, ...]) -> bool:
    """Does the sum of ``terms`` evaluate clearly away from 0 at one rational point (50 digits)?

    A cheap refutation before the costly rewrite: a failing check's residual is seldom 0 at a
    generic point. True only when the value exceeds the rounding of the terms by far.
    """
    syms = sorted(set().union(*(t.free_symbols for t in terms)), key=lambda v: v.name)
    point = {v: sp.Rational(3 + 2 * i, 7 + 3 * i) for i, v in enumerate(syms)}  # generic, away from 0
    plain = [t.replace(lncosh, lambda u: sp.log(sp.cosh(u))) for t in terms]
    try:
        with mpmath.workdps(50):
            fn = sp.lambdify(syms, plain, "mpmath")
            values = fn(*[mpmath.mpf(p.p) / p.q for p in point.values()])
            total, size = abs(mpmath.fsum(values)), mpmath.fsum(abs(v) for v in values)
            return bool(mpmath.isfinite(size) and total > mpmath.mpf("1e-30") * (1 + size))
    except (TypeError, ValueError, ArithmeticError, NameError):  # complex or undefined there: no refutation
        return False


def zero_by_exponentials(expr: sp.Expr) -> bool:
    r"""Is ``expr`` (with trigonometric or hyperbolic atoms) identically 0 once they are written as exponentials?

    Expansion treats sin and cos as independent atoms, so :math:`\sin^2 u + \cos^2 u - 1`
    survives it; written with :math:`e^{\pm i u}` it expands to 0. A True answer is a proof.
    """
    terms = sp.Add.make_args(expr)
    if not expr.has(*_TRIG) or len(terms) > MAX_REWRITE_TERMS or _nonzero_somewhere(terms):
        return False
    e = sp.expand(expr.rewrite(sp.exp))
    if e == 0:
        return True
    num, _ = sp.fraction(sp.together(e))
    return sp.expand(num) == 0


def identically_zero(expr: sp.Expr) -> bool:
    """Is ``expr`` 0 identically: by expansion, over a common denominator, or via exponentials."""
    e = sp.expand(expr)
    if e == 0:
        return True
    num, _ = sp.fraction(sp.together(e))
    num = sp.expand(num)
    return num == 0 or zero_by_exponentials(num)


@dataclass(frozen=True)
class Split:
    """beta and the velocity-free update law for one estimate, in SymPy."""

    beta: sp.Expr
    update: sp.Expr


def tidy(expr: sp.Expr) -> sp.Expr:
    """Expand, then collect on the transcendental atoms, for printing."""
    expr = sp.expand(expr)
    atoms = sorted(expr.atoms(sp.Function), key=sp.default_sort_key)
    if atoms:
        expr = sp.collect(expr, atoms, func=sp.factor)
    return sp.factor_terms(expr)


def scalar_split(
    needed: sp.Expr,
    x1: sp.Symbol,
    x2: sp.Symbol,
    r1: sp.Expr,
    derivs: Mapping[sp.Symbol, sp.Expr],
    pretty: Mapping[sp.Symbol, sp.Expr],
) -> Split:
    r"""Split :math:`N = \frac{d}{dt}(\hat\theta + \beta)` for a scalar position x1.

    Parameters
    ----------
    needed : sympy.Expr
        N, in x1, x2 and signals whose time derivatives are in ``derivs``.
    x1, x2 : sympy.Symbol
        Measured position and unmeasured velocity; :math:`\dot x_1 = x_2`.
    r1 : sympy.Expr
        The position reference (0 for stabilization); beta integrates over
        :math:`e_1 = x_1 - r_1` from 0, so that beta vanishes with the error.
    derivs : mapping
        Time derivative of every other signal N may contain (x2-free).
    pretty : mapping
        Substitutions applied to the results for printing (e.g. x1 -> e1 + r1), exact.

    Raises
    ------
    DesignError
        If N is not affine in x2, has no closed-form antiderivative, or the rest keeps x2.
    """
    needed = sp.expand(needed)
    g = sp.diff(needed, x2)
    if sp.expand(sp.diff(g, x2)) != 0:
        raise DesignError(f"the estimate derivative is not affine in the velocity: {needed}")
    beta = _integral_from_r1(g, x1, r1)
    # sign(u) (from |u|' in beta) written |u|/u in each partial derivative, a small expression, before the
    # products with the derivatives are expanded: cancelling over the expanded whole costs seconds
    d_beta = sign_as_abs(sp.diff(beta, x1)) * x2 + sum(sign_as_abs(sp.diff(beta, v)) * dv for v, dv in derivs.items())
    update = sp.expand(needed - d_beta)
    if update.has(x2) and identically_zero(sp.diff(update, x2)):
        # affine in x2 with a coefficient proved 0 (e.g. sin^2 + cos^2 - 1, or over a denominator)
        update = sp.expand(update.subs(x2, 0))
    if update.has(x2):
        raise DesignError(f"no velocity-free split: the update law keeps x2 ({update})")
    return Split(tidy(beta.subs(pretty)), tidy(update.subs(pretty)))


def _integral_from_r1(g: sp.Expr, x1: sp.Symbol, r1: sp.Expr) -> sp.Expr:
    r""":math:`\int_{r_1}^{x_1} g\, d\sigma` (r1 held constant): in :math:`e_1 = x_1 - r_1` from 0, else in x1.

    The integrand in e1 is g with :math:`x_1 = e_1 + r_1` substituted and expanded, which can
    hide a closed form (:math:`\cos((e_1 + r_1)^2)` against :math:`2 x_1 \cos(x_1^2)`); then g is
    integrated in x1 first, :math:`F(x_1) - F(r_1)`, so that every g whose antiderivative exists in
    the syntax for stabilization has one for tracking too. The e1 form is tried first so that
    the laws that have one keep it (and their generated C) unchanged.
    """
    e = sp.Dummy("e", real=True)
    try:
        return antiderivative(g.subs(x1, r1 + e), e).subs(e, x1 - r1)
    except DesignError:
        if r1 == 0:
            raise
    F = antiderivative(g, x1)
    return F - F.subs(x1, r1)


def integrability_obstacle(g: sp.Matrix, x1: list[sp.Symbol]) -> str | None:
    r"""Why no beta(x1) with :math:`\partial\beta/\partial x_1 = g` exists, or None if one does.

    A gradient has a symmetric Jacobian: :math:`\partial g_i/\partial x_j = \partial g_j/\partial x_i`.
    """
    n = len(x1)
    for i in range(n):
        for j in range(i + 1, n):
            a = sp.diff(g[i], x1[j])
            b = sp.diff(g[j], x1[i])
            if sp.expand(a - b) != 0:
                return f"d g[{i + 1}]/d {x1[j]} = {a} differs from d g[{j + 1}]/d {x1[i]} = {b}"
    return None
