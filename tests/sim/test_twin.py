"""The target loop for every design: the C loop against its Python twin, units, vectors, honest exits, memory."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.sim import twin as loop

from ..conftest import spec_text

COUPLED3_TARGET = (
    '\n[target]\nrate_hz = 1000.0\nposition_unit = "m"\ncounts_per_unit = 100000.0\nu_max = 100.0\ndac_max = 32767\n'
)


def _agree(c, py, tol=1e-9):
    assert list(c.columns) == list(py.columns)
    for name in c.columns:
        a, b = c[name], py[name]
        assert np.all(np.abs(a - b) <= tol * np.maximum(np.abs(b), 1.0)), name


@pytest.fixture(scope="module")
def pendulum():
    return aof.derive("pendulum")


def test_the_pendulum_is_a_builtin_in_radians(pendulum):
    assert "pendulum" in aof.builtin_names()
    t = pendulum.spec.target
    assert (t.position_unit, t.counts_per_rev, t.rate_hz) == ("rad", 4096, 1000.0) and pendulum.passed


def test_pendulum_c_loop_equals_the_python_loop_and_settles_within_2_counts(pendulum):
    c = aof.simulate(pendulum, "c", 20.0)
    py = aof.simulate(pendulum, "discrete", 20.0)
    _agree(c, py)
    # the encoder of the loop: 4096 counts per 2 pi, floor of the true angle
    assert np.all(c["counts"] == np.floor(c["x1"] * 4096 / (2 * np.pi)))
    tail = c["t"] >= 15.0
    assert np.max(np.abs(c["counts"][tail])) <= 2
    # u leaves as DAC codes of a 12-bit DAC scaled to 200 rad/s^2: applied u is a whole code times 200/2047
    codes = c["u"] / (200.0 / 2047)
    assert np.max(np.abs(codes - np.round(codes))) < 1e-9 and np.max(np.abs(codes)) <= 2047


def test_the_radian_controller_converts_counts_inside_the_step(pendulum):
    """One count of the encoder is 2 pi / 4096 rad to the law: the step's y is in counts."""
    from adaptive_of.codegen.step import Controller, build_step

    step = build_step(pendulum.design)
    assert step.counts_per_unit == pytest.approx(4096 / (2 * np.pi)) and step.u_per_dac == pytest.approx(200 / 2047)
    a = Controller.start(step)
    assert a.position == [195]  # floor(0.3 rad * 4096 / 2 pi): the spec's initial angle in counts
    a.step(7)  # the first reading only starts the counter; the position stays 195 counts
    a.step(8)  # one count later
    x1 = 196 * 2 * np.pi / 4096
    z1 = step.dt * 10.0 * (195 * 2 * np.pi / 4096)  # Euler of z' = -lambda z + eta x1 from z = 0
    assert step.state_names[0] == "z"
    assert a.xc[0] == pytest.approx(z1 + step.dt * (-40.0 * z1 + 10.0 * x1), rel=1e-12)


def test_coupled3_with_a_target_runs_the_vector_c_loop_equal_to_its_twin():
    spec = aof.parse_spec(spec_text("coupled3") + COUPLED3_TARGET, "coupled3_target.toml")
    d = aof.derive(spec)
    c = aof.simulate(d, "c", 3.0)
    py = aof.simulate(d, "discrete", 3.0)
    _agree(c, py)
    assert all(f"counts_{i}" in c.columns and f"u_{i}" in c.columns for i in (1, 2, 3))
    assert np.all(c["counts_2"] == np.floor(c["x1_2"] * 100000.0))


def test_make_builds_the_loop_of_a_scalar_design(tmp_path):
    """`make -C codegen DESIGN=... GEN=...` works for a user's scalar design, not only the rotor."""
    repo = Path(__file__).resolve().parents[2]
    gen = tmp_path / "gen"
    aof.generate_c("pendulum").write(gen)
    res = subprocess.run(["make", "-s", "-C", str(repo / "codegen"), "DESIGN=pendulum", f"GEN={gen}",
                          f"BUILD={tmp_path / 'build'}"], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    run = subprocess.run([str(tmp_path / "build" / "pendulum_loop"), "--t-end", "1", "--stats"], capture_output=True,
                         text=True)  # fmt: skip
    assert run.returncode == 0 and run.stdout.count("\n") == 1002 and "diverged 0" in run.stderr


def test_the_plant_parameters_live_only_in_the_harness_files():
    code = aof.generate_c("pendulum", real="double")
    controller = {k: v for k, v in code.files.items() if "/sim/" not in k}
    assert len(controller) == 4
    for text in controller.values():
        assert "19.6" not in text and "-0.2," not in text  # the true theta_1, theta_2
    assert "19.6" in code.files["pendulum_double/sim/pendulum_target.h"]


def test_simulate_refuses_a_design_that_fails_a_check_unless_unproven(cli, make_spec, tmp_path):
    bad = make_spec("pendulum", laws={"u": "-(theta_hat_1 + beta_1)*f - kp*x1 - kz*zdot"})
    rc, _, err = cli("simulate", bad, "--out", str(tmp_path / "a"))
    assert rc == 1 and "fails" in err and "lyapunov" in err and not (tmp_path / "a").exists()
    rc, out, err = cli("simulate", bad, "--out", str(tmp_path / "b"), "--t-end", "2", "--unproven")
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["unproven"] is True and "UNPROVEN" in out


def test_a_diverging_run_writes_its_outputs_then_exits_1(cli, make_spec, tmp_path):
    # positive feedback instead of the proven law: unproven, and the loop blows up
    bad = make_spec("scalar_stabilization", laws={"u": "kp*x1 + kz*zdot + 10*x1"})
    rc, out, err = cli("simulate", bad, "--out", str(tmp_path / "d"), "--t-end", "20", "--unproven")
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert rc == 1 and "diverged" in err and len(err.strip().splitlines()) == 1, err
    assert summary["diverged"] and 0 < summary["diverged_at"] < 20 and summary["unproven"]
    cols = (tmp_path / "d" / "trajectory.csv").read_text().strip().splitlines()
    assert 1 < len(cols) < 2001  # written up to where it diverged


def test_long_runs_are_decimated_and_the_full_rate_figures_kept():
    assert loop.decimation(20.0, 1000.0) == 1
    assert loop.decimation(3600.0, 1000.0) == 145  # 3,600,001 samples to about 25,000 rows
    t = aof.simulate("cmg_rotor", "c", 100.0)
    assert t.every == 5 and len(t["t"]) == 100_000 // 5 + 1
    s = t.summary().as_dict()
    assert s["decimation"]["every"] == 5 and s["saturated_samples"] == 0 and 15000 < s["peak_abs_u"] < 17000


def test_an_hour_of_the_c_loop_stays_under_300_MB(tmp_path):
    """The simulating process's peak resident memory (VmHWM: reset at exec, unlike ru_maxrss, which
    would count the forked copy of this test process), and its children's (the C loop)."""
    code = (
        "import resource, adaptive_of.cli as c; rc = c.main(['simulate', 'cmg_rotor', '--mode', 'c', '--t-end', "
        f"'3600', '--out', {str(tmp_path / 'o')!r}]); "
        "hwm = [line for line in open('/proc/self/status') if line.startswith('VmHWM')][0].split()[1]; "
        "print(hwm, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); raise SystemExit(rc)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-500:]
    self_kb, children_kb = (int(v) for v in res.stdout.strip().splitlines()[-1].split())
    assert self_kb / 1024 < 300 and children_kb / 1024 < 300, (self_kb, children_kb)
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["decimation"]["every"] == 145


def test_the_main_job_runs_a_stabilization_design_in_every_mode(cli, tmp_path):
    """run on the pendulum: all three modes and the modes figure (a stabilization has no r2)."""
    rc, out, err = cli("run", "pendulum", "--out", str(tmp_path / "o"))
    assert rc == 0, err
    sim = tmp_path / "o" / "simulation"
    assert all((sim / m / "summary.json").is_file() for m in ("continuous", "discrete", "c"))
    assert (sim / "modes.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "o" / "generated").is_dir()


def test_a_continuous_run_whose_integrator_fails_at_the_first_step_is_exit_1_not_an_internal_error(cli, tmp_path):
    # exp(700) is finite, its growth is not: CVODES fails on its first call
    path = tmp_path / "escape.toml"
    path.write_text(
        'name = "escape"\n[plant]\nclass = "equations"\nx2_dot = "p*exp(x1) + u"\n'
        "[unknowns]\np = { true = 2.0, lower = 0.5, upper = 4.0 }\n"
        "[design]\nalpha = 2.0\neta = 10.0\nlambda = 40.0\ngamma = [0.02, 0.5]\n"
        "[initial]\nx1 = 700.0\nx2 = 0.0\nz = 0.0\ntheta_hat = [1.0, 0.0]\n"
    )
    rc, _, err = cli("simulate", str(path), "--mode", "continuous", "--t-end", "1", "--out", str(tmp_path / "o"))
    assert rc == 1 and "internal error" not in err and "diverged at t = 0" in err, err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["samples"] == 1 and [c["status"] for c in summary["claims"]] == ["fails"]
