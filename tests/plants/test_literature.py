"""Plants from the literature no other test sees (tests/specs/literature): the verdict agrees with the loop.

Each spec leaves its learning rates and initial estimates to the tool (``gamma = "auto"``, ``theta_hat =
"nominal"``). The C loop's every sample is read again here, and each requirement measured by hand on it.
"""

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.codegen.step import build_step
from adaptive_of.pipeline.steps import verdict
from adaptive_of.sim import runs

from ..conftest import SPECS

LITERATURE = SPECS / "literature"
#: one or two axes, a set-point, tracking or regulation, a one-sided drive, 200 Hz to 40 kHz (all in the docs)
CASES = ("quadrotor_altitude", "xy_gantry", "hdd_voice_coil", "mems_comb_drive")


@pytest.fixture(scope="module")
def derived():
    return {name: aof.derive(str(LITERATURE / f"{name}.toml")) for name in CASES}


def _by_hand(d: aof.Derivation, t_end: float) -> dict[str, float]:
    """Each position band of the spec, measured on every sample of the C loop: |counts - floor(r1 cpu)|, the
    largest over the axes, from settling_time on (else over the run's last second), in x1's unit."""
    raw, _ = runs.run_c(runs.c_program(d.design), t_end, 1)
    cols = runs._loop_columns(d.design, build_step(d.design), raw)
    cpu = d.spec.target.counts_per_position_unit
    axes = [k for k in cols if k == "counts" or k.startswith("counts_")]
    ref = np.floor(cols["r1"] * cpu) if "r1" in cols else 0.0
    err = np.max(np.abs(np.vstack([cols[k] - ref for k in axes])), axis=0)
    t, req = cols["t"], d.spec.requirements
    window = t >= req.settling_time if req.settling_time is not None else t >= t[-1] - min(1.0, t[-1] / 2)
    out = {"position_band": float(np.max(err[window])) / cpu}
    inside = np.nonzero(err > req.position_band * cpu)[0]
    if req.settling_time is not None:
        out["settling_time"] = float(t[inside[-1] + 1]) if len(inside) else 0.0
    return out


@pytest.mark.parametrize("name", CASES)
def test_a_literature_loop_that_meets_its_requirements_passes_and_one_that_misses_names_it(derived, name):
    d = derived[name]
    run = aof.simulate(d, "c")
    s = run.summary()
    hand = _by_hand(d, s.t_end)
    got = {r.requirement: r for r in s.requirements}
    for key, value in hand.items():
        assert got[key].measured == pytest.approx(value, rel=1e-12, abs=1e-15), (key, got[key], value)
    assert all(r.status == "holds" for r in s.requirements) and verdict(s) is None, s.requirements
    # the same loop held to a band half what it reaches: the verdict names it with the number measured
    from dataclasses import replace

    tight = replace(d.spec.requirements, position_band=0.5 * hand["position_band"])
    spec = replace(d.spec, requirements=tight)
    s = aof.simulate(replace(d, spec=spec, design=replace(d.design, spec=spec)), "c", s.t_end).summary()
    why = verdict(s)
    assert why is not None and f"position_band {tight.position_band:g} m, measured {hand['position_band']:.4g} m" in why
