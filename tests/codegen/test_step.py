"""discrete: the compensated state update and the counter unwrap of the step's Python twin."""

import numpy as np

import adaptive_of as aof
from adaptive_of.codegen.step import FLUSH, Controller, build_step, integrate


def test_kahan_summation_keeps_increments_below_one_ulp():
    x, c = [1.0], [0.0]
    for _ in range(1_000_000):
        x, c = integrate(x, c, [1e-17], [-1e300], [1e300])
    assert abs((x[0] - 1.0) - 1e-11) < 1e-15  # a plain sum would stay at exactly 1.0
    naive = 1.0
    for _ in range(1000):
        naive += 1e-17
    assert naive == 1.0


def test_clamp_and_flush():
    x, c = integrate([0.5, 2.0, 1e-31], [0.0, 0.0, 0.0], [1.0, -5.0, 0.0], [0.0, 0.0, -1.0], [1.0, 1.0, 1.0])
    assert x == [1.0, 0.0, 0.0] and c == [0.0, 0.0, 0.0] and FLUSH > 1e-31


def test_counter_wraps_are_unwrapped_in_integers():
    d = aof.derive("pendulum")
    step = build_step(d.design)
    a, b = Controller.start(step), Controller.start(step)
    b.counter_mask = 0xFFFF
    rng = np.random.default_rng(3)
    counts = np.cumsum(rng.integers(-300, 300, 2000)) + 30000
    for k in counts:
        a.step(int(k))
        b.step(int(k) & 0xFFFF)  # a 16-bit counter wraps many times
    assert a.position == b.position and a.xc == b.xc
