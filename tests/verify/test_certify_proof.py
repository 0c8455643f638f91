"""The certificate's interval proof, checked against the quantised C loop it is about: sound and not vacuous.

Each check here can fail: the C loop (its float arithmetic, the simulator's RK4 plant) is run from random states of
the proven set and measured at every sample; the periods are measured by runs of the loop; the proof's boxes are
re-evaluated by a second implementation (Arb); a spec whose estimates cross their declared bounds is refused.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.proof.flow import TaylorFlow
from adaptive_of.sim import runs
from adaptive_of.verify.certificate_check import run_from_box
from adaptive_of.verify.certificate_proof import INSIDE, horizon_samples, prove_at
from adaptive_of.verify.certify import certify

from ..conftest import PROOF_WORK_60S, PROOF_WORK_60S_OF, spec_text

#: Built-ins whose proof succeeds here and whose C loop is checked against it in the suite: the two fastest, the
#: two-axis coupled2, and cmg_rotor in a test of its own (the issue's others are measured in docs/guide/certify.md:
#: maglev and ship_heading proven, maglev's box check alone 80 s here; scalar_tracking, two_mass_springs and
#: attitude_ratefree not, each with the step that fails).
PROVEN = ("pendulum", "mass_spring_damper", "coupled2")
#: ... and one whose proof does not, with the measured reason (docs/guide/certify.md, "What is not proven").
NOT_PROVEN = {
    "scalar_tracking": "grows beyond its largest radius",  # the reference excites the estimates: no fixed box
    # the sigma pull is 10 x weaker than the disc's worst-phase push (docs): the failure names the estimate
    "cmg_rotor_robust": "(the slow coordinate of theta_hat_3, held) grows beyond its largest radius",
}
CHECK_RUNS, CHECK_S = 50, 600.0


@pytest.fixture(scope="module")
def certs():
    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = certify(name, run_check=False)
        return cache[name]

    return get


def converges(spec: aof.Spec, period_s: float, t_end: float = 200.0) -> bool:
    """The C loop with only its period changed settles: no divergence, and over the last tenth of the run every
    position (of every axis) within 10 counts of the set-point (the old certificate's run criterion)."""
    d = aof.derive(spec)
    design = replace(d.design, spec=replace(spec, target=replace(spec.target, rate_hz=1.0 / period_s)))
    t = runs.simulate(design, "c", t_end)
    x1 = np.stack([t[n] for n in t.columns if n == "x1" or n.startswith("x1_")])  # every axis' position
    if t.stats.diverged or not np.all(np.isfinite(x1)):
        return False
    m = t["t"] >= 0.9 * t_end
    return bool(np.max(np.abs(x1[:, m] * t.counts_per_unit)) <= 10.0)


def onset(spec: aof.Spec, from_s: float) -> float:
    """The measured onset of instability: the first period from ``from_s`` up, on a geometric grid of ratio 1.05, at
    which the loop does not converge (a coarser grid could only find a later one)."""
    T = from_s
    for _ in range(60):
        T *= 1.05
        if not converges(spec, T):
            return T
    raise AssertionError(f"the loop still converges at {T:g} s")


def test_the_json_carries_the_proof_and_marks_every_claim_proven_or_measured(certs):
    cert = certs("pendulum")
    data = json.loads(json.dumps(cert.as_dict()))
    proof = data["proof"]
    assert {"method", "box", "horizon_s", "periods_proven", "checked_by", "seconds"} <= set(proof)
    assert proof["proven"] and proof["checked_by"]["inside"] and proof["checked_by"]["boxes"] > 0
    assert set(proof["box"]) >= {"x1_1 [rad]", "x2_1 [rad/s]", "z", "theta_hat_1", "theta_hat_2"}
    assert proof["periods_proven"][0]["period_s"] == data["period_s"] and proof["periods_proven"][0]["proven"]
    # every old key is still there, and says what it is
    for key in ("max_period_s", "margin", "bounds", "estimate_box", "marginal", "drift_per_hour"):
        assert key in data and data["claims"][key] in ("proven", "measured"), key
    assert data["claims"]["max_period_s"] == "proven" and data["claims"]["bounds"] == "measured"
    assert data["max_period_s"] == proof["max_period_s"] == max(p["period_s"] for p in proof["periods_proven"]
                                                                if p["proven"])  # fmt: skip
    assert proof["horizon_requested_s"] == 3600.0 and proof["horizon_met"] == (proof["horizon_s"] >= 3600.0)
    # the linearised loop's least invariant set (any invariant set holds it): inside the box about its centre
    lo, hi = proof["box_counts"]["pos_1"]
    centre = proof["set"]["centre"]["pos_1"]
    least = proof["set"]["least_position_extent_counts"]
    assert len(least) == 1 and 0.0 < least[0] <= min(centre - lo, hi - centre)


def test_the_command_line_prints_the_proof_and_takes_a_horizon(cli, tmp_path):
    bounded = tmp_path / "bounded.toml"  # refused before any proof: the command line's wiring, quickly
    bounded.write_text(spec_text("pendulum", {"theta_1 = { true = 19.6, lower = 5.0, upper = 40.0 }":
                                              "theta_1 = { true = 19.6, lower = 15.0, upper = 40.0 }"}))  # fmt: skip
    rc, out, err = cli("certify", str(bounded), "--json", "--horizon", "60", "--out", str(tmp_path / "c"))
    data = json.loads(out)
    assert rc == 1 and "declared lower bound 15" in err and len(err.strip().splitlines()) == 1
    assert data["proof"]["horizon_requested_s"] == 60.0 and not data["passed"]
    assert json.loads((tmp_path / "c" / "certificate.json").read_text())["proof"] == data["proof"]
    rc, _, err = cli("certify", "pendulum", "--horizon", "-1")
    assert rc == 2 and "--horizon" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("name", PROVEN)
def test_the_c_loop_from_50_states_of_the_box_never_leaves_it_for_600_s(name, certs):
    """Sound: the quantised C loop at the certified period (the spec's, and the largest proven), started from 50
    random states of the proven set (estimates included), stays in it at every sample of 600 s."""
    cert = certs(name)
    dp = cert.proven_sets
    assert cert.passed and dp.at_spec.proven, cert.reason
    box = run_from_box(dp, dp.at_spec, count=CHECK_RUNS, t_end=CHECK_S)
    worst = np.max(box.worst[:, : box.n_set], axis=0)
    print(f"\n{name} at {dp.at_spec.T:.6g} s: worst {dict(zip(box.names, np.round(worst, 4), strict=False))}")
    assert not np.any(box.stopped) and np.all(box.samples == round(CHECK_S / dp.at_spec.T) + 1)
    assert not box.left, dict(zip(box.names, worst, strict=False))
    # at the largest proven period: the error's set, the proven part (the estimates' box was sized at the spec's)
    top = max((p for p in dp.searched if p.proven), key=lambda p: p.T, default=dp.at_spec)
    box = run_from_box(dp, top, count=CHECK_RUNS, t_end=CHECK_S)
    modes = [k for k, n in enumerate(box.names) if n.startswith(("mode", "disc"))]
    print(
        f"{name} at {top.T:.6g} s: worst {dict(zip(box.names, np.round(np.max(box.worst, axis=0), 4), strict=False))}"
    )
    assert not np.any(box.stopped) and np.max(box.worst[:, modes]) < 1.0


@pytest.mark.parametrize("name", PROVEN)
def test_the_proof_is_not_vacuous_and_fails_beyond_the_measured_onset(name, certs):
    cert = certs(name)
    dp = cert.proven_sets
    spec = aof.load_spec(name)
    measured = onset(spec, cert.max_period_s)
    print(f"\n{name}: proven up to {cert.max_period_s:.6g} s, measured onset {measured:.6g} s, proof "
          f"{cert.proof.seconds:.1f} s")  # fmt: skip
    assert cert.max_period_s >= measured / 3.0
    # the 60 s, as counts (no timed test): decided by the work budget, not cut by the wall-clock cap, and
    # within the work that stands for 60 s here (the whole proof, the search included)
    limit = PROOF_WORK_60S_OF.get(name, PROOF_WORK_60S)
    assert cert.proof.wall_clock_cap == "" and 0 < cert.proof.work <= limit, cert.proof.work
    # at 1.2 x the onset no box is proven
    late = prove_at(dp.lm, 1.2 * measured, dp.at_spec.theta0, dp.at_spec.theta_box, dp.held != "",
                    max_boxes=4000, start=dp.at_spec.centre, crowded=300)  # fmt: skip
    assert not late.proven, late


@pytest.mark.parametrize("name", PROVEN)
def test_the_box_is_within_10_times_the_error_the_loop_holds_from_its_states(name, certs):
    """Not vacuous: the box's position extent at most 10 x the largest error the C loop settles to from 50 states of
    the box (over the runs' last minute), or 10 counts."""
    cert = certs(name)
    box = run_from_box(cert.proven_sets, count=CHECK_RUNS, t_end=CHECK_S, seed=1)
    extent = max(max(abs(a), abs(b)) for a, b in cert.proof.box_counts.values())
    print(f"\n{name}: box {extent:.4g} counts, settled error {box.settled_error_counts:.4g} counts")
    assert extent <= max(10.0 * box.settled_error_counts, 10.0), (extent, box.settled_error_counts)


def test_the_cmg_rotor_is_proven_sound_and_not_vacuous(certs):
    """The report's flagship loop (Chapter 4, 1 kHz, 6667 counts/rev): its box is proven at the spec's period (the
    second-order forms: the mean-value form alone needed more than 20000 boxes), the C loop from 50 random states of
    it stays in it for 600 s, the box is within 10 x the error those runs settle to (or 10 counts), the proven period
    is at least a third of the measured onset, and at 1.2 x the onset no box is proven."""
    cert = certs("cmg_rotor")
    dp = cert.proven_sets
    assert cert.passed and dp.at_spec.proven, cert.reason
    assert cert.proof.checked_by.inside
    assert cert.proof.wall_clock_cap == "" and 0 < cert.proof.work <= PROOF_WORK_60S, cert.proof.work  # the 60 s
    box = run_from_box(dp, dp.at_spec, count=CHECK_RUNS, t_end=CHECK_S)
    worst = np.max(box.worst[:, : box.n_set], axis=0)
    extent = max(max(abs(a), abs(b)) for a, b in cert.proof.box_counts.values())
    measured = onset(aof.load_spec("cmg_rotor"), cert.max_period_s)
    print(f"\ncmg_rotor: worst {dict(zip(box.names, np.round(worst, 4), strict=False))}; box {extent:.4g} counts, "
          f"settled error {box.settled_error_counts:.4g} counts; proven up to {cert.max_period_s:.6g} s, onset "
          f"{measured:.6g} s, proof {cert.proof.seconds:.1f} s, {dp.at_spec.boxes} boxes")  # fmt: skip
    assert not np.any(box.stopped) and not box.left, dict(zip(box.names, worst, strict=False))
    assert extent <= max(10.0 * box.settled_error_counts, 10.0), (extent, box.settled_error_counts)
    assert cert.max_period_s >= measured / 3.0
    late = prove_at(dp.lm, 1.2 * measured, dp.at_spec.theta0, dp.at_spec.theta_box, dp.held != "",
                    max_boxes=4000, start=dp.at_spec.centre, crowded=300)  # fmt: skip
    assert not late.proven, late


def test_a_second_evaluator_rechecks_every_box_and_fails_a_smaller_set(certs):
    from adaptive_of.proof.second_evaluator import recheck  # noqa: PLC0415

    pr = certs("pendulum").proven_sets.at_spec
    lo, hi = pr.raw.evaluated
    assert recheck(pr.imap, pr.r, lo, hi, INSIDE).inside
    assert not recheck(pr.imap, pr.r * 0.9, lo, hi, INSIDE).inside


@pytest.mark.parametrize("name", sorted(NOT_PROVEN))
def test_a_loop_the_proof_does_not_take_is_not_certified_and_says_why(name):
    cert = certify(name, run_check=False, search=False)
    assert NOT_PROVEN[name] in cert.reason
    assert not cert.proven_sets.at_spec.exhausted and "larger work budget" not in cert.reason
    assert not cert.region.kind.startswith("proven"), cert.region.kind  # nothing proven, nothing said proven
    assert not cert.passed and not cert.proof.proven
    assert cert.claims["max_period_s"] == "measured" and cert.max_period_s == 0.0
    assert "invariance proof fails" in cert.reason


def _with_reference(r1: str) -> aof.Spec:
    text = spec_text("pendulum").replace("[initial]", f'[reference]\nkind = "expression"\nr1 = "{r1}"\n\n[initial]')
    return aof.parse_spec(text, "pendulum_reference.toml")


def test_a_constant_expression_set_point_certifies_with_the_reference_as_an_input():
    cert = certify(_with_reference("0.1"), run_check=False, search=False)
    assert cert.passed, cert.reason
    assert cert.proof.inputs.reference["r1"] == (0.1, 0.1) and cert.claims["bounds"] == "proven"
    box = run_from_box(cert.proven_sets, count=10, t_end=120.0)
    assert not box.left


def test_estimates_that_cross_their_declared_bounds_are_refused_and_certify_with_the_projection():
    bounded = spec_text("pendulum", {"theta_1 = { true = 19.6, lower = 5.0, upper = 40.0 }":
                                     "theta_1 = { true = 19.6, lower = 15.0, upper = 40.0 }"})  # fmt: skip
    cert = certify(aof.parse_spec(bounded, "bounded.toml"), run_check=False, search=False)
    assert not cert.passed
    assert re.search(r"the estimate theta_1 .* beyond its declared lower bound 15: add a projection", cert.reason)
    projected = bounded.replace("gamma = [2.0, 0.5]", "gamma = [2.0, 0.5]\nprojection = [[15.0, 25.0], [-1.0, 0.5]]")
    cert = certify(aof.parse_spec(projected, "projected.toml"), run_check=False, search=False)
    assert cert.passed, cert.reason
    assert not math.isfinite(cert.proof.horizon_s)  # the projection holds them: indefinitely
    assert all("projection" in e.kept_by for e in cert.proof.estimates.values())
    used = cert.proof.estimate_in_use
    assert 15.0 <= used["theta_1"][0] and used["theta_1"][1] <= 25.0


def test_an_estimate_held_at_a_strict_sign_bound_is_on_the_declared_range_not_past_it():
    """pendulum_gravity_known's theta_1 = c_/b, c_ declared positive: its range is (0, inf) for the walk (a bound of
    1e-300 keeps 1/b's sign) but a projection box [0, ...] holds the estimate at 0, on the range's closure; the
    refusal is for an estimate below 0, and it names the bound as 0."""
    from adaptive_of.verify.certificate_proof import crossings, declared_ranges  # noqa: PLC0415 - the refusal alone

    d = aof.derive("pendulum_gravity_known")
    lo, _, what = declared_ranges(d)["theta_1"]
    assert 0.0 < lo < 1e-200 and "> 0" in what  # strict, as the walk needs it
    assert crossings(d, {"theta_1": (0.0, 0.1)}, "in the run") == []
    (refusal,) = crossings(d, {"theta_1": (-1e-9, 0.1)}, "in the run")
    assert re.search(r"theta_1 .* reaches -1e-09 in the run, beyond its declared lower bound 0: add a projection",
                     refusal)  # fmt: skip


def test_a_projection_box_with_an_unstable_corner_is_refused_naming_the_corner():
    """pendulum_gravity_known with a projection box as wide as its declared bounds: at one corner the loop with the
    estimates frozen does not contract, so the proof's sets cannot close over the box; the refusal names that corner.
    Checked on both sides: that corner's Jacobian by central differences of the map (not CasADi's derivative) has a
    spectral radius above 1, and a box narrow about the truth gets no such verdict."""
    from adaptive_of.verify.certificate_proof import _centre_inputs, _corner_verdict, _newton, loop_model  # noqa: PLC0415

    wide = spec_text("pendulum_gravity_known").replace(
        "gamma = [0.05, 0.5, 0.05]", "gamma = [0.05, 0.5, 0.05]\nprojection = [[0.0, 1.0], [0.1, 1.0], [0.1, 1.0]]"
    )
    cert = certify(aof.parse_spec(wide, "wide.toml"), run_check=False, search=False)
    assert not cert.passed
    m = re.search(r"at the corner theta_hat_1 = (\S+), theta_hat_2 = (\S+), theta_hat_3 = (\S+) of the projected "
                  r"estimates' box .* does not contract \(spectral radius ([0-9.]+) a sample\).*narrow the projection",
                  cert.reason)  # fmt: skip
    assert m, cert.reason
    corner, rho = np.array([float(v) for v in m.groups()[:3]]), float(m.group(4))
    assert rho > 1.0
    lm = loop_model(aof.derive(aof.parse_spec(wide, "wide.toml")))
    F, T = lm.function(lm.step.dt), lm.step.dt
    u_c = _centre_inputs(lm)
    c = _newton(F, np.zeros(len(lm.names)), corner, u_c)
    h = 1e-6 * (1.0 + np.abs(c))
    cols = [(np.asarray(F(c + h[i] * e, corner, u_c)[0]).ravel() - np.asarray(F(c - h[i] * e, corner, u_c)[0]).ravel())
            / (2 * h[i]) for i, e in enumerate(np.eye(len(c)))]  # fmt: skip
    assert np.max(np.abs(np.linalg.eigvals(np.array(cols).T))) > 1.0 + 0.5 * (rho - 1.0)
    truth = np.array([0.05, 0.25, 0.25])
    narrow = (truth - [0.02, 0.01, 0.01], truth + [0.02, 0.01, 0.01])
    assert _corner_verdict(lm, T, narrow, np.ones(3, dtype=bool), truth, np.zeros(len(lm.names))) == ""


def test_step_errors_widen_the_proven_box(certs):
    wide = certify("pendulum", run_check=False, search=False, step_errors=aof.StepErrors(command=(1.0,)))
    base = certs("pendulum").proof.box_counts["pos_1"]
    assert wide.proof.proven
    assert wide.proof.box_counts["pos_1"][1] - wide.proof.box_counts["pos_1"][0] > 1.3 * (base[1] - base[0])
    assert wide.proof.inputs.step_errors["e_cmd[0]"] == (-1.0, 1.0)


def test_the_float_round_off_is_proven_in_and_the_float_c_loop_stays_in_that_box(certs):
    """certify --real float: the float step's round-off bound enters the proof as a bounded error of the command and
    the next states; the box is the same or slightly wider, and the float C loop itself (its own step, not the
    double's) from random states of that box stays in it at every sample."""
    from adaptive_of.verify import accuracy, envelope

    d = aof.derive("pendulum")
    errors = accuracy.roundoff(d, "float", envelope(d), boxes=256, points=0, loop_points=0).step_errors()
    assert 0.0 < errors.command[0] < 0.01  # measured 7.4e-4 DAC codes at 2048 boxes
    cert = certify(d, run_check=False, search=False, step_errors=errors)
    assert cert.proof.proven and cert.proof.inputs.step_errors["e_cmd[0]"] == (-errors.command[0], errors.command[0])
    lo, hi = cert.proof.box_counts["pos_1"]
    base = certs("pendulum").proof.box_counts["pos_1"]
    assert lo <= base[0] and base[1] <= hi and hi - lo <= 1.05 * (base[1] - base[0]), (base, (lo, hi))
    dp = cert.proven_sets
    box = run_from_box(dp, dp.at_spec, count=10, t_end=60.0, real="float")
    assert not np.any(box.stopped) and np.all(box.samples == round(60.0 / dp.at_spec.T) + 1)
    assert not box.left, dict(zip(box.names, np.max(box.worst[:, : box.n_set], axis=0), strict=False))
    # the float loop is not the double one: the same starts in double give other worst values
    double = run_from_box(dp, dp.at_spec, count=10, t_end=60.0)
    assert not np.array_equal(box.worst, double.worst)


def test_the_box_check_sees_a_run_that_leaves_the_set(certs):
    """The check against the loop can fail: the same C loop, from states of the proven set shrunk to 0.3 of its
    radii, leaves that smaller set in every run, and the harness reports the sample at which it does."""
    dp = certs("pendulum").proven_sets
    small = replace(dp.at_spec, r=dp.at_spec.r * 0.3)
    box = run_from_box(dp, small, count=10, t_end=20.0)
    assert box.left and np.all(box.first_out >= 1), box.first_out  # inside at the start, out later
    assert np.all(np.max(box.worst[:, : box.n_set], axis=1) > 1.0)


def _actuator(lm, gain: float):
    """The loop model with the plant's command multiplied by ``gain`` (the controller unchanged): a mutated map."""
    f, nu = lm.flow, lm.step.nu
    rhs = ca.substitute(f.rhs, f.p, ca.vertcat(gain * f.p[:nu], f.p[nu:]))
    return replace(lm, flow=TaylorFlow.of(f.x, f.p, rhs, f.order))


def test_a_mutated_map_makes_the_proof_fail(certs):
    """The proof is of the map: the pendulum's loop with an actuator that gives half the command the design
    assumes, or its reverse, is not proven by the call that proves the true map; and, independently of the prover,
    the mutated map iterated point by point (random quantisation errors) from the set's centre goes more than ten
    times beyond the proven set's position range while the true map, with the same errors, stays within it."""
    dp = certs("pendulum").proven_sets
    pr, lm = dp.at_spec, dp.lm
    kw = {"max_boxes": 4000, "start": pr.centre, "crowded": 300}
    assert prove_at(lm, pr.T, pr.theta0, pr.theta_box, dp.held != "", **kw).proven
    rng = np.random.default_rng(3)
    for gain in (0.5, -1.0):
        mut = _actuator(lm, gain)
        assert not prove_at(mut, pr.T, pr.theta0, pr.theta_box, dp.held != "", **kw).proven, gain
    inp = lm.inputs
    u = np.tile(inp.mid, (4000, 1))
    u[:, inp.index("q_enc")] = rng.uniform(0.0, 1.0, (4000, len(inp.index("q_enc"))))
    u[:, inp.index("q_dac")] = rng.uniform(-0.5, 0.5, (4000, len(inp.index("q_dac"))))
    u[:, inp.index("p")] = lm.p0
    ends = {}
    for gain in (1.0, 0.5):
        F = _actuator(lm, gain).function(pr.T)
        xe, th, peak = pr.centre.copy(), pr.theta0.copy(), 0.0
        for k in range(4000):
            xn, thn = F(xe, th, u[k])[:2]
            xe, th = np.asarray(xn).ravel(), np.asarray(thn).ravel()
            peak = max(peak, abs(xe[0]))
            if not np.isfinite(peak):
                break
        ends[gain] = peak
    lo, hi = pr.state_hull
    extent = max(abs(lo[0]), abs(hi[0]))  # counts: the position's range over the proven set
    assert ends[1.0] <= extent and not ends[0.5] <= 10.0 * extent, (ends, extent)


def test_the_declared_range_is_named_as_it_is_checked():
    """A sign with a bound at 0 is checked as strict (the interval walk starts at +-1e-300 so that 1/b keeps its
    sign), and is named so: an estimate sitting at 0 is refused with '< 0' in the message, not '<= 0'."""
    from types import SimpleNamespace

    from adaptive_of.verify.certificate_proof import _declared_text  # noqa: PLC0415 - the message's text

    def info(lower=None, upper=None, sign=None):
        return SimpleNamespace(lower=lower, upper=upper, sign=sign)

    assert _declared_text(info(upper=0.0, sign=-1), "kappa") == "kappa < 0"
    assert _declared_text(info(lower=-1.0, sign=1), "b") == "b > 0"
    assert _declared_text(info(lower=0.5, upper=4.0, sign=1), "m") == "m >= 0.5 and m <= 4"
    assert _declared_text(info(lower=0.0), "k") == "k >= 0"
    assert _declared_text(None, "c") == "c free"


def test_the_horizon_s_bounds_hold_on_the_map_iterated_from_the_set(certs):
    """The estimates' horizon, checked on the map itself (not on the prover's enclosures): the pendulum's map iterated
    point by point with random quantisation errors from 30 random states of the proven set, 400 samples each; at
    every sample the slow coordinates' step is within the proven increment (the per-sample horizon), and the I&I
    estimate's step (theta_hat + beta) and b = theta_hat + beta - th_m within theirs (the telescoped horizon), so
    both sums hold on every run. The checks can fail: b reaches about half its bound (a bound ten times smaller is
    violated), the increment 7 % of its; the I&I step only about 1/1000 of its enclosure (measured: the mean-value
    form of that difference is that loose, which is why the telescoped horizon loses to the per-sample one here)."""
    from adaptive_of.verify.certificate_proof import _refined_increment  # noqa: PLC0415 - its bound checked here

    dp = certs("pendulum").proven_sets
    pr, lm = dp.at_spec, dp.lm
    assert pr.telescoped is not None
    # the increments enclosed again over finer boxes (what gives maglev its hour), aiming at a third of the bound
    refined, _ = _refined_increment(pr.imap, pr.raw, pr.remainder, pr.increment[pr.slow] / 3.0)
    assert np.all(refined < pr.increment[pr.slow]), (refined, pr.increment[pr.slow])
    d_lo, d_hi, b_lo, b_hi = pr.telescoped[:4]
    sel, m_e, inp = np.asarray(pr.slow), pr.V.shape[1], lm.inputs
    F, beta, n_e = lm.function(pr.T), lm._parts.beta, len(lm.names)
    rng = np.random.default_rng(7)
    lo, hi = pr.imap.domain()
    lo, hi = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
    peak = {"inc": 0.0, "d": 0.0, "b": 0.0}
    u = inp.mid.copy()
    u[inp.index("p")] = lm.p0
    u[inp.index("R")] = 0.0

    def coords(xe: np.ndarray, th: np.ndarray) -> np.ndarray:  # the slow coordinates of a state
        return pr.theta0[sel] + (pr.W @ (np.concatenate([xe, th]) - np.concatenate([pr.centre, pr.theta0])))[m_e:]

    for _ in range(30):
        p = lo + (hi - lo) * rng.uniform(size=lo.shape)
        ex = np.asarray(pr.G(p[: pr.imap.ns], pr.r, p[pr.imap.ns :])[1]).ravel()
        k = len(sel) + F.nnz_out(4)  # the extra outputs: increments, estimates in use, error state, command, theta_hat
        xe, th = ex[k : k + n_e], ex[k + n_e + lm.step.nu : k + n_e + lm.step.nu + len(lm.est_names)]
        thm, full = coords(xe, th), th[sel] + np.asarray(beta(xe, u)).ravel()[sel]
        for _ in range(400):
            u[inp.index("q_enc")] = rng.uniform(0.0, 1.0, len(inp.index("q_enc")))
            u[inp.index("q_dac")] = rng.uniform(-0.5, 0.5, len(inp.index("q_dac")))
            xn, thn = (np.asarray(v).ravel() for v in F(xe, th, u)[:2])
            thm_n, full_n = coords(xn, thn), thn[sel] + np.asarray(beta(xn, u)).ravel()[sel]
            inc, dfull, b = thm_n - thm, full_n - full, full_n - thm_n
            assert np.all(np.abs(inc) <= refined), (inc, refined)
            assert np.all((d_lo <= dfull) & (dfull <= d_hi)), (dfull, d_lo, d_hi)
            assert np.all((b_lo <= b) & (b <= b_hi)), (b, b_lo, b_hi)
            peak["inc"] = max(peak["inc"], float(np.max(np.abs(inc) / refined)))
            peak["d"] = max(peak["d"], float(np.max(np.maximum(dfull / d_hi, dfull / d_lo))))
            peak["b"] = max(peak["b"], float(np.max(np.maximum(b / b_hi, b / b_lo))))
            xe, th, thm, full = xn, thn, thm_n, full_n
    print(f"\npendulum: the largest share of each proven bound reached: {peak}")
    assert peak["b"] > 0.1 and peak["inc"] > 0.05, peak
    # the JSON's horizon is these bounds' (the larger of the per-sample and telescoped ones, least over the estimates)
    free = (dp.held == "") & np.isin(np.arange(len(lm.est_names)), sel)
    samples = horizon_samples(pr, dp.theta_start)[free]
    assert certs("pendulum").proof.horizon_s == dp.horizon_s == float(np.min(samples)) * pr.T
