"""The fixed-point machinery on its own: the integer kernels, the proven tables, the lowering and its refusals.

Each check compares with an independent computation: exact rationals (Python's ``Fraction``) for
the kernels, mpmath at 40 digits for the tables, CasADi's double evaluation of the same graph
for the lowered law.
"""

from __future__ import annotations

import math
from fractions import Fraction

import casadi as ca
import mpmath
import numpy as np
import pytest

from adaptive_of.codegen import elementary, fixed_eval, fixed_law, fixed_ops
from adaptive_of.codegen.fixed_law import FixedPointError, frac_for, lower
from adaptive_of.proof.enclosure import Box

RNG = np.random.default_rng(34)
EXTREMES = [-(2**31), -(2**31) + 1, -1, 0, 1, 2**31 - 1, 0x7FFF, -0x8000, 0xFFFF, -0x10000]


def _pairs(n: int) -> list[tuple[int, int]]:
    a = RNG.integers(-(2**31), 2**31, n).tolist()
    b = RNG.integers(-(2**31), 2**31, n).tolist()
    return list(zip(a, b, strict=True)) + [(x, y) for x in EXTREMES for y in EXTREMES]


@pytest.mark.parametrize("kernel", ["mulhi32", "sqhi32"])
def test_the_high_products_stay_within_their_stated_error_and_are_centred(kernel):
    lo, hi = fixed_ops.ERRORS[kernel]
    errors = []
    for a, b in _pairs(20000):
        b = a if kernel == "sqhi32" else b
        r = fixed_ops.mulhi32(a, b) if kernel == "mulhi32" else fixed_ops.sqhi32(a)
        e = Fraction(a * b, 2**32) - r
        assert lo <= e < hi, (a, b, r)
        assert -(2**31) <= r < 2**31
        errors.append(float(e))
    assert abs(np.mean(errors)) < 0.02  # the constants cancel the dropped product's mean
    assert max(errors) - min(errors) > 0.9 * (hi - lo)  # and the interval is not wider than it needs


def test_the_kernels_give_the_same_integers_on_arrays_and_on_ints():
    a = RNG.integers(-(2**31), 2**31, 2000)
    b = RNG.integers(-(2**31), 2**31, 2000)
    assert fixed_ops.mulhi32(a, b).tolist() == [fixed_ops.mulhi32(int(x), int(y)) for x, y in zip(a, b, strict=True)]
    for s in (1, 7, 16, 31):
        assert fixed_ops.rshift(a, s).tolist() == [math.floor(Fraction(int(x), 2**s) + Fraction(1, 2)) for x in a]


def _mp(name: str, x: mpmath.mpf) -> mpmath.mpf:
    return {"inv": lambda v: 1 / v, "expm1": mpmath.expm1, "log1p": mpmath.log1p}.get(name, getattr(mpmath, name))(x)


@pytest.mark.parametrize(
    ("name", "x_frac", "lo", "hi"),
    [("tanh", 22, -123.0, 123.0), ("exp", 21, -246.0, 0.0), ("log1p", 30, 0.0, 1.0), ("sin", 30, -0.12, 0.4)],
)
def test_a_table_error_is_proven_and_tight(name, x_frac, lo, hi):
    """The proven bound of |p - f| holds at every sampled point (mpmath, 40 digits) and is within 3 x of the worst."""
    t = elementary.build_table(name, 32, x_frac, round(lo * 2**x_frac), round(hi * 2**x_frac), 2.0**-22)
    assert t.approx_error + t.tail_error <= 2.0**-22
    mpmath.mp.dps = 40
    worst = 0.0
    for i in range(t.segments):
        for u in np.linspace(-0.5, 0.5 - 2.0**-12, 33):
            raw_x = t.lo + i * (1 << t.K) + int((u + 0.5) * (1 << t.K))
            if raw_x > t.hi:
                continue
            uu = mpmath.mpf(raw_x - t.lo - i * (1 << t.K)) / (1 << t.K) - mpmath.mpf(1) / 2
            p = sum(mpmath.mpf(c) / mpmath.mpf(2) ** f * uu**j for j, (c, f) in enumerate(
                zip(t.coeffs[i], t.coeff_frac, strict=True)))  # fmt: skip
            worst = max(worst, float(abs(p - _mp(name, mpmath.mpf(raw_x) / mpmath.mpf(2) ** x_frac))))
    assert worst <= t.approx_error
    assert t.approx_error <= 3.0 * worst


def test_a_wrong_coefficient_is_caught_by_the_segment_proof():
    """The Arb bound of one segment grows with an error put into the polynomial (it can fail)."""
    t = elementary.build_table("exp", 32, 24, -(4 << 24), 0, 2.0**-24)
    i = t.segments // 2
    mid = (t.lo + i * (1 << t.K)) * 2.0**-24 + 2.0 ** (t.K - 24) / 2
    w = 2.0 ** (t.K - 24)
    exact = [c * 2.0**-f for c, f in zip(t.coeffs[i], t.coeff_frac, strict=True)]
    good = elementary.bound_on_segment("exp", mid, w, exact)
    exact[0] += 1e-6
    assert good < 1e-7 and elementary.bound_on_segment("exp", mid, w, exact) > 1e-6


def test_the_integer_table_evaluation_is_within_its_stated_error():
    t = elementary.build_table("tanh", 32, 22, -(20 << 22), 20 << 22, 2.0**-22)
    x = RNG.integers(t.lo, t.hi, 20000)
    v = np.asarray(fixed_eval._table_eval(t, x), dtype=np.float64) * 2.0 ** -t.coeff_frac[0]
    eps = fixed_law.table_error(t)
    assert np.max(np.abs(v - np.tanh(x * 2.0**-22))) <= eps
    scalar = fixed_eval._table_fn(t)
    assert [scalar(int(v)) for v in x[:500]] == fixed_eval._table_eval(t, x[:500]).tolist()


def _toy(c: float = 3.0) -> ca.Function:
    y, x = ca.SX.sym("y"), ca.SX.sym("x", 2)
    u = ca.tanh(c * x[0]) * y + x[1] * x[1] - 0.25 * y / 7.0 + ca.exp(-ca.fabs(x[0]))
    return ca.Function("toy", [y, x], [u, ca.fmin(ca.fmax(u, -2.0), 2.0)], ["y", "x"], ["u", "u_sat"])


def _boxes(lo: list[float], hi: list[float]) -> list[Box]:
    return [Box.of(np.array([[lo[0]]]), np.array([[hi[0]]])), Box.of(np.array([lo[1:]]).T, np.array([hi[1:]]).T)]


def test_a_lowered_law_is_within_its_proven_bound_and_the_bound_is_tight():
    f = _toy()
    lo, hi = [-3.0, -1.0, -2.0], [2.0, 1.5, 1.0]
    fr = [frac_for(max(abs(a), abs(b)) * 1.001, 32) for a, b in zip(lo, hi, strict=True)]
    zero = [[0.0], [0.0, 0.0]]
    law = lower(f, _boxes(lo, hi), [[fr[0]], fr[1:]], zero, 32)
    assert law.nodes and all(n.kind in ("input", "lin", "mulhi", "mulc", "sqhi", "abs", "min", "max", "func")
                             for n in law.nodes)  # fmt: skip
    n = 50000
    raw = [RNG.integers(math.ceil(a * 2**q), math.floor(b * 2**q), n) for a, b, q in zip(lo, hi, fr, strict=True)]
    out = fixed_eval.evaluate(law, [[raw[0]], raw[1:]])
    real = [r * 2.0**-q for r, q in zip(raw, fr, strict=True)]
    exact = np.asarray(f.map(n)(real[0].reshape(1, -1), np.vstack(real[1:]))[0]).ravel()
    o = law.outputs[0][0]
    measured = np.max(np.abs(np.asarray(out[0][0], dtype=np.float64) * 2.0**-o.frac - exact))
    bound = law.output_error(0)[0]
    assert measured <= bound <= 100 * measured
    # the ints path (the loop's twin) agrees with the arrays path on every point tried
    assert [
        fixed_eval.evaluate(law, [[int(raw[0][k])], [int(raw[1][k]), int(raw[2][k])]])[0][0] for k in range(300)
    ] == list(np.asarray(out[0][0])[:300])


def test_a_value_beyond_32_bits_is_refused_naming_its_instruction_and_range():
    f = _toy(3.0e12)  # tanh(3e12 x): its argument needs more than 32 bits
    zero = [[0.0], [0.0, 0.0]]
    with pytest.raises(FixedPointError) as err:
        lower(f, _boxes([-3.0, -1.0, -2.0], [2.0, 1.5, 1.0]), [[29], [30, 30]], zero, 32)
    msg = str(err.value)
    assert "(3e+12*x_1)" in msg and "[-3e+12, 4.5e+12]" in msg and "more than the 32-bit word" in msg
    assert err.value.value_range == (pytest.approx(-3e12, rel=1e-3), pytest.approx(4.5e12, rel=1e-3))


def test_a_function_over_a_range_no_table_reaches_is_refused_naming_it():
    """sin over [-180, 780] (scalar_tracking's time-driven reference) needs more segments than a table has."""
    y, x = ca.SX.sym("y"), ca.SX.sym("x")
    f = ca.Function("s", [y, x], [ca.sin(x) * y], ["y", "x"], ["u"])
    with pytest.raises(FixedPointError) as err:
        lower(f, [Box.of(np.array([[-1.0]]), np.array([[1.0]])), Box.of(np.array([[-180.0]]), np.array([[780.0]]))],
              [[30], [20]], [[0.0], [0.0]])  # fmt: skip
    assert "no fixed-point table: sin over" in str(err.value) and err.value.node == "sin"
    # the same law over one period has its table
    lower(f, [Box.of(np.array([[-1.0]]), np.array([[1.0]])), Box.of(np.array([[-3.0]]), np.array([[3.0]]))],
          [[30], [28]], [[0.0], [0.0]])  # fmt: skip


def test_an_operation_without_a_kernel_is_refused_by_name():
    y, x = ca.SX.sym("y"), ca.SX.sym("x")
    f = ca.Function("g", [y, x], [ca.if_else(x > 0, y, -y)], ["y", "x"], ["u"])
    with pytest.raises(FixedPointError, match="has no integer kernel"):
        lower(f, [Box.of(np.array([[-1.0]]), np.array([[1.0]]))] * 2, [[30], [30]], [[0.0], [0.0]])


def test_a_bound_beyond_the_variable_range_gets_a_coarser_format():
    """fmax(x, 100) with x in [0, 1] (a command limit beyond a small command): the result holds 100."""
    y, x = ca.SX.sym("y"), ca.SX.sym("x")
    f = ca.Function("h", [y, x], [ca.fmax(x * y, 100.0), ca.fmin(ca.fmax(x, -1e3), 1e3)], ["y", "x"], ["a", "b"])
    law = lower(f, [Box.of(np.array([[0.0]]), np.array([[1.0]]))] * 2, [[30], [30]], [[0.0], [0.0]])
    raw = np.arange(0, 2**30 + 1, 2**20)
    out = fixed_eval.evaluate(law, [[raw], [raw]])
    assert np.all(np.asarray(out[0][0]) * 2.0 ** -law.outputs[0][0].frac == 100.0)
    assert np.array_equal(np.asarray(out[1][0]) * 2.0 ** -law.outputs[1][0].frac, raw * 2.0**-30)
