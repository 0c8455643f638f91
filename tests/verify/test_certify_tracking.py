"""A tracking loop certified with the reference as a bounded input, checked by the quantised C loop it is about.

The reference r1(t) = 0.05 sin t of the pendulum enters the proof as a bounded exogenous input (r1..r4 and the
Taylor remainders of the next sample's reference, each range by interval evaluation over the horizon); the C loop,
started from 50 random states of the proven set (estimates included) at random times of the reference, stays in it
at every sample for 600 s. The check can fail: the same loop from the set shrunk to 0.3 of its radii leaves it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.verify.certificate_check import run_from_box
from adaptive_of.verify.certify import certify

from ..conftest import spec_text

AMPLITUDE = 0.05  # rad: the sinusoid the pendulum tracks


@pytest.fixture(scope="module")
def tracking():
    text = spec_text("pendulum").replace(
        "[initial]", f'[reference]\nkind = "expression"\nr1 = "{AMPLITUDE}*sin(t)"\n\n[initial]'
    )
    return certify(aof.parse_spec(text, "pendulum_sine.toml"), run_check=False, search=False)


def test_a_pendulum_tracking_a_sinusoid_certifies_with_the_reference_as_a_bounded_input(tracking):
    cert = tracking
    assert cert.passed and cert.proof.proven, cert.reason
    ref = cert.proof.inputs.reference
    # |A sin t| <= A and its derivatives' bounds, by interval evaluation (enclosures: at least the true range)
    for key in ("r1", "r2", "r3"):
        lo, hi = ref[key]
        assert lo <= -AMPLITUDE * (1 - 1e-9) and hi >= AMPLITUDE * (1 - 1e-9) and max(-lo, hi) <= 1.01 * AMPLITUDE
    assert cert.claims["bounds"] == "proven" and cert.claims["max_period_s"] == "proven"


def test_the_c_loop_from_50_states_of_the_tracking_box_never_leaves_it_for_600_s(tracking):
    dp = tracking.proven_sets
    box = run_from_box(dp, count=50, t_end=600.0)
    worst = np.max(box.worst[:, : box.n_set], axis=0)
    print(f"\npendulum tracking {AMPLITUDE} sin t: worst {dict(zip(box.names, np.round(worst, 4), strict=False))}")
    assert not np.any(box.stopped) and np.all(box.samples == round(600.0 / dp.at_spec.T) + 1)
    assert not box.left, dict(zip(box.names, worst, strict=False))
    small = run_from_box(dp, replace(dp.at_spec, r=dp.at_spec.r * 0.3), count=10, t_end=20.0)
    assert small.left  # the check sees a run that leaves a set the proof did not prove
