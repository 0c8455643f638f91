"""The ``equations`` plant class: report twins, obstructions named, the rest designed, malformed equations."""

from __future__ import annotations

import json
import re
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.core.errors import DesignError
from adaptive_of.plants.equations import Obstruction, rest_of
from adaptive_of.spec.reader import DESIGNS_DIR

from ..conftest import SPECS

#: built-in design -> its twin written as equations (tests/specs/eq_*.toml)
TWINS = {name: f"eq_{name}" for name in ("scalar_stabilization", "scalar_tracking", "coupled3", "cmg_rotor")}
# codegen needs one (the four differ only in name); 1000 counts per unit of x1, so that the encoder sees the task
TARGET = (
    '\n[target]\nrate_hz = 1000.0\nposition_unit = "1"\ncounts_per_unit = 1000.0\nu_max = 1000.0\ndac_max = 32767\n'
)
FUNCS = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "sinh", "cosh", "abs", "lncosh", "erf", "atan", "asinh")


def _with_target(text: str) -> str:
    return text if "[target]" in text else text + TARGET


@cache
def _derived(path: str) -> aof.Derivation:
    return aof.derive(path)


def _pair(tmp: Path, builtin: str) -> tuple[aof.Derivation, aof.Derivation]:
    """The built-in and its twin, both with a [target] (which changes no law), derived once each."""
    out = []
    for name, text in (
        (builtin, (DESIGNS_DIR / f"{builtin}.toml").read_text()),
        (TWINS[builtin], (SPECS / f"{TWINS[builtin]}.toml").read_text()),
    ):
        path = tmp / f"{name}.toml"
        if not path.exists():
            path.write_text(_with_target(text))
        out.append(_derived(str(path)))
    return out[0], out[1]


@pytest.fixture(scope="module")
def tmp_module(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("equations")


def _sympy_law(text: str) -> sp.Expr:
    """A law text of derive --json in SymPy: every name a plain symbol (x1[2] -> x1_2_), functions kept."""

    def rename(m: re.Match) -> str:
        name, index = m.group(1), m.group(2)
        if name in FUNCS and not index:
            return name
        return f"v_{name}" + (f"_{index[1:-1]}_" if index else "")

    text = re.sub(r"\b([A-Za-z_]\w*)(\[\d+\])?", rename, text)
    return sp.parse_expr(text, local_dict={"lncosh": sp.Function("lncosh"), "abs": sp.Abs}, evaluate=True)


def _laws_json(d: aof.Derivation) -> dict:
    """The laws as ``derive --json`` prints them (report.json_text of the same derivation)."""
    return json.loads(json.dumps(d.as_dict()))["laws"]


@pytest.mark.parametrize("builtin", sorted(TWINS))
def test_twin_derives_the_same_laws_and_the_same_c(builtin, tmp_module):
    ref, eq = _pair(tmp_module, builtin)
    assert ref.passed and eq.passed, (ref.failed, eq.failed)
    assert [c.name for c in eq.checks] == [c.name for c in ref.checks] and len(eq.checks) == 5
    a, b = _laws_json(ref), _laws_json(eq)
    assert sorted(a) == sorted(b)
    for name in a:
        la, lb = (a[name], b[name]) if isinstance(a[name], list) else ([a[name]], [b[name]])
        assert len(la) == len(lb), name
        for x, y in zip(la, lb, strict=True):
            assert sp.expand(_sympy_law(x) - _sympy_law(y)) == 0, (name, x, y)
    # the procedure the classifier chose is the twin's class
    procedure = {"scalar_stabilization": "Ch. 2", "scalar_tracking": "Ch. 2", "coupled3": "Ch. 3", "cmg_rotor": "Ch. 4"}
    assert any(f"procedure report {procedure[builtin]}" in n for n in eq.as_dict()["notes"])
    # the same C, up to the design's name and the spec provenance line
    ca_ = aof.generate_c(ref, real="double").files
    cb = aof.generate_c(eq, real="double").files

    def norm(files: dict, name: str) -> dict:
        out = {}
        for k, v in files.items():
            lines = [ln for ln in v.splitlines() if not ln.startswith(" * Spec ")]
            text = "\n".join(lines).replace(name, "NAME").replace(name.upper(), "NAME")
            out[k.replace(name, "NAME")] = re.sub(r" {2,}", " ", text)  # the comments' column follows the name's length
        return out

    na, nb = norm(ca_, builtin), norm(cb, TWINS[builtin])
    assert sorted(na) == sorted(nb)
    for k in na:  # the controller a user embeds: the same bytes
        if "/sim/" not in k:
            assert na[k] == nb[k], k
    # the simulated plant is the user's own equations in the user's parameters (sim/): the same
    # plant all the same, so the quantised loops agree
    if ref.spec.target is not None:
        ta = aof.simulate(ref, mode="discrete", t_end=2.0)
        tb = aof.simulate(eq, mode="discrete", t_end=2.0)
        for xa, xb in zip(ta.series("x1"), tb.series("x1"), strict=True):
            assert float(np.max(np.abs(xa - xb))) <= 1e-9 * (float(np.max(np.abs(xa))) + 1.0)


def test_a_law_that_differs_is_seen(tmp_module):
    """The symbolic comparison of laws can fail: a twin with another regressor differs."""
    ref, _ = _pair(tmp_module, "scalar_stabilization")
    text = (SPECS / "eq_scalar_stabilization.toml").read_text().replace("theta_1*x1 +", "theta_1*x1**3 +")
    path = tmp_module / "eq_other.toml"
    path.write_text(text)
    other = _derived(str(path))
    a, b = _laws_json(ref), _laws_json(other)
    assert sp.expand(_sympy_law(a["zdot"]) - _sympy_law(b["zdot"])) == 0
    assert sp.expand(_sympy_law(a["beta_1"]) - _sympy_law(b["beta_1"])) != 0


def test_attitude_exits_1_naming_the_gyroscopic_term(cli):
    rc, out, err = cli("derive", "attitude")
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "x2_dot[1]: p_1*x2[2]*x2[3] is quadratic in the unmeasured velocity" in lines[0]
    assert "the method needs velocity to enter linearly (report Ch. 3 assumption" in lines[0]
    assert "the rest designs and proves: 5/5 without p_1*x2[2]*x2[3], p_2*x2[1]*x2[3], p_3*x2[1]*x2[2]" in lines[0]


def test_attitude_obstruction_object_and_rest():
    with pytest.raises(Obstruction) as info:
        aof.derive("attitude")
    exc = info.value
    assert isinstance(exc, DesignError)
    d = exc.as_dict()
    assert d["equation"] == "x2_dot[1]" and d["term"] == "p_1*x2[2]*x2[3]"
    assert "velocity to enter linearly" in d["assumption"] and "conclusion" in d["assumption"]
    assert d["rest"]["checks_passed"] == 5 and d["rest"]["checks"] == 5
    json.dumps(d)  # JSON-ready
    rest = rest_of(aof.load_spec("attitude"))
    assert rest.passed and len(rest.checks) == 5
    assert rest.removed == ("p_1*x2[2]*x2[3]", "p_2*x2[1]*x2[3]", "p_3*x2[1]*x2[2]")
    assert rest.message.startswith("the rest designs and proves: 5/5 without")
    notes = list(rest.design.notes)
    assert any("procedure report Ch. 3" in n for n in notes)
    assert any("U_1 = [-363*x1[1]/100000000, 0, 0]" in n for n in notes), notes


def test_attitude_json_has_the_obstruction(cli):
    rc, out, _ = cli("derive", "attitude", "--json")
    assert rc == 1
    obj = json.loads(out)
    assert obj["obstruction"]["term"] == "p_1*x2[2]*x2[3]" and obj["obstruction"]["equation"] == "x2_dot[1]"


def test_two_link_arm_names_the_coriolis_term(cli):
    rc, _, err = cli("derive", "two_link_arm")
    assert rc == 1
    line = err.strip()
    assert len(line.splitlines()) == 1
    assert "x2_dot[1]: p_1*(x2[2]**2 + 2*x2[1]*x2[2])*sin(x1[2]) is quadratic in the unmeasured velocity" in line
    assert "the rest designs and proves: 5/5 without" in line and "-p_1*x2[1]**2*sin(x1[2])" in line


def test_mass_spring_damper_designs_and_its_c_loop_runs():
    d = aof.derive("mass_spring_damper")
    assert d.passed and len(d.checks) == 5, d.failed
    notes = d.as_dict()["notes"]
    assert any("extended by this tool to position regressors" in n for n in notes)
    assert any("b = 1/m" in n for n in notes) and any("-k of rho_1 = x1" in n for n in notes)
    t = aof.simulate(d, "c", 20.0)
    s = t.summary().as_dict()
    assert all(c["holds"] for c in s["claims"]), s["claims"]
    assert abs(float(t["x1"][-1])) < 1e-4 and s["saturated_samples"] == 0


def test_pendulum_eq_is_classified_as_ch2():
    d = aof.derive("pendulum_eq")
    assert d.passed, d.failed
    notes = d.as_dict()["notes"]
    assert any("theta_1 estimates p, regressor f_1 = 981*sin(x1)/100 (position only)" in n for n in notes), notes
    assert any("theta_2 estimates -d, regressor x2 (linear in velocity)" in n for n in notes), notes
    assert d.design.bounds["theta_2"] == (None, 0.5)  # -d <= 0.5 from d >= -0.5


def test_designs_lists_the_equation_examples(cli):
    rc, out, _ = cli("designs")
    assert rc == 0
    for name in ("pendulum_eq", "attitude", "two_link_arm", "mass_spring_damper"):
        assert re.search(rf"^{name}\s", out, re.M), name


# Malformed equations and classification, on a small coupled spec -------------------------------------

BASE = """name = "eq_case"
[plant]
class = "equations"
n = 2
x2_dot = XDOT
[unknowns]
p = { true = 1.0 }
q = { true = 1.0, abs_bound = 2.0 }
[design]
alpha = 1.0
eta = 2.0
lambda = 5.0
nu = 5.0
k = [3.0]
gamma_theta = [1.0]
gamma_phi = [1.0]
[initial]
x1 = [1.0, 2.0]
x2 = [0.0, 0.0]
y = [0.0, 0.0]
z = [0.0, 0.0]
W_hat = [[0.0, 0.0]]
theta_hat = [0.0]
phi_hat = [0.0]
"""
GOOD = ["p*sin(x1[1]) + q*x2[2] + u[1]", "p*x1[2] - q*x2[1] + u[2]"]


def _case(eqs: list[str]) -> str:
    return BASE.replace("XDOT", json.dumps(eqs))


@pytest.mark.parametrize(
    ("eqs", "key", "says"),
    [
        ([GOOD[0], "p*x1[2] + sin(u[2])"], "plant.x2_dot[2]", "sin(u[2]) is nonlinear in u[2]"),
        ([GOOD[0], "p*x1[2] + w + u[2]"], "plant.x2_dot[2]", "unknown symbol 'w'"),
        ([GOOD[0]], "plant.x2_dot", "expected 2 expressions (n = 2), got 1"),
        (["p*sin(x1[1]) + u[1]", "p*x1[2] + u[2]"], "unknowns.q", "the unknown 'q' appears in no equation"),
        ([GOOD[0], "p*x1[3] + u[2]"], "plant.x2_dot[2]", "out of range"),
    ],
)
def test_malformed_equations_exit_2_naming_the_key(cli, tmp_path, eqs, key, says):
    path = tmp_path / "case.toml"
    path.write_text(_case(eqs))
    rc, out, err = cli("derive", str(path))
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1
    assert f"{key}: " in err and says in err, err
    assert out == ""


def test_the_good_case_designs():
    d = aof.derive(aof.parse_spec(_case(GOOD)))
    assert d.passed


@pytest.mark.parametrize(
    ("eqs", "equation", "term", "reason"),
    [
        (
            [GOOD[0], "p*x1[2] - q*x2[1]*x1[1] + u[2]"],
            "x2_dot[2]",
            "-q*x1[1]*x2[1]",
            "multiplies the unmeasured velocity",
        ),
        (["p*sin(x1[1]) + q*tanh(x2[2]) + u[1]", GOOD[1]], "x2_dot[1]", "q*tanh(x2[2])", "nonlinear in the unmeasured"),
        (["sin(p*x1[1]) + q*x2[2] + u[1]", GOOD[1]], "x2_dot[1]", "sin(p*x1[1])", "not a product of an unknown"),
        (["p*x1[1] + 3 + q*x2[2] + u[1]", GOOD[1]], "x2_dot[1]", "3", "is a known term"),
        ([GOOD[0] + " + u[2]", GOOD[1]], "x2_dot[1]", "u[2]", "lets u[2] act on x2_dot[1]"),
        ([GOOD[0], "p*x1[2] - q*x2[1] + 2*u[2]"], "x2_dot[2]", "2*u[2]", "has the input gain 2"),
        # no input at all: the unactuated velocity is named (and the subsystem left to design, issue 31)
        ([GOOD[0], "p*x1[2] - q*x2[1]"], "x2_dot[2]", "x2[2]", "is unactuated: no input enters x2_dot[2]"),
    ],
)
def test_classification_names_the_offending_term(eqs, equation, term, reason):
    spec = aof.parse_spec(_case(eqs))
    first = spec.plant["problems"][0]
    assert (first["equation"], first["term"]) == (equation, term)
    assert reason in first["reason"]


def test_a_product_of_unknowns_is_reparameterised():
    """p*q multiplying a function of the state is one new parameter (exact), with its bounds derived."""
    text = _case(["p*q*sin(x1[1]) + q*x2[2] + u[1]", "p*x1[2] - q*x2[1] + u[2]"]).replace(
        "gamma_theta = [1.0]", "gamma_theta = [1.0, 1.0]"
    )
    text = text.replace("theta_hat = [0.0]", "theta_hat = [0.0, 0.0]").replace(
        "p = { true = 1.0 }", "p = { true = 0.5 }"
    )
    spec = aof.parse_spec(text)
    assert not spec.plant["problems"]
    assert [u.name for u in spec.unknowns["theta"]] == ["theta_1", "theta_2"]
    assert any("estimates p*q" in r for r in spec.plant["regressors"])
    assert spec.unknowns["theta"][1].true == 0.5 and spec.unknowns["phi"][0].lower == -2.0
    assert aof.derive(spec).passed


def test_an_unknown_input_gain_is_divided_out_as_in_ch4():
    """x2' = -c x2 - f tanh(a x2) + b u goes to the rotor class; with b of unknown sign it is named."""
    spec = aof.parse_spec((SPECS / "eq_cmg_rotor.toml").read_text())
    assert spec.plant["procedure"] == "rotor_friction" and spec.plant["inner"] == {"a": 0.003}
    bad = (
        (SPECS / "eq_cmg_rotor.toml")
        .read_text()
        .replace('b = { true = 0.8065, sign = "positive" }', "b = { true = 0.8 }")
    )
    first = aof.parse_spec(bad).plant["problems"][0]
    assert first["term"] == "b*u" and "unknown sign" in first["reason"]


def test_several_position_regressors_use_the_scalar_f_list():
    """n = 1 with two position unknowns: the scalar class's f list, one estimate per unknown, 5/5."""
    text = (SPECS / "eq_scalar_stabilization.toml").read_text()
    text = text.replace('"theta_1*x1 + theta_2*x2 + u"', '"theta_1*x1 + q*sin(x1)**3 + theta_2*x2 + u"')
    text = text.replace(
        "theta_2 = { true = 2.0, upper = 3.0 }", "theta_2 = { true = 2.0, upper = 3.0 }\nq = { true = 1.0 }"
    )
    text = text.replace("gamma = [1.0, 1.0]", "gamma = [1.0, 1.0, 1.0]").replace("[0.0, 0.0]", "[0.0, 0.0, 0.0]")
    spec = aof.parse_spec(text)
    assert spec.plant["inner"] == {"f": ("x1", "(sin(x1))**(3)")}
    assert [u.name for u in spec.unknowns.values()] == ["theta_1", "theta_2", "theta_3"]
    assert spec.unknowns["theta_3"].upper == 3.0  # the velocity's unknown is the last
    d = aof.derive(spec)
    assert d.passed, d.failed
    assert "beta_3" in d.laws
