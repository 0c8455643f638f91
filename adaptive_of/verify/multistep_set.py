"""A proven one-period set made smaller by a k-step argument: ``F^k(B)`` in ``B`` over the loop's remainder.

The map is the prover's own (``BoxProof.imap``: the one-period map of the quantised loop in the set's normalised
coordinates, discs Cartesian, the plant's flow with its rigorous remainder as inputs). Per cell of the free slow
coordinates (the estimates the horizon holds; a cell widened by k increments, what they move in k samples), the map
is linearised at the cell's middle, ``f(s, v) = f0 + A s + B (v - v_c) + rem``, and ``rem`` is bounded over a
region ``Dom`` (a box of ``s``) times the cell's inputs by mean-value forms over sub-boxes: per sub-box with middle
``m``, ``|f(m) - f0 - A m_s - B (m_v - v_c)|`` (an interval evaluation at a point) plus ``|J(sub-box) - [A B]|``
times its half-widths (the Jacobian enclosed over it), plus the modal inverse's error (``kappa |W z|``, as the
one-step proof adds it). :mod:`..proof.multistep` then proves ``Z_k`` inside ``B`` for every cell and bounds the
union, which must stay inside ``Dom`` (checked; else ``Dom`` grows and the bound is made again).

The set claimed is the union intersected with the one-step set (both invariant, so their intersection is): the
estimates' increments, hulls and horizon of the one-step proof hold over it unchanged.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..proof import (
    Box,
    Program,
    RemainderCheck,
    StepModel,
    enclose,
    inverse_error,
    jacobian_function,
    kstep_basis,
    kstep_check,
    kstep_extent,
    kstep_radii,
    remainder_bound,
    up,
)

#: samples per window (about the slowest error mode's time to shrink the drive's transient: maglev's 0.99304)
K_STEPS = (300,)
SUB_BOXES = 10_000  # sub-boxes of the domain where the remainder is bounded (10 a coordinate in 4-D) ...
CELLS = 16  # ... and cells of the free slow coordinates (all of them together), per model
BASIS_STARTS, BASIS_EVALUATIONS = 2, 2000  # the basis search: Nelder-Mead starts and evaluations each
DOMAIN_ROUNDS = 6
DIVERGES = 4.0  # a round whose union is this many times its domain (in a coordinate): given up
SCREEN_SUB_BOXES = 1296  # the screen's sub-boxes (_worth_trying)
DOMAIN_PAD = 1.05
_DEBUG = bool(os.environ.get("AOF_KSTEP_DEBUG"))


@dataclass(frozen=True, eq=False)
class MultiStepSet:
    """A k-step set of a proven loop (see the module): its basis and radii, the cells' models, its hulls."""

    k: int
    P: np.ndarray  # the parallelotope B's basis, in the one-step set's normalised coordinates s
    r: np.ndarray
    models: tuple[StepModel, ...]
    domain: np.ndarray  # the box |s_i| <= domain_i the union stays in (where the remainder is bounded)
    state_lo: np.ndarray  # per error state: the union's hull (the centre included)
    state_hi: np.ndarray
    worst: np.ndarray  # Z_k's largest |(P^-1 x)_i| over the cells (below r)
    seconds: float
    inputs: tuple[tuple[np.ndarray, np.ndarray], ...] = ()  # per model: its inputs' range (the cell's), lo and hi
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the one-step set's radii s is normalised by
    slack: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the modal inverse's share of every model's rho
    heaviest: tuple[np.ndarray, ...] = ()  # per model, per coordinate: the sub-box whose remainder is its rho

    def sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """``count`` points of the union (normalised coordinates s): a point of B run through a cell's linear model
        (its offset included) for a random number of samples with random inputs (the remainder's box at 0)."""
        out = np.empty((count, self.P.shape[0]))
        for i in range(count):
            m = self.models[int(rng.integers(len(self.models)))]
            x = self.P @ (rng.uniform(-0.98, 0.98, self.r.size) * self.r)
            for _ in range(int(rng.integers(self.k))):
                x = m.A @ x + m.D @ rng.uniform(-1.0, 1.0, m.D.shape[1]) + m.f0
            out[i] = x
        return out


def _programs(imap: object) -> tuple[ca.Function, Program, Program]:
    Gc = imap.Gc
    J = jacobian_function(Gc, [0, 2], out=0)
    sx = Gc.sx_in()
    f = ca.Function("kstep_f", sx, [Gc.call(sx)[0]])
    return J, Program.of(J), Program.of(f)


def _polar(lo: np.ndarray, hi: np.ndarray, n_real: int, n_disc: int) -> tuple[np.ndarray, np.ndarray]:
    """A box of the prover's s (discs polar) holding the Cartesian box [lo, hi]."""
    plo, phi = lo.copy(), hi.copy()
    for b in range(n_disc):
        i = n_real + 2 * b
        rad = up(np.array(math.hypot(max(abs(lo[i]), abs(hi[i])), max(abs(lo[i + 1]), abs(hi[i + 1])))))
        plo[i], phi[i], plo[i + 1], phi[i + 1] = 0.0, float(rad), -np.pi, np.pi
    return plo, phi


def _cells(imap: object, nfree: int, k: int, inc: np.ndarray, count: int) -> list[tuple]:
    """The cells of the free slow coordinates (about ``count`` of them in all), each widened by ``k`` increments:
    per cell, (lo, hi) per free coordinate."""
    per = max(1, int(math.floor(count ** (1.0 / nfree) + 1e-9))) if nfree else 1
    ranges = []
    for q in range(nfree):
        e = np.linspace(imap.u_lo[q], imap.u_hi[q], per + 1)
        w = float(up(np.array(k * inc[q])))
        ranges.append([(-float(up(np.array(w - a))), float(up(np.array(b + w))))
                       for a, b in zip(e[:-1], e[1:], strict=True)])  # fmt: skip
    return list(itertools.product(*ranges)) if nfree else [()]


def _worth_trying(J: ca.Function, Jp: Program, Fp: Program, r: np.ndarray, imap: object, n_real: int, n_disc: int,
                  cell: tuple) -> bool:  # fmt: skip
    """Whether the remainder over the one-step set (one cell, coarse sub-boxes) leaves each mode some of its
    contraction per sample (``1 - |lambda|``): where it eats all of it, no k-step set closes (a screen, cheap)."""
    ns = imap.ns
    v_lo, v_hi = imap.u_lo.copy(), imap.u_hi.copy()
    for q, (a, b) in enumerate(cell):
        v_lo[q], v_hi[q] = a, b
    R = np.array([q for q in range(v_lo.size) if not np.isfinite(v_lo[q] + v_hi[q])], dtype=int)
    v_lo[R], v_hi[R] = 0.0, 0.0
    m, _ = _cell_model(J, Jp, Fp, r, np.ones(ns), v_lo, v_hi, np.zeros(ns), SCREEN_SUB_BOXES)
    margin = np.empty(ns)
    for i in range(n_real):
        margin[i] = 1.0 - abs(m.A[i, i])
    for b in range(n_disc):
        i = n_real + 2 * b
        margin[i : i + 2] = 1.0 - math.sqrt(abs(float(np.linalg.det(m.A[i : i + 2, i : i + 2]))))
    ok = bool(np.all(np.isfinite(m.rho)) and np.all(m.rho < margin))
    if _DEBUG:
        print(f"kstep screen: rho {m.rho} against the modes' margins {margin}: {'try' if ok else 'skip'}")
    return ok


def _cell_model(J: ca.Function, Jp: Program, Fp: Program, r: np.ndarray, dom: np.ndarray, v_lo: np.ndarray,
                v_hi: np.ndarray, frame_slack: np.ndarray, sub_boxes: int) -> StepModel:  # fmt: skip
    """The linear model of one cell (inputs in [v_lo, v_hi]) with its remainder over |s| <= dom."""
    ns, nv = dom.size, v_lo.size
    v_c = 0.5 * (v_lo + v_hi)
    Jm = np.asarray(J(np.zeros(ns), r, v_c))
    A, B = Jm[:, :ns], Jm[:, ns:]
    f0 = np.asarray(Fp_value(Fp, np.zeros(ns), r, v_c))
    half = up(np.maximum(v_hi - v_c, v_c - v_lo))
    D = B * half[None, :]
    D = D[:, np.any(D != 0.0, axis=0)]
    lo, hi = sub_boxes_of(dom, sub_boxes)
    N = lo.shape[1]
    rb = Box.of(np.broadcast_to(r[:, None], (r.size, N)))
    Vb = Box(np.broadcast_to(v_lo[:, None], (nv, N)).copy(), np.broadcast_to(v_hi[:, None], (nv, N)).copy())
    Ji = enclose(Jp, [Box(lo, hi), rb, Vb])[0]
    Jlo = np.asarray(Ji.lo).reshape(ns, ns + nv, N, order="F")
    Jhi = np.asarray(Ji.hi).reshape(ns, ns + nv, N, order="F")
    dJ = up(np.maximum(np.abs(Jlo - Jm[:, :, None]), np.abs(Jhi - Jm[:, :, None])))
    dJ = np.where(np.isfinite(dJ), dJ, np.inf)
    mid = 0.5 * (lo + hi)  # any point of the sub-box (the mean-value form holds about it)
    w = np.concatenate([up(np.maximum(hi - mid, mid - lo)), np.broadcast_to(half[:, None], (nv, N))])
    fm = enclose(Fp, [Box.of(mid), rb, Box.of(np.broadcast_to(v_c[:, None], (nv, N)).copy())])[0]
    fl, fh = np.asarray(fm.lo).reshape(ns, N), np.asarray(fm.hi).reshape(ns, N)
    lin = f0[:, None] + A @ mid
    lin_err = up(2.0 * (ns + 3) * 2.0**-53 * (np.abs(f0)[:, None] + np.abs(A) @ np.abs(mid)))
    off = up(np.maximum(np.abs(fh - lin), np.abs(lin - fl)) + lin_err)
    within = up(np.einsum("ikn,kn->in", dJ, w) * (1.0 + 2.0 * (ns + nv + 2) * 2.0**-53))
    each = up(off + within)
    rho = up(np.max(each, axis=1) + frame_slack)
    return StepModel(A, D, f0, rho), np.argmax(each, axis=1)


def sub_boxes_of(dom: np.ndarray, sub_boxes: int) -> tuple[np.ndarray, np.ndarray]:
    """The sub-boxes of ``|s| <= dom`` the remainder is bounded over (``sub_boxes`` of them, about): lo, hi (ns, N)."""
    ns = dom.size
    split = max(1, int(math.floor(sub_boxes ** (1.0 / ns) + 1e-9)))
    edges = [np.linspace(-d, d, split + 1) for d in dom]
    cells = np.array(list(itertools.product(range(split), repeat=ns))).T  # (ns, N)
    lo = np.array([edges[i][cells[i]] for i in range(ns)])
    hi = np.array([edges[i][cells[i] + 1] for i in range(ns)])
    return np.minimum(lo, hi), np.maximum(lo, hi)


def Fp_value(Fp: Program, s: np.ndarray, r: np.ndarray, v: np.ndarray) -> np.ndarray:  # noqa: N802
    """The check outputs at a point, in floats (the middle of the interval evaluation: any float vector serves as
    the model's constant; the remainder covers the rest)."""
    out = enclose(Fp, [Box.of(s), Box.of(r), Box.of(v)])[0]
    return 0.5 * (np.asarray(out.lo).ravel() + np.asarray(out.hi).ravel())


def multistep_set(pr: object, lm: object, held: np.ndarray, kappa: float) -> MultiStepSet | None:
    """The k-step set of the proven one-period set ``pr`` (see the module), or None when none is proven or it is
    not smaller along the position than the one-step set. ``kappa``: the modal inverse's error of ``pr``'s basis.
    Its work is bounded by counts, not by time (a loaded machine gives the same set): K_STEPS windows, at most
    DOMAIN_ROUNDS domains, CELLS models of SUB_BOXES sub-boxes each, the basis search's evaluations."""
    t0 = time.perf_counter()
    imap, r = pr.imap, pr.r
    if not pr.proven or imap is None or imap.Gc is None or np.any(held != "") or imap.jumps:
        return None  # held coordinates, or a map that jumps (no mean-value form across a jump): not here
    ns, n_real, n_disc = imap.ns, imap.n_real, imap.n_disc
    nfree = imap.u_lo.size - len(lm.inputs.names)
    J, Jp, Fp = _programs(imap)
    rr = np.concatenate([r[:n_real], np.repeat(r[n_real:], 2)])  # per s: its radius (each disc's pair alike)
    V = pr.V * rr[None, :]  # error state (and modes' estimates) per s
    n_e = len(lm.names)
    L_state = V[:n_e]
    # what the slow coordinates and the plant's parameters add to each error state (they are not coordinates of s)
    th_reach = np.zeros(0)
    if pr.slow.size:
        th_reach = np.maximum(np.abs(pr.theta_box[0][pr.slow] - pr.theta0[pr.slow]),
                              np.abs(pr.theta_box[1][pr.slow] - pr.theta0[pr.slow]))  # fmt: skip
    p_idx = lm.inputs.index("p")
    p_half = np.array([max(abs(lm.inputs.lo[j] - lm.p0[q]), abs(lm.inputs.hi[j] - lm.p0[q])) for q, j in
                       enumerate(p_idx)])  # fmt: skip
    extra = up(np.abs(pr.V_th[:n_e]) @ th_reach if th_reach.size else np.zeros(n_e))
    if p_idx:
        extra = up(extra + np.abs(pr.C_p) @ p_half)
    pos = [i for i, n in enumerate(lm.names) if n.startswith("pos_")]
    one_step = np.max(np.maximum(pr.centre[pos] - pr.state_hull[0][pos], pr.state_hull[1][pos] - pr.centre[pos]))
    reach = float(np.max(th_reach + pr.increment[pr.slow], initial=0.0)) if pr.slow.size else 0.0
    # the free slow coordinates' cells, each widened by what they move in k samples
    inc = pr.increment[pr.slow] if pr.slow.size else np.zeros(0)
    best = None
    if not _worth_trying(J, Jp, Fp, r, imap, n_real, n_disc, _cells(imap, nfree, 0, inc, 1)[0]):
        return None
    for k in K_STEPS:
        combos = _cells(imap, nfree, k, inc, CELLS)
        dom = np.ones(ns)
        models = P = rad = None
        for _ in range(DOMAIN_ROUNDS):
            plo, phi = _polar(-dom, dom, n_real, n_disc)
            rlo, rhi = pr.remainder(np.concatenate([plo, imap.u_lo])[:, None],
                                    np.concatenate([phi, imap.u_hi])[:, None], r)  # fmt: skip
            v_lo_all, v_hi_all = rlo[ns:, 0], rhi[ns:, 0]
            slack = up(kappa * max(float(np.max(dom * np.concatenate([r[:n_real], np.repeat(r[n_real:], 2)]))),
                                   reach) / rr)  # fmt: skip
            models, ranges, heaviest = [], [], []
            for combo in combos:
                v_lo, v_hi = v_lo_all.copy(), v_hi_all.copy()
                for q, (a, b) in enumerate(combo):
                    v_lo[q], v_hi[q] = a, b
                m_, at = _cell_model(J, Jp, Fp, r, dom, v_lo, v_hi, slack, SUB_BOXES)
                models.append(m_)
                heaviest.append(at)
                ranges.append((v_lo, v_hi))
            mid = models[len(models) // 2]
            # the basis chosen with this domain's remainder (the first from the identity, then from the last)
            if P is None:
                P = kstep_basis(mid, L_state[pos[0]], k, BASIS_STARTS, BASIS_EVALUATIONS)
            else:
                P = kstep_basis(mid, L_state[pos[0]], k, 1, BASIS_EVALUATIONS // 2, first=P)
            Q = np.linalg.inv(P)
            rad = kstep_radii(models, P, Q, k)
            if rad is None:
                models = None
                if _DEBUG:
                    print(f"kstep k={k}: no radii, rho {mid.rho}, dom {dom}")
                break
            s_hi, s_lo = kstep_extent(models, np.eye(ns), P, rad, k)
            hull = np.maximum(s_hi, s_lo)
            if _DEBUG:
                print(f"kstep k={k}: dom {dom}, hull {hull}, rho {mid.rho}, {time.perf_counter() - t0:.1f} s")
            if np.all(hull <= dom):
                break
            if float(np.max(hull / dom)) > DIVERGES:
                models = None
                break  # the remainder feeds the domain faster than the loop contracts it: no set
            dom = up(np.maximum(dom, hull * DOMAIN_PAD))
            models = None
        if models is None:
            continue
        kq = kstep_check(models, P, Q, inverse_error(P, Q), rad, k)
        if _DEBUG:
            print(f"kstep k={k}: holds {kq.holds}, worst/r {kq.worst / rad}")
        if not kq.holds:
            continue
        hi, lo = kstep_extent(models, L_state, P, rad, k)
        state_hi = up(pr.centre + up(hi + extra))
        state_lo = -up(-pr.centre + up(lo + extra))
        ext = float(np.max(np.maximum(state_hi[pos] - pr.centre[pos], pr.centre[pos] - state_lo[pos])))
        if _DEBUG:
            print(f"kstep k={k}: position half-extent {ext:.4g} counts (one-step {one_step:.4g})")
        if ext < one_step and (best is None or ext < best[0]):
            best = (ext, MultiStepSet(k, P, rad, tuple(models), dom, state_lo, state_hi, kq.worst, 0.0, tuple(ranges),
                                      slack=slack, heaviest=tuple(heaviest)))  # fmt: skip
    if best is None:
        return None
    ms = best[1]
    return replace(ms, seconds=time.perf_counter() - t0, radii=np.array(r, dtype=float))


#: sub-boxes of the k-step remainder re-checked by the second evaluator: in every cell, per coordinate, the one whose
#: bound is the cell's remainder, and this many more drawn at random (cell and sub-box)
RECHECK_RANDOM = 32


def recheck_remainder(pr: object, ms: MultiStepSet, extra: int = RECHECK_RANDOM, seed: int = 0) -> RemainderCheck:
    """The second evaluator (Arb, :func:`~adaptive_of.proof.remainder_bound`) on sub-boxes of the k-step set's
    remainder: in every cell, per coordinate, the sub-box whose bound is the cell's ``rho``, and ``extra`` drawn at
    random; each one's Arb bound must be within what the proof used for it, ``rho - slack`` (the modal inverse's
    share is added to every sub-box alike). The linear model's ``[A B]`` is the prover's (CasADi's float Jacobian at
    the cell's middle, which any float matrix may be: the remainder is what is checked)."""
    imap, r = pr.imap, pr.r
    J, jac, value = _programs(imap)
    ns = imap.ns
    lo, hi = sub_boxes_of(ms.domain, SUB_BOXES)
    heavy = list(dict.fromkeys((c, int(j)) for c, at in enumerate(ms.heaviest) for j in at))
    rng = np.random.default_rng(seed)
    drawn = [(int(rng.integers(len(ms.models))), int(rng.integers(lo.shape[1]))) for _ in range(extra)]
    picks = list(dict.fromkeys(heavy + drawn))
    worst, ok = 0.0, True
    for c, j in picks:
        m, (v_lo, v_hi) = ms.models[c], ms.inputs[c]
        v_c = 0.5 * (v_lo + v_hi)
        J0 = np.asarray(J(np.zeros(ns), r, v_c))
        if not np.array_equal(J0[:, :ns], m.A):
            raise AssertionError("the k-step model's A is not the map's Jacobian at the cell's middle")
        bound = remainder_bound(value, jac, lo[:, j], hi[:, j], r, v_lo, v_hi, m.f0, J0)
        used = -up(-(m.rho - ms.slack) + 4.0 * 2.0**-53 * m.rho)  # rounded down
        ok = ok and bool(np.all(bound <= used))
        with np.errstate(divide="ignore", invalid="ignore"):
            worst = max(worst, float(np.max(np.where(used > 0, bound / used, np.inf))))
    verdict = "each within" if ok else "not all within"
    summary = (f"the k-step set's remainder re-checked on {len(picks)} of its {len(ms.models)} x {lo.shape[1]} "
               f"sub-boxes (in each cell the one whose bound is its remainder, per coordinate: {len(heavy)}; and "
               f"{len(picks) - len(heavy)} at random) by the second evaluator (Arb "
               f"at 106 bits: the map at the sub-box's middle and its Jacobian over it, the mean-value form formed "
               f"again): {verdict} the bound the proof used (worst {worst:.10g} of it)")  # fmt: skip
    return RemainderCheck(len(picks), ok, worst, summary)


__all__ = ["MultiStepSet", "multistep_set", "recheck_remainder", "sub_boxes_of"]
