"""Closed-loop simulation: continuous (CVODES on the proven field), discrete (the Python twin), c (codegen/)."""

from __future__ import annotations

import io
import math
import re
import subprocess
import sys
import tempfile
import time
import weakref
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import loop, plants
from .build import build_loop
from .codegen import generate
from .constants import numeric
from .design import Design
from .discrete import Step, build_step, initial_value
from .errors import AdaptiveOfError, SpecError
from .roles import Role
from .spec import Spec, true_value

MODES = ("continuous", "discrete", "c")
MAX_T_END = 1e6  # seconds; with decimation a run's memory does not grow with t_end


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One simulated run: named columns (numpy arrays) sampled on ``t``, and what they are measured against.

    ``t["x1"]`` is a column; :meth:`to_csv`, :meth:`summary` and :meth:`plot` give the files a
    run writes. ``stats`` holds full-rate figures of the quantised loop (peak command,
    saturated samples, divergence) where rows were decimated (``every`` > 1).
    """

    design: str
    mode: str
    columns: dict[str, np.ndarray]
    truth: dict[str, float]
    u_max: float | None
    tracking: bool
    units: tuple[str, str, str]  # position, velocity, control
    spec: Spec | None = None
    stats: dict[str, float | int | bool | None] | None = None
    every: int = 1
    unproven: bool = False
    counts_per_unit: float = 1.0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def to_csv(self) -> str:
        """trajectory.csv: a header row, then one row per (kept) sample."""
        return to_csv(self)

    def summary(self) -> dict:
        """summary.json of the run (peaks, settling, estimates, claims)."""
        from .summary import summarize

        return summarize(self)

    def plot(self) -> dict:
        """The run's figures, by file name (matplotlib Figures, no pyplot state)."""
        from . import plots

        return plots.figures(self)

    def _repr_markdown_(self) -> str:
        s = self.summary()
        lines = [f"**{self.design}** ({self.mode}{', UNPROVEN' if self.unproven else ''}): "
                 f"{s['samples']} samples to t = {s['t_end']:g} s, peak |u| {s['peak_abs_u']:.6g}", "",
                 "| claim | holds | value |", "|---|---|---|"]  # fmt: skip
        lines += [f"| {c['claim']} | {'yes' if c['holds'] else 'NO'} | {c['value']} |" for c in s["claims"]]
        return "\n".join(lines)


class Progress:
    """Progress of a stage on stderr: a bar on a terminal, else one line when the stage ends.

    Shown only for stages expected to take more than about two seconds.
    """

    def __init__(self, label: str, total: float, expected_seconds: float, unit: str = "s"):
        self.label, self.total, self.unit = label, total, unit
        self.show = expected_seconds > 2.0
        self.last = -1
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def update(self, done: float) -> None:
        if not self.show:
            return
        pct = int(100 * done / self.total) if self.total else 100
        if not self.tty:
            if pct >= 100 and self.last < 100:
                took = time.perf_counter() - self.t0
                print(f"{self.label}: {self.total:g} {self.unit} done in {took:.1f} s", file=sys.stderr, flush=True)
            self.last = pct
            return
        if pct // 2 == self.last // 2 and pct != 100:
            return
        self.last = pct
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        end = "\r" if pct < 100 else "\n"
        print(f"{self.label} [{bar}] {pct:3d}% ({done:.4g}/{self.total:g} {self.unit})", end=end, file=sys.stderr,
              flush=True)  # fmt: skip


def _numbers(design: Design) -> tuple[list[ca.SX], list[ca.SX]]:
    """Known parameters -> their values, unknown parameters -> the spec's true values."""
    syms, vals = [], []
    for s in design.symbols.elements():
        if s.role is Role.KNOWN_PARAMETER:
            syms.append(s.sx)
            vals.append(ca.SX(design.values[s.name]))
        elif s.role is Role.UNKNOWN_PARAMETER:
            syms.append(s.sx)
            vals.append(ca.SX(true_value(design.spec, s.name)))
    return syms, vals


def _subs_numbers(design: Design, expr: ca.SX) -> ca.SX:
    """Parameters by their numbers (unknowns by their true values) and exact constants rounded."""
    syms, vals = _numbers(design)
    return numeric(ca.substitute([expr], syms, vals)[0])


def _units(design: Design) -> tuple[str, str, str]:
    t = design.spec.target
    if t is None:
        return "-", "1/s", "-"
    pos = t.position_unit
    return pos, f"{pos}/s", "counts" if pos == "counts" else "plant unit"


def _estimates(design: Design) -> list[tuple[str, ca.SX, ca.SX]]:
    """(label, estimate, true value) of each scalar parameter estimate."""
    tildes = {d.name: d for d in design.definitions if d.kind == "analysis" and "tilde" in d.name}
    out = []
    for claim in design.estimates:
        if claim.estimate.numel() != 1:
            continue
        tilde = tildes[claim.label.replace("theta_", "theta_tilde_").replace("phi_", "phi_tilde_")]
        out.append((claim.label, claim.estimate, claim.estimate - tilde.placeholder))
    return out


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
    ests = _estimates(design)
    for label, est, _ in ests:
        add(f"est_{ests.index((label, est, _)) + 1}", est)
    for d in design.definitions:
        if d.kind == "beta":
            add(d.name, d.placeholder)
    for n in ("r1", "r2"):
        if design.symbols.has_element(n):
            add(n, design.symbols.element(n).sx)
        elif any(d.name == n for d in design.definitions):
            add(n, design.definition(n).placeholder)
    for d in design.definitions:
        if d.name.startswith("W_tilde"):
            add(d.name, d.placeholder)
    add("V", design.lyapunov.V)
    return names, ca.vertcat(*exprs)


def _truth(design: Design) -> dict[str, float]:
    out = {}
    for i, (_, _, true) in enumerate(_estimates(design)):
        value = _subs_numbers(design, design.expand(true))
        free = ca.symvar(value)  # estimate - tilde does not depend on them; CasADi does not cancel
        out[f"est_{i + 1}"] = float(ca.Function("truth", free, [value])(*[0.0] * len(free)))
    return out


def _column(name: str) -> str:
    """A column name for a symbol element: ``x1[2]`` -> ``x1_2``."""
    return name.replace("[", "_").replace("]", "")


def _state_columns(names: list[str], xs: np.ndarray) -> dict[str, np.ndarray]:
    return {_column(n): xs[i] for i, n in enumerate(names)}


def _ordered(design: Design, cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """t, x1.., x2.., u.., est.., theta_hat.., beta.., r1, r2 first; the rest after."""
    first = ["t"]
    first += [k for k in cols if k == "x1" or k.startswith("x1_")]
    first += [k for k in cols if k == "x2" or k.startswith("x2_")]
    first += [k for k in cols if k == "u" or k.startswith("u_")]
    first += sorted((k for k in cols if k.startswith("est_")), key=lambda k: int(k.split("_")[1]))
    first += [k for k in cols if k.startswith(("theta_hat_", "phi_hat_"))]
    first += [k for k in cols if k.startswith("beta_")]
    first += [k for k in ("r1", "r2") if k in cols]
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


def _trajectory(design: Design, mode: str, cols: dict[str, np.ndarray], **extra: object) -> Trajectory:
    spec = design.spec
    t = spec.target
    return Trajectory(
        spec.name,
        mode,
        _ordered(design, cols),
        _truth(design),
        t.u_max if t else None,
        _tracking(design),
        _units(design),
        spec=spec,
        counts_per_unit=t.counts_per_position_unit if t else 1.0,
        **extra,
    )


def continuous(design: Design, t_end: float, dt_out: float | None = None) -> Trajectory:
    r"""Integrate the closed loop (plant with the true parameters, filters, laws, reference).

    CVODES (BDF, Newton) at reltol = abstol = 1e-10 on the very field the proof used. With a
    [target], the plant sees the command saturated at u_max, as the hardware would. The run
    is integrated in chunks (progress in the integration time); a state beyond 1e12 or a
    failing integrator ends it early, marked diverged. Long runs keep about
    ``loop.MAX_ROWS`` output points.
    """
    spec = design.spec
    check_t_end(t_end)
    names = [n for n, _ in design.field]
    X = ca.vertcat(*[design.symbols.element(n).sx for n in names])
    u_ph = design.definition("u").placeholder
    field = []
    for _, e in design.field:
        if spec.target is not None:
            e = ca.substitute([e], [u_ph], [ca.fmin(ca.fmax(u_ph, -spec.target.u_max), spec.target.u_max)])[0]
        field.append(design.expand(e))
    F = _subs_numbers(design, ca.vertcat(*field))
    dt_out = dt_out or (1.0 / spec.target.rate_hz if spec.target else 0.01)
    every = max(1, math.ceil(t_end / dt_out / loop.MAX_ROWS))
    dt_out *= every
    n = int(round(t_end / dt_out))
    grid = np.linspace(0.0, n * dt_out, n + 1)
    x0 = []
    for name in names:
        sym = design.symbols.element(name)
        if sym.role in (Role.MEASURED, Role.UNMEASURED) and sym.group != "t":
            value = spec.initial[sym.group]
            x0.append(float(value[int(name[name.index("[") + 1 : -1]) - 1]) if isinstance(value, tuple) else value)
        else:
            x0.append(initial_value(design, name))
    opts = {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": 1000000}
    chunks = max(1, min(50, n))
    bounds = np.linspace(0, n, chunks + 1).astype(int)
    prog = Progress(f"simulate {spec.name} continuous", float(grid[-1]), t_end / 50.0)
    xs = [np.array(x0, dtype=float).reshape(-1, 1)]
    diverged_at = None
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        integ = ca.integrator("closed_loop", "cvodes", {"x": X, "ode": F}, float(grid[a]), grid[a + 1 : b + 1], opts)
        try:
            part = np.array(integ(x0=xs[-1][:, -1])["xf"])
        except RuntimeError:  # CVODES gave up: the run diverged (finite-time escape or stiffness blow-up)
            diverged_at = float(grid[a])
            break
        bad = ~np.all(np.isfinite(part) & (np.abs(part) <= loop.DIVERGED), axis=0)
        if np.any(bad):
            k = int(np.argmax(bad))
            xs.append(part[:, :k])
            diverged_at = float(grid[a + 1 + k])
            break
        xs.append(part)
        prog.update(float(grid[b]))
    xs = np.hstack(xs)
    grid = grid[: xs.shape[1]]
    onames, oexpr = observables(design)
    obs = ca.Function("observe", [X], [_subs_numbers(design, oexpr)])
    values = np.array(obs.map(xs.shape[1])(xs))
    states = _state_columns(names, xs)
    states.pop("t", None)  # the clock state of an r1(t) reference is the time grid itself
    cols = {"t": grid} | states | {k: values[i] for i, k in enumerate(onames)}
    stats = {"diverged": diverged_at is not None, "diverged_at": diverged_at, "every": every}
    return _trajectory(design, "continuous", cols, stats=stats, every=every)


def _tracking(design: Design) -> bool:
    return design.spec.reference.kind != "none"


_V_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _v_function(design: Design) -> tuple[ca.Function, list[ca.SX]]:
    """V of a design as a Function of its symbols, built once per design (campaigns run many loops)."""
    if design not in _V_FUNCTIONS:
        V = _subs_numbers(design, design.expand(design.lyapunov.V))
        inputs = ca.symvar(V)
        _V_FUNCTIONS[design] = (ca.Function("V", inputs, [V]), inputs)
    return _V_FUNCTIONS[design]


def _loop_columns(design: Design, step: Step, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The loop's columns in the plant's units, plus theta_hat and V from the sampled states."""
    target = design.spec.target
    cols = {_column(k): v for k, v in raw.items() if k != "u_cmd" and not k.startswith("u_cmd_")}
    cpu, per_dac = step.counts_per_unit, step.u_per_dac
    for k in list(cols):
        if k == "u_unsat" or k.startswith("u_unsat_"):
            cols[k] = cols[k] * per_dac  # DAC counts -> the plant's unit of u
    if "r1" in cols:
        cols["r1"] = cols["r1"] / cpu if step.r1_tracked else cols["r1"]
        cols["r2"] = cols["r2"] / cpu if step.r1_tracked else cols["r2"]
    if not step.r1_tracked:
        cols.pop("r1", None)
        cols.pop("r2", None)
    for k in list(cols):
        if k.startswith("xc_theta_hat_") or k.startswith("xc_phi_hat_"):
            cols[k[3:]] = cols[k]
    fun, inputs = _v_function(design)
    data = []
    for v in inputs:
        name = _column(v.name())
        if name in ("r1", "r2") and step.r1_tracked:
            data.append(cols[name])
        elif name in cols and not name.startswith(("theta_hat", "phi_hat")):
            data.append(cols[name])
        elif f"xc_{name}" in cols:
            data.append(cols[f"xc_{name}"])
        elif name == "r2" and "xc_r2_dev" in cols:
            data.append(step.r2_offset + cols["xc_r2_dev"])
        elif name == "t" and "t" in cols:
            data.append(cols["t"])
        else:
            data.append(cols[name])
    n = len(cols["t"])
    cols["V"] = np.array(fun.map(n)(*[np.asarray(d).reshape(1, -1) for d in data])).ravel()
    if target is not None and design.spec.reference.kind == "expression":
        r = [design.expand(design.definition(k).placeholder) for k in ("r1", "r2")]
        fr = ca.Function("ref", [design.symbols.element("t").sx], [_subs_numbers(design, ca.vertcat(*r))])
        rv = np.array(fr.map(n)(cols["t"].reshape(1, -1)))
        cols["r1"], cols["r2"] = rv[0], rv[1]
    return cols


def _loop_trajectory(design: Design, step: Step, mode: str, raw: dict, stats: dict) -> Trajectory:
    cols = _loop_columns(design, step, raw)
    stats = dict(stats)
    stats["peak_abs_u"] = stats["peak_abs_u"] * step.u_per_dac
    return _trajectory(design, mode, cols, stats=stats, every=int(stats["every"]))


def discrete(design: Design, t_end: float) -> Trajectory:
    """The generated step's Python twin at the target rate, with encoder, DAC and the RK4 plant."""
    spec = design.spec
    step = build_step(design)
    check_t_end(t_end, spec.target.rate_hz)
    model = plants.get(spec.plant_class).model(spec)
    prog = Progress(f"simulate {spec.name} discrete", t_end, t_end * spec.target.rate_hz * 1e-4)
    raw, stats = loop.run(loop.DesignController(step), model, spec, t_end, progress=prog.update)
    return _loop_trajectory(design, step, "discrete", raw, stats.__dict__)


_STATS = re.compile(
    r"stats: samples (\d+), every (\d+), saturated (\d+), max \|u\| (\S+), diverged (\d), diverged_at (\S+?)[,\n]"
)


def c_program(design: Design, real: str = "double") -> Path:
    """The built C target loop of a design (generated, compiled once and cached)."""
    spec = design.spec
    step = build_step(design)
    model = plants.get(spec.plant_class).model(spec)
    return build_loop(generate(step, spec, real, model))


def run_c(exe: Path, t_end: float, every: int, *args: str) -> tuple[dict[str, np.ndarray], dict]:
    """Run a built C loop; its CSV columns (read from a file, not held as text) and its stats."""
    with tempfile.TemporaryFile("w+") as out:
        res = subprocess.run(
            [str(exe), "--t-end", repr(float(t_end)), "--every", str(every), "--stats", *args],
            stdout=out,
            stderr=subprocess.PIPE,
            text=True,
        )
        if res.returncode != 0:
            raise AdaptiveOfError(f"the C loop failed: {res.stderr.strip()}")
        out.seek(0)
        names = out.readline().strip().split(",")
        data = np.loadtxt(out, delimiter=",", ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}, loop_stats(res.stderr)


def loop_stats(stderr: str) -> dict:
    """The full-rate statistics line a C loop run with ``--stats`` prints on stderr, as a dict."""
    m = _STATS.search(stderr)
    if m is None:
        raise AdaptiveOfError(f"the C loop printed no statistics: {stderr.strip()[:200]}")
    return {
        "samples": int(m.group(1)),
        "every": int(m.group(2)),
        "saturated": int(m.group(3)),
        "peak_abs_u": float(m.group(4)),
        "diverged": m.group(5) == "1",
        "diverged_at": float(m.group(6)) if m.group(5) == "1" else None,
        **_after(stderr),
    }


def _after(stderr: str) -> dict:
    """``--stats-after S``: the largest |x2 - r2| from S seconds on, at the full rate."""
    m = re.search(r"max \|x2 - r2\| after (\S+) s (\S+?),", stderr)
    return {"stats_after_s": float(m.group(1)), "max_abs_e2_after": float(m.group(2))} if m else {}


def c_loop(design: Design, t_end: float) -> Trajectory:
    """Generate the C, build the package's target loop around it (cached), run it and read its CSV."""
    spec = design.spec
    step = build_step(design)
    check_t_end(t_end, spec.target.rate_hz)
    exe = c_program(design)
    raw, stats = run_c(exe, t_end, loop.decimation(t_end, spec.target.rate_hz))
    return _loop_trajectory(design, step, "c", raw, stats)


def simulate(design: Design, mode: str, t_end: float) -> Trajectory:
    """Run one mode (``continuous``, ``discrete`` or ``c``) of a design.

    Raises
    ------
    SpecError
        For a bad t_end, or a loop mode on a spec without [target].
    """
    if mode == "continuous":
        return continuous(design, t_end)
    if mode in ("discrete", "c") and design.spec.target is None:
        raise SpecError(f"mode {mode} simulates the embedded target: the spec needs a [target] table",
                        design.spec.source, "target")  # fmt: skip
    if mode == "discrete":
        return discrete(design, t_end)
    if mode == "c":
        return c_loop(design, t_end)
    raise SpecError(f"unknown mode {mode!r}; modes: {', '.join(MODES)}")


def to_csv(traj: Trajectory) -> str:
    """trajectory.csv: a header row, then one row per sample."""
    names = list(traj.columns)
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    data = np.column_stack([traj.columns[n] for n in names])
    for k in range(0, len(data), 4096):  # in blocks: the text of a long run is built once, not twice
        np.savetxt(buf, data[k : k + 4096], fmt="%.17g", delimiter=",")
    return buf.getvalue()
