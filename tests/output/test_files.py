"""results: one writer of a run's files, and the modes' agreement relative to the continuous run."""

import json

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.output.files import run_files


def test_files_of_several_modes_and_their_agreement():
    d = aof.derive("pendulum")
    runs = [aof.simulate(d, m, 2.0) for m in ("continuous", "discrete")]
    files, summaries = run_files(runs, "sim/")
    assert {"sim/continuous/summary.json", "sim/discrete/trajectory.csv", "sim/modes.png", "sim/agreement.json"} <= set(
        files
    )
    agree = json.loads(files["sim/agreement.json"])["modes"]["discrete"]
    # from the runs themselves, not from their summaries: the continuous peak of |u| from its rows, the
    # quantised loop's peak from its full-rate count, the final estimates from the last rows
    cont, disc = runs
    peak_c = float(np.max(np.abs(cont["u"])))
    peak_d = float(disc.stats.peak_abs_u)
    assert agree["peak_abs_u_rel_diff"] == pytest.approx(abs(peak_d - peak_c) / peak_c, rel=1e-12)
    for k, rel in agree["final_estimate_rel_diff"].items():
        assert rel == pytest.approx(abs(disc[k][-1] - cont[k][-1]) / abs(cont[k][-1]), rel=1e-12), k
    assert set(agree["final_estimate_rel_diff"]) == {"est_1", "est_2"}


def test_one_run_writes_at_the_top():
    files, _ = run_files([aof.simulate("scalar_stabilization", "continuous", 1.0)])
    assert "trajectory.csv" in files and "summary.json" in files and "modes.png" not in files
