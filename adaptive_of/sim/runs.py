"""Closed-loop simulation: continuous (CVODES on the proven field), discrete (the Python twin), c (codegen/)."""

from __future__ import annotations

import math
import subprocess
import tempfile
import time
import weakref
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

from .. import plants
from ..codegen import FixedStep, Step, build_loop, build_step, generate, generate_fixed, initial_value
from ..core import AdaptiveOfError, Progress, Role, SpecError
from ..core import solver_output as quiet_solver
from ..design import Design, EstimateClaim
from . import requirements
from . import twin as loop
from .requirements import Measures, SampleMonitor
from .schema import LoopStats, column, state_column
from .trajectory import Trajectory

MODES = ("continuous", "discrete", "c")
MAX_T_END = 1e6  # seconds; with decimation a run's memory does not grow with t_end
#: The integrator's steps allowed per simulated second: a sound run of a built-in takes at most about
#: 1200 (pendulum_gravity_known), a blown-up one millions. Past it (over a chunk of the run, or over
#: one output interval, at least MIN_STEPS_PER_OUTPUT there) the run stops, marked diverged: stiff
#: or blowing up. So a blown-up run ends within seconds, not after a million steps per output.
MAX_STEPS_PER_S = 50_000.0
MIN_STEPS_PER_OUTPUT = 500
#: ... and, for a loop sampled faster than 10 kHz, this many steps a sample: a design's dynamics are as fast as its
#: rate allows (the 40 kHz voice coil of a disk drive, lambda = 1e4 rad/s, takes about 63 000 steps a second)
STEPS_PER_SAMPLE = 5.0
PE_MIN_ROWS = 100  # the excitation's window: the run's last quarter, and at least this many rows


def time_budget(t_end: float) -> float:
    """The wall-clock seconds a run of ``t_end`` simulated seconds may take: 60 s and 1 s per simulated second."""
    return 60.0 + float(t_end)


def _units(design: Design) -> tuple[str, str, str]:
    t = design.spec.target
    if t is None:
        return "unit of x1", "unit of x1/s", "unit of u"  # no [target]: the spec names no unit
    pos = t.position_unit
    return pos, f"{pos}/s", t.u_unit


def estimates(design: Design) -> list[EstimateClaim]:
    """The scalar parameter estimates of a design (those with a true value), in the order of ``est_1 ..``."""
    return [c for c in design.estimates if c.truth is not None and c.estimate.numel() == 1]


def observables(design: Design) -> tuple[list[str], ca.SX]:
    """Names and expanded SX of every column derived from the closed-loop state."""
    names, exprs = [], []

    def add(name: str, expr: ca.SX) -> None:
        expr = design.expand(ca.SX(expr))
        if expr.numel() == 1:
            names.append(name)
            exprs.append(expr)
        else:
            for i in range(expr.numel()):
                names.append(f"{name}_{i + 1}")
                exprs.append(expr[i])

    add("u", design.definition("u").placeholder)
    for i, claim in enumerate(estimates(design)):
        add(f"est_{i + 1}", claim.estimate)
    for d in design.definitions:
        if d.kind == "beta":
            add(d.name, d.placeholder)
    for n in ("r1", "r2"):
        if n in design.symbols:  # a generator state (a vector of one entry per axis for several)
            add(n, design.symbols[n])
        elif any(d.name == n for d in design.definitions):
            add(n, design.definition(n).placeholder)
    for name, expr in design.monitors:
        add(name, expr)
    add("V", design.lyapunov.V)
    return names, ca.vertcat(*exprs)


def truth(design: Design, unknowns: Mapping[str, float] | None = None) -> dict[str, float]:
    """The true value of each estimate column (``est_1`` ..), for the spec's unknowns or the given ones."""
    return {f"est_{i + 1}": float(ca.evalf(design.numeric(c.truth, unknowns))) for i, c in enumerate(estimates(design))}


def _labels(design: Design) -> dict[str, str]:
    return {f"est_{i + 1}": c.shown for i, c in enumerate(estimates(design))}


def _monitor_columns(design: Design) -> tuple[str, ...]:
    out: list[str] = []
    for name, expr in design.monitors:
        n = ca.SX(expr).numel()
        out += [name] if n == 1 else [f"{name}_{i + 1}" for i in range(n)]
    return tuple(out)


def _state_columns(names: list[str], xs: np.ndarray) -> dict[str, np.ndarray]:
    return {column(n): xs[i] for i, n in enumerate(names)}


def _ordered(design: Design, cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """t, x1.., x2.., u.., est.., the controller states, beta.., r1, r2 first; the rest after."""
    first = ["t"]
    first += [k for k in cols if k == "x1" or k.startswith("x1_")]
    first += [k for k in cols if k == "x2" or k.startswith("x2_")]
    first += [k for k in cols if k == "u" or k.startswith("u_")]
    first += sorted((k for k in cols if k.startswith("est_")), key=lambda k: int(k.split("_")[1]))
    first += [column(s.name) for s in design.symbols.of_role(Role.CONTROLLER_STATE) if column(s.name) in cols]
    first += [k for k in cols if k.startswith("beta_")]
    first += [k for k in cols if k in ("r1", "r2") or k.startswith(("r1_", "r2_"))]
    return {k: cols[k] for k in first} | {k: v for k, v in cols.items() if k not in first}


def check_t_end(t_end: float, rate: float | None = None) -> None:
    """A run length the tool can carry out: positive, finite, below MAX_T_END, at least one sample.

    Raises
    ------
    SpecError
        Naming the value.
    """
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and 0 < t_end < MAX_T_END):
        raise SpecError(f"--t-end must be a positive number of seconds below {MAX_T_END:g}, got {t_end!r}")
    step = 1.0 / rate if rate else 0.01
    if t_end < step:
        raise SpecError(f"--t-end {t_end!r} is shorter than one sample ({step:g} s)")


_REGRESSORS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _regressor_function(design: Design) -> tuple[ca.Function, list[ca.SX], tuple[int, int]] | None:
    """The scaled regressors du/dtheta_hat of a design as a Function of its symbols, built once per design
    (a campaign measures many runs of one design); None when an estimate has no adapted state of its own."""
    if design in _REGRESSORS:
        return _REGRESSORS[design]
    claims = estimates(design)
    adapted = set(design.adapted_states)
    states = []
    for claim in claims:
        own = [v for v in ca.symvar(design.expand(claim.estimate)) if v.name() in adapted]
        if len(own) != 1:
            states = []
            break
        states.append(own[0])
    result = None
    if states:
        u = design.expand(design.definition("u").placeholder)
        scale = [float(ca.evalf(design.numeric(c.truth))) for c in claims]
        phi = design.numeric(ca.jacobian(u, ca.vertcat(*states)) @ ca.diag(ca.DM(scale)))
        inputs = ca.symvar(phi)
        result = (ca.Function("phi", inputs, [ca.vec(phi.T)]), inputs, phi.shape)
    _REGRESSORS[design] = result
    return result


def excitation(design: Design, cols: dict[str, np.ndarray], step: Step | None = None) -> dict[str, float | None]:
    r"""How persistently the run excites the estimates, over its last quarter (at least PE_MIN_ROWS rows).

    The window is the run's own last quarter, not a number of seconds: a set-point loop that has
    settled excites nothing there at any rate and any run length (a window of a fixed second held
    the whole transient of a 20 kHz loop's 1 s run, and the verdict then hung on how much of the
    run the transient filled).

    The regressor of estimate i is :math:`\phi_i = \partial u / \partial \hat\theta_i` (what the
    estimate multiplies in the command), scaled by the parameter's true value so that each column
    is what the parameter contributes to u. The measure is :math:`\sqrt{\lambda_{min}(G)}`, in u's
    unit, of the Gram matrix :math:`G = \overline{\Theta\phi^T\phi\Theta}` over the window; the
    estimates can converge only where it is above what the actuator resolves: one DAC code with a
    [target], and at least 1e-3 of the run's peak command.

    The regressors are evaluated on what the controller itself reads: in the quantised loops the
    encoder's counts (over the counts per unit) and the controller's states, not the plant's true
    position, which can creep inside one count while the counter, and so the regressor, stands still.
    """
    t = cols["t"]
    out: dict[str, float | None | str] = {"measure": None, "threshold": None, "window_s": None, "lambda_max": None,
                                          "signals": "the true states (the continuous run)"}  # fmt: skip
    if step is not None and any(c == "counts" or c.startswith("counts_") for c in cols):
        seen = dict(cols)
        for name in [c for c in cols if c == "x1" or (c.startswith("x1_") and c[3:].isdigit())]:
            seen[name] = cols["counts" + name[2:]] / step.counts_per_unit
        cols = seen
        out["signals"] = "the encoder's counts and the controller's states (what the controller reads)"
    regressors = _regressor_function(design)
    if regressors is None or len(t) < 4:
        return out
    f, inputs, (n_u, m) = regressors
    window = t >= min(t[-1] - 0.25 * (t[-1] - t[0]), t[max(len(t) - PE_MIN_ROWS, 0)])
    try:
        data = [np.broadcast_to(d, t.shape)[window] for d in symbol_columns(inputs, cols, step)]
    except KeyError:  # a run of another controller (a baseline): the design's regressors are not in it
        return out
    k = int(np.sum(window))
    values = np.array(f.map(k)(*[np.asarray(d).reshape(1, -1) for d in data])) if inputs else np.tile(
        np.array(f.call([])[0]), (1, k))  # fmt: skip
    P = values.T.reshape(k, n_u, m)  # one n_u x m regressor matrix per sample
    G = np.einsum("kij,kil->jl", P, P) / k
    if not np.all(np.isfinite(G)):
        return out
    eig = np.linalg.eigvalsh(G)
    us = [cols[c] for c in cols if c == "u" or (c.startswith("u_") and c[2:].isdigit())]
    peak = max((float(np.max(np.abs(x))) for x in us), default=0.0)
    target = design.spec.target
    threshold = max(target.u_per_dac_count if target is not None else 0.0, 1e-3 * peak)
    out.update(measure=float(np.sqrt(max(eig[0], 0.0))), threshold=float(threshold),
               window_s=float(t[window][-1] - t[window][0]), lambda_max=float(eig[-1]))  # fmt: skip
    return out


def trajectory(
    design: Design, mode: str, cols: dict[str, np.ndarray], step: Step | None = None, **extra: object
) -> Trajectory:
    """A run of a design: its columns ordered, with the truth, units, labels and excitation of the design."""
    spec = design.spec
    t = spec.target
    return Trajectory(
        spec.name,
        mode,
        _ordered(design, cols),
        truth(design),
        t.u_max if t else None,
        _tracking(design),
        _units(design),
        spec=spec,
        counts_per_unit=t.counts_per_position_unit if t else 1.0,
        labels=_labels(design),
        monitors=_monitor_columns(design),
        excitation=excitation(design, cols, step),
        u_min=t.u_low if t else None,
        **extra,
    )


def initial_states(design: Design) -> dict[str, float]:
    """The closed loop's state at t = 0 by state name (``x1``, ``x2[2]``, ``z``, ``theta_hat_1``, ``t``): the
    spec's initial values, the reference generator and the clock at rest."""
    out = {}
    for name, _ in design.field:
        sym = design.symbols.element(name)
        if sym.role in (Role.MEASURED, Role.UNMEASURED) and sym.group != "t":
            value = design.spec.initial[sym.group]
            out[name] = float(value[int(name[name.index("[") + 1 : -1]) - 1]) if isinstance(value, tuple) else value
        else:
            out[name] = initial_value(design, name)
    return out


def continuous(design: Design, t_end: float, dt_out: float | None = None, measure: bool = False) -> Trajectory:
    r"""Integrate the closed loop (plant with the true parameters, filters, laws, reference).

    CVODES (BDF, Newton) at reltol = abstol = 1e-10 on the very field the proof used. With a
    [target], the plant sees the command saturated at u_max, as the hardware would. The run
    is integrated in chunks (progress in the integration time); a state beyond 1e12 or a
    failing integrator ends it early, marked diverged. Long runs keep about
    ``loop.MAX_ROWS`` output points. ``measure``: the requirements measured on every point of
    the output grid (the target's period, else ``dt_out``), chunk by chunk, whatever is kept.
    """
    spec = design.spec
    check_t_end(t_end)
    names = [n for n, _ in design.field]
    X = ca.vertcat(*[design.symbols.element(n).sx for n in names])
    u_ph = design.definition("u").placeholder
    field = []
    for _, e in design.field:
        if spec.target is not None:
            e = ca.substitute([e], [u_ph], [ca.fmin(ca.fmax(u_ph, spec.target.u_low), spec.target.u_max)])[0]
        field.append(design.expand(e))
    F = design.numeric(ca.vertcat(*field))
    dt_out = dt_out or (1.0 / spec.target.rate_hz if spec.target else 0.01)
    every = max(1, math.ceil(t_end / dt_out / loop.MAX_ROWS))
    fine = 1 if measure else every  # the grid integrated to: every point when measuring, else the kept ones
    n = int(round(t_end / (dt_out * every))) * (every // fine)
    dt_out *= fine
    grid = np.linspace(0.0, n * dt_out, n + 1)
    x0 = [initial_states(design)[name] for name in names]
    chunks = max(1, min(50, n))
    bounds = np.linspace(0, n, chunks + 1).astype(int)
    steps_per_s = max(MAX_STEPS_PER_S, STEPS_PER_SAMPLE * spec.target.rate_hz if spec.target else 0.0)
    per_output = int(max(MIN_STEPS_PER_OUTPUT, steps_per_s * dt_out))
    opts = {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": per_output}
    prog = Progress(f"simulate {spec.name} continuous", float(grid[-1]), t_end / 50.0)
    onames, oexpr = observables(design)
    obs = ca.Function("observe", [X], [design.numeric(oexpr)])
    mon = monitor(design) if measure else None
    xs = [np.array(x0, dtype=float).reshape(-1, 1)]
    if mon is not None:
        mon.update(_observed(names, onames, obs, xs[0], grid[:1]))
    diverged_at, why = None, None
    deadline = time.monotonic() + time_budget(t_end)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if time.monotonic() > deadline:
            diverged_at, why = float(grid[a]), f"the run's time budget of {time_budget(t_end):g} s ran out"
            break
        integ = ca.integrator("closed_loop", "cvodes", {"x": X, "ode": F}, float(grid[a]), grid[a + 1 : b + 1], opts)
        try:
            with quiet_solver():
                part = np.array(integ(x0=xs[-1][:, -1])["xf"])
        except RuntimeError:  # CVODES gave up: the run diverged (finite-time escape or stiffness blow-up)
            diverged_at = float(grid[a])
            why = (f"the integrator (CVODES) could not advance one output step of {dt_out:g} s in {per_output} "
                   "steps: stiff or blowing up")  # fmt: skip
            break
        span, taken = float(grid[b] - grid[a]), int(integ.stats().get("nsteps", 0))
        if taken > steps_per_s * span and taken > MIN_STEPS_PER_OUTPUT:
            diverged_at = float(grid[a])
            why = (f"the integrator (CVODES) took {taken} steps for {span:g} s (more than {steps_per_s:g} "
                   "a second): stiff or blowing up")  # fmt: skip
            break
        bad = ~np.all(np.isfinite(part) & (np.abs(part) <= loop.DIVERGED), axis=0)
        stop = int(np.argmax(bad)) if np.any(bad) else part.shape[1]
        if mon is not None and stop:
            mon.update(_observed(names, onames, obs, part[:, :stop], grid[a + 1 : a + 1 + stop]))
        xs.append(part[:, :stop])
        if stop < part.shape[1]:
            diverged_at = float(grid[a + 1 + stop])
            break
        prog.update(float(grid[b]))
    xs = np.hstack(xs)
    grid = grid[: xs.shape[1]]
    step_k = every // fine  # every step_k-th point of the grid is kept
    xs, grid = xs[:, ::step_k], grid[::step_k]
    values = np.array(obs.map(xs.shape[1])(xs))
    states = _state_columns(names, xs)
    states.pop("t", None)  # the clock state of an r1(t) reference is the time grid itself
    cols = {"t": grid} | states | {k: values[i] for i, k in enumerate(onames)}
    stats = LoopStats(len(grid), every, diverged=diverged_at is not None, diverged_at=diverged_at, why=why)
    return trajectory(design, "continuous", cols, stats=stats, every=every,
                      every_sample=mon.result() if mon is not None else None)  # fmt: skip


def _observed(names: list[str], onames: list[str], obs: ca.Function, xs: np.ndarray,
              grid: np.ndarray) -> dict[str, np.ndarray]:  # fmt: skip
    """The columns of a chunk of the continuous run (states and observables) on its grid."""
    values = np.array(obs.map(xs.shape[1])(xs))
    states = _state_columns(names, xs)
    states.pop("t", None)
    return {"t": grid} | states | {k: values[i] for i, k in enumerate(onames)}


def _tracking(design: Design) -> bool:
    return design.spec.reference.kind != "none"


def tracking_of(design: Design) -> bool:
    """Does the design track a reference (its runs' errors are x - r), rather than regulate?"""
    return _tracking(design)


def units_of(design: Design) -> tuple[str, str, str]:
    """The units of a design's runs: position, velocity, control."""
    return _units(design)


_V_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _v_function(design: Design) -> tuple[ca.Function, list[ca.SX]]:
    """V of a design as a Function of its symbols, built once per design (campaigns run many loops)."""
    if design not in _V_FUNCTIONS:
        V = design.numeric(design.expand(design.lyapunov.V))
        inputs = ca.symvar(V)
        _V_FUNCTIONS[design] = (ca.Function("V", inputs, [V]), inputs)
    return _V_FUNCTIONS[design]


def symbol_columns(inputs: list[ca.SX], cols: dict[str, np.ndarray], step: Step | None) -> list[np.ndarray]:
    """The column each scalar symbol of a design is sampled in: a plant column, a controller state of
    the loop (``xc_<name>``), the velocity reference held as a deviation, or the clock."""
    data = []
    for v in inputs:
        name = column(v.name())
        if step is not None and name in ("r1", "r2") and step.r1_tracked:
            data.append(cols[name])
        elif name in cols:
            data.append(cols[name])
        elif state_column(name) in cols:
            data.append(cols[state_column(name)])
        elif step is not None and name == "r2" and state_column("r2_dev") in cols:
            data.append(step.r2_offset + cols[state_column("r2_dev")])
        else:
            data.append(cols[name])
    return data


_REFERENCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _reference_function(design: Design) -> ca.Function:
    """r1(t), r2(t) of an expression reference as one Function of the clock, built once per design."""
    if design not in _REFERENCES:
        r = [design.expand(design.definition(k).placeholder) for k in ("r1", "r2")]
        _REFERENCES[design] = ca.Function("ref", [design.symbols.element("t").sx], [design.numeric(ca.vertcat(*r))])
    return _REFERENCES[design]


def _plant_columns(design: Design, step: Step, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The loop's raw columns in the plant's units: the command in u's unit, r1 and r2 in x1's (no V)."""
    target = design.spec.target
    cols = {column(k): v for k, v in raw.items() if k != "u_cmd" and not k.startswith("u_cmd_")}
    cpu, per_dac = step.counts_per_unit, step.u_per_dac
    for k in list(cols):
        if k == "u_unsat" or k.startswith("u_unsat_"):
            cols[k] = cols[k] * per_dac  # DAC counts -> the plant's unit of u
    if "r1" in cols and step.r1_tracked:
        cols["r1"] = cols["r1"] / cpu  # integer counts plus a fraction; r2 (offset + r2_dev) is in x1's unit already
    if not step.r1_tracked:
        cols.pop("r1", None)
        cols.pop("r2", None)
        if state_column("r1") in cols:  # a step's generator states: r1 is a state of the Function
            cols["r1"] = cols[state_column("r1")]
            if state_column("r2_dev") in cols:
                cols["r2"] = step.r2_offset + cols[state_column("r2_dev")]
            else:
                cols["r2"] = cols[state_column("r2")]
        for i in range(step.ny if state_column("r1[1]") in cols else 0):  # one generator per axis
            for r in ("r1", "r2"):
                cols[column(f"{r}[{i + 1}]")] = cols[state_column(f"{r}[{i + 1}]")]
    if target is not None and design.spec.reference.kind == "expression":
        fr = _reference_function(design)
        rv = np.array(fr.map(len(cols["t"]))(cols["t"].reshape(1, -1)))
        m = fr.numel_out(0) // 2  # one r1(t) per axis for several
        for k, name in enumerate(("r1", "r2")):
            for i in range(m):
                cols[name if m == 1 else f"{name}_{i + 1}"] = rv[k * m + i]
    return cols


def _loop_columns(design: Design, step: Step, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The loop's columns in the plant's units, plus V from the sampled states."""
    cols = _plant_columns(design, step, raw)
    fun, inputs = _v_function(design)
    data = symbol_columns(inputs, cols, step)
    n = len(cols["t"])
    cols["V"] = np.array(fun.map(n)(*[np.asarray(d).reshape(1, -1) for d in data])).ravel()
    return cols


def monitor(design: Design, every: int = 1) -> SampleMonitor:
    """A :class:`~adaptive_of.sim.requirements.SampleMonitor` of the requirements a design's runs are held to."""
    spec = design.spec
    wanted, _, _ = requirements.asked_of(spec)
    t = spec.target
    return SampleMonitor(wanted, t.counts_per_position_unit if t else 1.0, (t.u_low, t.u_max) if t else None, every)


def loop_trajectory(design: Design, step: Step, mode: str, raw: dict[str, np.ndarray], stats: LoopStats,
                    every_sample: Measures | None = None) -> Trajectory:  # fmt: skip
    """A run of the quantised loop (the C one or its twin) from its raw columns and its statistics."""
    cols = _loop_columns(design, step, raw)
    return trajectory(design, mode, cols, step, stats=stats.scaled(step.u_per_dac), every=stats.every,
                      every_sample=every_sample)  # fmt: skip


def discrete(design: Design, t_end: float, every: int | None = None, fixed: FixedStep | None = None,
             measure: bool = False) -> Trajectory:  # fmt: skip
    """The generated step's Python twin at the target rate, with encoder, DAC and the RK4 plant.

    ``every``: a row every that many samples (1: every sample); None: about :data:`loop.MAX_ROWS` rows.
    ``fixed``: the fixed-point step's twin instead of the floating-point one.
    ``measure``: the requirements measured on every sample (``Trajectory.every_sample``).
    """
    spec = design.spec
    step = build_step(design) if fixed is None else fixed.step
    check_t_end(t_end, spec.target.rate_hz)
    model = plants.get(spec.plant_class).model(spec)
    prog = Progress(f"simulate {spec.name} discrete", t_end, t_end * spec.target.rate_hz * 1e-4)
    ctl = loop.DesignController(step, fixed=fixed)
    mon = monitor(design) if measure else None
    sink = (lambda raw: mon.update(_plant_columns(design, step, raw))) if mon is not None else None
    raw, stats = loop.run(ctl, model, spec, t_end, every=every, progress=prog.update,
                          deadline=time.monotonic() + time_budget(t_end), sink=sink)  # fmt: skip
    if stats.why:
        stats = replace(stats, why=f"the run's time budget of {time_budget(t_end):g} s ran out")
    return loop_trajectory(design, step, "discrete", raw, stats, mon.result() if mon is not None else None)


def c_program(design: Design, real: str = "double", program: str = "loop", fixed: FixedStep | None = None) -> Path:
    """The built C target loop (or ``program="batch"``: the Monte Carlo batch) of a design, compiled once and cached.

    ``fixed``: the loop around that fixed-point step (``real`` is then its word, ``q31``).
    """
    spec = design.spec
    model = plants.get(spec.plant_class).model(spec)
    if fixed is not None:
        return build_loop(generate_fixed(fixed, spec, model), program=program)
    step = build_step(design)
    return build_loop(generate(step, spec, real, model), program=program)


def run_c(exe: Path, t_end: float, every: int, *args: str) -> tuple[dict[str, np.ndarray], LoopStats]:
    """Run a built C loop; its CSV columns (read from a file, not held as text) and its stats.

    Raises
    ------
    AdaptiveOfError
        When the loop fails, or does not finish within :func:`time_budget` of ``t_end``.
    """
    with tempfile.TemporaryFile("w+") as out:
        try:
            res = subprocess.run(
                [str(exe), "--t-end", repr(float(t_end)), "--every", str(every), "--stats", *args],
                stdout=out,
                stderr=subprocess.PIPE,
                text=True,
                timeout=time_budget(t_end),
            )
        except subprocess.TimeoutExpired:
            raise AdaptiveOfError(f"the C loop {exe.name} did not finish within its time budget of "
                                  f"{time_budget(t_end):g} s (--t-end {t_end:g})") from None  # fmt: skip
        if res.returncode != 0:
            raise AdaptiveOfError(f"the C loop {exe.name} failed ({exit_status(res.returncode)}): "
                                  f"{res.stderr.strip() or 'no message'}")  # fmt: skip
        out.seek(0)
        names = out.readline().strip().split(",")
        data = np.loadtxt(out, delimiter=",", ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}, LoopStats.from_c(res.stderr)


def exit_status(code: int) -> str:
    """A process's exit status in words: ``exit 2``, or the signal that killed it (``killed by SIGSEGV``)."""
    import signal

    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit {code}"


#: Rows of the C loop's binary output read (and measured) at a time when every sample is measured.
CHUNK_ROWS = 1 << 15


def run_c_measured(exe: Path, t_end: float, every: int, sink: Callable[[dict[str, np.ndarray]], None],
                   *args: str) -> tuple[dict[str, np.ndarray], LoopStats]:  # fmt: skip
    """Run a built C loop on every sample (``--binary --every 1``), each chunk of rows to ``sink`` as it comes,
    keeping one row every ``every`` samples (those of ``run_c(exe, t_end, every)``): memory does not grow
    with the run."""
    import threading

    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([str(exe), "--t-end", repr(float(t_end)), "--every", "1", "--stats", "--binary",
                                 *args], stdout=subprocess.PIPE, stderr=err)  # fmt: skip
        killed = threading.Event()

        def stop() -> None:
            killed.set()
            proc.kill()

        timer = threading.Timer(time_budget(t_end), stop)  # the loop's time budget, as run_c's
        timer.start()
        try:
            names = proc.stdout.readline().decode().strip().split(",")
            width = len(names) * 8
            kept, k = [], 0
            while True:
                block = proc.stdout.read(CHUNK_ROWS * width)
                if not block:
                    break
                data = np.frombuffer(block[: len(block) - len(block) % width], dtype=np.float64).reshape(-1, len(names))
                sink({n: data[:, i] for i, n in enumerate(names)})
                first = (-k) % every  # the first index of this chunk that is a multiple of every
                kept.append(data[first::every].copy())
                k += len(data)
        finally:
            proc.stdout.close()
            rc = proc.wait()
            timer.cancel()
        err.seek(0)
        text = err.read()
    if killed.is_set():
        raise AdaptiveOfError(
            f"the C loop {Path(exe).name} did not finish within its time budget of "
            f"{time_budget(t_end):g} s (--t-end {t_end:g})"
        )
    if rc != 0:
        raise AdaptiveOfError(f"the C loop {Path(exe).name} failed ({exit_status(rc)}): {text.strip() or 'no message'}")
    data = np.vstack(kept) if kept else np.zeros((0, len(names)))
    stats = LoopStats.from_c(text)
    return {n: data[:, i] for i, n in enumerate(names)}, replace(stats, every=every)


def c_loop(design: Design, t_end: float, every: int | None = None, fixed: FixedStep | None = None,
           measure: bool = False) -> Trajectory:  # fmt: skip
    """Generate the C, build the package's target loop around it (cached), run it and read its CSV.

    ``every``: a row every that many samples (1: every sample); None: about :data:`loop.MAX_ROWS` rows.
    ``fixed``: the loop of that fixed-point step. ``measure``: the requirements measured on every sample
    (``Trajectory.every_sample``), the rows streamed.
    """
    spec = design.spec
    step = build_step(design) if fixed is None else fixed.step
    check_t_end(t_end, spec.target.rate_hz)
    real = spec.target.real if spec.target.real in ("double", "float") else "double"
    exe = c_program(design, real, fixed=fixed)
    every = every or loop.decimation(t_end, spec.target.rate_hz)
    if not measure:
        raw, stats = run_c(exe, t_end, every)
        return loop_trajectory(design, step, "c", raw, stats)
    return measured_c_run(design, step, exe, t_end, every)


def measured_c_run(design: Design, step: Step, exe: Path, t_end: float, every: int, *args: str) -> Trajectory:
    """A run of a built C loop (``args``: its options, ``--p`` ...) with its requirements measured on every sample
    (``Trajectory.every_sample``) and one row kept every ``every`` samples."""
    mon = monitor(design)
    raw, stats = run_c_measured(exe, t_end, every, lambda raw: mon.update(_plant_columns(design, step, raw)), *args)
    return loop_trajectory(design, step, "c", raw, stats, mon.result())


def simulate(
    design: Design,
    mode: str,
    t_end: float,
    every: int | None = None,
    fixed: FixedStep | None = None,
    measure: bool = False,
) -> Trajectory:
    """Run one mode (``continuous``, ``discrete`` or ``c``) of a design.

    ``every`` (the loop modes only): a row every that many samples, 1 for every sample (the MCU
    replay needs them all, whatever the rate); None: decimated to about :data:`loop.MAX_ROWS`
    rows, so that memory does not grow with t_end. ``fixed`` (the loop modes only): run that
    fixed-point step (:func:`adaptive_of.codegen.fixed_step.plan`); without it the loops run the
    floating-point step (the C loop in ``[target] real`` when that is ``float``, else in double),
    which is what the studies of the design (envelope, certificate) analyse. ``measure``: the
    requirements measured on every sample as the run goes (``Trajectory.every_sample``), whatever
    rows it keeps.

    Raises
    ------
    SpecError
        For a bad t_end, or a loop mode on a spec without [target].
    ValueError
        For an ``every`` below 1, or one given to the continuous mode.
    """
    if every is not None and (isinstance(every, bool) or not isinstance(every, int) or every < 1):
        raise ValueError(f"every must be a whole number of samples >= 1, got {every!r}")
    if mode == "continuous":
        if every is not None:
            raise ValueError("every is a number of samples of a loop mode; the continuous mode has none")
        return continuous(design, t_end, measure=measure)
    if mode in ("discrete", "c") and design.spec.target is None:
        raise SpecError(f"mode {mode} simulates the embedded target: the spec needs a [target] table",
                        design.spec.source, "target")  # fmt: skip
    if mode == "discrete":
        return discrete(design, t_end, every, fixed, measure)
    if mode == "c":
        return c_loop(design, t_end, every, fixed, measure)
    raise SpecError(f"unknown mode {mode!r}; modes: {', '.join(MODES)}")
