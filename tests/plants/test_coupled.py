"""The coupled class (report Ch. 3): its plant model, its estimates and its error signals."""

import math

import casadi as ca
import numpy as np
import pytest

import adaptive_of as aof

COUPLED = aof.plant_class("coupled")


def test_the_model_is_the_report_s_section_3_6_system():
    spec = aof.load_spec("coupled3")
    m = COUPLED.model(spec)
    f = ca.Function("a", [m.x1, m.x2, m.u, m.p], [m.accel])
    theta, phi = 2.0, 1.0  # the spec's true values
    rng = np.random.default_rng(2)
    for row in rng.uniform(-2, 2, size=(10, 9)):
        x1, x2, u = row[:3], row[3:6], row[6:]
        U = [2 * math.sin(x1[2]), -2 * x1[1] ** 2, 4 * math.sin(x1[0])]  # report §3.6, by hand
        W = [x2[1], -x2[0], 0.5 * x2[2]]
        want = [theta * U[i] + phi * W[i] + u[i] for i in range(3)]
        got = np.array(f(x1, x2, u, m.p_values)).ravel()
        assert got == pytest.approx(want, rel=1e-14, abs=1e-14)


def test_the_estimates_carry_their_truth_and_the_error_signal_is_monitored():
    d = aof.derive("coupled3")
    truths = {c.label: c.truth for c in d.design.estimates if c.truth is not None}
    assert sorted(truths) == ["phi_1", "theta_1"]
    values = {k: float(ca.evalf(d.design.numeric(v))) for k, v in truths.items()}
    assert values == {"theta_1": 2.0, "phi_1": 1.0}
    assert [name for name, _ in d.design.monitors] == ["W_tilde_1"]
    t = aof.simulate(d, "continuous", 1.0)
    assert t.monitors == ("W_tilde_1_1", "W_tilde_1_2", "W_tilde_1_3")
    assert all(k in t.columns for k in t.monitors)
