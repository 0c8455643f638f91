"""The plugin contract: a toy class registered from outside runs derive, codegen, both loops and Monte Carlo."""

import casadi as ca
import numpy as np
import pytest

import adaptive_of as aof


# A toy class defined here: a spring x2' = theta_1 k x1 + theta_2 x2 + u with a known stiffness
# scale k given in the spec as [plant] k. It reuses the Ch. 2 procedure through the public API
# by handing the scalar class a regressor k*x1: what a user's own class would do.
def _toy_read(root, plant):
    k = plant.number("k")
    plant.data["f"] = f"{k!r}*x1"  # the scalar class consumes f from the same table
    data, unknowns, design, initial = aof.plant_class("scalar").read(root, plant)
    return {"k": k, **data}, unknowns, design, initial


def _toy_build(spec):
    return aof.plant_class("scalar").build(spec)


def _toy_model(spec):
    x1, x2, u, p = ca.SX.sym("x1"), ca.SX.sym("x2"), ca.SX.sym("u"), ca.SX.sym("p", 2)
    k = spec.plant["k"]
    return aof.PlantModel(
        x1, x2, u, p, p[0] * k * x1 + p[1] * x2 + u, ("stiffness", "damping"),
        (spec.unknowns["theta_1"].true, spec.unknowns["theta_2"].true),
        {"theta_1": p[0], "theta_2": p[1]},
    )  # fmt: skip


def _toy_claims(run, summary):
    final = abs(float(run["x1"][-1]))
    return [aof.Claim("the toy spring comes to rest", final < 0.05, f"|x1(end)| = {final:.3g}")]


TOY_SPEC = """
name = "toy_spring"
[plant]
class = "toy_spring"
k = 1.5
[unknowns]
theta_1 = { true = -1.0 }
theta_2 = { true = -0.5, upper = 1.0 }
[design]
alpha = 1.0
eta = 4.0
lambda = 12.0
gamma = [1.0, 1.0]
[initial]
x1 = 0.5
x2 = 0.0
z = 0.0
theta_hat = [0.0, 0.0]
[target]
rate_hz = 500.0
position_unit = "m"
counts_per_unit = 20000.0
u_max = 50.0
dac_max = 32767
"""


@pytest.fixture(scope="module")
def toy():
    aof.register_plant_class(
        aof.SimplePlantClass(
            "toy_spring", "a spring with a known scale", _toy_read, _toy_build, _toy_model, claims=_toy_claims
        )  # fmt: skip
    )
    return aof.derive(aof.parse_spec(TOY_SPEC, "toy.toml"))


def test_a_toy_class_derives_generates_and_simulates(toy, tmp_path):
    d = toy
    assert d.passed, d.checks
    code = aof.generate_c(d, real="double")
    assert "toy_spring_double/toy_spring.c" in code.files and "toy_spring_double/sim/toy_spring_plant.c" in code.files
    code.write(tmp_path / "gen")
    assert code.check(tmp_path / "gen") == []
    t = aof.simulate(d, mode="discrete", t_end=3.0)
    assert t["t"][-1] == 3.0 and len(t["t"]) == 1501
    # the position in metres, quantised at 20000 counts per metre
    assert np.all(t["counts"] == np.floor(t["x1"] * 20000.0))
    claims = t.summary().as_dict()["claims"]
    assert claims[0]["claim"] == "the toy spring comes to rest" and claims[0]["holds"], claims
    c = aof.simulate(d, mode="c", t_end=3.0)
    assert np.max(np.abs(c["x1"] - t["x1"])) <= 1e-12
    # the optional hooks have their defaults: no report figure, no baselines, no classification
    cls = aof.plant_class("toy_spring")
    assert cls.figure_ref(d.spec, "run") is None and dict(cls.baselines(d.design)) == {}
    assert "classification" not in d.as_dict()


def test_a_toy_class_runs_a_campaign_with_the_sampled_truth(toy):
    # the model's parameters are named otherwise than the design's unknowns: the truth comes
    # from the model's own mapping, not from matching names
    cs = aof.CampaignSpec("toy.toml", runs=4, vary=(("stiffness", 20.0),), t_end=2.0, workers=1, seed=3)
    result = aof.run_campaign(cs, derivation=toy, progress=False)
    for row in result.runs:
        assert row.estimates["est_1"].true == row.parameters["stiffness"]
        assert row.estimates["est_2"].true == row.parameters["damping"]
    assert len({row.parameters["stiffness"] for row in result.runs}) == 4


def test_a_class_without_a_hook_is_refused_naming_it():
    class Half:
        name, description = "half", "no hooks"

        def read(self, root, plant):
            return {}, {}, {}, {}

    with pytest.raises(TypeError, match="'build'"):
        aof.register_plant_class(Half())


def test_an_unknown_class_names_the_known_ones():
    text = TOY_SPEC.replace('class = "toy_spring"', 'class = "toy_spirng"')
    with pytest.raises(aof.SpecError) as exc:
        aof.parse_spec(text, "toy.toml")
    assert "plant.class" in str(exc.value) and "rotor_friction" in str(exc.value) and "toy_spirng" in str(exc.value)
