"""Gain tuning: a slowly adapting design that misses its band is tuned to one that meets it, proved and run."""

import json
import tomllib

import pytest

import adaptive_of as aof
from adaptive_of.experiments.tuning import TuneSpec, tuned_toml

from ..conftest import spec_text

SLOW = {
    "alpha = 2.0": "alpha = 0.5",
    "eta = 10.0": "eta = 1.5",
    "lambda = 40.0": "lambda = 4.0",
    "gamma = [2.0, 0.5]": "gamma = [0.05, 0.05]",
    'name = "pendulum"': 'name = "slow_pendulum"',
}
REQUIREMENTS = "\n[requirements]\nposition_band_counts = 2\nsettling_time = 4.0\n"


@pytest.fixture(scope="module")
def slow(tmp_path_factory):
    path = tmp_path_factory.mktemp("tune") / "slow.toml"
    path.write_text(spec_text("pendulum", SLOW) + REQUIREMENTS)
    return path


def test_the_slow_design_misses_its_band(slow):
    t = aof.simulate(str(slow), "c", 6.0)
    held = {r["requirement"]: r["held"] for r in t.summary().as_dict()["requirements"]}
    assert held == {"position_band_counts": False, "settling_time": False}


def test_tune_meets_the_band_and_the_tuned_spec_derives_and_runs(slow, tmp_path, cli):
    rc, out, err = cli("tune", str(slow), "--out", str(tmp_path / "t"), "--t-end", "6", "--budget-s", "90",
                       "--workers", "2")  # fmt: skip
    assert rc == 0, err
    summary = json.loads((tmp_path / "t" / "tuning.json").read_text())
    assert summary["met_on_nominal"] and summary["evaluations"] >= 2
    assert not all(r["held"] for r in summary["requirements_before"])
    assert all(r["held"] for r in summary["requirements_after"])
    tuned = tmp_path / "t" / "tuned.toml"
    text = tuned.read_text()
    assert "# tuned by adaptive-of tune; was" in text
    # the numbers of tuning.json are the tuned spec's, to the last bit
    design = tomllib.loads(text)["design"]
    for key, value in summary["numbers_after"].items():
        assert design[key] == value, key
    d = aof.derive(str(tuned))
    assert d.passed and len(d.checks) == 5
    # the run of the tuned spec, from the command line: the C loop meets the requirements (exit 0)
    rc, out, err = cli("run", str(tuned), "--out", str(tmp_path / "r"), "--t-end", "6")
    assert rc == 0, err
    assert (tmp_path / "t" / "convergence.png").stat().st_size > 0


def test_the_rewrite_keeps_the_rest_and_reads_back():
    text = 'name = "x"\n[design]\nalpha = 1.0   # a comment\ngamma = [1.0, 2.0]\neta = 3.0\n[initial]\nx1 = 0.0\n'
    out = tuned_toml(text, {"alpha": 0.1 + 0.2, "gamma": [1.0, 2.5], "eta": 3.0}, {"alpha": 1.0, "gamma": [1.0, 2.0],
                     "eta": 3.0})  # fmt: skip
    data = tomllib.loads(out)
    assert data["design"] == {"alpha": 0.1 + 0.2, "gamma": [1.0, 2.5], "eta": 3.0} and data["initial"] == {"x1": 0.0}
    assert "was 1.0" in out and "eta = 3.0\n" in out


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--budget-s", "0"], "--budget-s"),
        (["--runs", "-1"], "--runs"),
        (["--vary", "m=10%"], "--vary"),
        (["--runs", "2", "--vary", "nope=10%"], "--vary nope"),
    ],
)
def test_bad_tune_input_exits_2_and_writes_nothing(cli, tmp_path, args, fragment):
    rc, out, err = cli("tune", "pendulum", "--out", str(tmp_path / "t"), *args)
    assert rc == 2 and fragment in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_the_library_refuses_a_spec_without_target():
    with pytest.raises(aof.SpecError, match="target"):
        aof.tune(TuneSpec("scalar_stabilization", budget_s=5.0))
