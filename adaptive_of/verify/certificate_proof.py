"""The certificate's proof: a box of the sampled, quantised loop's error state, proven invariant in intervals.

The one-period map is built symbolically from what the C runs, in the loop's error coordinates
(:class:`LoopModel`): the generated controller step (:func:`~adaptive_of.codegen.step.build_step`:
the position error formed in integer counts, forward Euler, the saturation, the projection's
clamp), the quantisers and the step's own errors as bounded inputs (the floor encoder's
``q_enc`` in [0, 1] count, the rounding DAC's ``q_dac`` in [-1/2, 1/2] code,
:class:`~adaptive_of.verify.certify.StepErrors` on the command and the next states, the C's
flush of tiny states), every true plant parameter in its declared range, a tracked reference as
a bounded exogenous input (its value and derivatives in their ranges over the horizon, the
next sample's by Taylor's theorem), and the plant over one period by its order-K Taylor
polynomial plus a rigorous remainder on a Picard box (:class:`~adaptive_of.proof.flow.TaylorFlow`;
not RK4).

The set proven invariant (:func:`prove_at`): about the map's fixed point ``c`` at the mean
quantisation error, in the real modal coordinates of the frozen-estimate Jacobian ``A`` there
(an interval per real eigenvalue, a disc per complex pair), the centre following the estimates
and the parameters to first order (``c + V_th (theta - theta0) + C_p (p - p0)``, the
equilibria's own motion). The estimates are interval parameters cut into cells (a marginal
estimate: the proof holds for every estimate in the box, and the estimates' increment per
sample is bounded over it: the horizon) or coordinates of the set themselves (a projection
clamps them, a sigma modification pulls them back: proven indefinitely).
:mod:`adaptive_of.proof.invariance` does the interval work.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from .. import plants
from ..codegen import FLUSH, Step, build_step
from ..core import DesignError
from ..pipeline import Derivation
from ..proof import (
    BallCheck,
    Box,
    InvariantMap,
    Program,
    Proof,
    RemainderCheck,
    TaylorFlow,
    WallClockCap,
    enclose,
    enclose_boxes,
    inverse_error,
    minimal_extent,
    modal_blocks,
    prove,
    up,
)
from ..sim import state_column
from .multistep_set import MultiStepSet, multistep_set, recheck_remainder
from .step_errors import StepErrors

TAYLOR_ORDER = 4
#: The proof succeeds when every normalised image is below this (the inverse of V is enclosed within a relative
#: 1e-12 or so, which the margin covers; see proof.inverse_error).
INSIDE = 1.0 - 1e-9
START = 1.25  # the first set: this many times the linear loop's smallest invariant one (a margin for the nonlinearity)
TIGHTEN = (0.95, 0.95)  # at the spec's period, the proven set shrunk by these factors in turn while proven
#: The work budget, in boxes enclosed (a count: the same certificate on a loaded machine as on a quiet one): every
#: proof (each coordinate choice, tightening, search proof, the increments' refinement) stops after enclosing this
#: many, and the period search starts no proof once the design's have enclosed this many together. Measured quiet
#: (load about 1): it gives the certificates the wall-clock budgets gave (cmg_rotor's search: 3988 boxes before its
#: fifth proof, 6759 before a sixth, which 60 s did not start; no other proof of a built-in above 2771).
WORK = 6000
CAP_S = 600.0  # the outer wall-clock cap of a certificate's proofs (seconds): reported when hit, else no decision
R_MAX_FACTOR = 1.0e4  # a radius may grow to this many times its linear start before the proof gives up
REFERENCE_NAMES = ("r1", "r2", "r3", "r4")
#: The estimates' coordinates theta_hat + beta (True) or the states theta_hat (False). Measured: theta_hat + beta
#: makes the estimates' motion part of the error's (a fast coupling): the pendulum's horizon fell from 0.4 to
#: 0.06 s and the rotor's loop about the moving equilibrium stopped contracting; so the states.
TILDE = False


@dataclass(frozen=True)
class Inputs:
    """The bounded inputs of the map, in the order of the vector ``u``: name, range, may the prover cut it."""

    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    cut: tuple[bool, ...]

    def index(self, prefix: str) -> list[int]:
        return [i for i, n in enumerate(self.names) if n.split("[")[0] == prefix]

    @property
    def mid(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)


@dataclass(frozen=True, eq=False)
class _LoopParts:
    """The symbols a loop's map is built over (its error state, estimates' coordinates, bounded inputs), the
    reference values its step reads, and beta at the true position (None: the design has none)."""

    xe: ca.SX
    th: ca.SX
    u: ca.SX
    ref_used: tuple[str, ...]
    beta: ca.Function | None = None


@dataclass(frozen=True, eq=False)
class LoopModel:
    """The loop of one design as the proof sees it: error state, estimates, bounded inputs, the map per period.

    ``kind``: ``absolute`` (a set-point: the position in counts, the velocity), ``tracked`` (a velocity
    reference met through the integer error: the position error in counts, the velocity) or ``expression``
    (r1(t): the position error in counts and the velocity error, the reference values inputs).
    """

    d: Derivation
    step: Step
    kind: str
    names: tuple[str, ...]  # the error state: pos_i (counts), v_i (x2 or x2 - r2), the other controller states
    est_names: tuple[str, ...]  # the estimates' states (theta_hat_i) in the step's order
    inputs: Inputs
    p_names: tuple[str, ...]
    p0: np.ndarray
    p_why: dict[str, str]
    w_ranges: dict[str, tuple[float, float]]
    flow: TaylorFlow
    _parts: _LoopParts = field(repr=False)

    @property
    def n(self) -> int:
        return self.step.ny

    @property
    def tilde(self) -> bool:
        """The estimates' coordinates are ``theta_hat + beta`` at the true position (the estimates in use, slow),
        not the states theta_hat (which follow beta's fast motion with the error)."""
        return TILDE and self._parts.beta is not None

    def beta(self, xe: ca.SX, u: ca.SX) -> ca.SX:
        """The I&I terms beta_i at the true position (no quantisation), one per estimate."""
        return self._parts.beta(xe, u)

    def function(self, T: float) -> ca.Function:
        """``F(xe, th, u) -> (xe_next, th_next, u_plant, x_plant, est)`` at period ``T``; ``th`` is the estimates'
        coordinate (:attr:`tilde`)."""
        F = self.raw_function(T)
        if not self.tilde:
            return F
        P = self._parts
        xe, th, u = P.xe, P.th, P.u
        state = th - self.beta(xe, u)
        xn, thn, u_pl, x_pl, est = F(xe, state, u)
        return ca.Function("loop", [xe, th, u], [xn, thn + self.beta(xn, u), u_pl, x_pl, est],
                           ["xe", "th", "u"], ["xe_next", "th_next", "u_plant", "x_plant", "est"])  # fmt: skip

    def raw_function(self, T: float) -> ca.Function:
        """``F(xe, th, u) -> (xe_next, th_next, u_plant, x_plant, est)`` at period ``T``, ``th`` the states."""
        P = self._parts
        step, n, nu, cpu = self.step, self.n, self.step.nu, self.step.counts_per_unit
        xe, th, u = P.xe, P.th, P.u
        pos, v = xe[:n], xe[n : 2 * n]
        ui = self.inputs.index
        qe, qd = u[ui("q_enc")], u[ui("q_dac")]
        ec, ex = u[ui("e_cmd")], u[ui("e_state")]
        p = u[ui("p")] if self.p_names else ca.SX.zeros(0, 1)
        R = u[ui("R")]
        xc = [None] * step.nx
        other = [j for j, s in enumerate(step.state_names) if s not in self.est_names and s != "t"]
        est_j = [step.state_names.index(s) for s in self.est_names]
        for k, j in enumerate(other):
            xc[j] = xe[2 * n + k]
        for k, j in enumerate(est_j):
            xc[j] = th[k]
        if "t" in step.state_names:
            xc[step.state_names.index("t")] = ca.SX(0.0)  # the reference is an input: the clock is not read
        xc = ca.vertcat(*xc)
        scale = T / step.dt
        if self.kind == "expression":
            w = {k: u[ui(k)] for k in ("r1", "r2", "r3", "r4", "rho_a", "rho_b")}
            r1, r2 = w["r1"], w["r2"]
            y = pos + r1 * cpu - qe
            out = step.function(y, xc, ca.vertcat(*[w[k] for k in REFERENCE_NAMES if k in P.ref_used]))
            x_plant = ca.vertcat(pos / cpu + r1, v + r2)
        else:
            y = pos - qe
            out = step.function(y, xc)
            x_plant = ca.vertcat(pos / cpu, v)
        u_sat, dxc, est, dr1, lo, hi = out[1], out[2], out[3], out[5], out[6], out[7]
        u_plant = (u_sat + ec + qd) * step.u_per_dac
        nxt = xc + dxc * scale
        if step.clamped:
            nxt = ca.fmin(ca.fmax(nxt, lo), hi)
        nxt = nxt + ex
        poly = self.flow.polynomial(x_plant, ca.vertcat(u_plant, p), T) + R
        if self.kind == "expression":
            h = T
            r1_next = r1 + h * r2 + (h * h / 2.0) * w["r3"] + (h**3 / 6.0) * w["rho_a"]
            r2_next = r2 + h * w["r3"] + (h * h / 2.0) * w["rho_b"]
            pos_next = (poly[:n] - r1_next) * cpu
            v_next = poly[n:] - r2_next
        elif self.kind == "tracked":
            pos_next = pos + (poly[:n] - x_plant[:n]) * cpu - dr1 * scale
            v_next = poly[n:]
        else:
            pos_next = poly[:n] * cpu
            v_next = poly[n:]
        xe_next = ca.vertcat(pos_next, v_next, *[nxt[j] for j in other])
        th_next = ca.vertcat(*[nxt[j] for j in est_j]) if est_j else ca.SX.zeros(0, 1)
        del nu
        return ca.Function("loop", [xe, th, u], [xe_next, th_next, u_plant, x_plant, est],
                           ["xe", "th", "u"], ["xe_next", "th_next", "u_plant", "x_plant", "est"])  # fmt: skip


def loop_model(d: Derivation, step_errors: Any = None, horizon_s: float = 3600.0,
               parameters: str = "declared") -> LoopModel:  # fmt: skip
    """The :class:`LoopModel` of ``d`` (``step_errors``: a StepErrors; ``parameters``: ``declared`` ranges or
    ``true`` values).

    Raises
    ------
    DesignError
        For a loop the proof does not take (a reference without a bounded range over the horizon, a plant that
        depends on the position while r1 ramps, kinematics other than x1' = x2).
    """
    spec = d.spec
    model = plants.get(spec.plant_class).model(spec)
    if model.rate is not None or model.nu != model.n or model.n2 != model.n:
        raise DesignError("certify: the loop map needs x1' = x2 and one command per position (this plant has "
                          f"{model.n} positions, {model.n2} velocities, {model.nu} commands)")  # fmt: skip
    design = d.design
    ref = spec.reference
    kind = "absolute"
    w_syms: list[ca.SX] = []
    ref_used: list[str] = []
    w_ranges: dict[str, tuple[float, float]] = {}
    if ref.kind == "expression":
        kind = "expression"
        sw = {}
        for name in REFERENCE_NAMES:
            try:
                df = design.definition(name)
            except KeyError:
                continue
            sym = ca.SX.sym(f"w_{name}", df.placeholder.numel())
            sw[name] = sym
            w_syms.append(sym)
            ref_used.append(name)
        step = build_step(design.switched(sw), exogenous=tuple(w_syms))
        w_ranges = _reference_ranges(design, horizon_s)
    else:
        step = build_step(design)
        if step.r1_tracked:
            kind = "tracked"
            if ca.depends_on(model.accel, model.x1):
                raise DesignError("certify: the plant depends on the position while the reference ramps; no "
                                  "operating point")  # fmt: skip
    n = step.ny
    adapted = set(design.adapted_states)
    est_names = tuple(s for s in step.state_names if s in adapted)
    other = [s for s in step.state_names if s not in est_names and s != "t"]
    names = (*[f"pos_{i + 1}" for i in range(n)], *[f"x2_{i + 1}" for i in range(n)], *other)
    # the bounded inputs
    errors = step_errors or StepErrors()
    e_cmd = errors.command_bounds(step.nu)
    e_state = errors.state_bounds(step.state_names) + FLUSH  # the C flushes |x| < 1e-30 to 0: an error of 1e-30
    p_lo, p_hi, p_why = _parameter_box(spec, model, parameters)
    rows: list[tuple[str, float, float, bool]] = []
    rows += [(f"q_enc[{i}]", 0.0, 1.0, False) for i in range(n)]
    rows += [(f"q_dac[{i}]", -0.5, 0.5, False) for i in range(step.nu)]
    rows += [(f"e_cmd[{i}]", -e_cmd[i], e_cmd[i], False) for i in range(step.nu)]
    rows += [(f"e_state[{s}]", -e_state[j], e_state[j], False) for j, s in enumerate(step.state_names)]
    rows += [(f"p[{nm}]", p_lo[k], p_hi[k], bool(p_hi[k] > p_lo[k])) for k, nm in enumerate(model.p_names)]
    if kind == "expression":
        for i in range(n):
            for key, src in (("r1", "r1"), ("r2", "r2"), ("r3", "r3"), ("r4", "r4"), ("rho_a", "r4"),
                             ("rho_b", "r4")):  # fmt: skip
                lo, hi = w_ranges[src]
                rows.append((f"{key}[{i}]", lo, hi, bool(hi > lo) and key in ("r1", "r2", "r3")))
    rows += [(f"R[{i}]", 0.0, 0.0, False) for i in range(2 * n)]
    inputs = Inputs(tuple(r[0] for r in rows), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                    tuple(r[3] for r in rows))  # fmt: skip
    x = ca.SX.sym("x", 2 * n)
    up_ = ca.SX.sym("up", step.nu + len(model.p_names))
    old = [model.x1, model.x2, model.u] + ([model.p] if model.p.numel() else [])
    new = [x[:n], x[n:], up_[: step.nu]] + ([up_[step.nu :]] if model.p.numel() else [])
    rhs = ca.substitute([ca.vertcat(model.x2, model.accel)], old, new)[0]
    flow = TaylorFlow.of(x, up_, rhs, TAYLOR_ORDER)
    parts = _LoopParts(ca.SX.sym("xe", len(names)), ca.SX.sym("th", len(est_names)), ca.SX.sym("u", len(rows)),
                       tuple(ref_used))  # fmt: skip
    if kind != "expression":
        parts = replace(parts, beta=_beta_function(step, names, est_names, parts))
    p0 = np.array(model.p_values, dtype=float)
    return LoopModel(d, step, kind, names, est_names, inputs, tuple(model.p_names), p0, p_why, w_ranges, flow, parts)


def _beta_function(
    step: Step, names: tuple[str, ...], est_names: tuple[str, ...], parts: _LoopParts
) -> ca.Function | None:
    """beta_i at the true position, as ``(xe, u) -> beta`` (None when the design has none, one per estimate)."""
    n = step.ny
    xe, u = parts.xe, parts.u
    xc = [ca.SX(0.0)] * step.nx
    for k, s_ in enumerate(names[2 * n :]):
        xc[step.state_names.index(s_)] = xe[2 * n + k]
    out = step.function(xe[:n], ca.vertcat(*xc))[4]
    if out.numel() != len(est_names) or not est_names:
        return None
    th = ca.SX.sym("th", step.nx)
    if ca.depends_on(step.function(xe[:n], th)[4], th[[step.state_names.index(e) for e in est_names]]):
        return None  # beta of the estimates themselves: the coordinate change is implicit
    return ca.Function("beta", [xe, u], [out])


def _reference_ranges(design: Any, horizon_s: float) -> dict[str, tuple[float, float]]:
    """The range of r1..r4 over t in [0, horizon_s] by the interval walk (the reference is bounded there or refused)."""
    t = design.symbols["t"]
    out = {}
    for name in REFERENCE_NAMES:
        try:
            expr = design.expand(design.definition(name).placeholder)
        except KeyError:
            out[name] = (0.0, 0.0)
            continue
        f = ca.Function("r", [t], [numeric_sx(expr)])
        b = enclose(Program.of(f), [Box.of([0.0], [float(horizon_s)])])[0]
        lo, hi = float(np.min(b.lo)), float(np.max(b.hi))
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise DesignError(f"certify: the reference's {name} has no bound over the horizon of {horizon_s:g} s; "
                              "the proof takes a bounded reference")  # fmt: skip
        out[name] = (lo, hi)
    return out


def numeric_sx(expr: ca.SX) -> ca.SX:
    from ..core import numeric  # noqa: PLC0415

    return numeric(expr)


def _parameter_box(spec: Any, model: Any, parameters: str) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """Each plant parameter's range: from the declared bounds of an unknown that is a monotone function of it alone
    (inverted numerically, then checked), else its true value (the reason in the third value)."""
    p0 = np.array(model.p_values, dtype=float)
    lo, hi = p0.copy(), p0.copy()
    why = {nm: "its true value (no two-sided declared bound)" for nm in model.p_names}
    if parameters != "declared" or not model.p_names:
        return lo, hi, {nm: "its true value" for nm in model.p_names}
    p = model.p
    for name, expr in model.unknowns.items():
        info = spec.unknowns.get(name)
        if info is None or info.lower is None or info.upper is None or not info.upper > info.lower:
            continue
        deps = [k for k in range(p.numel()) if ca.depends_on(expr, p[k])]
        if len(deps) != 1:
            continue
        k = deps[0]
        others = [j for j in range(p.numel()) if j != k]
        alone = ca.substitute([ca.SX(expr)], [p[j] for j in others], [ca.SX(p0[j]) for j in others])[0]
        f = ca.Function("f", [p[k]], [alone])
        a, b = _invert(f, p0[k], info.lower, info.upper)
        if a is None:
            continue
        lo[k], hi[k] = a, b
        why[model.p_names[k]] = f"from the declared bounds of {name} [{info.lower:g}, {info.upper:g}]"
    return lo, hi, why


def _invert(f: ca.Function, x0: float, lo: float, hi: float) -> tuple[float | None, float | None]:
    """The interval of x about x0 on which the monotone f stays within [lo, hi] (bisection, then a margin in)."""
    val = lambda x: float(f(x))  # noqa: E731
    if not lo <= val(x0) <= hi:
        return None, None
    ends = []
    for direction in (-1.0, 1.0):
        step = max(abs(x0), 1e-12) * 0.5
        a, b = x0, None
        for _ in range(200):
            x = a + direction * step
            if not math.isfinite(val(x)) or not lo <= val(x) <= hi or (x0 != 0 and np.sign(x) != np.sign(x0)):
                b = x
                break
            a, step = x, step * 2.0
        if b is None:
            return None, None
        for _ in range(80):
            m = 0.5 * (a + b)
            ok = math.isfinite(val(m)) and lo <= val(m) <= hi and (x0 == 0 or np.sign(m) == np.sign(x0))
            a, b = (m, b) if ok else (a, m)
        ends.append(a - direction * abs(a) * 1e-12)
    return min(ends), max(ends)


# ---------------------------------------------------------------------------------------------------- the proof
@dataclass(frozen=True)
class BoxProof:
    """One period's proof: the set, what it holds, and the numbers a report needs."""

    T: float
    proven: bool
    why: str
    centre: np.ndarray  # c, in the loop's error coordinates
    V: np.ndarray  # (error state and estimates) per mode: real ones, then each disc's pair (V_s)
    r: np.ndarray  # radii: real error modes, then the estimates held as coordinates, then discs
    n_real: int
    n_disc: int
    theta0: np.ndarray
    theta_box: tuple[np.ndarray, np.ndarray]  # the estimates' range the proof covers
    theta_invariant: np.ndarray  # per estimate: proven to stay in theta_box (projection, sigma)
    increment: np.ndarray  # per estimate: the largest |theta_next - theta| over the set (a sample's motion)
    state_hull: tuple[np.ndarray, np.ndarray]  # per error state
    est_hull: tuple[np.ndarray, np.ndarray]  # per estimate in use (theta_hat + beta, clipped)
    u_hull: tuple[np.ndarray, np.ndarray]
    spectral_radius: float
    boxes: int
    rounds: int
    seconds: float
    V_th: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # V_m: per estimate's slow coordinate
    C_p: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    raw: Proof | None = None
    G: ca.Function | None = None
    imap: InvariantMap | None = None
    W: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (error, estimates) -> (modes, slow coordinates)
    theta_states: tuple[np.ndarray, np.ndarray] | None = None  # the estimates' states (theta_hat) over the set
    slow: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # the estimates of the slow coordinates
    frozen: bool = False  # the coordinates of _coordinates(frozen=True)
    #: per slow coordinate (``slow``): the I&I estimate's step over the set (lo, hi), b = theta_hat + beta - th_m over
    #: the set (lo, hi) and over its reach one increment on (lo, hi); None without a beta (telescoped_horizon)
    telescoped: tuple | None = None
    least_extent: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per axis: see _least_extent
    remainder: Callable | None = None  # the prover's hook for the flow's remainder (what re-enclosing a box needs)
    work: int = 0  # boxes enclosed by this period's proofs (the prover's, the tightening's, the refinement's)
    #: a smaller set within this one by a k-step argument (None: not tried, or not smaller); the set claimed is
    #: their intersection
    multistep: MultiStepSet | None = None

    @property
    def exhausted(self) -> bool:
        """Not proven because the prover ran out of its work budget (a larger one may prove it)."""
        return not self.proven and self.raw is not None and self.raw.exhausted


def _newton(F: ca.Function, xe0: np.ndarray, th: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    xe = ca.SX.sym("xe", len(xe0))
    g = F(xe, th, u)[0] - xe
    G = ca.Function("g", [xe], [g, ca.jacobian(g, xe)])
    x = np.array(xe0, dtype=float)
    for _ in range(60):
        r, J = G(x)
        try:
            dx = np.linalg.solve(np.asarray(J), -np.asarray(r).ravel())
        except np.linalg.LinAlgError:
            return None
        x = x + dx
        if np.all(np.abs(dx) <= 1e-9 * (1.0 + np.abs(x))):  # the map's own rounding (x 1e6 counts per unit)
            return x
    return None


SLOW_GAP = 30.0  # the slow coordinates: the k <= n_th slowest real modes, k where their decay rates jump this much


def _slow_count(lam: np.ndarray, T: float, n_th: int) -> int:
    """How many of the loop's modes are the estimates' slow coordinates: the most k <= n_th slowest (real) after
    which the decay rates jump by SLOW_GAP (0: none; a mode far slower than every error mode is better a parameter
    with a horizon than a coordinate that barely contracts)."""
    with np.errstate(divide="ignore"):
        rate = np.maximum(-np.log(np.maximum(np.abs(lam), 1e-300)) / T, 0.0)
    order = np.argsort(rate)
    r = rate[order]
    k = 0
    for j in range(1, min(n_th, len(r) - 1) + 1):
        if np.any(np.abs(lam[order[:j]].imag) > 1e-9):
            break
        if r[j] / max(r[j - 1], 1e-12) >= SLOW_GAP:
            k = j  # the most slow coordinates with a gap after them
    return k


def _decoupled(M: np.ndarray, n_e: int) -> list[np.ndarray]:
    """The parts of the loop that do not act on each other: the connected components of the one-period
    Jacobian's nonzero pattern (either direction), each as its indices in order; one part when any has no error
    state (an estimate alone is not a loop of its own)."""
    link = (M != 0.0) | (M.T != 0.0)
    part = np.full(M.shape[0], -1)
    count = 0
    for i in range(M.shape[0]):
        if part[i] >= 0:
            continue
        part[i], todo = count, [i]
        while todo:
            for j in np.flatnonzero(link[todo.pop()] & (part < 0)):
                part[j] = count
                todo.append(int(j))
        count += 1
    parts = [np.flatnonzero(part == k) for k in range(count)]
    return parts if all(np.any(p < n_e) for p in parts) else [np.arange(M.shape[0])]


def _coordinates(A: np.ndarray, A_th: np.ndarray, Tx: np.ndarray, Tth: np.ndarray, T: float,
                 frozen: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, list, list, np.ndarray, float,
                                                np.ndarray]:  # fmt: skip
    """:func:`_connected_coordinates` of each part of the loop that the others do not act on (two axes with
    their own estimates: each axis' modes in its own states, where the axes' equal poles, repeated across them,
    would otherwise be one cluster mixing both), assembled: the real coordinates of every part, then their discs,
    then the slow coordinates by estimate."""
    n_e, n_th = A.shape[0], A_th.shape[1]
    M = np.block([[A, A_th], [Tx, Tth]]) if n_th else A
    parts = _decoupled(M, n_e)
    if len(parts) == 1:
        return _connected_coordinates(A, A_th, Tx, Tth, T, frozen)
    n = M.shape[0]
    real_cols, disc_cols, slow_cols, slow_est, reals, discs, rho = [], [], [], [], [], [], 0.0
    for idx in parts:
        e, t = idx[idx < n_e], idx[idx >= n_e] - n_e
        blocks = (A[np.ix_(e, e)], A_th[np.ix_(e, t)], Tx[np.ix_(t, e)], Tth[np.ix_(t, t)])
        V_s, V_m, _, re, di, _, r, sel = _connected_coordinates(*blocks, T, frozen)
        full = np.zeros((n, V_s.shape[1] + V_m.shape[1]))
        full[idx] = np.hstack([V_s, V_m])
        real_cols.append(full[:, : len(re)])
        disc_cols.append(full[:, len(re) : V_s.shape[1]])
        slow_cols.append(full[:, V_s.shape[1] :])
        slow_est += [int(x) for x in t[sel]]
        reals += re
        discs += di
        rho = max(rho, r)
    order = np.argsort(slow_est, kind="stable")
    V_s = np.hstack(real_cols + disc_cols)
    V_m = np.hstack(slow_cols)[:, order] if slow_est else np.zeros((n, 0))
    W = np.linalg.inv(np.hstack([V_s, V_m]))
    M_s = W[: V_s.shape[1]] @ M @ V_s
    return V_s, V_m, W, reals, discs, M_s, rho, np.array(slow_est, dtype=int)[order]


def _connected_coordinates(A: np.ndarray, A_th: np.ndarray, Tx: np.ndarray, Tth: np.ndarray, T: float,
                           frozen: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, list, list, np.ndarray,
                                                          float, np.ndarray]:  # fmt: skip
    """The loop's coordinates from its one-period Jacobian ``M = [[A, A_th], [Tx, Tth]]`` (error state, estimates).

    The slow invariant subspace (the eigenvalues whose decay rate is below :data:`SLOW_RATE`: the directions the
    operating point does not excite) is parameterised by as many of the estimates (``sel``, the best conditioned:
    ``V_m``'s rows of them the identity), its coordinates the proof's parameters; the rest of the loop, estimates
    included, in block-modal coordinates (``V_s``). Returns V_s, V_m, W = [V_s V_m]^-1, the real modes'
    contractions, the discs', W M V_s's mode block, the modes' spectral radius and ``sel``."""
    import scipy.linalg as sla  # noqa: PLC0415

    n_e, n_th = A.shape[0], A_th.shape[1]
    M = np.block([[A, A_th], [Tx, Tth]]) if n_th else A
    n = M.shape[0]
    lam = np.linalg.eigvals(M)
    k = _slow_count(lam, T, n_th)
    if frozen and n_th:
        # every estimate a slow coordinate of its own, the error's modes those of A - V_th dtheta'/dx: the error
        # about the equilibrium the estimates hold (the estimates' fast part left to their increments)
        V_th = np.linalg.solve(np.eye(n_e) - A, A_th)
        blocks = modal_blocks(A - V_th @ Tx)
        V_s = np.vstack([blocks.V, np.zeros((n_th, n_e))])
        V_m = np.vstack([V_th, np.eye(n_th)])
        sel = np.arange(n_th)
    elif k:
        cut = 0.5 * (np.sort(np.abs(lam - 1.0))[k - 1] + np.sort(np.abs(lam - 1.0))[k])
        T_, Z, found = sla.schur(M, output="real", sort=lambda re, im: np.hypot(re - 1.0, im) < cut)
        if found != k:
            raise ValueError(f"the {k} slow modes do not split from the rest (found {found})")
        T11, T12, T22 = T_[:k, :k], T_[:k, k:], T_[k:, k:]
        X = sla.solve_sylvester(T11, -T22, -T12)
        S = np.block([[np.eye(k), X], [np.zeros((n - k, k)), np.eye(n - k)]])
        basis = Z @ S
        Zm, Zs = basis[:, :k], basis[:, k:]
        _, _, piv = sla.qr(Zm[n_e:].T, pivoting=True)  # the estimates that span the slow subspace best
        sel = np.sort(piv[:k])
        V_m = Zm @ np.linalg.inv(Zm[n_e + sel])
        blocks = modal_blocks(T22)
        V_s = Zs @ blocks.V
    else:
        blocks = modal_blocks(M)
        V_s, V_m, sel = blocks.V, np.zeros((n, 0)), np.zeros(0, dtype=int)
    W = np.linalg.inv(np.hstack([V_s, V_m]))
    m = V_s.shape[1]
    M_s = W[:m] @ M @ V_s
    return V_s, V_m, W, list(blocks.real), list(blocks.discs), M_s, blocks.spectral_radius, sel


@dataclass(frozen=True, eq=False)
class _Frame:
    """The proof's coordinates about the loop's fixed point: the modes, the estimates' slow coordinates, which of
    those are held (coordinates of the set) and which free (parameters of the proof)."""

    c_full: np.ndarray  # the fixed point (error state, then the estimates at theta0)
    V_s: np.ndarray  # (error state and estimates) per mode: real ones, then each disc's pair
    V_m: np.ndarray  # per estimate's slow coordinate
    W: np.ndarray  # (error, estimates) -> (modes, slow coordinates)
    C_p: np.ndarray  # the equilibrium's shift with the plant's parameters
    theta0: np.ndarray
    th_c: np.ndarray  # the centre of the estimates' box
    sel: np.ndarray  # the estimates of the slow coordinates
    held: np.ndarray  # slow coordinates proven to stay in their box (projection, sigma)
    free: np.ndarray  # slow coordinates that are parameters of the proof (the horizon)
    n_real_e: int  # real error modes
    n_disc: int  # discs (complex pairs)

    @property
    def n_real(self) -> int:
        """The set's real coordinates: the real error modes, then the held estimates."""
        return self.n_real_e + self.held.size


def _normalised_map(lm: LoopModel, F: ca.Function,
                    fr: _Frame) -> tuple[ca.Function, ca.Function, ca.Function, Program,
                                         ca.Function | None]:  # fmt: skip
    """The normalised map G(s, r, v) (v: the free estimates' slow coordinates, the inputs): each coordinate of the
    next state over its radius, then (increments, estimates, error state, command, estimates' states); the same
    with each disc's point in Cartesian coordinates (Gc: the prover's second-order form expands in them); the next
    modal coordinates Y(s, r, v); the plant's input over a sample (what the flow's remainder needs); and the map of
    the telescoped horizon's terms (None without them)."""
    inp, n_e, n_th = lm.inputs, len(lm.names), len(lm.est_names)
    c_full, V_s, V_m, W, C_p, theta0, th_c = fr.c_full, fr.V_s, fr.V_m, fr.W, fr.C_p, fr.theta0, fr.th_c
    sel, held, free, n_real_e, n_disc, n_real = fr.sel, fr.held, fr.free, fr.n_real_e, fr.n_disc, fr.n_real
    p_idx = inp.index("p")
    m_e = V_s.shape[1]  # the modes' coordinates (the error's, and the estimates' that are not slow)
    sel_pos = {int(j): q for q, j in enumerate(sel)}
    s = ca.SX.sym("s", n_real + 2 * n_disc)
    r = ca.SX.sym("r", n_real + n_disc)
    vin = ca.SX.sym("v", free.size + len(inp.names))
    th_s = [None] * len(sel)
    for k, j in enumerate(free):
        th_s[sel_pos[j]] = vin[k]
    for k, j in enumerate(held):
        th_s[sel_pos[j]] = th_c[j] + r[n_real_e + k] * s[n_real_e + k]
    th_m = ca.vertcat(*th_s) if len(sel) else ca.SX.zeros(0, 1)  # the slow coordinates (estimates of ``sel``)
    theta0_sel = theta0[sel]
    uu = vin[free.size :]
    y_polar = [r[i] * s[i] for i in range(n_real_e)]
    y_cart = list(y_polar)  # the same with each disc's point in Cartesian coordinates (the prover's Gc)
    for b in range(n_disc):
        rho_b, psi = s[n_real + 2 * b], s[n_real + 2 * b + 1]
        rad = r[n_real + b] * rho_b
        y_polar += [rad * ca.cos(psi), rad * ca.sin(psi)]
        y_cart += [r[n_real + b] * rho_b, r[n_real + b] * psi]
    y = ca.SX.sym("y", len(y_polar))
    p_sym = uu[p_idx] if p_idx else ca.SX.zeros(0, 1)
    p_shift = ca.vertcat(ca.mtimes(ca.DM(C_p), p_sym - lm.p0), ca.SX.zeros(n_th, 1)) if p_idx else ca.SX.zeros(
        n_e + n_th, 1)  # fmt: skip
    full = ca.DM(c_full) + ca.mtimes(ca.DM(V_s), y) + p_shift
    if len(sel):
        full = full + ca.mtimes(ca.DM(V_m), th_m - theta0_sel)
    x_e, th_state = full[:n_e], full[n_e:]
    xn, thn, u_pl, x_pl, est = F(x_e, th_state, uu)
    coords = ca.mtimes(ca.DM(W), ca.vertcat(xn, thn) - ca.DM(c_full) - p_shift)
    yn = coords[:m_e]
    th_mn = theta0_sel + coords[m_e:] if len(sel) else ca.SX.zeros(0, 1)
    check = [yn[i] / r[i] for i in range(n_real_e)]
    check += [(th_mn[sel_pos[j]] - th_c[j]) / r[n_real_e + k] for k, j in enumerate(held)]
    for b in range(n_disc):  # each disc's pair: the prover bounds its squared norm
        check += [yn[n_real_e + 2 * b] / r[n_real + b], yn[n_real_e + 2 * b + 1] / r[n_real + b]]
    incr = th_mn - th_m if len(sel) else ca.SX.zeros(0, 1)
    extra = ca.vertcat(incr, est, x_e, u_pl, th_state)
    outs = [ca.vertcat(*check), extra, yn, th_mn, x_pl, ca.vertcat(u_pl, p_sym)]
    polar = ca.substitute(outs, [y], [ca.vertcat(*y_polar)])
    G = ca.Function("G", [s, r, vin], polar[:2])
    Gc = ca.Function("Gc", [s, r, vin], ca.substitute(outs[:2], [y], [ca.vertcat(*y_cart)]))
    Yf = ca.Function("Y", [s, r, vin], polar[2:4])
    pre = Program.of(ca.Function("pre", [s, r, vin], polar[4:]))
    # the telescoped horizon's terms: a map of their own (s as its check), walked once the proof is done and not in
    # its rounds (a third more instructions on the rotor)
    tele = _telescoped(lm, sel, th_m, x_e, th_state, xn, thn, uu)
    Gt = None
    if tele:
        Gt = ca.Function("Gt", [s, r, vin], ca.substitute([s, ca.vertcat(*tele)], [y], [ca.vertcat(*y_polar)]))
    return G, Gc, Yf, pre, Gt


def _telescoped(lm: LoopModel, sel: np.ndarray, th_m: ca.SX, x_e: ca.SX, th_state: ca.SX, xn: ca.SX, thn: ca.SX,
                uu: ca.SX) -> list[ca.SX]:  # fmt: skip
    """The slow coordinates' terms of the telescoped horizon (:func:`telescoped_horizon`): per slow coordinate
    ``th_m`` of estimate ``j``, the step of ``theta_hat_j + beta_j`` (the I&I estimate, beta at the true position,
    unclipped: slow where ``theta_hat_j`` alone follows beta's fast motion) and ``b = theta_hat_j + beta_j - th_m``
    (the rest of th_m); none without a beta of the measured signals (an r1(t) loop, estimates in their own
    coordinates: the per-sample increment alone)."""
    if not len(sel) or lm._parts.beta is None or lm.tilde:
        return []
    idx = [int(j) for j in sel]
    b_now, b_next = lm.beta(x_e, uu)[idx], lm.beta(xn, uu)[idx]
    full_now = th_state[idx] + b_now
    return [thn[idx] + b_next - full_now, full_now - th_m]


def _radius_floor(fr: _Frame) -> np.ndarray:
    """A floor per radius for a coordinate the quantisers do not drive (a reference generator's): far above the
    rounding of the map's values in it (|W| |c|), far below anything physical."""
    n_real_e, n_disc = fr.n_real_e, fr.n_disc
    Wc = np.abs(fr.W[: fr.V_s.shape[1]]) @ (np.abs(fr.c_full) + 1.0)
    return 1e-7 * np.concatenate(
        [
            Wc[:n_real_e],
            np.zeros(fr.held.size),
            [max(Wc[n_real_e + 2 * b], Wc[n_real_e + 2 * b + 1]) for b in range(n_disc)],
        ]
    )


_Batch = tuple[np.ndarray, np.ndarray]  # a batch of boxes: lower and upper bounds, one column a box


def _flow_remainder(lm: LoopModel, pre: Program, T: float, ns: int,
                    R_rows: list[int]) -> Callable[[np.ndarray, np.ndarray, np.ndarray], _Batch]:  # fmt: skip
    """The prover's remainder hook: the flow's Taylor remainder over a sample, enclosed over a batch of boxes and
    written into their rows of the remainder inputs (``R_rows``; ``ns``: the set's coordinates before the inputs)."""

    def remainder(lo: np.ndarray, hi: np.ndarray, rr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        N = lo.shape[1]
        rb = Box.of(np.broadcast_to(rr[:, None], (len(rr), N)))
        xp, up_ = enclose(pre, [Box(lo[:ns], hi[:ns]), rb, Box(lo[ns:], hi[ns:])])
        R = lm.flow.remainder(xp, [up_], T)
        lo, hi = lo.copy(), hi.copy()
        lo[[ns + k for k in R_rows]] = R.lo
        hi[[ns + k for k in R_rows]] = R.hi
        return lo, hi

    return remainder


def _hulls(proof: Proof, lm: LoopModel, sel: np.ndarray, n_est: int) -> tuple:
    """From the proof's enclosure of the map's extra outputs: each estimate's largest increment per sample (inf
    unless proven), and the hulls over the set of the estimates in use, the error state, the command and the
    estimates' states."""
    n_e, n_th, nu = len(lm.names), len(lm.est_names), lm.step.nu
    nx_ = proof.extra
    k = 0
    inc = np.full(n_th, np.inf)
    if proof.proven:
        inc_sel = np.maximum(np.abs(nx_.lo[: len(sel)]), np.abs(nx_.hi[: len(sel)]))
        inc[:] = 0.0  # an estimate in the modes: no drift of its own
        inc[sel] = inc_sel
    k += len(sel)
    est_hull = (nx_.lo[k : k + n_est], nx_.hi[k : k + n_est])
    k += n_est
    state_hull = (nx_.lo[k : k + n_e], nx_.hi[k : k + n_e])
    k += n_e
    u_hull = (nx_.lo[k : k + nu], nx_.hi[k : k + nu])
    k += nu
    th_hull = (nx_.lo[k : k + n_th], nx_.hi[k : k + n_th])  # the estimates' states over the set
    return inc, est_hull, state_hull, u_hull, th_hull


def prove_at(lm: LoopModel, T: float, theta0: np.ndarray, theta_box: tuple[np.ndarray, np.ndarray],
             hold: np.ndarray | None = None, work: int = WORK, max_boxes: int = 20000,
             start: np.ndarray | None = None, crowded: int = 3000, frozen: bool = False,
             tighten: tuple[float, ...] = (), goal: np.ndarray | None = None,
             cap: WallClockCap | None = None) -> BoxProof:  # fmt: skip
    """Prove a set of ``lm``'s loop at period ``T`` invariant (see the module).

    ``theta0``: the estimates the centre is taken at; ``theta_box``: the estimates' range the proof covers;
    ``hold``: per estimate, True to prove it stays in its range (a projection, a sigma modification: a coordinate
    of the set), False to let it be a parameter of the proof (its increment per sample bounded instead).
    ``crowded``: boxes from which a tight set grows rather than be cut finer (small: a faster proof of a larger
    set, what a search of the largest period needs). ``frozen``: every estimate its own slow coordinate and the
    error's modes those of the loop with the estimates held (see :func:`_coordinates`). ``tighten``: once proven,
    factors by which the error's radii are shrunk in turn and the smaller set proven again (:func:`_tightened`).
    ``goal``: per estimate, the increment per sample its horizon asks for; once proven, the free slow coordinates'
    increments are enclosed again over finer boxes while above it (:func:`_refined_increment`). ``work``: the
    boxes each of these proofs may enclose (see :data:`WORK`); ``cap``: the outer wall-clock cap.
    """
    t0 = time.perf_counter()
    n_e, n_th = len(lm.names), len(lm.est_names)
    hold = np.zeros(n_th, dtype=bool) if hold is None else np.asarray(hold, dtype=bool)
    F = lm.function(T)
    inp = lm.inputs
    u_c = _centre_inputs(lm)
    xe0 = np.zeros(n_e) if start is None else np.asarray(start, dtype=float)
    c = _newton(F, xe0, theta0, u_c)

    def fail(why: str, rho: float = math.nan) -> BoxProof:
        z = np.zeros(0)
        return BoxProof(T, False, why, np.zeros(n_e), np.zeros((n_e, 0)), z, 0, 0, theta0, theta_box,
                        np.zeros(n_th, dtype=bool), np.full(n_th, np.inf), (z, z), (z, z), (z, z), rho, 0, 0,
                        time.perf_counter() - t0)  # fmt: skip

    if c is None:
        return fail("no fixed point of the loop at the mean quantisation error")
    xe, th, u = ca.SX.sym("xe", n_e), ca.SX.sym("th", n_th), ca.SX.sym("u", len(inp.names))
    out = F(xe, th, u)
    jac = ca.Function("J", [xe, th, u], [ca.jacobian(out[0], xe), ca.jacobian(out[0], th), ca.jacobian(out[0], u),
                                         ca.jacobian(out[1], xe), ca.jacobian(out[1], th),
                                         ca.jacobian(out[1], u)])  # fmt: skip
    A, A_th, B, Tx, Tth, B_th = (np.asarray(m) for m in jac(c, theta0, u_c))
    eye = np.eye(n_e)
    try:
        V_s, V_m, W, reals, discs, M_s, rho, sel = _coordinates(A, A_th, Tx, Tth, T, frozen)
    except (ValueError, np.linalg.LinAlgError) as exc:
        return fail(f"no modal coordinates of the loop ({exc})")
    if rho >= 1.0:
        return fail(f"the linearised loop does not contract at this period (spectral radius {rho:.6g})", rho)
    kappa = inverse_error(np.hstack([V_s, V_m]), W)
    if not math.isfinite(kappa):
        return fail("the modal basis is ill-conditioned (repeated eigenvalues)", rho)
    p_idx = inp.index("p")
    B_p = B[:, p_idx] if p_idx else np.zeros((n_e, 0))
    C_p = np.linalg.solve(eye - A, B_p) if p_idx else np.zeros((n_e, 0))  # the equilibrium's shift with p
    n_real_e, n_disc = len(reals), len(discs)
    least = _least_extent(V_s, W, np.vstack([B, B_th]), M_s, inp, lm.step.ny)
    slow = np.zeros(n_th, dtype=bool)
    slow[sel] = True
    held = np.flatnonzero(hold & slow)  # slow coordinates proven to stay in their box (projection, sigma)
    free = np.flatnonzero(~hold & slow)  # slow coordinates that are parameters of the proof (the horizon)
    th_lo, th_hi = np.asarray(theta_box[0], float), np.asarray(theta_box[1], float)
    th_c = 0.5 * (th_lo + th_hi)
    c_full = np.concatenate([c, theta0])
    frame = _Frame(c_full, V_s, V_m, W, C_p, theta0, th_c, sel, held, free, n_real_e, n_disc)
    n_real = frame.n_real
    G, Gc, Yf, pre, Gt = _normalised_map(lm, F, frame)
    v_lo = np.concatenate([th_lo[free], inp.lo])
    v_hi = np.concatenate([th_hi[free], inp.hi])
    cut = tuple([True] * free.size + list(inp.cut))
    grow = tuple([True] * n_real_e + [True] * held.size + [True] * n_disc)
    labels = (*[f"mode {i + 1}, multiplier {x:.6g}" for i, x in enumerate(reals)],
              *[f"the slow coordinate of {lm.est_names[k]}, held" for k in held],
              *[f"disc {b + 1}, modulus {mod:.6g}" for b, (mod, _) in enumerate(discs)])  # fmt: skip
    imap = InvariantMap(G, n_real, n_disc, v_lo, v_hi, cut, grow, Gc, labels)
    # ---- the start: the linear loop's smallest invariant set (each mode's drive over its contraction)
    r0 = _linear_radii(Yf, n_real_e, held, n_disc, reals, discs, v_lo, v_hi, theta_box, _radius_floor(frame), M_s)
    r_max = r0 * R_MAX_FACTOR
    r_max[n_real_e:n_real] = 2.0 * r0[n_real_e:n_real]  # a held box: its clamp range, some room for the fast part
    remainder = _flow_remainder(lm, pre, T, n_real + 2 * n_disc, [free.size + k for k in inp.index("R")])
    cuts = {n_real + 2 * b + 1: 8 for b in range(n_disc)}
    contraction = np.array([abs(x) for x in reals] + [0.0] * held.size + [m for m, _ in discs])
    proof = prove(imap, r0, r_max, cuts, remainder, max_boxes=max_boxes, max_work=work, inside=INSIDE,
                  contraction=contraction, crowded=crowded, cap=cap, room_when_stalled=_stall_room(frame))  # fmt: skip
    spent = proof.work
    proof, more = _tightened(imap, proof, tighten, frame, (cuts, remainder, contraction), work, cap)
    spent += more
    if held.size:  # a held coordinate's radius may grow past its box's half-width (to r_max): the set is th_c +- r
        r_h = proof.r[n_real_e:n_real]
        th_lo, th_hi = th_lo.copy(), th_hi.copy()
        th_lo[held] = np.minimum(th_lo[held], -up(r_h - th_c[held]))  # rounded down
        th_hi[held] = np.maximum(th_hi[held], up(th_c[held] + r_h))
    inc, est_hull, state_hull, u_hull, th_hull = _hulls(proof, lm, sel, F.nnz_out(4))
    if proof.proven and goal is not None and free.size:
        aim = np.where(hold, np.inf, np.asarray(goal, float))[sel]  # a held estimate needs no horizon
        refined, more = _refined_increment(imap, proof, remainder, aim, work, cap)
        inc[sel] = np.minimum(inc[sel], refined)
        spent += more
    # the modal inverse: W is a float matrix near V^-1; the true coordinates differ by kappa |W z|, the norm over the
    # modes and the slow coordinates (th_m' - theta0: they reach their box's far end and an increment on)
    worst_y = np.concatenate([proof.worst[:n_real_e] * proof.r[:n_real_e],
                              np.sqrt(np.maximum(proof.worst[n_real:], 0.0)) * proof.r[n_real:]])  # fmt: skip
    reach = np.zeros(0)
    if proof.proven and sel.size:
        reach = np.maximum(np.abs(th_lo[sel] - theta0[sel]), np.abs(th_hi[sel] - theta0[sel])) + inc[sel]
    slack = kappa * max(float(np.max(worst_y, initial=0.0)), float(np.max(reach, initial=0.0)))
    proven = proof.proven and bool(np.all(worst_y + slack < proof.r[np.r_[0:n_real_e, n_real : n_real + n_disc]]))
    why = proof.why if not proof.proven else ("" if proven else "the modal inverse's error leaves no margin")
    tele = None
    if proven and sel.size:
        inc[sel] = up(inc[sel] + slack)  # a slow coordinate's own error from W
        if Gt is not None:
            tele = _telescope_terms(InvariantMap(Gt, n_real, n_disc, v_lo, v_hi, cut, grow), proof, frame, remainder,
                                    inc[sel])  # fmt: skip
    inv = np.zeros(n_th, dtype=bool)
    inv[held] = proven
    inv[~slow] = proven  # an estimate in the modes is in the invariant set itself
    return BoxProof(T, proven, why, c, V_s, proof.r, n_real, n_disc, np.asarray(theta0, float), (th_lo, th_hi), inv,
                    inc, state_hull, est_hull, u_hull, rho, proof.boxes, proof.rounds, time.perf_counter() - t0, V_m,
                    C_p, proof, G, imap, W, th_hull, sel, frozen, tele, least_extent=least,
                    remainder=remainder, work=spent)  # fmt: skip


def _stall_room(fr: _Frame) -> np.ndarray:
    """Per radius of the set, whether a stall of the prover's cuts may give it room: the error's modes and discs,
    not a held estimate's (its box is the clamp's: wider, it drives every other coordinate)."""
    room = np.ones(fr.n_real + fr.n_disc, dtype=bool)
    room[fr.n_real_e : fr.n_real] = False
    return room


def _least_extent(V_s: np.ndarray, W: np.ndarray, B: np.ndarray, M_s: np.ndarray, inp: Inputs, n: int) -> np.ndarray:
    """Per axis, the position half-extent (counts) of the linear loop's minimal invariant set in the modes (the
    quantisers and the other bounded inputs as its drive): no invariant set of any shape is smaller."""
    half = np.where(np.isfinite(inp.hi - inp.lo), 0.5 * (inp.hi - inp.lo), 0.0)
    return minimal_extent(M_s, W[: V_s.shape[1]] @ B, half, V_s[:n])


REFINE_BOXES = 3000  # the increments' finer enclosure (_refined_increment): boxes at most (maglev's hour: 140)
REFINE_PICK = 128  # boxes cut per round
_REFINE_DEBUG = bool(os.environ.get("AOF_REFINE_DEBUG"))


def _refined_increment(imap: InvariantMap, proof: Proof, remainder: Callable, goal: np.ndarray, work: int = WORK,
                       cap: WallClockCap | None = None) -> tuple[np.ndarray, int]:  # fmt: skip
    """The slow coordinates' largest |increment| per sample over the proven set, enclosed again by branch and bound
    on its supremum: the boxes that carry a coordinate's largest bound are halved along the side where the
    gradient's spread times the half-width is largest (the mean-value form's excess, of second order in a box's
    size) and enclosed afresh, while a bound is above its ``goal`` (inf: none), within ``work`` boxes enclosed and
    REFINE_BOXES; not at all, or no further, once an increment at a box's middle (a value it takes) is above its
    goal: no enclosure gives that horizon then. Sound: the boxes always cover the set. Returns the bounds and the
    boxes enclosed."""
    t0 = time.perf_counter()
    m, ns = goal.size, imap.ns
    d_lo, d_hi = imap.domain()
    width = np.where(np.isfinite(d_hi - d_lo) & (d_hi > d_lo), d_hi - d_lo, 0.0)
    n = d_lo.size

    def bound(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per box: each increment's bound, its value at the middle, and per side the spread of its gradient
        over the box times the side's half-width (the mean-value form's excess: where a cut helps)."""
        enc = enclose_boxes(imap, proof.r, lo, hi, remainder, want_extra=True, only_above=np.inf)
        ok = np.isfinite(lo + hi)
        mid = np.where(ok, 0.5 * (lo + hi), 0.0)
        N = lo.shape[1]
        rb = np.broadcast_to(proof.r[:, None], (proof.r.size, N))
        at = np.asarray(imap.G.map(N)(mid[:ns], rb, mid[ns:])[1])[:m]
        box_s, box_u = Box(enc.lo[:ns], enc.hi[:ns]), Box(enc.lo[ns:], enc.hi[ns:])
        J = enclose(imap._jac_extra, [box_s, Box.of(np.array(rb)), box_u])[0]
        nx = imap.G.nnz_out(1)
        spread = (J.hi - J.lo).reshape(n, nx, N)[:, :m]  # (side, increment, box)
        rad = np.where(ok, 0.5 * (hi - lo), 0.0)
        excess = np.where(np.isfinite(spread), spread, 0.0) * rad[:, None, :]
        return np.maximum(np.abs(enc.extra.lo[:m]), np.abs(enc.extra.hi[:m])), np.abs(at), excess

    lo, hi = proof.lo, proof.hi
    mid = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), 0.0)
    rb = np.broadcast_to(proof.r[:, None], (proof.r.size, lo.shape[1]))
    seen = np.max(np.abs(np.asarray(imap.G.map(lo.shape[1])(mid[:ns], rb, mid[ns:])[1])[:m]), axis=1)
    aimed = np.isfinite(goal)
    if not np.any(aimed) or np.any(aimed & (seen > goal)):
        return np.full(m, np.inf), 0  # a value an increment takes is above its goal: no enclosure gives the horizon
    U, at, X = bound(lo, hi)
    spent = lo.shape[1]
    while spent < work and lo.shape[1] < REFINE_BOXES and not (cap is not None and cap.spent()):
        top = np.max(U, axis=1)
        want = top > goal
        if not np.any(want) or np.any(aimed & (seen > goal)):
            break
        hot = np.flatnonzero(np.any(want[:, None] & (U >= 0.9 * top[:, None]), axis=0))
        pick = hot[np.argsort(-np.max(U[:, hot] / np.maximum(top[:, None], 1e-300), axis=0))][:REFINE_PICK]
        share = np.sum(X[:, want][:, :, pick] / np.maximum(top[want], 1e-300)[None, :, None], axis=1)
        rel = np.where(width[:, None] > 0, (hi[:, pick] - lo[:, pick]) / np.maximum(width[:, None], 1e-300), 0.0)
        share = np.where(rel > 0, share, -1.0)
        row = np.where(np.max(share, axis=0) > 0, np.argmax(share, axis=0), np.argmax(rel, axis=0))
        cols = np.arange(pick.size)
        a_lo, a_hi, b_lo, b_hi = lo[:, pick].copy(), hi[:, pick].copy(), lo[:, pick].copy(), hi[:, pick].copy()
        cut = 0.5 * (a_lo[row, cols] + a_hi[row, cols])
        a_hi[row, cols], b_lo[row, cols] = cut, cut
        U_new, at_new, X_new = bound(np.hstack([a_lo, b_lo]), np.hstack([a_hi, b_hi]))
        spent += 2 * pick.size
        keep = np.setdiff1d(np.arange(lo.shape[1]), pick)
        lo, hi = np.hstack([lo[:, keep], a_lo, b_lo]), np.hstack([hi[:, keep], a_hi, b_hi])
        U, X = np.hstack([U[:, keep], U_new]), np.concatenate([X[:, :, keep], X_new], axis=2)
        seen = np.maximum(seen, np.max(at_new, axis=1))
        if _REFINE_DEBUG:
            print(f"refine: {lo.shape[1]} boxes, bound {np.max(U, axis=1)}, goal {goal}, seen {seen}, "
                  f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
    return np.max(U, axis=1), spent


def _telescope_terms(imt: InvariantMap, proof: Proof, fr: _Frame, remainder: Callable, inc: np.ndarray) -> tuple:
    """The telescoped horizon's terms over the proof's boxes (``imt``: the map of :func:`_telescoped`'s outputs):
    the I&I estimate's step (lo, hi), b over the set (lo, hi), and b over the set whose free slow coordinates reach
    one increment beyond their box, where the next state is while this one is in the set (lo, hi; not walked, and
    unbounded, where that step is no slower than the increment: the telescoped bound cannot win there)."""
    m = len(fr.sel)
    e = enclose_boxes(imt, proof.r, proof.lo, proof.hi, remainder, want_extra=True, only_above=np.inf).extra
    d_lo, d_hi = np.min(e.lo[:m], axis=1), np.max(e.hi[:m], axis=1)
    b_lo, b_hi = np.min(e.lo[m:], axis=1), np.max(e.hi[m:], axis=1)
    if not np.any(np.minimum(d_hi, -d_lo) < inc):
        return d_lo, d_hi, b_lo, b_hi, np.full(m, -np.inf), np.full(m, np.inf)
    lo, hi = proof.lo.copy(), proof.hi.copy()
    ns = imt.ns
    pos = {int(j): q for q, j in enumerate(fr.sel)}
    for k, j in enumerate(fr.free):
        lo[ns + k] -= inc[pos[int(j)]]
        hi[ns + k] += inc[pos[int(j)]]
    e = enclose_boxes(imt, proof.r, lo, hi, remainder, want_extra=True, only_above=np.inf).extra
    bx_lo, bx_hi = np.min(e.lo[m:], axis=1), np.max(e.hi[m:], axis=1)
    return d_lo, d_hi, b_lo, b_hi, np.minimum(bx_lo, b_lo), np.maximum(bx_hi, b_hi)


def _tightened(imap: InvariantMap, proof: Proof, factors: tuple[float, ...], fr: _Frame, how: tuple,
               work: int, cap: WallClockCap | None) -> tuple[Proof, int]:  # fmt: skip
    """The proof of the same set's shape shrunk by each factor in turn (the error's radii; a held box stays), proven
    afresh without growth, while it is proven: the prover grows a set until its forms fit (by AIM of the margin),
    so the first set it proves can be looser than one it can. ``how``: the cuts, remainder and contractions.
    Returns the proof and the boxes the attempts enclosed."""
    cuts, remainder, contraction = how
    n_real_e, n_real = fr.n_real_e, fr.n_real
    spent = 0
    for f in factors:
        if not proof.proven:
            break
        small = proof.r.copy()
        small[:n_real_e] *= f
        small[n_real:] *= f
        again = prove(imap, small, small, cuts, remainder, max_boxes=max(4 * proof.boxes, 400), max_work=work,
                      inside=INSIDE, contraction=contraction, crowded=1 << 40, cap=cap,
                      room_at_half_work=False, room_when_stalled=False)  # fmt: skip
        spent += again.work
        if not again.proven:
            break
        proof = again
    return proof, spent


def _linear_radii(Y: ca.Function, n_real_e: int, held: np.ndarray, n_disc: int, reals: list[float],
                  discs: list[tuple[float, float]], v_lo: np.ndarray, v_hi: np.ndarray,
                  theta_box: tuple[np.ndarray, np.ndarray], floor: np.ndarray,
                  M: np.ndarray) -> np.ndarray:  # fmt: skip
    """The linear loop's smallest invariant set of this shape, times :data:`START`: the radii ``r`` with
    ``kappa_i r_i + sum_j c_ij r_j + d_i = r_i`` (``kappa`` each block's contraction, ``c`` the coupling between
    blocks in ``M = W A V`` in the blocks' norms, ``d`` the inputs' drive: |d y / d v| times their half-ranges)."""
    n_real = n_real_e + held.size
    ns = n_real + 2 * n_disc
    s, r, v = ca.SX.sym("s", ns), ca.SX.sym("r", n_real + n_disc), ca.SX.sym("v", len(v_lo))
    J = np.asarray(ca.Function("Jv", [s, r, v], [ca.jacobian(Y(s, r, v)[0], v)])(np.zeros(ns), np.ones(n_real + n_disc),
                                                                                   0.5 * (v_lo + v_hi)))  # fmt: skip
    half = 0.5 * (v_hi - v_lo)
    # nodes: the real error coordinates, then the discs (rows/columns of M: real ones, then the pairs)
    rows = [[i] for i in range(n_real_e)] + [[n_real_e + 2 * b, n_real_e + 2 * b + 1] for b in range(n_disc)]
    kappa = np.array([abs(x) for x in reals] + [m for m, _ in discs])
    k = len(rows)
    d = np.zeros(k)
    C = np.zeros((k, k))
    for a, ra in enumerate(rows):
        d[a] = float(np.sum(np.linalg.norm(J[ra], axis=0) * half))
        for b, rb in enumerate(rows):
            if a != b:
                C[a, b] = float(np.linalg.norm(M[np.ix_(ra, rb)], 2))
    Mm = np.eye(k) - np.diag(kappa) - C
    try:
        sol = np.linalg.solve(Mm, d)
    except np.linalg.LinAlgError:
        sol = np.full(k, np.nan)
    if not np.all(np.isfinite(sol)) or np.any(sol < 0):  # the coupling outweighs the contraction: decoupled start
        sol = d / np.maximum(1.0 - kappa, 1e-15)
    r0 = np.zeros(n_real + n_disc)
    r0[:n_real_e] = sol[:n_real_e] * START
    for j_, j in enumerate(held):
        r0[n_real_e + j_] = 0.5 * (theta_box[1][j] - theta_box[0][j])
    r0[n_real:] = sol[n_real_e:] * START
    return np.maximum(r0, floor)


__all__ = ["BoxProof", "LoopModel", "loop_model", "prove_at"]


# ------------------------------------------------------------------------------------------------ a design's proof
PROOF_MARGIN = 0.02  # the estimates' box: their settled range widened on each side by 2 % of their size ...
PROOF_RANGE = 0.25  # ... plus a quarter of that range
BISECTION_PROOFS = 6  # proofs at most in the search of the largest period
BISECTION_RATIO = 1.03  # ... which stops when the bracket is this narrow
SEARCH_BOXES = 4000  # a search proof's boxes at most (the largest period needs proven, not small)


@dataclass(frozen=True)
class DesignProof:
    """The proof of a design's loop: at its own period, the largest period, the horizon, the estimates' bounds."""

    lm: LoopModel
    at_spec: BoxProof
    searched: tuple[BoxProof, ...]  # the search of the largest period, in the order run
    max_period_s: float  # the largest period proven (0 when the spec's is not)
    linear_limit_s: float  # where the linearised loop about the centre stops contracting
    theta_start: tuple[np.ndarray, np.ndarray]  # the estimates' settled range: where the horizon starts
    horizon_s: float  # the estimates stay in at_spec.theta_box at least this long (inf: held by the design)
    held: np.ndarray  # per estimate: "projection", "sigma" or ""
    crossings: tuple[str, ...]  # declared bounds an estimate crosses (refusals, each naming the remedy)
    seconds: float
    checked_by: BallCheck | None = None  # the second evaluator's re-check (None: not proven, none ran)
    work: int = 0  # boxes enclosed by all the proofs above
    capped: str = ""  # the outer wall-clock cap's reason when it stopped a proof here (the result is load-dependent)


def estimate_box(settled: dict[str, np.ndarray], names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The estimates' settled range and the box the proof covers (widened by PROOF_MARGIN and PROOF_RANGE)."""
    lo = np.array([float(np.min(settled[n])) for n in names])
    hi = np.array([float(np.max(settled[n])) for n in names])
    pad = PROOF_MARGIN * np.maximum(np.abs(lo), np.abs(hi)) + PROOF_RANGE * (hi - lo)
    return lo, hi, lo - pad, hi + pad


CORNERS = 256  # projection boxes' corners at most whose frozen loops are measured (8 held estimates)


def _corner_verdict(lm: LoopModel, T: float, box: tuple[np.ndarray, np.ndarray], projected: np.ndarray,
                    theta0: np.ndarray, start: np.ndarray) -> str:  # fmt: skip
    """Why a failed proof over a projection box cannot succeed, when that is so: the corner of the box (the projected
    estimates at their bounds, the others at ``theta0``) at which the loop with the estimates frozen has no fixed
    point or does not contract: a measured verdict, not a proof. A frozen linear loop that does not contract has no
    bounded set invariant under the quantisers (they drive its growing mode), and a held estimate pinned at a
    corner by its clamp moves little, so the proof's one-sample sets, which must hold for every estimate in the box,
    do not close there; "" when every corner's frozen loop contracts (the failure is then the proof's)."""
    idx = np.flatnonzero(projected)[: int(math.log2(CORNERS))]
    F = lm.function(T)
    u_c = _centre_inputs(lm)
    n_e, n_th = len(lm.names), len(lm.est_names)
    xe, th, u = ca.SX.sym("xe", n_e), ca.SX.sym("th", n_th), ca.SX.sym("u", len(lm.inputs.names))
    A = ca.Function("A", [xe, th, u], [ca.jacobian(F(xe, th, u)[0], xe)])
    worst, at = 0.0, None
    for bits in range(2**idx.size):
        corner = np.array(theta0, dtype=float)
        for q, k in enumerate(idx):
            corner[k] = box[1][k] if bits >> q & 1 else box[0][k]
        c = _newton(F, np.asarray(start, dtype=float), corner, u_c)
        rho = math.inf if c is None else float(np.max(np.abs(np.linalg.eigvals(np.asarray(A(c, corner, u_c))))))
        if rho > worst:
            worst, at = rho, corner
    if at is None or worst < 1.0:
        return ""
    where = ", ".join(f"{lm.est_names[k]} = {at[k]:.6g}" for k in idx)
    what = "has no fixed point" if math.isinf(worst) else f"does not contract (spectral radius {worst:.6g} a sample)"
    return (f"; at the corner {where} of the projected estimates' box (the projection box, padded by beta's motion) "
            f"the loop with the estimates frozen {what}, which a set held over the whole box would have to contain: "
            f"narrow the projection box about the true values")  # fmt: skip


def linear_limit(lm: LoopModel, theta0: np.ndarray, start: np.ndarray, T0: float) -> float:
    """The period at which the linearised loop about its centre (estimates moving, A - V_th dtheta'/dx) reaches a
    spectral radius of 1: a geometric search from T0 then bisection (no box can be proven beyond)."""

    slow_k: list[int | None] = [None]

    def radius(T: float) -> float:
        F = lm.function(T)
        u_c = _centre_inputs(lm)
        c = _newton(F, start, theta0, u_c)
        if c is None:
            return math.inf
        n_e, n_th = len(lm.names), len(lm.est_names)
        xe, th, u = ca.SX.sym("xe", n_e), ca.SX.sym("th", n_th), ca.SX.sym("u", len(lm.inputs.names))
        out = F(xe, th, u)
        x = ca.vertcat(xe, th)
        M = np.asarray(ca.Function("J", [xe, th, u], [ca.jacobian(ca.vertcat(out[0], out[1]), x)])(c, theta0, u_c))
        lam = np.linalg.eigvals(M)
        if slow_k[0] is None:
            slow_k[0] = _slow_count(lam, T, n_th)  # at the spec's period: the estimates' slow coordinates
        rest = lam[np.argsort(np.abs(lam - 1.0))[slow_k[0] :]]  # all but the slow ones (nearest 1)
        return float(np.max(np.abs(rest))) if rest.size else 0.0

    radius(T0)
    lo, hi = T0, None
    T = T0
    for _ in range(40):
        T *= 1.5
        if radius(T) >= 1.0:
            hi = T
            break
        lo = T
    if hi is None:
        return lo
    while hi / lo > 1.0005:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return lo


def _centre_inputs(lm: LoopModel) -> np.ndarray:
    inp = lm.inputs
    u_c = inp.mid.copy()
    u_c[inp.index("q_enc")] = 0.5
    u_c[inp.index("q_dac")] = 0.0
    for k, j in enumerate(inp.index("p")):
        u_c[j] = lm.p0[k]
    u_c[inp.index("R")] = 0.0
    return u_c


def tilde_settled(
    lm: LoopModel, cols: dict[str, np.ndarray], settled: dict[str, np.ndarray], every: int = 97
) -> dict[str, np.ndarray]:
    """The run's estimates in the proof's coordinates, theta_hat + beta at the true position (every ``every``-th row
    and the last)."""
    step = lm.step
    n, cpu = step.ny, step.counts_per_unit
    rows = np.r_[np.arange(0, len(cols["t"]), every), len(cols["t"]) - 1]

    def col(name: str, i: int) -> np.ndarray:
        return np.asarray(cols[name if n == 1 else f"{name}_{i + 1}"])[rows]

    pos = [col("x1", i) * cpu - (col("r1", i) * cpu if lm.kind == "tracked" else 0.0) for i in range(n)]
    vel = [col("x2", i) for i in range(n)]
    others = [np.asarray(cols[state_column(s)])[rows] for s in lm.names[2 * n :]]
    XE = np.vstack([*pos, *vel, *others])
    U = np.tile(_centre_inputs(lm)[:, None], (1, XE.shape[1]))
    B = np.asarray(lm._parts.beta.map(XE.shape[1])(XE, U))
    out = dict(settled)
    for k, name in enumerate(lm.est_names):
        out[name] = np.asarray(cols[state_column(name)])[rows] + B[k]
    return out


def declared_ranges(d: Derivation) -> dict[str, tuple[float, float, str]]:
    """Each estimate's declared range (label -> (lo, hi, what it is)): its truth over the unknowns' declared bounds
    and signs, by the interval walk (a sign alone: a bound at 0)."""
    design, spec = d.design, d.spec
    out = {}
    for claim in design.estimates:
        if claim.truth is None:
            continue
        truth = design.expand(ca.SX(claim.truth))
        syms = [v for v in ca.symvar(truth)]
        lo, hi = [], []
        for v in syms:
            info = spec.unknowns.get(v.name())
            a = info.lower if info is not None and info.lower is not None else -math.inf
            b = info.upper if info is not None and info.upper is not None else math.inf
            if info is not None and info.sign == 1:
                a = max(a, 0.0)
            if info is not None and info.sign == -1:
                b = min(b, 0.0)
            if a == 0.0 and info is not None and info.sign == 1:
                a = 1e-300  # strictly positive: 1/b keeps its sign
            if b == 0.0 and info is not None and info.sign == -1:
                b = -1e-300
            lo.append(a)
            hi.append(b)
        if not syms:
            continue
        f = ca.Function("truth", [ca.vertcat(*syms)], [truth])
        box = enclose(Program.of(f), [Box.of(np.array(lo), np.array(hi))])[0]
        a, b = float(box.lo[0]), float(box.hi[0])
        what = ", ".join(_declared_text(spec.unknowns.get(v.name()), v.name()) for v in syms)
        out[claim.label] = (a, b, f"{claim.meaning or claim.label} = {claim.truth}; declared {what}")
    return out


def _declared_text(info: Any, name: str) -> str:
    if info is None:
        return f"{name} free"
    # the range declared_ranges walks: a sign tightens a bound to 0, and a bound at 0 with a sign is strict
    lo, hi = info.lower, info.upper
    if info.sign is not None and info.sign > 0:
        lo = 0.0 if lo is None else max(lo, 0.0)
    if info.sign is not None and info.sign < 0:
        hi = 0.0 if hi is None else min(hi, 0.0)
    parts = []
    if lo is not None:
        parts.append(f"{name} {'>' if lo == 0.0 and info.sign is not None and info.sign > 0 else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{name} {'<' if hi == 0.0 and info.sign is not None and info.sign < 0 else '<='} {hi:g}")
    return " and ".join(parts) or f"{name} free"


def crossings(d: Derivation, ranges: dict[str, tuple[float, float]], where: str) -> list[str]:
    """The refusals for estimates (label -> their [lo, hi]) that cross their declared range, each naming the
    estimate, the bound and the remedy."""
    declared = declared_ranges(d)
    out = []
    box = d.spec.design.get("projection")
    for label, (lo, hi) in ranges.items():
        if label not in declared:
            continue
        a, b, what = declared[label]
        for value, bound, side in ((lo, a, "lower"), (hi, b, "upper")):
            # against the range's closure: a strict sign's bound is 1e-300 for the walk's sake (1/b keeps its
            # sign), and an estimate held at 0 by a projection box [0, ...] is on the truth's closure, not past it
            shown = 0.0 if abs(bound) < 1e-200 else bound
            crossed = value < shown if side == "lower" else value > shown
            if not crossed or not math.isfinite(bound):
                continue
            remedy = ("add a projection box ([design] projection = [[lo, hi], ...], one per estimate, within the "
                      "declared bounds) so that the C keeps the estimate inside" if box is None else
                      "narrow the projection box to the declared bounds")  # fmt: skip
            out.append(f"the estimate {label} ({what}) reaches {value:.6g} {where}, beyond its declared {side} bound "
                       f"{shown:g}: {remedy}")  # fmt: skip
    return out


def prove_design(d: Derivation, settled: dict[str, np.ndarray], start: np.ndarray, beta: dict[str, np.ndarray],
                 step_errors: Any = None, horizon_s: float = 3600.0, parameters: str = "true",
                 search: bool = True, work: int = WORK, budget_s: float = CAP_S,
                 theta_box: tuple[np.ndarray, np.ndarray] | None = None, cols: dict[str, np.ndarray] | None = None,
                 cap: WallClockCap | None = None) -> DesignProof:  # fmt: skip
    """The proof of ``d``'s loop (see the module): ``settled`` the estimates' states over the settled part of the
    nominal C run (name -> values), ``start`` a guess of the error state's fixed point, ``beta`` the run's I&I terms
    (label -> values; the projection box of theta_hat is the estimate's less beta); ``theta_box``: the estimates'
    box instead of :func:`estimate_box`'s. ``work``: the work budget (boxes enclosed, :data:`WORK`), which makes
    every decision; ``budget_s``: the outer wall-clock cap (or ``cap``, one shared with other proofs), reported in
    ``capped`` when it stops a proof."""
    t0 = time.perf_counter()
    cap = WallClockCap(budget_s) if cap is None else cap
    lm = loop_model(d, step_errors, horizon_s, parameters)
    T0 = lm.step.dt
    if lm.tilde and cols is not None:
        settled = tilde_settled(lm, cols, settled)
    s_lo, s_hi, lo, hi = estimate_box(settled, lm.est_names)
    if theta_box is not None:
        lo, hi = np.minimum(np.asarray(theta_box[0], float), s_lo), np.maximum(np.asarray(theta_box[1], float), s_hi)
    theta0 = np.array([float(settled[n][-1]) for n in lm.est_names])
    held = np.array([""] * len(lm.est_names), dtype=object)
    robust = d.design.robust
    if robust is not None and robust.kind == "sigma":
        held[:] = "sigma"
    proj = d.spec.design.get("projection")
    if proj is not None and lm.step.clamped:
        # theta_hat_i is clamped to [lo_i - beta_i, hi_i - beta_i] (this sample's beta): its range, with the
        # run's beta and a margin for beta's motion over the set
        for k, name in enumerate(lm.est_names):
            i = int(name.rsplit("_", 1)[1]) - 1
            if i >= len(proj):
                continue
            b = np.asarray(beta.get(f"theta_{i + 1}", [0.0]), dtype=float)
            if lm.tilde:  # theta_hat + beta: the projection box, widened by beta's motion in a sample (and 5 %)
                step_b = float(np.max(np.abs(np.diff(b)))) if b.size > 1 else 0.0
                pad = 2.0 * step_b + 0.05 * (proj[i][1] - proj[i][0])
                lo[k], hi[k] = proj[i][0] - pad, proj[i][1] + pad
            else:
                spread = float(np.max(b) - np.min(b)) if b.size else 0.0
                pad = 0.5 * spread + 0.01 * (proj[i][1] - proj[i][0])
                lo[k] = proj[i][0] - float(np.max(b)) - pad
                hi[k] = proj[i][1] - float(np.min(b)) + pad
            held[k] = "projection"
    hold = held != ""
    # the increment per sample that would give the requested horizon (what _refined_increment aims at)
    goal = np.minimum(s_lo - lo, hi - s_hi) / max(math.floor(horizon_s / T0), 1) * (1.0 - 1e-3)
    at_spec = prove_at(lm, T0, theta0, (lo, hi), hold, work=work, start=start, tighten=TIGHTEN, goal=goal, cap=cap)
    spent = at_spec.work
    if not at_spec.proven and len(lm.est_names):  # the other coordinates of the estimates
        other = prove_at(lm, T0, theta0, (lo, hi), hold, work=work, start=start, frozen=True, goal=goal, cap=cap)
        spent += other.work
        if other.proven:
            at_spec = other
    if not at_spec.proven and np.any(held == "projection"):
        at_spec = replace(
            at_spec,
            why=at_spec.why
            + _corner_verdict(
                lm, T0, (lo, hi), held == "projection", theta0, at_spec.centre if start is None else start
            ),
        )
    searched: list[BoxProof] = []
    max_period = T0 if at_spec.proven else 0.0
    t_lin = math.nan
    if at_spec.proven and search:
        t_lin = linear_limit(lm, theta0, at_spec.centre, T0)
        a, b = T0, t_lin
        c_guess = at_spec.centre
        for _ in range(BISECTION_PROOFS):
            if b / a <= BISECTION_RATIO or spent >= work or cap.spent():
                break  # precise enough, or the design's work budget spent (or the outer cap)
            mid = 0.5 * (a + b) if len(searched) else b * 0.995  # first: just below the linear limit
            pr = prove_at(lm, mid, theta0, (lo, hi), hold, work=work, max_boxes=SEARCH_BOXES, start=c_guess,
                          crowded=300, frozen=at_spec.frozen, cap=cap)  # fmt: skip
            spent += pr.work
            searched.append(pr)
            if pr.proven:
                a = mid
                c_guess = pr.centre
            else:
                b = mid
        max_period = a
    horizon = math.inf
    if at_spec.proven:
        free = ~hold & np.isin(np.arange(len(lm.est_names)), at_spec.slow)
        if np.any(free):
            horizon = float(np.min(horizon_samples(at_spec, (s_lo, s_hi))[free])) * T0
    else:
        horizon = 0.0
    remainder = None
    if at_spec.proven:
        at_spec = _with_multistep(at_spec, lm, held)
        if at_spec.multistep is not None:
            at_spec, remainder = _rechecked_multistep(at_spec)
    checked = recheck_sample(at_spec) if at_spec.proven else None
    if checked is not None and remainder is not None:
        checked = replace(checked, remainder=remainder)
    return DesignProof(lm, at_spec, tuple(searched), max_period, t_lin, (s_lo, s_hi), horizon, held, (),
                       time.perf_counter() - t0, checked, spent, cap.why if cap.tripped else "")  # fmt: skip


#: the k-step set is tried where the one-step set's position extent (counts, about its centre) is above this ...
KSTEP_ABOVE_COUNTS = 10.0
KSTEP_ABOVE_LEAST = 2.0  # ... and above this many times the least extent of any invariant set (room to gain)


def _with_multistep(pr: BoxProof, lm: LoopModel, held: np.ndarray) -> BoxProof:
    """``pr`` with the k-step set of :func:`multistep_set` where it is tried and smaller (see the constants): its
    work bounded by counts (about 20 s for maglev), not by what is left of the design's budget."""
    pos = [i for i, n in enumerate(lm.names) if n.startswith("pos_")]
    ext = np.maximum(pr.centre[pos] - pr.state_hull[0][pos], pr.state_hull[1][pos] - pr.centre[pos])
    least = pr.least_extent if pr.least_extent.size == len(pos) else np.zeros(len(pos))
    if not np.any((ext > KSTEP_ABOVE_COUNTS) & (ext > KSTEP_ABOVE_LEAST * least)):
        return pr
    kappa = inverse_error(np.hstack([pr.V, pr.V_th]), pr.W)
    ms = multistep_set(pr, lm, held, kappa)
    return pr if ms is None else replace(pr, multistep=ms)


def _rechecked_multistep(pr: BoxProof) -> tuple[BoxProof, RemainderCheck]:
    """``pr`` with its k-step set where the second evaluator finds its remainder within the bound the proof used
    (:func:`recheck_remainder`), else without it (the one-step set claimed, the check's sentence saying why)."""
    rc = recheck_remainder(pr, pr.multistep)
    if rc.inside:
        return pr, rc
    why = "; so the k-step set is not claimed: the certificate's set is the one-step set"
    return replace(pr, multistep=None), replace(rc, summary=rc.summary + why)


def _samples(room: np.ndarray, first: np.ndarray, per: np.ndarray, extra: int = 0) -> np.ndarray:
    """The most samples N with ``first + (N - extra) * per <= room`` (per side and estimate), 0 if none, inf if
    ``per <= 0``; outward: the room rounded down, the steps up."""
    left = (room - first) * (1.0 - 1e-12) - 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.where(per > 0.0, np.floor(left / np.maximum(up(per), 1e-300)) + extra, np.inf)
    return np.where(left >= 0.0, n, 0.0)


def horizon_samples(pr: BoxProof, start: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Per estimate: the samples for which a state started in the set with the free slow coordinates in ``start``
    stays in the set, their box ``pr.theta_box`` (inf for an estimate that is not a free slow coordinate).

    By induction, while x_0 .. x_k are in the set (so the proof covers them), a slow coordinate's motion is bounded
    three ways, and the least bound holds: (1) the per-sample increment summed, ``(k + 1) inc``; telescoped
    through the I&I estimate ``theta_full = th_m + b`` (b = theta_hat + beta - th_m, :func:`_telescoped`), slow
    where th_m follows beta's fast motion: ``th_m(x_{k+1}) - th_m(x_0) = sum_i dtheta_full(x_i) - (b(x_{k+1}) -
    b(x_0))``, (2) with b's range over the set one increment on (where x_{k+1} is): ``(k + 1) D + w'``, (3) to x_k
    with b's range over the set and the last sample by its increment: ``k D + w + inc`` (D the step's enclosure
    over the set, per side; w, w' b's widths). Each bound grows with k, so the samples kept are the largest of
    the three, per estimate and side; the least over both sides is returned. Sound for any b: clipping in the C's
    estimate in use does not enter (b is beta at the true position, unclipped, and only its range is used)."""
    n_th = len(pr.theta0)
    lo, hi = (np.asarray(v, float) for v in pr.theta_box)
    s_lo, s_hi = (np.asarray(v, float) for v in start)
    out = np.full(n_th, np.inf)
    sel = np.asarray(pr.slow, dtype=int)
    if not pr.proven or not sel.size:
        return out if pr.proven else np.zeros(n_th)
    inc = pr.increment[sel]
    rooms = (hi - s_hi)[sel], (s_lo - lo)[sel]  # up, down
    best = [_samples(r, np.zeros_like(r), inc) for r in rooms]
    if pr.telescoped is not None:
        d_lo, d_hi, b_lo, b_hi, bx_lo, bx_hi = pr.telescoped
        w, wx = up(b_hi - b_lo), up(bx_hi - bx_lo)
        for side, per in ((0, d_hi), (1, -d_lo)):
            reach = _samples(rooms[side], wx, per)
            last = _samples(rooms[side], up(w + inc), per, extra=1)
            best[side] = np.maximum(best[side], np.maximum(reach, last))
    out[sel] = np.minimum(best[0], best[1])
    return out


RECHECK_BOXES = 8  # boxes re-checked by the second evaluator in every certificate (the tests: all); its second-order
# form walks the Hessian in Arb, about a second a box


def recheck_sample(pr: BoxProof, k: int = RECHECK_BOXES, seed: int = 0) -> BallCheck:
    """The second evaluator (Arb balls) on ``k`` of the proof's boxes: the worst by the first evaluator, and a few
    drawn at random."""
    from ..proof import recheck  # noqa: PLC0415

    lo, hi = pr.raw.evaluated
    N = lo.shape[1]
    worst = np.argsort(-np.max(_bounds_of(pr), axis=0))[: max(1, k // 2)] if N else np.array([], int)
    rest = np.random.default_rng(seed).choice(N, size=min(N, k - worst.size), replace=False) if N else worst
    cols = sorted(set(worst.tolist()) | set(rest.tolist()))
    return recheck(pr.imap, pr.r, lo, hi, INSIDE, cols)


def _bounds_of(pr: BoxProof) -> np.ndarray:
    from ..proof import enclose_boxes  # noqa: PLC0415

    lo, hi = pr.raw.evaluated
    return enclose_boxes(pr.imap, pr.r, lo, hi).bound
