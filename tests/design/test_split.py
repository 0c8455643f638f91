"""The I&I split: antiderivatives checked by differentiation, and the velocity cancels."""

import pytest
import sympy as sp

from adaptive_of.core.errors import DesignError
from adaptive_of.core.sympy_bridge import lncosh
from adaptive_of.design.split import (
    antiderivative,
    identically_zero,
    integrability_obstacle,
    scalar_split,
    sign_as_abs,
    zero_by_exponentials,
)

e, c, q, x1, x2, z, lam, eta, g = sp.symbols("e c q x1 x2 z lambda eta gamma", real=True)


@pytest.mark.parametrize(
    "h",
    [
        e**3 + 2 * e - 1,
        sp.sin(e) + e**3,
        sp.sin(c + e) * q,
        sp.cos(2 * e - c) + sp.exp(3 * e),
        sp.tanh(q * (c - 4 * e)),
        sp.sinh(e) - sp.cosh(c - e),
        e * sp.exp(e),
    ],
)
def test_antiderivative_differentiates_back(h):
    F = antiderivative(h, e)
    dF = sp.diff(F, e).replace(lncosh, lambda u: sp.log(sp.cosh(u)))
    assert sp.simplify(dF - h) == 0
    assert sp.simplify(F.subs(e, 0)) == 0  # the integral starts at 0


def test_tanh_integrates_to_the_stable_lncosh():
    F = antiderivative(sp.tanh(q * (c - 4 * e)), e)
    assert F.has(lncosh) and not F.has(sp.log)


def test_no_closed_form_is_a_design_error():
    with pytest.raises(DesignError, match="no closed-form antiderivative"):
        antiderivative(sp.exp(e**2), e)


def test_velocity_cancels_from_the_update_law():
    # report eqs 2.30-2.38 with f = x1: the needed derivative gamma * s * xhat2
    zdot = -lam * z + eta * x1
    alpha = sp.Symbol("alpha", real=True)
    s = x2 + alpha * x1 - zdot
    needed = g * s * (-alpha * x1 + zdot)
    split = scalar_split(needed, x1, x2, sp.S.Zero, {z: zdot}, {})
    assert not split.update.has(x2)
    # d/dt(theta_hat + beta) along x1' = x2, z' = zdot equals the need, identically
    d_beta = sp.diff(split.beta, x1) * x2 + sp.diff(split.beta, z) * zdot
    assert sp.expand(split.update + d_beta - needed) == 0
    # and it is the report's beta_2 (2.38)
    assert sp.expand(split.beta - g * x1 * (-(alpha + eta) / 2 * x1 + zdot)) == 0


def test_need_not_affine_in_velocity_is_refused():
    with pytest.raises(DesignError, match="not affine"):
        scalar_split(g * x2**2, x1, x2, sp.S.Zero, {}, {})


def test_integrability_obstacle():
    a, b = sp.symbols("a b", real=True)
    assert integrability_obstacle(sp.Matrix([b, a]), [a, b]) is None  # gradient of a*b
    assert "differs" in integrability_obstacle(sp.Matrix([2 * sp.sin(b), 4 * sp.sin(a)]), [a, b])


@pytest.mark.parametrize(
    "h",
    [
        sp.exp(-(e**2)),  # sqrt(pi)/2 erf
        1 / (1 + e**2),  # atan
        1 / sp.sqrt(1 + e**2),  # asinh
        sp.Abs(e),
        e * sp.Abs(e),
        e**2 * sp.Abs(3 * e - 2),
        sp.Rational(1, 3) * e**2 + sp.Rational(3, 10) * sp.sin(sp.Rational(3, 10) * e),
    ],
)
def test_new_antiderivatives_differentiate_back_at_exact_points(h):
    F = antiderivative(h, e)
    assert F.subs(e, 0) == 0
    for p in (sp.Rational(-5, 4), sp.Rational(1, 3), sp.Rational(7, 3)):
        assert abs(sp.N((sp.diff(F, e) - h).subs(e, p), 50)) < 1e-40


def test_coefficients_stay_rational():
    F = antiderivative(e**2 + sp.sin(sp.Rational(3, 10) * e), e)
    assert not F.has(sp.Float)
    assert sp.expand(F - (e**3 / 3 + sp.Rational(10, 3) * (1 - sp.cos(sp.Rational(3, 10) * e)))) == 0


def test_erf_is_allowed_but_erfi_is_not():
    assert antiderivative(sp.exp(-(e**2)), e).has(sp.erf)
    with pytest.raises(DesignError, match="no closed-form"):
        antiderivative(sp.sin(e) / e, e)  # Si


def test_antiderivative_infinite_at_zero_is_a_design_error():
    with pytest.raises(DesignError, match="not finite at 0"):
        antiderivative(1 / e, e)


def test_abs_split_cancels_the_velocity():
    # f = |x1|: beta_1 = gamma x1|x1|/2 and d beta/d x1 = gamma |x1| needs sign(x1) x1 = |x1|
    zdot = -lam * z + eta * x1
    alpha = sp.Symbol("alpha", real=True)
    s = x2 + alpha * x1 - zdot
    split = scalar_split(g * s * sp.Abs(2 * x1 - 1), x1, x2, sp.S.Zero, {z: zdot}, {})
    assert not split.update.has(x2)
    assert sign_as_abs(sp.sign(2 * x1 - 1) * (2 * x1 - 1)) == sp.Abs(2 * x1 - 1)


def test_trigonometric_identities_are_recognised():
    assert identically_zero(sp.sin(x1) ** 2 + sp.cos(x1) ** 2 - 1)
    assert identically_zero(sp.cosh(3 * x1) ** 2 - sp.sinh(3 * x1) ** 2 - 1)
    assert identically_zero(x1 / (1 + x1**2) - 1 / (x1 + 1 / x1))
    assert not identically_zero(sp.sin(x1) ** 2 - sp.cos(x1) ** 2)
    assert not zero_by_exponentials(x1 + 1)  # no trigonometric atom: not tried
