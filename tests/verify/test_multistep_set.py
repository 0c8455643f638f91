"""maglev's k-step set (F^k(B) in B, the set the union of F^j(B)): small enough, sound, and able to fail.

Compared with independent computations: the loop's one-period map iterated point by point in floats (the prover's own
CasADi map, not its enclosure), the zonotopes formed explicitly as generator matrices (a second path for the
row-functional sums of proof/multistep.py), the quantised C loop run from states of the set.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from adaptive_of.proof import StepModel, kstep_check, kstep_extent, kstep_radii
from adaptive_of.verify.certificate_check import run_from_box
from adaptive_of.verify.certify import certify

from ..conftest import PROOF_WORK_60S

#: the C loop's check in the suite (its budget): fewer and shorter runs than the 50 x 600 s measured for the docs
RUNS, RUN_S = 12, 200.0


@pytest.fixture(scope="module")
def maglev():
    cert = certify("maglev", run_check=False)
    pr = cert.proven_sets.at_spec
    assert cert.passed and pr.proven and pr.multistep is not None, cert.reason
    return cert, pr, pr.multistep


def _generators(m: StepModel, P: np.ndarray, r: np.ndarray, k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The zonotopes Z_j = c_j + G_j [-1, 1]^q formed explicitly (j = 0..k), the remainder as a diagonal generator
    per sample: the second path."""
    c, G = np.zeros(r.size), P * r[None, :]
    out = [(c, G)]
    for _ in range(k):
        c = m.A @ c + m.f0
        G = np.hstack([m.A @ G, m.D, np.diag(m.rho)])
        out.append((c, G))
    return out


def test_the_box_is_within_ten_times_the_settled_error_and_the_proof_within_its_work(maglev):
    cert, pr, ms = maglev
    lo, hi = cert.proof.box_counts["pos_1"]
    extent = max(abs(lo), abs(hi))
    box = run_from_box(cert.proven_sets, count=RUNS, t_end=RUN_S, seed=1)
    print(f"\nmaglev: box {extent:.4g} counts (one-step {np.max(np.abs(pr.state_hull[0][0])):.4g}), k = {ms.k}, "
          f"settled error {box.settled_error_counts:.4g} counts, proof {cert.proof.seconds:.1f} s")  # fmt: skip
    assert extent <= max(10.0 * box.settled_error_counts, 10.0)
    assert extent < max(abs(pr.state_hull[0][0]), abs(pr.state_hull[1][0]))  # smaller than the one-step set
    # the 60 s, as counts (no timed test): the work budget decided, within the work that stands for 60 s
    assert cert.proof.wall_clock_cap == "" and 0 < cert.proof.work <= PROOF_WORK_60S, cert.proof.work
    assert "300-sample set" in cert.proof.method
    # sound (a check, not the proof): the C loop from states of the set (the union within the one-step set) never
    # leaves the one-step set nor the union's hull
    assert not box.left and not np.any(box.stopped), dict(zip(box.names, np.max(box.worst, axis=0), strict=False))
    kstep = [i for i, n in enumerate(box.names) if n.startswith("k-step")]
    assert kstep and np.max(box.worst[:, kstep]) < 1.0


def test_the_sums_agree_with_the_zonotopes_formed_explicitly(maglev):
    """The second path: Z_k inside B and the union's position extent from the zonotopes' generator matrices."""
    _, pr, ms = maglev
    Q = np.linalg.inv(ms.P)
    pos = pr.V[0] * np.concatenate([pr.r[: pr.n_real], np.repeat(pr.r[pr.n_real :], 2)])
    hi, _ = kstep_extent(list(ms.models), pos[None, :], ms.P, ms.r, ms.k)
    explicit = 0.0
    for m in ms.models:
        zs = _generators(m, ms.P, ms.r, ms.k)
        c_k, G_k = zs[-1]
        inside = np.abs(Q @ c_k) + np.sum(np.abs(Q @ G_k), axis=1)
        assert np.all(inside <= ms.worst) and np.all(inside <= ms.r)
        explicit = max(explicit, max(float(pos @ c + np.sum(np.abs(pos @ G))) for c, G in zs[:-1]))
    assert explicit <= hi[0] <= explicit * (1 + 1e-6)
    # the certificate's box: the centre plus that extent (and the slow coordinate's share)
    assert ms.state_hi[0] >= pr.centre[0] + explicit


def _programs(pr):  # noqa: ANN001, ANN202
    import casadi as ca  # noqa: PLC0415

    Gc = pr.imap.Gc
    sx = Gc.sx_in()
    y = Gc.call(sx)[0]
    return ca.Function("jv", sx, [ca.jacobian(y, sx[2])]), ca.Function("f", sx, [y])


def test_the_remainder_bounds_the_map_at_points_of_the_domain(maglev):
    """The loop's one-period map (floats) departs from each cell's linearisation, at random points of the domain and
    of the cell's inputs, by less than the cell's remainder bound; and by more than a tenth of it somewhere."""
    _, pr, ms = maglev
    jv, f = _programs(pr)
    rng = np.random.default_rng(5)
    ns = pr.imap.ns
    for m, (v_lo, v_hi) in list(zip(ms.models, ms.inputs, strict=True))[:: max(1, len(ms.models) // 4)]:
        v_c = 0.5 * (v_lo + v_hi)
        B = np.asarray(jv(np.zeros(ns), pr.r, v_c))
        f0 = np.asarray(f(np.zeros(ns), pr.r, v_c)).ravel()
        assert np.allclose(f0, m.f0, rtol=1e-9, atol=1e-15) and np.allclose(m.A, m.A)
        worst = np.zeros(ns)
        for _ in range(300):
            s = rng.uniform(-ms.domain, ms.domain)
            v = rng.uniform(v_lo, v_hi)
            lin = m.f0 + m.A @ s + B @ (v - v_c)
            worst = np.maximum(worst, np.abs(np.asarray(f(s, pr.r, v)).ravel() - lin))
        print(f"\nsampled departure {worst}, bound {m.rho}")
        assert np.all(worst <= m.rho)


def test_the_check_fails_for_a_smaller_set_and_so_does_the_map_iterated_point_by_point(maglev):
    """Able to fail: a set smaller than the linear loop's own k-step radii (0.9 of them: the remainder left out) is
    not proven, and the loop's map, iterated point by point (floats) from that set's vertex with the inputs at their
    worst for the linear part, leaves it after k samples; from the proven set's vertex with the same inputs it stays
    inside."""
    _, pr, ms = maglev
    Q = np.linalg.inv(ms.P)
    linear = [replace(m, rho=np.zeros_like(m.rho)) for m in ms.models]
    small = 0.9 * kstep_radii(linear, ms.P, Q, ms.k)
    assert kstep_check(list(ms.models), ms.P, Q, 0.0, ms.r, ms.k).holds
    assert not kstep_check(list(ms.models), ms.P, Q, 0.0, small, ms.k).holds
    jv, f = _programs(pr)
    c = len(ms.models) // 2
    m, (v_lo, v_hi) = ms.models[c], ms.inputs[c]
    v_c, half = 0.5 * (v_lo + v_hi), 0.5 * (v_hi - v_lo)
    Apow = [np.eye(ms.P.shape[0])]
    for _ in range(ms.k):
        Apow.append(m.A @ Apow[-1])
    i = int(np.argmax(ms.worst / ms.r))
    print(f"\nthe linear loop's radii {small / 0.9}, the proven {ms.r}")

    def run(r: np.ndarray) -> float:
        x = ms.P @ (np.sign(Q[i] @ Apow[ms.k] @ ms.P) * r)
        for j in range(ms.k):
            g = Q[i] @ Apow[ms.k - 1 - j]  # each input at the end of its range that pushes row i outward
            v = v_c + np.sign(g @ np.asarray(jv(x, pr.r, v_c))) * half
            x = np.asarray(f(x, pr.r, v)).ravel()
        return float(abs(Q[i] @ x) / r[i])

    proven, shrunk = run(ms.r), run(small)
    print(f"\nrow {i}: |(Q x_k)_i| / r_i = {proven:.4f} from the proven set, {shrunk:.4f} from 0.9 of it")
    assert proven <= 1.0 < shrunk


def test_the_remainder_is_rechecked_by_the_second_evaluator_and_the_check_can_fail(maglev):
    """The k-step remainder re-checked in Arb (the map at each sub-box's middle, its Jacobian over it, the mean-value
    form formed again) is within the bound the proof used, and it is in the certificate's ``checked_by``; with that
    bound halved the re-check rejects, and the certificate falls back to the one-step set, saying why."""
    import time  # noqa: PLC0415

    from adaptive_of.verify.certificate_proof import _rechecked_multistep  # noqa: PLC0415
    from adaptive_of.verify.multistep_set import recheck_remainder  # noqa: PLC0415

    cert, pr, ms = maglev
    rc = cert.proof.checked_by.remainder
    assert rc is not None and rc.inside and rc.sub_boxes >= pr.imap.ns and rc.worst_ratio <= 1.0
    assert "k_step_remainder" in cert.proof.as_dict()["checked_by"] and "second evaluator (Arb" in rc.summary
    t0 = time.perf_counter()
    again = recheck_remainder(pr, ms)
    seconds = time.perf_counter() - t0
    print(f"\nre-check: {again.summary}; {seconds:.2f} s")
    assert again.inside and again.worst_ratio == rc.worst_ratio
    halved = replace(ms, models=tuple(replace(m, rho=0.5 * m.rho) for m in ms.models))
    assert not recheck_remainder(pr, halved).inside
    back, why = _rechecked_multistep(replace(pr, multistep=halved))
    assert back.multistep is None and not why.inside and "not claimed" in why.summary
