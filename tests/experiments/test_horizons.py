"""Campaigns and tuning on the design's own run length, scored without not-applicable verdicts (issue 29)."""

import json

import numpy as np
import pytest

from adaptive_of.experiments.montecarlo import CampaignSpec, run_campaign
from adaptive_of.plants.rigid_body.procedure import attitude_error
from adaptive_of.sim.horizon import RunLength, nice_ceil, settled_at

from ..conftest import spec_text
from . import test_montecarlo

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:Port .* is already in use")]


client = test_montecarlo.client  # the module's one local worker, as the campaign tests use
VARY = (("J_11", 30.0), ("J_22", 30.0), ("J_33", 30.0))


def test_montecarlo_of_the_rate_free_attitude_with_defaults_passes(client):
    """The slew settles at about 117 s: the default horizon is the design's own run length, and it says so."""
    c = run_campaign(CampaignSpec("attitude_ratefree", 20, VARY), client=client, progress=False)
    s = c.summary
    assert s.pass_fraction >= 0.95, s
    assert s.t_end >= 150 and "run length" in s.t_end_from and "settles by" in s.t_end_from
    # independently of the verdict: a run's own attitude error over its last tenth, in star-tracker counts
    traj = c.trajectory(0)
    t = traj["t"]
    err = np.abs(attitude_error(traj.spec, np.vstack(traj.series("x1")))[1:]) * 1e5
    assert float(np.max(err[:, t >= 0.9 * t[-1]])) <= 10.0


def test_a_campaign_that_fails_every_run_names_the_likeliest_reason(client):
    c = run_campaign(CampaignSpec("attitude_ratefree", 4, VARY, t_end=20.0), client=client, progress=False)
    s = c.summary
    assert s.passed == 0 and s.t_end_from == "--t-end"
    assert "not settled within the horizon in 4 of 4 runs" in s.likeliest_failure, s.likeliest_failure


def test_a_set_point_campaign_is_not_scored_by_a_claim_that_does_not_apply(client, tmp_path):
    """A set-point excites one direction at most: the estimates' claim is not applicable in every run, and the
    campaign's pass fraction is the runs' own verdict, not 0."""
    path = tmp_path / "pendulum_step.toml"
    path.write_text(spec_text("pendulum") + '\n[reference]\nkind = "step"\nvalue = 0.1\norder = 3\nbandwidth = 4.0\n'
                    "\n[requirements]\nposition_band_counts = 100\n")  # fmt: skip
    s = run_campaign(
        CampaignSpec(str(path), 4, (("theta_1", 10.0),), t_end=30.0), client=client, progress=False
    ).summary
    pe = next(c for c in s.claims if "persistent excitation" in c.claim)
    assert pe.applicable_runs == 0 and pe.held_fraction is None
    assert s.pass_fraction == 1.0, (s.failures, s.passed, s.claims)


def test_tune_with_a_requirement_that_does_not_apply_exits_0(cli, tmp_path):
    """Overshoot of a sine is not applicable: the start meets everything else, so tune stops at once (exit 0)."""
    path = tmp_path / "pendulum_sine.toml"
    path.write_text(spec_text("pendulum") + '\n[reference]\nkind = "expression"\nr1 = "0.2*sin(2*t)"\n'
                    "\n[requirements]\nposition_band_counts = 30\novershoot = 5.0\n")  # fmt: skip
    rc, out, err = cli("tune", str(path), "--out", str(tmp_path / "t"), "--budget-s", "20", "--workers", "1")
    assert rc == 0, (out, err)
    s = json.loads((tmp_path / "t" / "tuning.json").read_text())
    over = next(r for r in s["requirements_after"] if r["requirement"] == "overshoot")
    assert over["status"] == "not applicable" and s["evaluations"] == 1 and "run length" in s["t_end_from"]


def test_the_run_length_rounds_up_and_settles_on_its_own_final_value():
    assert [nice_ceil(x) for x in (13.6 / 0.75, 117 / 0.75, 0.44, 27.2)] == [20.0, 200.0, 0.5, 30.0]
    t = np.arange(0.0, 10.0, 0.01)
    x = np.where(t < 3.0, 500.0 * (1 - t / 3.0), 0.0) + 40.0  # ends 40 counts off: settled on its own final value
    cols = {"t": t, "counts": x, "x1": x, "x2": np.zeros_like(t)}
    assert settled_at(cols, 1.0, 10.0, None, False) == pytest.approx(2.95, abs=0.011)
    assert "did not settle" in RunLength(20.0, None, 3600.0, "C").text()
