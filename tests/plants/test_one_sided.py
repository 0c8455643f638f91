"""One-sided actuators ([target] u_min): the C never commands below it, and the authority constraint (issue 31)."""

from __future__ import annotations

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.sim.runs import c_program, run_c

#: A quadrotor's altitude axis: thrust u in [0, 10] N, mass and drag unknown, gravity known; a tether of
#: unknown weight per metre w hangs from it, so holding a height r takes m g + w r.
QUAD = """name = "quad_altitude"
[plant]
class = "equations"
x2_dot = "-9.81 - w/m*x1 - c/m*x2 + u/m"
[unknowns]
m = { true = 0.7, lower = 0.5, upper = 0.9, sign = "positive" }
w = { true = 0.05, lower = 0.0, upper = 0.1 }
c = { true = 0.1, lower = 0.0 }
[design]
alpha = 2.0
eta = 6.0
lambda = 20.0
gamma = [0.5, 0.5, 0.5, 0.5]
[reference]
kind = "step"
value = SETPOINT
order = 3
bandwidth = 2.0
[initial]
x1 = X0
x2 = 0.0
z = Z0
theta_hat = [0.0, 0.7, 0.05, 0.7]
[target]
rate_hz = 500.0
position_unit = "m"
counts_per_unit = 1000.0
RANGE
u_unit = "N"
dac_max = 4095
[requirements]
settling_time = 6.0
position_band = 0.01
"""
ONE_SIDED = "u_min = 0.0\nu_max = 10.0"


def _quad(setpoint: float = 1.0, x0: float = 0.0, actuator: str = ONE_SIDED) -> str:
    z0 = 6.0 * x0 / 20.0  # eta x1 / lambda: zdot starts at 0
    return (QUAD.replace("SETPOINT", repr(setpoint)).replace("X0", repr(x0)).replace("Z0", repr(z0))
            .replace("RANGE", actuator))  # fmt: skip


def _authority(d) -> str:
    checks = {c.name: c for c in d.checks}
    return next(p for p in checks["constraints"].detail.split("; authority: ")[1:]) if d.checks else ""


def test_the_authority_constraint_states_the_holding_command_s_range_and_the_authority_left(cli, tmp_path):
    path = tmp_path / "quad.toml"
    path.write_text(_quad(setpoint=1.0))
    rc, out, err = cli("derive", str(path))
    assert rc == 0 and "PASS constraints:" in out and "authority: u_min < u_hold < u_max" in out, err
    d = aof.derive(aof.parse_spec(_quad(setpoint=1.0)))
    assert d.passed and len(d.checks) == 5, d.failed
    # independently: u_hold = m g + w r over m in [0.5, 0.9], w in [0, 0.1] at r = 1 m
    lo, hi = 0.5 * 9.81 + 0.0, 0.9 * 9.81 + 0.1 * 1.0
    text = _authority(d)
    assert f"in [{lo:.6g}, {hi:.6g}] N" in text, text
    assert f"authority min(u_max - u_hold, u_hold - u_min) = {min(10.0 - hi, lo - 0.0):.6g} N" in text, text


def test_a_set_point_that_needs_more_thrust_than_u_max_fails_naming_the_constraint(cli, tmp_path):
    path = tmp_path / "high.toml"
    path.write_text(_quad(setpoint=15.0))  # m g + w r up to 0.9 * 9.81 + 0.1 * 15 = 10.33 N > 10 N
    rc, out, err = cli("derive", str(path))
    assert rc == 1, err
    line = next(x for x in out.splitlines() if "FAIL constraints" in x)
    assert "authority: u_min < u_hold < u_max" in line and "VIOLATED" in line, line
    assert "the set-point needs more than u_max: the actuator cannot give it" in line, line
    # a floor above what the lightest plant needs to hold (u_hold from 0.5 * 9.81 N) is the other end, named so
    floor = aof.derive(aof.parse_spec(_quad(setpoint=1.0, actuator="u_min = 6.0\nu_max = 10.0")))
    text = _authority(floor)
    assert "VIOLATED" in text and "the set-point needs less than u_min: the actuator cannot give it" in text, text
    assert "more than u_max" not in text, text
    # the constraint is the design's, not a malformed spec: simulate refuses with exit 1 and names it
    rc, _, err = cli("simulate", str(path), "--mode", "c", "--out", str(tmp_path / "sim"))
    assert rc == 1 and "constraint authority" in err and len(err.strip().splitlines()) == 1, err


def test_the_c_loop_never_commands_below_u_min_where_the_law_asks_for_less():
    # starting 15 cm above the set-point's path, the law asks for negative thrust at first
    d = aof.derive(aof.parse_spec(_quad(x0=0.15)))
    raw, stats = run_c(c_program(d.design), 10.0, 1)
    asked_below = int(np.sum(raw["u_unsat"] < 0.0))
    assert asked_below > 0 and stats.saturated >= asked_below  # the range is what is exercised
    assert float(np.min(raw["u_cmd"])) >= 0.0 and float(np.min(raw["u"])) >= 0.0  # codes and thrust
    s = aof.simulate(d, "c", 10.0).summary().as_dict()
    assert s["requirements"] and all(r["held"] for r in s["requirements"]), s["requirements"]
    # the same law with a symmetric DAC commands negative codes there: the one-sided range is what stops them
    sym = aof.derive(aof.parse_spec(_quad(x0=0.15, actuator="u_max = 10.0")))
    raw2, _ = run_c(c_program(sym.design), 1.0, 1)
    assert float(np.min(raw2["u_cmd"])) < 0.0


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_the_twin_and_the_continuous_loop_saturate_at_the_same_range(mode):
    d = aof.derive(aof.parse_spec(_quad(x0=0.15)))
    t = aof.simulate(d, mode, 1.0)
    assert t.u_range == (0.0, 10.0)
    if mode == "discrete":  # u is what the DAC applies (the continuous run's u is the law's, saturated after)
        assert float(np.min(t["u"])) >= 0.0 and float(np.max(t["u"])) <= 10.0
    assert t.summary().as_dict()["saturated_samples"] > 0
