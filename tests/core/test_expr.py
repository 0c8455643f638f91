"""The expression parser: precedence, values against Python's math, and every rejection."""

import math
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from adaptive_of.core import expr
from adaptive_of.core.constants import exact, numeric, value_of
from adaptive_of.core.errors import ExprError
from adaptive_of.core.expr import Num, lncosh, parse, parse_casadi
from adaptive_of.core.sympy_bridge import to_sympy1


def value(text: str, **env: float) -> float:
    table = {k: ca.SX.sym(k) for k in env}
    expr = numeric(parse_casadi(text, table, "test"))  # exact constants rounded where evaluated
    f = ca.Function("f", list(table.values()), [expr]) if table else ca.Function("f", [], [expr])
    return float(f(*env.values()))


@pytest.mark.parametrize(
    "text, expected",
    [
        ("-x**2", -(1.5**2)),
        ("2**3**2", 2.0 ** (3.0**2)),
        ("1 - 2 - 3", -4.0),
        ("8 / 4 / 2", 1.0),
        ("-x*-x", 1.5 * 1.5),
        ("(1 + x) * 2", 5.0),
        ("sin(x) + cos(x) + tan(x)", math.sin(1.5) + math.cos(1.5) + math.tan(1.5)),
        ("exp(x) * log(x) / sqrt(x)", math.exp(1.5) * math.log(1.5) / math.sqrt(1.5)),
        ("tanh(x) + sinh(x) - cosh(x) + abs(-x)", math.tanh(1.5) + math.sinh(1.5) - math.cosh(1.5) + 1.5),
        ("1.5e-3 * .5", 0.00075),
        ("lncosh(x)", math.log(math.cosh(1.5))),
    ],
)
def test_values_match_python(text, expected):
    assert value(text, x=1.5) == pytest.approx(expected, rel=1e-14)


def test_indexing_is_one_based():
    v = ca.vertcat(ca.SX.sym("a"), ca.SX.sym("b"))
    e = parse_casadi("x1[2] - x1[1]", {"x1": v}, "test", frozenset({"x1"}))
    assert float(ca.Function("f", [v], [e])(ca.DM([3, 10]))) == 7.0


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("__import__('os').system('touch /tmp/aof_pwned')", 'unexpected character "\'"'),
        ("__import__(x)", "unknown function '__import__'"),
        ("os.system('x')", "unexpected character '.'"),
        ("x ^ 2", "use ** for powers"),
        ("foo(x)", "unknown function 'foo'"),
        ("q + 1", "unknown symbol 'q'"),
        ("1e999 * x", "non-finite"),
        ("", "empty expression"),
        ("(x + 1", "expected ')'"),
        ("x +", "expected a number"),
        ("x x", "expected an operator"),
        ("x[1]", "scalar and cannot be indexed"),
        ("sin x", "expected an operator"),
        ("lambda: 0", "unexpected character ':'"),
    ],
)
def test_rejections_name_the_problem(text, fragment):
    with pytest.raises(ExprError) as info:
        parse_casadi(text, {"x": ca.SX.sym("x")}, "test")
    assert fragment in str(info.value)


def test_injection_has_no_side_effect(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ExprError):
        parse("__import__('os').system('touch pwned')")
    assert not (tmp_path / "pwned").exists()


def test_vector_needs_an_index_in_range():
    v = ca.SX.sym("v", 2)
    with pytest.raises(ExprError, match="index it as"):
        parse_casadi("x1", {"x1": v}, "test", frozenset({"x1"}))
    with pytest.raises(ExprError, match="out of range"):
        parse_casadi("x1[3]", {"x1": v}, "test", frozenset({"x1"}))


def test_lncosh_never_overflows():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [lncosh(x)])
    for v in (0.0, 1e-8, 20.0, 700.0, 1e4, 1e300, -1e300):
        got = float(f(v))
        assert math.isfinite(got)
        expected = abs(v) - math.log(2) if abs(v) > 30 else math.log(math.cosh(v))
        # abs: the form subtracts ln 2 in double, an error of half an ulp of ln 2 near 0
        assert got == pytest.approx(expected, rel=1e-14, abs=2.3e-16)


# exact numbers ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, exact_value",
    [("0.3", Fraction(3, 10)), ("1e-3", Fraction(1, 1000)), ("2.5E2", Fraction(250)), (".1", Fraction(1, 10))],
)
def test_literals_are_exact_rationals(text, exact_value):
    node = parse(text)
    assert isinstance(node, Num) and node.value == exact_value and node.text == text


@pytest.mark.parametrize(
    "text, expected",
    [
        ("0.3*x", sp.Rational(3, 10) * sp.Symbol("x", real=True)),
        ("x/3 + 1/3", (sp.Symbol("x", real=True) + 1) / 3),
        ("sqrt(pi)/2*erf(x)", sp.sqrt(sp.pi) / 2 * sp.erf(sp.Symbol("x", real=True))),
        ("(1/3)**2*x", sp.Symbol("x", real=True) / 9),
        ("sin(0.3*x)", sp.sin(sp.Rational(3, 10) * sp.Symbol("x", real=True))),
    ],
)
def test_constants_reach_sympy_exactly(text, expected):
    x = ca.SX.sym("x")
    got = to_sympy1(parse_casadi(text, {"x": x}, "test"))
    assert sp.expand(got - expected) == 0


def test_exact_is_a_plain_constant_only_where_a_double_is_exact():
    assert exact(sp.Rational(3, 4)).is_constant() and float(exact(sp.Rational(3, 4))) == 0.75
    assert exact(sp.Integer(12)).is_constant()
    third = exact(sp.Rational(1, 3))
    assert third.is_symbolic() and value_of(third.name()) == sp.Rational(1, 3)
    assert exact(sp.Rational(1, 3)).name() == third.name()  # one symbol per value
    assert value_of("x1") is None
    # numeric(): the nearest double, on any shape
    m = ca.vertcat(ca.horzcat(third, 2 * third), ca.horzcat(exact(sp.pi), 1))
    assert not ca.symvar(numeric(m))
    assert np.array(ca.evalf(numeric(m))).tolist() == [[1 / 3, 2 / 3], [math.pi, 1.0]]


def test_erf_and_pi_evaluate_like_c():
    assert value("erf(x) + pi", x=0.5) == pytest.approx(math.erf(0.5) + math.pi, rel=1e-15)


# bounded expressions ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, limit",
    [
        ("x1**100000000", "MAX_EXPONENT"),
        ("x1**(2**10)", "MAX_EXPONENT"),
        ("x1**-1001", "MAX_EXPONENT"),
        ("(sin(x1) + cos(x1) + x1)**1000", "MAX_TERMS"),
        ("(x1 + 1)**100 * (x1 + 2)**100", "MAX_TERMS"),
        ("(" * 150 + "x1" + ")" * 150, "MAX_DEPTH"),
        ("-" * 150 + "x1", "MAX_DEPTH"),
        ("sin(" * 101 + "x1" + ")" * 101, "MAX_DEPTH"),
        ("(" * 5000 + "x1" + ")" * 5000, "MAX_TOKENS"),
        (" + ".join(f"x1**{i % 7}" for i in range(3000)), "MAX_TOKENS"),
        ("1e-500*x1", "MAX_LITERAL_EXPONENT"),
        ("1" * 200, "characters"),
    ],
)
def test_limits_are_checked_by_the_parser(text, limit):
    # parse() builds nothing (no CasADi, no SymPy): the refusal comes before either sees the text
    with pytest.raises(ExprError) as info:
        parse(text)
    assert limit in str(info.value)


def test_limits_are_named_module_constants():
    assert (expr.MAX_TOKENS, expr.MAX_DEPTH, expr.MAX_EXPONENT, expr.MAX_TERMS) == (2000, 100, 1000, 5000)


@pytest.mark.parametrize("text", ["(x1 + 1)**1000", "(" * 99 + "x1" + ")" * 99, " + ".join(["x1"] * 999)])
def test_within_the_limits_parses_and_builds(text):
    x1 = ca.SX.sym("x1")
    e = parse_casadi(text, {"x1": x1}, "test")  # a deep left chain of sums: no RecursionError
    assert float(ca.Function("f", [x1], [numeric(e)])(0.0)) in (0.0, 1.0)


def test_long_sum_converts_to_sympy():
    x1 = ca.SX.sym("x1")
    got = to_sympy1(parse_casadi(" + ".join(f"{i}*x1" for i in range(499)), {"x1": x1}, "test"))
    assert got == sum(range(499)) * sp.Symbol("x1", real=True)


@pytest.mark.parametrize(
    "f, fragment",
    [
        ("x1**100000000", "MAX_EXPONENT"),
        (" + ".join(["x1"] * 3000), "MAX_TOKENS"),
        ("(" * 5000 + "x1" + ")" * 5000, "MAX_TOKENS"),
        ("(sin(x1) + cos(x1) + x1)**1000", "MAX_TERMS"),
    ],
)
def test_cli_refuses_huge_expressions_with_exit_2_one_line(make_spec, cli, f, fragment):
    path = make_spec("scalar_stabilization", {'f = "x1"': f'f = "{f}"'})
    rc, out, err = cli("derive", path)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "plant.f" in lines[0] and fragment in lines[0] and path in lines[0]
