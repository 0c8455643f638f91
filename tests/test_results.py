"""results: one writer of a run's files, and the modes' agreement relative to the continuous run."""

import json

import adaptive_of as aof
from adaptive_of.results import run_files


def test_files_of_several_modes_and_their_agreement():
    d = aof.derive("pendulum")
    runs = [aof.simulate(d, m, 2.0) for m in ("continuous", "discrete")]
    files, summaries = run_files(runs, "sim/")
    assert {"sim/continuous/summary.json", "sim/discrete/trajectory.csv", "sim/modes.png", "sim/agreement.json"} <= set(
        files
    )
    agree = json.loads(files["sim/agreement.json"])["modes"]["discrete"]
    base, disc = summaries
    want = abs(disc["peak_abs_u"] - base["peak_abs_u"]) / base["peak_abs_u"]  # independent of results.agreement
    assert agree["peak_abs_u_rel_diff"] == want


def test_one_run_writes_at_the_top():
    files, _ = run_files([aof.simulate("scalar_stabilization", "continuous", 1.0)])
    assert "trajectory.csv" in files and "summary.json" in files and "modes.png" not in files
