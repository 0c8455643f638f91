"""The CasADi <-> SymPy bridge and the printer, checked by evaluating both sides numerically."""

import math

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from adaptive_of.core.constants import exact, numeric
from adaptive_of.core.expr import lncosh, parse_casadi
from adaptive_of.core.sympy_bridge import lncosh as sp_lncosh
from adaptive_of.core.sympy_bridge import symbol, to_casadi, to_sympy1, to_text

x, y = ca.SX.sym("x"), ca.SX.sym("y")
CASES = [
    x * y + 2 * x**3 - y / (1 + x**2),
    ca.sin(x) * ca.cos(y) + ca.tan(0.1 * x) + ca.exp(-x) * ca.log(2 + y**2),
    ca.tanh(x - 3 * y) + ca.sinh(0.5 * x) - ca.cosh(y) + ca.fabs(x - y) + ca.sqrt(1 + x**2),
    lncosh(0.003 * (x - 2 * y)) * y - 1.01 * lncosh(x),
    ca.log1p(x**2) + ca.expm1(0.1 * y) + 1 / (3 + y),
]


def evaluate_sx(e, pts):
    f = ca.Function("f", [x, y], [numeric(e)])  # exact constants rounded where evaluated
    return np.array([float(f(a, b)) for a, b in pts])


def evaluate_sympy(e, pts):
    fn = sp.lambdify([symbol("x"), symbol("y")], e.replace(sp_lncosh, lambda u: sp.log(sp.cosh(u))), "mpmath")
    return np.array([float(fn(a, b)) for a, b in pts])


PTS = np.random.default_rng(1).uniform(-2, 2, size=(20, 2))


@pytest.mark.parametrize("e", CASES)
def test_to_sympy_agrees_numerically(e):
    # SymPy side evaluated in mpmath with ln cosh written as log(cosh): an independent path
    assert np.allclose(evaluate_sympy(to_sympy1(e), PTS), evaluate_sx(e, PTS), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("e", CASES)
def test_round_trip_through_sympy_and_text(e):
    s = to_sympy1(e)
    back = to_casadi(s, {"x": x, "y": y})
    assert np.allclose(evaluate_sx(back, PTS), evaluate_sx(e, PTS), rtol=1e-12, atol=1e-14)
    reparsed = parse_casadi(to_text(s), {"x": x, "y": y}, "test")
    assert np.allclose(evaluate_sx(reparsed, PTS), evaluate_sx(e, PTS), rtol=1e-12, atol=1e-14)


def test_stable_lncosh_graph_is_recognised():
    s = to_sympy1(lncosh(0.5 * x - y))
    assert s.func is sp_lncosh
    assert sp.diff(s, symbol("x")) == sp.tanh(s.args[0]) / 2


def test_near_miss_is_not_recognised():
    # log(1 + exp(-2|g|)) with log instead of log1p, or the wrong constant: not ln cosh
    g = x - y
    a = ca.fabs(g) + ca.log1p(ca.exp(-2 * ca.fabs(g))) - 0.69
    b = ca.fabs(g) + ca.log1p(ca.exp(-3 * ca.fabs(g))) - math.log(2)
    assert not to_sympy1(a).has(sp_lncosh)
    assert not to_sympy1(b).has(sp_lncosh)


def test_decimal_constants_are_exact():
    # 1.01 becomes the rational 101/100 (what the decimal says), and prints so that it parses back
    assert to_sympy1(1.01 * x) == sp.Rational(101, 100) * symbol("x")
    text = to_text(to_sympy1(1.01 * x))
    assert float(ca.Function("f", [x], [parse_casadi(text, {"x": x}, "t")])(1.0)) == 1.01


def test_exact_constant_symbols_become_their_values():
    third = exact(sp.Rational(1, 3))
    e = to_sympy1(third * x + exact(sp.sqrt(sp.pi)) * y)
    assert sp.expand(e - (symbol("x") / 3 + sp.sqrt(sp.pi) * symbol("y"))) == 0


@pytest.mark.parametrize(
    "e",
    [
        symbol("x") / 3 + sp.Rational(3, 10),
        sp.sqrt(sp.pi) / 2 * sp.erf(symbol("x")),
        sp.pi * symbol("x") ** 2 - sp.E * symbol("y"),
        sp.atan(symbol("x") / 7) + sp.asinh(sp.Rational(2, 3) * symbol("y")),
        symbol("x") * sp.Abs(symbol("x")) / 2,
    ],
)
def test_to_casadi_and_text_keep_numbers_exact(e):
    table = {"x": x, "y": y}
    back = to_sympy1(to_casadi(e, table))
    assert sp.simplify(back - e) == 0  # exactly, not to 1e-16
    text = to_text(e)
    assert sp.simplify(to_sympy1(parse_casadi(text, table, "t")) - e) == 0, text


def test_dyadic_numbers_stay_plain_constants():
    # today's designs (dyadic numbers only) build the same graphs, hence the same C
    sx = to_casadi(symbol("x") / 4 + sp.Rational(3, 2), {"x": x})
    assert not [v for v in ca.symvar(sx) if v.name() != "x"]


def test_erf_maps_both_ways_and_prints_for_c():
    assert to_sympy1(ca.erf(x)) == sp.erf(symbol("x"))
    f = ca.Function("f", [x], [ca.erf(x)])
    cg = ca.CodeGenerator("erf_check")
    cg.add(f)
    assert "erf(" in cg.dump()
    assert to_text(sp.erf(symbol("x"))) == "erf(x)"
