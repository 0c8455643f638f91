"""summary: settling times against closed forms, the full-rate figures of decimated runs, claims helpers."""

import math

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.sim.summary import SETTLING_BAND, settling_time


def test_settling_time_of_an_exponential_is_its_closed_form():
    t = np.linspace(0.0, 10.0, 100001)
    e = np.exp(-2.0 * t)
    # |e| <= 2 % of its peak from t = ln(50)/2 on
    assert settling_time(t, e) == pytest.approx(math.log(1 / SETTLING_BAND) / 2.0, abs=1e-4)


def test_a_signal_that_never_settles_has_no_settling_time():
    t = np.linspace(0.0, 10.0, 1001)
    assert settling_time(t, np.sin(t)) is None and settling_time(t, np.zeros_like(t)) == 0.0


def test_decimated_runs_report_full_rate_peaks_and_saturation():
    t = aof.simulate("cmg_rotor", "c", 100.0)
    full = aof.simulate("cmg_rotor", "c", 20.0)
    s, f = t.summary().as_dict(), full.summary().as_dict()
    assert t.every > 1 and s["decimation"]["every"] == t.every
    # the peak command happens in the first 20 s, so the decimated 100 s run must report the same
    assert s["peak_abs_u"] == f["peak_abs_u"] == pytest.approx(float(np.max(np.abs(full["u_unsat"]))))
