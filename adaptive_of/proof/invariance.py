"""A proof that a set is invariant under a map: mean-value forms over sub-boxes, refined and grown.

The set is a product, in normalised coordinates ``s`` of a map's own choosing, of intervals
``s_i in [-1, 1]`` (a real coordinate of radius ``r_i``) and discs (a pair in polar form,
``rho in [0, 1]``, ``psi in [-pi, pi]``, of radius ``r_b``). The map is a CasADi Function
``G(s, r, u) -> (check, extra)``: ``u`` are the other inputs, each an interval (quantisation
errors, parameters, an exogenous signal, a remainder supplied per box); ``check`` is, for each
real coordinate, its image divided by its radius and, for each disc, the squared norm of its
image divided by its squared radius: the set is invariant when every ``|check|`` is below 1
over the whole set and every ``u``. ``extra`` are further outputs whose range over the set the
caller wants (an estimate's increment per sample).

The method: the set times the inputs' box is covered by boxes; on each, ``G`` is enclosed by its
mean-value form ``G(m) + J(B) (B - m)`` (``J`` the interval walk of CasADi's Jacobian of the
:func:`~adaptive_of.proof.derivatives.clarke_form`), intersected with the natural interval
walk of ``G``. A box whose enclosure sticks out is split where the form's overestimate comes
from; where the linear part of the image itself sticks out, the radius grows (the set takes
the map's own shape). Proven: every box inside. Every bound is outward-rounded
(:mod:`adaptive_of.proof.enclosure`), and a box on which a jump of ``G`` (a comparison,
``sign``) is undecided is never counted as inside.
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .derivatives import continuous_signs, jacobian_function, switches
from .elementary import down, up
from .enclosure import Box, Program, enclose

_DEBUG = bool(__import__("os").environ.get("AOF_PROOF_DEBUG"))
GROWTH = 1.002  # a radius grows at least by this factor when the linear part of its image sticks out
AIM = 0.6
TARGET = 0.7  # once CROWDED, a coordinate whose sampled image takes more than this share of its margin grows too
CROWDED = 1000  # boxes: from here on room is cheaper than boxes
CROWDED_GROWTH = 1.5  # ... by at most this factor a round
#: Grow a coordinate whose enclosure (not its map) sticks out? Measured: it made maglev, two_mass_springs and a
#: tracking loop diverge; off.
SPILL = False
MAX_BOXES = 20000
MAX_ROUNDS = 80


def _keep_heap() -> None:
    """Keep freed NumPy arrays on the heap: glibc gives every freed block above 128 kB back to the OS and
    maps it again on the next allocation, which made these walks 50 to 100 times slower on the test machine."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, (1 << 31) - 1)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):  # not glibc: nothing to tune
        pass


@dataclass(frozen=True, eq=False)
class InvariantMap:
    """``G`` and what the prover needs of it (see the module): the set's shape and the inputs' ranges.

    Parameters
    ----------
    G : casadi.Function
        ``(s, r, u) -> (check, extra)``.
    n_real, n_disc : int
        Real coordinates, then discs (two entries of ``s`` each: rho, psi), in that order in ``s``; ``r`` has
        ``n_real + n_disc`` radii and ``check`` as many entries, in the same order.
    u_lo, u_hi : numpy.ndarray
        The range of each input.
    cut : tuple of bool
        Per input: may the prover split its range (a parameter the image depends on nonlinearly).
    grow : tuple of bool
        Per radius: may it grow (False: a fixed box, an estimate's projection box).
    """

    G: ca.Function
    n_real: int
    n_disc: int
    u_lo: np.ndarray
    u_hi: np.ndarray
    cut: tuple[bool, ...]
    grow: tuple[bool, ...]
    value: Program = field(init=False)
    jac: Program = field(init=False)
    jumps: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        ns = self.n_real + 2 * self.n_disc
        object.__setattr__(self, "value", Program.of(self.G))
        J = jacobian_function(self.G, [0, 2], out=0)
        object.__setattr__(self, "jac", Program.of(J))
        if self.G.nnz_out(0) != self.n_real + 2 * self.n_disc:
            raise ValueError("G's check output: one entry per real coordinate, then each disc's pair")
        jx = jacobian_function(self.G, [0, 2], out=1) if self.G.nnz_out(1) else None
        object.__setattr__(self, "_jac_extra", Program.of(jx) if jx is not None else None)
        bad = sorted(set(switches(self.G)) - continuous_signs(self.G))
        object.__setattr__(self, "jumps", tuple(bad))
        if self.G.nnz_in(0) != ns or self.G.nnz_in(1) != self.n_real + self.n_disc:
            raise ValueError("G's inputs do not match the set's shape")

    @property
    def ns(self) -> int:
        return self.n_real + 2 * self.n_disc

    @property
    def nu(self) -> int:
        return int(self.G.nnz_in(2))

    def domain(self) -> tuple[np.ndarray, np.ndarray]:
        """The whole set times the inputs' box, as one box (rows: s, then u)."""
        lo = np.concatenate([-np.ones(self.n_real), np.tile([0.0, -np.pi], self.n_disc), self.u_lo])
        hi = np.concatenate([np.ones(self.n_real), np.tile([1.0, np.pi], self.n_disc), self.u_hi])
        return lo, hi


@dataclass(frozen=True)
class Enclosure:
    """The map over a set of boxes (columns): per set coordinate (real ones, then discs) a bound and a sample."""

    bound: np.ndarray  # (n_real + n_disc, boxes): |image| / r of a real coordinate, |image|^2 / r^2 of a disc
    sampled: np.ndarray  # the same of the map's own value at its linear part's worst vertices: a value it takes
    extra: Box
    jump: np.ndarray  # per box: an undecided jump (never inside)
    score: np.ndarray  # (dims, boxes): where each box's overestimate comes from
    lo: np.ndarray  # the boxes as evaluated (the per-box inputs filled in)
    hi: np.ndarray


_MAPPED: dict[tuple[int, int], ca.Function] = {}


def _mapped(m: InvariantMap, P: int) -> ca.Function:
    key = (id(m), P)
    if key not in _MAPPED:
        if len(_MAPPED) > 64:
            _MAPPED.clear()
        g = ca.Function("g", m.G.sx_in(), [m.G.call(m.G.sx_in())[0]])
        _MAPPED[key] = g.map(P)
    return _MAPPED[key]


def _mag(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.maximum(np.abs(lo), np.abs(hi))


def enclose_boxes(m: InvariantMap, r: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  extra_inputs: Callable | None = None, want_extra: bool = False) -> Enclosure:  # fmt: skip
    """Bounds of ``m.G`` over boxes ``[lo, hi]`` (rows: s then u; one column per box); see the module.

    A real coordinate: the mean-value form ``G(m) + J (B - m)`` intersected with the natural walk. A disc, whose
    pair (a, b) G gives: ``|G(m) + J d|^2 <= |G(m)|^2 + 2 sum_k |(G(m)^T J)_k| rad_k + sum_i (|J_i| rad)^2``, a
    second-order form in which a rotation's tangential motion cancels (the natural walk's rectangle is its other
    bound). ``extra_inputs(lo, hi, r) -> (lo, hi)`` may replace input rows per box (a remainder that depends on
    the box).
    """
    ns, N, nr, nd = m.ns, lo.shape[1], m.n_real, m.n_disc
    if extra_inputs is not None:
        lo, hi = extra_inputs(lo, hi, r)
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, 0.5 * (lo + hi), 0.0)
    mid = np.minimum(np.maximum(mid, lo), hi)
    with np.errstate(invalid="ignore"):
        rad = np.where(finite, up(np.maximum(mid - lo, hi - mid)), np.inf)
    rb = Box.of(np.broadcast_to(r[:, None], (len(r), N)))
    box_s, box_u = Box(lo[:ns], hi[:ns]), Box(lo[ns:], hi[ns:])
    c_mid, x_mid = enclose(m.value, [Box.of(mid[:ns]), rb, Box.of(mid[ns:])])
    undecided = np.zeros(N, dtype=bool)
    jumps = set(m.jumps)

    def watch(ins, v: Box) -> None:  # noqa: ANN001
        nonlocal undecided
        if ins.index in jumps:
            undecided |= v.lo != v.hi

    c_nat, x_nat = enclose(m.value, [box_s, rb, box_u], watch if jumps else None)
    nout = m.G.nnz_out(0)
    J = enclose(m.jac, [box_s, rb, box_u])[0]  # (nout * n, N), column-major
    n = lo.shape[0]
    Jl = J.lo.reshape(n, nout, N).transpose(1, 0, 2)
    Jh = J.hi.reshape(n, nout, N).transpose(1, 0, 2)
    cut = np.concatenate([np.zeros(ns, dtype=bool), np.array(m.cut, dtype=bool)])
    with np.errstate(invalid="ignore", over="ignore"):
        Jm = _mag(Jl, Jh)
        spread = up(np.sum(up(Jm * rad[None]), axis=1) * (1 + 1e-15))  # (out, boxes): sum_k |J_k| rad_k, outward
        bound = np.empty((nr + nd, N))
        # real coordinates
        lo_mv, hi_mv = down(c_mid.lo[:nr] - spread[:nr]), up(c_mid.hi[:nr] + spread[:nr])
        bound[:nr] = np.minimum(_mag(lo_mv, hi_mv), _mag(c_nat.lo[:nr], c_nat.hi[:nr]))
        # discs
        for b in range(nd):
            ia, ib = nr + 2 * b, nr + 2 * b + 1
            ym_a, ym_b = (c_mid.lo[ia], c_mid.hi[ia]), (c_mid.lo[ib], c_mid.hi[ib])
            # (G(m)^T J)_k as an interval: ym_a J_ak + ym_b J_bk
            ca_ = _imul(ym_a, (Jl[ia], Jh[ia]))
            cb_ = _imul(ym_b, (Jl[ib], Jh[ib]))
            cross = _mag(down(ca_[0] + cb_[0]), up(ca_[1] + cb_[1]))
            base = up(up(_mag(*ym_a) ** 2) + up(_mag(*ym_b) ** 2))
            form = up(base + up(2.0 * up(np.sum(up(cross * rad), axis=0))) + up(spread[ia] ** 2) + up(spread[ib] ** 2))
            rect = up(up(_mag(c_nat.lo[ia], c_nat.hi[ia]) ** 2) + up(_mag(c_nat.lo[ib], c_nat.hi[ib]) ** 2))
            bound[nr + b] = np.minimum(form, rect)
        bound = np.where(np.isnan(bound), np.inf, bound)
        lin = np.abs(0.5 * (Jl + Jh)) * rad[None]  # (out, dims, boxes)
        # each dimension's share of what cutting it would remove: the form's overestimate, and for a parameter its
        # whole spread
        score = np.sum(np.where(np.isfinite(Jh - Jl), (Jh - Jl), 0.0) * np.where(np.isfinite(rad), rad, 0.0)[None]
                       + np.where(cut[None, :, None] & np.isfinite(lin), lin, 0.0), axis=0)  # fmt: skip
        # the map itself at the vertex that its linear part says is the worst for each output, up and down: a value
        # the image takes (if it leaves the set there, the set must grow; else the excess is the form's)
        sgn = np.where(np.isfinite(Jl + Jh), np.sign(0.5 * (Jl + Jh)), 0.0)
        step = np.where(np.isfinite(rad), rad, 0.0)
    pts = np.concatenate([mid[None], mid[None] + sgn * step[None], mid[None] - sgn * step[None]], axis=0)
    pts = np.minimum(
        np.maximum(pts, np.where(np.isfinite(lo), lo, mid)[None]), np.where(np.isfinite(hi), hi, mid)[None]
    )
    P = pts.shape[0] * N
    flat = pts.transpose(1, 0, 2).reshape(n, P)
    vals = np.asarray(_mapped(m, P)(flat[:ns], np.broadcast_to(r[:, None], (len(r), P)), flat[ns:]))
    vals = vals.reshape(nout, pts.shape[0], N)
    sampled = np.empty((nr + nd, N))
    sampled[:nr] = np.max(np.abs(vals[:nr]), axis=1)
    for b in range(nd):
        ia = nr + 2 * b
        sampled[nr + b] = np.max(vals[ia] ** 2 + vals[ia + 1] ** 2, axis=0)
    sampled = np.where(np.isfinite(sampled), sampled, np.inf)
    extra = x_nat
    if want_extra and m._jac_extra is not None:
        Jx = enclose(m._jac_extra, [box_s, rb, box_u])[0]
        nx = m.G.nnz_out(1)
        mx = _mag(Jx.lo, Jx.hi).reshape(n, nx, N).transpose(1, 0, 2)
        sx = up(np.sum(up(mx * rad[None]), axis=1) * (1 + 1e-15))
        extra = Box(np.maximum(down(x_mid.lo - sx), x_nat.lo), np.minimum(up(x_mid.hi + sx), x_nat.hi))
    return Enclosure(bound, sampled, extra, undecided, score, lo, hi)


def _imul(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """[a] [b] outward, a of shape (N,) broadcast over b's rows (dims, N)."""
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return down(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))), up(
        np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    )


@dataclass(frozen=True)
class Proof:
    """The outcome of :func:`prove`: proven or not, the radii, the boxes that cover the set."""

    proven: bool
    r: np.ndarray
    lo: np.ndarray  # the final boxes (rows: s then u)
    hi: np.ndarray
    worst: np.ndarray  # per check output: the largest |check| over the boxes (< 1 when proven)
    extra: Box  # the hull over the boxes of each extra output
    rounds: int
    seconds: float
    why: str = ""
    evaluated: tuple[np.ndarray, np.ndarray] | None = None  # the final boxes with their per-box inputs (a re-check's)

    @property
    def boxes(self) -> int:
        return int(self.lo.shape[1])


def prove(m: InvariantMap, r0: np.ndarray, r_max: np.ndarray, initial_cuts: dict[int, int] | None = None,
          extra_inputs: Callable | None = None, max_boxes: int = MAX_BOXES, max_rounds: int = MAX_ROUNDS,
          budget_s: float = 60.0, inside: float = 1.0, contraction: np.ndarray | None = None,
          crowded: int = CROWDED) -> Proof:  # fmt: skip
    """Prove the set of radii (at least ``r0``, at most ``r_max``) invariant under ``m``; see the module.

    ``initial_cuts``: row -> pieces the domain is cut into along that row before the first round (a disc's angle,
    an estimate's range); ``inside``: the bound every ``|check|`` must stay below (1, or less to leave a margin);
    ``contraction``: per radius, the factor its coordinate's linear part shrinks by in one step (|lambda|), so
    that a radius grows at once to where its drive takes :data:`AIM` of that contraction's margin; ``crowded``: from
    this many boxes on, a tight coordinate grows rather than the boxes being split further (a larger set, a
    faster proof).
    Returns the proof, or where it stopped and why.
    """
    _keep_heap()
    t0 = time.perf_counter()
    lo, hi = m.domain()
    lo, hi = lo[:, None], hi[:, None]
    for row, k in (initial_cuts or {}).items():
        lo, hi = _cut(lo, hi, row, k)
    r = np.array(r0, dtype=float)
    grow = np.array(m.grow, dtype=bool)
    splittable = np.concatenate([np.ones(m.ns, dtype=bool), np.array(m.cut, dtype=bool)])
    disc = np.concatenate([np.zeros(m.n_real, dtype=bool), np.ones(m.n_disc, dtype=bool)])
    widened = np.zeros(m.n_real + m.n_disc, dtype=bool)
    why = ""
    enc = None
    for rounds in range(1, max_rounds + 1):
        enc = enclose_boxes(m, r, lo, hi, extra_inputs)
        mag = enc.bound
        ok = np.all(mag < np.where(disc, inside**2, inside)[:, None], axis=0) & ~enc.jump
        if np.all(ok):
            return Proof(True, r, lo, hi, np.max(mag, axis=1), _extra(m, r, lo, hi, extra_inputs), rounds,
                         time.perf_counter() - t0, "", (enc.lo, enc.hi))  # fmt: skip
        if time.perf_counter() - t0 > budget_s:
            why = f"out of time ({budget_s:g} s)"
            break
        # the map itself leaving the set (at a vertex): the set grows (its radius, in that coordinate); else the
        # enclosure's excess is the mean-value form's, and the box is split where that comes from
        lin = np.max(enc.sampled, axis=1)
        if _DEBUG:
            print(
                f"round {rounds}: boxes {lo.shape[1]}, r {np.array2string(r, precision=4)}, worst "
                f"{np.array2string(np.max(mag, axis=1), precision=6)}, linear {np.array2string(lin, precision=6)}, "
                f"jump {int(np.sum(enc.jump))}"
            )
        need = np.where(disc, np.sqrt(np.maximum(lin, 0.0)), lin)  # a disc's check is a squared norm ratio
        kappa = np.zeros_like(r) if contraction is None else np.minimum(np.asarray(contraction, float), 1.0 - 1e-12)
        factor = np.maximum(GROWTH, (need - kappa) / (AIM * (1.0 - kappa)))
        # grow where the map leaves the set, or where it leaves less than a share of the contraction's margin (the
        # mean-value forms need room: a set whose image fills it is proven only with very many boxes)
        tight = need > kappa + TARGET * (1.0 - kappa)
        roomy = tight & (lo.shape[1] >= crowded) & ~widened  # room for the forms, once per coordinate
        new_r = np.where(grow & ((need > inside) | roomy), r * factor, r)
        widened |= roomy
        if SPILL and lo.shape[1] >= crowded and not np.any(new_r > r):
            # crowded and no coordinate tight by its samples: those whose enclosure still sticks out get room (a
            # small coordinate that a large one's curvature spills into)
            worst = np.max(mag, axis=1)
            worst = np.where(disc, np.sqrt(np.maximum(worst, 0.0)), worst)
            spill = np.minimum(np.maximum(GROWTH, (worst - kappa) / (AIM * (1.0 - kappa))), CROWDED_GROWTH)
            new_r = np.where(grow & (worst >= inside), r * spill, r)
        if np.any(new_r > r_max):
            k = int(np.argmax(new_r / r_max))
            why = f"coordinate {k} grows beyond its largest radius ({new_r[k]:.4g} > {r_max[k]:.4g})"
            break
        if np.any(~grow & (lin > 1.0)):
            k = int(np.flatnonzero(~grow & (lin > 1.0))[0])
            why = f"coordinate {k} (a fixed radius) is left by its linear image ({lin[k]:.6g})"
            break
        grew = np.any(new_r > r)
        r = new_r
        if grew:
            continue
        # the form's overestimate: split the failing boxes where it comes from
        fail = np.flatnonzero(~ok)
        if lo.shape[1] + fail.size > max_boxes:
            why = f"more than {max_boxes} boxes needed"
            break
        score = np.where(splittable[:, None], enc.score[:, fail], -1.0)
        dims = np.argmax(score, axis=0)
        if _DEBUG:
            print("   split dims", np.bincount(dims, minlength=lo.shape[0]).tolist())
        keep = np.setdiff1d(np.arange(lo.shape[1]), fail)
        mid = 0.5 * (lo[dims, fail] + hi[dims, fail])
        lo_a, hi_a = lo[:, fail].copy(), hi[:, fail].copy()
        lo_b, hi_b = lo[:, fail].copy(), hi[:, fail].copy()
        hi_a[dims, np.arange(fail.size)] = mid
        lo_b[dims, np.arange(fail.size)] = mid
        lo = np.hstack([lo[:, keep], lo_a, lo_b])
        hi = np.hstack([hi[:, keep], hi_a, hi_b])
    else:
        why = f"not proven in {max_rounds} rounds"
    worst = np.max(enc.bound, axis=1) if enc is not None else r * np.inf
    return Proof(False, r, lo, hi, worst, Box.of(np.full(m.G.nnz_out(1), -np.inf), np.full(m.G.nnz_out(1), np.inf)),
                 rounds, time.perf_counter() - t0, why)  # fmt: skip


def _extra(m: InvariantMap, r: np.ndarray, lo: np.ndarray, hi: np.ndarray, extra_inputs: Callable | None) -> Box:
    if not m.G.nnz_out(1):
        return Box.of(np.zeros(0))
    enc = enclose_boxes(m, r, lo, hi, extra_inputs, want_extra=True)
    return Box(np.min(enc.extra.lo, axis=1), np.max(enc.extra.hi, axis=1))


def _cut(lo: np.ndarray, hi: np.ndarray, row: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Every box cut into k equal pieces along ``row``."""
    if k <= 1:
        return lo, hi
    edges = [lo[row] + (hi[row] - lo[row]) * (j / k) for j in range(k + 1)]
    los, his = [], []
    for j in range(k):
        a, b = lo.copy(), hi.copy()
        a[row], b[row] = edges[j], edges[j + 1] if j + 1 < k else hi[row]
        los.append(a)
        his.append(b)
    return np.hstack(los), np.hstack(his)
