"""The round-off bound of the generated step holds against the exact law, measured on the compiled C.

The measurement is independent of the bound: the step compiled with the strict flags
(codegen/harness/points.c) at random points of prove-c's envelope and along the 600 s C loop,
against the proof's SymPy law evaluated in Arb at 160 bits (studies/accuracy.errors_at); the
bound is the interval propagation over CasADi's instructions (proof/roundoff). Each must hold the
other: measured <= bound for every output, and the command's bound within 100x of what it bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy

import adaptive_of as aof
from adaptive_of.codegen.step import build_step
from adaptive_of.studies import accuracy, prove_c

CASES = [("cmg_rotor", "double", 100_000), ("cmg_rotor", "float", 100_000), ("pendulum", "double", 30_000),
         ("pendulum", "float", 30_000)]  # fmt: skip


@pytest.fixture(scope="module")
def designs():
    out = {}
    for name in sorted({c[0] for c in CASES}):
        d = aof.derive(name)
        out[name] = (d, prove_c.envelope(d))
    return out


@pytest.fixture(scope="module")
def results(designs):
    return {(n, r): accuracy.roundoff(designs[n][0], r, designs[n][1], boxes=4096, points=p, loop_points=10_000)
            for n, r, p in CASES}  # fmt: skip


@pytest.mark.parametrize(("name", "real", "points"), CASES)
def test_the_measured_error_of_every_output_is_within_its_bound(results, name, real, points):
    r = results[(name, real)]
    assert r.points["envelope"] == points and r.points["loop"] >= 9_000
    states = build_step(aof.derive(name).design).state_names
    assert {"u", "u_dac", *states} <= set(r.outputs)
    for key, o in r.outputs.items():
        assert o.measured is not None and math.isfinite(o.bound), key
        assert o.measured <= o.bound, (key, o.measured, o.bound)


@pytest.mark.parametrize(("name", "real", "points"), CASES)
def test_the_command_bound_is_within_100x_of_the_measured_error(results, name, real, points):
    u = results[(name, real)].outputs["u"]
    assert 0.0 < u.measured <= u.bound <= 100.0 * u.measured, (u.measured, u.bound)


def test_the_float_command_of_the_rotor_is_within_one_dac_code(results):
    assert results[("cmg_rotor", "float")].outputs["u"].bound < 1.0


def test_the_loop_keeps_the_compensations_the_bound_assumes(designs):
    # the envelope's (and the bound's) Kahan compensation: |comp| <= 2 eps |x|, checked on the loop's own steps
    d, env = designs["cmg_rotor"]
    step = build_step(d.design)
    for real in ("double", "float"):
        rec, _ = accuracy.loop_records(d, step, real, 600.0, 5_000)
        x, comp = rec[:, : step.nx], rec[:, step.nx : 2 * step.nx]
        eps = 2.0 * accuracy.UNIT[real]
        assert np.all(np.abs(comp) <= 2.0 * eps * np.abs(x)), real
        assert np.any(comp != 0.0)  # the compensation is in use (the check is not vacuous)


def test_a_literal_read_as_the_wrong_number_is_refused(designs, monkeypatch):
    d, env = designs["pendulum"]
    true = accuracy.literal_value

    def off(value):  # 40 (the filter's lambda) read as 40.4: the law is no longer the step's
        return true(value) * (sympy.Rational(101, 100) if value == 40.0 else 1)

    monkeypatch.setattr(accuracy, "literal_value", off)
    with pytest.raises(accuracy.AccuracyError, match="does not compute the law"):
        accuracy.bound(d, "double", env, boxes=16)
