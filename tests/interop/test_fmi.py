"""The FMUs: valid for FMPy, the same C as the loop (commands bit for bit), the two FMUs closing the C loop."""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

from adaptive_of import plants  # noqa: E402
from adaptive_of.codegen.fmu import build_fmu, compile_library, platform_folder  # noqa: E402
from adaptive_of.codegen.step import build_step  # noqa: E402
from adaptive_of.codegen.toolchain import BuildError  # noqa: E402
from adaptive_of.interop.fmi import cosimulate, run_controller  # noqa: E402
from adaptive_of.pipeline.loading import load_spec, parse_spec  # noqa: E402
from adaptive_of.pipeline.steps import build_design  # noqa: E402
from adaptive_of.sim.runs import c_program, run_c  # noqa: E402

SPECS = Path(__file__).parent.parent / "specs"
#: two shipped designs and a user's equations spec (the rotor written as equations)
DESIGNS = ("cmg_rotor", "pendulum", str(SPECS / "eq_cmg_rotor.toml"))


def _parts(name: str):
    spec = load_spec(name)
    design = build_design(spec)
    return design, build_step(design), plants.get(spec.plant_class).model(spec)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Every FMU the tests use, built once: (design, kind, fmi, real) -> path."""
    out = tmp_path_factory.mktemp("fmu")
    paths = {}
    for name in DESIGNS:
        design, step, model = _parts(name)
        for fmi in (2, 3):
            kinds = ("controller", "plant") if name in ("cmg_rotor", "pendulum") else ("controller",)
            for kind in kinds:
                f = build_fmu(step, design.spec, model, kind, "double", fmi)
                paths[(name, kind, fmi, "double")] = f.write(out / f"{Path(name).stem}{fmi}")
    design, step, model = _parts("cmg_rotor")
    fmu = build_fmu(step, design.spec, model, "controller", "float", 2)  # float: -Wdouble-promotion too
    paths[("cmg_rotor", "controller", 2, "float")] = fmu.write(out / "float")
    return paths


@pytest.fixture(scope="module")
def c_runs():
    """The C target loop of cmg_rotor and of the pendulum, 20 s, every sample."""
    out = {}
    for name in ("cmg_rotor", "pendulum"):
        design = build_design(load_spec(name))
        out[name] = run_c(c_program(design), 20.0, 1)[0]
    return out


def test_fmpy_finds_no_problem(built):
    for key, path in built.items():
        assert validate_fmu(str(path)) == [], key


def test_model_description_says_what_the_fmu_is(built):
    spec = load_spec("cmg_rotor")
    for fmi in (2, 3):
        md = fmpy.read_model_description(str(built[("cmg_rotor", "controller", fmi, "double")]))
        assert md.fmiVersion == f"{fmi}.0"
        assert float(md.defaultExperiment.stepSize) == 1.0 / spec.target.rate_hz
        assert spec.sha256 in md.description
        var = {v.name: v for v in md.modelVariables}
        assert var["counts"].causality == "input" and var["counts"].type in ("Integer", "Int32")
        assert var["u"].causality == "output" and var["u"].type in ("Real", "Float64")
        assert var["fault"].causality == "output"
        assert {f"est_{i}" for i in (1, 2, 3)} <= set(var) and "xc_theta_hat_2" in var
        if fmi == 3:
            root = ET.fromstring(zipfile.ZipFile(built[("cmg_rotor", "controller", 3, "double")]).read(
                "modelDescription.xml"))  # fmt: skip
            assert root.find("CoSimulation").get("fixedInternalStepSize") == repr(1.0 / spec.target.rate_hz)
        plant = {v.name: v for v in fmpy.read_model_description(str(built[("cmg_rotor", "plant", fmi, "double")]))
                 .modelVariables}  # fmt: skip
        assert plant["u"].causality == "input" and plant["x1"].causality == "output"
        assert {n for n, v in plant.items() if v.causality == "parameter"} == {"p_a", "p_b", "p_c", "p_f"}


def test_the_zip_is_deterministic_and_holds_source_and_binary(built, tmp_path):
    design, step, model = _parts("pendulum")
    first = build_fmu(step, design.spec, model, "controller", "double", 3)
    again = build_fmu(step, design.spec, model, "controller", "double", 3)
    assert first.data == again.data
    with zipfile.ZipFile(built[("pendulum", "controller", 3, "double")]) as zf:
        infos = zf.infolist()
    names = [i.filename for i in infos]
    assert names == sorted(names) and {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
    assert f"binaries/{platform_folder(3)}/pendulum_controller.so" in names
    assert {"sources/pendulum.c", "sources/pendulum_law.c", "sources/fmi3.c"} <= set(names)


def test_the_binary_is_built_with_the_strict_flags(tmp_path):
    # an implicit double -> int conversion: fine for a plain gcc, refused under -Wconversion -Werror
    with pytest.raises(BuildError, match="conversion"):
        compile_library({"x.c": "int f(double x);\nint f(double x) { return x; }\n"}, {}, "double", tmp_path / "x")


@pytest.mark.parametrize("name,fmi", [("cmg_rotor", 2), ("cmg_rotor", 3), ("pendulum", 2)])
def test_fed_the_c_loops_counts_the_fmu_gives_its_commands_bit_for_bit(built, c_runs, name, fmi):
    raw = c_runs[name]
    out = run_controller(built[(name, "controller", fmi, "double")], raw["counts"].astype(np.int64))
    assert np.array_equal(out["u"], raw["u_cmd"])
    for col in out:
        if col.startswith(("est_", "xc_")):
            assert np.array_equal(out[col], raw[col]), col
    assert not np.any(out["fault"])


@pytest.mark.parametrize("name,fmi", [("cmg_rotor", 2), ("pendulum", 3)])
def test_controller_and_plant_fmus_reproduce_the_c_loop(built, c_runs, name, fmi):
    raw = c_runs[name]
    cpu = load_spec(name).target.counts_per_position_unit
    got = cosimulate(built[(name, "controller", fmi, "double")], built[(name, "plant", fmi, "double")], 20.0)
    assert len(got["t"]) == len(raw["t"]) == 20001
    assert np.max(np.abs(got["x1"] - raw["x1"])) * cpu <= 1e-9
    assert np.array_equal(got["counts"], raw["counts"]) and np.array_equal(got["u"], raw["u_cmd"])


def test_cli_builds_both_fmus_and_refuses_a_failing_design(cli, make_spec, tmp_path):
    rc, out, _ = cli("fmu", "pendulum", "--out", str(tmp_path / "f"), "--fmi", "3", "--plant")
    assert rc == 0, out
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["pendulum_controller.fmu", "pendulum_plant.fmu"]
    assert "proved" in fmpy.read_model_description(str(tmp_path / "f" / "pendulum_controller.fmu")).description
    spec = make_spec("cmg_rotor", laws={"beta_1": "gamma_1*e1**2"})
    rc, _, err = cli("fmu", spec, "--out", str(tmp_path / "o"))
    assert rc == 1 and "refusing" in err and not (tmp_path / "o").exists()


def test_without_fmpy_the_cli_names_the_extra(cli, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "fmpy", None)  # import fmpy now raises ImportError
    rc, _, err = cli("fmu", "cmg_rotor", "--out", str(tmp_path / "o"))
    assert rc == 4 and "adaptive-of[fmu]" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # the folder made for the FMU goes with the error


def test_three_positions_make_vector_signals_that_close_the_c_loop(tmp_path):
    from ..conftest import spec_text
    from ..sim.test_twin import COUPLED3_TARGET

    spec = parse_spec(spec_text("coupled3") + COUPLED3_TARGET, "coupled3_target.toml")
    design = build_design(spec)
    step, model = build_step(design), plants.get(spec.plant_class).model(spec)
    c = build_fmu(step, spec, model, "controller", "double", 3).write(tmp_path)
    p = build_fmu(step, spec, model, "plant", "double", 2).write(tmp_path)  # FMI 2 and 3 FMUs in one loop
    assert validate_fmu(str(c)) == [] and validate_fmu(str(p)) == []
    raw = run_c(c_program(design), 2.0, 1)[0]
    got = cosimulate(c, p, 2.0)
    for i in (1, 2, 3):
        assert np.array_equal(got[f"counts_{i}"], raw[f"counts_{i}"]) and np.array_equal(got[f"x1_{i}"], raw[f"x1_{i}"])
        assert np.array_equal(got[f"u_{i}"], raw[f"u_cmd_{i}"])
