"""The one interpreter of a Program (:func:`run_program`) against CasADi's own numeric evaluation of random programs.

Every analysis of a step (outward-rounded intervals, Arb balls, exact SymPy, the second
evaluator's Arb-checked intervals, the fixed-point planner's messages) moves its values through
:func:`run_program`; only the arithmetic differs. Here the dispatch runs over plain floats with
this test's own operation table and must give what CasADi's ``Function`` call gives: an input
read from the wrong nonzero, an operation's arguments swapped, an output written to the wrong
place or a constant lost would each change a number.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from adaptive_of.proof import Box, Program, enclose, run_program
from adaptive_of.proof.program import SUPPORTED

#: The operations in double arithmetic, as CasADi's numeric evaluation does them (this test's own table).
FLOATS = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
    "neg": lambda a: -a,
    "twice": lambda a: 2.0 * a,
    "sq": lambda a: a * a,
    "assign": lambda a: a,
    "fabs": abs,
    "sign": lambda a: float(np.sign(a)),
    "inv": lambda a: 1.0 / a,
    "fmin": min,
    "fmax": max,
    "constpow": lambda a, b: a**b,
    "le": lambda a, b: float(a <= b),
    "lt": lambda a, b: float(a < b),
    "eq": lambda a, b: float(a == b),
    "ne": lambda a, b: float(a != b),
    "not": lambda a: float(not a),
    "and": lambda a, b: float(bool(a) and bool(b)),
    "or": lambda a, b: float(bool(a) or bool(b)),
    "if_else_zero": lambda c, x: x if c else 0.0,
    **{n: getattr(math, n) for n in "exp expm1 log log1p sqrt sin cos tan tanh atan asinh sinh cosh".split()},
}

# How a random program grows: each builds a new value from earlier ones, its arguments kept in its domain
# (|tan| below pi/2, logs and roots of positive values, exp of bounded values, divisions away from 0).
_GROW = [
    lambda a, b: a + b,
    lambda a, b: a - b,
    lambda a, b: a * b,
    lambda a, b: a / (1.5 + ca.sin(b)),
    lambda a, b: -a,
    lambda a, b: 2 * a,
    lambda a, b: a * a,
    lambda a, b: ca.fabs(a - b),
    lambda a, b: ca.sign(a - b),
    lambda a, b: 1 / (2 + ca.cos(a)),
    lambda a, b: ca.fmin(a, b),
    lambda a, b: ca.fmax(a, b),
    lambda a, b: ca.constpow(1 + a * a, 0.75),
    lambda a, b: a <= b,
    lambda a, b: a < b,
    lambda a, b: a == b,
    lambda a, b: a != b,
    lambda a, b: ca.logic_not(a < b),
    lambda a, b: ca.logic_and(a < b, b < 1),
    lambda a, b: ca.logic_or(a < b, b < 0),
    lambda a, b: ca.if_else(a < b, b, 0),
    lambda a, b: ca.exp(ca.tanh(a)),
    lambda a, b: ca.expm1(ca.atan(a)),
    lambda a, b: ca.log(1 + a * a),
    lambda a, b: ca.log1p(ca.fabs(b)),
    lambda a, b: ca.sqrt(ca.fabs(a)),
    lambda a, b: ca.tan(ca.tanh(a)),
    lambda a, b: ca.asinh(a),
    lambda a, b: ca.sinh(ca.tanh(b)),
    lambda a, b: ca.cosh(ca.atan(a)),
    lambda a, b: a + 0.375,
]


def _random_function(seed: int) -> ca.Function:
    """A random SX Function of two inputs (3 and 2 entries) with two outputs, one holding a literal."""
    rng = np.random.default_rng(seed)
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    pool = [x[0], x[1], x[2], y[0], y[1]]
    for _ in range(40):
        grow = _GROW[rng.integers(len(_GROW))]
        pool.append(grow(pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]))
    picks = rng.choice(len(pool) - 5, size=4, replace=False) + 5
    out0 = ca.vertcat(*[pool[k] for k in picks[:3]], 2.5)  # a constant written straight to an output
    out1 = ca.vertcat(pool[picks[3]], pool[-1])
    return ca.Function("random", [x, y], [out0, out1])


@pytest.mark.parametrize("seed", range(12))
def test_the_shared_dispatch_over_floats_gives_casadis_numbers(seed):
    f = _random_function(seed)
    program = Program.of(f)
    rng = np.random.default_rng(100 + seed)
    for _ in range(4):
        x, y = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 2)
        if rng.uniform() < 0.3:
            y[1] = x[0]  # equal arguments, so that eq, ne and le take their other value
        got = run_program(program, [list(x), list(y)], lambda ins: ins.const,
                          lambda ins, args: FLOATS[ins.name](*args), 0.0)  # fmt: skip
        want = [np.asarray(o, dtype=float).ravel() for o in f(x, y)]
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-300)
        # an analysis's own algebra through the same dispatch: the outward-rounded intervals hold the value
        for e, w in zip(enclose(program, [Box.of(x), Box.of(y)]), want, strict=True):
            assert np.all((e.lo <= w) & (w <= e.hi))


def test_the_random_programs_reach_every_operation_but_assign():
    seen = {ins.name for seed in range(12) for ins in Program.of(_random_function(seed)).instructions}
    assert SUPPORTED - seen <= {"assign"}, SUPPORTED - seen
