"""compare: the metrics of a run against closed forms, and the table of every controller."""

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.studies.comparison import TRANSIENT_S, metrics


def test_metrics_against_closed_forms():
    t = np.arange(0.0, 100.0, 0.001)
    cols = {"t": t, "x2": 3.0 * np.sin(t), "r2": np.zeros_like(t), "u": np.where(np.arange(len(t)) % 2, 1.0, -1.0),
            "u_unsat": np.full_like(t, 5.0), "est_1": 2.0 + 0.01 * t}  # fmt: skip
    m = metrics(cols, [2.0], 4.0)
    late = t >= TRANSIENT_S
    assert m["rms_velocity_error"] == pytest.approx(np.sqrt(np.mean((3 * np.sin(t[late])) ** 2)))
    assert m["rms_velocity_error"] == pytest.approx(3 / np.sqrt(2), rel=1e-2)  # rms of a sine
    assert m["chatter_rms_du"] == pytest.approx(2.0)  # u alternates between -1 and +1
    assert m["saturated_samples"] == len(t)  # |u_unsat| = 5 > 4 at every sample of the run
    assert m["estimate_drift"] == pytest.approx(0.01 * (t[-1] - t[np.argmax(late)]) / 2.0)


def test_a_class_without_baselines_is_refused():
    with pytest.raises(aof.SpecError, match="no baseline"):
        aof.compare("pendulum", 60.0)
