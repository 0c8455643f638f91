"""The check of a certificate's proof by the quantised C loop: runs from states inside the proven set, every sample.

The proven set becomes a CasADi Function of what the C loop holds (the plant's state, the
controller's states, its position reference in counts), generated as C (the monitor), and
compiled with the design's loop into harness/boxcheck.c, which runs many starts in one
process and measures every sample against the set: each monitor output is below 1 inside
(a real coordinate's ``|y| / r``, a disc's ``|y| / r``, an estimate's distance from the middle of
its box over half its width). A check, not a proof: the runs are a few of the states the proof
covers, with the C's float arithmetic and the simulator's RK4 plant.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from .. import plants
from ..codegen import Generated, banner, build_loop, build_step, casadi_code, generate, render
from ..core import AdaptiveOfError, numeric
from .certificate_proof import BoxProof, DesignProof


@dataclass(frozen=True)
class BoxRuns:
    """The runs of :func:`run_from_box`: per run its samples, first sample outside (-1), and the monitor's maxima."""

    period_s: float
    names: tuple[str, ...]  # the monitor's outputs: the set's (below 1 inside), then the measures
    samples: np.ndarray
    first_out: np.ndarray
    stopped: np.ndarray
    worst: np.ndarray  # (runs, outputs): the largest value over each run
    late: np.ndarray  # ... over its last ``tail`` seconds
    starts: np.ndarray  # (runs, NY + NV + NX): the plant's and the controller's states at the start

    @property
    def n_set(self) -> int:
        return sum(1 for n in self.names if not n.startswith("|position error"))

    @property
    def settled_error_counts(self) -> float:
        """The largest position error over the runs' last ``tail`` seconds, in counts."""
        return float(np.max(self.late[:, self.n_set :])) if self.late.shape[1] > self.n_set else 0.0

    @property
    def left(self) -> bool:
        """Whether any run left the set (or the plant's finite range)."""
        return bool(np.any(self.first_out >= 0) or np.any(self.stopped))


def _references(dp: DesignProof) -> tuple[ca.Function | None, int | None]:
    """r1(t), r2(t) of a tracked expression (per axis) and the clock's index among the controller states."""
    lm = dp.lm
    if lm.kind != "expression":
        return None, None
    design = lm.d.design
    t = design.symbols["t"]
    r = [numeric(design.expand(design.definition(k).placeholder)) for k in ("r1", "r2")]
    return ca.Function("ref", [t], r), list(lm.step.state_names).index("t")


def monitor_function(dp: DesignProof, pr: BoxProof, name: str) -> tuple[ca.Function, tuple[str, ...]]:
    """The proven set as ``(x_plant, xc, r1_counts) -> g``, every ``g`` below 1 inside (see the module)."""
    lm, step = dp.lm, dp.lm.step
    n, cpu = step.ny, step.counts_per_unit
    x = ca.SX.sym("x", 2 * n)
    xc = ca.SX.sym("xc", step.nx)
    r1c = ca.SX.sym("r1c", 1)
    names = list(step.state_names)
    if lm.kind == "expression":
        ref, ti = _references(dp)
        r1, r2 = ref(xc[ti])
        pos, vel = (x[:n] - r1) * cpu, x[n:] - r2
    elif lm.kind == "tracked":
        pos, vel = x[:n] * cpu - r1c, x[n:]
    else:
        pos, vel = x[:n] * cpu, x[n:]
    others = [xc[names.index(s)] for s in lm.names[2 * n :]]
    xe = ca.vertcat(pos, vel, *others)
    th = ca.vertcat(*[xc[names.index(s)] for s in lm.est_names]) if lm.est_names else ca.SX.zeros(0, 1)
    g, labels = set_measures(dp, pr, xe, th)
    if pr.multistep is not None and np.array_equal(pr.multistep.radii, pr.r):  # the k-step union's hull
        for i, nm in enumerate(lm.names):
            lo_i, hi_i = float(pr.multistep.state_lo[i]), float(pr.multistep.state_hi[i])
            g.append(ca.fabs(xe[i] - 0.5 * (lo_i + hi_i)) / (0.5 * (hi_i - lo_i)))
            labels.append(f"k-step {nm}")
    # measures of the run (not of the set): each axis's position error from its set-point, in counts
    target = _setpoint(lm) * cpu
    for i in range(n):
        g.append(ca.fabs(pos[i] - target))
        labels.append(f"|position error {i + 1}| (counts)")
    return ca.Function(name, [x, xc, r1c], [ca.vertcat(*g)]), tuple(labels)


def set_measures(dp: DesignProof, pr: BoxProof, xe: ca.SX, th: ca.SX) -> tuple[list[ca.SX], list[str]]:
    """The proven set at the error state ``xe`` and the estimates' states ``th``: each real mode's |y| and each disc's
    norm over its radius, then each slow coordinate's distance from its box's middle over its half-width (in the order
    of ``pr.slow``), every one below 1 inside; and their labels. The one definition of the set's membership, for the
    C loop's monitor and the horizon witness's roll-out."""
    m_e = pr.V.shape[1]
    coords = ca.mtimes(ca.DM(pr.W), ca.vertcat(xe, th) - ca.DM(np.concatenate([pr.centre, pr.theta0])))
    y = coords[:m_e]
    th_slow = ca.DM(pr.theta0[pr.slow]) + coords[m_e:]  # the slow coordinates
    n_real_e = pr.n_real - int(np.sum(dp.held[pr.slow] != ""))
    g, labels = [], []
    for i in range(n_real_e):
        g.append(ca.fabs(y[i]) / pr.r[i])
        labels.append(f"mode {i + 1}")
    for b in range(pr.n_disc):
        a, c = y[n_real_e + 2 * b], y[n_real_e + 2 * b + 1]
        g.append(ca.sqrt(a * a + c * c) / pr.r[pr.n_real + b])
        labels.append(f"disc {b + 1}")
    lo, hi = pr.theta_box
    for q, k in enumerate(pr.slow):
        mid, half = 0.5 * (lo[k] + hi[k]), 0.5 * (hi[k] - lo[k])
        g.append(ca.fabs(th_slow[q] - mid) / half)
        labels.append(dp.lm.est_names[k])
    return g, labels


def _setpoint(lm: Any) -> float:
    """The position the loop is to hold (in the position unit; an error coordinate's 0 for a tracked one)."""
    ref = lm.d.spec.reference
    if lm.kind != "absolute" or ref.kind != "step" or ref.of != "position":
        return 0.0
    return float(ref.value)


def _set_point(pr: BoxProof, n_real_e: int, rng: np.random.Generator) -> list[float]:
    """A random point of the set's modes (y): of the one-step set, or of its intersection with the k-step union
    (points of the union, until one is in the one-step set too)."""
    ms = pr.multistep
    if ms is not None and not np.array_equal(ms.radii, pr.r):
        ms = None  # a set of other radii (a check's shrunk copy): the k-step set is not about it
    for _ in range(100_000 if ms is not None else 0):
        s = ms.sample(rng, 1)[0]
        discs = [np.hypot(s[n_real_e + 2 * b], s[n_real_e + 2 * b + 1]) for b in range(pr.n_disc)]
        if np.all(np.abs(s[:n_real_e]) <= 0.98) and np.all(np.array(discs) <= 0.98):
            rr = np.concatenate([pr.r[:n_real_e], np.repeat(pr.r[pr.n_real :], 2)])
            return list(s * rr)
    if ms is not None:
        raise AdaptiveOfError("no point of the k-step union inside the one-step set in 100000 draws")
    y = list(rng.uniform(-0.98, 0.98, n_real_e) * pr.r[:n_real_e])
    for b in range(pr.n_disc):
        rho = 0.98 * np.sqrt(rng.uniform()) * pr.r[pr.n_real + b]
        psi = rng.uniform(-np.pi, np.pi)
        y += [rho * np.cos(psi), rho * np.sin(psi)]
    return y


def _starts(dp: DesignProof, pr: BoxProof, count: int, seed: int) -> np.ndarray:
    """``count`` states inside the set (estimates in their start box; held ones in their whole box): the plant's
    state and the controller's states, as the C loop holds them."""
    lm, step = dp.lm, dp.lm.step
    n, cpu = step.ny, step.counts_per_unit
    rng = np.random.default_rng(seed)
    n_real_e = pr.n_real - int(np.sum(dp.held[pr.slow] != ""))
    names = list(step.state_names)
    ref, ti = _references(dp)
    out = []
    for _ in range(count):
        y = _set_point(pr, n_real_e, rng)
        th = np.empty(len(pr.slow))
        for q, k in enumerate(pr.slow):
            a, b_ = (
                (pr.theta_box[0][k], pr.theta_box[1][k]) if dp.held[k] else (dp.theta_start[0][k], dp.theta_start[1][k])
            )
            th[q] = rng.uniform(a + 0.01 * (b_ - a), b_ - 0.01 * (b_ - a))
        full = np.concatenate([pr.centre, pr.theta0]) + pr.V @ np.array(y)
        if th.size:
            full = full + pr.V_th @ (th - pr.theta0[pr.slow])
        n_e = len(lm.names)
        xe, th = full[:n_e], full[n_e:]  # the estimates' states behind their slow coordinates
        xc = np.zeros(step.nx)
        for k, s in enumerate(lm.names[2 * n :]):
            xc[names.index(s)] = xe[2 * n + k]
        for k, s in enumerate(lm.est_names):
            xc[names.index(s)] = th[k]
        pos, vel = xe[:n] / cpu, xe[n : 2 * n]
        if ref is not None:
            t0 = rng.uniform(0.0, 100.0)
            xc[ti] = t0
            r1, r2 = (np.asarray(v).ravel() for v in ref(t0))
            pos, vel = pos + r1, vel + r2
        out.append(np.concatenate([pos, vel, xc]))
    return np.array(out)


def program(dp: DesignProof, pr: BoxProof, real: str = "double") -> tuple[Any, tuple[str, ...]]:
    """The boxcheck executable of the design's loop at the proof's period, with the set's monitor (built once).

    ``real``: the step's precision (``double`` or ``float``: the float C loop, for a proof with its round-off).
    """
    if real not in ("double", "float"):
        raise AdaptiveOfError(f"the box check runs the double or the float step, not {real!r}")
    d = dp.lm.d
    spec = d.spec
    rate = 1.0 / pr.T
    design = d.design if pr.T == dp.lm.step.dt else replace(d.design, spec=replace(spec, target=replace(
        spec.target, rate_hz=rate)))  # fmt: skip
    step = build_step(design)
    model = plants.get(spec.plant_class).model(design.spec)
    gen = generate(step, design.spec, real, model)
    p = step.prefix
    fun, labels = monitor_function(dp, pr, f"{p}_monitor")
    n_set = len(labels) - step.ny
    code, header = casadi_code(fun, "double")
    ban = banner(design.spec, "certificate monitor, double")
    files = dict(gen.files)
    files[f"sim/{p}_monitor.c"] = ban + code
    files[f"sim/{p}_monitor.h"] = ban + header
    files["sim/aof_monitor.h"] = render("monitor.h.tmpl", p=p, nm=len(labels), nm_set=n_set, sz_arg=fun.sz_arg(),
                                        sz_res=fun.sz_res(), sz_iw=fun.sz_iw(), sz_w=fun.sz_w())  # fmt: skip
    return build_loop(Generated(gen.folder, files), program="boxcheck"), labels


def run_from_box(dp: DesignProof, pr: BoxProof | None = None, count: int = 50, t_end: float = 600.0,
                 tail: float = 60.0, seed: int = 0, real: str = "double") -> BoxRuns:  # fmt: skip
    """``count`` runs of the quantised C loop (``real``: its step's precision) at the proof's period from random
    states inside its set, ``t_end`` seconds each, in one process; every sample measured against the set."""
    pr = pr or dp.at_spec
    if not pr.proven:
        raise AdaptiveOfError(f"the proof at {pr.T:g} s did not succeed ({pr.why}); no set to check")
    exe, labels = program(dp, pr, real)
    starts = _starts(dp, pr, count, seed)
    res = subprocess.run([str(exe), "--t-end", repr(float(t_end)), "--tail", repr(float(tail))],
                         input=starts.astype(np.float64).tobytes(), capture_output=True)  # fmt: skip
    if res.returncode != 0:
        raise AdaptiveOfError(f"the C box check failed: {res.stderr.decode(errors='replace').strip()[:200]}")
    nm = len(labels)
    rec = np.frombuffer(res.stdout, dtype=np.float64).reshape(count, 3 + 2 * nm)
    return BoxRuns(pr.T, labels, rec[:, 0], rec[:, 1], rec[:, 2], rec[:, 3 : 3 + nm], rec[:, 3 + nm :], starts)


__all__ = ["BoxRuns", "monitor_function", "run_from_box", "set_measures"]
