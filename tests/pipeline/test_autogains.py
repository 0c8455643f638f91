"""gamma = "auto" and theta_hat = "nominal": the numbers a spec leaves to the tool, checked against the loop."""

import json
import re

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.experiments import tuning

from ..conftest import spec_text


def _scalar_tracking_auto() -> str:
    return spec_text(
        "scalar_tracking",
        {
            "theta_1 = { true = 2.0 }": "theta_1 = { true = 2.0, nominal = 1.5 }",
            "theta_2 = { true = 2.0, upper = 3.0 }": "theta_2 = { true = 2.0, upper = 3.0, nominal = 1.5 }",
            "gamma = [1.0, 1.0]": 'gamma = "auto"',
            "theta_hat = [0.0, 0.0]": 'theta_hat = "nominal"',
        },
    )


def _msd_auto(extra: dict | None = None) -> str:
    return spec_text(
        "mass_spring_damper",
        {
            'm = { true = 2.0, sign = "positive" }': 'm = { true = 2.0, sign = "positive", nominal = 1.6 }',
            'c = { true = 0.5, sign = "positive" }': 'c = { true = 0.5, sign = "positive", nominal = 0.4 }',
            'k = { true = 8.0, sign = "positive" }': 'k = { true = 8.0, sign = "positive", nominal = 6.4 }',
            "gamma = [1.0, 10.0, 1.0]": 'gamma = "auto"',
            "theta_hat = [0.0, 0.0, 1.0]": 'theta_hat = "nominal"',
            **(extra or {}),
        },
    )


def test_nominal_estimates_are_the_nominal_plant_in_the_designs_coordinates_signs_included():
    """The mass on a spring estimates (c, -k, m) (Ch. 4 divided by b = 1/m): the loop's own estimates at t = 0
    (theta_hat + beta, as the run computes them) are the nominal c, -k and m."""
    spec = aof.parse_spec(_msd_auto(), "msd_auto.toml")
    run = aof.simulate(spec, "continuous", 0.01)
    first = [float(run[f"est_{i}"][0]) for i in (1, 2, 3)]
    assert first == pytest.approx([0.4, -6.4, 1.6], rel=1e-12), first
    keys = [a.key for a in spec.auto]
    assert keys == [*(f"design.gamma[{i}]" for i in (1, 2, 3)), *(f"initial.theta_hat[{i}]" for i in (1, 2, 3))]
    assert all(v > 0 for v in spec.design["gamma"])


def test_auto_learning_rates_give_the_adaptation_rate_they_aim_for():
    """Tracking sin t (persistently exciting): the estimate errors of the loop decay at the rate the sizing
    asked for, within a factor of 2 (the first-order picture: s quasi-steady, the estimates' regressors apart)."""
    spec = aof.parse_spec(_scalar_tracking_auto(), "st_auto.toml")
    aimed = float(re.search(r"rate ([0-9.e+-]+)/s", spec.auto[0].why).group(1))
    run = aof.simulate(spec, "continuous", 40.0)
    t, w = run["t"], 2 * np.pi
    starts = np.arange(0.0, 5 * w, w)
    for k, true in run.truth.items():
        e = np.abs(run[k] - true)
        env = np.array([np.max(e[(t >= a) & (t < a + w)]) for a in starts])  # the envelope period by period
        measured = -np.polyfit(starts + w / 2, np.log(env), 1)[0]
        assert aimed / 2 <= measured <= 2 * aimed, (k, measured, aimed)


def test_the_choices_are_stated_in_derive_and_derivation_md(cli, tmp_path):
    path = tmp_path / "msd_auto.toml"
    path.write_text(_msd_auto())
    rc, out, err = cli("derive", str(path), "--report", str(tmp_path / "d.md"), "--json")
    assert rc == 0, err
    chosen = {c["key"]: c for c in json.loads(out)["chosen"]}
    assert chosen["initial.theta_hat[2]"]["how"].startswith("nominal: -k = -6.4")
    md = (tmp_path / "d.md").read_text()
    assert "## Numbers the tool chose" in md and "`design.gamma[3]`" in md and "rate" in md


def test_an_unknown_without_a_nominal_value_is_refused_naming_it(cli, tmp_path):
    path = tmp_path / "no_nominal.toml"
    path.write_text(
        _msd_auto({'k = { true = 8.0, sign = "positive", nominal = 6.4 }': 'k = { true = 8.0, sign = "positive" }'})
    )
    rc, out, err = cli("derive", str(path))
    assert rc == 2 and "unknowns.k.nominal" in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("name", ["pendulum", "mass_spring_damper"])
def test_built_ins_with_auto_numbers_still_meet_their_requirements(name):
    """The shipped spec with gamma = "auto" and theta_hat = "nominal" (nominal: 0.8 of the truth where the bounds
    give none, else their middle): its C loop still meets its requirements (docs/guide/tuning.md has all of them)."""
    if name == "mass_spring_damper":
        text = _msd_auto()
    else:
        theta_2 = "theta_2 = { true = -0.2, upper = 0.5"
        auto = {
            "gamma = [2.0, 0.5]": 'gamma = "auto"',
            "theta_hat = [10.0, 0.0]": 'theta_hat = "nominal"',
            f"{theta_2} }}": f"{theta_2}, nominal = -0.16 }}",
        }
        text = spec_text(name, auto)
    d = aof.derive(aof.parse_spec(text, f"{name}_auto.toml"))
    assert d.spec.auto
    s = aof.simulate(d, "c").summary().as_dict()
    assert s["requirements"] and all(r["status"] == "holds" for r in s["requirements"]), s["requirements"]


def test_tune_searches_decades_around_the_auto_values_and_rewrites_auto():
    spec = aof.parse_spec(_msd_auto(), "msd_auto.toml")
    names = tuning._tunable(spec)
    span = tuning._span(spec, names)
    by = {tuning._key(k, i): w for (k, i, _), w in zip(names, span, strict=True)}
    assert by["design.gamma[2]"] == pytest.approx(3 * np.log(10)) and by["design.alpha"] == pytest.approx(np.log(100))
    text = _msd_auto()
    before = {"alpha": 2.0, "eta": 10.0, "lambda": 30.0, "gamma": list(spec.design["gamma"])}
    after = dict(before, gamma=[2 * g for g in before["gamma"]])
    out = tuning.tuned_toml(text, after, before, {a.key for a in spec.auto})
    line = next(ln for ln in out.splitlines() if ln.startswith("gamma ="))
    assert line.startswith(f"gamma = [{2 * before['gamma'][0]!r}") and 'was "auto" = [' in line
    assert aof.parse_spec(out, "tuned.toml").design["gamma"] == tuple(after["gamma"])
