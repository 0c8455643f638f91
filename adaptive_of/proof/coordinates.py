"""Block-modal coordinates of a contracting linear map: real modes as intervals, complex pairs as discs.

For ``A`` (the one-period Jacobian at a fixed point), :func:`modal_blocks` finds ``V`` with
``V^-1 A V`` block diagonal: a 1 x 1 block per real eigenvalue and a 2 x 2 block per complex
pair, each pair balanced to a rotation-scaling ``rho [[cos, sin], [-sin, cos]]`` (a disc is
then invariant under it). The method is numerically robust where an eigenvector basis is
not: the real Schur form (ordered, one cluster of equal eigenvalues at a time), the clusters
decoupled by Sylvester equations, and inside a cluster (a Jordan block, repeated filter
poles) the Schur form scaled by powers of a small ``eps`` so that its coupling is a fraction of
the cluster's contraction margin. The coordinates are then where a box (and discs) can be
invariant; a well-damped pair (``rho (|cos| + |sin|)`` well below 1) is kept as two intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .elementary import up

CLUSTER_TOL = 1e-7  # eigenvalues closer than this (relative to 1) are one cluster
BOX_PAIRS = True  # a well-damped pair as two intervals (measured: no faster than its disc)
COUPLING = 0.25  # inside a cluster, the scaled coupling is at most this share of 1 - |lambda|


@dataclass(frozen=True)
class Blocks:
    """``V`` (columns: the real coordinates, then each disc's pair) and what each coordinate is.

    ``real``: the contraction factor |lambda| of each real coordinate (or the ∞-norm row of a well-damped
    pair's rotation); ``discs``: (modulus, angle) of each disc's rotation-scaling.
    """

    V: np.ndarray
    real: tuple[float, ...]
    discs: tuple[tuple[float, float], ...]
    eigenvalues: np.ndarray

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0


def _clusters(lam: np.ndarray) -> list[list[complex]]:
    out: list[list[complex]] = []
    for x in sorted(lam, key=lambda z: (-abs(z), z.real, z.imag)):
        for c in out:
            if abs(c[0] - x) <= CLUSTER_TOL * max(1.0, abs(x)) or abs(np.conj(c[0]) - x) <= CLUSTER_TOL * max(
                1.0, abs(x)
            ):
                c.append(x)
                break
        else:
            out.append([x])
    return out


def modal_blocks(A: np.ndarray, box_pairs: bool = True) -> Blocks:
    """See the module. ``box_pairs``: keep a well-damped complex pair as two intervals (cheaper than a disc)."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    if n == 0:
        return Blocks(np.zeros((0, 0)), (), (), lam)
    V = np.eye(n)
    M = A.copy()
    pieces: list[tuple[np.ndarray, np.ndarray]] = []  # (columns of V for a cluster, its block)
    rest = list(range(n))
    clusters = _clusters(lam)
    Q_all = np.eye(n)
    remaining = M
    for c in clusters:
        if remaining.shape[0] == len(c) or c is clusters[-1]:
            pieces.append((Q_all[:, :], remaining))
            break
        centre = c[0]
        tol = CLUSTER_TOL * max(1.0, abs(centre)) * 10

        def pick(re: float, im: float = 0.0, centre: complex = centre, tol: float = tol) -> bool:
            z = complex(re, im)
            return abs(z - centre) <= tol or abs(z - np.conj(centre)) <= tol

        T, Z, k = sla.schur(remaining, output="real", sort=pick)
        if k == 0:  # not found (rounding): take the whole rest as one piece
            pieces.append((Q_all[:, :], remaining))
            break
        T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
        X = sla.solve_sylvester(T11, -T22, -T12)
        S = np.block([[np.eye(k), X], [np.zeros((T22.shape[0], k)), np.eye(T22.shape[0])]])
        basis = Q_all @ Z @ S
        pieces.append((basis[:, :k], T11))
        Q_all = basis[:, k:]
        remaining = T22
    del rest
    cols, real, discs, disc_cols = [], [], [], []
    for basis, block in pieces:
        cb, _, dc, dcols = _inside_cluster(block)
        # one factor per cluster (the scaling inside it keeps its coupling small): its largest column to unit norm
        sizes = [np.linalg.norm(basis @ kind[1]) for kind in cb] + [
            np.linalg.norm(basis @ p, axis=0).max() for p in dcols
        ]
        f = 1.0 / max(sizes) if sizes else 1.0
        for kind in cb:
            cols.append(f * (basis @ kind[1]))
            real.append(kind[2])
        for d, pair in zip(dc, dcols, strict=True):
            disc_cols.append(f * (basis @ pair))
            discs.append(d)
    V = np.column_stack(cols + [c for pair in disc_cols for c in pair.T]) if (cols or disc_cols) else np.zeros((n, 0))
    return Blocks(V, tuple(real), tuple(discs), lam)


def _inside_cluster(T: np.ndarray) -> tuple[list, list, list, list]:
    """A cluster's own coordinates: its real Schur form scaled by eps^j, each 2 x 2 block balanced."""
    k = T.shape[0]
    T, Z = sla.schur(T, output="real")
    # the diagonal blocks (1 x 1 or 2 x 2)
    starts, j = [], 0
    while j < k:
        size = 2 if j + 1 < k and abs(T[j + 1, j]) > 0.0 else 1
        starts.append((j, size))
        j += size
    # balance each 2 x 2 block [[a, b], [c, a]] to a rotation-scaling: D^-1 T D with D = diag(1, sqrt(|c / b|))
    D = np.ones(k)
    for j, size in starts:
        if size == 2:
            b, c = T[j, j + 1], T[j + 1, j]
            D[j + 1] = np.sqrt(abs(c / b)) if b != 0 else 1.0
    Tb = (T * D[None, :]) / D[:, None]  # D^-1 T D
    rho = float(np.max(np.abs(np.linalg.eigvals(T)))) if k else 0.0
    margin = max(1.0 - rho, 1e-15)
    off = Tb.copy()
    for j, size in starts:
        off[j : j + size, j : j + size] = 0.0
    big = float(np.max(np.abs(off))) if k > 1 else 0.0
    eps = 1.0
    if big > 0.0:
        eps = min(1.0, COUPLING * margin / (big * k))
    E = np.ones(k)
    for m, (j, size) in enumerate(starts):
        E[j : j + size] = eps**m
    S = D * E  # coordinates: x = Z S y
    basis = Z * S[None, :]
    out_cols, discs, disc_cols = [], [], []
    for j, size in starts:
        if size == 1:
            out_cols.append(("real", basis[:, j], abs(float(T[j, j]))))
        else:
            blk = Tb[j : j + 2, j : j + 2]
            a = 0.5 * (blk[0, 0] + blk[1, 1])
            beta = 0.5 * abs(blk[0, 1] - blk[1, 0])
            mod = float(np.hypot(a, beta))
            ang = float(np.arctan2(beta, a))
            inf_norm = float(np.max(np.sum(np.abs(blk), axis=1)))
            if BOX_PAIRS and inf_norm < 1.0 - 0.5 * (
                1.0 - mod
            ):  # a box of the pair is invariant with half the margin: intervals
                out_cols.append(("real", basis[:, j], inf_norm))
                out_cols.append(("real", basis[:, j + 1], inf_norm))
            else:
                discs.append((mod, ang))
                disc_cols.append(basis[:, j : j + 2])
    return out_cols, [], discs, disc_cols


__all__ = ["Blocks", "modal_blocks"]


def inverse_error(V: np.ndarray, W: np.ndarray) -> float:
    """``kappa`` with ``|V^-1 z - W z| <= kappa |W z|_inf`` for every ``z``, ``W`` a float inverse of ``V``.

    From ``rho = ||I - W V||_inf``, each entry of ``W V`` enclosed with its float products' error; inf when
    ``rho >= 1/2`` (the basis too ill-conditioned for its float inverse to be corrected).
    """
    n = V.shape[0]
    lo = np.zeros((n, n))
    hi = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            prods = W[i, :] * V[:, j]
            s = float(np.sum(prods))
            err = float(np.sum(np.abs(prods))) * (n + 2) * 2.0**-52 + 1e-300
            lo[i, j], hi[i, j] = s - err, s + err
    eye = np.eye(n)
    rho = float(np.max(np.sum(np.maximum(np.abs(eye - lo), np.abs(eye - hi)), axis=1)))
    if rho >= 0.5:
        return math.inf
    return float(up(np.array(rho / (1.0 - rho))) * 1.01)
