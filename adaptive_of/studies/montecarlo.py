"""Monte Carlo campaigns on Dask: sampled plants through the compiled C loop (or a baseline), metrics, plots."""

from __future__ import annotations

import csv
import io
import math
import os
import resource
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .. import plants
from ..core import escape
from ..core.errors import AdaptiveOfError, SpecError
from ..sim import twin as loop
from ..sim.schema import LoopStats
from ..spec.model import Spec

TASKS_PER_WORKER = 4  # chunks per worker: few enough that a task's overhead is small, enough for a progress bar
TASK_S = 0.5  # a task is at least about this much work (the batch's own start and Dask's per-task cost are ~ms)
BATCH_STEPS_PER_S = 5e6  # closed-loop samples per second of the C batch, for sizing tasks (measured: 4.6e6 to 6e6)
#: The numbers of a run's record from harness/batch.c, in order (its enum; then the final estimates).
BATCH_FIELDS = ("samples", "saturated", "peak_u_counts", "stopped", "stopped_at", "bad", "bad_at", "rows", "t_last",
                "settle", "after", "final", "overshoot", "crossings", "tail_abs_e2")  # fmt: skip
MAX_RUNS = 1_000_000
MAX_VARY_PERCENT = 100.0  # below: a sampled parameter keeps the sign the design knows
TAIL_S = 1.0  # the failure score is the worst error over the last second (the rotor's tracking claim)
METRICS = ("peak_abs_u", "saturated_samples", "settling_time_s", "max_abs_e_after_settling", "final_error")


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs.

    Parameters
    ----------
    design : str, Path, Spec or Derivation
        A built-in design name, a spec path, a spec or a derivation (proved already: not derived again).
    runs : int
        Number of sampled plants.
    vary : tuple of (str, float)
        ``(name, percent)``: the true value of ``name`` (an unknown or a plant parameter) is drawn
        uniformly within +-percent % of the spec's. None: every run is the nominal plant.
    noise_counts : float
        Standard deviation of the Gaussian encoder noise, counts (rounded to whole counts).
    delay_samples : int
        The command reaches the plant this many samples late.
    controller : str
        ``design`` (the compiled C loop) or a baseline of the plant class (the Python loop).
    seed : int
        Seed of ``numpy.random.default_rng``: the same seed gives the same runs.
    t_end : float
        Simulated seconds per run.
    workers : int, optional
        Worker processes of the local Dask cluster (default: one per core).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://127.0.0.1:8786``) instead of a local cluster.
    """

    design: Any  # str | Path | Spec | Derivation
    runs: int
    vary: tuple[tuple[str, float], ...] = ()
    noise_counts: float = 0.0
    delay_samples: int = 0
    controller: str = "design"
    seed: int = 0
    t_end: float = 20.0
    workers: int | None = None
    scheduler: str | None = None


@dataclass(frozen=True)
class Campaign:
    """A finished campaign: one dict per run, the summary, the files to write (``runs.csv`` ...)."""

    spec: CampaignSpec
    runs: list[dict[str, Any]]
    summary: dict[str, Any]
    files: dict[str, str | bytes] = field(repr=False)
    context: dict[str, Any] = field(repr=False, default_factory=dict)

    def trajectory(self, index: int):  # noqa: ANN201 - a simulate.Trajectory
        """Run ``index`` again in this process (deterministic) and return its Trajectory."""
        item = next(r for r in self.runs if r["run"] == index)
        p = [float(item[f"p_{n}"]) for n in self.context["p_names"]]
        traj, _ = _one(self.context, p, int(item["noise_seed"]))
        return traj


def parse_vary(text: str) -> tuple[str, float]:
    """``KEY=P%`` (or ``KEY=P``, percent too) -> ``(KEY, P)``.

    Raises
    ------
    SpecError
        For a malformed item or a percentage outside [0, 100).
    """
    key, sep, value = text.partition("=")
    value = value.strip().removesuffix("%")
    try:
        pct = float(value)
    except ValueError:
        pct = float("nan")
    if not sep or not key.strip() or not (0.0 <= pct < MAX_VARY_PERCENT):
        raise SpecError(f"--vary {text!r}: expected KEY=P% with 0 <= P < {MAX_VARY_PERCENT:g}, e.g. b=30%")
    return key.strip(), pct


def _unknown_names(spec: Spec) -> list[str]:
    out = []
    for value in spec.unknowns.values():
        out += [u.name for u in (value if isinstance(value, tuple) else (value,))]
    return out


def sample(p_names: tuple[str, ...], p_values: tuple[float, ...], vary: tuple[tuple[str, float], ...], runs: int,
           seed: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The plants and noise seeds of a campaign.

    Parameters
    ----------
    p_names, p_values : tuple
        The plant model's parameters and their spec values.
    vary : tuple of (str, float)
        Names (in ``p_names``) and percentages.
    runs, seed : int
        How many, and the seed of ``numpy.random.default_rng``.

    Returns
    -------
    p : numpy.ndarray
        ``runs x len(p_names)``: the spec values, the varied ones times ``1 + P/100 * U(-1, 1)``
        (one uniform draw per run and varied name, in the order given).
    seeds : numpy.ndarray
        One noise seed per run (drawn after the parameters, used only with encoder noise).
    """
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1.0, 1.0, size=(runs, len(vary)))
    seeds = rng.integers(0, 2**63 - 1, size=runs, dtype=np.int64)
    p = np.tile(np.asarray(p_values, dtype=float), (runs, 1))
    for j, (name, pct) in enumerate(vary):
        i = p_names.index(name)
        p[:, i] = p_values[i] * (1.0 + pct / 100.0 * u[:, j])
    return p, seeds


# --- one run (in a worker process) --------------------------------------------------------------

_WORKER_CACHE: dict[str, Any] = {}


def _built(spec: Spec, cls: Any) -> dict[str, Any]:
    """The design, step and truth function of a spec, built once per worker process."""
    key = spec.sha256 + spec.source
    if key not in _WORKER_CACHE:
        from ..codegen.step import build_step

        design = cls.build(spec)
        _WORKER_CACHE[key] = {
            "design": design,
            "step": build_step(design),
            "truth": _truth_function(design, cls.model(spec)),
        }
    return _WORKER_CACHE[key]


def _truth_function(design: Any, model: Any) -> ca.Function:
    """What each scalar estimate should converge to, as a function of the plant model's parameters.

    The plant class's model says how each unknown of the design follows from its parameters
    (``c/b`` of the rotor's b and c, ``theta_1 = k/m`` of a user's m and k); an unknown it does
    not map keeps the spec's true value.
    """
    from ..sim.runs import estimates

    claims = estimates(design)
    exprs = [design.numeric(c.truth, model.unknowns) for c in claims]
    return ca.Function("truth", [model.p], [ca.vertcat(ca.SX.zeros(0, 1), *exprs)])


def _truth(built: dict[str, Any], p: list[float]) -> list[float]:
    return _truths(built, [p])[0]


def _truths(built: dict[str, Any], ps: list[list[float]]) -> list[list[float]]:
    """The truth of every run's parameters in one mapped call (a call per run costs ~80 us of Python)."""
    fun = built["truth"]
    if fun.numel_out(0) == 0 or not ps:
        return [[] for _ in ps]
    values = np.array(fun.map(len(ps))(np.array(ps, dtype=np.float64).T)).reshape(fun.numel_out(0), len(ps))
    return [[float(v) for v in col] for col in values.T]


def _run_c_binary(exe: str, t_end: float, every: int, args: list[str]) -> tuple[dict[str, np.ndarray], dict]:
    """The C loop with ``--binary`` rows: the same numbers as its CSV, without printing and parsing text."""
    res = subprocess.run([exe, "--t-end", repr(float(t_end)), "--every", str(every), "--stats", "--binary", *args],
                         capture_output=True)  # fmt: skip
    err = res.stderr.decode(errors="replace")
    if res.returncode != 0:
        raise AdaptiveOfError(f"the C loop failed: {err.strip()[:200]}")
    header, _, body = res.stdout.partition(b"\n")
    names = header.decode().split(",")
    data = np.frombuffer(body, dtype=np.float64).reshape(-1, len(names))
    return {n: data[:, i].copy() for i, n in enumerate(names)}, LoopStats.from_c(err)


def _baseline_columns(step: Any, cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A baseline's loop columns in the plant's units (as simulate does for the design), V unknown."""
    out = {k: v for k, v in cols.items() if k != "u_cmd" and not k.startswith("u_cmd_")}
    for k in list(out):
        if k == "u_unsat" or k.startswith("u_unsat_"):
            out[k] = out[k] * step.u_per_dac
    if step.r1_tracked:
        out["r1"], out["r2"] = out["r1"] / step.counts_per_unit, out["r2"] / step.counts_per_unit
    out["V"] = np.full(len(out["t"]), np.nan)  # a baseline has no Lyapunov function of this design
    return out


def _one(ctx: dict[str, Any], p: list[float], noise_seed: int) -> tuple[Any, float]:
    """One run: its Trajectory (the sampled truth for the estimates) and the loop's wall time."""
    from ..sim.runs import c_program, loop_trajectory, trajectory

    spec: Spec = ctx["spec"]
    cls = ctx["plant_class"]  # sent with the task: a class registered only in the client works in a worker too
    if cls.name not in plants.names():
        plants.register_plant_class(cls)
    built = _built(spec, cls)
    design, step = built["design"], built["step"]
    seed = noise_seed if ctx["noise_counts"] > 0 else 0
    t0 = time.perf_counter()
    if ctx["controller"] == "design":
        exe = ctx["exe"]
        if not Path(exe).is_file():  # a worker on another file system: build it there (cached)
            exe = str(c_program(design))
        args = ["--p", ",".join(repr(float(v)) for v in p)]
        if ctx["noise_counts"] > 0:
            args += ["--noise-counts", repr(float(ctx["noise_counts"])), "--seed", str(seed)]
        if ctx["delay_samples"] > 0:
            args += ["--delay-samples", str(ctx["delay_samples"])]
        raw, stats = _run_c_binary(exe, ctx["t_end"], ctx["every"], args)
        wall = time.perf_counter() - t0
        traj = loop_trajectory(design, step, "c", raw, stats)
    else:
        baseline = cls.baselines(design)[ctx["baseline"]]
        model = cls.model(spec)
        disturbance = loop.Disturbance(tuple(p), ctx["noise_counts"], ctx["delay_samples"], seed)
        with loop.disturbed(disturbance):
            cols, _ = loop.run(baseline.controller(), model, spec, ctx["t_end"], every=1)
        wall = time.perf_counter() - t0
        dac_max = float(spec.target.dac_max)
        unsat = np.abs(cols["u_unsat"])
        n = int(math.floor(ctx["t_end"] * spec.target.rate_hz + 0.5)) + 1
        diverged = len(cols["t"]) < n
        stats = LoopStats(len(cols["t"]), 1, int(np.sum(unsat > dac_max)), float(np.max(unsat)) * step.u_per_dac,
                          diverged, float(cols["t"][-1]) if diverged else None)  # fmt: skip
        traj = trajectory(design, f"python {ctx['controller']}", _baseline_columns(step, cols), stats=stats)
    truth = dict(zip(traj.truth, _truth(built, p), strict=True))
    return replace(traj, truth={k: v for k, v in truth.items() if k in traj.columns}), wall


def _settle_signal(traj: Any) -> tuple[str, np.ndarray, np.ndarray]:
    """The signal whose settling is measured: the velocity error of a velocity step, else e1 or x1."""

    e = traj.errors()
    if traj.tracking:
        name = "e2" if traj.spec.reference.velocity else "e1"
        return name, e[name], e["e2"]
    first = [k for k in e if k.startswith("x1")]
    second = [k for k in e if k.startswith("x2")]
    x1 = np.max(np.abs(np.vstack([e[k] for k in first])), axis=0)
    x2 = np.max(np.abs(np.vstack([e[k] for k in second])), axis=0)
    return "x1", x1, x2


def metrics(traj: Any, summary: dict[str, Any]) -> dict[str, Any]:
    """The per-run numbers of a campaign, from a run and its summary.

    ``settling_time_s`` is :func:`adaptive_of.sim.summary.settling_time` of the velocity error for a
    velocity step (of e1 for other tracking, of the position for stabilization), None if it does
    not settle; ``max_abs_e_after_settling`` the largest |velocity error| from then on (|x2|
    for stabilization); ``final_error`` the largest |settling signal| over the last second, the
    failure score (inf when diverged); ``pass``: not diverged and every claim of the plant class
    holds.
    """
    from ..sim.summary import settling_time

    t = traj.columns["t"]
    _, sig, e2 = _settle_signal(traj)
    settle = settling_time(t, sig)
    after = None if settle is None else float(np.max(np.abs(e2[t >= settle])))
    diverged = bool(summary["diverged"])
    tail = t >= t[-1] - TAIL_S
    final = math.inf if diverged else float(np.max(np.abs(sig[tail])))
    out: dict[str, Any] = {
        "peak_abs_u": float(summary["peak_abs_u"]),
        "saturated_samples": int(summary["saturated_samples"]),
        "settling_time_s": settle,
        "max_abs_e_after_settling": after,
        "final_error": final,
        "diverged": diverged,
    }
    for k, v in summary["final_estimates"].items():
        out[k] = v["estimate"]
        out[f"{k}_true"] = v["true"]
        out[f"{k}_rel_error"] = v["rel_error"]
    failed = [c["claim"] for c in summary["claims"] if not c["holds"]]
    for i, c in enumerate(summary["claims"]):
        out[f"claim_{i + 1}"] = bool(c["holds"])
    out["claims_failed"] = len(failed)
    out["pass"] = not diverged and not failed
    return out


def _fast_row(ctx: dict[str, Any], truth: list[float], rec: np.ndarray) -> dict[str, Any]:
    """:func:`metrics` of a run from its batch record: the same numbers, measured in C on the same rows."""
    from ..sim.twin import DIVERGED

    v = dict(zip(BATCH_FIELDS, (float(x) for x in rec[: len(BATCH_FIELDS)]), strict=True))
    peak = v["peak_u_counts"] * ctx["u_per_dac"]
    diverged = bool(v["stopped"]) or not (math.isfinite(peak) and peak <= DIVERGED) or bool(v["bad"])
    settle = None if math.isnan(v["settle"]) else v["settle"]
    out: dict[str, Any] = {
        "peak_abs_u": peak,
        "saturated_samples": int(v["saturated"]),
        "settling_time_s": settle,
        "max_abs_e_after_settling": None if settle is None else v["after"],
        "final_error": math.inf if diverged else v["final"],
        "diverged": diverged,
    }
    for i, true in enumerate(truth):
        est = float(rec[len(BATCH_FIELDS) + i])
        out[f"est_{i + 1}"] = est
        out[f"est_{i + 1}_true"] = true
        out[f"est_{i + 1}_rel_error"] = abs(est - true) / max(abs(true), 1e-300)
    numbers = dict(ctx["numbers"], saturated_samples=int(v["saturated"]), peak_abs_u=peak, overshoot=v["overshoot"],
                   crossings=v["crossings"], tail_abs_e2=v["tail_abs_e2"])  # fmt: skip
    claims = plants.get(ctx["spec"].plant_class).campaign_claims(ctx["spec"], numbers)
    for i, c in enumerate(claims):
        out[f"claim_{i + 1}"] = bool(c.holds)
    out["claims_failed"] = sum(not c.holds for c in claims)
    out["pass"] = not diverged and not out["claims_failed"]
    out["samples"] = int(v["samples"])
    out["_claims"] = [c.claim for c in claims]
    return out


def run_batch(ctx: dict[str, Any], items: list[tuple[int, list[float], int]], want: bool | set[int] | None = None,
              ) -> list[tuple[np.ndarray, dict[str, np.ndarray] | None]]:  # fmt: skip
    """The runs of one task in one process of harness/batch.c: per run its record and (when wanted) its rows.

    Parameters
    ----------
    ctx : dict
        The campaign's context (:func:`_context`).
    items : list of (int, list of float, int)
        Run index, plant parameters and noise seed of each run.
    want : bool or set of int, optional
        Whose rows come back: every run's (True), none (False), the runs of these indices (a set);
        default: every run's when the claims are not measured by the batch, else none.

    Raises
    ------
    AdaptiveOfError
        When the batch fails.
    """
    from ..sim.runs import c_program

    want = (not ctx["fast"]) if want is None else want
    wanted = [bool(want) if isinstance(want, bool) else index in want for index, _, _ in items]
    exe = ctx["batch_exe"]
    if not Path(exe).is_file():  # a worker on another file system: build it there (cached)
        exe = str(c_program(_built(ctx["spec"], ctx["plant_class"])["design"], program="batch"))
    payload = b"".join(np.asarray(p, dtype=np.float64).tobytes() + np.array([seed, w], dtype=np.uint64).tobytes()
                       for (_, p, seed), w in zip(items, wanted, strict=True))  # fmt: skip
    args = ["--t-end", repr(ctx["t_end"]), "--every", str(ctx["every"]), "--band", repr(ctx["band"]),
            *ctx["batch_args"]]  # fmt: skip
    if ctx["noise_counts"] > 0:
        args += ["--noise-counts", repr(float(ctx["noise_counts"]))]
    if ctx["delay_samples"] > 0:
        args += ["--delay-samples", str(ctx["delay_samples"])]
    res = subprocess.run([exe, *args], input=payload, capture_output=True)
    if res.returncode != 0:
        raise AdaptiveOfError(f"the C batch failed: {res.stderr.decode(errors='replace').strip()[:200]}")
    header, _, body = res.stdout.partition(b"\n")
    names = header.decode().split(",")
    data = np.frombuffer(body, dtype=np.float64)
    n_rec = len(BATCH_FIELDS) + ctx["n_est"]
    out, at = [], 0
    for w in wanted:
        rec = data[at : at + n_rec]
        at += n_rec
        rows = None
        if w:
            n = int(data[at])
            block = data[at + 1 : at + 1 + n * len(names)].reshape(n, len(names))
            at += 1 + n * len(names)
            rows = {k: block[:, i].copy() for i, k in enumerate(names)}
        out.append((rec, rows))
    return out


def _chunk(ctx: dict[str, Any], items: list[tuple[int, list[float], int]]) -> list[dict[str, Any]]:
    """A Dask task: several runs one after the other, so that a task's overhead is spread over them.

    The design's runs go to one process of the C batch (harness/batch.c) that returns per-run
    metrics; a baseline's runs through the Python loop, one after the other.
    """
    if ctx["controller"] == "design":
        return _chunk_batch(ctx, items)
    out = []
    for index, p, noise_seed in items:
        traj, wall = _one(ctx, p, noise_seed)
        row: dict[str, Any] = {"run": index, "noise_seed": noise_seed}
        row.update({f"p_{n}": v for n, v in zip(ctx["p_names"], p, strict=True)})
        summary = traj.summary()
        row.update(metrics(traj, summary))
        row["samples"] = int(traj.stats.samples)
        row["_loop_s"] = wall
        row["_claims"] = [c["claim"] for c in summary["claims"]]
        out.append(row)
    return out


def _chunk_batch(ctx: dict[str, Any], items: list[tuple[int, list[float], int]]) -> list[dict[str, Any]]:
    """A task of the design's runs in one C batch process: rows built from its metrics (or its rows)."""
    from ..sim.runs import loop_trajectory

    cls = ctx["plant_class"]
    if cls.name not in plants.names():
        plants.register_plant_class(cls)
    # the measured runs need only the truth Function (sent with the task); the rows' path the design
    built = {"truth": ctx["truth"]} if ctx["fast"] else _built(ctx["spec"], cls)
    t0 = time.perf_counter()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    results = run_batch(ctx, items)
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = (time.perf_counter() - t0) / max(1, len(items))
    cpu = (cpu1.ru_utime - cpu0.ru_utime + cpu1.ru_stime - cpu0.ru_stime) / max(1, len(items))
    out = []
    truths = _truths(built, [p for _, p, _ in items])
    for (index, p, noise_seed), (rec, raw), true in zip(items, results, truths, strict=True):
        row: dict[str, Any] = {"run": index, "noise_seed": noise_seed}
        row.update({f"p_{n}": v for n, v in zip(ctx["p_names"], p, strict=True)})
        if raw is None:
            row.update(_fast_row(ctx, true, rec))
        else:
            traj = loop_trajectory(built["design"], built["step"], "c", raw, _batch_stats(ctx, rec))
            truth = dict(zip(traj.truth, true, strict=True))
            traj = replace(traj, truth={k: v for k, v in truth.items() if k in traj.columns})
            summary = traj.summary()
            row.update(metrics(traj, summary))
            row["samples"] = int(traj.stats.samples)
            row["_claims"] = [c["claim"] for c in summary["claims"]]
        samples = row.pop("samples")
        claims = row.pop("_claims")
        row["samples"] = samples
        row["_loop_s"] = wall
        row["_cpu_s"] = cpu
        row["_claims"] = claims
        out.append(row)
    return out


def _batch_stats(ctx: dict[str, Any], rec: np.ndarray) -> LoopStats:
    """The full-rate statistics of a batch run, as the C loop's ``--stats`` line gives them."""
    v = dict(zip(BATCH_FIELDS, (float(x) for x in rec[: len(BATCH_FIELDS)]), strict=True))
    stopped = bool(v["stopped"])
    return LoopStats(int(v["samples"]), ctx["every"], int(v["saturated"]), v["peak_u_counts"], stopped,
                     v["stopped_at"] if stopped else None)  # fmt: skip


# --- the campaign ---------------------------------------------------------------------------------


def _check(spec: CampaignSpec) -> None:
    if not (isinstance(spec.runs, int) and 1 <= spec.runs <= MAX_RUNS):
        raise SpecError(f"--runs must be a whole number from 1 to {MAX_RUNS}, got {spec.runs!r}")
    if not (math.isfinite(spec.noise_counts) and 0.0 <= spec.noise_counts <= 1e9):
        raise SpecError(f"--noise-counts must be a standard deviation >= 0 in counts, got {spec.noise_counts!r}")
    if not (isinstance(spec.delay_samples, int) and 0 <= spec.delay_samples <= 1_000_000):
        raise SpecError(f"--delay-samples must be a whole number from 0 to 1000000, got {spec.delay_samples!r}")
    if not (isinstance(spec.seed, int) and 0 <= spec.seed < 2**63):
        raise SpecError(f"--seed must be a whole number from 0 to 2^63 - 1, got {spec.seed!r}")
    if spec.workers is not None and not (isinstance(spec.workers, int) and 1 <= spec.workers <= 1024):
        raise SpecError(f"--workers must be a whole number from 1 to 1024, got {spec.workers!r}")
    if spec.workers is not None and spec.scheduler:
        raise SpecError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    names = [k for k, _ in spec.vary]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise SpecError(f"--vary names a parameter twice: {', '.join(twice)}")


def _validate(cs: CampaignSpec, spec: Spec) -> Any:
    """The options against the spec, before anything is derived or started; the plant model."""
    from ..sim.runs import check_t_end

    if spec.target is None:
        raise SpecError("a Monte Carlo campaign runs the target loop: the spec needs a [target] table",
                        spec.source, "target")  # fmt: skip
    check_t_end(cs.t_end, spec.target.rate_hz)
    model = plants.get(spec.plant_class).model(spec)
    unknown = _unknown_names(spec)
    for name, _ in cs.vary:
        if name not in model.p_names:
            why = " (an unknown, but not a parameter of the simulated plant)" if name in unknown else ""
            raise SpecError(f"--vary {name}: no such plant parameter{why}; allowed: {', '.join(model.p_names)}")
    return model


def _context(cs: CampaignSpec, d: Any) -> dict[str, Any]:
    """What every task needs (small and picklable): the spec, the loop, the options."""
    from ..sim.runs import c_program

    spec: Spec = d.spec
    model = _validate(cs, spec)
    ctx: dict[str, Any] = {
        "spec": spec,
        "plant_class": plants.get(spec.plant_class),
        "p_names": tuple(model.p_names),
        "p_values": tuple(float(v) for v in model.p_values),
        "controller": cs.controller,
        "t_end": float(cs.t_end),
        "every": loop.decimation(cs.t_end, spec.target.rate_hz),
        "noise_counts": float(cs.noise_counts),
        "delay_samples": int(cs.delay_samples),
        "exe": "",
        "baseline": None,
    }
    if cs.controller == "design":
        ctx["exe"] = str(c_program(d.design))
        ctx["batch_exe"] = str(c_program(d.design, program="batch"))
        ctx.update(_batch_options(d.design, ctx))
        return ctx
    names = [k for k in plants.get(spec.plant_class).baselines(d.design) if k != "design"]
    if cs.controller not in names:
        raise SpecError(f"--controller {cs.controller}: expected design or one of the class's baselines: "
                        f"{', '.join(names) or 'none'}")  # fmt: skip
    ctx["baseline"] = cs.controller
    ctx["title"] = plants.get(spec.plant_class).baselines(d.design)[cs.controller].title
    return ctx


def _batch_options(design: Any, ctx: dict[str, Any]) -> dict[str, Any]:
    """How harness/batch.c measures a design's runs: its options, and whether the claims come from its numbers.

    The settling signal is the velocity error of a velocity step, the position error of other
    tracking, max |x1_i| when regulating (as :func:`_settle_signal`); the references as the run's
    columns have them (``sim.runs``: the loop's counts reference in the plant's unit, or the
    generator's states). ``fast``: the plant class measures its claims from the batch's numbers
    (``campaign_claims``) and the reference is not an expression of t, so that no run's rows are
    read; otherwise every run's rows come back and the metrics are computed from them.
    """
    from ..codegen.step import build_step
    from ..sim import requirements
    from ..sim.runs import tracking_of, units_of
    from ..sim.summary import SETTLING_BAND

    spec: Spec = design.spec
    step = build_step(design)
    tracking = tracking_of(design)
    mode = (0 if spec.reference.velocity else 1) if tracking else 2
    names = list(step.state_names)
    r1_index, r2_index, r2_offset, known = -1, -1, 0.0, True
    if not step.r1_tracked:
        r1_index = names.index("r1") if "r1" in names else -1
        if "r2_dev" in names:
            r2_index, r2_offset = names.index("r2_dev"), float(step.r2_offset)
        elif "r2" in names:
            r2_index = names.index("r2")
        known = not tracking or (r1_index >= 0 and r2_index >= 0)
    cls = plants.get(spec.plant_class)
    hook = getattr(cls, "campaign_claims", None)
    wanted, _, _ = requirements.asked(spec, dict(cls.requirements(spec)))
    args = ["--mode", str(mode), "--r1-index", str(r1_index), "--r2-index", str(r2_index),
            "--r2-offset", repr(r2_offset), "--tail", repr(TAIL_S)]  # fmt: skip
    return {
        "batch_args": args,
        "fast": hook is not None and known and spec.reference.kind != "expression",
        "numbers": {
            "tracking": tracking,
            "u_max": spec.target.u_max,
            "velocity_unit": units_of(design)[1],
            "requirements": dict(wanted),
        },  # fmt: skip
        "u_per_dac": float(step.u_per_dac),
        "n_est": len(step.est_names),
        "truth": _truth_function(design, plants.get(spec.plant_class).model(spec)),
        "band": float(SETTLING_BAND),
    }


def _client(cs: CampaignSpec) -> tuple[Any, Any, int]:
    return connect(cs.workers, cs.scheduler)


@contextmanager
def _script_not_rerun() -> Iterator[None]:
    """While local workers start, the caller's script is not run again in them.

    Dask starts its workers with multiprocessing's spawn, which runs the parent's ``__main__`` again in
    each new process (as ``__mp_main__``) unless its code is under ``if __name__ == "__main__":``: a plain
    script calling :func:`run_campaign` would run its earlier lines again and start a campaign in every
    worker ("Nanny failed to start"). The tasks need nothing of ``__main__`` (they are this package's
    functions and plain data), so the workers are started without it: spawn reads ``__spec__`` and
    ``__file__`` of ``__main__`` to find it, and sees neither while they start.
    """
    main = sys.modules.get("__main__")
    if main is None or (getattr(main, "__file__", None) is None and getattr(main, "__spec__", None) is None):
        yield  # an interpreter prompt or a notebook: nothing a worker would run
        return
    saved = {k: main.__dict__[k] for k in ("__file__", "__spec__") if k in main.__dict__}
    main.__dict__.pop("__file__", None)
    main.__spec__ = None
    try:
        yield
    finally:
        main.__dict__.update(saved)


def refuse_in_worker_start(what: str) -> None:
    """Refuse ``what`` when it is called while a spawned process runs the caller's script again.

    That happens when a worker is restarted (a killed one) for a script whose campaign is not under
    ``if __name__ == "__main__":``; the one line says what to add.

    Raises
    ------
    AdaptiveOfError
        In a process started by multiprocessing's spawn, while it imports the parent's script.
    """
    main = sys.modules.get("__main__")
    if main is not None and main.__name__ == "__mp_main__":
        where = getattr(main, "__file__", None) or "the script"
        raise AdaptiveOfError(f"{what} called while a worker process ran {where} again: put the call under "
                              'if __name__ == "__main__":')  # fmt: skip


def connect(workers: int | None, scheduler: str | None) -> tuple[Any, Any, int]:
    """A Dask client, its local cluster (None for an existing scheduler) and the number of workers.

    Of an existing scheduler at ``scheduler``, or of a local cluster of ``workers`` processes (one
    per core by default), one thread each, on 127.0.0.1 without a dashboard.

    Raises
    ------
    SpecError
        When the scheduler cannot be reached or has no workers.
    """
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SpecError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__}: {exc})") from exc
        n = len(client.scheduler_info()["workers"])
        if n == 0:
            client.close()
            raise SpecError(f"--scheduler {scheduler}: the scheduler has no workers")
        return client, None, n
    n = workers or os.cpu_count() or 1
    # 127.0.0.1 only, and no dashboard: a campaign opens nothing to the network
    with _script_not_rerun():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=40)  # fmt: skip
    return Client(cluster), cluster, n


def task_size(runs: int, workers: int, samples: float, batch: bool) -> int:
    """Runs per Dask task: about TASKS_PER_WORKER tasks a worker, but (for the C batch) about TASK_S seconds
    of work a task at BATCH_STEPS_PER_S, in a whole number of tasks per worker (no worker idle at the end)."""
    size = math.ceil(runs / (TASKS_PER_WORKER * workers))
    if batch:
        size = max(size, math.ceil(TASK_S * BATCH_STEPS_PER_S / max(samples, 1.0)))
        tasks = math.ceil(math.ceil(runs / size) / workers) * workers  # a whole number of tasks per worker
        size = math.ceil(runs / tasks)
    return max(1, size)


def run_campaign(cs: CampaignSpec, client: Any = None, progress: bool = True,
                 argv: list[str] | None = None, derivation: Any = None) -> Campaign:  # fmt: skip
    """Run a Monte Carlo campaign on Dask and compute its summary and files.

    Parameters
    ----------
    cs : CampaignSpec
        What to run.
    client : distributed.Client, optional
        An existing client (tests, notebooks); else one is made from ``cs.workers`` or
        ``cs.scheduler`` and closed at the end.
    progress : bool
        A progress bar on a terminal (stderr), else one line at the end.
    argv : list of str, optional
        The command line, recorded in summary.json.
    derivation : Derivation, optional
        The proven design of ``cs.design`` (derived here otherwise).

    Returns
    -------
    Campaign
        ``.runs`` (one dict per run, by run index), ``.summary``, ``.files`` (runs.csv,
        summary.json, histograms.png, pass_fail.png).

    Raises
    ------
    SpecError
        For bad options (an unknown --vary name lists the allowed ones).
    ProofError
        If the design fails a check.
    """
    from ..core.progress import Progress
    from ..pipeline.loading import as_spec
    from ..pipeline.steps import as_derivation, require_proof

    refuse_in_worker_start("run_campaign")
    _check(cs)
    t_start = time.perf_counter()
    _validate(cs, as_spec(derivation if derivation is not None else cs.design))  # bad input: before the proofs
    d = as_derivation(derivation if derivation is not None else cs.design)
    require_proof(d, "run a Monte Carlo campaign of")
    ctx = _context(cs, d)
    p, seeds = sample(ctx["p_names"], ctx["p_values"], cs.vary, cs.runs, cs.seed)
    items = [(i, [float(v) for v in p[i]], int(seeds[i])) for i in range(cs.runs)]
    own = client is None
    t0 = time.perf_counter()
    cluster = None
    if own:
        client, cluster, n_workers = _client(cs)
    else:
        n_workers = max(1, len(client.scheduler_info()["workers"]))
    t_cluster = time.perf_counter() - t0
    try:
        size = task_size(cs.runs, n_workers, cs.t_end * d.spec.target.rate_hz, cs.controller == "design")
        chunks = [items[k : k + size] for k in range(0, len(items), size)]
        t1, c1 = time.perf_counter(), time.process_time()
        # the context is a few kB (the spec, the loop's path, the options): sent with each task
        futures = client.map(_chunk, [ctx] * len(chunks), chunks, pure=False)
        bar = Progress(f"montecarlo {d.spec.name} ({cs.controller})", float(cs.runs),
                       5.0 if progress else 0.0, unit="runs")  # fmt: skip
        from distributed import as_completed

        rows: list[dict[str, Any]] = []
        for fut in as_completed(futures):
            try:
                rows += fut.result()
            except AdaptiveOfError:
                raise
            except Exception as exc:  # a worker that cannot import adaptive_of, a killed worker: one line
                raise AdaptiveOfError(f"a campaign task failed on a Dask worker: {type(exc).__name__}: {exc}") from exc
            bar.update(float(len(rows)))
        t_runs, c_runs = time.perf_counter() - t1, time.process_time() - c1
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    rows.sort(key=lambda r: r["run"])
    loop_s = [r.pop("_loop_s") for r in rows]
    cpu_s = sum(r.pop("_cpu_s", 0.0) for r in rows)  # the C batch processes' CPU time (the design's runs)
    claims = [r.pop("_claims") for r in rows][0]  # the plant class's claims, the same for every run
    n = len(rows)
    summary = _summary(cs, ctx, rows, n_workers, size, argv)
    summary["claims"] = [
        {"column": f"claim_{i + 1}", "claim": c, "held_fraction": sum(bool(r.get(f"claim_{i + 1}")) for r in rows) / n}
        for i, c in enumerate(claims)
    ]
    samples = sum(r["samples"] for r in rows)
    summary["timing"] = {
        "wall_s": round(time.perf_counter() - t_start, 3),
        "cluster_start_s": round(t_cluster, 3),
        "runs_s": round(t_runs, 3),
        "client_cpu_s": round(c_runs, 3),  # this process (client, and the scheduler of a local cluster) meanwhile
        "runs_per_s": round(cs.runs / t_runs, 3),
        "steps_per_s": round(samples / t_runs, 1),
        "steps_per_s_per_worker": round(samples / t_runs / n_workers, 1),
        "loop_s_median": round(float(np.median(loop_s)), 6),
        "batch_cpu_s": round(cpu_s, 3),
        "steps_per_batch_cpu_s": round(samples / cpu_s, 1) if cpu_s > 0 else None,
        "note": "the Python loop with the baseline law: much slower than the compiled C loop of the design"
        if cs.controller != "design"
        else "the compiled C batch (harness/batch.c): one process per task, metrics in C",
    }
    files: dict[str, str | bytes] = {
        "runs.csv": runs_csv(rows),
        "summary.json": escape.json_text(summary, default=str) + "\n",
    }
    files.update(figures(rows, summary, d.spec.name))
    return Campaign(cs, rows, summary, files, ctx)


def _rank(x: np.ndarray) -> np.ndarray:
    """Ranks with ties averaged (Spearman's convention)."""
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x), dtype=float)
    for v in np.unique(x):
        tie = x == v
        if np.sum(tie) > 1:
            ranks[tie] = np.mean(ranks[tie])
    return ranks


def rank_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation of two samples (0 when either is constant)."""
    rx, ry = _rank(np.asarray(x, dtype=float)), _rank(np.asarray(y, dtype=float))
    sx, sy = np.std(rx), np.std(ry)
    if sx == 0.0 or sy == 0.0:
        return 0.0
    return float(np.mean((rx - rx.mean()) * (ry - ry.mean())) / (sx * sy))


def _finite(values: list[Any]) -> np.ndarray:
    return np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)


def _summary(cs: CampaignSpec, ctx: dict[str, Any], rows: list[dict[str, Any]], workers: int, chunk: int,
             argv: list[str] | None) -> dict[str, Any]:  # fmt: skip
    n = len(rows)
    passed = sum(r["pass"] for r in rows)
    pct = {}
    for m in [*METRICS, *[k for k in rows[0] if k.endswith("_rel_error")]]:
        vals = _finite([r[m] for r in rows])
        pct[m] = {"runs_with_value": len(vals)} | (
            {f"p{q}": float(np.percentile(vals, q)) for q in (0, 5, 50, 95, 100)} if len(vals) else {}
        )
    score = np.array([r["final_error"] for r in rows], dtype=float)
    influence = {
        name: round(rank_correlation(np.array([r[f"p_{name}"] for r in rows]), score), 6) for name, _ in cs.vary
    }
    options = {f.name: getattr(cs, f.name) for f in fields(cs)}
    options["design"] = ctx["spec"].source if not isinstance(cs.design, str | Path) else str(cs.design)
    options["vary"] = {k: f"{v:g}%" for k, v in cs.vary}
    return {
        "design": ctx["spec"].name,
        "controller": cs.controller,
        "loop": "compiled C target loop" if cs.controller == "design" else f"Python loop, baseline {ctx['title']}",
        "runs": n,
        "passed": int(passed),
        "pass_fraction": passed / n,
        "diverged": int(sum(r["diverged"] for r in rows)),
        "seed": cs.seed,
        "options": options,
        "command_line": argv,
        "nominal": dict(zip(ctx["p_names"], ctx["p_values"], strict=True)),
        "percentiles": pct,
        "rank_correlation_with_final_error": influence,
        "workers": workers,
        "runs_per_task": chunk,
    }


def runs_csv(rows: list[dict[str, Any]]) -> str:
    """runs.csv: one row per run (floats round-trip; an empty cell is a run that never settled)."""
    buf = io.StringIO()
    names = list(rows[0])
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for r in rows:
        w.writerow([escape.csv_cell(r.get(k)) for k in names])
    return buf.getvalue()


def figures(rows: list[dict[str, Any]], summary: dict[str, Any], name: str) -> dict[str, bytes]:
    """histograms.png of the metrics and pass_fail.png over the two most influential varied parameters."""
    from matplotlib.figure import Figure

    from ..sim.figures import png_bytes

    shown = [m for m in METRICS if len(_finite([r[m] for r in rows]))]
    shown += [k for k in rows[0] if k.endswith("_rel_error")]
    cols = 3
    fig = Figure(figsize=(4 * cols, 2.8 * math.ceil(len(shown) / cols)))
    axes = fig.subplots(math.ceil(len(shown) / cols), cols, squeeze=False).ravel()
    for ax, m in zip(axes, shown, strict=False):
        vals = _finite([r[m] for r in rows])
        ax.hist(vals, bins=min(30, max(5, len(vals) // 5)), color="C0" if m != "final_error" else "C3")
        missing = len(rows) - len(vals)
        ax.set_title(m + (f" ({missing} runs without a value)" if missing else ""), fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[len(shown) :]:
        ax.set_visible(False)
    fig.suptitle(f"{name}: {summary['runs']} runs ({summary['controller']}), pass {summary['pass_fraction']:.3g}",
                 fontsize=11)  # fmt: skip
    fig.tight_layout()
    out = {"histograms.png": png_bytes(fig)}
    infl = summary["rank_correlation_with_final_error"]
    top = sorted(infl, key=lambda k: -abs(infl[k]))[:2]
    fig = Figure(figsize=(6.5, 5))
    ax = fig.subplots()
    ok = np.array([r["pass"] for r in rows], dtype=bool)
    if top:
        x = np.array([r[f"p_{top[0]}"] for r in rows])
        y = np.array([r[f"p_{top[1]}"] for r in rows]) if len(top) > 1 else np.array(
            [min(r["final_error"], 1e300) for r in rows])  # fmt: skip
        ax.scatter(x[ok], y[ok], s=14, c="C2", label=f"pass ({int(ok.sum())})")
        ax.scatter(x[~ok], y[~ok], s=18, c="C3", marker="x", label=f"fail ({int((~ok).sum())})")
        ax.set_xlabel(f"{top[0]} (rank correlation with the final error {infl[top[0]]:+.2f})")
        ax.set_ylabel(f"{top[1]} ({infl[top[1]]:+.2f})" if len(top) > 1 else "final error")
        if len(top) == 1:
            ax.set_yscale("symlog")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, f"no parameter varied: {int(ok.sum())} of {len(rows)} runs pass", ha="center",
                transform=ax.transAxes)  # fmt: skip
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}: pass / fail over the most influential parameters", fontsize=10)
    fig.tight_layout()
    out["pass_fail.png"] = png_bytes(fig)
    return out


def text(c: Campaign) -> str:
    """The campaign's few lines for a terminal."""
    s, t = c.summary, c.summary["timing"]
    lines = [
        f"{s['design']} montecarlo ({s['loop']}): {s['runs']} runs, pass {s['passed']}/{s['runs']} "
        f"({100 * s['pass_fraction']:.1f} %), diverged {s['diverged']}, seed {s['seed']}",
        f"wall {t['wall_s']:.1f} s (cluster {t['cluster_start_s']:.1f} s), {t['runs_per_s']:.3g} runs/s, "
        f"{t['steps_per_s_per_worker']:.3g} steps/s per worker on {s['workers']} workers; {t['note']}",
    ]
    for m in ("peak_abs_u", "settling_time_s", "max_abs_e_after_settling", "final_error"):
        q = s["percentiles"][m]
        if "p50" in q:
            lines.append(f"  {m}: median {q['p50']:.4g}, 5-95 % {q['p5']:.4g} .. {q['p95']:.4g}")
    for c in s.get("claims", []):
        lines.append(f"  {100 * c['held_fraction']:5.1f} % of runs: {c['claim']}")
    if s["rank_correlation_with_final_error"]:
        infl = ", ".join(f"{k} {v:+.2f}" for k, v in s["rank_correlation_with_final_error"].items())
        lines.append(f"  rank correlation with the final error: {infl}")
    return "\n".join(lines)
