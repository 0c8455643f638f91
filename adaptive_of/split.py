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

import sympy as sp

from .errors import DesignError
from .sympy_bridge import lncosh

# Antiderivatives of h(q*e + c) in e, divided by q afterwards.
_ANTIDERIVATIVES = {
    sp.sin: lambda u: -sp.cos(u),
    sp.cos: sp.sin,
    sp.exp: sp.exp,
    sp.sinh: sp.cosh,
    sp.cosh: sp.sinh,
    sp.tanh: lncosh,
}
_ALLOWED_FUNCS = (sp.sin, sp.cos, sp.tan, sp.exp, sp.log, sp.tanh, sp.sinh, sp.cosh, sp.Abs, lncosh)


def _integrate_term(term: sp.Expr, var: sp.Symbol) -> sp.Expr:
    coeff, rest = term.as_independent(var, as_Add=False)
    if rest == 1:
        return coeff * var
    if rest.is_polynomial(var):
        return coeff * sp.integrate(rest, var)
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

    Term by term: polynomials, :math:`h(q v + c)` for h in sin, cos, exp, sinh, cosh, tanh
    (tanh gives the stable :math:`\ln\cosh`), else SymPy's ``integrate``.

    Raises
    ------
    DesignError
        When no closed form in the expression syntax exists.
    """
    total = sp.S.Zero
    for term in sp.Add.make_args(sp.expand(integrand)):
        total += _integrate_term(term, var)
    return total - total.subs(var, 0)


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
    e = sp.Dummy("e", real=True)
    B = antiderivative(g.subs(x1, r1 + e), e)
    beta = B.subs(e, x1 - r1)
    d_beta = sp.diff(beta, x1) * x2 + sum(sp.diff(beta, v) * dv for v, dv in derivs.items())
    update = sp.expand(needed - d_beta)
    if update.has(x2):
        raise DesignError(f"no velocity-free split: the update law keeps x2 ({update})")
    return Split(tidy(beta.subs(pretty)), tidy(update.subs(pretty)))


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
