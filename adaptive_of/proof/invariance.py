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
walk of ``G`` and, on a box where every switch of ``G`` is decided (``G`` smooth there), with
its second-order Taylor form (:class:`SecondOrder`): ``G(m) + G'(m) (B - m)`` at the point ``m``
(the map's own linear part, exact up to rounding) plus ``1/2 |G''(B)| rad rad`` (the curvature
alone overestimated), in coordinates where the map is nearly linear (each disc's point in
Cartesian coordinates, turned to the box's middle angle; a disc bounded by the largest singular
value of its own block over its arc, not its box's corner). Measured on the CMG rotor's loop:
the interval walk of ``J`` over a box was 20 to 60 times wider than its true range (the walk
loses the correlation of its entries, and the modal change of coordinates amplifies that), so
the mean-value form needed more than 20000 boxes; the second-order form proves it in 24.
A box whose enclosure sticks out is split where the form's overestimate comes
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

from .derivatives import JUMPS, clarke_form, continuous_signs, jacobian_function, switches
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
# a failing coordinate whose excess over its bound is still above STALL_SHRINK of what it was STALL_ROUNDS rounds of
# cutting before (shrunk by less than a fifth) is stalled: the excess is its drive's, not the boxes'. A stall of a
# coordinate the caller allows room gives room to those, where it fits their largest radius
STALL_ROUNDS = 3
STALL_SHRINK = 0.8
#: Boxes enclosed at most by one proof (summed over its rounds): its work budget. A count, so that a proof decides
#: the same on a loaded machine as on a quiet one (the wall clock is only the outer :class:`WallClockCap`).
MAX_WORK = 20000
#: An input of G whose range is narrower than this (relative) enters the second-order form by its mean-value term
#: alone (the step's round-off, a remainder): the Hessian is over the set's coordinates and the wide inputs.
NARROW = 1e-9
FAINT = 1e-6  # ... and a coordinate or input that moves no check by more than this over the domain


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
    Gc : casadi.Function, optional
        ``G`` with each disc's pair of ``s`` in Cartesian coordinates (the point ``(a, b)`` of the unit disc, not
        ``(rho, psi)``): what the second-order form expands the discs in (without it, only the real coordinates).
    labels : tuple of str, optional
        Per radius, what its coordinate is to a reader (an error mode, an estimate, a disc): what a failed proof
        names (without them, its index).
    """

    G: ca.Function
    n_real: int
    n_disc: int
    u_lo: np.ndarray
    u_hi: np.ndarray
    cut: tuple[bool, ...]
    grow: tuple[bool, ...]
    Gc: ca.Function | None = None
    labels: tuple[str, ...] = ()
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
        if self.labels and len(self.labels) != self.n_real + self.n_disc:
            raise ValueError(f"one label per radius ({self.n_real + self.n_disc}), got {len(self.labels)}")
        object.__setattr__(self, "_second", [])  # the second-order form, built at its first use (its radii)

    @property
    def ns(self) -> int:
        return self.n_real + 2 * self.n_disc

    @property
    def second(self) -> SecondOrder | None:
        """The second-order form, once :meth:`second_order` built it."""
        return self._second[0] if self._second else None

    def second_order(self, r: np.ndarray) -> SecondOrder:
        """The second-order form (built once, its coordinates chosen at these radii: see :class:`SecondOrder`)."""
        if not self._second:
            self._second.append(SecondOrder.of(self, r))
        return self._second[0]

    @property
    def nu(self) -> int:
        return int(self.G.nnz_in(2))

    def named(self, k: int) -> str:
        """Radius ``k``'s coordinate as a failed proof names it: its index, and its label when there is one."""
        return f"coordinate {k} ({self.labels[k]})" if self.labels else f"coordinate {k}"

    def domain(self) -> tuple[np.ndarray, np.ndarray]:
        """The whole set times the inputs' box, as one box (rows: s, then u)."""
        lo = np.concatenate([-np.ones(self.n_real), np.tile([0.0, -np.pi], self.n_disc), self.u_lo])
        hi = np.concatenate([np.ones(self.n_real), np.tile([1.0, np.pi], self.n_disc), self.u_hi])
        return lo, hi


@dataclass(frozen=True, eq=False)
class SecondOrder:
    """The second-order Taylor form of an :class:`InvariantMap`'s check outputs (see the module), in coordinates
    ``t`` where the map's image is nearly linear: the real coordinates, and each disc's point in Cartesian
    coordinates turned by the box's own middle angle (``rot = (c, s)`` per disc, so that the two are radial and
    tangential there: a thin box in the tangential one), from ``Gc`` (the map with Cartesian discs).

    ``point(t, r, u, rot)``: the outputs and their gradient in ``z = (t, u[wide])`` (walked at a box's middle);
    ``hessian``: each output's Hessian in ``z`` (walked over the box, the narrow inputs at their middle);
    ``smooth``: the outputs in Clarke form, whose switches (:data:`~adaptive_of.proof.derivatives.JUMPS`, ``fabs``)
    ``kinks`` lists: a box on which one is undecided takes no second-order form (a kink inside: no Hessian bounds
    it). ``discs``: whether the discs take it (the map came with ``Gc``).
    """

    wide: np.ndarray  # rows of (s, u) in z, in order
    point: Program
    hessian: Program
    smooth: Program
    kinks: tuple[tuple[int, str], ...]  # (instruction index in ``smooth``, its operation)
    discs: bool

    @classmethod
    def of(cls, m: InvariantMap, r: np.ndarray) -> SecondOrder:
        ns, nr, nd = m.ns, m.n_real, m.n_disc
        width = m.u_hi - m.u_lo
        big = NARROW * np.maximum(1.0, np.abs(m.u_lo) + np.abs(m.u_hi))
        wide = np.isfinite(width) & (width > big)
        # a real coordinate or an input along which the Jacobian at the middle of the domain changes by less than
        # FAINT over its range (a central difference; linear in it, as a reference generator's coordinate is): narrow
        # too, its part the mean-value term (exact for a linear one), and a smaller Hessian
        lo, hi = m.domain()
        ok = np.isfinite(lo) & np.isfinite(hi)
        with np.errstate(invalid="ignore", over="ignore"):
            mid = np.where(ok, 0.5 * (lo + hi), 0.0)
            rad = np.where(ok, 0.5 * (hi - lo), 0.0)
        sx = m.G.sx_in()
        jf = ca.Function("j", sx, [ca.densify(ca.jacobian(m.G.call(sx)[0], ca.vertcat(sx[0], sx[2])))])
        faint = np.zeros(lo.size, dtype=bool)
        for k in list(range(nr)) + list(range(ns, lo.size)):
            if not ok[k] or rad[k] == 0.0:
                faint[k] = ok[k]
                continue
            a_, b_ = mid.copy(), mid.copy()
            a_[k] -= rad[k]
            b_[k] += rad[k]
            d = np.abs(np.asarray(jf(b_[:ns], r, b_[ns:])) - np.asarray(jf(a_[:ns], r, a_[ns:]))) * 0.5
            faint[k] = bool(np.all(np.isfinite(d))) and float(np.max(d @ np.where(ok, rad, 0.0))) < FAINT
        keep_s = np.ones(ns, dtype=bool)
        keep_s[:nr] = ~faint[:nr]
        wide_u = np.flatnonzero(wide & ~faint[ns:])
        wide = np.concatenate([np.flatnonzero(keep_s), ns + wide_u]).astype(int)
        t_in = np.flatnonzero(keep_s)
        base = m.Gc if m.Gc is not None else m.G
        g = clarke_form(base)
        s, r, u = g.sx_in()
        t = ca.SX.sym("t", ns)
        ts = ca.SX.sym("ts", t_in.size)  # the coordinates differentiated; the faint ones enter as parameters
        t = ca.vertcat(*[ts[int(np.flatnonzero(t_in == i)[0])] if keep_s[i] else ca.SX.sym(f"f{i}") for i in
                         range(ns)])  # fmt: skip
        faint_s = [t[i] for i in range(ns) if not keep_s[i]]
        rot = ca.SX.sym("rot", 2 * nd)
        parts = [t[i] for i in range(nr)]
        for b in range(nd):
            ur, ut, c_, s_ = t[nr + 2 * b], t[nr + 2 * b + 1], rot[2 * b], rot[2 * b + 1]
            parts += [c_ * ur - s_ * ut, s_ * ur + c_ * ut]
        y = g.call([ca.vertcat(*parts), r, u])[0]
        z = ca.vertcat(ts, u[wide_u.tolist()]) if wide_u.size else ts
        t_all = ca.vertcat(*[t[i] for i in range(ns)])  # the programs' first input: every coordinate
        del faint_s
        grad = ca.densify(ca.jacobian(y, z))
        hess = ca.cse(ca.vec(ca.densify(ca.jacobian(ca.vec(grad), z))))  # one graph: the outputs share their work
        point = Program.of(ca.Function("second_point", [t_all, r, u, rot], [y, ca.vec(grad)]))
        hessian = Program.of(ca.Function("second_hessian", [t_all, r, u, rot], [hess]))
        smooth = Program.of(ca.Function("second_smooth", [t_all, r, u, rot], [y]))
        kinks = tuple((ins.index, ins.name) for ins in smooth.instructions if ins.name in JUMPS or ins.name == "fabs")
        return cls(wide, point, hessian, smooth, kinks, m.Gc is not None or nd == 0)


def second_order_box(m: InvariantMap, lo: np.ndarray, hi: np.ndarray, mid: np.ndarray,
                     rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The boxes in :class:`SecondOrder`'s coordinates ``t`` (rows: t, then u; u as given): each disc's polar
    piece ``rho in [rho0, rho1], psi in psi_m +- h`` turned by ``psi_m``: radial in ``[rho0 cos h, rho1]``,
    tangential in ``+- rho1 sin h`` (widened by 1e-14 for the turn's rounded cosine and sine); and ``rot``."""
    ns, nr, nd = m.ns, m.n_real, m.n_disc
    t_lo, t_hi = lo.copy(), hi.copy()
    rot = np.zeros((2 * nd, lo.shape[1]))
    for b in range(nd):
        i_r, i_p = nr + 2 * b, nr + 2 * b + 1
        rho0, rho1 = np.maximum(lo[i_r], 0.0), hi[i_r]
        phi = mid[i_p]
        h = up(up(np.maximum(phi - lo[i_p], hi[i_p] - phi)) * (1 + 1e-14) + 1e-14)
        small = h < 0.5 * np.pi
        hs = np.where(small, h, 0.0)
        cos_h, sin_h = np.cos(hs) - 1e-15, np.minimum(np.sin(hs) + 1e-15, 1.0)
        r_lo = np.where(small, down(down(rho0 * cos_h) * (1 - 1e-14)), -up(rho1 * (1 + 1e-14)))
        r_hi = up(rho1 * (1 + 1e-14))
        t_half = np.where(small, up(up(rho1 * sin_h) * (1 + 1e-14)), r_hi)
        t_lo[i_r], t_hi[i_r] = np.minimum(r_lo, r_hi), r_hi
        t_lo[i_p], t_hi[i_p] = -t_half, t_half
        rot[2 * b], rot[2 * b + 1] = np.cos(phi), np.sin(phi)
    del ns
    with np.errstate(invalid="ignore", over="ignore"):  # an unbounded row (inf - inf) keeps the box's own middle
        t_mid = 0.5 * (t_lo + t_hi)
        t_mid = np.where(np.isfinite(t_mid), t_mid, mid)
        t_rad = np.where(np.isfinite(t_lo) & np.isfinite(t_hi), up(np.maximum(t_mid - t_lo, t_hi - t_mid)), rad)
    return t_lo, t_hi, np.stack([t_mid, t_rad]), rot


def _second_order(m: InvariantMap, r: np.ndarray, lo: np.ndarray, hi: np.ndarray, mid: np.ndarray,
                  rad: np.ndarray, Jl: np.ndarray, Jh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The second-order bound of every check over every box (inf where a switch is undecided) and, per dimension,
    the share of its curvature term (where a cut would help): see :class:`SecondOrder`."""
    so = m.second_order(r)
    ns, nr, nd, N = m.ns, m.n_real, m.n_disc, lo.shape[1]
    nout, nz, n = nr + 2 * nd, so.wide.size, lo.shape[0]
    rb = Box.of(np.broadcast_to(r[:, None], (len(r), N)))
    t_lo, t_hi, (t_mid, t_rad), rot = second_order_box(m, lo, hi, mid, rad)
    rb_rot = Box.of(rot)
    kinked = np.zeros(N, dtype=bool)
    kinks = dict(so.kinks)

    def watch(ins, v: Box) -> None:  # noqa: ANN001
        nonlocal kinked
        name = kinks.get(ins.index)
        if name == "fabs":  # |x| over a box whose x holds 0 inside: its value's low end is 0, its high end not
            kinked |= (v.lo <= 0.0) & (v.hi > 0.0)
        elif name is not None:
            kinked |= v.lo != v.hi

    enclose(so.smooth, [Box(t_lo[:ns], t_hi[:ns]), rb, Box(t_lo[ns:], t_hi[ns:]), rb_rot], watch)
    narrow = np.setdiff1d(np.arange(n), so.wide)
    h_lo, h_hi = t_lo.copy(), t_hi.copy()
    h_lo[narrow], h_hi[narrow] = mid[narrow], mid[narrow]  # their part is the mean-value term below
    y_m, g_m = enclose(so.point, [Box.of(t_mid[:ns]), rb, Box.of(t_mid[ns:]), rb_rot])
    H = enclose(so.hessian, [Box(h_lo[:ns], h_hi[:ns]), rb, Box(h_lo[ns:], h_hi[ns:]), rb_rot])[0]
    rz = t_rad[so.wide]
    with np.errstate(invalid="ignore", over="ignore"):
        Hm = _mag(H.lo, H.hi).reshape(nz, nz, nout, N).transpose(2, 1, 0, 3)  # (o, k, j): d2 y_o / dz_k dz_j
        Hm = np.where(np.isnan(Hm), np.inf, Hm)
        Gl = g_m.lo.reshape(nz, nout, N).transpose(1, 0, 2)
        Gh = g_m.hi.reshape(nz, nout, N).transpose(1, 0, 2)
        Gm = np.where(np.isnan(_mag(Gl, Gh)), np.inf, _mag(Gl, Gh))
        # (outputs, z, boxes): dimension k's share of the curvature term, 1/2 sum_j |H_okj| rz_k rz_j, each product
        # rounded up and summed by the one outward rule (the halving exact, then up for an underflow)
        curv = up(0.5 * _sum_up(up(up(Hm * rz[None, :, None, :]) * rz[None, None, :, :]), 2))
        curv = np.where(np.isnan(curv), np.inf, curv)
        e = _sum_up(curv, 1)
        lin = _sum_up(up(Gm * rz[None]), 1)
        if narrow.size:  # the narrow inputs: |d G / d u_k| over the box times their radius
            rest = _sum_up(up(_mag(Jl[:, narrow], Jh[:, narrow]) * rad[narrow][None]), 1)
            rest = np.where(np.isnan(rest), np.inf, rest)
        else:
            rest = np.zeros((nout, N))
        bound = np.empty((nr + nd, N))
        bound[:nr] = up(up(up(_mag(y_m.lo[:nr], y_m.hi[:nr]) + lin[:nr]) + e[:nr]) + rest[:nr])
        for b in range(nd):
            ia, ib = nr + 2 * b, nr + 2 * b + 1
            ym_a, ym_b = (y_m.lo[ia], y_m.hi[ia]), (y_m.lo[ib], y_m.hi[ib])
            lsq = _disc_square(ym_a, ym_b, (Gl[ia], Gh[ia]), (Gl[ib], Gh[ib]), rz, lin[ia], lin[ib])
            err = up(np.sqrt(up(up(up(e[ia] + rest[ia]) ** 2) + up(up(e[ib] + rest[ib]) ** 2))) * (1 + 1e-15))
            q = up(up(up(np.sqrt(lsq) * (1 + 1e-15)) + err) ** 2)
            # the norm form: the disc's own part J_own u over the piece (|u| <= rho1, not the box's corner), by the
            # largest singular value of J_own, plus the rest of the linear part at its own worst vertex
            i_r, i_p = nr + 2 * b, nr + 2 * b + 1
            k_r, k_t = (int(np.flatnonzero(so.wide == i)[0]) for i in (i_r, i_p))
            own = [(Gl[o, k], Gh[o, k]) for o in (ia, ib) for k in (k_r, k_t)]  # p, q (row a), r, s (row b)
            sq = [_imul(v, v) for v in own]
            frob = up(up(up(sq[0][1] + sq[1][1]) + sq[2][1]) + sq[3][1])
            ps, qr = _imul(own[0], own[3]), _imul(own[1], own[2])
            det_lo, det_hi = down(ps[0] - qr[1]), up(ps[1] - qr[0])
            det_min = np.where((det_lo <= 0.0) & (det_hi >= 0.0), 0.0, np.minimum(np.abs(det_lo), np.abs(det_hi)))
            disc_ = np.maximum(up(frob**2) - down(4.0 * down(det_min**2)), 0.0)
            sigma = up(np.sqrt(up(0.5 * up(frob + up(np.sqrt(up(disc_)) * (1 + 1e-15))))) * (1 + 1e-15))
            rho1 = up(np.maximum(np.abs(lo[i_r]), np.abs(hi[i_r])) * (1 + 1e-13))
            u_m = (t_mid[i_r], t_mid[i_p])
            others = np.ones(nz, dtype=bool)
            others[[k_r, k_t]] = False
            drive = []
            for o in (ia, ib):  # c0 = G(m) - J_own u_m, then the other coordinates' and inputs' linear part
                c0 = (y_m.lo[o], y_m.hi[o])
                for k, um in ((k_r, u_m[0]), (k_t, u_m[1])):
                    t_ = _imul((Gl[o, k], Gh[o, k]), (um, um))
                    c0 = (down(c0[0] - t_[1]), up(c0[1] - t_[0]))
                rest_o = _sum_up(up(Gm[o][others] * rz[others]), 0)
                drive.append(up(up(_mag(*c0) + rest_o) + up(e[o] + rest[o])))
            norm_form = up(up(up(sigma * rho1) + up(np.sqrt(up(up(drive[0] ** 2) + up(drive[1] ** 2))) * (1 + 1e-15)))
                           ** 2)  # fmt: skip
            q = np.minimum(q, norm_form)
            bound[nr + b] = q if so.discs else np.inf
        bound = np.where(np.isnan(bound) | kinked[None], np.inf, bound)
    share = np.zeros((n, N))
    share[so.wide] = np.where(np.isfinite(curv), curv, 0.0).sum(axis=0)
    return bound, share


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
                  extra_inputs: Callable | None = None, want_extra: bool = False,
                  only_above: float = -np.inf) -> Enclosure:  # fmt: skip
    """Bounds of ``m.G`` over boxes ``[lo, hi]`` (rows: s then u; one column per box); see the module.

    A real coordinate: the mean-value form ``G(m) + J (B - m)`` intersected with the natural walk. A disc, whose
    pair (a, b) G gives: ``|G(m) + J d|^2 <= |G(m)|^2 + 2 sum_k |(G(m)^T J)_k| rad_k + sum_i (|J_i| rad)^2``, a
    second-order form in which a rotation's tangential motion cancels (the natural walk's rectangle is its other
    bound). ``extra_inputs(lo, hi, r) -> (lo, hi)`` may replace input rows per box (a remainder that depends on
    the box). ``only_above``: the second-order form only on boxes whose mean-value bound is not below it (a disc:
    its square), the others keep the mean-value bound.
    """
    ns, N, nr, nd = m.ns, lo.shape[1], m.n_real, m.n_disc
    if extra_inputs is not None:
        lo, hi = extra_inputs(lo, hi, r)
    finite = np.isfinite(lo) & np.isfinite(hi)
    with np.errstate(invalid="ignore"):  # an unbounded input's -inf + inf: not used (where), no warning
        mid = np.where(finite, 0.5 * (lo + hi), 0.0)
        mid = np.minimum(np.maximum(mid, lo), hi)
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
        spread = _sum_up(up(Jm * rad[None]), 1)  # (out, boxes): sum_k |J_k| rad_k, outward
        bound = np.empty((nr + nd, N))
        # real coordinates
        lo_mv, hi_mv = down(c_mid.lo[:nr] - spread[:nr]), up(c_mid.hi[:nr] + spread[:nr])
        bound[:nr] = np.minimum(_mag(lo_mv, hi_mv), _mag(c_nat.lo[:nr], c_nat.hi[:nr]))
        # discs
        for b in range(nd):
            ia, ib = nr + 2 * b, nr + 2 * b + 1
            ym_a, ym_b = (c_mid.lo[ia], c_mid.hi[ia]), (c_mid.lo[ib], c_mid.hi[ib])
            form = _disc_square(ym_a, ym_b, (Jl[ia], Jh[ia]), (Jl[ib], Jh[ib]), rad, spread[ia], spread[ib])
            rect = up(up(_mag(c_nat.lo[ia], c_nat.hi[ia]) ** 2) + up(_mag(c_nat.lo[ib], c_nat.hi[ib]) ** 2))
            bound[nr + b] = np.minimum(form, rect)
        bound = np.where(np.isnan(bound), np.inf, bound)
        lin = np.abs(0.5 * (Jl + Jh)) * rad[None]  # (out, dims, boxes)
    second = share = None
    if m.Gc is not None or not m.n_disc:  # the second-order form where the mean-value form does not prove the box
        limit = np.concatenate([np.full(nr, only_above), np.full(nd, only_above**2)])[:, None]
        cols = np.flatnonzero(np.any(~(bound < limit), axis=0))
        second, share = np.full_like(bound, np.inf), np.zeros((n, N))
        if cols.size:
            second[:, cols], share[:, cols] = _second_order(
                m, r, lo[:, cols], hi[:, cols], mid[:, cols], rad[:, cols], Jl[:, :, cols], Jh[:, :, cols]
            )
    with np.errstate(invalid="ignore", over="ignore"):
        # each dimension's share of what cutting it would remove: the form's overestimate, and for a parameter its
        # whole spread
        score = np.sum(np.where(np.isfinite(Jh - Jl), (Jh - Jl), 0.0) * np.where(np.isfinite(rad), rad, 0.0)[None]
                       + np.where(cut[None, :, None] & np.isfinite(lin), lin, 0.0), axis=0)  # fmt: skip
        if second is not None:
            # where the second-order form is the tighter, its excess is its curvature term: cut where that is
            better = np.any(second < bound, axis=0)
            bound = np.minimum(bound, second)
            score = np.where(better[None], share, score)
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
        sx = _sum_up(up(mx * rad[None]), 1)
        extra = Box(np.maximum(down(x_mid.lo - sx), x_nat.lo), np.minimum(up(x_mid.hi + sx), x_nat.hi))
    return Enclosure(bound, sampled, extra, undecided, score, lo, hi)


def _sum_up(x: np.ndarray, axis: int) -> np.ndarray:
    """An upper bound on the exact sum of non-negative ``x`` along ``axis``: numpy's float sum of n terms is within
    a relative (n - 1) u / (1 - (n - 1) u) of it (u = 2**-53, pairwise or not), so 2 n u more, rounded up, covers it."""
    n = x.shape[axis]
    return up(np.sum(x, axis=axis) * (1.0 + 2.0 * (n + 1) * 2.0**-53))


def _disc_square(ym_a: tuple[np.ndarray, np.ndarray], ym_b: tuple[np.ndarray, np.ndarray],
                 g_a: tuple[np.ndarray, np.ndarray], g_b: tuple[np.ndarray, np.ndarray], rad: np.ndarray,
                 lin_a: np.ndarray, lin_b: np.ndarray) -> np.ndarray:  # fmt: skip
    """An upper bound on a disc's squared radius |y(m) + J d|^2 over |d_k| <= rad_k: |y(m)|^2, plus twice
    sum_k |(y(m)^T J)_k| rad_k, plus each row's linear spread (``lin``: sum_k |J_ik| rad_k) squared; ``ym``: the
    disc's pair at the middle, ``g``: the pair's rows of J (intervals, shape (inputs, boxes))."""
    ca_ = _imul(ym_a, g_a)
    cb_ = _imul(ym_b, g_b)
    cross = _mag(down(ca_[0] + cb_[0]), up(ca_[1] + cb_[1]))
    base = up(up(_mag(*ym_a) ** 2) + up(_mag(*ym_b) ** 2))
    return up(up(up(base + up(2.0 * _sum_up(up(cross * rad), 0))) + up(lin_a**2)) + up(lin_b**2))


def _imul(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """[a] [b] outward, a of shape (N,) broadcast over b's rows (dims, N)."""
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return down(np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))), up(
        np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    )


class WallClockCap:
    """An outer safety cap on the wall clock of a proof: the work budgets (counts) make every decision, this only
    stops a proof the machine's load slowed past it, once tripped for good, and its :attr:`why` says the result
    then depends on the load."""

    def __init__(self, seconds: float = float("inf")) -> None:
        self.seconds = float(seconds)
        self.started = time.perf_counter()
        self.tripped = False

    def spent(self) -> bool:
        """True once the cap's seconds have passed since it was made (and from then on)."""
        if not self.tripped and time.perf_counter() - self.started > self.seconds:
            self.tripped = True
        return self.tripped

    @property
    def why(self) -> str:
        return f"stopped by the wall-clock cap at {self.seconds:g} s (a load-dependent result)"

    def __repr__(self) -> str:
        return f"WallClockCap({self.seconds:g} s{', tripped' if self.tripped else ''})"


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
    work: int = 0  # boxes enclosed over the rounds (what max_work bounds)
    exhausted: bool = False  # stopped by max_work: a larger budget may prove it

    @property
    def boxes(self) -> int:
        return int(self.lo.shape[1])


def prove(m: InvariantMap, r0: np.ndarray, r_max: np.ndarray, initial_cuts: dict[int, int] | None = None,
          extra_inputs: Callable | None = None, max_boxes: int = MAX_BOXES, max_rounds: int = MAX_ROUNDS,
          max_work: int = MAX_WORK, inside: float = 1.0, contraction: np.ndarray | None = None,
          crowded: int = CROWDED, cap: WallClockCap | None = None,
          room_at_half_work: bool = True, room_when_stalled: bool | np.ndarray = True) -> Proof:  # fmt: skip
    """Prove the set of radii (at least ``r0``, at most ``r_max``) invariant under ``m``; see the module.

    ``initial_cuts``: row -> pieces the domain is cut into along that row before the first round (a disc's angle,
    an estimate's range); ``inside``: the bound every ``|check|`` must stay below (1, or less to leave a margin);
    ``contraction``: per radius, the factor its coordinate's linear part shrinks by in one step (|lambda|), so
    that a radius grows at once to where its drive takes :data:`AIM` of that contraction's margin; ``crowded``: from
    this many boxes on, a tight coordinate grows rather than the boxes being split further (a larger set, a
    faster proof), and also once half of ``max_work`` is spent unless ``room_at_half_work`` is False (a proof
    without growth), and once cutting stalls (:data:`STALL_ROUNDS`) where ``room_when_stalled`` is True (per
    radius, or one for all);
    ``max_work``: the boxes it may enclose over its rounds (a count: the same proof on any machine); ``cap``: the
    outer wall-clock cap (its stop is reported as such).
    Returns the proof, or where it stopped and why.
    """
    _keep_heap()
    if m.Gc is not None or not m.n_disc:
        m.second_order(np.asarray(r0, float))  # built once, before the clock of the rounds starts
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
    exhausted = False
    enc = None
    fresh = None  # the boxes' enclosure at these radii, kept over a round that only cuts (only new boxes walked)
    work = 0
    cut_worst: list[np.ndarray] = []  # each coordinate's worst bound over the rounds of cutting at these radii
    stall_room = np.broadcast_to(np.asarray(room_when_stalled, dtype=bool), r.shape)
    for rounds in range(1, max_rounds + 1):
        if fresh is None:
            work += lo.shape[1]
        enc = fresh if fresh is not None else enclose_boxes(m, r, lo, hi, extra_inputs, only_above=inside)
        fresh = None
        mag = enc.bound
        ok = np.all(mag < np.where(disc, inside**2, inside)[:, None], axis=0) & ~enc.jump
        if np.all(ok):
            return Proof(True, r, lo, hi, np.max(mag, axis=1), _extra(m, r, lo, hi, extra_inputs), rounds,
                         time.perf_counter() - t0, "", (enc.lo, enc.hi), work)  # fmt: skip
        if work >= max_work:
            why = f"out of work ({work} boxes enclosed, the budget {max_work})"
            exhausted = True
            break
        if cap is not None and cap.spent():
            why = cap.why
            break
        # the map itself leaving the set (at a vertex): the set grows (its radius, in that coordinate); else the
        # enclosure's excess is the mean-value form's, and the box is split where that comes from
        lin = np.max(enc.sampled, axis=1)
        if _DEBUG:
            _say_round(rounds, lo.shape[1], r, mag, lin, enc.jump)
        need = np.where(disc, np.sqrt(np.maximum(lin, 0.0)), lin)  # a disc's check is a squared norm ratio
        kappa = np.zeros_like(r) if contraction is None else np.minimum(np.asarray(contraction, float), 1.0 - 1e-12)
        factor = np.maximum(GROWTH, (need - kappa) / (AIM * (1.0 - kappa)))
        # grow where the map leaves the set, or where it leaves less than a share of the contraction's margin (the
        # mean-value forms need room: a set whose image fills it is proven only with very many boxes)
        tight = need > kappa + TARGET * (1.0 - kappa)
        # room for the forms, once per coordinate: when the boxes are crowded, or half the work is spent (a proof of
        # many rounds spends its budget before its boxes crowd), or the cuts stall (what sticks out is a drive)
        cut_worst.append(np.max(mag, axis=1))
        half = room_at_half_work and 2 * work >= max_work
        stall = np.any(_stalled(cut_worst, np.where(disc, inside**2, inside)) & stall_room)
        roomy = tight & ((lo.shape[1] >= crowded) | half | (stall & stall_room & (r * factor <= r_max))) & ~widened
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
            why = f"{m.named(k)} grows beyond its largest radius ({new_r[k]:.4g} > {r_max[k]:.4g})"
            break
        if np.any(~grow & (lin > 1.0)):
            k = int(np.flatnonzero(~grow & (lin > 1.0))[0])
            why = f"{m.named(k)} (a fixed radius) is left by its linear image ({lin[k]:.6g})"
            break
        grew = np.any(new_r > r)
        r = new_r
        if grew:
            cut_worst = []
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
        new = enclose_boxes(m, r, np.hstack([lo_a, lo_b]), np.hstack([hi_a, hi_b]), extra_inputs, only_above=inside)
        work += 2 * fail.size
        fresh = _joined(_taken(enc, keep), new)
    else:
        why = f"not proven in {max_rounds} rounds"
    worst = np.max(enc.bound, axis=1) if enc is not None else r * np.inf
    return Proof(False, r, lo, hi, worst, Box.of(np.full(m.G.nnz_out(1), -np.inf), np.full(m.G.nnz_out(1), np.inf)),
                 rounds, time.perf_counter() - t0, why, work=work, exhausted=exhausted)  # fmt: skip


def _say_round(rounds: int, boxes: int, r: np.ndarray, mag: np.ndarray, lin: np.ndarray, jump: np.ndarray) -> None:
    """One round of :func:`prove`, printed (``AOF_PROOF_DEBUG``)."""
    print(
        f"round {rounds}: boxes {boxes}, r {np.array2string(r, precision=4)}, worst "
        f"{np.array2string(np.max(mag, axis=1), precision=6)}, linear {np.array2string(lin, precision=6)}, "
        f"jump {int(np.sum(jump))}"
    )


def _stalled(worst: list[np.ndarray], bound: np.ndarray) -> np.ndarray:
    """Per coordinate, whether it still fails after :data:`STALL_ROUNDS` rounds of cutting at the same radii with
    its excess over ``bound`` still above :data:`STALL_SHRINK` of what it was (``worst``: per round, each
    coordinate's worst bound)."""
    if len(worst) <= STALL_ROUNDS:
        return np.zeros(bound.shape, dtype=bool)
    now, then = worst[-1] - bound, worst[-1 - STALL_ROUNDS] - bound
    return (now >= 0.0) & (now > STALL_SHRINK * then)


def _taken(e: Enclosure, cols: np.ndarray) -> Enclosure:
    return Enclosure(e.bound[:, cols], e.sampled[:, cols], Box(e.extra.lo[:, cols], e.extra.hi[:, cols]), e.jump[cols],
                     e.score[:, cols], e.lo[:, cols], e.hi[:, cols])  # fmt: skip


def _joined(a: Enclosure, b: Enclosure) -> Enclosure:
    """Two enclosures' boxes side by side (the same radii)."""
    cat = np.hstack
    extra = Box(cat([a.extra.lo, b.extra.lo]), cat([a.extra.hi, b.extra.hi]))
    return Enclosure(cat([a.bound, b.bound]), cat([a.sampled, b.sampled]), extra, np.concatenate([a.jump, b.jump]),
                     cat([a.score, b.score]), cat([a.lo, b.lo]), cat([a.hi, b.hi]))  # fmt: skip


def _extra(m: InvariantMap, r: np.ndarray, lo: np.ndarray, hi: np.ndarray, extra_inputs: Callable | None) -> Box:
    if not m.G.nnz_out(1):
        return Box.of(np.zeros(0))
    enc = enclose_boxes(m, r, lo, hi, extra_inputs, want_extra=True, only_above=np.inf)  # the extra outputs alone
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
