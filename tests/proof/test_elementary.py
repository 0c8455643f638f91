"""The vectorised elementary functions hold the exact values: checked against Arb balls at 120 bits."""

from __future__ import annotations

import numpy as np
import pytest
from flint import arb, ctx

from adaptive_of.proof import elementary as ev


def _points(rng: np.random.Generator) -> np.ndarray:
    edges = [0.0, -0.0, 0.25, -0.25, 0.35, -0.35, 20.0, -20.0, 1e-300, -1e-300, 709.0, -744.0, np.pi / 4, 1e8]
    return np.concatenate([rng.normal(0, 1, 600), rng.normal(0, 30, 300), rng.uniform(-1e-8, 1e-8, 100),
                           rng.uniform(-700, 700, 200), np.array(edges)])  # fmt: skip


def _inside(a: float, b: float, fun, v: float) -> bool:
    """Whether [a, b] holds fun(v) exactly: Arb at more and more bits until its ball decides."""
    old = ctx.prec
    try:
        for prec in (120, 600, 4000):
            ctx.prec = prec
            ball = fun(arb(float(v)))
            if arb(float(a)) <= ball.lower() and ball.upper() <= arb(float(b)):
                return True
            if ball.upper() < arb(float(a)) or ball.lower() > arb(float(b)):
                return False
        return False
    finally:
        ctx.prec = old


CASES = {
    "exp": (ev.exp_points, lambda a: a.exp(), lambda v: v < 709.0),
    "expm1": (ev.expm1_points, lambda a: a.expm1(), lambda v: v < 709.0),
    "log": (ev.log_points, lambda a: a.log(), lambda v: v > 0.0),
    "log1p": (ev.log1p_points, lambda a: a.log1p(), lambda v: v > -1.0),
    "tanh": (ev.tanh_points, lambda a: a.tanh(), lambda v: abs(v) < 1e3),  # beyond, 1 - tanh is below any ball
    "sin": (lambda x: ev.sincos_points(x)[0], lambda a: a.sin(), lambda v: True),
    "cos": (lambda x: ev.sincos_points(x)[1], lambda a: a.cos(), lambda v: True),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_point_enclosure_holds_arbs_ball_and_is_tight(name):
    points, exact, domain = CASES[name]
    x = _points(np.random.default_rng(3))
    x = np.concatenate([x, np.abs(x) if name == "log" else x])
    lo, hi = points(x)
    for v, a, b in zip(x, lo, hi, strict=True):
        if not domain(v):
            continue
        assert _inside(a, b, exact, v), (name, v, a, b)
        mid = abs(float(exact(arb(float(v))).mid()))
        if mid > 1e-250 and abs(v) < 1e6:
            assert b - a <= 1e-9 * mid + 1e-300, (name, v, a, b)  # not a vacuous bound either


@pytest.mark.parametrize("fun", ["sin", "cos", "tanh", "exp", "log1p"])
def test_each_interval_enclosure_holds_the_function_on_the_whole_interval(fun):
    rng = np.random.default_rng(5)
    lo = rng.normal(0, 4, 400)
    width = np.abs(rng.normal(0, 1, 400)) * np.where(np.arange(400) % 5 == 0, 8.0, 0.2)
    if fun == "log1p":
        lo = np.abs(lo) - 0.9
    hi = lo + width
    a, b = getattr(ev, fun)(lo, hi)
    for k in range(len(lo)):
        for t in np.linspace(lo[k], hi[k], 9):
            assert _inside(a[k], b[k], lambda z: getattr(z, fun)(), t), (fun, lo[k], hi[k], t)
    # an extremum inside is found: sin over [1, 2] reaches 1, cos over [3, 3.5] reaches -1
    assert ev.sin(np.array([1.0]), np.array([2.0]))[1][0] == 1.0
    assert ev.cos(np.array([3.0]), np.array([3.5]))[0][0] == -1.0


def test_outward_rounding_moves_every_end_past_the_exact_value():
    x = np.array([1.0, -1.0, 3.0e-310, 1.0e300, -5.0e-324])
    assert np.all(ev.down(x) < x) and np.all(ev.up(x) > x)
    # 0.1 + 0.2 is rounded to nearest; the exact sum of the two doubles lies between the outward ends
    s_lo, s_hi = ev.add((np.array([0.1]), np.array([0.1])), (np.array([0.2]), np.array([0.2])))
    old = ctx.prec
    ctx.prec = 200
    exact = arb(0.1) + arb(0.2)  # exact at 200 bits
    try:
        assert arb(float(s_lo[0])) < exact.lower() and exact.upper() < arb(float(s_hi[0]))
    finally:
        ctx.prec = old


@pytest.mark.parametrize("name", ["expm1", "log1p", "tanh"])
def test_an_array_of_points_near_and_far_gives_each_points_own_enclosure_bit_for_bit(name):
    """expm1 and log1p evaluate a branch (the series near 0, or exp/log) only where some point takes it: a point alone
    (one branch evaluated) and the same point among others of the other branch (both) get the same bits."""
    points = _points(np.random.default_rng(5))
    points = np.concatenate([points, [np.nan, np.inf, -np.inf, -1.0, -2.0]])
    with np.errstate(all="ignore"):
        together = CASES[name][0](points)
        alone = [CASES[name][0](points[i : i + 1]) for i in range(points.size)]
    for side in (0, 1):
        one_by_one = np.concatenate([a[side] for a in alone])
        assert np.array_equal(together[side].view(np.int64), one_by_one.view(np.int64)), name
