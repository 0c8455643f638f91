"""The rotor class (report Ch. 4): the estimates' truths for a sampled plant, and the baselines' laws by hand."""

import math

import casadi as ca
import pytest

import adaptive_of as aof
from adaptive_of.plants.rotor_friction import baselines

ROTOR = aof.plant_class("rotor_friction")


@pytest.fixture(scope="module")
def rotor():
    return aof.derive("cmg_rotor")


def test_the_estimates_of_a_sampled_rotor_are_c_over_b_f_over_b_one_over_b(rotor):
    m = ROTOR.model(rotor.spec)
    b, c, f = 0.7, 1.3, 40.0  # a sampled plant, in the model's parameters (a, b, c, f)
    p = [m.p_values[0], b, c, f]
    truths = [c_.truth for c_ in rotor.design.estimates if c_.truth is not None]
    got = [float(ca.Function("t", [m.p], [rotor.design.numeric(e, m.unknowns)])(p)) for e in truths]
    assert got == pytest.approx([c / b, f / b, 1 / b], rel=1e-15)
    assert [c_.shown for c_ in rotor.design.estimates] == ["c/b", "f/b", "1/b"]


def test_the_baselines_have_identifiers_and_titles(rotor):
    found = ROTOR.baselines(rotor.design)
    assert set(found) == {"observer", "true_velocity", "backward_difference", "dirty_derivative"}
    assert all(b.title and callable(b.controller) for b in found.values())


def test_one_ce_step_by_hand(rotor):
    spec = rotor.spec
    law = baselines.CE(spec, "backward")
    ref = baselines.Reference(spec.reference.omega, spec.reference.omega_n, spec.reference.zeta, 1000.0)
    ref.r1, ref.r2, ref.r3 = 10.0, 200.0, 50.0
    dt = 1e-3
    assert law.command(100, 0.0, ref, dt) == pytest.approx(_ce(spec, list(spec.initial["theta_hat"]), 0.0, 100, ref))
    theta = list(law.theta)
    u = law.command(103, 0.0, ref, dt)  # the velocity from the backward difference: 3 counts / 1 ms
    assert u == pytest.approx(_ce(spec, theta, 3000.0, 103, ref), rel=1e-12)


def _ce(spec, theta, v, counts, ref):
    """u = theta' phi with phi = (v, tanh(a v), r3 - k e2 - K s), s = e2 + k e1 (eqs 2.6-2.13 for the rotor)."""
    k, K = baselines.K_POS, baselines.K_S
    e1, e2 = counts - ref.r1, v - ref.r2
    s = e2 + k * e1
    phi = (v, math.tanh(spec.plant["a"] * v), ref.r3 - k * e2 - K * s)
    return sum(t * p for t, p in zip(theta, phi, strict=True))
