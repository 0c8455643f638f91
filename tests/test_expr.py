"""The expression parser: precedence, values against Python's math, and every rejection."""

import math

import casadi as ca
import pytest

from adaptive_of.errors import ExprError
from adaptive_of.expr import lncosh, parse, parse_casadi


def value(text: str, **env: float) -> float:
    table = {k: ca.SX.sym(k) for k in env}
    expr = parse_casadi(text, table, "test")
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
