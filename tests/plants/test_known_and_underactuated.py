"""Known combinations of unknowns (a Furuta link) and what is left of an underactuated plant (issue 31)."""

from __future__ import annotations

from fractions import Fraction

import adaptive_of as aof

from ..conftest import SPECS

FURUTA = (SPECS / "furuta_link.toml").read_text()
ELASTIC = (SPECS / "elastic_joint.toml").read_text()


def test_a_furuta_link_s_known_ratio_is_a_known_term_one_estimate_fewer(cli, tmp_path):
    d = aof.derive(aof.parse_spec(FURUTA, "furuta_link.toml"))
    assert d.passed and len(d.checks) == 5, d.failed
    # gravity mp g lp/Jp over the input gain mp lp Lr/Jp: the unknowns cancel in g/Lr = 9.81/0.2, by hand here
    assert len(d.design.estimates) == 2  # c/b and 1/b; gravity's kappa/b is not estimated
    note = next(n for n in d.design.notes if "known term" in n)
    assert "kappa/b = 5, known: the unknowns cancel" in note and "rho = 981*sin(x1)/100" in note, note
    # kappa/b times rho's 9.81 is g/Lr: kappa/b = 1/Lr exactly
    assert Fraction(d.design.values["K_1"]) * Fraction("9.81") == Fraction("9.81") / Fraction("0.2")
    assert "K_1" in str(d.laws["v"])  # in the law (v = h(x1) u: the measured gain cos(x1))
    # a spec with an estimate for it, as the tool had, is now one gamma too many: named, exit 2
    path = tmp_path / "three.toml"
    path.write_text(FURUTA.replace("gamma = [0.5, 0.5]", "gamma = [0.5, 0.5, 0.5]"))
    rc, _, err = cli("derive", str(path))
    assert rc == 2 and "design.gamma: expected 2 values, got 3 (one per estimate:" in err, err
    # and the loop with the known term in the law meets its requirements (the cancellation is right)
    s = aof.simulate(d, "c", 5.0).summary().as_dict()
    assert s["requirements"] and all(r["held"] for r in s["requirements"]), s["requirements"]


def test_the_elastic_joint_names_the_unactuated_velocity_and_the_designable_subsystem(cli, tmp_path):
    path = tmp_path / "elastic_joint.toml"
    path.write_text(ELASTIC)
    rc, _, err = cli("derive", str(path))
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert "x2_dot[1]: x2[1] is unactuated: no input enters x2_dot[1]" in err, err
    assert "the actuated subsystem x2_dot[2] can still be designed" in err and "k*x1[1]/J" in err, err
    assert "derive --subsystem" in err, err


def test_derive_subsystem_designs_the_motor_axis_with_the_link_coupling_as_a_bounded_input(cli, tmp_path):
    path = tmp_path / "elastic_joint.toml"
    path.write_text(ELASTIC)
    rc, out, err = cli("derive", str(path), "--subsystem")
    assert rc == 0, err
    assert "5/5 checks passed" in out
    assert "the couplings x2_dot[2]: k*x1[1]/J are left out as a bounded input d(t)" in out, out
    d = aof.derive(aof.parse_spec(ELASTIC, "elastic_joint.toml"), subsystem=True)
    assert d.passed and d.spec.plant["x2_dot"] == "u/J - c*x2/J - k*x1/J"  # the motor's own terms, renamed
    # a plant every equation of which has an input has no subsystem to design: exit 2, named
    rc, _, err = cli("derive", str(SPECS / "axes_gantry.toml"), "--subsystem")
    assert rc == 2 and "not underactuated" in err, err


#: A linearised cart-pole (one force, two degrees of freedom): the force reaches the pole through -u/(M l), so
#: every equation has an input, but the pole has none of its own.
CART_POLE = """name = "cart_pole"
[plant]
class = "equations"
n = 2
x2_dot = ["-m*g/M*x1[2] - c/M*x2[1] + u[1]/M", "(M + m)*g/(M*l)*x1[2] - u[1]/(M*l)"]
[constants]
g = 9.81
[unknowns]
M = { true = 1.0, lower = 0.5, upper = 2.0, sign = "positive" }
m = { true = 0.1, lower = 0.05, upper = 0.5 }
l = { true = 0.5, lower = 0.2, upper = 1.0, sign = "positive" }
c = { true = 0.1, lower = 0.0 }
[design]
alpha = 2.0
eta = 8.0
lambda = 30.0
gamma = [0.5, 0.5]
[initial]
x1 = [0.0, 0.05]
x2 = [0.0, 0.0]
z = 0.0
theta_hat = [0.1, 1.0]
"""


def test_a_cart_pole_s_pole_driven_only_through_the_cart_s_force_is_unactuated_and_the_cart_designs(cli, tmp_path):
    path = tmp_path / "cart_pole.toml"
    path.write_text(CART_POLE)
    rc, _, err = cli("derive", str(path))
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert "x2_dot[2]: x2[2] is unactuated: no input of its own (u[2]) enters x2_dot[2], only u[1]" in err, err
    assert "the actuated subsystem x2_dot[1] can still be designed" in err and "-981*m*x1[2]/(100*M)" in err, err
    d = aof.derive(aof.parse_spec(CART_POLE, "cart_pole.toml"), subsystem=True)
    assert d.passed and len(d.checks) == 5, d.failed
    assert d.spec.plant["x2_dot"] == "u/M - c*x2/M"  # the cart's own terms: the pole's pull is the bounded input
    # the full cart-pole divides the force by M + m sin(theta)^2: the input cannot be left out with the pole
    full = CART_POLE.replace(
        '"-m*g/M*x1[2] - c/M*x2[1] + u[1]/M"', '"(u[1] - m*g*sin(x1[2])*cos(x1[2]))/(M + m*sin(x1[2])**2)"'
    )
    path.write_text(full.replace("c = { true = 0.1, lower = 0.0 }\n", ""))
    rc, _, err = cli("derive", str(path), "--subsystem")
    assert rc == 1 and "no subsystem designs: the input gain of x2_dot[1]" in err, err
    assert "depends on the unactuated axes" in err, err


def test_the_subsystem_tracks_the_actuated_axes_reference_entries(tmp_path):
    step = '[reference]\nkind = "step"\nvalue = [0.3, 0.4]\norder = 3\nbandwidth = 3.0\n[initial]'
    d = aof.derive(aof.parse_spec(ELASTIC.replace("[initial]", step), "elastic_joint.toml"), subsystem=True)
    assert d.passed, d.failed
    assert d.spec.reference.value == 0.4 and d.design.values["r_set"] == 0.4  # the motor's entry, not 0 nor 0.3
    assert any("reference] entries of x1[2] are tracked" in n for n in d.design.notes), d.design.notes
