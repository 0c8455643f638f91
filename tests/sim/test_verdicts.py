"""The main job's verdict agrees with the loop (issue 29): each defect measured, against the loop's own samples."""

import dataclasses
import json
import math

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.pipeline.steps import verdict
from adaptive_of.plants import claims as helpers
from adaptive_of.sim import CertificateCheck, RequirementResult, runs
from adaptive_of.sim.summary import certificate_claim
from adaptive_of.sim.trajectory import Trajectory
from adaptive_of.verify.certificate_parts import EstimateBox, Region, TrackedDetails
from adaptive_of.verify.certify import Certificate

from ..conftest import spec_text

pytestmark = pytest.mark.filterwarnings("ignore:Port .* is already in use")


def _sitting(cert: CertificateCheck, cpu: float = 1.0e4, at: float = 0.1) -> Trajectory:
    """A quantised set-point run sitting exactly at its set-point ``at`` (x1 in m, ``cpu`` counts per m)."""
    t = np.linspace(0.0, 4.0, 401)
    x1 = np.full_like(t, at)
    cols = {"t": t, "counts": np.floor(x1 * cpu), "x1": x1, "x2": np.zeros_like(t), "u": np.zeros_like(t),
            "r1": np.full_like(t, at), "r2": np.zeros_like(t), "V": np.zeros_like(t)}  # fmt: skip
    return Trajectory("sitting", "c", cols, {}, 100.0, True, ("m", "m/s", "bar"), counts_per_unit=cpu,
                      certificate=cert)  # fmt: skip


def test_the_certified_bounds_are_measured_from_the_operating_point_once():
    """A 0.1 m set-point at 1e4 counts/m sitting at 0 counts of error: the certificate's operating point is the
    absolute 1000 counts (r1 is a state of the law, not tracked in counts), so the deviation is 0, not 1000."""
    cert = CertificateCheck({"position_counts": 2.29, "velocity": 1e-3, "command": 0.1}, (1000.0,), (0.0,), (0.0,))
    claim = certificate_claim(_sitting(cert))
    assert claim.status == "holds" and "position_counts 0 / 2.29" in claim.value, claim


def test_an_infinite_or_absent_bound_is_no_claim_and_the_report_prints_it():
    inf = math.inf
    infinite = CertificateCheck({"position_counts": inf, "velocity": inf, "command": inf}, (1000.0,), (0.0,), (0.0,))
    claim = certificate_claim(_sitting(infinite))
    assert claim.status == "not applicable" and "no finite certified bound" in claim.value
    part = dataclasses.replace(infinite, bounds={"position_counts": 2.0, "velocity": inf, "command": None})
    claim = certificate_claim(_sitting(part))
    assert claim.status == "holds" and "velocity 0 / inf (not applicable)" in claim.value, claim
    box = EstimateBox({"theta_hat_1": (0.0, inf)}, made_from="x")
    cert = Certificate("d", 0.001, inf, inf, dict(infinite.bounds), Region("local", {}, velocity_unit="m/s"), box,
                       (), {}, "m", 0.0, False, "r")  # fmt: skip
    text = cert.markdown()
    assert "position inf counts" in text and "certified up to **inf s**" in text


def test_the_trend_rule_contradicts_only_a_growing_error():
    t = np.linspace(0.0, 40.0, 4001)
    flat = 5.0 + np.abs(np.sin(3 * t))
    growing = flat * np.exp(0.02 * t)
    falling_v = np.exp(-0.05 * t)
    flat_v = np.ones_like(t)
    assert helpers.asymptotic("c", t, flat, 2.0, "counts", "v", False).status == "not yet met"
    assert helpers.asymptotic("c", t, growing, 2.0, "counts", "v", False, flat_v).status == "fails"
    # a transient that swings back while the Lyapunov function keeps falling is on its way
    assert helpers.asymptotic("c", t, growing, 2.0, "counts", "v", False, falling_v).status == "not yet met"
    shrinking = flat * np.exp(-0.05 * t)
    text = helpers.asymptotic("c", t, shrinking, 2.0, "counts", "v", False).value
    # the rate it shrinks at, measured over the quarters (10 s each): exp(-0.05 * 10) a quarter
    rate = float(text.split("shrinking at ")[1].split("/s")[0])
    assert rate == pytest.approx(0.05, rel=0.05) and "would have met it by the run's end" in text


def _pendulum(tmp_path, extra: str, name: str = "p.toml", replace: dict | None = None) -> str:
    path = tmp_path / name
    path.write_text(spec_text("pendulum", replace) + extra)
    return str(path)


def _every_sample(d: aof.Derivation, t_end: float) -> dict[str, np.ndarray]:
    """The C loop's every sample, as columns of the plant (an independent read of the loop: no monitor)."""
    from adaptive_of.codegen.step import build_step

    raw, _ = runs.run_c(runs.c_program(d.design), t_end, 1)
    return runs._loop_columns(d.design, build_step(d.design), raw)


def test_settling_is_measured_on_every_sample_whatever_the_run_length(tmp_path):
    """5 s (every sample kept) and 170 s (one row in 7 kept) give the same settling time, to the sample, and it is
    the one every sample of the loop gives."""
    d = aof.derive(_pendulum(tmp_path, "\n[requirements]\nsettling_time = 3.0\nposition_band_counts = 2\n"))
    short, long = (aof.simulate(d, "c", t) for t in (5.0, 170.0))
    assert long.every == 7 and short.every == 1
    got = [
        next(r for r in tr.summary().as_dict()["requirements"] if r["requirement"] == "settling_time")
        for tr in (short, long)
    ]
    cols = _every_sample(d, 5.0)
    err = np.abs(cols["counts"] - np.floor(cols["r1"] * d.spec.target.counts_per_position_unit)
                 if "r1" in cols else cols["counts"])  # fmt: skip
    first_in = float(cols["t"][np.nonzero(err > 2)[0][-1] + 1])
    assert got[0]["measured"] == got[1]["measured"] == first_in, (got, first_in)
    assert round(first_in * 1000) % 7 != 0  # a sample the kept rows of the long run do not hold


def test_settling_at_40_khz_is_the_same_sample_for_1_s_and_20_s():
    """The HDD voice coil of tests/specs/literature, held to 1 count (2 nm): 1 s (every 2nd row kept) and 20 s
    (every 33rd) give the settling time every sample of the loop gives, on a sample the 20 s rows do not hold."""
    from ..plants.test_literature import LITERATURE

    text = (LITERATURE / "hdd_voice_coil.toml").read_text().replace("position_band = 2.0e-8", "position_band = 2.0e-9")
    d = aof.derive(aof.parse_spec(text, "hdd_1_count.toml"))
    runs_ = [aof.simulate(d, "c", t) for t in (1.0, 20.0)]
    assert [r.every for r in runs_] == [2, 33]
    got = [next(q for q in r.summary().as_dict()["requirements"] if q["requirement"] == "settling_time") for r in runs_]
    cols = _every_sample(d, 0.05)
    err = np.abs(cols["counts"] - np.floor(cols["r1"] * 5.0e8))
    last_out = int(np.nonzero(err > 1.0)[0][-1])
    assert got[0]["measured"] == got[1]["measured"] == float(cols["t"][last_out + 1]), (got, cols["t"][last_out + 1])
    assert (last_out + 1) % 33 != 0 and got[1]["status"] == "holds"


@pytest.mark.parametrize(
    ("reference", "x2_0", "status"),
    [
        ('kind = "step"\nvalue = 0.01\norder = 3\nbandwidth = 4.0', "0.0", "holds"),
        ('kind = "step"\nvalue = 0.01\norder = 3\nbandwidth = 4.0', "0.1", "fails"),  # launched past it
        ('kind = "expression"\nr1 = "0.01*(1 - exp(-3*t))"', "0.1", "fails"),  # still moving: a set-point
    ],
)
def test_overshoot_of_a_step_is_measured_on_a_short_run(tmp_path, reference, x2_0, status):
    """A 0.01 m step of the mass on a spring, 5 s: a set-point (kind = "step", or an expression that settles
    relative to its own range), its overshoot measured on the encoder's counts of every sample; launched at
    0.1 m/s the mass overshoots its 5 % and the requirement fails."""
    text = spec_text("mass_spring_damper", {"x1 = 0.05 ": "x1 = 0.0 ", "x2 = 0.0\n": f"x2 = {x2_0}\n"}) + (
        f"\n[reference]\n{reference}\n\n[requirements]\novershoot = 5.0\n"
    )
    path = tmp_path / "msd_step.toml"
    path.write_text(text)
    d = aof.derive(str(path))
    over = aof.simulate(d, "c", 5.0).summary().as_dict()["requirements"][0]
    cols = _every_sample(d, 5.0)
    goal = 0.01e5 if "step" in reference else float(cols["r1"][-1] * 1e5)
    by_hand = 100.0 * max(float(np.max(cols["counts"])) - goal, 0.0) / goal
    assert over["measured"] == pytest.approx(by_hand, rel=1e-12, abs=1e-12) and over["status"] == status, over


@pytest.mark.parametrize("scale", [1e-9, 1.0, 1e6])
def test_a_settling_expression_is_a_set_point_in_any_unit_and_a_sine_never(scale):
    """The set-point test is relative to the reference's own range: the same shapes in nm or in km agree."""
    from adaptive_of.sim.requirements import _reference_settles

    t = np.linspace(0.0, 5.0, 5001)
    assert _reference_settles(scale * (1 - np.exp(-3 * t)), t)[0]
    assert not _reference_settles(scale * (1 - np.exp(-0.5 * t)), t)[0]  # 8 % of its range left to go
    assert not _reference_settles(scale * np.sin(t), t)[0]


def test_excitation_is_judged_on_what_the_controller_reads():
    """A quantised loop whose counter stands still: whatever the true position does inside its count, the
    controller's regressors are constant, so the estimates' convergence claim is not applicable."""
    d = aof.derive("pendulum")
    from adaptive_of.codegen.step import build_step

    step = build_step(d.design)
    t = np.linspace(0.0, 10.0, 1001)
    cols = {"t": t, "x1": 0.3 + 0.2 * np.sin(3 * t), "counts": np.full_like(t, 195.0), "u": 50 * np.sin(3 * t)}
    for name in step.state_names:
        cols[f"xc_{name}"] = np.full_like(t, 0.1)
    pe = runs.excitation(d.design, cols, step)
    assert pe["measure"] < 1e-6 * pe["threshold"] and "encoder's counts" in pe["signals"], pe
    truth = runs.excitation(d.design, {k: v for k, v in cols.items() if k != "counts"}, None)
    assert truth["measure"] > truth["threshold"]  # the true position would have called it exciting


def test_counts_per_rev_1_on_the_pendulum_is_refused_with_the_number(cli, tmp_path):
    path = _pendulum(tmp_path, "", replace={"counts_per_rev = 4096": "counts_per_rev = 1"})
    rc, out, err = cli("simulate", path, "--out", str(tmp_path / "o"), "--mode", "c")
    assert rc == 2 and "target.counts_per_rev" in err and "0.0477 counts" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("old", "new", "key", "fragment"),
    [
        ("dac_max = 32767", "dac_max = 4", "target.dac_max", "0.491 of one DAC code"),
        ("u_max = 8.0 ", "u_max = 0.5 ", "target.u_max", "beyond the actuator's u_max 0.5"),
    ],
)
def test_a_dac_that_cannot_hold_the_set_point_is_refused(tmp_path, old, new, key, fragment):
    """The maglev ball hangs on 0.981 A^2 (g a^2 / (k/m)): a DAC of 2 A^2 a code rounds it to nothing."""
    with pytest.raises(aof.SpecError, match=key) as info:
        aof.parse_spec(spec_text("maglev", {old: new}), "coarse.toml")
    assert fragment in str(info.value) and "0.981" in str(info.value)


def test_a_slow_estimate_of_an_excited_tracking_loop_is_not_yet_met_and_the_run_exits_0(cli, tmp_path):
    """The pendulum tracking a sine with learning rates 1e5 times too small: the regressors are exciting, the
    estimates barely move, the tracking meets its band; the asymptotic claim is not contradicted."""
    slow = {"gamma = [2.0, 0.5]": "gamma = [2.0e-5, 5.0e-6]", "theta_hat = [10.0, 0.0]": "theta_hat = [18.0, 0.0]"}
    reference = '\n[reference]\nkind = "expression"\nr1 = "0.5*sin(3*t)"\n'
    path = _pendulum(tmp_path, reference + "\n[requirements]\nposition_band_counts = 60\n", replace=slow)
    rc, out, err = cli("simulate", path, "--out", str(tmp_path / "o"), "--mode", "c", "--t-end", "20")
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    pe = next(c for c in s["claims"] if "persistent excitation" in c["claim"])
    assert s["excitation"]["measure"] > s["excitation"]["threshold"]
    assert pe["status"] == "not yet met" and "largest final relative error" in pe["value"], pe
    assert rc == 0, err
    rc, out, err = cli("simulate", path, "--out", str(tmp_path / "o2"), "--mode", "c", "--t-end", "20", "--strict")
    assert rc == 1 and "not yet met (--strict)" in err


def test_run_with_an_uncertified_loop_exits_1_naming_the_requirement_not_3(cli, tmp_path, monkeypatch):
    """A certificate with infinite bounds (what certify gives a loop whose linearisation does not settle) goes
    into derivation.md and the runs as not applicable; the run fails on the requirement it misses."""
    from adaptive_of.verify import certify as certify_module

    def uncertified(d, **kwargs):
        return certify_module.Certificate(
            d.spec.name, 0.001, math.inf, math.inf, {"position_counts": math.inf, "velocity": math.inf,
            "command": math.inf}, Region("local", {"pos_1": 0.0}, velocity_unit="rad/s"),
            EstimateBox({"theta_hat_1": (0.0, math.inf)}, made_from="the test"), (), {}, "none", 0.0, False,
            "a quantisation bound is infinite (the linearised loop does not settle)",
            TrackedDetails(None, (0.0,), (0.0,)))  # fmt: skip

    monkeypatch.setattr(certify_module, "certify", uncertified)
    path = _pendulum(tmp_path, "\n[requirements]\nposition_band_counts = 0.5\nsettling_time = 0.5\n")
    rc, out, err = cli("run", path, "--out", str(tmp_path / "o"), "--t-end", "2")
    assert rc == 1, err
    assert "position_band_counts 0.5 counts, measured" in err and "internal error" not in err
    md = (tmp_path / "o" / "derivation.md").read_text()
    assert "position inf counts" in md
    s = json.loads((tmp_path / "o" / "simulation" / "c" / "summary.json").read_text())
    cert = next(c for c in s["claims"] if "certified bounds" in c["claim"])
    assert cert["status"] == "not applicable"


def test_a_loop_that_meets_its_requirements_exits_0_and_verdicts_name_what_fails():
    """The verdict line: only failed requirements, divergence and contradicted claims; not applicable never."""
    base = dataclasses.replace(aof.simulate("scalar_stabilization", t_end=0.1).summary(), requirements=(), claims=())
    assert not base.diverged and verdict(base) is None
    na = dataclasses.replace(base, requirements=(RequirementResult("overshoot", 5.0, "%", None, "not applicable", ""),))
    assert verdict(na) is None
    pending = dataclasses.replace(base, claims=(aof.Claim("c", False, "", "not yet met"),))
    assert verdict(pending) is None and "not yet met" in verdict(pending, strict=True)
    failed = dataclasses.replace(base, requirements=(RequirementResult("position_band", 0.001, "m", 0.0042, "fails",
                                                                       ""),))  # fmt: skip
    assert verdict(failed) == "1 requirement(s) not met: position_band 0.001 m, measured 0.0042 m"


def test_the_quadrotor_s_certified_bounds_are_met_on_its_own_c_loop_and_a_tighter_one_is_contradicted():
    """Issue 31's quadrotor holding 1 m at 1000 counts/m (the set-point subtracted twice made its run exit 1):
    the operating point, computed here by hand, is the absolute set-point, 1000 counts, and the thrust that holds
    it, m g + w r; the C loop's last quarter is within bounds of the size certify gives, and a position bound below
    the one count the loop sits off is contradicted (the settled loop no longer shrinks)."""
    from ..plants.test_one_sided import _quad

    d = aof.derive(aof.parse_spec(_quad(setpoint=1.0)))
    hold = 0.7 * 9.81 + 0.05 * 1.0  # N: the true m g + w r at r = 1 m
    check = CertificateCheck({"position_counts": 2.76, "velocity": 0.0198, "command": 0.208}, (1000.0,), (0.0,),
                             (hold,), pos_relative_to_r1=False, certified=True)  # fmt: skip
    s = aof.simulate(d, "c", 20.0, certificate=check).summary()
    claim = next(c for c in s.claims if "certified bounds" in c.claim)
    assert claim.status == "holds" and verdict(s) is None, claim
    pos = float(claim.value.split("position_counts ")[1].split(" /")[0])
    assert 0.0 < pos <= 2.76  # within a few counts of 1000, not 1000 counts off
    tight = dataclasses.replace(check, bounds={**check.bounds, "position_counts": 0.5})
    s = aof.simulate(d, "c", 20.0, certificate=tight).summary()
    claim = next(c for c in s.claims if "certified bounds" in c.claim)
    assert claim.status == "fails" and "beyond: position_counts" in claim.value, claim
    assert "1 claim(s) contradicted" in verdict(s)


def test_sign_changes_within_the_encoder_s_ripple_are_no_oscillation_and_beyond_it_are():
    """The rotor at 30000 counts/s: 19 sign changes of x2 - r2 while it stays within 0.074 counts/s (0.0002 % of
    the speed) are the encoder's ripple; the same 19 with 400 counts/s of error (1.3 %) are an oscillation."""
    ripple = helpers.velocity_step_claims("r", 1.2e-4, 19, 0.074, "counts/s", speed=30000.0)[0]
    assert ripple.holds and "the encoder's ripple, not an oscillation" in ripple.value, ripple
    wobble = helpers.velocity_step_claims("r", 1.2e-4, 19, 400.0, "counts/s", speed=30000.0)[0]
    assert not wobble.holds and "oscillating" in wobble.value, wobble
    overshot = helpers.velocity_step_claims("r", 0.02, 0, 0.074, "counts/s", speed=30000.0)[0]
    assert not overshot.holds and "limit 0.5 %" in overshot.value


def test_a_settled_set_point_excites_nothing_whatever_the_run_length():
    """The MEMS comb drive of tests/specs/literature settles on its 2 um step within 0.6 ms: over the last quarter
    of a 0.05 s run and of a 1 s run alike its regressors stand still, so the estimates' claim is not applicable in
    both (a window of one second held the whole 0.05 s run, transient included, and called it exciting)."""
    from ..plants.test_literature import LITERATURE

    d = aof.derive(str(LITERATURE / "mems_comb_drive.toml"))
    for t_end in (0.05, 1.0):
        s = aof.simulate(d, "c", t_end).summary().as_dict()
        pe = next(c for c in s["claims"] if "persistent excitation" in c["claim"])
        assert pe["status"] == "not applicable", (t_end, pe)
        assert s["excitation"]["window_s"] == pytest.approx(0.25 * t_end, rel=0.01)
        assert s["excitation"]["measure"] < 1e-2 * s["excitation"]["threshold"], s["excitation"]
