"""The I&I split: antiderivatives checked by differentiation, and the velocity cancels."""

import pytest
import sympy as sp

from adaptive_of.errors import DesignError
from adaptive_of.split import antiderivative, integrability_obstacle, scalar_split
from adaptive_of.sympy_bridge import lncosh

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
