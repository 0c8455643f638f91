"""Closed-loop simulation: continuous (CVODES on the proven field), discrete (the Python twin), c (codegen/)."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import loop
from .codegen import generate
from .design import Design
from .discrete import Step, build_step, initial_value
from .errors import AdaptiveOfError, SpecError
from .roles import Role

MODES = ("continuous", "discrete", "c")
REPO_CODEGEN = Path(__file__).resolve().parents[1] / "codegen"


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One simulated run: named columns sampled on ``t``, and what they are measured against."""

    design: str
    mode: str
    columns: dict[str, np.ndarray]
    truth: dict[str, float]
    u_max: float | None
    tracking: bool
    units: tuple[str, str, str]  # position, velocity, control


class Progress:
    """A text progress bar on stderr for runs longer than a few seconds."""

    def __init__(self, label: str, total: float, expected_seconds: float):
        self.label, self.total = label, total
        self.show = expected_seconds > 2.0
        self.last = -1
        self.tty = sys.stderr.isatty()

    def update(self, done: float) -> None:
        if not self.show:
            return
        pct = int(100 * done / self.total) if self.total else 100
        step = 2 if self.tty else 10
        if pct // step == self.last // step and pct != 100:
            return
        self.last = pct
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        end = "\r" if self.tty and pct < 100 else "\n"
        print(f"{self.label} [{bar}] {pct:3d}%", end=end, file=sys.stderr, flush=True)


def _numbers(design: Design) -> tuple[list[ca.SX], list[ca.SX]]:
    """Known parameters -> their values, unknown parameters -> the spec's true values."""
    syms, vals = [], []
    for s in design.symbols.elements():
        if s.role is Role.KNOWN_PARAMETER:
            syms.append(s.sx)
            vals.append(ca.SX(design.values[s.name]))
        elif s.role is Role.UNKNOWN_PARAMETER:
            true = _true_value(design, s.name)
            syms.append(s.sx)
            vals.append(ca.SX(true))
    return syms, vals


def _true_value(design: Design, name: str) -> float:
    spec = design.spec
    for key, value in spec.unknowns.items():
        for u in value if isinstance(value, tuple) else (value,):
            if u.name == name:
                if u.true is None:
                    raise SpecError(f"simulation needs the true value of {name}", spec.source, f"unknowns.{key}.true")
                return u.true
    raise KeyError(name)


def _units(design: Design) -> tuple[str, str, str]:
    if design.spec.target is not None:
        return "counts", "counts/s", "counts"
    return "-", "1/s", "-"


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
    syms, vals = _numbers(design)
    out = {}
    for i, (_, _, true) in enumerate(_estimates(design)):
        value = ca.substitute([design.expand(true)], syms, vals)[0]
        free = ca.symvar(value)  # estimate - tilde does not depend on them; CasADi does not cancel
        out[f"est_{i + 1}"] = float(ca.Function("truth", free, [value])(*[0.0] * len(free)))
    return out


def _state_columns(names: list[str], xs: np.ndarray) -> dict[str, np.ndarray]:
    cols = {}
    for i, n in enumerate(names):
        key = n.replace("[", "_").replace("]", "")
        cols[key] = xs[i]
    return cols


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


def continuous(design: Design, t_end: float, dt_out: float | None = None) -> Trajectory:
    r"""Integrate the closed loop (plant with the true parameters, filters, laws, reference).

    CVODES (BDF, Newton) at reltol = abstol = 1e-10 on the very field the proof used. With a
    [target], the plant sees the command saturated at u_max, as the hardware would.
    """
    spec = design.spec
    if t_end <= 0 or not math.isfinite(t_end):
        raise SpecError(f"--t-end must be a positive number of seconds, got {t_end!r}")
    names = [n for n, _ in design.field]
    X = ca.vertcat(*[design.symbols.element(n).sx for n in names])
    u_ph = design.definition("u").placeholder
    field = []
    for _, e in design.field:
        if spec.target is not None:
            e = ca.substitute([e], [u_ph], [ca.fmin(ca.fmax(u_ph, -spec.target.u_max), spec.target.u_max)])[0]
        field.append(design.expand(e))
    syms, vals = _numbers(design)
    F = ca.substitute([ca.vertcat(*field)], syms, vals)[0]
    dt_out = dt_out or (1.0 / spec.target.rate_hz if spec.target else 0.01)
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
    integ = ca.integrator("closed_loop", "cvodes", {"x": X, "ode": F}, 0.0, grid[1:], opts)
    prog = Progress(f"simulate {spec.name} continuous", 1.0, t_end / 50.0)
    prog.update(0.0)
    xs = np.hstack([np.array(x0).reshape(-1, 1), np.array(integ(x0=x0)["xf"])])
    prog.update(1.0)
    onames, oexpr = observables(design)
    obs = ca.Function("observe", [X], [ca.substitute([oexpr], syms, vals)[0]])
    values = np.array(obs.map(xs.shape[1])(xs))
    states = _state_columns(names, xs)
    states.pop("t", None)  # the clock state of an r1(t) reference is the time grid itself
    cols = {"t": grid} | states | {k: values[i] for i, k in enumerate(onames)}
    u_max = spec.target.u_max if spec.target else None
    return Trajectory(
        spec.name, "continuous", _ordered(design, cols), _truth(design), u_max, _tracking(design), _units(design)
    )


def _tracking(design: Design) -> bool:
    return design.spec.reference.kind != "none"


def _loop_columns(design: Design, step: Step, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The loop's columns plus V, evaluated from the sampled plant and controller states."""
    V = design.expand(design.lyapunov.V)
    syms, vals = _numbers(design)
    V = ca.substitute([V], syms, vals)[0]
    inputs, data = [], []
    for v in ca.symvar(V):
        name = v.name()
        inputs.append(v)
        if name in ("x1", "x2", "r1"):
            data.append(raw[name])
        elif name == "r2":
            data.append(step.r2_offset + raw["xc_r2_dev"])
        else:
            data.append(raw[f"xc_{name}"])
    fun = ca.Function("V", inputs, [V])
    n = len(raw["t"])
    cols = {k: v for k, v in raw.items() if k not in ("u_cmd",)}
    cols["u"] = raw["u"]
    cols["V"] = np.array(fun.map(n)(*[d.reshape(1, -1) for d in data])).ravel()
    return cols


def discrete(design: Design, t_end: float) -> Trajectory:
    """The generated step's Python twin at the target rate, with encoder, DAC and RK4 plant."""
    spec = design.spec
    step = build_step(design)
    if spec.plant_class != "rotor_friction":
        raise SpecError("discrete and c modes simulate the rotor_friction plant of the target loop", spec.source)
    prog = Progress(f"simulate {spec.name} discrete", t_end, t_end * spec.target.rate_hz * 6e-5)
    raw = loop.run(step, spec, t_end, progress=prog.update)
    cols = _loop_columns(design, step, raw)
    return Trajectory(
        spec.name,
        "discrete",
        _ordered(design, cols),
        _truth(design),
        spec.target.u_max,
        _tracking(design),
        _units(design),
    )


def codegen_dir() -> Path:
    """The hand-written target loop: ./codegen of a checkout, else the one beside the package."""
    for candidate in (Path.cwd() / "codegen", REPO_CODEGEN):
        if (candidate / "loop.c").is_file() and (candidate / "Makefile").is_file():
            return candidate
    raise AdaptiveOfError("mode c needs the codegen/ folder of an adaptive-of checkout (run from the checkout)")


def c_loop(design: Design, t_end: float) -> Trajectory:
    """Generate the C, build codegen/ with make, run it and read its CSV."""
    spec = design.spec
    step = build_step(design)
    if spec.plant_class != "rotor_friction":
        raise SpecError("discrete and c modes simulate the rotor_friction plant of the target loop", spec.source)
    if shutil.which("make") is None or shutil.which("gcc") is None and shutil.which("cc") is None:
        raise AdaptiveOfError("mode c needs make and a C compiler")
    src = codegen_dir()
    with tempfile.TemporaryDirectory() as tmp:
        gen = Path(tmp) / "generated"
        g = generate(step, spec, "double")
        (gen / g.folder).mkdir(parents=True)
        for name, text in g.files.items():
            (gen / g.folder / name).write_text(text)
        build = Path(tmp) / "build"
        res = subprocess.run(
            [
                "make",
                "-C",
                str(src),
                f"DESIGN={spec.name}",
                f"GEN={gen}",
                f"BUILD={build}",
                f"{build}/{spec.name}_loop",
            ],
            capture_output=True,
            text=True,
        )
        if res.returncode != 0:
            raise AdaptiveOfError(f"building the C loop failed: {res.stderr.strip().splitlines()[-1:]}")
        run = subprocess.run([str(build / f"{spec.name}_loop"), "--t-end", repr(t_end)], capture_output=True, text=True)
        if run.returncode != 0:
            raise AdaptiveOfError(f"the C loop failed: {run.stderr.strip()}")
    lines = run.stdout.splitlines()
    header = lines[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    raw = {name: data[:, i] for i, name in enumerate(header)}
    cols = _loop_columns(design, step, raw)
    return Trajectory(
        spec.name, "c", _ordered(design, cols), _truth(design), spec.target.u_max, _tracking(design), _units(design)
    )


def simulate(design: Design, mode: str, t_end: float) -> Trajectory:
    """Run one mode."""
    if mode == "continuous":
        return continuous(design, t_end)
    if mode == "discrete":
        return discrete(design, t_end)
    if mode == "c":
        return c_loop(design, t_end)
    raise ValueError(mode)


def to_csv(traj: Trajectory) -> str:
    """trajectory.csv: a header row, then one row per sample."""
    names = list(traj.columns)
    data = np.column_stack([traj.columns[n] for n in names])
    lines = [",".join(names)]
    lines += [",".join(f"{v:.17g}" for v in row) for row in data]
    return "\n".join(lines) + "\n"
