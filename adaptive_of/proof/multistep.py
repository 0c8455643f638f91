"""A k-step invariant set of a sampled loop: ``F^k(B)`` inside ``B``, the set the union of ``F^j(B)``, j < k.

Each cell's loop is a linear model with a remainder, ``x+ in A x + D e + f0 + [-rho, rho]`` (``e`` in the unit box,
fresh at every sample: the quantisers and the other bounded inputs; ``rho`` the remainder's bound over the region
``Dom`` the sets stay in). From the parallelotope ``B = {P e : |e_i| <= r_i}`` the sets ``Z_j`` are zonotopes;
they are never formed: their extent along a row ``l`` is ``|l A^j P| r + sum_{i<j} (|l A^i D| 1 + |l A^i| rho +
l A^i f0)``, the rows ``l A^i`` carried with a rigorous bound of their float error (``gamma_n |l| |A|`` per product)
and every sum of non-negative terms rounded up. ``Z_k`` inside ``B``: along the rows of ``Q``, a float inverse of
``P`` whose error ``kappa`` (``|P^-1 z - Q z| <= kappa |Q z|_inf``) the caller bounds. A trajectory of a cell's
loop from ``B`` is then in ``Z_j`` at its ``j``-th sample and back in ``B`` at the ``k``-th: the union holds it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .elementary import up

_U = 2.0**-53


@dataclass(frozen=True)
class StepModel:
    """One cell's linear model of the loop over a sample: ``x+ in A x + D e + f0 + [-rho, rho]``, ``|e| <= 1``."""

    A: np.ndarray  # (n, n)
    D: np.ndarray  # (n, m): each bounded input's column times its half-range
    f0: np.ndarray  # (n,)
    rho: np.ndarray  # (n,) >= 0


def _gamma(n: int) -> float:
    """A bound on the relative error of a float dot product of ``n`` terms (with room: 2 n u)."""
    return 2.0 * (n + 2) * _U


def rows(L0: np.ndarray, A: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows ``L0 A^j``, j = 0..k, in floats (k+1, q, n) and a bound of each entry's error (same shape)."""
    q, n = L0.shape
    L = np.empty((k + 1, q, n))
    E = np.zeros((k + 1, q, n))
    L[0] = L0
    absA = np.abs(A)
    g = _gamma(n)
    for j in range(k):
        L[j + 1] = L[j] @ A
        E[j + 1] = up(up(E[j] @ absA) + up(g * (np.abs(L[j]) @ absA)) + 1e-300)
    return L, E


def _abs_upper(L: np.ndarray, E: np.ndarray, M: np.ndarray) -> np.ndarray:
    """An upper bound of ``|L_exact M|`` per entry (rows ``L`` with errors ``E``)."""
    absM = np.abs(M)
    g = _gamma(M.shape[0])
    return up(up(np.abs(L @ M)) + up(g * (np.abs(L) @ absM)) + up(E @ absM))


def _sum_upper(x: np.ndarray, axis: int) -> np.ndarray:
    """An upper bound of the exact sum of non-negative ``x`` along ``axis`` (float sum plus its error bound)."""
    n = x.shape[axis]
    return up(np.sum(x, axis=axis) * (1.0 + _gamma(n)))


def _cumsum_upper(x: np.ndarray) -> np.ndarray:
    """Upper bounds of the exact partial sums ``sum_{i<j} x_i`` of non-negative ``x`` (axis 0), j = 0..len(x)."""
    c = np.cumsum(x, axis=0) * (1.0 + _gamma(x.shape[0]))
    return up(np.concatenate([np.zeros((1, *x.shape[1:])), c], axis=0))


def supports(m: StepModel, L0: np.ndarray, P: np.ndarray, r: np.ndarray, k: int,
             lr: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Upper bounds of ``max l x`` and of ``max -l x`` over ``Z_j`` (rows ``l`` of ``L0``), j = 0..k: two (k+1, q)
    arrays (see the module). ``lr``: the rows' powers of :func:`rows`, if already made."""
    L, E = lr if lr is not None else rows(L0, m.A, k)
    base = _sum_upper(_abs_upper(L, E, P) * r[None, None, :], axis=2)  # (k+1, q)
    drive = _sum_upper(_abs_upper(L[:k], E[:k], m.D), axis=2) + _sum_upper(
        _abs_upper(L[:k], E[:k], np.diag(m.rho)), axis=2
    )
    cum = _cumsum_upper(drive)  # (k+1, q)
    off = L[:k] @ m.f0  # (k, q), signed
    off_err = up(up(_gamma(m.f0.size) * (np.abs(L[:k]) @ np.abs(m.f0))) + up(E[:k] @ np.abs(m.f0)))
    c_hi = np.concatenate([np.zeros((1, L0.shape[0])), np.cumsum(off + off_err, axis=0)])
    c_lo = np.concatenate([np.zeros((1, L0.shape[0])), np.cumsum(-off + off_err, axis=0)])
    slack = _gamma(k) * np.concatenate([np.zeros((1, L0.shape[0])), np.cumsum(np.abs(off) + off_err, axis=0)])
    hi = up(up(base + cum) + up(c_hi + slack))
    lo = up(up(base + cum) + up(c_lo + slack))
    return hi, lo


@dataclass(frozen=True)
class KStep:
    """The outcome of :func:`kstep_check`: whether ``Z_k`` is inside ``B`` in every cell, the bound per coordinate."""

    holds: bool
    worst: np.ndarray  # per coordinate of B: the largest bound of |(P^-1 x)_i| over Z_k, over the cells
    r: np.ndarray


def kstep_check(models: list[StepModel], P: np.ndarray, Q: np.ndarray, kappa: float, r: np.ndarray, k: int) -> KStep:
    """``Z_k`` inside ``B = {P e: |e_i| <= r_i}`` for every model (cell): ``|Q x|_i + kappa max_j |Q x|_j <= r_i``."""
    worst = np.zeros(r.size)
    for m in models:
        hi, lo = supports(m, Q, P, r, k)
        u = np.maximum(hi[k], lo[k])
        worst = np.maximum(worst, up(u + up(kappa * float(np.max(u)))))
    return KStep(bool(np.all(worst <= r)), worst, r)


def kstep_extent(models: list[StepModel], L0: np.ndarray, P: np.ndarray, r: np.ndarray,
           k: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Upper bounds of ``max l x`` and ``max -l x`` over the union of ``Z_j`` (j < k) and the cells, per row."""
    hi_all, lo_all = np.zeros(L0.shape[0]), np.zeros(L0.shape[0])
    for m in models:
        hi, lo = supports(m, L0, P, r, k)
        hi_all = np.maximum(hi_all, np.max(hi[:k], axis=0))
        lo_all = np.maximum(lo_all, np.max(lo[:k], axis=0))
    return hi_all, lo_all


def kstep_radii(models: list[StepModel], P: np.ndarray, Q: np.ndarray, k: int, grow: float = 1.0 + 1e-3,
          rounds: int = 60) -> np.ndarray | None:  # fmt: skip
    """The smallest radii ``r`` (in floats, not a proof: :func:`kstep_check` is) with ``K r + d <= r`` in every cell,
    ``K = |Q A^k P|`` and ``d`` the drive's sum along ``Q`` over k samples; times ``grow``. None: no such radii."""
    n = P.shape[0]
    Ks, ds = [], []
    for m in models:
        Ak = np.linalg.matrix_power(m.A, k)
        Ks.append(np.abs(Q @ Ak @ P))
        hi, lo = supports(m, Q, P, np.zeros(n), k)
        ds.append(np.maximum(hi[k], lo[k]))
    r = np.zeros(n)
    for m_, (K, d) in enumerate(zip(Ks, ds, strict=True)):
        del m_
        if float(np.max(np.abs(np.linalg.eigvals(K)))) >= 1.0:
            return None
        r = np.maximum(r, np.linalg.solve(np.eye(n) - K, d))
    for _ in range(rounds):  # one r for every cell: the largest of the cells' maps, iterated to its fixed point
        new = np.max([K @ r + d for K, d in zip(Ks, ds, strict=True)], axis=0)
        if np.all(new <= r * (1.0 + 1e-9)):
            break
        r = new
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        return None
    return r * grow


def powers(A: np.ndarray, k: int) -> np.ndarray:
    """``A^j``, j = 0..k, in floats: (k+1, n, n)."""
    n = A.shape[0]
    pw = np.empty((k + 1, n, n))
    pw[0] = np.eye(n)
    for j in range(k):
        pw[j + 1] = A @ pw[j]
    return pw


def position_extent(m: StepModel, c: np.ndarray, P: np.ndarray, k: int, pw: np.ndarray | None = None) -> float:
    """In floats (what a basis is chosen by, not a proof): the union's extent along ``c`` for the cell ``m`` with
    the smallest radii of :func:`kstep_radii` in basis ``P`` (inf where none)."""
    try:
        Q = np.linalg.inv(P)
    except np.linalg.LinAlgError:
        return np.inf
    n = m.A.shape[0]
    pw = powers(m.A, k) if pw is None else pw
    QA = Q @ pw
    d = np.sum(np.abs(QA[:k] @ m.D).sum(2), 0) + np.sum(np.abs(QA[:k]) @ m.rho, 0)
    off = np.cumsum(pw[:k] @ m.f0, 0)
    d = d + np.abs(Q @ off[k - 1])
    K = np.abs(QA[k] @ P)
    if float(np.max(np.abs(np.linalg.eigvals(K)))) >= 1.0:
        return np.inf
    rr = np.linalg.solve(np.eye(n) - K, d)
    if np.any(rr < 0):
        return np.inf
    cA = c @ pw  # (k+1, n)
    base = np.abs(cA[:k] @ P) @ rr
    drv = np.concatenate([[0.0], np.cumsum(np.abs(cA[: k - 1] @ m.D).sum(1) + np.abs(cA[: k - 1]) @ m.rho)])
    o = np.concatenate([[0.0], np.abs(off[: k - 1] @ c)])
    return float(np.max(base + drv + o))


def kstep_basis(m: StepModel, c: np.ndarray, k: int, starts: int = 3, evaluations: int = 3000,
               seed: int = 0, first: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """A basis ``P`` whose union is small along ``c`` (Nelder-Mead over P's entries from ``first``, default the
    identity, and ``starts - 1`` perturbations of it): a choice, not a proof."""
    from scipy.optimize import minimize  # noqa: PLC0415 - only where a basis is searched

    n = m.A.shape[0]
    rng = np.random.default_rng(seed)
    first = np.eye(n) if first is None else first
    pw = powers(m.A, k)
    best, best_f = first, position_extent(m, c, first, k, pw)
    for s in range(starts):
        x0 = (first + (0.0 if s == 0 else 0.3 * rng.standard_normal((n, n)))).ravel()
        res = minimize(lambda x: position_extent(m, c, x.reshape(n, n), k, pw), x0, method="Nelder-Mead",
                       options={"maxfev": evaluations, "xatol": 1e-6, "fatol": 1e-4})  # fmt: skip
        if res.fun < best_f:
            best, best_f = res.x.reshape(n, n), float(res.fun)
    return best


__all__ = [
    "KStep",
    "StepModel",
    "kstep_basis",
    "kstep_check",
    "kstep_extent",
    "kstep_radii",
    "position_extent",
    "powers",
    "rows",
    "supports",
]
