"""The k-step sums of proof/multistep.py against zonotopes formed explicitly and the loop run point by point."""

from __future__ import annotations

import numpy as np

from adaptive_of.proof import StepModel, kstep_check, kstep_extent, kstep_radii


def _model(rho: float = 1e-4) -> StepModel:
    """A slow mode and a rotating pair (maglev's kind: 0.993, and 0.996 at 0.0104 rad a sample), two inputs."""
    a, t = 0.996, 0.0104
    A = np.array([[0.993, 0.0, 0.0], [0.0, a * np.cos(t), -a * np.sin(t)], [0.0, a * np.sin(t), a * np.cos(t)]])
    D = np.array([[0.005, -0.004], [0.002, 0.003], [-0.001, 0.002]])
    return StepModel(A, D, np.array([1e-5, -2e-5, 0.0]), np.full(3, rho))


def _zonotopes(m: StepModel, P: np.ndarray, r: np.ndarray, k: int) -> list[tuple[np.ndarray, np.ndarray]]:
    c, G = np.zeros(r.size), P * r[None, :]
    out = [(c, G)]
    for _ in range(k):
        c, G = m.A @ c + m.f0, np.hstack([m.A @ G, m.D, np.diag(m.rho)])
        out.append((c, G))
    return out


def test_the_sums_bound_the_explicit_zonotopes_tightly_and_the_check_can_fail():
    m, k = _model(), 200
    P = np.eye(3)
    Q = np.linalg.inv(P)
    r = kstep_radii([m], P, Q, k)
    assert r is not None and kstep_check([m], P, Q, 0.0, r, k).holds
    zs = _zonotopes(m, P, r, k)
    c_k, G_k = zs[-1]
    inside = np.abs(c_k) + np.sum(np.abs(G_k), axis=1)  # Z_k's bound per coordinate, from its generators
    res = kstep_check([m], P, Q, 0.0, r, k)
    assert np.all(inside <= res.worst) and np.all(res.worst <= inside * (1 + 1e-9) + 1e-15)
    row = np.array([[1.0, 1.0, 0.5]])
    hi, lo = kstep_extent([m], row, P, r, k)
    explicit_hi = max(float(row[0] @ c + np.sum(np.abs(row[0] @ G))) for c, G in zs[:-1])
    explicit_lo = max(float(-row[0] @ c + np.sum(np.abs(row[0] @ G))) for c, G in zs[:-1])
    assert explicit_hi <= hi[0] <= explicit_hi * (1 + 1e-9) and explicit_lo <= lo[0] <= explicit_lo * (1 + 1e-9)
    # a smaller set fails, and the linear loop run point by point from its worst vertex with the worst inputs
    # (rho left out: the run has no remainder) leaves it
    small = 0.8 * r
    assert not kstep_check([m], P, Q, 0.0, small, k).holds
    i = int(np.argmax(res.worst / r))
    Ak = np.linalg.matrix_power(m.A, k)
    x = P @ (np.sign(Q[i] @ Ak @ P) * small)
    for j in range(k):
        g = Q[i] @ np.linalg.matrix_power(m.A, k - 1 - j)
        x = m.A @ x + m.D @ np.sign(g @ m.D) + m.f0
    assert abs(x[i]) > small[i]
