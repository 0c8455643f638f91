"""How small a linear loop's invariant sets can be along an output: the least of any set, and a box-and-ball set's.

For ``x+ = M x + D w`` with each ``w_k`` in ``[-h_k, h_k]``, every set that holds the fixed point and is
invariant holds the minimal robust invariant set, ``sum_j M^j D W``, whose extent along a row ``c`` is
``sum_j sum_k |c M^j D_k| h_k``: :func:`minimal_extent` (its partial sums are reached by the loop itself,
``w`` at the vertex ``h sign(c M^j D)``, so truncated it stays a lower bound). :func:`box_extent` is the
smallest set of the prover's shape in the given coordinates (an interval per 1-row block, a ball per
larger block; the linear condition with each block's norm: ``K r + d <= r``, ``K_ab = ||M_ab||``, ``d_a``
the inputs' drive of block ``a``), and its extent ``sum_a ||c_a|| r_a``. Their ratio says whether a set's
shape, not its enclosure, is what is loose (maglev's modal box: 29.2 counts against 11.2).
"""

from __future__ import annotations

import numpy as np

#: minimal_extent stops when a term adds less than this share of the sum and the powers' norm is below it
TAIL = 1e-14


def minimal_extent(
    M: np.ndarray, D: np.ndarray, half: np.ndarray, c: np.ndarray, max_steps: int = 1_000_000
) -> np.ndarray:
    """The minimal invariant set's half-extent along each row of ``c`` (see the module): ``sum_j |c M^j D| half``
    up to the step where the terms and ``M^j`` fall below :data:`TAIL` (or ``max_steps``)."""
    M, D = np.asarray(M, float), np.asarray(D, float)
    half, c = np.asarray(half, float), np.atleast_2d(np.asarray(c, float))
    total = np.zeros(c.shape[0])
    row = c.copy()  # c M^j
    for _ in range(max_steps):
        term = np.abs(row @ D) @ half
        total += term
        row = row @ M
        if np.all(term <= TAIL * np.maximum(total, 1e-300)) and np.max(np.abs(row), initial=0.0) <= TAIL * max(
            1.0, float(np.max(np.abs(c)))
        ):
            break
    return total


def box_extent(M: np.ndarray, D: np.ndarray, half: np.ndarray, c: np.ndarray,
               blocks: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The smallest radii of the set of intervals and balls ``blocks`` (row indices of the coordinates) invariant
    under the linear loop by the block-norm condition, and its half-extent along each row of ``c``; inf where that
    condition does not contract (see the module)."""
    M, D = np.asarray(M, float), np.asarray(D, float)
    half, c = np.asarray(half, float), np.atleast_2d(np.asarray(c, float))
    k = len(blocks)
    K, d = np.zeros((k, k)), np.zeros(k)
    cn = np.zeros((c.shape[0], k))
    for a, ra in enumerate(blocks):
        d[a] = float(np.sum(np.linalg.norm(D[ra], axis=0) * half))
        cn[:, a] = np.linalg.norm(c[:, ra], axis=1)
        for b, rb in enumerate(blocks):
            K[a, b] = np.linalg.norm(M[np.ix_(ra, rb)], 2)
    if k == 0:
        return np.zeros(c.shape[0]), np.zeros(0)
    if float(np.max(np.abs(np.linalg.eigvals(K)))) >= 1.0:
        return np.full(c.shape[0], np.inf), np.full(k, np.inf)
    r = np.linalg.solve(np.eye(k) - K, d)
    return cn @ r, r


__all__ = ["box_extent", "minimal_extent"]
