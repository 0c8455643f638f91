"""The marginal horizon's witness against the proof it brackets and against a second map that replays it.

The witness rolls out the proof's own one-period map (its Taylor plant); the replay here runs the linearised
certificate's map (``certify.loop_map``: the plant by the simulator's RK4 substeps, built separately), so a witness
that leaves only through its own arithmetic, or a proof whose horizon a roll-out beats, fails here.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from adaptive_of import derive
from adaptive_of.verify.certify import certify, loop_map
from adaptive_of.verify.horizon_witness import HorizonWitness, horizon_witness


@pytest.fixture(scope="module")
def certs():
    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = certify(name, run_check=False, search=False, witness=True)
        return cache[name]

    return get


def _replay(name: str, cert, w: HorizonWitness) -> tuple[int, np.ndarray]:
    """The witness's errors through ``loop_map``'s map from its start: the first sample at which a free slow
    coordinate (the proof's W) is out of its box, and the slow coordinates there."""
    dp = cert.proven_sets
    pr, lm = dp.at_spec, dp.lm
    lmap = loop_map(derive(name))
    order = [*lm.names, *lm.est_names]  # the proof's state -> loop_map's (pos, x2, then the step's states in order)
    perm = [order.index(nm) for nm in lmap.names]
    inp = lm.inputs
    idx = [inp.names.index(nm) for nm in w.inputs]
    n = lmap.step.ny
    q_of = [w.inputs.index(f"q_enc[{i}]") for i in range(n)] + [w.inputs.index(f"q_dac[{i}]") for i in range(n)]
    lo, hi = inp.lo[idx], inp.hi[idx]
    N = int(1.05 * w.samples) + 10
    rows = np.where(w.corners, hi, lo)[:, q_of]  # one row a sample, or one for all (constant)
    Q = np.tile(rows.T, (1, N)) if rows.shape[0] == 1 else np.hstack([rows.T, np.tile(rows[-1:].T, (1, N - len(rows)))])
    roll = lmap.phi.mapaccum("replay", N)
    X0 = np.asarray(w.start)[perm]
    Xs = np.asarray(roll(X0, pr.T, Q))
    back = np.argsort(perm)
    Z = pr.W @ (Xs[back] - np.concatenate([pr.centre, pr.theta0])[:, None])
    sel = np.asarray(pr.slow)
    th = pr.theta0[sel][:, None] + Z[pr.V.shape[1] :]
    lo_b, hi_b = pr.theta_box[0][sel][:, None], pr.theta_box[1][sel][:, None]
    out = np.flatnonzero(np.any((th < lo_b) | (th > hi_b), axis=0))
    assert out.size, f"{name}: replayed for {N} samples, the slow coordinates stay in their box"
    return int(out[0]) + 1, th[:, out[0]]


@pytest.mark.parametrize("name", ["pendulum", "ship_heading"])
def test_no_witness_exits_before_the_proven_horizon_and_the_replay_leaves_where_it_says(certs, name):
    cert = certs(name)
    p = cert.proof
    w = p.horizon_witness
    assert w is not None and w.estimate, f"{name}: no exit found in {w.searched_samples} samples"
    assert not w.left_set, f"{name}: the state left the proven set with the estimates in their box"
    assert w.seconds >= p.horizon_s, f"{name}: a roll-out leaves at {w.seconds} s, the proof claims {p.horizon_s} s"
    assert w.seconds <= 3600.0  # both leave within the hour (measured: 317 s, 2843 s)
    k, th = _replay(name, cert, w)
    assert abs(k - w.samples) <= max(3, 1e-3 * w.samples), f"{name}: replayed exit at {k}, witness at {w.samples}"
    # the slow coordinate that leaves is the one named, past the bound named
    pr = cert.proven_sets.at_spec
    sel = list(pr.slow)
    j = sel.index(cert.proven_sets.lm.est_names.index(w.estimate))
    bound = pr.theta_box[1 if w.bound == "upper" else 0][sel[j]]
    assert (th[j] > bound) if w.bound == "upper" else (th[j] < bound)
    assert 0.0 < w.room < abs(w.drift_per_sample) * w.samples  # it crossed the room it names


def test_the_json_carries_the_witness_marked_measured(certs):
    cert = certs("pendulum")
    data = json.loads(json.dumps(cert.as_dict()))
    w = data["proof"]["horizon_witness"]
    assert {"estimate", "bound", "seconds", "samples", "policy", "drift_per_sample"} <= set(w)
    assert data["claims"]["proof.horizon_witness"] == "measured"
    assert "no argument with free quantisation errors proves more than" in cert.text()


def test_within_the_proven_horizon_no_sequence_leaves(certs):
    """A horizon the proof gives is not beaten: rolled out for 1.1 times the proven horizon, no run of either policy
    leaves (the witness searched, found nothing)."""
    dp = certs("pendulum").proven_sets
    w = horizon_witness(dp, horizon_s=1e-3)
    assert w is not None and w.searched_samples >= round(dp.horizon_s / dp.at_spec.T)
    assert w.estimate == "" and w.samples == 0 and w.seconds == float("inf")
    assert w.runs == 2 * 2 * len(dp.at_spec.slow)


def test_a_witness_that_leaves_the_proven_set_fails_the_certificate(monkeypatch):
    # a proof made unsound on purpose (its error modes' radii cut to a twentieth after the prover closed them): the
    # witness's roll-out of the same map must leave that set with the estimates inside, and the verdict must say so
    from adaptive_of.verify import certificate_proof

    real = certificate_proof.prove_design

    def shrunk(*args, **kwargs):
        dp = real(*args, **kwargs)
        pr = dp.at_spec
        r = pr.r.copy()
        n_err = pr.n_real - int(np.sum(dp.held[pr.slow] != ""))
        r[:n_err] *= 0.05
        r[pr.n_real :] *= 0.05
        return replace(dp, at_spec=replace(pr, r=r))

    monkeypatch.setattr(certificate_proof, "prove_design", shrunk)
    cert = certify("pendulum", run_check=False, search=False, witness=True)
    w = cert.proof.horizon_witness
    assert w is not None and w.left_set
    assert not cert.passed and "contradicts the proof" in cert.reason
