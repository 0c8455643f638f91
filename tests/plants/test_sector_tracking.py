"""Set-point tracking with odd non-decreasing friction: derive within a few CPU seconds (issue 31)."""

from __future__ import annotations

import pytest

from adaptive_of.experiments.benchmarks import TRACKING_SECTORS, derive_cpu_seconds, sector_tracking_spec_text

#: The issue's target is 5 CPU seconds (measured 1.7 to 3.2 s with imports on this machine, from 19 to 225 s
#: before): the test's bound is generous, for a loaded machine's slower caches, and still far below before.
CPU_BOUND_S = 12.0


@pytest.mark.parametrize("g", TRACKING_SECTORS)
def test_a_tracking_design_with_an_odd_monotone_friction_derives_within_the_cpu_bound(g):
    seconds = derive_cpu_seconds(sector_tracking_spec_text(g))  # 5/5 or it raises
    assert seconds < CPU_BOUND_S, (g, seconds)
