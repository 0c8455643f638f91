"""The sampled-data certificate of a design's target loop: largest safe period, quantisation bounds, marginal estimates.

Method. The one-period map of what the C runs is built symbolically in CasADi: the generated
controller step (:func:`adaptive_of.codegen.step.build_step`, forward Euler ``x_c + dx_c``, the
integer position error, the saturation), the quantisers as additive errors (encoder: floor, an
error ``q_enc`` in [0, 1) count subtracted from the position in counts; DAC: round, ``q_dac`` in
[-1/2, 1/2] code added to the command) and the plant over one period under zero-order hold (the
very RK4 Function the loop integrates, :func:`adaptive_of.codegen.sources.plant_function`, with the
substeps of :func:`adaptive_of.codegen.sources.plant_substeps`). The
period ``T`` is a symbol: the step's increments are scaled by ``T / T_spec`` (the step is linear
in its period: ``dx_c = T f_c``, ``dr1 = T r2``).

* ``estimate_box``: the estimates (the controller states ``theta_hat_i``) held by the nominal
  quantised C loop from :data:`SETTLE_S` to :data:`BOX_RUN_S` s, widened on each side by
  :data:`BOX_MARGIN` of their magnitude plus their range.
* ``max_period_s``: with the estimates frozen at each of the box's ``3^p`` grid points (corners,
  edge midpoints, centre), the frozen error loop's fixed point (Newton on the one-period map, no
  quantisation) and the spectral radius of its Jacobian; the smallest over the grid of the first
  period, on a geometric grid of ratio :data:`T_RATIO` from ``T_spec / 16``, at which the radius
  reaches 1, refined by bisection (all grid points walk together, one mapped CasADi call per period);
  then the run check: the linearisation is local and the estimates are in truth free, so the quantised C
  loop is run for :data:`RUN_S` s from the spec's own initial state at the spec's period and at every
  ``k / RUN_GRID`` of that limit from :data:`RUN_FROM` up, and ``max_period_s`` is the largest of these up
  to which every run settles (``details["run_check"]`` lists them and the first failure). Measured on the
  built-ins: near the linear limit a pendulum with known gravity enters a 400-count limit cycle (its
  estimates swept out of the box by the saturation) and the maglev ball falls, both from a state 1 count
  off the set-point, though the frozen loop is stable there.
* ``bounds``: the full adaptive loop (estimates free) linearised at the settled operating point
  and at the points of its equilibrium manifold (the marginal directions) inside the box; the
  response to the quantisation errors, ``0.5 |sum h_enc| + 0.5 sum |h_enc| + 0.5 sum |h_dac|``
  (the encoder's mean 1/2 and its +-1/2 variation, the DAC's +-1/2), the largest over the points.
* ``marginal``: eigenvalues of the full loop's one-period Jacobian whose decay rate
  ``-ln|lambda| / T`` is below :data:`MARGINAL_RATE`; their left eigenvectors ``w`` move, per
  sample, by at most ``|w^T B| q + 1/2 d^T |H_w| d`` (``H_w`` the Hessian of ``w^T`` map, ``d``
  the state and quantiser bounds): ``drift_per_hour`` of each estimate is that, times the
  samples of an hour, through the right eigenvectors, plus twice the estimate's own bound (the
  non-marginal part of its motion stays within it at any two instants).

The argument is local (a linearisation; the second-order drift term is the only nonlinear one),
stated as such in ``region``.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .. import plants
from ..codegen import Step, build_step, plant_function, plant_substeps
from ..core import DesignError, JSONObject, Result, SpecError, map_positions, plain
from ..design import Design
from ..pipeline import Derivation, as_spec, derive
from ..plants import get as plant_class
from ..sim import CertificateCheck, c_program, loop_trajectory, run_c, state_column
from ..sim import simulate as run_mode
from ..sim import twin as loop
from ..spec import Spec
from .certificate_parts import (
    CertificateProof,
    EstimateBox,
    LinearisedDetails,
    MarginalMode,
    ProofEstimate,
    ProofInputs,
    ProofRun,
    ProvenPeriod,
    ProvenSet,
    Region,
    RunCheck,
    RunFailure,
    TrackedDetails,
)
from .step_errors import StepErrors

if TYPE_CHECKING:
    from .certificate_proof import DesignProof

BOX_RUN_S = 3600.0  # seconds of the nominal C run whose estimates make the box (an hour of the C loop: ~1 s)
SETTLE_S = 360.0  # the estimates from then on make the box (sigma-modified ones settle in ~1/sigma = 333 s)
FALLBACK_RATE_HZ = 1000.0  # the box run's rate when the spec's loop does not settle
BOX_MARGIN = 0.10  # each side: 10 % of the estimate's magnitude plus its settled range
T_RATIO = 1.25  # geometric grid of periods before the bisection
T_MAX_FACTOR = 1.0e4  # periods are searched up to this many times the spec's (then "at least")
BISECTION_REL = 1.0e-4  # relative width the bisection stops at
MARGINAL_RATE = 1.0e-6  # 1/s: an estimate mode slower than this (time constant > 11 days) is marginal
IMPULSE_MAX = 2_000_000  # samples of impulse response at most
IMPULSE_TAIL = 1.0e-9  # the response is summed until its state has decayed by this factor
#: The run check: the quantised C loop from the spec's initial state, at the spec's period and at k/RUN_GRID of
#: the linearised max period for k/RUN_GRID from RUN_FROM to 1 (those above the spec's period), RUN_S seconds each:
#: the certified period is the largest up to which every one settles. Below RUN_FROM the linear margin is wide.
RUN_GRID = 20
RUN_FROM = 0.5
RUN_S = 200.0
RUN_POSITION_COUNTS = 10.0  # settled: over the last tenth, every position within this of the operating point
RUN_SPEED_FRACTION = 0.01  # (a velocity set-point: |x2 - r2| within this fraction of the reference speed)


@dataclass(frozen=True)
class Certificate(Result):
    """A design's sampled-data certificate; :meth:`as_dict` is ``certify --json``.

    Parameters
    ----------
    design : str
        The spec's name.
    period_s, max_period_s, margin : float
        The spec's period, the largest certified one, their ratio ``max_period_s / period_s``.
    bounds : dict of str to float
        ``position_counts``, ``velocity`` (position unit / s), ``command`` (the plant's u):
        the ultimate bounds on the deviations from the operating point that the quantisers
        leave (``inf`` when the linearised loop does not settle).
    region : Region
        Where the bounds hold (a local argument: the kind, the operating point, the box).
    estimate_box : EstimateBox
        Estimate name -> ``(lo, hi)`` of the controller state theta_hat_i, and how it was made.
    marginal : tuple of str
        The estimates with a component in an unexcited (eigenvalue 1) direction.
    drift_per_hour : dict
        Estimate name -> bound on how far the quantisation moves it in an hour: the drift of its marginal
        modes plus twice its bounded fluctuation about them (``details.state_bounds``).
    method : str
        One line.
    seconds : float
        Wall-clock time of the certificate.
    passed : bool
        The spec's period is within the certified one and every bound is finite.
    reason : str
        Why not (empty when passed).
    details : LinearisedDetails or TrackedDetails or None
        The operating point, spectral radii, marginal eigenvalues and directions (None: refused before any
        analysis).
    """

    design: str
    period_s: float
    max_period_s: float
    margin: float
    bounds: dict[str, float]
    region: Region
    estimate_box: EstimateBox
    marginal: tuple[str, ...]
    drift_per_hour: dict[str, float]
    method: str
    seconds: float
    passed: bool
    reason: str = ""
    details: LinearisedDetails | TrackedDetails | None = None
    notes: tuple[str, ...] = ()
    proof: CertificateProof | None = None  # the interval proof (None: not run)
    claims: dict[str, str] = field(default_factory=dict)  # key -> "proven" or "measured"
    #: the proof's objects (certificate_proof.DesignProof): its sets, for a check by runs; not part of the JSON
    proven_sets: DesignProof | None = field(default=None, repr=False, compare=False)

    def as_dict(self) -> JSONObject:
        """JSON-ready (infinite numbers as the string ``"inf"``)."""
        extra = {} if self.proof is None else {"proof": self.proof, "claims": self.claims}
        return _json_ready(plain({
            **extra,
            "design": self.design,
            "period_s": self.period_s,
            "max_period_s": self.max_period_s,
            "margin": self.margin,
            "bounds": self.bounds,
            "region": self.region,
            "estimate_box": self.estimate_box,
            "marginal": list(self.marginal),
            "drift_per_hour": self.drift_per_hour,
            "method": self.method,
            "seconds": self.seconds,
            "passed": self.passed,
            "reason": self.reason,
            "notes": list(self.notes),
            "details": {} if self.details is None else self.details,
        }))  # fmt: skip

    def _proof_lines(self) -> list[str]:
        p = self.proof
        if p is None:
            return []
        capped = [f"  {p.wall_clock_cap}: the work budget did not decide"] if p.wall_clock_cap else []
        if not p.proven or p.proven_set is None:
            return [*capped, f"  proof: NOT proven at the spec's period ({p.why})"]
        box = ", ".join(f"{k} [{v[0]:.4g}, {v[1]:.4g}]" for k, v in p.box.items())
        h = p.horizon_s
        horizon = ("indefinitely (" + ", ".join(sorted({e.kept_by for e in p.estimates.values()})) + ")"
                   if not math.isfinite(h) else f"{h:.4g} s")  # fmt: skip
        return [
            *capped,
            f"  proof (outward-rounded intervals, {p.proven_set.boxes} boxes, {p.seconds:.1f} s): the box {box} is "
            f"invariant at {p.period_s:.6g} s; proven up to {p.max_period_s:.6g} s (linearised limit "
            f"{p.linear_limit_s:.6g} s)",
            f"  estimates stay in their box for {horizon} (requested {p.horizon_requested_s:g} s: "
            f"{'proven' if p.horizon_met else 'the rest measured'})",
            *self._witness_lines(),
            "  claims: " + ", ".join(f"{k} {v}" for k, v in self.claims.items()),
        ]

    def _witness_lines(self) -> list[str]:
        w = None if self.proof is None else self.proof.horizon_witness
        if w is None:
            return []
        T = self.period_s
        rate = abs(w.drift_per_sample)
        need = rate * self.proof.horizon_requested_s / T  # the room the requested horizon needs at that rate
        if not w.estimate:
            return [f"  horizon witness (measured): no quantisation sequence of {w.runs} runs drove an estimate out of "
                    f"its box in {w.searched_samples * T:.4g} s: a better argument may prove more there"]  # fmt: skip
        if w.left_set:
            return [f"  horizon witness (measured): CONTRADICTS THE PROOF: the state left the proven set at "
                    f"{w.seconds:.6g} s with the estimates in their box"]  # fmt: skip
        return [f"  horizon witness (measured): estimates proven for {self.proof.horizon_s:.4g} s; a quantisation "
                f"sequence within range ({w.policy}, driving {w.driven}) drives {w.estimate} out of its box (its "
                f"{w.bound} bound) in {w.seconds:.6g} s, so no argument with free quantisation errors proves more "
                f"than {w.seconds:.6g} s; the remedy: projection or sigma (or, at its mean rate of "
                f"{rate:.3g} a sample, a box with room for {need:.3g} over "
                f"{self.proof.horizon_requested_s:g} s, where this one leaves {w.room:.3g})"]  # fmt: skip

    def check(self) -> CertificateCheck:
        """What a run is checked against (``Trajectory.certificate``): the bounds and the operating point."""
        op, details = self.region.operating_point, self.details  # details None: refused before any analysis
        u_op, x2_op = ((), ()) if details is None else (details.u_operating, details.x2_operating)
        return CertificateCheck(
            bounds=dict(self.bounds),
            pos_operating=tuple(float(op.get(f"pos_{i + 1}", 0.0)) for i in range(len(u_op))),
            x2_operating=tuple(map(float, x2_op)),
            u_operating=tuple(map(float, u_op)),
            pos_relative_to_r1=details is not None and details.pos_relative_to_r1,
            certified=bool(self.passed),  # a certificate that did not pass bounds nothing a run could break
            reason=self.reason,
        )

    def markdown(self) -> str:
        """The section of ``derivation.md`` on the sampled, quantised loop (``adaptive-of certify``)."""
        b, region = self.bounds, self.region
        unit = "unit/s" if region.velocity_unit is None else region.velocity_unit
        box = ", ".join(f"{k} [{v[0]:.6g}, {v[1]:.6g}]" for k, v in self.estimate_box.bounds.items())
        drifts = ", ".join(f"{m} (drift at most {self.drift_per_hour[m]:.3g} per hour)" for m in self.marginal)
        rows = [
            "",
            "## The sampled, quantised loop (certificate)",
            "",
            f"- period {self.period_s:.6g} s, certified up to **{self.max_period_s:.6g} s** (margin {self.margin:.3g})",
            f"- ultimate bounds the encoder and the DAC leave: position {b['position_counts']:.4g} counts, "
            f"velocity {b['velocity']:.4g} {unit}, command {b['command']:.4g} "
            f"{'(the unit of u)' if region.command_unit is None else region.command_unit}",
            f"- estimate box: {box}"
            + ("" if self.estimate_box.made_from is None else f" ({self.estimate_box.made_from})"),
            "- marginal estimate directions: " + (drifts or "none (every estimate direction decays)"),
            f"- region: {region.kind}",
            f"- method: {self.method}",
            f"- verdict: {'certified' if self.passed else 'NOT certified: ' + self.reason}",
            "",
        ]
        return "\n".join(rows)

    def _repr_markdown_(self) -> str:
        return self.markdown()

    def text(self) -> str:
        """A few lines for the terminal."""
        b = self.bounds
        lines = [
            f"{self.design}: period {self.period_s:.6g} s, certified up to {self.max_period_s:.6g} s "
            f"(margin {self.margin:.3g})",
            f"  quantisation bounds: position {b['position_counts']:.4g} counts, velocity {b['velocity']:.4g} "
            f"{'unit/s' if self.region.velocity_unit is None else self.region.velocity_unit}, command "
            f"{b['command']:.4g} {self.region.command_unit or ''}".rstrip(),
            "  estimate box (theta_hat): "
            + ", ".join(f"{k} [{v[0]:.6g}, {v[1]:.6g}]" for k, v in self.estimate_box.bounds.items()),
            "  marginal: "
            + (
                ", ".join(f"{m} (drift <= {self.drift_per_hour[m]:.3g} per hour)" for m in self.marginal)
                or "none (every estimate direction decays)"
            ),  # fmt: skip
            f"  region: {self.region.kind}",
            *self._proof_lines(),
            f"  method: {self.method}",
            *(f"  note: {n}" for n in self.notes),
            f"  {'certified' if self.passed else 'NOT certified: ' + self.reason} ({self.seconds:.1f} s)",
        ]
        return "\n".join(lines)


def _json_ready(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_ready(x) for x in v]
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else ("inf" if f > 0 else "-inf" if f < 0 else "nan")
    if isinstance(v, np.integer):
        return int(v)
    return v


@dataclass(frozen=True, eq=False)
class LoopMap:
    """The one-period map of the target loop, symbolic in the period and the quantisation errors.

    The state is ``X = (pos, x2, x_c)``: ``pos`` the position in counts (the position error
    ``x1 * cpu - r1`` when r1 is tracked), ``x2`` the plant's velocity, ``x_c`` the controller
    states of the step. ``phi(X, T, q)`` with ``q = (q_enc, q_dac)`` is the state a period
    later; ``u(X, q)`` the applied command in the plant's unit.
    """

    step: Step
    phi: ca.Function
    u: ca.Function
    increment: ca.Function  # the step's own dx_c at the spec's period (q_enc included)
    names: tuple[str, ...]
    ny: int
    est_index: tuple[int, ...]  # indices in X of the theta_hat states
    cpu: float


def loop_map(d: Derivation) -> LoopMap:
    """The symbolic one-period map of ``d``'s target loop (see :class:`LoopMap`).

    Raises
    ------
    SpecError
        If the spec has no [target].
    DesignError
        If the loop has no constant operating point (a clock state, a plant that depends on the
        position while r1 ramps).
    """
    spec = d.spec
    step = build_step(d.design)  # raises SpecError without [target]
    model = plant_class(spec.plant_class).model(spec)
    if "t" in step.state_names:
        raise DesignError("certify needs a constant operating point; this loop has a clock state t")
    n = step.ny
    nx = step.nx
    cpu = step.counts_per_unit
    pos = ca.SX.sym("pos", n)
    x2 = ca.SX.sym("x2", n)
    xc = ca.SX.sym("xc", nx)
    T = ca.SX.sym("T")
    qe = ca.SX.sym("q_enc", n)
    qd = ca.SX.sym("q_dac", n)
    out = step.function(pos - qe, xc)
    u_sat, dxc, dr1 = out[1], out[2], out[5]
    scale = T / step.dt
    u_plant = (u_sat + qd) * step.u_per_dac
    plant = plant_function(model, "plant", substeps=plant_substeps(model, spec).n)
    p = ca.DM(list(model.p_values)) if model.p_values else ca.DM.zeros(0, 1)
    x1_abs = pos / cpu
    if step.r1_tracked and ca.depends_on(model.accel, model.x1):
        raise DesignError("certify: the plant depends on the position while the reference ramps; no operating point")
    xn = plant(ca.vertcat(x1_abs, x2), u_plant, p, T)
    if step.r1_tracked:
        pos_next = pos + (xn[:n] - x1_abs) * cpu - dr1 * scale
    else:
        pos_next = xn[:n] * cpu
    X = ca.vertcat(pos, x2, xc)
    q = ca.vertcat(qe, qd)
    X_next = ca.vertcat(pos_next, xn[n:], xc + dxc * scale)
    phi = ca.Function("phi", [X, T, q], [X_next], ["X", "T", "q"], ["X_next"])
    ufun = ca.Function("u", [X, q], [u_plant], ["X", "q"], ["u"])
    inc = ca.Function("inc", [X, q], [dxc], ["X", "q"], ["dxc"])
    names = (*[f"pos_{i + 1}" for i in range(n)], *[f"x2_{i + 1}" for i in range(n)], *step.state_names)
    adapted = set(d.design.adapted_states)
    est_index = tuple(2 * n + i for i, s in enumerate(step.state_names) if s in adapted)
    return LoopMap(step, phi, ufun, inc, names, n, est_index, cpu)


def _axis(cols: dict[str, np.ndarray], name: str, i: int, n: int) -> np.ndarray:
    """Column ``name`` of axis ``i`` of a run with ``n`` axes (``x1`` for one axis, ``x1_2`` for the second)."""
    return cols[name if n == 1 else f"{name}_{i + 1}"]


def _positions(cols: dict[str, np.ndarray], lm: LoopMap) -> list[np.ndarray]:
    """Each axis's position as the map's state: counts, less the reference's counts when r1 is tracked (the one
    convention of the operating point, :func:`adaptive_of.core.signals.map_positions`)."""
    return map_positions(cols, lm.cpu, lm.step.r1_tracked)


def _settles(design: Design, lm: LoopMap, period_s: float, pos_op: np.ndarray,
             traj: Any = None) -> tuple[bool, str]:  # fmt: skip
    """Whether the quantised C loop at ``period_s`` from the spec's initial state settles (see :data:`RUN_S`);
    ``traj``: that run, when made already."""
    spec = design.spec
    if traj is None:
        traj = run_mode(replace(design, spec=replace(spec, target=replace(spec.target, rate_hz=1.0 / period_s))), "c",
                        RUN_S)  # fmt: skip
    cols = traj.columns
    n = lm.ny
    if traj.stats is not None and traj.stats.diverged:
        return False, f"diverges at {traj.stats.diverged_at:g} s"
    t = cols["t"]
    late = t >= 0.9 * t[-1]
    worst = 0.0
    for i, pos in enumerate(_positions(cols, lm)):
        if not np.all(np.isfinite(pos)):
            return False, "non-finite position"
        if spec.reference.velocity:
            speed = abs(spec.reference.setpoint or 0.0)
            e2 = float(np.max(np.abs(_axis(cols, "x2", i, n)[late] - cols["r2"][late])))
            if not e2 <= RUN_SPEED_FRACTION * speed:
                return False, f"|x2 - r2| {e2:.3g} over the last tenth (> {RUN_SPEED_FRACTION:.0%} of {speed:g})"
            continue
        worst = max(worst, float(np.max(np.abs(pos[late] - pos_op[i]))))
    if worst > RUN_POSITION_COUNTS:
        return False, f"position {worst:.3g} counts off over the last tenth (> {RUN_POSITION_COUNTS:g})"
    return True, ""


def _run_limit(design: Design, lm: LoopMap, T0: float, t_lin: float, pos_op: np.ndarray) -> tuple[float, RunCheck]:
    """The largest period of the run grid up to which every grid run settles (0 when the spec's own does not)."""
    first = math.ceil(RUN_FROM * RUN_GRID - 1e-9)
    # t_lin * (k / RUN_GRID): the last is t_lin itself, bit for bit
    grid = [T0] + [t_lin * (k / RUN_GRID) for k in range(first, RUN_GRID + 1) if t_lin * (k / RUN_GRID) > T0]
    # CasADi's symbolic work is not thread-safe (two threads building steps crashed the process): the loops are
    # built here, one after the other, and only their C processes run side by side
    spec = design.spec
    built = []
    for T in grid:
        dT = replace(design, spec=replace(spec, target=replace(spec.target, rate_hz=1.0 / T)))
        built.append((dT, build_step(dT), c_program(dT)))
    every = [loop.decimation(RUN_S, 1.0 / T) for T in grid]
    with ThreadPoolExecutor(max_workers=min(len(grid), os.cpu_count() or 1)) as pool:  # a C process each
        raws = list(pool.map(lambda k: run_c(built[k][2], RUN_S, every[k]), range(len(grid))))
    results = [_settles(design, lm, T, pos_op, loop_trajectory(b[0], b[1], "c", raw, stats))
               for T, b, (raw, stats) in zip(grid, built, raws, strict=True)]  # fmt: skip
    ok_to, failure = 0.0, None
    for T, (ok, why) in zip(grid, results, strict=True):
        if not ok:
            failure = RunFailure(T, why)
            break
        ok_to = T
    return ok_to, RunCheck(tuple(grid), failure, RUN_S)


def _settled(design: Design, lm: LoopMap, t_end: float,
             settle_s: float) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:  # fmt: skip
    """The last state of the nominal quantised C run, the settled part of its estimates and of all its columns."""
    traj = run_mode(design, "c", t_end)
    cols = traj.columns
    n = lm.ny
    if traj.stats is not None and traj.stats.diverged:
        raise DesignError(f"certify: the nominal C loop diverges within {t_end:g} s; nothing to certify")
    t = cols["t"]
    settled = t >= min(settle_s, 0.5 * t[-1])
    state = _positions(cols, lm)
    state += [_axis(cols, "x2", i, n) for i in range(n)]
    state += [cols[state_column(s)] for s in lm.step.state_names]
    last = np.array([float(s[-1]) for s in state])
    est = {lm.names[j]: np.asarray(state[j])[settled] for j in lm.est_index}
    return last, est, {k: np.asarray(v)[settled] for k, v in cols.items()}


class _Frozen:
    """The frozen-estimate error loop: the map of the other states with theta_hat held as a parameter."""

    def __init__(self, lm: LoopMap):
        self.lm = lm
        nX = len(lm.names)
        self.free = [j for j in range(nX) if j not in lm.est_index]
        w = ca.SX.sym("w", len(self.free))
        th = ca.SX.sym("th", len(lm.est_index))
        T = ca.SX.sym("T")
        X = [None] * nX
        for k, j in enumerate(self.free):
            X[j] = w[k]
        for k, j in enumerate(lm.est_index):
            X[j] = th[k]
        Xv = ca.vertcat(*X)
        q0 = ca.DM.zeros(2 * lm.ny)
        nxt = lm.phi(Xv, T, q0)
        w_next = ca.vertcat(*[nxt[j] for j in self.free])
        g = (w_next - w) / T
        self.g = ca.Function("g", [w, th, T], [g, ca.jacobian(g, w)])
        self.jac = ca.Function("J", [w, th, T], [ca.jacobian(w_next, w)])
        self._maps: dict[int, ca.Function] = {}

    def fixed_point(self, w0: np.ndarray, th: np.ndarray, T: float) -> np.ndarray | None:
        """Newton on (map - identity) / T; None when it does not converge."""
        w = np.array(w0, dtype=float)
        for _ in range(60):
            g, J = self.g(w, th, T)
            g = np.asarray(g).ravel()
            try:
                dw = np.linalg.solve(np.asarray(J), -g)
            except np.linalg.LinAlgError:
                return None
            w = w + dw
            if np.all(np.abs(dw) <= 1e-10 * (1.0 + np.abs(w))):
                return w
        return None

    def radius(self, w: np.ndarray, th: np.ndarray, T: float) -> float:
        """The spectral radius at one point, by the unmapped Jacobian (the tests' check of :meth:`radii`)."""
        return float(np.max(np.abs(np.linalg.eigvals(np.asarray(self.jac(w, th, T))))))

    def radii(self, W: np.ndarray, TH: np.ndarray, T: np.ndarray) -> np.ndarray:
        """:meth:`radius` of many points at once (rows of ``W``, ``TH``; ``T`` per row): one mapped call."""
        N = len(T)
        if N not in self._maps:  # threads: the Jacobians of a batch are independent
            self._maps[N] = self.jac.map(N, "thread", os.cpu_count() or 1)
        J = np.asarray(self._maps[N](W.T, TH.T, np.asarray(T, dtype=float).reshape(1, -1)))
        m = W.shape[1]
        J = J.reshape(m, N, m).transpose(1, 0, 2)  # columns of the N Jacobians side by side -> (N, m, m)
        return np.max(np.abs(np.linalg.eigvals(J)), axis=1)


def _max_periods(fr: _Frozen, W: np.ndarray, TH: np.ndarray, T0: float) -> np.ndarray:
    """Per box point (rows), the first period at which the spectral radius reaches 1: on the geometric grid of
    ratio :data:`T_RATIO` from T0/16, then bisection in the first bracket; 0 when already unstable at T0/16,
    the last grid period when still stable at ``T0 * T_MAX_FACTOR`` ("at least"). All points move together."""
    P = len(W)
    out = np.full(P, np.nan)
    T = T0 / 16.0
    r = fr.radii(W, TH, np.full(P, T))
    out[r >= 1.0] = 0.0
    active = np.flatnonzero(r < 1.0)
    lo, hi = np.full(P, np.nan), np.full(P, np.nan)
    while active.size:
        nxt = T * T_RATIO
        if nxt > T0 * T_MAX_FACTOR:
            out[active] = T
            break
        r = fr.radii(W[active], TH[active], np.full(active.size, nxt))
        crossed = active[r >= 1.0]
        lo[crossed], hi[crossed] = T, nxt
        active = active[r < 1.0]
        T = nxt
    bracket = np.flatnonzero(np.isfinite(lo))
    while True:
        sel = bracket[hi[bracket] - lo[bracket] > BISECTION_REL * lo[bracket]]
        if not sel.size:
            break
        mid = 0.5 * (lo[sel] + hi[sel])
        up = fr.radii(W[sel], TH[sel], mid) >= 1.0
        hi[sel[up]] = mid[up]
        lo[sel[~up]] = mid[~up]
    out[bracket] = lo[bracket]
    return out


def _grid(box: list[tuple[float, float]]) -> list[np.ndarray]:
    axes = [(a, 0.5 * (a + b), b) for a, b in box]
    return [np.array(p) for p in itertools.product(*axes)]


def _impulse_bounds(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, q_half: np.ndarray,
                    enc: np.ndarray) -> np.ndarray:  # fmt: skip
    """Per output: 0.5|sum h| (encoder mean) + sum |h| q_half, h the impulse response of (A, B, C, D); inf if no decay.

    ``q_half`` is the half-width of each quantiser input, ``enc`` marks the encoder inputs (mean 1/2). The response
    is summed in the modal form ``h_k = C V diag(lambda^k) V^-1 B``, thousands of samples at a time (a loop at
    40 kHz decays over a million of them); the DC part is ``C (I - A)^-1 B`` and D's share. Inputs of zero
    half-width (a step error not given) are dropped: they add nothing and must not make a mode count that only
    they reach (since StepErrors every controller state is such an input; a sigma design's slow modes).
    """
    live = (q_half > 0) | (enc != 0)
    B, D, q_half, enc = B[:, live], D[:, live], q_half[live], enc[live]
    total = np.abs(D) @ q_half
    lam, V = np.linalg.eig(A)
    try:
        W = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return np.full(C.shape[0], math.inf)
    CV, WB = C @ V, W @ B
    # a mode that does not decay counts only if the inputs reach the outputs through it (the old time-domain sum
    # ignored an uncoupled one too)
    weight = np.max(np.abs(CV), axis=0) * np.max(np.abs(WB), axis=1)
    stuck = np.abs(lam) >= 1.0
    if np.any(stuck & (weight > 1e-12 * max(float(np.max(weight)), 1e-300))):
        return np.full(C.shape[0], math.inf)
    keep = ~stuck
    lam, CV, WB = lam[keep], CV[:, keep], WB[keep]
    dc = D @ (0.5 * enc) + np.real(CV @ np.diag(1.0 / (1.0 - lam)) @ WB) @ (0.5 * enc)
    mods = np.abs(lam)
    # the rest of the sum from sample k on, per output, is at most sum_i |CV_oi| |lambda_i|^k / (1 - |lambda_i|)
    # sum_j |WB_ij| q_j: summed until that is a 1e-9 share, then added (a slow mode's tail counted, not cut)
    tail_w = np.abs(CV) * ((np.abs(WB) @ q_half) / np.maximum(1.0 - mods, 1e-300))[None, :]
    k0, chunk = 0, 4096
    while True:
        ks = np.arange(k0, k0 + chunk)
        Lk = lam[:, None] ** ks[None, :]  # (modes, samples)
        H = np.real(np.einsum("on,nk,ni->kio", CV, Lk, WB))  # (samples, inputs, outputs)
        total = total + np.einsum("kio,i->o", np.abs(H), q_half)
        k0 += chunk
        rest = tail_w @ (mods**k0)
        if np.all(rest <= IMPULSE_TAIL * np.maximum(total, 1e-300)) or k0 >= IMPULSE_MAX:
            return np.abs(dc) + total + rest
        chunk = min(chunk * 2, 65536)


@dataclass(frozen=True)
class _Analysis:
    state_bound: np.ndarray
    command: float
    marginal: list[str]
    drift: dict[str, float]
    unstable: list[complex]
    modes: list[MarginalMode]
    directions: list[np.ndarray]  # theta_hat parts of the marginal right eigenvectors (real, unit)


class _Full:
    """The full adaptive loop's one-period map at the spec's period: Jacobians, Hessians of its modes."""

    def __init__(self, lm: LoopMap, T0: float, errors: StepErrors | None = None):
        self.lm, self.T0 = lm, T0
        n = lm.ny
        errors = errors or StepErrors()
        self.e_cmd = errors.command_bounds(lm.step.nu)
        self.e_states = errors.state_bounds(lm.step.state_names)
        self.X = ca.SX.sym("X", len(lm.names))
        self.q = ca.SX.sym("q", 2 * n)
        self.nxt = lm.phi(self.X, T0, self.q)
        u = lm.u(self.X, self.q)
        jac = [
            ca.jacobian(self.nxt, self.X),
            ca.jacobian(self.nxt, self.q),
            ca.jacobian(u, self.X),
            ca.jacobian(u, self.q),
        ]
        self.jacs = ca.Function("jacs", [self.X, self.q], jac)
        self.wv = ca.SX.sym("wv", len(lm.names))
        Z = ca.vertcat(self.X, self.q)
        self.hess = ca.Function("H", [self.X, self.q, self.wv], [ca.hessian(ca.dot(self.wv, self.nxt), Z)[0]])

    def analyse(self, X0: np.ndarray, est_names: list[str], box: list[tuple[float, float]]) -> _Analysis:
        lm, T0, n = self.lm, self.T0, self.lm.ny
        q0 = np.zeros(2 * n)
        A, B, Cu, Du = (np.asarray(m) for m in self.jacs(X0, q0))
        lam, V = np.linalg.eig(A)
        rate = -np.log(np.maximum(np.abs(lam), 1e-300)) / T0
        marg = [int(i) for i in np.where(np.abs(rate) < MARGINAL_RATE)[0]]
        unstable = [complex(lam[i]) for i in np.where(rate <= -MARGINAL_RATE)[0]]
        W = np.linalg.inv(V)  # rows: left eigenvectors, W V = I
        widths = np.array([b - a for a, b in box])
        est = list(lm.est_index)
        names, modes, directions = set(), [], []
        for i in marg:
            v = np.real(V[:, i])
            scaled = np.abs(v[est]) / widths  # the share of each estimate, in box widths
            names |= {est_names[k] for k in range(len(est)) if scaled[k] > 1e-6 * np.max(scaled)}
            d = v[est] / (np.linalg.norm(v[est]) or 1.0)
            directions.append(d)
            modes.append(MarginalMode((float(lam[i].real), float(lam[i].imag)), float(rate[i]),
                                      {k: float(x) for k, x in zip(est_names, d, strict=True)}))  # fmt: skip
        keep = [i for i in range(len(lam)) if i not in set(marg)]
        P = np.real(V[:, keep] @ W[keep, :])  # projector onto the decaying modes (commutes with A)
        # the quantisers, the command's error (StepErrors) on the DAC's input, the states' errors on the next
        # controller states: inputs of the impulse responses, each with its half-width
        nX, nx = len(lm.names), lm.step.nx
        B = np.hstack([B, np.vstack([np.zeros((nX - nx, nx)), np.eye(nx)])])
        Du = np.hstack([Du, np.zeros((Du.shape[0], nx))])
        q_half = np.concatenate([np.full(n, 0.5), 0.5 + self.e_cmd, self.e_states])
        enc = np.concatenate([np.ones(n), np.zeros(n + nx)])
        C = np.vstack([np.eye(nX), Cu])
        D = np.vstack([np.zeros((nX, B.shape[1])), Du])
        r = _impulse_bounds(A @ P, P @ B, C, D, q_half, enc) if not unstable else np.full(C.shape[0], math.inf)
        state_bound = r[:nX]
        # drift of each marginal mode per sample: its linear drive |w^T B| q plus 1/2 d^T |H_w| d (the Hessian
        # is over the state and the quantisers; the states' errors enter linearly)
        delta = np.concatenate([state_bound, 2.0 * q_half[: 2 * n]])
        per_mode = []
        for i in marg:
            wv = np.real(W[i, :])
            lin = float(np.abs(wv @ B) @ (2.0 * q_half))
            H = np.abs(np.asarray(self.hess(X0, q0, wv)))
            quad = 0.5 * float(delta @ H @ delta) if np.all(np.isfinite(delta)) else math.inf
            per_mode.append((lin + quad) * 3600.0 / T0)
        drift = {}
        for k, j in enumerate(est):
            if est_names[k] in names:
                drift[est_names[k]] = float(sum(abs(np.real(V[j, i])) * m for i, m in zip(marg, per_mode, strict=True)))
        return _Analysis(state_bound, float(np.max(r[len(lm.names) :])), [m for m in est_names if m in names], drift,
                         unstable, modes, directions)  # fmt: skip


def _to_faces(th0: np.ndarray, v: np.ndarray, box: list[tuple[float, float]]) -> list[float]:
    """The two steps c (one negative, one positive) that take th0 + c v to the box's faces."""
    lo = [(a - t) / x if x > 0 else (b - t) / x for t, x, (a, b) in zip(th0, v, box, strict=True) if abs(x) > 1e-12]
    hi = [(b - t) / x if x > 0 else (a - t) / x for t, x, (a, b) in zip(th0, v, box, strict=True) if abs(x) > 1e-12]
    return [max(lo), min(hi)] if lo else []


@dataclass(frozen=True, eq=False)
class _NominalRun:
    """The settled nominal C run the linearised certificate starts from, and the frozen loop's fixed point there."""

    rate_hz: float  # the spec's rate, or FALLBACK_RATE_HZ when the spec's loop does not settle
    last: np.ndarray  # the run's last state (the map's order: positions, velocities, the step's states)
    estimates: dict[str, np.ndarray]  # each estimate over the settled part of the run
    columns: dict[str, np.ndarray]  # every column over the settled part of the run
    w: np.ndarray  # the frozen loop's free states at the fixed point of the run's last estimates


def _nominal_run(d: Derivation, lm: LoopMap, fr: _Frozen, box_run_s: float, settle_s: float) -> _NominalRun:
    """The nominal C run at the spec's rate, or at FALLBACK_RATE_HZ when that loop does not settle (a period beyond
    the certified one): the box and the operating point come from it."""
    spec = d.spec
    rates = [spec.target.rate_hz] + ([FALLBACK_RATE_HZ] if spec.target.rate_hz < FALLBACK_RATE_HZ else [])
    for box_rate in rates:
        design = d.design
        if box_rate != spec.target.rate_hz:
            design = replace(d.design, spec=replace(spec, target=replace(spec.target, rate_hz=box_rate)))
        try:
            last, est_settled, run_cols = _settled(design, lm, box_run_s, settle_s)
        except DesignError:
            continue
        T_fp = 1.0 / box_rate  # the fixed point does not depend on the period; Newton at one that settles
        w_settled = fr.fixed_point(np.array([last[j] for j in fr.free]), last[list(lm.est_index)], T_fp)
        if w_settled is not None:
            return _NominalRun(box_rate, last, est_settled, run_cols, w_settled)
    raise DesignError(f"certify: the nominal C loop does not settle at {' or '.join(f'{r:g}' for r in rates)} Hz")


def _estimate_box(est_names: list[str], settled: dict[str, np.ndarray]) -> list[tuple[float, float]]:
    """Each estimate's settled range, widened on each side by BOX_MARGIN of its magnitude plus the range."""
    box = []
    for name in est_names:
        v = settled[name]
        lo_, hi_ = float(np.min(v)), float(np.max(v))
        pad = BOX_MARGIN * max(abs(lo_), abs(hi_)) + (hi_ - lo_)
        box.append((lo_ - pad, hi_ + pad))
    return box


def _frozen_periods(fr: _Frozen, w_settled: np.ndarray, box: list[tuple[float, float]], T_fp: float,
                    T0: float) -> tuple[list[list[float]], list[float], list[float]]:  # fmt: skip
    """The largest period of the frozen-estimate loop at each point of the box's grid: (the points without a fixed
    point, each point's largest period (0 where none), the spectral radii at the spec's period)."""
    failed_points, Ws, THs = [], [], []
    for th in _grid(box):
        w = fr.fixed_point(w_settled, th, T_fp)
        if w is None:
            failed_points.append(th.tolist())
        else:
            Ws.append(w)
            THs.append(th)
    periods, radii = [0.0] * len(failed_points), []
    if Ws:
        W, TH = np.array(Ws), np.array(THs)
        radii = fr.radii(W, TH, np.full(len(W), T0)).tolist()
        periods += _max_periods(fr, W, TH, T0).tolist()
    return failed_points, periods, radii


def _full_analyses(full: _Full, fr: _Frozen, X0: np.ndarray, w_settled: np.ndarray, T_fp: float, est_names: list[str],
                   box: list[tuple[float, float]]) -> tuple[list[_Analysis], list[list[float]]]:  # fmt: skip
    """The full adaptive loop (estimates free) analysed at the operating point, then along its marginal directions
    to the box's faces (the bounds and drifts are the largest over these points); and the face points at which the
    frozen loop has no fixed point."""
    first = full.analyse(X0, est_names, box)
    points, failed = [X0], []
    for v in first.directions:
        th0 = X0[list(full.lm.est_index)]
        for c in _to_faces(th0, v, box):
            th = th0 + c * v
            w = fr.fixed_point(w_settled, th, T_fp)
            if w is None:
                failed.append(th.tolist())
                continue
            X = X0.copy()
            X[list(full.lm.est_index)] = th
            X[fr.free] = w
            points.append(X)
    return [first] + [full.analyse(X, est_names, box) for X in points[1:]], failed


def _refusals(lm: LoopMap, X0: np.ndarray, target: Any, failed_points: list, runs: RunCheck | None,
              max_period: float, bounds: dict[str, float], unstable: list) -> list[str]:  # fmt: skip
    """Why the linearised certificate does not hold (empty: it holds)."""
    T0, n = lm.step.dt, lm.ny
    reasons = []
    if failed_points:
        reasons.append(f"no fixed point of the frozen loop at {len(failed_points)} box points")
    if runs and runs.first_failure and runs.first_failure.period_s == T0:
        reasons.append(f"the loop from the spec's initial state does not settle at its own period "
                       f"({runs.first_failure.why})")  # fmt: skip
    elif T0 > max_period:
        reasons.append(f"the period {T0:.6g} s exceeds the certified {max_period:.6g} s")
    if not all(math.isfinite(v) for v in bounds.values()):
        reasons.append("a quantisation bound is infinite (the linearised loop does not settle)")
    if unstable:
        reasons.append(f"the adaptive loop has {len(unstable)} growing modes")
    # the map saturates the command as the step does, to [u_min, u_max]; linearised at a saturated command the
    # loop would be certified without the authority that the proof and the bounds assume
    u_lo, u_hi = target.u_low, target.u_max
    u_op = [float(v) for v in np.asarray(lm.u(X0, ca.DM.zeros(2 * n, 1))).ravel()]
    if any(not u_lo < v < u_hi for v in u_op):
        reasons.append(f"the operating command {', '.join(f'{v:.6g}' for v in u_op)} is not inside the actuator's "
                       f"range [{u_lo:g}, {u_hi:g}]")  # fmt: skip
    return reasons


def _dac_notes(lm: LoopMap, X0: np.ndarray) -> list[str]:
    """The DAC's resolution against the command change one count of position asks for, per axis too coarse."""
    n, code = lm.ny, lm.step.u_per_dac
    notes = []
    Xs = ca.SX.sym("X", len(X0))
    gain = np.abs(np.array(ca.evalf(ca.substitute(ca.jacobian(lm.u(Xs, ca.DM.zeros(2 * n, 1)), Xs[:n]), Xs,
                                                  ca.DM(X0)))))  # fmt: skip
    for i in range(n):
        per_count = float(gain[i, i])  # d u / d pos, pos in counts: the command one count of position asks for
        if per_count < code:
            notes.append(
                f"the DAC is too coarse for the task: one code is {code:.4g} (u's unit) but one count of position "
                f"asks for a command change of {per_count:.4g}: the command moves in steps of more than a count's "
                "worth, and the bounds above carry it"
            )
    return notes


def _method(box_dims: int, run_check: bool) -> str:
    """The linearised certificate's method, in one sentence."""
    return ("CasADi one-period map of the generated step + RK4 ZOH plant, quantisers as additive errors; "
            f"max period: frozen-estimate Jacobian spectral radius on the box's 3^{box_dims} grid, geometric grid "
            + (f"+ bisection, then the largest of its 1/{RUN_GRID} steps up to which the C loop settles from the "
               f"spec's initial state ({RUN_S:g} s runs)" if run_check else "+ bisection (no run check)")
            + "; bounds: l1 norm of the full loop's linearised impulse response "
            "(marginal modes removed); "
            "drift: second-order update of the marginal modes on those bounds")  # fmt: skip


def _checked_by_runs(d: Derivation, lm: LoopMap, linear_max_period: float,
                     X0: np.ndarray) -> tuple[float, RunCheck]:  # fmt: skip
    """The largest period up to which the loop's own runs settle, on a grid of the linear limit, and those runs.

    The linearisation is local and the estimates are not frozen; from the spec's own initial state the loop can
    leave the box near the linear limit (saturation, estimates swept away), so the certified period is also one
    up to which the loop's own runs settle."""
    T0 = lm.step.dt
    runs = RunCheck((), None, RUN_S)
    if linear_max_period < T0:
        return linear_max_period, runs
    run_limit, runs = _run_limit(d.design, lm, T0, linear_max_period, X0[: lm.ny])
    return min(linear_max_period, run_limit), runs


def _linearised(d: Derivation, box_run_s: float, settle_s: float, run_check: bool,
                step_errors: StepErrors | None) -> tuple[Certificate, dict[str, Any]]:  # fmt: skip
    """The certificate of the loop linearised about its operating point (the measured part), and the nominal run's
    settled estimates, last state and columns (what the proof starts from).

    Parameters
    ----------
    d : Derivation
        The design; its spec has a [target] (:func:`certify` checks).
    box_run_s : float
        Seconds of the nominal C run whose estimates make ``estimate_box``.
    settle_s : float
        The estimates held from this time of that run on make the box (before: the error transient).
    run_check : bool
        Run the C loop on the grid of periods below the linearised limit (see the module's method; about
        10 to 25 s on 2 cores). Without it ``max_period_s`` is the linearised limit alone, which is what the
        bounds' claim of a run and prove-c's envelope need (they use the bounds and the box, not the period).
    step_errors : StepErrors, optional
        Bounds of the step's own errors (round-off, a fixed-point format) on its command and next states, beyond
        the quantisers: every bound and the proof hold for every such error (see :class:`StepErrors`).

    Returns
    -------
    Certificate
        ``max_period_s``, ``margin``, ``bounds``, ``marginal``, ``drift_per_hour`` and the rest.

    Raises
    ------
    DesignError
        If the loop has no constant operating point or its nominal run diverges.
    """
    t_start = time.perf_counter()
    spec = d.spec  # a derivation whose spec has a [target]: certify's
    model = plants.get(spec.plant_class).model(spec)
    if model.rate is not None or model.nu != model.n or model.n2 != model.n:
        raise DesignError("certify: the loop map needs x1' = x2 and one command per position (this plant has "
                          f"{model.n} positions, {model.n2} velocities, {model.nu} commands)")  # fmt: skip
    lm = loop_map(d)
    step = lm.step
    errors = step_errors or StepErrors()
    errors.command_bounds(step.nu), errors.state_bounds(step.state_names)  # a bad bound: refused before any run
    T0 = step.dt
    n = lm.ny
    fr = _Frozen(lm)
    op = _nominal_run(d, lm, fr, box_run_s, settle_s)
    last, est_settled, run_cols, w_settled, box_rate = op.last, op.estimates, op.columns, op.w, op.rate_hz
    T_fp = 1.0 / box_rate  # the fixed point does not depend on the period; Newton at one that settles
    est_names = [lm.names[j] for j in lm.est_index]
    box = _estimate_box(est_names, est_settled)
    failed_points, periods, radii = _frozen_periods(fr, w_settled, box, T_fp, T0)
    linear_max_period = float(min(periods))
    X0 = last.copy()  # the operating point
    X0[fr.free] = w_settled
    max_period, runs = linear_max_period, None
    if run_check:
        max_period, runs = _checked_by_runs(d, lm, linear_max_period, X0)
    # --- the full adaptive loop (estimates free) at the settled operating point, then along its
    # marginal directions to the box's faces: the bounds and drifts are the largest over these points
    results, unreached = _full_analyses(_Full(lm, T0, errors), fr, X0, w_settled, T_fp, est_names, box)
    failed_points += unreached
    first = results[0]
    state_bound = np.max([r.state_bound for r in results], axis=0)
    bounds = {
        "position_counts": float(np.max(state_bound[:n])),
        "velocity": float(np.max(state_bound[n : 2 * n])),
        "command": float(max(r.command for r in results)),
    }
    marginal_names = first.marginal
    # an hour's change of an estimate: its marginal modes' drift plus twice the bounded part about the manifold
    # (the non-marginal modes' response to the quantisers, within +-state_bound at any two instants): maglev's
    # theta_hat_1 has a marginal share of 3e-5 (drift 9e-9 an hour) but wanders by 5e-6 within its 4.8e-5 bound
    drift_marginal = {nm: float(max(r.drift.get(nm, 0.0) for r in results)) for nm in marginal_names}
    drift = {nm: drift_marginal[nm] + 2.0 * float(state_bound[lm.names.index(nm)]) for nm in marginal_names}
    unstable = [u for r in results for u in r.unstable]
    modes = first.modes
    x2_op = X0[n : 2 * n]
    q0 = np.zeros(2 * n)
    reasons = _refusals(lm, X0, spec.target, failed_points, runs, max_period, bounds, unstable)
    notes = _dac_notes(lm, X0)
    region = Region(
        "local: the loop linearised about its operating point (initial errors small enough for the "
        "linearisation), estimates in estimate_box; bounds are ultimate (after the transients decay), at the samples",
        {nm: float(v) for nm, v in zip(lm.names, X0, strict=True)},
        f"{spec.target.position_unit}/s",
        spec.target.u_unit,
        (spec.target.u_low, spec.target.u_max),  # the saturation of the map and of the step
    )
    details = LinearisedDetails(
        spectral_radius_frozen_at_period=(float(min(radii)) if radii else math.nan,
                                          float(max(radii)) if radii else math.nan),
        max_period_per_box_point_s=(float(min(periods)), float(max(periods))),
        linear_max_period_s=linear_max_period,
        drift_marginal_per_hour=drift_marginal,
        run_check=runs,  # None: not run (run_check=False)
        box_points=len(periods),
        marginal_modes=tuple(modes),
        state_bounds={nm: float(v) for nm, v in zip(lm.names, state_bound, strict=True)},
        x2_operating=tuple(float(v) for v in x2_op),
        u_operating=tuple(float(v) for v in np.asarray(lm.u(X0, q0)).ravel()),
        step_errors=errors,
        pos_relative_to_r1=bool(step.r1_tracked),
    )  # fmt: skip
    method = _method(len(box), run_check)
    cert = Certificate(
        spec.name, T0, max_period, max_period / T0, bounds, region,
        EstimateBox({nm: (a, b) for nm, (a, b) in zip(est_names, box, strict=True)}, box_rate,
                    f"theta_hat held by the nominal quantised C loop at {box_rate:g} Hz from {settle_s:g} s to "
                    f"{box_run_s:g} s, widened on each side by {BOX_MARGIN:.0%} of its magnitude plus its range"),
        tuple(marginal_names), drift, method, time.perf_counter() - t_start, not reasons, "; ".join(reasons), details,
        tuple(notes),
    )  # fmt: skip
    extras = {"settled": est_settled, "last": X0, "names": lm.names, "run": run_cols,
              "box_rate": box_rate}  # fmt: skip
    return cert, extras


HORIZON_S = 3600.0  # the estimates' statement: at least an hour (the issue's; --horizon)
BOX_RUN_SAMPLES = 4_000_000  # the nominal run is at most this many samples (about a second of the C loop)


def certify(d: Derivation | Spec | str | Path, box_run_s: float | None = None, settle_s: float = SETTLE_S,
            run_check: bool = True, step_errors: StepErrors | None = None, prove: bool = True,
            horizon_s: float = HORIZON_S, parameters: str = "true", search: bool = True,
            work: int | None = None, budget_s: float | None = None, witness: bool = False) -> Certificate:  # fmt: skip
    """The sampled-data certificate of a design's quantised target loop.

    Parameters
    ----------
    d : Derivation, Spec, str or Path
        A derivation, or what :func:`adaptive_of.derive` accepts; the spec needs a [target].
    box_run_s : float, optional
        Seconds of the nominal C run whose settled estimates make the estimate boxes; default: the horizon, at
        most :data:`BOX_RUN_SAMPLES` samples (an hour at 1 kHz, 100 s at 40 kHz).
    settle_s : float
        The estimates held from this time of that run on make the boxes (before: the error transient).
    run_check : bool
        Check the proof by runs: the C loop from the spec's initial state at the largest proven period (without
        ``prove``: the linearised analysis' run grid, which then sets ``max_period_s``).
    step_errors : StepErrors, optional
        Bounds of the step's own errors (round-off, a fixed-point format) on its command and next states, beyond
        the quantisers: every bound and the proof hold for every such error (see :class:`StepErrors`).
    prove : bool
        The interval proof (``proof``, :mod:`adaptive_of.verify.certificate_proof`); False: the linearised
        analysis alone (seconds; what ``simulate``'s claim and ``prove-c``'s envelope use).
    horizon_s : float
        The horizon of the estimates' statement (and, through ``box_run_s``, a bound on the work).
    parameters : str
        ``true``: the proof at the spec's true plant parameters; ``declared``: over their declared bounds.
    search : bool
        Search the largest proven period (bisection on proofs); False: the spec's period alone (``max_period_s``
        is then the spec's, when proven).
    work : int, optional
        The proof's work budget, in boxes enclosed (default :data:`~adaptive_of.verify.certificate_proof.WORK`):
        each proof stops after enclosing this many, and the period search starts no proof once the design's have
        enclosed this many together. A count, so the certificate is the same on a loaded machine as on a quiet one.
    budget_s : float, optional
        The outer wall-clock cap of the proof, seconds (default
        :data:`~adaptive_of.verify.certificate_proof.CAP_S`): only a safety net; when it stops a proof,
        ``proof.wall_clock_cap`` says so (the result then depends on the machine's load).
    witness : bool
        Also seek ``proof.horizon_witness`` (measured, :mod:`~adaptive_of.verify.horizon_witness`; seconds more).

    Returns
    -------
    Certificate
        ``max_period_s``, ``margin``, ``bounds``, ``marginal``, ``drift_per_hour``, ``proof``, ``claims``.

    Raises
    ------
    SpecError
        If the spec has no [target].
    DesignError
        If the loop cannot be certified (no operating point for the linearised analysis, a nominal run that
        diverges, an unbounded reference).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> cert = aof.certify("pendulum", prove=False, run_check=False)  # the linearised analysis alone: seconds
    >>> print(cert.text().splitlines()[0])
    pendulum: period 0.001 s, certified up to 0.0... s (margin ...)
    """
    t_start = time.perf_counter()
    _check_budgets(work, budget_s)
    if not isinstance(d, Derivation):
        spec = as_spec(d)
        if spec.target is None:
            raise SpecError("certify needs a [target] table (rate_hz, u_max, ...)", spec.source, "target")
        d = derive(spec)
    spec = d.spec
    if spec.target is None:
        raise SpecError("certify needs a [target] table (rate_hz, u_max, ...)", spec.source, "target")
    if not (isinstance(horizon_s, (int, float)) and math.isfinite(horizon_s) and horizon_s > 0):
        raise ValueError(f"horizon_s must be a positive number of seconds, got {horizon_s!r}")
    if parameters not in ("true", "declared"):
        raise ValueError(f"parameters must be 'true' or 'declared', got {parameters!r}")
    model = plants.get(spec.plant_class).model(spec)
    if model.rate is not None or model.nu != model.n or model.n2 != model.n:
        raise DesignError("certify: the loop map needs x1' = x2 and one command per position (this plant has "
                          f"{model.n} positions, {model.n2} velocities, {model.nu} commands)")  # fmt: skip
    errors = step_errors or StepErrors()
    step = build_step(d.design)
    errors.command_bounds(step.nu), errors.state_bounds(step.state_names)  # a bad bound: refused before any run
    rate = float(spec.target.rate_hz)
    run_s = box_run_s if box_run_s is not None else min(float(horizon_s), BOX_RUN_SAMPLES / rate)
    settle = min(settle_s, 0.5 * run_s)
    tracking = spec.reference.kind == "expression"
    if tracking:
        if not prove:
            raise DesignError("certify needs a constant operating point; this loop has a clock state t (its "
                              "reference is an input of the proof only: certify with the proof)")  # fmt: skip
        base, extras = None, _expression_run(d, step, run_s, settle)
    else:
        base, extras = _linearised(d, run_s, settle, run_check and not prove, errors)
    if not prove:
        return base
    from .certificate_proof import CAP_S, WORK, WallClockCap, crossings, prove_design  # noqa: PLC0415 - needs our types

    start, settled, cols = _proof_start(extras, step, tracking, frozenset(d.design.adapted_states))
    beta = {f"theta_{k + 1}": cols[f"beta_{k + 1}"] for k in range(len(step.est_names)) if f"beta_{k + 1}" in cols}
    # the estimates the loop takes (the C's own theta_hat + beta, clipped), against their declared bounds: a loop
    # whose estimates cross them is refused before any proof
    est_ranges = {}
    for k, label in enumerate(step.est_names):
        col = cols.get(f"est_{k + 1}")
        if col is not None and len(col):
            est_ranges[label.split("[")[0]] = (float(np.min(col)), float(np.max(col)))
    refusals = crossings(d, est_ranges, f"in the nominal C loop's run from {settle:g} s to {run_s:g} s")
    if refusals:
        return _refused(d, step, base, refusals, time.perf_counter() - t_start, horizon_s)
    cap = WallClockCap(CAP_S if budget_s is None else budget_s)  # one cap over all the proofs of this certificate
    work = WORK if work is None else work
    dp = prove_design(d, settled, start, beta, errors, horizon_s, parameters, cols=cols, search=search, work=work,
                      cap=cap)  # fmt: skip
    dp = _size_estimates(d, dp, settled, start, beta, errors, horizon_s, parameters, cols, search, work, cap)
    if cap.tripped:  # a proof it stopped (a sizing round's too) makes the certificate load-dependent: said
        dp = replace(dp, capped=cap.why)
    return _assemble(d, step, base, extras, dp, refusals, run_check, horizon_s, time.perf_counter() - t_start,
                     run_s, settle, witness)  # fmt: skip


SIZING_RUNS = 16  # the C loop from this many states of the proven set sizes the estimates' box ...
SIZING_S = 600.0  # ... over this long (at most SIZING_SAMPLES samples in all)
SIZING_SAMPLES = 10_000_000
SIZING_ROUNDS = 2
_SIZING_DEBUG = bool(os.environ.get("AOF_PROOF_DEBUG"))


def _check_budgets(work: int | None, budget_s: float | None) -> None:
    """certify's work budget and wall-clock cap, each None or positive (a ValueError naming it)."""
    if work is not None and not (isinstance(work, int) and not isinstance(work, bool) and work > 0):
        raise ValueError(f"work must be a positive whole number of boxes, got {work!r}")
    if budget_s is not None and not (isinstance(budget_s, (int, float)) and not isinstance(budget_s, bool)
                                     and budget_s > 0 and not math.isnan(budget_s)):  # fmt: skip
        raise ValueError(f"budget_s must be a positive number of seconds, got {budget_s!r}")


def _size_estimates(d: Derivation, dp: Any, settled: dict, start: np.ndarray, beta: dict, errors: StepErrors,
                    horizon_s: float, parameters: str, cols: dict, search: bool = True, work: int | None = None,
                    cap: Any = None) -> Any:  # fmt: skip
    """The estimates' box, measured: the C loop run from states of the proven set (SIZING_RUNS for SIZING_S); an
    estimate that leaves its box widens it by one and a half times its excursion, and the set is proven again (at
    most SIZING_ROUNDS times). A marginal estimate's box is not proven to hold beyond the horizon; this makes the
    box hold what the loop's own estimates do over the check's time."""
    from .certificate_check import run_from_box  # noqa: PLC0415
    from .certificate_proof import prove_design  # noqa: PLC0415

    free = dp.held == ""
    if not dp.at_spec.proven or not np.any(free):
        return dp
    rate = float(d.spec.target.rate_hz)
    t_check = min(SIZING_S, float(horizon_s), SIZING_SAMPLES / (SIZING_RUNS * rate))
    for k in range(SIZING_ROUNDS):
        runs = run_from_box(dp, count=SIZING_RUNS, t_end=t_check, tail=0.0, seed=100 + k)
        worst = np.max(runs.worst, axis=0)
        over = np.array([worst[runs.names.index(e)] if e in runs.names else 0.0 for e in dp.lm.est_names])
        grow = free & (over >= 1.0)
        if not np.any(grow):
            break
        lo, hi = (np.array(v, float) for v in dp.at_spec.theta_box)
        half = 0.5 * (hi - lo)
        add = np.where(grow, 1.5 * (over - 1.0) * half + 0.05 * half, 0.0)
        dp2 = prove_design(
            d,
            settled,
            start,
            beta,
            errors,
            horizon_s,
            parameters,
            theta_box=(lo - add, hi + add),
            cols=cols,
            search=search,
            **({} if work is None else {"work": work}),
            cap=cap,
        )
        if _SIZING_DEBUG:
            print(f"sizing round {k}: over {over}, widened by {add}: proven {dp2.at_spec.proven} {dp2.at_spec.why}")
        if not dp2.at_spec.proven:
            break
        dp = dp2
    return dp


def _expression_run(d: Derivation, step: Step, run_s: float, settle: float) -> dict[str, Any]:
    """The nominal C run of a loop that tracks r1(t): its settled columns (no operating point to linearise at)."""
    traj = run_mode(d.design, "c", run_s)
    if traj.stats is not None and traj.stats.diverged:
        raise DesignError(f"certify: the nominal C loop diverges within {run_s:g} s; nothing to certify")
    cols = traj.columns
    keep = cols["t"] >= settle
    return {"run": {k: np.asarray(v)[keep] for k, v in cols.items()}, "box_rate": d.spec.target.rate_hz}


TRACKING_TAIL = 0.02  # a tracking loop's estimate box: from the last this share of its settled run (see _proof_start)


def _proof_start(extras: dict[str, Any], step: Step, tracking: bool,
                 adapted: frozenset[str]) -> tuple[np.ndarray, dict, dict]:  # fmt: skip
    """The proof's first guess of the fixed point (error coordinates), the settled estimates, the settled columns;
    ``adapted``: the estimates' states (the loop model's, which are not its error coordinates)."""
    cols = extras["run"]
    n = step.ny
    cpu = step.counts_per_unit
    settled = {s: np.asarray(cols[state_column(s)]) for s in step.state_names if state_column(s) in cols}
    other = [s for s in step.state_names if s not in adapted and s != "t"]
    if tracking:
        # the reference excites the estimates: they converge over the run (the pendulum tracking 0.05 sin t:
        # theta_1 from 10.6 at 360 s to 17.8 at 3600 s), so their box is where the run ends, not their transient
        # (the set is a claim about the loop started in it; the box check starts it there)
        tail = cols["t"] >= cols["t"][-1] - TRACKING_TAIL * (cols["t"][-1] - cols["t"][0])
        settled = {s: v[tail] if s in adapted else v for s, v in settled.items()}
        pos = [(cols[_col(cols, "x1", i, n)][-1] - cols[_col(cols, "r1", i, n)][-1]) * cpu for i in range(n)]
        vel = [cols[_col(cols, "x2", i, n)][-1] - cols[_col(cols, "r2", i, n)][-1] for i in range(n)]
        start = np.array([*pos, *vel, *[float(settled[s][-1]) for s in other]])
    else:
        names = list(extras["names"])
        last = extras["last"]
        start = np.array([last[names.index(f"pos_{i + 1}")] for i in range(n)]
                         + [last[names.index(f"x2_{i + 1}")] for i in range(n)]
                         + [last[names.index(s)] for s in other])  # fmt: skip
    return start, settled, cols


def _proof_section(dp: DesignProof, step: Step, horizon_s: float, witness: Any = None) -> CertificateProof:
    """The ``proof`` section of the certificate (see docs/guide/certify.md)."""
    lm, a = dp.lm, dp.at_spec
    cpu = step.counts_per_unit
    unit = dp.lm.d.spec.target.position_unit
    box, counts = {}, {}
    if a.proven:
        s_lo, s_hi = a.state_hull
        if a.multistep is not None:  # the set is the intersection of the one-step set and the k-step union
            s_lo, s_hi = np.maximum(s_lo, a.multistep.state_lo), np.minimum(s_hi, a.multistep.state_hi)
        for k, name in enumerate(lm.names):
            lo, hi = float(s_lo[k]), float(s_hi[k])
            if name.startswith("pos_"):
                counts[name] = (lo, hi)
                label = name.replace("pos_", "x1_") + ("" if lm.kind == "absolute" else " - r1")
                box[f"{label} [{unit}]"] = (lo / cpu, hi / cpu)
            elif name.startswith("x2_"):
                box[f"{name}{' - r2' if lm.kind == 'expression' else ''} [{unit}/s]"] = (lo, hi)
            else:
                box[name] = (lo, hi)
        for k, name in enumerate(lm.est_names):
            box[name] = (float(a.theta_box[0][k]), float(a.theta_box[1][k]))
    estimates = {}
    for k, name in enumerate(lm.est_names):
        held = dp.held[k]
        estimates[name] = ProofEstimate(
            start=(float(dp.theta_start[0][k]), float(dp.theta_start[1][k])),
            bound=(float(a.theta_box[0][k]), float(a.theta_box[1][k])),
            increment_per_sample=float(a.increment[k]) if a.proven else math.inf,
            kept_by={"projection": "the projection (the C clamps it)", "sigma": "the sigma modification"}.get(
                held, "the horizon (a marginal estimate: its increment per sample, summed)"
            )
            if held and a.proven
            else "the horizon (its increment per sample, summed)",
        )
    periods = tuple(ProvenPeriod(p.T, p.proven, p.seconds, p.boxes, p.why) for p in (a, *dp.searched))
    p_box = {nm: (float(lm.inputs.lo[j]), float(lm.inputs.hi[j])) for nm, j in
             zip(lm.p_names, lm.inputs.index("p"), strict=True)}  # fmt: skip
    return CertificateProof(
        method="the one-period map of the generated step (its CasADi instructions, the saturation and projection "
        "included) and the plant's order-4 Taylor flow plus a Lagrange remainder on a Picard box, in the "
        "loop's error coordinates; the quantisers, the step's own errors, the flush of tiny states, the "
        "plant parameters and the reference as bounded inputs; a set proven invariant by mean-value forms "
        "over sub-boxes in the frozen loop's block-modal coordinates (intervals and discs), the centre "
        "following the estimates' equilibria, in outward-rounded interval arithmetic"
        + (
            ""
            if a.multistep is None
            else f"; within it a {a.multistep.k}-sample set (F^k(B) in B, the union of F^j(B), j < k, as zonotope "
            "sums of the linearised map with its remainder bounded over the union: proof/multistep.py)"
        ),
        proven=a.proven,
        why=a.why,
        period_s=a.T,
        box=box,
        box_counts=counts,
        estimates=estimates,
        estimate_in_use={
            lbl: (float(x), float(y)) for lbl, x, y in zip(step.est_names, a.est_hull[0], a.est_hull[1], strict=False)
        }
        if a.proven
        else {},
        command=(float(np.min(a.u_hull[0])), float(np.max(a.u_hull[1]))) if a.proven else (),
        horizon_s=dp.horizon_s,
        horizon_requested_s=float(horizon_s),
        horizon_met=bool(dp.horizon_s >= horizon_s),
        periods_proven=periods,
        max_period_s=dp.max_period_s,
        linear_limit_s=dp.linear_limit_s,
        proven_set=ProvenSet(
            centre={nm: float(v) for nm, v in zip(lm.names, a.centre, strict=True)},
            real_coordinates=int(a.n_real),
            discs=int(a.n_disc),
            radii=tuple(float(r) for r in a.r),
            spectral_radius=a.spectral_radius,
            least_position_extent_counts=tuple(float(x) for x in a.least_extent),  # any invariant set's, linearised
            boxes=a.boxes,
            rounds=a.rounds,
        ),
        inputs=ProofInputs(
            q_enc_counts=(0.0, 1.0),
            q_dac_codes=(-0.5, 0.5),
            step_errors={
                nm: (float(lm.inputs.lo[j]), float(lm.inputs.hi[j]))
                for j, nm in enumerate(lm.inputs.names)
                if nm.startswith("e_")
            },
            plant_parameters=p_box,
            parameters_from=dict(lm.p_why),
            reference={k: tuple(v) for k, v in lm.w_ranges.items()},
        ),  # fmt: skip
        checked_by="none (not proven)" if dp.checked_by is None else dp.checked_by,
        seconds=dp.seconds,
        work=dp.work,
        wall_clock_cap=dp.capped,
        horizon_witness=witness,
    )


def _assemble(d: Derivation, step: Step, base: Certificate | None, extras: dict[str, Any], dp: DesignProof,
              refusals: list[str], run_check: bool, horizon_s: float, seconds: float, run_s: float,
              settle: float, witness: bool = False) -> Certificate:  # fmt: skip
    """The certificate from the linearised part (None for a tracked r1(t)) and the proof (``witness``: seek the
    horizon's measured upper bracket, :func:`~adaptive_of.verify.horizon_witness.horizon_witness`)."""
    spec = d.spec
    T0 = step.dt
    wit = None
    if witness and dp.at_spec.proven and math.isfinite(dp.horizon_s):
        from .horizon_witness import horizon_witness  # noqa: PLC0415 - numpy/casadi roll-outs, only when asked

        t_w = time.perf_counter()
        wit = horizon_witness(dp, horizon_s)
        seconds += time.perf_counter() - t_w  # the certificate's seconds include the witness's
    proof = _proof_section(dp, step, horizon_s, wit)
    a = dp.at_spec
    reasons = []
    if not a.proven:
        more = "; a larger work budget may prove it (--work N, certify(work=N))" if a.exhausted else ""
        reasons.append(f"the invariance proof fails at the spec's period ({a.why}){more}")
    if wit is not None and wit.left_set:  # the map the proof encloses left the set it proved invariant
        reasons.append(f"the horizon witness contradicts the proof: the loop's map left the proven set at "
                       f"{wit.seconds:.6g} s with the estimates in their box")  # fmt: skip
    reasons += refusals
    max_period = dp.max_period_s
    runs = None
    if run_check and max_period > 0:
        runs = _run_at(d, dp, max_period)
    claims = {
        "max_period_s": "proven" if a.proven else "measured",
        "margin": "proven" if a.proven else "measured",
        "proof.box": "proven" if a.proven else "measured",
        "proof.horizon_s": "proven" if a.proven else "measured",
        f"estimates within their box for {horizon_s:g} s": "proven" if proof.horizon_met else "measured",
    }
    if wit is not None:
        claims["proof.horizon_witness"] = "measured"
    if base is not None:
        claims.update({"bounds": "measured", "estimate_box": "measured", "marginal": "measured",
                       "drift_per_hour": "measured"})  # fmt: skip
        reasons += [r for r in base.reason.split("; ") if r and "exceeds the certified" not in r
                    and "does not settle at its own period" not in r]  # fmt: skip
        assert isinstance(base.details, LinearisedDetails)  # the linearised certificate's
        details = replace(base.details, run_check=runs, linearised_max_period_s=base.max_period_s)
        return replace(base, max_period_s=max_period, margin=max_period / T0, passed=not reasons,
                       reason="; ".join(reasons), seconds=seconds, details=details, proof=proof, claims=claims,
                       method=base.method + "; max_period_s: bisection on the interval proof (see proof)",
                       proven_sets=dp)  # fmt: skip
    # r1(t): the bounds and the estimates' figures come from the proof itself
    claims.update({"bounds": "proven" if a.proven else "measured", "estimate_box": "proven" if a.proven else
                   "measured", "marginal": "proven", "drift_per_hour": "proven" if proof.horizon_met else
                   "measured"})  # fmt: skip
    counts = proof.box_counts
    vel = [v for k, v in proof.box.items() if k.startswith("x2_")]
    u = proof.command
    bounds = {
        "position_counts": max((max(abs(lo), abs(hi)) for lo, hi in counts.values()), default=math.inf),
        "velocity": max((max(abs(lo), abs(hi)) for lo, hi in vel), default=math.inf),
        "command": max(abs(u[0]), abs(u[1])) if u else math.inf,
    }
    free = [nm for nm, e in proof.estimates.items() if "horizon" in e.kept_by]
    drift = {nm: proof.estimates[nm].increment_per_sample * 3600.0 / T0 for nm in free}
    region = Region(
        "proven: the set of proof.box is invariant for every reference value and derivative in their ranges, "
        "every quantisation error and every estimate in its box (the error is the position less r1)"
        if a.proven
        else "none: the invariance proof failed (see proof), and a tracked reference has no linearised part",
        {} if proof.proven_set is None else dict(proof.proven_set.centre),
        f"{spec.target.position_unit}/s",
        "u (the plant's unit)",
    )
    n = step.ny
    details = TrackedDetails(runs, (0.0,) * step.nu, (0.0,) * n)
    est_box = EstimateBox(
        {nm: e.bound for nm, e in proof.estimates.items()},
        spec.target.rate_hz,
        f"theta_hat held by the nominal quantised C loop from {settle:g} s to {run_s:g} s, widened",
    )
    return Certificate(spec.name, T0, max_period, max_period / T0, bounds, region, est_box, tuple(free), drift,
                       "the interval proof (see proof)", seconds, not reasons, "; ".join(reasons), details, (), proof,
                       claims, dp)  # fmt: skip


def _refused(d: Derivation, step: Step, base: Certificate | None, refusals: list[str], seconds: float,
             horizon_s: float) -> Certificate:  # fmt: skip
    """The certificate of a loop whose estimates cross their declared bounds: not certified, no proof run."""
    proof = CertificateProof("not run: the estimates cross their declared bounds", False, refusals[0], step.dt, {},
                             {}, {}, 0.0, float(horizon_s), False, (), 0.0, math.nan, "none (no proof)",
                             0.0)  # fmt: skip
    claims = {"proof.box": "measured", "max_period_s": "measured"}
    if base is not None:
        return replace(base, passed=False, reason="; ".join(refusals), seconds=seconds, proof=proof, claims=claims)
    return Certificate(d.spec.name, step.dt, 0.0, 0.0, {"position_counts": math.inf, "velocity": math.inf,
                       "command": math.inf}, Region("refused", {}), EstimateBox({}), (), {},
                       "refused", seconds, False, "; ".join(refusals), None, (), proof, claims)  # fmt: skip


def _run_at(d: Derivation, dp: DesignProof, period_s: float) -> ProofRun:
    """The check of the proof by a run: the C loop from the spec's initial state at ``period_s`` for RUN_S s, its
    error over the last tenth against the proven box (a run that enters the box stays in it)."""
    spec = d.spec
    design = replace(d.design, spec=replace(spec, target=replace(spec.target, rate_hz=1.0 / period_s)))
    traj = run_mode(design, "c", RUN_S)
    cols = traj.columns
    if traj.stats is not None and traj.stats.diverged:
        return ProofRun(period_s, RUN_S, False, why=f"diverges at {traj.stats.diverged_at:g} s")
    t = cols["t"]
    late = t >= 0.9 * t[-1]
    step = dp.lm.step
    n = step.ny
    worst = 0.0
    for i in range(n):
        x1 = cols[_col(cols, "x1", i, n)] * step.counts_per_unit
        if "r1" in cols or f"r1_{i + 1}" in cols:
            x1 = x1 - cols[_col(cols, "r1", i, n)] * step.counts_per_unit
        worst = max(worst, float(np.max(np.abs(x1[late] - dp.at_spec.centre[i]))))
    return ProofRun(period_s, RUN_S, bool(np.isfinite(worst)), late_position_error_counts=worst)


def _col(cols: dict[str, np.ndarray], name: str, i: int, n: int) -> str:
    return name if n == 1 else f"{name}_{i + 1}"


__all__ = ["Certificate", "LoopMap", "StepErrors", "certify", "loop_map"]
