"""simulate and compare: outputs, accuracy against an independent integrator, the report's claims, baselines."""

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import adaptive_of as aof
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design
from adaptive_of.sim.runs import continuous

from ..conftest import BUILTINS


def read_csv(path):
    lines = path.read_text().strip().splitlines()
    names = lines[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return {n: data[:, i] for i, n in enumerate(names)}


@pytest.mark.parametrize("name", BUILTINS)
def test_simulate_writes_csv_summary_and_plots(cli, tmp_path, name):
    out = tmp_path / name
    t_end = "60" if name == "scalar_tracking" else "20"  # its claims need the excitation of 60 s
    rc, stdout, err = cli("simulate", name, "--out", str(out), "--t-end", t_end)
    assert rc == 0, err
    cols = read_csv(out / "trajectory.csv")
    assert list(cols)[0] == "t" and cols["t"][-1] == pytest.approx(float(t_end))
    for required in ("x1", "x2", "u", "est_1", "V"):
        assert any(k == required or k.startswith(required + "_") for k in cols), required
    if name in ("scalar_tracking", "cmg_rotor"):
        assert "r1" in cols and "r2" in cols
    summary = json.loads((out / "summary.json").read_text())
    for key in ("peak_abs_u", "saturated_samples", "settling_time_s", "final_errors", "final_estimates", "V_monotone"):
        assert key in summary
    assert summary["peak_abs_u"] == pytest.approx(max(np.max(np.abs(v)) for k, v in cols.items() if k[0] == "u"))
    for png in ("states", "errors", "control", "estimates", "lyapunov", "report_figure"):
        assert (out / f"{png}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["claims"]


@pytest.mark.parametrize(
    "name, t_end", [("scalar_stabilization", 20), ("scalar_tracking", 60), ("coupled3", 20), ("cmg_rotor", 20)]
)
def test_the_report_claims_hold(cli, tmp_path, name, t_end):
    rc, out, _ = cli("simulate", name, "--out", str(tmp_path), "--t-end", str(t_end))
    claims = json.loads((tmp_path / "summary.json").read_text())["claims"]
    assert rc == 0 and len(claims) >= 2 and all(c["holds"] for c in claims), claims


def test_continuous_mode_agrees_with_an_independent_integrator():
    """CVODES on the CasADi field against SciPy's DOP853 on the report's equations typed by hand."""
    design = build_design(load_spec("scalar_stabilization"))
    traj = continuous(design, 5.0, 0.01)
    th1, th2, alpha, eta, lam, g1, g2 = 2.0, 2.0, 1.0, 5.0, 20.0, 1.0, 1.0
    kp, kz = alpha * (eta - alpha), lam - (eta - alpha)

    def rhs(_t, x):  # report eqs 2.1, 2.16, 2.54-2.59 with f(x1) = x1
        x1, x2, z, t1, t2 = x
        zd = -lam * z + eta * x1
        b1 = g1 * x1**2 / 2
        b2 = g2 * x1 * (-(alpha + eta) / 2 * x1 + zd)
        u = -(t1 + b1) * x1 - (t2 + b2) * (-alpha * x1 + zd) - kp * x1 - kz * zd
        t2_dot = g2 * (lam * x1 * zd - (alpha * x1 - zd) ** 2)
        return [x2, th1 * x1 + th2 * x2 + u, zd, g1 * (alpha * x1 - zd) * x1, t2_dot]

    ref = solve_ivp(rhs, (0, 5), [-1.0, 1.0, -0.25, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=traj.columns["t"])  # fmt: skip
    for i, name in enumerate(("x1", "x2", "z", "theta_hat_1", "theta_hat_2")):
        assert np.max(np.abs(traj.columns[name] - ref.y[i])) < 1e-7, name


def test_scalar_tracking_estimates_converge_within_1_percent_in_60_s(cli, tmp_path):
    rc, _, err = cli("simulate", "scalar_tracking", "--out", str(tmp_path), "--t-end", "60")
    assert rc == 0, err
    cols = read_csv(tmp_path / "trajectory.csv")
    assert cols["t"][-1] == pytest.approx(60.0)
    for k in ("est_1", "est_2"):  # true (2, 2), report §2.4
        assert abs(cols[k][-1] - 2.0) / 2.0 < 0.01


def _v_by_sympy(design, traj):
    """V along a run, evaluated by SymPy from the design's V (a second path beside the run's CasADi column)."""
    import sympy as sp

    from adaptive_of.core.sympy_bridge import to_sympy

    (V,) = to_sympy([design.numeric(design.lyapunov.V)])
    syms = sorted(V.free_symbols, key=lambda s: s.name)
    lncosh = {"lncosh": lambda x: np.logaddexp(x, -x) - np.log(2.0)}  # ln cosh, overflow-free, by numpy
    f = sp.lambdify(syms, V, [lncosh, "numpy"])
    cols = [traj[s.name.replace("[", "_").replace("]", "")] for s in syms]
    return np.broadcast_to(f(*cols), traj["t"].shape)


def test_continuous_v_is_nonincreasing_where_the_proof_says_so():
    for name in ("scalar_stabilization", "scalar_tracking", "cmg_rotor"):
        d = aof.derive(name)
        traj = aof.simulate(d, "continuous", 20.0)
        V = _v_by_sympy(d.design, traj)
        assert np.max(np.abs(V - traj["V"])) <= 1e-9 * np.max(np.abs(V)), name  # the run's V column is V
        assert np.all(np.diff(V) <= 1e-9 * np.max(np.abs(V))), name
        assert V[-1] < V[0], name
    # Ch. 3: V' = -xi'(A kron I)xi + eps-terms; with the report's initial eps != 0, V may rise at first
    d = aof.derive("coupled3")
    V = _v_by_sympy(d.design, aof.simulate(d, "continuous", 20.0))
    assert V[-1] < 0.5 * V[0]


def test_cmg_modes_agree(cli, tmp_path):
    """Continuous vs discrete within 1 % (one encoder count moves u by ~100 counts, 0.6 % of the peak),
    discrete vs C to 1e-9 (the same arithmetic)."""
    rc, _, err = cli("simulate", "cmg_rotor", "--out", str(tmp_path), "--mode", "all", "--t-end", "20")
    assert rc == 0, err
    s = {m: json.loads((tmp_path / m / "summary.json").read_text()) for m in ("continuous", "discrete", "c")}
    cont, disc = s["continuous"], s["discrete"]
    assert abs(disc["peak_abs_u"] - cont["peak_abs_u"]) / cont["peak_abs_u"] < 0.01
    for k, v in cont["final_estimates"].items():
        assert abs(disc["final_estimates"][k]["estimate"] - v["estimate"]) / abs(v["estimate"]) < 0.01, k
    a, b = read_csv(tmp_path / "discrete" / "trajectory.csv"), read_csv(tmp_path / "c" / "trajectory.csv")
    assert set(a) == set(b)
    for k in a:
        assert np.all(np.abs(a[k] - b[k]) <= 1e-9 * np.maximum(np.abs(a[k]), 1.0)), k
    assert (tmp_path / "modes.png").is_file() and json.loads((tmp_path / "agreement.json").read_text())["modes"]


def test_compare_chatter_and_table(cli, tmp_path):
    rc, out, err = cli("compare", "cmg_rotor", "--out", str(tmp_path), "--t-end", "30")
    assert rc == 0, err
    rows = json.loads((tmp_path / "comparison.json").read_text())["controllers"]
    assert len(rows) == 5
    free = rows["velocity_free (this design)"]
    assert free["saturated_samples"] == 0
    assert rows["CE, backward difference"]["chatter_rms_du"] >= 10 * free["chatter_rms_du"]
    assert (tmp_path / "comparison.png").is_file() and "| velocity_free" in (tmp_path / "comparison.md").read_text()


def test_long_runs_show_progress(cli, tmp_path):
    rc, _, err = cli("simulate", "cmg_rotor", "--out", str(tmp_path), "--mode", "discrete", "--t-end", "40")
    # no terminal here: one line when the stage ends, not a bar repeated per percent
    lines = [line for line in err.splitlines() if "discrete" in line]
    assert rc == 0 and len(lines) == 1 and "40 s done in" in lines[0], err


@pytest.mark.parametrize("args", [["--t-end", "-1"], ["--t-end", "nan"], ["--mode", "discrete"]])
def test_bad_simulate_input_is_exit_2_and_writes_nothing(cli, tmp_path, args):
    out = tmp_path / "out"
    name = "scalar_stabilization"  # no [target]: discrete mode is refused
    rc, _, err = cli("simulate", name, "--out", str(out), *args)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_main_job_run_writes_everything(cli, tmp_path):
    out = tmp_path / "out"
    rc, stdout, err = cli("run", "cmg_rotor", "--out", str(out), "--t-end", "5")
    assert rc == 0, err
    assert "5/5 checks passed" in stdout
    assert (out / "derivation.md").is_file()
    for real in ("double", "float"):
        assert (out / "generated" / f"cmg_rotor_{real}" / "cmg_rotor_law.c").is_file()
    for mode in ("continuous", "discrete", "c"):
        assert (out / "simulation" / mode / "report_figure.png").is_file()
    assert (out / "simulation" / "modes.png").is_file()
