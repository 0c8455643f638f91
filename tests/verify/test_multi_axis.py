"""Multi-axis loops in the proof: axes that do not act on each other get coordinates of their own, estimates of
every kind are the proof's, the two-axis built-in is proven (its C loop against the set: test_certify_proof.py), and
the prover gives room once its cuts stall."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from adaptive_of.proof import invariance
from adaptive_of.verify.certificate_proof import _coordinates, prove_at
from adaptive_of.verify.certify import certify

T = 1e-3


def _axis(loop_poles: list[float], w: float = 6.0) -> np.ndarray:
    """One axis' one-period map: a reference filter (s + w)^3 driving a third-order error loop, the position in
    counts (1e5 per unit): the filter's triple pole is a Jordan block the eigensolver splits by about 1e-6."""
    p = np.poly(loop_poles)
    Ac = np.zeros((6, 6))
    Ac[:3, :3] = [[0, 1, 0], [0, 0, 1], [-(w**3), -3 * w**2, -3 * w]]
    Ac[3:, 3:] = [[0, 1, 0], [0, 0, 1], [-p[3], -p[2], -p[1]]]
    Ac[5, :3] = [w**3, 3 * w**2, 3 * w]
    D = np.diag([1.0, 1.0, 1.0, 1e5, 1.0, 1.0])
    return D @ sla.expm(Ac * T) @ np.linalg.inv(D)


def _two_axes(with_estimates: bool) -> tuple[np.ndarray, ...]:
    """Two axes, their states interleaved (as a step orders x1[1], x1[2], ...), with an estimate each or none."""
    A = np.zeros((12, 12))
    A[0::2, 0::2], A[1::2, 1::2] = _axis([-1.5, -5.0, -15.0]), _axis([-1.3, -5.0, -16.0])
    n_th = 2 if with_estimates else 0
    A_th, Tx, Tth = np.zeros((12, n_th)), np.zeros((n_th, 12)), np.eye(n_th)
    if with_estimates:  # each estimate read by its own axis' loop, and moved by its own axis' error
        for k in range(2):
            A_th[10 + k, k], Tx[k, 6 + k] = 1e-3, -1e-9
    return A, A_th, Tx, Tth


def test_two_axes_that_do_not_act_on_each_other_get_contracting_coordinates_of_their_own():
    A, A_th, Tx, Tth = _two_axes(False)
    V_s, V_m, W, reals, discs, M_s, rho, sel = _coordinates(A, A_th, Tx, Tth, T)
    assert V_m.shape[1] == 0 and V_s.shape == (12, 12)
    axis = np.arange(12) % 2
    for j in range(V_s.shape[1]):  # each coordinate lives on one axis' states
        assert len(set(axis[np.abs(V_s[:, j]) > 0.0])) == 1
    # the linear map in those coordinates, computed afresh: every row's block norm below 1 (the set can contract);
    # one cluster mixing both axes' filter poles gave 1.23
    in_coords = np.linalg.solve(V_s, A @ V_s)
    assert np.max(np.sum(np.abs(in_coords), axis=1)) < 1.0
    assert np.allclose(W @ V_s, np.eye(12), atol=1e-6)


def test_the_slow_coordinates_of_decoupled_axes_are_their_own_estimates_and_span_the_slow_subspace():
    A, A_th, Tx, Tth = _two_axes(True)
    M = np.block([[A, A_th], [Tx, Tth]])
    V_s, V_m, W, reals, discs, M_s, rho, sel = _coordinates(A, A_th, Tx, Tth, T)
    assert sel.tolist() == [0, 1] and V_m.shape == (14, 2)
    assert np.allclose(V_m[12 + sel], np.eye(2))  # parameterised by the estimates themselves
    # invariant: M V_m lies in V_m's span
    resid = M @ V_m - V_m @ np.linalg.lstsq(V_m, M @ V_m, rcond=None)[0]
    assert np.max(np.abs(resid)) < 1e-9 * np.max(np.abs(M @ V_m))
    assert np.allclose(W @ np.hstack([V_s, V_m]), np.eye(14), atol=1e-6)
    in_coords = np.linalg.solve(np.hstack([V_s, V_m]), M @ V_s)[: V_s.shape[1]]
    assert np.max(np.sum(np.abs(in_coords), axis=1)) < 1.0


@pytest.fixture(scope="module")
def at_spec():
    return certify("coupled2", run_check=False, search=False)


def test_the_two_axis_built_in_takes_every_estimate_and_each_axis_position(at_spec):
    """coupled2 (report Ch. 3's coupled plant on two axes, a 4096-count encoder, 1 kHz): theta_hat and phi_hat are
    both estimates (the proof's first guess once took theta_hat alone, and the map refused its 19 entries for 18:
    an internal error), and the box names each axis' position. Its C loop against the set, its periods against
    the measured onset and its box against the settled error: tests/verify/test_certify_proof.py (PROVEN)."""
    cert = at_spec
    dp = cert.proven_sets
    assert cert.passed and dp.at_spec.proven, cert.reason
    assert set(dp.lm.est_names) == {"theta_hat_1", "phi_hat_1"}
    assert set(cert.proof.box_counts) == {"pos_1", "pos_2"}


def test_a_tight_coordinate_whose_cuts_stall_gets_room_and_the_proof_needs_far_fewer_boxes(at_spec, monkeypatch):
    """coupled2's set at 1 kHz: a disc whose enclosure stays 0.2 % above its radius while its boxes are cut round
    after round (its drive, not the boxes' size) got room only once half the work budget was spent; with room once
    the cuts stall, the same loop is proven with less than half the boxes (the certificate's set, so made, is
    checked against the C loop in test_certify_proof; a second-order re-check in Arb takes about 2 s a box here)."""
    dp = at_spec.proven_sets
    pr = dp.at_spec

    def proof():
        return prove_at(dp.lm, pr.T, pr.theta0, pr.theta_box, dp.held != "", start=pr.centre)

    with_rule = proof()
    monkeypatch.setattr(invariance, "STALL_ROUNDS", 10**6)  # cuts never stall: the rule off
    without = proof()
    print(f"\ncoupled2 at 1 kHz: {with_rule.work} boxes enclosed with room once the cuts stall, {without.work} without")
    assert with_rule.proven and without.proven
    assert with_rule.work < 0.5 * without.work, (with_rule.work, without.work)


def test_cuts_stall_when_a_failing_coordinate_s_excess_shrinks_by_less_than_a_fifth_over_three_rounds():
    bound = np.array([1.0, 1.0])
    slow = [np.array([1.0030, 0.9]), np.array([1.0029, 0.9]), np.array([1.0028, 0.9]), np.array([1.0027, 0.9])]
    assert invariance._stalled(slow, bound).tolist() == [True, False]
    assert not np.any(invariance._stalled(slow[:3], bound))  # three rounds at these radii: too soon to tell
    halving = [np.array([1.0 + 0.003 / 2**k, 0.9]) for k in range(4)]
    assert not np.any(invariance._stalled(halving, bound))  # the cuts are working
    steady = [np.array([1.00695, 0.9]), np.array([1.0047, 0.9]), np.array([1.0040, 0.9]), np.array([1.0037, 0.9])]
    assert not np.any(invariance._stalled(steady, bound))  # 47 % off in three rounds (the projected pendulum's)
    passed = [*slow[:3], np.array([0.999, 0.9])]
    assert not np.any(invariance._stalled(passed, bound))  # no coordinate fails any more


def test_a_proof_that_runs_out_of_work_says_a_larger_budget_may_prove_it():
    # the same loop with too small a budget: the verdict names the remedy (a radius that outgrows its bound, as in
    # tests/verify/test_certify_proof.py's loops the proof does not take, does not)
    cert = certify("coupled2", run_check=False, search=False, work=300)
    assert not cert.passed and cert.proven_sets.at_spec.exhausted
    assert "out of work" in cert.reason and "a larger work budget may prove it (--work N" in cert.reason
