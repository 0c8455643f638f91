"""Block-modal coordinates of a contracting linear map: real modes as intervals, complex pairs as discs.

For ``A`` (the one-period Jacobian at a fixed point), :func:`modal_blocks` finds ``V`` with
``V^-1 A V`` block diagonal: a 1 x 1 block per real eigenvalue and a 2 x 2 block per complex
pair, each pair balanced to a rotation-scaling ``rho [[cos, sin], [-sin, cos]]`` (a disc is
then invariant under it). The method is numerically robust where an eigenvector basis is
not: the real Schur form (ordered, one cluster of equal eigenvalues at a time), the clusters
decoupled by Sylvester equations, and inside a cluster (a Jordan block, repeated filter
poles) the Schur form scaled by powers of a small ``eps`` so that its coupling is a fraction of
the cluster's contraction margin. A cluster is the eigenvalues within each other's first-order
perturbation radius (condition number x rounding x norm, of the balanced matrix): a Jordan block
of size m comes out of the eigensolver split by about eps^(1/m) (a reference filter's triple pole:
1e-6 apart), and its pieces separated by a Sylvester equation would give a basis of condition
1e13; their radius, about their spread, joins them. The coordinates are then where a box (and discs) can be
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


def _perturbation_radii(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A``'s eigenvalues and each one's first-order perturbation radius under rounding: its condition number
    ``1 / |y^H x|`` (unit left and right eigenvectors) times ``eps ||A||_2``, of ``A`` balanced (the radius is
    a similarity's, so the balancing, which changes only the units, is the fairer one)."""
    Ab, _ = sla.matrix_balance(A, permute=False)
    lam, vl, vr = sla.eig(Ab, left=True, right=True)
    dots = np.abs(np.sum(vl.conj() * vr, axis=0))
    kappa = 1.0 / np.maximum(dots, 1e-300)
    return lam, kappa * 2.0**-52 * float(np.linalg.norm(Ab, 2))


def _clusters(lam: np.ndarray, radius: np.ndarray | None = None) -> list[list[complex]]:
    """``lam`` in clusters: two eigenvalues (or one and the other's conjugate) are in one when closer than
    :data:`CLUSTER_TOL` (relative to 1) or than the sum of their ``radius`` (see :func:`_perturbation_radii`),
    and the relation is closed transitively; the clusters by decreasing modulus."""
    lam = np.asarray(lam, dtype=complex)
    rad = np.zeros(lam.size) if radius is None else np.asarray(radius, dtype=float)
    parent = list(range(lam.size))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(lam.size):
        for j in range(i + 1, lam.size):
            tol = max(CLUSTER_TOL * max(1.0, abs(lam[i]), abs(lam[j])), rad[i] + rad[j])
            if abs(lam[i] - lam[j]) <= tol or abs(np.conj(lam[i]) - lam[j]) <= tol:
                parent[root(i)] = root(j)
    groups: dict[int, list[complex]] = {}
    for i in sorted(range(lam.size), key=lambda i: (-abs(lam[i]), lam[i].real, lam[i].imag)):
        groups.setdefault(root(i), []).append(complex(lam[i]))
    return list(groups.values())


def modal_blocks(A: np.ndarray, box_pairs: bool = True) -> Blocks:
    """See the module. ``box_pairs``: keep a well-damped complex pair as two intervals (cheaper than a disc)."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    lam = np.linalg.eigvals(A)
    if n == 0:
        return Blocks(np.zeros((0, 0)), (), (), lam)
    pieces: list[tuple[np.ndarray, np.ndarray]] = []  # (columns of V for a cluster, its block)
    found, radius = _perturbation_radii(A)
    clusters = _clusters(found, radius)
    # an eigenvalue of a later Schur block is its cluster's by the nearest of the first ones (they move by rounding)
    every = np.array([z for c in clusters for z in c], dtype=complex)
    owner = np.array([i for i, c in enumerate(clusters) for _ in c])
    Q_all = np.eye(n)
    remaining = A.copy()
    for ci, c in enumerate(clusters):
        if remaining.shape[0] == len(c) or ci == len(clusters) - 1:
            pieces.append((Q_all[:, :], remaining))
            break

        def pick(re: float, im: float = 0.0, ci: int = ci) -> bool:
            z = complex(re, im)
            return bool(owner[np.argmin(np.minimum(np.abs(every - z), np.abs(np.conj(every) - z)))] == ci)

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
