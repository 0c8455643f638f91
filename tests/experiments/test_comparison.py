"""compare: the metrics of a run against closed forms, and the table of every controller."""

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.experiments.comparison import TRANSIENT_S, metrics


def test_metrics_against_closed_forms():
    t = np.arange(0.0, 100.0, 0.001)
    cols = {"t": t, "x2": 3.0 * np.sin(t), "r2": np.zeros_like(t), "u": np.where(np.arange(len(t)) % 2, 1.0, -1.0),
            "u_unsat": np.full_like(t, 5.0), "est_1": 2.0 + 0.01 * t}  # fmt: skip
    m = metrics(cols, [2.0], 4.0)
    late = t >= TRANSIENT_S
    assert m.rms_velocity_error == pytest.approx(np.sqrt(np.mean((3 * np.sin(t[late])) ** 2)))
    assert m.rms_velocity_error == pytest.approx(3 / np.sqrt(2), rel=1e-2)  # rms of a sine
    assert m.chatter_rms_du == pytest.approx(2.0)  # u alternates between -1 and +1
    assert m.saturated_samples == len(t)  # |u_unsat| = 5 > 4 at every sample of the run
    assert m.estimate_drift == pytest.approx(0.01 * (t[-1] - t[np.argmax(late)]) / 2.0)


def test_a_class_without_baselines_is_refused():
    with pytest.raises(aof.SpecError, match="no baseline"):
        aof.compare("pendulum", 60.0)


def test_a_design_whose_command_holds_one_code_gets_a_headline_not_a_division_by_zero(monkeypatch):
    """The design's DAC code constant after the transient (chatter 0): compare said ZeroDivisionError."""
    from adaptive_of.experiments import comparison

    t = np.arange(0.0, 22.0, 0.001)

    def cols(u):
        return {"t": t, "x2": np.zeros_like(t), "r2": np.zeros_like(t), "u": u, "u_unsat": u}

    runs = {"velocity_free (this design)": cols(np.full_like(t, 7.0)),
            "a baseline": cols(np.where(np.arange(len(t)) % 2, 1.0, -1.0))}  # fmt: skip
    monkeypatch.setattr(comparison, "controller_runs", lambda d, t_end: runs)
    monkeypatch.setattr(comparison, "figure", lambda runs, spec: None)
    monkeypatch.setattr(comparison, "png_bytes", lambda fig: b"")
    result = aof.compare("cmg_rotor", t_end=22.0)
    assert result.controllers["velocity_free (this design)"].chatter_rms_du == 0.0
    assert [r["controller"] for r in result.rows()] == list(result.controllers)
    assert result.headline.startswith("chatter of a baseline: 2 counts rms; this design: 0")
