"""Multi-axis loops in the proof: axes that do not act on each other get coordinates of their own, estimates of
every kind are the proof's, and a two-axis loop is proven and checked against its quantised C loop."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from adaptive_of.verify.certificate_check import run_from_box
from adaptive_of.verify.certificate_proof import _coordinates
from adaptive_of.verify.certify import certify

from ..conftest import PROOF_WORK_60S, SPECS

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


def test_a_two_axis_coupled_loop_is_proven_and_its_c_loop_stays_in_the_set():
    """Report Ch. 3's coupled plant on two axes with a 4096-count encoder at 1 kHz: theta_hat and phi_hat are both
    estimates (the proof's first guess once took theta_hat alone, and the map refused its 19 entries for 18: an
    internal error). Proven within the default work budget (before the prover gave a tight coordinate room once
    half its work was spent, it needed 16,832 boxes: more than the 6000), the quantised C loop from 50 random states
    of the set stays in it for 600 s, and the box is within 10 x the error those runs settle to (or 10 counts)."""
    cert = certify(SPECS / "coupled2_target.toml", run_check=False, search=False)
    dp = cert.proven_sets
    assert cert.passed and dp.at_spec.proven, cert.reason
    assert set(dp.lm.est_names) == {"theta_hat_1", "phi_hat_1"}
    assert cert.proof.wall_clock_cap == "" and 0 < cert.proof.work <= PROOF_WORK_60S, cert.proof.work  # the 60 s
    box = run_from_box(dp, dp.at_spec, count=50, t_end=600.0)
    worst = np.max(box.worst[:, : box.n_set], axis=0)
    extent = max(max(abs(a), abs(b)) for a, b in cert.proof.box_counts.values())
    print(f"\ncoupled2_target: worst {dict(zip(box.names, np.round(worst, 4), strict=False))}; box {extent:.4g} "
          f"counts, settled error {box.settled_error_counts:.4g} counts, proof {cert.proof.seconds:.1f} s, "
          f"{cert.proof.work} boxes enclosed")  # fmt: skip
    assert not np.any(box.stopped) and not box.left, dict(zip(box.names, worst, strict=False))
    assert extent <= max(10.0 * box.settled_error_counts, 10.0), (extent, box.settled_error_counts)


def test_a_proof_that_runs_out_of_work_says_a_larger_budget_may_prove_it():
    # the same loop with too small a budget: the verdict names the remedy (a radius that outgrows its bound, as in
    # tests/verify/test_certify_proof.py's loops the proof does not take, does not)
    cert = certify(SPECS / "coupled2_target.toml", run_check=False, search=False, work=300)
    assert not cert.passed and cert.proven_sets.at_spec.exhausted
    assert "out of work" in cert.reason and "a larger work budget may prove it (--work N" in cert.reason
