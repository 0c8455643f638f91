"""Several axes (procedure axes): tracking a reference per axis, and an odd monotone friction per axis (issue 31)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.pipeline.steps import law_texts

from ..conftest import SPECS

#: (spec, run length): a gantry tracking a step on each axis (Ch. 3's filters, no position regressor), an XY
#: flexure stage tracking a circle (filters with the flexures' springs as position regressors).
TRACKING = {"axes_gantry": 5.0, "axes_xy_stage": 8.0}
#: an az/el mount with Coulomb friction tanh(50 x2[i]) on each axis and gravity on elevation; an ROV with quadratic
#: drag x2[1]*abs(x2[1]) on surge: Ch. 4 on every axis, one sector step per friction.
FRICTION = {"axes_az_el": ("tanh(50*x)", 8.0), "axes_rov_drag": ("x*abs(x)", 6.0)}
NUMPY_G = {"tanh(50*x)": lambda v: np.tanh(50 * v), "x*abs(x)": lambda v: v * np.abs(v)}


def _text(name: str) -> str:
    return (SPECS / f"{name}.toml").read_text()


@pytest.fixture(scope="module")
def derived() -> dict:
    return {name: aof.derive(aof.parse_spec(_text(name), f"{name}.toml")) for name in [*TRACKING, *FRICTION]}


@pytest.mark.parametrize("name", sorted(TRACKING))
def test_tracking_on_two_axes_derives_5_of_5_and_the_main_job_exits_0(cli, tmp_path, derived, name):
    d = derived[name]
    assert d.passed and len(d.checks) == 5, d.failed
    assert d.spec.reference.axes == 2 and any("tracking on several axes" in n for n in d.design.notes)
    path = tmp_path / f"{name}.toml"
    path.write_text(_text(name))
    rc, out, err = cli("run", str(path), "--out", str(tmp_path / "out"), "--t-end", repr(TRACKING[name]))
    assert rc == 0, err
    for mode in ("continuous", "discrete", "c"):  # every mode meets the [requirements], each axis on its own r1
        line = next(x for x in out.splitlines() if x.startswith(f"{name} {mode}:"))
        assert "requirements met 2/2" in line and "saturated 0" in line, line
    s = json.loads((tmp_path / "out" / "simulation" / "c" / "summary.json").read_text())
    assert all(r["held"] for r in s["requirements"]), s["requirements"]


def test_each_axis_s_error_is_its_own_reference_s_in_the_c_loop(derived):
    """Measured against each axis's r1 (two different set-points / curves), independently of the tool's metrics."""
    for name, t_end in TRACKING.items():
        t = aof.simulate(derived[name], "c", t_end)
        cpu = t.counts_per_unit
        refs = [t["r1_1"], t["r1_2"]]
        assert not np.allclose(refs[0], refs[1])
        late = t["t"] >= t_end - 1.0
        for i in range(2):
            err = np.abs(t[f"counts_{i + 1}"] - np.floor(refs[i] * cpu)) / cpu  # the encoder against r1[i]
            assert float(np.max(err[late])) <= derived[name].spec.requirements.position_band, (name, i)


def _mutated(name: str, law: str, texts: dict) -> aof.Derivation:
    new = texts[law]
    if isinstance(new, list):
        new = [f"({new[0]})*1001/1000", *new[1:]]
    else:
        new = f"({new})*1001/1000"
    text = _text(name) + "\n[laws]\n" + f"{law} = {json.dumps(new)}\n"
    return aof.derive(aof.parse_spec(text, f"{name}_mutated.toml"))


@pytest.mark.parametrize("name", sorted(TRACKING))
def test_a_mutation_of_each_law_is_caught_by_the_prover(derived, name):
    texts = law_texts(derived[name].design)
    assert {"yrdot", "yrddot", "ey", "sbar", "w", "u"} <= set(texts)  # the tracking laws among them
    laws = list(texts)
    if name == "axes_xy_stage":  # the gantry's laws are mutated one by one there: here the stage's own (its
        # springs' filtered regressors) and those an r1(t) reference feeds, a second of prover time each
        gantry = set(law_texts(derived["axes_gantry"].design))
        laws = [law for law in texts if law not in gantry or law in ("yrdot", "yrddot", "w", "u")]
    missed = [law for law in laws if _mutated(name, law, texts).passed]
    assert not missed, missed


@pytest.mark.parametrize("name", sorted(FRICTION))
def test_a_friction_per_axis_derives_5_of_5_with_the_sector_step_per_axis(derived, name):
    g, _ = FRICTION[name]
    d = derived[name]
    assert d.passed and len(d.checks) == 5, d.failed
    assert d.spec.plant["inner"]["mode"] == "direct"
    sign = next(c for c in d.checks if c.name == "lyapunov_sign").detail
    frictions = sum(len(ax["frictions"]) for ax in d.spec.plant["inner"]["axes"])
    assert sign.count(f"for g(x) = {g}: lemma g odd and non-decreasing proved") == frictions, sign
    assert sign.count("in numbers, (g(A) + g(B))(A + B) >= 0 on all") == frictions, sign
    # the inequality in numbers here, independently of the tool: (g(A) + g(B)) (A + B) >= 0 on a grid of pairs
    grid = np.concatenate([-np.logspace(-5, 2, 80), [0.0], np.logspace(-5, 2, 80)])
    A, B = np.meshgrid(grid, grid)
    gn = NUMPY_G[g]
    assert np.all((gn(A) + gn(B)) * (A + B) >= -1e-12 * (1 + np.abs(A) + np.abs(B)) ** 4)
    assert "x2" not in " ".join(map(str, d.laws["u"]))  # g of the velocity-free sbar, never of x2


@pytest.mark.parametrize("name", sorted(FRICTION))
def test_a_friction_per_axis_c_loop_meets_its_requirements(derived, name):
    s = aof.simulate(derived[name], "c", FRICTION[name][1]).summary().as_dict()
    assert s["requirements"] and all(r["held"] for r in s["requirements"]), s["requirements"]


@pytest.mark.parametrize(
    ("old", "new", "named", "reason"),
    [
        ("tanh(50*x2[1])", "tanh(x2[1] + x2[2])", "-Fa*tanh(x2[1] + x2[2])/Ja", "couples the velocities of several"),
        (
            "tanh(50*x2[1])",
            "tanh(50*x2[2])",
            "-Fa*tanh(50*x2[2])/Ja",
            "is nonlinear in the unmeasured velocity of another axis, x2[2]",
        ),
        (
            "sin(x1[2])",
            "sin(x1[2] - x1[1])",
            "-Fa*tanh(50*x2[1])/Ja",
            "is a friction term on a plant whose axes are coupled through the positions",
        ),
    ],
)
def test_a_friction_the_sector_step_per_axis_does_not_cover_is_named(cli, tmp_path, old, new, named, reason):
    text = _text("axes_az_el").replace(old, new)
    if "x1[1]" in new:  # the rest is Ch. 3's filtered axes: their numbers
        text = text.replace("lambda = 50.0", "lambda = 50.0\nnu = 5.0").replace(
            "x2 = [0.0, 0.0]", "x2 = [0.0, 0.0]\ny = [0.0, 0.0]"
        )
        rest_gamma = 5
    else:
        rest_gamma = 6
    text = text.replace("gamma = [50.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0]", f"gamma = {[50.0] * rest_gamma}")
    text = text.replace("theta_hat = [0.4, 0.6, 1.6, 0.25, 0.4, 2.4, 0.8]", f"theta_hat = {[0.5] * rest_gamma}")
    path = tmp_path / "case.toml"
    path.write_text(text)
    rc, _, err = cli("derive", str(path))
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert f"x2_dot[1]: {named} {reason}" in err, err
    assert "the rest designs and proves: 5/5" in err, err
