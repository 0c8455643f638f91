"""reference: the velocity step of report eq 4.42 against its closed form."""

import numpy as np

import adaptive_of as aof


def test_the_velocity_step_is_the_critically_damped_closed_form():
    t = aof.simulate("cmg_rotor", "continuous", 6.0)
    omega, wn = 3.0e4, 1.0  # the spec's omega and omega_n, zeta = 1
    tt = t["t"]
    r2 = omega * (1.0 - (1.0 + wn * tt) * np.exp(-wn * tt))  # critically damped step response
    r1 = omega * (tt - 2.0 / wn + (tt + 2.0 / wn) * np.exp(-wn * tt))  # its integral from 0
    assert np.max(np.abs(t["r2"] - r2)) < 1e-5 * omega
    assert np.max(np.abs(t["r1"] - r1)) < 1e-5 * omega


def test_an_expression_reference_gives_its_derivatives():
    t = aof.simulate("scalar_tracking", "continuous", 2.0)
    assert np.max(np.abs(t["r1"] - np.sin(t["t"]))) < 1e-12
    assert np.max(np.abs(t["r2"] - np.cos(t["t"]))) < 1e-12
