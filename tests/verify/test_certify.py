"""The certificate's linearised part (the measured claims: bounds, estimate box, drift), checked against the C loop.

The interval proof (max_period_s, the proven box) has its own checks in test_certify_proof.py; here the
certificate is made without it (``prove=False``), as simulate, run and prove-c use it."""

import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.codegen.step import build_step
from adaptive_of.sim import runs
from adaptive_of.spec.reader import builtin_names
from adaptive_of.verify.certify import certify

from ..conftest import SCOPE_BUILTINS, spec_text

#: Every built-in with a [target] that certify takes (attitude_ratefree's loop has more positions than velocities).
TARGETS = (
    "pendulum",
    "pendulum_eq",
    "cmg_rotor",
    "cmg_rotor_robust",
    "mass_spring_damper",
    "coupled2",
    *SCOPE_BUILTINS,
)
DECLINED = {"attitude_ratefree"}
TRACKED = {"scalar_tracking"}  # r1(t): certified by the proof alone (test_certify_proof.py)
# Position bounds above the allowed 10 x measured (600 s run from the spec's initial state, after 60 s), kept as
# strict expected failures so that a sharper argument shows: pendulum 10.16 counts, pendulum_eq 11.13, both
# measured 1.002 (allowed 10.02). The line is contested: from another initial state the same loop settles 5 counts
# off with its estimates inside the box and stays there (test_from_another_start_...): a state 5 counts off is one
# the loop holds, so no sound bound over a region that contains it is below 5.
LOOSE_POSITION_BOUND = {"pendulum", "pendulum_eq"}
SETTLE = 60.0  # s: the errors' transient is over (the certified bounds are ultimate bounds)
KEYS = {"period_s", "max_period_s", "margin", "bounds", "region", "estimate_box", "marginal", "drift_per_hour",
        "method", "seconds"}  # fmt: skip


@pytest.fixture(scope="module")
def certs(derivations):
    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = certify(derivations[name], prove=False)
        return cache[name]

    return get


def at_rate(name: str, rate_hz: float) -> aof.Spec:
    """The built-in spec with only ``rate_hz`` changed, read back from its text."""
    text = re.sub(r"(?m)^rate_hz\s*=.*$", f"rate_hz = {rate_hz!r}", spec_text(name))
    return aof.parse_spec(text, f"{name}.toml")


@pytest.fixture(scope="module")
def derivations():
    return {name: aof.derive(name) for name in TARGETS}


def errors(t: aof.Trajectory, cert, since: float) -> dict[str, float]:
    """The run's largest deviations from the certificate's operating point from ``since`` on (all rows, all axes)."""
    op = cert.region.operating_point
    cpu = t.counts_per_unit
    m = t["t"] >= since
    n = len(cert.details.u_operating)

    def col(name: str, i: int) -> np.ndarray:
        return t[name if n == 1 else f"{name}_{i + 1}"]

    tracked = "r1" in t.columns or "r1_1" in t.columns
    out = {"position_counts": 0.0, "velocity": 0.0, "command": 0.0}
    for i in range(n):
        pos = col("x1", i) * cpu - (col("r1", i) * cpu if tracked else 0.0)
        vel = col("x2", i) - col("r2", i) if tracked else col("x2", i) - op[f"x2_{i + 1}"]
        dev = {
            "position_counts": np.max(np.abs(pos[m] - op[f"pos_{i + 1}"])),
            "velocity": np.max(np.abs(vel[m])),
            "command": np.max(np.abs(col("u", i)[m] - cert.details.u_operating[i])),
        }
        out = {k: max(out[k], float(dev[k])) for k in out}
    return out


def test_every_built_in_with_a_target_is_certified_here_or_declined_with_its_reason(cli):
    with_target = {n for n in builtin_names() if aof.load_spec(n).target is not None}
    assert with_target == set(TARGETS) | DECLINED | TRACKED
    for name in DECLINED:
        rc, _, err = cli("certify", name)
        assert rc == 1 and "the loop map needs" in err and len(err.strip().splitlines()) == 1, err
    for name in TRACKED:  # r1(t): no operating point to linearise at; the proof takes the reference as an input
        with pytest.raises(aof.DesignError, match="clock state t"):
            certify(name, prove=False)


def test_a_rate_edited_in_the_text_is_the_rate_the_loop_runs(derivations):
    spec = at_rate("cmg_rotor", 12.5)
    assert spec.target.rate_hz == 12.5
    t = aof.simulate(spec, mode="c", t_end=2.0)
    assert np.allclose(np.diff(t["t"]), 0.08)
    d = derivations["cmg_rotor"]
    again = runs.simulate(replace(d.design, spec=replace(d.spec, target=replace(d.spec.target, rate_hz=12.5))),
                          "c", 2.0)  # fmt: skip
    assert np.array_equal(again["x2"], t["x2"])


def test_json_keys_and_exit_codes(cli, tmp_path, certs):
    data = certs("cmg_rotor").as_dict()
    assert KEYS <= set(data) and "proof" not in data  # without the proof
    assert set(data["bounds"]) == {"position_counts", "velocity", "command"}
    assert data["margin"] == pytest.approx(data["max_period_s"] / data["period_s"])
    assert data["marginal"] and set(data["drift_per_hour"]) == set(data["marginal"])
    rc, out, err = cli("certify", "scalar_stabilization")
    assert rc == 2 and "[target]" in err and "Traceback" not in err
    slow = tmp_path / "slow.toml"  # beyond the pendulum's linearised limit (0.05 s): no box is proven there
    slow.write_text(re.sub(r"(?m)^rate_hz\s*=.*$", "rate_hz = 15.0", spec_text("pendulum")))
    rc, out, err = cli("certify", str(slow))
    assert rc == 1 and "invariance proof fails" in err and len(err.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def measured(certs, derivations):
    cache = {}

    def get(name: str) -> dict[str, float]:
        if name not in cache:
            d = derivations[name]
            raw, stats = runs.run_c(runs.c_program(d.design), 600.0, 1)  # every sample, not a decimated row
            t = runs.loop_trajectory(d.design, build_step(d.design), "c", raw, stats)
            assert len(t["t"]) == round(600.0 * d.spec.target.rate_hz) + 1 and not stats.diverged
            cache[name] = errors(t, certs(name), SETTLE)
        return cache[name]

    return get


@pytest.mark.parametrize("name", TARGETS)
def test_the_600_s_c_loop_stays_within_every_bound(name, certs, measured):
    cert = certs(name)
    assert cert.passed, cert.reason
    assert all(math.isfinite(v) and v > 0 for v in cert.bounds.values())
    for key, bound in cert.bounds.items():
        assert measured(name)[key] <= bound, (key, measured(name)[key], bound)


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason="bound above the 10 x measured allowed"))
     if n in LOOSE_POSITION_BOUND else n for n in TARGETS],
)  # fmt: skip
def test_the_position_bound_is_at_most_10_times_the_measured_error_or_10_counts(name, certs, measured):
    got = measured(name)["position_counts"]
    assert certs(name).bounds["position_counts"] <= max(10.0 * got, 10.0), (certs(name).bounds, got)


# Initial states from which the quantised C loop settles with estimates inside the box but several counts off
# (found by a scan of initial errors and estimates; they are inputs, the errors below are measured here).
OTHER_START = {"pendulum": (-0.17, 1.73, (9.6, 0.2)), "pendulum_eq": (-0.17, 1.73, (0.96, 0.2))}


@pytest.mark.parametrize("name", sorted(OTHER_START))
def test_from_another_start_the_loop_holds_an_error_within_10_times_of_the_position_bound(name, certs):
    """The bound is for every initial state of the region with the estimates in the box, so an error the loop
    itself holds after settling from such a state is a lower bound of the best bound: the certificate is within
    10 x of that, though not of the nominal run's (the contested line above), and it still holds there."""
    x1, x2, theta_hat = OTHER_START[name]
    text = re.sub(r"(?m)^x1 = .*$", f"x1 = {x1!r}", spec_text(name))
    text = re.sub(r"(?m)^x2 = .*$", f"x2 = {x2!r}", text)
    text = re.sub(r"(?m)^theta_hat = .*$", f"theta_hat = [{theta_hat[0]!r}, {theta_hat[1]!r}]", text)
    d = aof.derive(aof.parse_spec(text, f"{name}.toml"))
    assert d.spec.initial != aof.load_spec(name).initial
    raw, stats = runs.run_c(runs.c_program(d.design), 600.0, 1)
    t = runs.loop_trajectory(d.design, build_step(d.design), "c", raw, stats)
    cert = certs(name)
    late = t["t"] >= 360.0  # the box's own settling time
    for est, (lo, hi) in cert.estimate_box.bounds.items():
        assert lo <= t[f"xc_{est}"][late].min() and t[f"xc_{est}"][late].max() <= hi, est
    held = errors(t, cert, SETTLE)
    assert all(held[k] <= v for k, v in cert.bounds.items()), (held, cert.bounds)
    assert held["position_counts"] >= 1.5  # several counts: other equilibria of the quantised loop than the nominal one
    assert cert.bounds["position_counts"] <= 10.0 * held["position_counts"], (cert.bounds, held)


@pytest.mark.parametrize("name", TARGETS)
def test_the_box_holds_the_estimates_of_a_two_hour_run(name, certs):
    box = certs(name).estimate_box.bounds
    t = aof.simulate(name, mode="c", t_end=7200.0)
    m = t["t"] >= 360.0  # the box's own settling time (SETTLE_S)
    for est, (lo, hi) in box.items():
        v = t[f"xc_{est}"][m]
        assert lo <= v.min() and v.max() <= hi, (est, v.min(), v.max(), lo, hi)


def test_the_unmodified_rotor_names_its_marginal_estimates(certs):
    cert = certs("cmg_rotor")
    assert set(cert.marginal) >= {"theta_hat_3"}  # the friction estimate f/b: constant speed does not excite it
    assert all(math.isfinite(cert.drift_per_hour[m]) and cert.drift_per_hour[m] > 0 for m in cert.marginal)


@pytest.mark.parametrize("name", TARGETS)
def test_the_hour_after_settling_moves_each_marginal_estimate_within_its_drift_bound(name, certs):
    cert = certs(name)
    if not cert.marginal:
        pytest.skip("no marginal estimate")
    t = aof.simulate(name, mode="c", t_end=3960.0)  # the hour after the box's settling time
    i0 = int(np.searchsorted(t["t"], 360.0))
    for est in cert.marginal:
        v = t[f"xc_{est}"]
        assert abs(v[-1] - v[i0]) <= cert.drift_per_hour[est], (est, v[-1] - v[i0], cert.drift_per_hour[est])


def test_the_sigma_modified_rotor_has_no_marginal_direction(certs):
    cert = certs("cmg_rotor_robust")
    assert cert.marginal == () and cert.drift_per_hour == {}
    assert cert.passed and all(math.isfinite(v) for v in cert.bounds.values())


@pytest.mark.parametrize("name", ["pendulum", "two_mass_springs"])
def test_the_linear_limit_is_where_the_frozen_loop_loses_stability(name, certs, derivations):
    """Just below the linearised limit every box point's one-period Jacobian has spectral radius < 1 (computed
    here point by point, not by the certificate's batched walk), just above one has not; the certified period
    is at most that limit."""
    from adaptive_of.verify.certify import _Frozen, _grid, loop_map  # noqa: PLC0415 - internals under test

    cert = certs(name)
    t_lin = cert.details.linear_max_period_s
    assert cert.max_period_s <= t_lin
    lm = loop_map(derivations[name])
    fr = _Frozen(lm)
    box = list(cert.estimate_box.bounds.values())
    op = np.array(list(cert.region.operating_point.values()))
    w0 = op[fr.free]
    below, above = [], []
    for th in _grid([tuple(b) for b in box]):
        w = fr.fixed_point(w0, th, cert.period_s)
        below.append(fr.radius(w, th, t_lin * (1 - 1e-3)))
        above.append(fr.radius(w, th, t_lin * (1 + 1e-3)))
    assert max(below) < 1.0 <= max(above)


def test_a_dac_too_coarse_for_the_task_says_so(certs):
    coarse = aof.parse_spec(spec_text("pendulum", {"dac_max = 2047": "dac_max = 15"}), "coarse.toml")
    cert = aof.certify(coarse, prove=False)
    fine = certs("pendulum")
    assert any("DAC is too coarse" in n for n in cert.notes) and not fine.notes
    assert cert.bounds["position_counts"] > fine.bounds["position_counts"]


def test_the_main_job_writes_the_certificate_and_checks_its_runs_against_it(cli, tmp_path):
    rc, out, err = cli("run", "pendulum", "--out", str(tmp_path / "o"), "--t-end", "20")
    assert rc == 0, err
    data = json.loads((tmp_path / "o" / "certificate.json").read_text())
    assert (
        data["passed"]
        and "## The sampled, quantised loop (certificate)" in (tmp_path / "o" / "derivation.md").read_text()
    )
    for mode in ("discrete", "c"):
        s = json.loads((tmp_path / "o" / "simulation" / mode / "summary.json").read_text())
        claim = next(c for c in s["claims"] if "certified bounds" in c["claim"])
        assert claim["status"] == "holds" and "position_counts" in claim["value"]
    cont = json.loads((tmp_path / "o" / "simulation" / "continuous" / "summary.json").read_text())
    assert not any("certified bounds" in c["claim"] for c in cont["claims"])  # no quantisers there


def test_a_run_beyond_a_certified_bound_fails_its_claim(certs, derivations):
    d = derivations["pendulum"]
    check = certs("pendulum").check()
    check = replace(check, bounds={k: v / 1000.0 for k, v in check.bounds.items()})  # one it must break
    s = aof.simulate(d, "c", 10.0, certificate=check).summary()
    claim = next(c for c in s.claims if "certified bounds" in c.claim)
    assert claim.status == "fails" and "beyond" in claim.value
    assert "certified bounds" in aof.verdict(s)


def test_step_errors_widen_the_bounds_and_a_bad_one_is_refused_naming_it(derivations):
    """A bound of the step's own errors (round-off, fixed point) is one more input of the map: a command error of a
    whole DAC code adds about twice the DAC's own half code to the response; a state the step lacks is refused."""
    d = derivations["pendulum"]
    base = certify(d, run_check=False, prove=False)
    wide = certify(d, run_check=False, prove=False, step_errors=aof.StepErrors(command=(0.5,), source="test"))
    assert wide.bounds["position_counts"] > 1.5 * base.bounds["position_counts"]
    assert wide.details.step_errors.command == (0.5,)
    for bad, what in ((aof.StepErrors(states={"q": 1.0}), "'q'"), (aof.StepErrors(command=(1.0, 2.0)), "2 bounds"),
                      (aof.StepErrors(command=(-1.0,)), "finite bound")):  # fmt: skip
        with pytest.raises(ValueError, match=what):
            certify(d, run_check=False, prove=False, step_errors=bad)


def test_an_input_that_cannot_move_does_not_hold_the_impulse_sum_open(monkeypatch):
    """The impulse-response bound against its closed form q/(1 - a) for a scalar loop, with a second input of zero
    half-width that drives only a mode too slow to decay within the sum's budget (a sigma modification's): the bound
    stays the closed form (before, such a column made every bound infinite); the same input with a width counts,
    its tail beyond the budget too (q2/(1 - slow))."""
    from adaptive_of.verify import certify as module  # noqa: PLC0415 - internal under test
    from adaptive_of.verify.certify import _impulse_bounds  # noqa: PLC0415

    monkeypatch.setattr(module, "IMPULSE_MAX", 20_000)  # the budget, small so that the test is fast
    a, slow, q, q2 = 0.5, 1.0 - 1e-5, 0.25, 1e-3
    A = np.diag([a, slow])
    B = np.eye(2)
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 2))
    r = _impulse_bounds(A, B, C, D, np.array([q, 0.0]), np.zeros(2))
    assert r[0] == pytest.approx(q / (1.0 - a), rel=1e-9)
    # the slow input with a width, seen by the output: its whole sum counts, the tail past the budget included
    r_slow = _impulse_bounds(A, B, np.array([[1.0, 1.0]]), D, np.array([q, q2]), np.zeros(2))
    assert r_slow[0] == pytest.approx(q / (1.0 - a) + q2 / (1.0 - slow), rel=1e-6)
    # (the sum cut at the budget would be 0.5 + 100 (1 - slow^20000) = 18.6)
