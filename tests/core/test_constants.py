"""constants: exact numbers in CasADi graphs, rounded once."""

import casadi as ca
import sympy as sp

from adaptive_of.core.constants import exact, numeric, value_of


def test_a_dyadic_number_stays_a_plain_constant():
    e = exact(sp.Rational(3, 4))
    assert e.is_constant() and float(ca.evalf(e)) == 0.75


def test_a_third_is_a_symbol_with_its_exact_value_and_one_rounding():
    e = exact(sp.Rational(1, 3))
    (sym,) = ca.symvar(e)
    assert value_of(sym.name()) == sp.Rational(1, 3)
    assert float(ca.evalf(numeric(e))) == 1 / 3  # the nearest double, once
    assert value_of("x1") is None


def test_numeric_replaces_constants_inside_larger_graphs():
    x = ca.SX.sym("x")
    e = ca.vertcat(x * exact(sp.pi), x + exact(sp.sqrt(sp.pi) / 2))
    n = numeric(e)
    assert [v.name() for v in ca.symvar(n)] == ["x"]
    f = ca.Function("f", [x], [n])
    a, b = (float(v) for v in f(2.0).full().ravel())
    assert a == 2.0 * float(sp.pi) and abs(b - (2.0 + float(sp.sqrt(sp.pi) / 2))) < 1e-15
