"""The simulated plant's RK4 substeps, chosen by step doubling, against a fine integration."""

import casadi as ca
import numpy as np
import pytest

from adaptive_of import plants
from adaptive_of.codegen import sources
from adaptive_of.codegen.sources import plant_function, plant_substeps
from adaptive_of.pipeline.loading import load_spec


@pytest.fixture(scope="module")
def rotor():
    spec = load_spec("cmg_rotor")
    return spec, plants.get(spec.plant_class).model(spec)


def test_the_chosen_substeps_keep_their_bound_against_64_substeps_over_20_s(rotor):
    """20 s of samples with a varying held command: the position in counts within the reported bound."""
    spec, model = rotor
    sub = plant_substeps(model, spec)
    assert sub.n in sources.SUBSTEP_CHOICES and sub.bound_counts <= sources.RK4_TOL_COUNTS
    n = int(20.0 * spec.target.rate_hz)
    dt = 1.0 / spec.target.rate_hz
    t = np.arange(n) * dt
    u = spec.target.u_max * np.sin(2 * np.pi * t / 7.0).reshape(1, -1)  # sweeps the actuator's range
    p = ca.DM(list(model.p_values))
    cpu = spec.target.counts_per_position_unit
    runs = {}
    for m in (sub.n, 64):
        f = plant_function(model, "plant", substeps=m)
        x, u_ = ca.SX.sym("x", 2), ca.SX.sym("u")
        g = ca.Function("g", [x, u_], [f(x, u_, p, dt)]).mapaccum(n)
        runs[m] = np.array(g(ca.DM([0.0, 0.0]), u))
    diff = np.max(np.abs(runs[sub.n][0] - runs[64][0])) * cpu
    assert diff <= sub.bound_counts, (diff, sub)
    assert np.max(np.abs(runs[64][1])) > 1000.0  # the sweep moved the rotor: the comparison is not trivial


def test_a_tighter_tolerance_takes_more_substeps(rotor, monkeypatch):
    spec, model = rotor
    base = plant_substeps(model, spec)
    monkeypatch.setattr(sources, "_SUBSTEPS", {})
    monkeypatch.setattr(sources, "RK4_TOL_COUNTS", base.bound_counts / 100)
    tight = plant_substeps(model, spec)
    assert tight.n > base.n and tight.bound_counts <= base.bound_counts / 100, (base, tight)


def test_the_generated_plant_says_its_substeps_and_bound(rotor):
    spec, model = rotor
    from adaptive_of.codegen.step import build_step
    from adaptive_of.pipeline.steps import build_design

    g = sources.generate(build_step(build_design(spec)), spec, "double", model)
    text = g.files["sim/cmg_rotor_plant.c"]
    sub = plant_substeps(model, spec)
    assert f"{sub.n} RK4 substeps a sample" in text and f"{sub.bound_counts:.2g} counts over 20 s" in text


def test_a_plant_singular_at_an_end_of_its_domain_is_estimated_inside_it():
    """maglev's input gain 1/(a + x1)^2 is singular at x1 = -a: the box keeps to half the way there."""
    from dataclasses import replace

    spec = load_spec("maglev")
    model = plants.get(spec.plant_class).model(spec)
    assert model.domain == (-0.01, None)
    lo, hi, _, _ = sources._operating_box(model, spec)
    assert lo[0] == -0.005 and hi[0] == 1.5  # 1.5 units above, half of the gap below
    sub = plant_substeps(model, spec)
    assert sub.n in sources.SUBSTEP_CHOICES and sub.bound_counts <= sources.RK4_TOL_COUNTS, sub
    # the same box without the domain reaches the singularity: no choice keeps the tolerance
    wide = plant_substeps(replace(model, domain=None), spec)
    assert wide.n == sources.SUBSTEP_CHOICES[-1] and not wide.bound_counts <= sources.RK4_TOL_COUNTS, wide
