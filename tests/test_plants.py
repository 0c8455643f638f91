"""Plant classes as plugins: a toy class registered from outside the package, and the import layering."""

import ast
from pathlib import Path

import casadi as ca
import numpy as np

import adaptive_of as aof
from adaptive_of import plants

PACKAGE = Path(aof.__file__).parent
#: Modules that belong to one plant class (the rotor's baselines belong to rotor_friction).
CLASS_MODULES = {m.rsplit(".", 1)[1] for m in plants.BUILTIN_MODULES.values()} | {"baselines"}


def _imported_modules(path: Path) -> set[str]:
    """The package-relative modules a file imports, read from its syntax tree (never executed)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module:
                out.add(node.module.split(".")[0])
            elif node.level == 1:
                out |= {a.name for a in node.names}
            elif node.module and node.module.startswith("adaptive_of."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out |= {a.name.split(".")[1] for a in node.names if a.name.startswith("adaptive_of.")}
    return out


def test_no_generic_module_imports_a_plant_class_module():
    generic = [p for p in PACKAGE.glob("*.py") if p.stem not in CLASS_MODULES]
    assert len(generic) > 15
    offenders = {p.name: sorted(_imported_modules(p) & CLASS_MODULES) for p in generic}
    assert not {k: v for k, v in offenders.items() if v}, offenders


def test_the_layering_check_can_fail(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from .friction import model\nimport adaptive_of.scalar\n")
    assert _imported_modules(bad) & CLASS_MODULES == {"friction", "scalar"}


# A toy class defined here: a spring x2' = theta_1 k x1 + theta_2 x2 + u with a known stiffness
# scale k given in the spec as [plant] k. It reuses the Ch. 2 procedure through the public API
# by handing the scalar class a regressor k*x1: what a user's own class would do.
def _toy_read(root, plant):
    k = plant.number("k")
    plant.data["f"] = f"{k!r}*x1"  # the scalar class consumes f from the same table
    data, unknowns, design, initial = plants.get("scalar").read(root, plant)
    return {"k": k, **data}, unknowns, design, initial


def _toy_build(spec):
    return plants.get("scalar").build(spec)


def _toy_model(spec):
    x1, x2, u, p = ca.SX.sym("x1"), ca.SX.sym("x2"), ca.SX.sym("u"), ca.SX.sym("p", 2)
    k = spec.plant["k"]
    return aof.PlantModel(
        x1, x2, u, p, p[0] * k * x1 + p[1] * x2 + u, ("theta_1", "theta_2"),
        (spec.unknowns["theta_1"].true, spec.unknowns["theta_2"].true),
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


def test_a_toy_class_registered_from_outside_derives_generates_and_simulates(tmp_path):
    aof.register_plant_class(
        aof.SimplePlantClass(
            "toy_spring", "a spring with a known scale", _toy_read, _toy_build, _toy_model, claims=_toy_claims
        )  # fmt: skip
    )
    spec = aof.parse_spec(TOY_SPEC, "toy.toml")
    d = aof.derive(spec)
    assert d.passed, d.checks
    code = aof.generate_c(d, real="double")
    assert "toy_spring_double/toy_spring.c" in code.files and "toy_spring_double/sim/toy_spring_plant.c" in code.files
    code.write(tmp_path / "gen")
    assert code.check(tmp_path / "gen") == []
    t = aof.simulate(d, mode="discrete", t_end=3.0)
    assert t["t"][-1] == 3.0 and len(t["t"]) == 1501
    # the position in metres, quantised at 20000 counts per metre
    assert np.all(t["counts"] == np.floor(t["x1"] * 20000.0))
    claims = t.summary()["claims"]
    assert claims[0]["claim"] == "the toy spring comes to rest" and claims[0]["holds"], claims
    c = aof.simulate(d, mode="c", t_end=3.0)
    assert np.max(np.abs(c["x1"] - t["x1"])) <= 1e-12


def test_an_unknown_class_names_the_known_ones():
    text = TOY_SPEC.replace('class = "toy_spring"', 'class = "toy_spirng"')
    try:
        aof.parse_spec(text, "toy.toml")
    except aof.SpecError as exc:
        assert "plant.class" in str(exc) and "rotor_friction" in str(exc) and "toy_spirng" in str(exc)
    else:
        raise AssertionError("an unknown class was accepted")
