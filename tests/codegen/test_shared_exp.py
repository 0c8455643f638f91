"""tanh and ln cosh of one argument share one expm1 in the law: fewer transcendentals, the same values."""

import math

import casadi as ca
import numpy as np

from adaptive_of.codegen.shared_exp import share_exp, shared_pairs
from adaptive_of.experiments.benchmarks import op_counts


def lncosh(x):
    a = ca.fabs(x)
    return a + ca.log1p(ca.exp(-2 * a)) - math.log(2.0)


def test_a_pair_built_twice_shares_one_expm1_and_keeps_its_values():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    # the argument built twice, as the law does: merged first, then shared
    f = ca.Function("f", [x, y], [ca.tanh(0.5 * (x - y)), lncosh(0.5 * (x - y)), ca.tanh(x)])
    g = share_exp(f)
    before, after = op_counts(f)["transcendental_calls"], op_counts(g)["transcendental_calls"]
    # the pair shares one expm1; the lone tanh(x) is written the same way (equal values, equal results)
    assert before == {"tanh": 2, "exp": 1, "log1p": 1} and after == {"expm1": 2, "log1p": 1}
    for xv in [0.0, -0.0, 1e-12, 3e-4, -0.2, 0.9, -3.0, 17.0, 40.0, -800.0]:
        a = 0.5 * (xv - 0.25)
        t, lc, other = (float(v) for v in g(xv, 0.25))
        assert abs(t - math.tanh(a)) <= 4 * np.spacing(abs(math.tanh(a))) + 1e-300, (xv, t)
        # exp(-2|a|) as expm1(-2|a|) + 1: at most an ulp of 1 apart, inside log1p
        assert abs(lc - float(f(xv, 0.25)[1])) <= 2 * np.spacing(max(abs(lc), 1.0)), (xv, lc)
        assert abs(other - math.tanh(xv)) <= 4 * np.spacing(abs(math.tanh(xv))) + 1e-300, (xv, other)


def test_equal_values_give_equal_results_paired_or_not():
    """A dead zone's beta(clip(y)) - beta(edge): two ln cosh of different expressions, equal inside the zone."""
    y, edge = ca.SX.sym("y"), ca.SX.sym("edge")  # a symbol: CasADi would fold ln cosh of a constant
    clipped = ca.fmin(ca.fmax(y, -edge), edge)
    dz = lncosh(0.3 * clipped) - lncosh(0.3 * edge)
    f = ca.Function("f", [y, edge], [dz, ca.tanh(0.3 * clipped) * lncosh(0.3 * clipped)])
    g = share_exp(f)
    assert shared_pairs(ca.Function("m", [y, edge], ca.cse(f.call([y, edge]))))
    for yv in (2.0, 2.5, 7.0, 40.0):
        assert float(g(yv, 2.0)[0]) == 0.0


def test_a_function_without_a_pair_is_returned_as_it_was():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.tanh(x) + lncosh(2 * x)])
    assert not shared_pairs(f) and share_exp(f) is f
