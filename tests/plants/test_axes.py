"""Several axes with unknown input gains (procedure ``axes``): Ch. 3's filtered states divided per axis by the gain."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.core.constants import numeric
from adaptive_of.core.expr import parse_casadi
from adaptive_of.plants.equations import Obstruction

#: Three carts: a wall spring, a linear spring 1-2, a hardening (cubic) spring 2-3, a pendulum-like
#: sin restoring term on cart 3, whose motor is mounted reversed (gain -1/m3) and which has no damper.
THREE = {
    "x2_dot": [
        "-k1/m1*x1[1] + k2/m1*(x1[2] - x1[1]) - c1/m1*x2[1] + u[1]/m1",
        "-k2/m2*(x1[2] - x1[1]) + q/m2*(x1[3] - x1[2])**3 - c2/m2*x2[2] + u[2]/m2",
        "-q/m3*(x1[3] - x1[2])**3 - g3/m3*sin(x1[3]) - u[3]/m3",
    ],
    "unknowns": {
        "m1": '{ true = 1.0, lower = 0.5, upper = 2.0, sign = "positive" }',
        "m2": '{ true = 2.0, lower = 0.5, upper = 4.0, sign = "positive" }',
        "m3": '{ true = 1.5, lower = 0.5, upper = 4.0, sign = "positive" }',
        "k1": "{ true = 4.0, lower = 0.0 }",
        "k2": "{ true = 3.0, lower = 0.0 }",
        "q": "{ true = 5.0, lower = 0.0 }",
        "g3": "{ true = 2.0, lower = 0.0 }",
        "c1": "{ true = 0.4, lower = 0.0 }",
        "c2": "{ true = 0.2, lower = 0.0 }",
    },
}
#: The true values, for the hand-written equations below.
TRUE = {"m1": 1.0, "m2": 2.0, "m3": 1.5, "k1": 4.0, "k2": 3.0, "q": 5.0, "g3": 2.0, "c1": 0.4, "c2": 0.2}


def _text(eqs: list[str], unknowns: dict[str, str], theta: list[float], regressors: int) -> str:
    n = len(eqs)
    lines = ['name = "axes_case"', "[plant]", 'class = "equations"', f"n = {n}", f"x2_dot = {json.dumps(eqs)}"]
    lines += ["[unknowns]", *(f"{k} = {v}" for k, v in unknowns.items())]
    lines += ["[design]", "alpha = 2.0", "eta = 6.0", "lambda = 20.0", "nu = 5.0", f"gamma = {[5.0] * len(theta)}"]
    x1 = [0.2, -0.1, 0.15][:n]
    lines += ["[initial]", f"x1 = {x1}", f"x2 = {[0.0] * n}", f"y = {[v / 5 for v in x1]}"]
    lines += [f"z = {[6 * v / 5 / 20 for v in x1]}", f"Uf = {[0.0] * regressors}"]
    lines += [f"theta_hat = {theta}", ""]
    return "\n".join(lines)


def _three(replace: dict[str, str] | None = None) -> str:
    theta = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0]  # guesses of 1/b_i: 1, 1, -1 (the sign known)
    text = _text(THREE["x2_dot"], THREE["unknowns"], theta, 6)
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def three():
    return aof.derive(aof.parse_spec(_three()))


def test_three_carts_with_a_reversed_motor_derive_5_of_5(three):
    assert three.spec.plant["procedure"] == "axes"
    assert three.passed and len(three.checks) == 5, three.failed
    sign = next(c for c in three.checks if c.name == "lyapunov_sign")
    # one square per axis; the third has no damper: its coefficient is eta - alpha alone
    assert "|s[1]|^2" in sign.detail and "|s[2]|^2" in sign.detail and "-(eta - alpha)*|s[3]|^2" in sign.detail


def _truths(d) -> list[float]:
    """Each estimate's theta* at the spec's true unknowns (the design's truth expressions, evaluated)."""
    spec = d.spec
    exprs = ca.vertcat(*[c.truth for c in d.estimates])
    syms = ca.symvar(exprs)
    f = ca.Function("truth", syms, [numeric(exprs)])
    return [float(v) for v in np.array(f(*[spec.unknowns[v.name()].true for v in syms])).ravel()]


def test_the_estimates_are_the_parameters_divided_by_each_axis_gain(three):
    """Per axis, -theta*_c x2[i] + sum_j theta*_ij rho_ij(x1) is (F_i - b_i u_i)/b_i, written here by hand."""
    t = TRUE
    by_hand = [  # m_i x2' - u (axes 1, 2); for the reversed motor (F_3 - b_3 u)/b_3 with b_3 = -1/m3
        lambda x1, x2: -t["k1"] * x1[0] + t["k2"] * (x1[1] - x1[0]) - t["c1"] * x2[0],
        lambda x1, x2: -t["k2"] * (x1[1] - x1[0]) + t["q"] * (x1[2] - x1[1]) ** 3 - t["c2"] * x2[1],
        lambda x1, x2: t["q"] * (x1[2] - x1[1]) ** 3 + t["g3"] * np.sin(x1[2]),
    ]
    truths = iter(_truths(three.design))
    x1s = ca.SX.sym("x1", 3)
    rng = np.random.default_rng(7)
    points = [(rng.normal(size=3), rng.normal(size=3)) for _ in range(4)]
    for i, ax in enumerate(three.spec.plant["inner"]["axes"]):
        c = next(truths) if ax["c"] is not None else 0.0
        rho = [parse_casadi(r, {"x1": x1s}, "rho", frozenset({"x1"})) for r in ax["rho"]]
        kappa = [next(truths) for _ in rho]
        inv_b = next(truths)
        assert inv_b == pytest.approx(-t["m3"] if i == 2 else t[f"m{i + 1}"], rel=1e-12)
        f = ca.Function("rho", [x1s], [ca.vertcat(*rho)])
        for x1, x2 in points:
            model = -c * x2[i] + float(np.dot(kappa, np.array(f(x1)).ravel()))
            assert model == pytest.approx(by_hand[i](x1, x2), rel=1e-12, abs=1e-12), i


def test_three_carts_continuous_loop_is_regulated(three):
    """The closed loop of the user's own equations (CVODES) goes to rest: within 1 um by 15 s."""
    run = aof.simulate(three, "continuous", 15.0)
    for k in ("x1_1", "x1_2", "x1_3"):
        assert abs(float(run.columns[k][-1])) < 1e-6, (k, run.columns[k][-1])


def test_an_axis_gain_of_unknown_sign_is_named_exit_1(cli, tmp_path):
    text = _three({'m3 = { true = 1.5, lower = 0.5, upper = 4.0, sign = "positive" }': "m3 = { true = 1.5 }"})
    with pytest.raises(Obstruction) as info:
        aof.derive(aof.parse_spec(text))
    assert info.value.equation == "x2_dot[3]" and info.value.term == "-u[3]/m3", info.value
    assert "unknown sign" in info.value.reason
    path = tmp_path / "case.toml"
    path.write_text(text)
    rc, _, err = cli("derive", str(path))
    assert rc == 1 and "x2_dot[3]: -u[3]/m3 has an input gain of unknown sign" in err, err


def test_a_damper_between_two_axes_is_named_and_the_rest_designs(cli, tmp_path):
    """A velocity of another axis through an unknown gain (a damper between carts) is named; the rest is 5/5."""
    text = _three({'c1/m1*x2[1] + u[1]/m1"': 'c1/m1*x2[1] + d/m1*(x2[2] - x2[1]) + u[1]/m1"',
                   "[design]": 'd = { true = 0.1, lower = 0.0 }\n[design]'})  # fmt: skip
    path = tmp_path / "case.toml"
    path.write_text(text)
    rc, _, err = cli("derive", str(path))
    assert rc == 1, err
    assert "couples the velocities of two axes through an unknown input gain" in err, err
    assert "the rest designs and proves: 5/5 without" in err, err


def test_the_two_carts_estimate_what_the_notes_say():
    """two_mass_springs: the notes name each estimate; the filtered regressors are x1[1] and x1[2] - x1[1]."""
    spec = aof.load_spec("two_mass_springs")
    assert spec.plant["procedure"] == "axes"
    assert list(spec.plant["estimate_names"]) == ["c1", "-k1", "k2", "m1", "c2", "-k2", "m2"]
    notes = " ".join(spec.plant["regressors"])
    assert "rho = x1[1]" in notes and "rho = x1[2] - x1[1]" in notes


def test_the_law_reads_no_velocity_and_u_is_uf_dot_plus_nu_uf():
    """u = uf' + nu uf: at random states, the law's u against a central difference of uf along the field."""
    d = aof.derive("two_mass_springs").design
    u, uf = numeric(d.expanded("u")), numeric(d.expanded("uf"))
    assert not any(v.name().startswith("x2") for v in ca.symvar(u))
    field = {name: numeric(d.expand(expr)) for name, expr in d.field if not name.startswith(("x1", "x2"))}
    syms = sorted(ca.symvar(ca.vertcat(u, uf, *field.values())), key=lambda v: v.name())
    free = [v for v in syms if v.name() not in d.values]
    known = [d.values[v.name()] for v in syms if v.name() in d.values]
    args = [v for v in syms if v.name() in d.values]
    dot = ca.vertcat(*[field.get(v.name(), ca.SX(0)) for v in free])  # x1 is held: uf does not read it
    f = ca.Function("f", [ca.vertcat(*free), ca.vertcat(*args)], [u, uf, dot])
    rng = np.random.default_rng(3)
    for _ in range(3):
        x0 = rng.normal(scale=0.1, size=len(free))
        u0, uf0, v = (np.array(r).ravel() for r in f(x0, known))
        h = 1e-6
        plus, minus = (np.array(f(x0 + sgn * h * v, known)[1]).ravel() for sgn in (1, -1))
        want = (plus - minus) / (2 * h) + d.values["nu"] * uf0
        assert u0 == pytest.approx(want, rel=1e-6, abs=1e-9)


GANTRY = """name = "gantry"
[plant]
class = "equations"
n = 2
x2_dot = ["-c1/m1*x2[1] + u[1]/m1", "-9.81 - c2/m2*x2[2] + u[2]/m2"]
[unknowns]
m1 = { true = 5.0, lower = 1.0, upper = 10.0, sign = "positive" }
m2 = { true = 2.0, lower = 0.5, upper = 4.0, sign = "positive" }
c1 = { true = 1.0, lower = 0.0 }
c2 = { true = 0.5, lower = 0.0 }
[design]
alpha = 2.0
eta = 6.0
lambda = 20.0
nu = 5.0
gamma = [5.0, 5.0, 5.0, 5.0, 5.0]
[initial]
x1 = [0.2, -0.1]
x2 = [0.0, 0.0]
y = [0.04, -0.02]
z = [0.012, -0.006]
theta_hat = [0.0, 1.0, 0.0, 0.0, 1.0]
"""


def test_a_known_gravity_through_an_unknown_gain_is_one_more_regressor_of_its_axis():
    """A gantry's vertical axis: -9.81 through 1/m2 is estimated as m2 * 9.81 (kappa known, kappa/b unknown)."""
    d = aof.derive(aof.parse_spec(GANTRY))
    assert d.spec.plant["procedure"] == "axes" and d.passed and len(d.checks) == 5, d.failed
    assert "rho = -9.81 (position only)" in " ".join(d.spec.plant["regressors"])
    truths = _truths(d.design)
    assert truths == pytest.approx([1.0, 5.0, 0.5, 2.0, 2.0], rel=1e-12)  # c1, m1, c2, kappa/b = m2 of -9.81, m2
    run = aof.simulate(d, "continuous", 30.0)  # the weight is held up: x1[2] back at 0 (CVODES, the user's equations)
    assert abs(float(run.columns["x1_2"][-1])) < 1e-6 and abs(float(run.columns["x1_1"][-1])) < 1e-6
