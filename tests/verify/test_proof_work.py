"""The certificate's proof decides on counts (boxes enclosed), not on the wall clock: the same certificate on a loaded
machine as on a quiet one, and the outer wall-clock cap, when it stops a proof, said so."""

from __future__ import annotations

import json
import time
import types

import numpy as np
import pytest

import adaptive_of.proof.invariance as invariance
import adaptive_of.verify.certificate_proof as certificate_proof
from adaptive_of import certify, derive
from adaptive_of.cli import main, parser
from adaptive_of.proof import WallClockCap
from tests.proof.test_invariance import _toy

NAME = "mass_spring_damper"  # a proof with a tightening, a refinement and a period search, in seconds
SLOWER = 60.0  # the loaded machine: every interval of the proof's clock this many times longer


def _slow_clock(factor: float) -> types.SimpleNamespace:
    """A ``time`` module whose perf_counter runs ``factor`` times faster than the real one: every proof, tightening
    and search step looks ``factor`` times slower, as on a loaded machine (without loading the real one)."""
    t0 = time.perf_counter()
    return types.SimpleNamespace(perf_counter=lambda: t0 + factor * (time.perf_counter() - t0))


def _without_seconds(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _without_seconds(v) for k, v in obj.items() if k != "seconds"}
    if isinstance(obj, list):
        return [_without_seconds(v) for v in obj]
    return obj


def _json(cert) -> str:
    return json.dumps(_without_seconds(json.loads(json.dumps(cert.as_dict()))), sort_keys=True)


@pytest.fixture(scope="module")
def derivation():
    return derive(NAME)


def test_the_certificate_is_the_same_on_a_loaded_machine(derivation, monkeypatch):
    """certify's JSON, its seconds fields aside, byte for byte the same with the proof's clock slowed 60-fold (the
    wall-clock budgets of before stopped the tightening and the period search there: a different box and period)."""
    quiet = certify(derivation, run_check=False)
    for module in (invariance, certificate_proof):
        monkeypatch.setattr(module, "time", _slow_clock(SLOWER))
    loaded = certify(derivation, run_check=False)
    assert quiet.proof.proven and quiet.proof.periods_proven[1:], quiet.proof  # the search ran
    assert quiet.proof.wall_clock_cap == "" and loaded.proof.wall_clock_cap == ""
    assert loaded.proof.seconds > 5.0 * quiet.proof.seconds  # the clock the proof saw was slower
    assert _json(loaded) == _json(quiet)


def test_the_wall_clock_cap_when_hit_is_reported(derivation):
    """A cap the proof reaches: its stop is in the certificate as such (the proof at the spec's period finished in
    its first round, so it is proven; the period search the cap stopped is said to be load-dependent)."""
    cert = certify(derivation, run_check=False, budget_s=1e-9)
    why = cert.proof.wall_clock_cap
    assert why.startswith("stopped by the wall-clock cap at 1e-09 s"), why
    assert cert.as_dict()["proof"]["wall_clock_cap"] == why and why in cert.text()


def test_a_proof_stops_at_its_work_budget_and_at_the_cap():
    """prove() on a map it proves in more than one round: stopped by its work budget, then by a spent cap, each
    with its own reason; unstopped, proven."""
    args = (np.array([0.6, 1.2]), np.array([600.0, 1200.0]), {2: 8})
    kw = {"contraction": np.array([0.8, 0.9]), "max_rounds": 40}
    full = invariance.prove(_toy(0.9, 0.8), *args, **kw)
    assert full.proven and full.rounds > 1 and full.work > 8
    short = invariance.prove(_toy(0.9, 0.8), *args, **kw, max_work=8)
    assert not short.proven and short.why.startswith("out of work") and short.work >= 8
    cap = WallClockCap(0.0)
    capped = invariance.prove(_toy(0.9, 0.8), *args, **kw, cap=cap)
    assert not capped.proven and capped.why == cap.why and cap.tripped


@pytest.mark.parametrize(
    "flags, word",
    [(["--work", "0"], "--work"), (["--work", "1.5"], "--work"), (["--cap-s", "-1"], "--cap-s"),
     (["--cap-s", "nan"], "--cap-s"), (["--cap-s", "soon"], "--cap-s")],
)  # fmt: skip
def test_a_bad_work_budget_or_cap_is_a_one_line_error(flags, word, capsys):
    assert main(["certify", NAME, *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err and "Traceback" not in err, err
    with pytest.raises(ValueError, match="work"):
        certify(NAME, work=0)
    with pytest.raises(ValueError, match="budget_s"):
        certify(NAME, budget_s=float("nan"))


def test_the_cli_defaults_are_the_librarys():
    sub = next(a for a in parser()._actions if a.dest == "command").choices["certify"]
    defaults = {a.dest: a.default for a in sub._actions}
    assert int(defaults["work"]) == certificate_proof.WORK
    assert float(defaults["cap_s"]) == certificate_proof.CAP_S
