"""The least invariant set's extent and a box's, on a toy loop whose modes are nearly parallel, against the map's
own point iterations."""

from __future__ import annotations

import numpy as np

from adaptive_of.proof import box_extent, minimal_extent

# three real modes with nearly parallel eigenvectors (condition number about 1e3): their position contributions
# cancel in the loop, and a box of the modes adds them
LAM = np.array([0.99, 0.98, 0.95])
V = np.array([[1.0, 1.0, 1.0], [0.0, 0.03, 0.06], [0.0, 0.0, 0.02]])
A = V @ np.diag(LAM) @ np.linalg.inv(V)
D = np.array([[0.0, 0.0], [0.01, 0.0], [0.002, 0.004]])
HALF = np.array([0.5, 0.5])
C = np.array([1.0, 0.0, 0.0])  # the position


def _modal():
    Wi = np.linalg.inv(V)
    return np.diag(LAM), Wi @ D, C @ V


def test_the_least_extent_is_what_the_loop_reaches_and_never_exceeds():
    least = float(minimal_extent(A, D, HALF, C)[0])
    M_s, D_s, c_s = _modal()
    assert abs(float(minimal_extent(M_s, D_s, HALF, c_s)[0]) - least) <= 1e-9 * least  # the modes: the same set
    # the loop itself reaches it: from the fixed point, the input at the vertex that pushes the position out
    N = 3000
    rows = [C @ np.linalg.matrix_power(A, N - 1 - j) @ D for j in range(N)]
    x = np.zeros(3)
    for j in range(N):
        x = A @ x + D @ (HALF * np.sign(rows[j]))
    assert x[0] >= 0.999 * least
    # ... and random inputs never take it beyond
    rng = np.random.default_rng(0)
    X = np.zeros((3, 200))
    worst = 0.0
    for _ in range(2000):
        X = A @ X + D @ (HALF[:, None] * rng.choice([-1.0, 1.0], size=(2, 200)))
        worst = max(worst, float(np.max(np.abs(X[0]))))
    assert worst <= least


def test_the_modal_box_is_loose_by_the_modes_cancelling_and_holds_under_the_map():
    least = float(minimal_extent(A, D, HALF, C)[0])
    M_s, D_s, c_s = _modal()
    ext, r = box_extent(M_s, D_s, HALF, c_s, [[0], [1], [2]])
    assert np.allclose(r, (np.abs(D_s) @ HALF) / (1.0 - LAM))  # a diagonal loop: each mode's drive over its margin
    assert float(ext[0]) >= 2.0 * least  # the shape, not an enclosure, is what is loose
    # invariant: the box's vertices and random points, mapped with the inputs at their vertices, stay inside it;
    # the box shrunk to 0.9 is left (the check can fail)
    rng = np.random.default_rng(1)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1)
    pts = np.hstack([corners, rng.uniform(-1.0, 1.0, (3, 500))])
    w = np.array(np.meshgrid(*[[-1.0, 1.0]] * 2)).reshape(2, -1) * HALF[:, None]
    for scale, stays in ((1.0, True), (0.9, False)):
        Y = (M_s @ (pts * (scale * r)[:, None]))[:, :, None] + (D_s @ w)[:, None, :]
        inside = bool(np.all(np.abs(Y) <= (scale * r)[:, None, None] * (1 + 1e-12)))
        assert inside is stays
    # a ball of the three modes, by the same condition, holds the least set too
    ball, _ = box_extent(M_s, D_s, HALF, c_s, [[0, 1, 2]])
    assert float(ball[0]) >= least


def test_a_loop_that_does_not_contract_has_no_box():
    ext, r = box_extent(np.array([[1.01]]), np.array([[1.0]]), np.array([1.0]), np.array([1.0]), [[0]])
    assert np.isinf(ext[0]) and np.isinf(r[0])
