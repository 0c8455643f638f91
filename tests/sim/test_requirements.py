"""Requirements in the spec's units: measured on the run as the encoder and the DAC see it, held or failed."""

import json

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.sim import requirements

from ..conftest import spec_text

REQ = "\n[requirements]\n"


class _Run:
    """A quantised run as the requirements read it: encoder counts, true velocity, command."""

    def __init__(self, counts, x2=None, rate=100.0):
        n = len(counts)
        self.columns = {"t": np.arange(n) / rate, "counts": np.asarray(counts, float), "x1": np.asarray(counts, float),
                        "x2": np.zeros(n) if x2 is None else np.asarray(x2, float)}  # fmt: skip
        self.counts_per_unit = 1.0
        self.units = ("counts", "counts/s", "counts")
        self.u_max = 100.0

    def series(self, name):
        return [self.columns[name]]


def test_bands_and_settling_time_by_hand():
    counts = np.concatenate([np.linspace(40.0, 3.0, 150), np.full(100, 3.0), np.full(51, 1.0)])  # 3.01 s at 100 Hz
    run = _Run(counts)
    summary = (7.0, 0)  # peak |u|, saturated samples
    out = {
        r.requirement: r.as_dict() for r in requirements.evaluate(run, *summary, {"position_band_counts": 2.0}, True)
    }
    # over the last second (t >= 2.0 s): counts 3 until 2.5 s, then 1: the worst is 3
    assert out["position_band_counts"]["measured"] == 3.0 and not out["position_band_counts"]["held"]
    assert out["no_saturation"]["held"]
    wanted = {"position_band_counts": 3.0, "settling_time": 1.6, "peak_command": 5.0}
    out = {r.requirement: r.as_dict() for r in requirements.evaluate(run, *summary, wanted, False)}
    first_in = float(run.columns["t"][np.argmax(counts <= 3.0)])  # enters the 3-count band for good here
    assert out["settling_time"]["measured"] == pytest.approx(first_in) and out["settling_time"]["held"]
    assert out["position_band_counts"]["held"]  # from 1.6 s on, at most 3 counts
    assert not out["peak_command"]["held"] and out["peak_command"]["measured"] == 7.0
    assert "no_saturation" not in out  # a table's peak_command says how much command is allowed


def test_overshoot_of_a_regulation_by_hand():
    x = np.concatenate([np.linspace(100.0, -8.0, 50), np.linspace(-8.0, 0.0, 50)])
    run = _Run(x)
    out = [r.as_dict() for r in requirements.evaluate(run, 0.0, 0, {"overshoot": 5.0}, False)]
    assert out[0]["measured"] == pytest.approx(8.0) and not out[0]["held"]  # 8 past 0 of a 100-count step


@pytest.mark.parametrize(
    ("table", "key", "fragment"),
    [
        ("position_bnad = 2", "requirements.position_bnad", "unknown key"),
        ("velocity_band = -1.0", "requirements.velocity_band", "must be positive"),
        ("position_band_counts = 0", "requirements.position_band_counts", "must be positive"),
        ("peak_command = 500.0", "requirements.peak_command", "above the actuator's limit"),
        ('settling_time = "soon"', "requirements.settling_time", "expected a number"),
    ],
)
def test_bad_requirements_exit_2_naming_the_key(cli, tmp_path, table, key, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(spec_text("pendulum") + REQ + table + "\n")
    rc, out, err = cli("simulate", str(path), "--out", str(tmp_path / "o"), "--mode", "c", "--t-end", "1")
    assert rc == 2 and key in err and fragment in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_counts_need_an_encoder():
    text = spec_text("scalar_stabilization") + REQ + "position_band_counts = 2\n"
    with pytest.raises(aof.SpecError, match="requirements.position_band_counts"):
        aof.parse_spec(text, "no_target.toml")


def test_a_failed_requirement_exits_1_naming_it_its_limit_and_the_measure(cli, tmp_path):
    path = tmp_path / "strict.toml"
    path.write_text(spec_text("pendulum") + REQ + "position_band = 0.0005\npeak_command = 150.0\n")
    rc, out, err = cli("simulate", str(path), "--out", str(tmp_path / "o"), "--mode", "c", "--t-end", "5")
    assert rc == 1
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    band = next(r for r in s["requirements"] if r["requirement"] == "position_band")
    # the encoder's count is 2 pi / 4096 rad: the band of 0.5 mrad is less than one count
    assert band["unit"] == "rad" and band["measured"] >= 2 * np.pi / 4096 and not band["held"]
    assert "position_band 0.0005 rad, measured" in err and "rad" in err
    assert next(r for r in s["requirements"] if r["requirement"] == "peak_command")["held"]


def test_a_design_that_meets_its_task_exits_0_and_prints_its_requirements(cli, tmp_path):
    rc, out, err = cli("simulate", "pendulum", "--out", str(tmp_path / "o"), "--mode", "all", "--t-end", "20")
    assert rc == 0, err
    assert "requirement position_band_counts <= 2 counts" in out and "FAIL" not in out


def test_a_command_that_runs_away_behind_the_dac_is_a_divergence(cli, tmp_path):
    path = tmp_path / "slow_rate.toml"
    path.write_text(spec_text("cmg_rotor", {"rate_hz = 1000.0": "rate_hz = 3.0"}))
    rc, out, err = cli("simulate", str(path), "--out", str(tmp_path / "o"), "--mode", "c", "--t-end", "30")
    assert rc == 1 and "diverged" in err, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["diverged"]


def test_a_settling_time_beyond_the_run_leaves_the_bands_unmeasured_not_an_error():
    counts = np.concatenate([np.linspace(40.0, 1.0, 150), np.full(151, 1.0)])  # 3.01 s at 100 Hz
    run = _Run(counts)
    summary = (7.0, 0)  # peak |u|, saturated samples
    wanted = {"position_band_counts": 2.0, "velocity_band": 1.0, "settling_time": 40.0}
    out = {r.requirement: r.as_dict() for r in requirements.evaluate(run, *summary, wanted, False)}
    for key in ("position_band_counts", "velocity_band"):
        assert out[key]["measured"] is None and "not measured" in out[key]["text"] and "40 s" in out[key]["text"]
    # settling_time itself is measured: in the 2-count band for good from where the ramp reaches 2
    assert out["settling_time"]["held"] and out["settling_time"]["measured"] == pytest.approx(
        float(run.columns["t"][np.argmax(counts <= 2.0)])
    )
