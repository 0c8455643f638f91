"""Claims that fit the task: not applicable without excitation, not yet met while converging, else held or failed."""

import json

import numpy as np

import adaptive_of as aof
from adaptive_of.plants import claims as helpers

from ..conftest import spec_text


def _with_reference(r1: str) -> str:
    return spec_text("pendulum") + f'\n[reference]\nkind = "expression"\nr1 = "{r1}"\n'


def test_a_set_point_of_the_pendulum_runs_to_exit_0_and_its_estimates_claim_is_not_applicable(cli, tmp_path):
    path = tmp_path / "pendulum_pi4.toml"
    path.write_text(_with_reference("pi/4"))
    rc, out, err = cli("run", str(path), "--out", str(tmp_path / "o"), "--t-end", "60")
    assert rc == 0, err
    for mode in ("continuous", "discrete", "c"):
        s = json.loads((tmp_path / "o" / "simulation" / mode / "summary.json").read_text())
        pe = next(c for c in s["claims"] if "persistent excitation" in c["claim"])
        assert pe["status"] == "not applicable" and "excitation sqrt(lambda_min)" in pe["value"], pe
        assert s["excitation"]["measure"] < s["excitation"]["threshold"]
        assert all(r["held"] for r in s["requirements"])
    assert "not applicable: report" in out and "excitation sqrt(lambda_min)" in out  # printed


def test_an_exciting_reference_makes_the_claim_applicable_and_it_holds():
    t = aof.simulate("scalar_tracking", "continuous", 60.0)  # r1 = sin t: x1 and x2 in quadrature
    s = t.summary().as_dict()
    pe = next(c for c in s["claims"] if "persistent excitation" in c["claim"])
    assert s["excitation"]["measure"] > s["excitation"]["threshold"] and pe["status"] == "holds", pe
    # the estimates did converge: by the run's own columns, within 1 % of the truth
    for k, true in t.truth.items():
        assert abs(t[k][-1] - true) <= 0.01 * abs(true), k


def test_a_slow_convergence_is_not_yet_met_and_only_its_requirement_fails(cli, tmp_path):
    path = tmp_path / "pendulum_sine.toml"
    path.write_text(_with_reference("0.2*sin(2*t)"))
    rc, out, err = cli("simulate", str(path), "--out", str(tmp_path / "o"), "--t-end", "30")
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    track = next(c for c in s["claims"] if "tracking error" in c["claim"])
    assert track["status"] == "not yet met", track
    assert rc == 1 and "position_band_counts 2 counts, measured" in err and "claim(s) fail" not in err


def test_the_trend_rule_by_hand():
    t = np.linspace(0.0, 40.0, 4001)
    decaying = np.abs(np.sin(3 * t)) * np.exp(-0.01 * t)  # 7 % per quarter: on its way
    flat = np.abs(np.sin(3 * t))
    growing = np.abs(np.sin(3 * t)) * np.exp(0.01 * t)
    assert helpers.shrinking(t, decaying)
    assert not helpers.shrinking(t, flat) and not helpers.shrinking(t, growing)
    assert not helpers.shrinking(t, np.where(t > 39, np.nan, decaying))  # a non-finite error is no trend


def test_a_tracking_plant_that_converges_to_a_fraction_of_a_count_exits_0(cli, tmp_path):
    # the rotor tracking a constant velocity as a position ramp, 3000 counts/s
    text = spec_text("cmg_rotor", {'kind = "velocity_step"': 'kind = "expression"\nr1 = "3000*t"'})
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith(("omega ", "omega_n ", "zeta ", "omega =")))
    path = tmp_path / "ramp.toml"
    path.write_text(text + "\n")
    rc, out, err = cli("simulate", str(path), "--out", str(tmp_path / "o"), "--mode", "all", "--t-end", "20")
    assert rc == 0, err
    cont = json.loads((tmp_path / "o" / "continuous" / "summary.json").read_text())
    band = next(r for r in cont["requirements"] if r["requirement"] == "position_band_counts")
    # independently of the summary: the continuous run's own error over the last second, in counts
    cols = np.loadtxt(tmp_path / "o" / "continuous" / "trajectory.csv", delimiter=",", skiprows=1)
    names = (tmp_path / "o" / "continuous" / "trajectory.csv").read_text().splitlines()[0].split(",")
    t, x1, r1 = (cols[:, names.index(k)] for k in ("t", "x1", "r1"))
    late = t >= t[-1] - 1.0
    assert float(np.max(np.abs(x1 - r1)[late])) < 0.1 and band["measured"] < 0.1  # a small fraction of a count
