"""Monte Carlo campaigns on Dask: sampled plants through the compiled C loop (or a baseline), metrics, plots."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import resource
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .. import plants
from ..core import AdaptiveOfError, JSONObject, Result, SpecError, escape
from ..plants import Claim
from ..sim import FinalEstimate, LoopStats, RequirementResult, RunSummary, Trajectory
from ..sim import twin as loop
from ..spec import Spec
from .sketch import QuantileSketch

if TYPE_CHECKING:
    from ..design import Design
    from ..pipeline import Derivation
    from ..plants import PlantClass

TASKS_PER_WORKER = 4  # chunks per worker: few enough that a task's overhead is small, enough for a progress bar
TASK_S = 0.5  # a task is at least about this much work (the batch's own start and Dask's per-task cost are ~ms)
BATCH_STEPS_PER_S = 5e6  # closed-loop samples per second of the C batch, for sizing tasks (measured: 4.6e6 to 6e6)
#: The numbers of a run's record from harness/batch.c, in order (its enum; then the final estimates).
BATCH_FIELDS = ("samples", "saturated", "peak_u_counts", "stopped", "stopped_at", "bad", "bad_at", "rows", "t_last",
                "settle", "after", "final", "overshoot", "crossings", "tail_abs_e2")  # fmt: skip
MAX_RUNS = 1_000_000
#: A task's runs at most: the client holds a few tasks' rows at a time, whatever --runs is.
MAX_TASK_RUNS = 2_000
IN_FLIGHT_PER_WORKER = 2  # tasks submitted ahead per worker (the rest wait in the client as index ranges)
#: The first runs by index (independent draws, so a random sample) kept in memory, column by column: exact
#: percentiles when the campaign has no more, and the rank correlations and the pass/fail plot otherwise.
SAMPLE_RUNS = 20_000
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
    t_end : float, optional
        Simulated seconds per run; None (the default): the design's own run length, the one ``run`` uses
        (:func:`adaptive_of.sim.horizon.run_length`: long enough for the nominal loop to settle).
    workers : int, optional
        Worker processes of the local Dask cluster (default: one per core).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://127.0.0.1:8786``) instead of a local cluster.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> cs = aof.CampaignSpec("cmg_rotor", runs=20, vary=(("theta_1", 10.0),), seed=1)
    >>> cs.runs, cs.controller
    (20, 'design')
    """

    design: str | Path | Spec | Derivation
    runs: int
    vary: tuple[tuple[str, float], ...] = ()
    noise_counts: float = 0.0
    delay_samples: int = 0
    controller: str = "design"
    seed: int = 0
    t_end: float | None = None
    workers: int | None = None
    scheduler: str | None = None


@dataclass(frozen=True)
class RunContext:
    """What every task of a campaign needs (small and picklable): the spec, the loop, the options.

    ``exe`` and ``batch_exe`` are the design's C loop and batch (empty for a baseline); ``batch_args``,
    ``fast``, ``numbers``, ``u_per_dac``, ``n_est``, ``truth`` and ``band`` how the batch measures the
    runs (:func:`_batch_options`); ``baseline`` and ``title`` the baseline controller run instead.
    """

    spec: Spec
    plant_class: PlantClass
    p_names: tuple[str, ...]
    p_values: tuple[float, ...]
    controller: str
    t_end: float
    every: int
    noise_counts: float
    delay_samples: int
    sampling: tuple[tuple[tuple[str, float], ...], int, int]  # (vary, runs, seed): a task draws its own plants
    t_end_from: str = "--t-end"
    exe: str = ""
    batch_exe: str = ""
    batch_args: tuple[str, ...] = ()
    fast: bool = False
    numbers: Mapping[str, object] = field(default_factory=dict)  # what the class's campaign_claims reads
    u_per_dac: float = 1.0
    n_est: int = 0
    truth: ca.Function | None = None
    band: float = 0.0
    baseline: str | None = None
    title: str = ""


@dataclass(frozen=True)
class CampaignRun(Result):
    """One run of a campaign: its plant, its metrics, its estimates and its verdict (:meth:`as_dict`: its
    row of runs.csv, the columns in the file's order)."""

    run: int
    noise_seed: int
    parameters: dict[str, float]  # the sampled plant, by parameter name (columns p_<name>)
    peak_abs_u: float
    saturated_samples: int
    settling_time_s: float | None
    max_abs_e_after_settling: float | None
    final_error: float
    diverged: bool
    estimates: dict[str, FinalEstimate]  # by column name (<name>, <name>_true, <name>_rel_error)
    claims: tuple[bool | None, ...]  # claim_1 ...: held, not, None when not applicable
    claims_failed: int
    passed: bool  # column pass
    fail_reason: str
    samples: int

    def as_dict(self) -> JSONObject:
        """The run's row of runs.csv."""
        row: JSONObject = {"run": self.run, "noise_seed": self.noise_seed}
        row |= {f"p_{n}": v for n, v in self.parameters.items()}
        row |= {k: getattr(self, k) for k in METRICS[:4]}
        row |= {"final_error": self.final_error, "diverged": self.diverged}
        for k, e in self.estimates.items():
            row |= {k: e.estimate, f"{k}_true": e.true, f"{k}_rel_error": e.rel_error}
        row |= {f"claim_{i + 1}": c for i, c in enumerate(self.claims)}
        row |= {"claims_failed": self.claims_failed, "pass": self.passed, "fail_reason": self.fail_reason}
        return row | {"samples": self.samples}

    @classmethod
    def from_row(cls, row: Mapping[str, object], p_names: Sequence[str], estimates: Sequence[str],
                 n_claims: int) -> CampaignRun:  # fmt: skip
        """The run of a row of the campaign's tasks: its plant ``p_names``, its ``estimates``, ``n_claims``
        claims."""
        est = {k: FinalEstimate(row[k], row[f"{k}_true"], row[f"{k}_rel_error"]) for k in estimates}
        return cls(row["run"], row["noise_seed"], {n: row[f"p_{n}"] for n in p_names}, row["peak_abs_u"],
                   row["saturated_samples"], row["settling_time_s"], row["max_abs_e_after_settling"],
                   row["final_error"], row["diverged"], est, tuple(row[f"claim_{i + 1}"] for i in range(n_claims)),
                   row["claims_failed"], row["pass"], row["fail_reason"], row["samples"])  # fmt: skip


@dataclass(frozen=True)
class Percentiles(Result):
    """A metric over a campaign's runs: how many runs have a value, its percentiles (None: not asked or no value)."""

    runs_with_value: int
    p0: float | None = None
    p5: float | None = None
    p50: float | None = None
    p95: float | None = None
    p100: float | None = None

    def as_dict(self) -> JSONObject:
        """``runs_with_value`` and the percentiles given."""
        return {f.name: v for f in fields(self) if (v := getattr(self, f.name)) is not None}


@dataclass(frozen=True)
class ClaimRate(Result):
    """How often one claim of the plant class held over a campaign's runs (None: applicable in none)."""

    column: str
    claim: str
    applicable_runs: int
    held_fraction: float | None


@dataclass(frozen=True)
class CampaignTiming(Result):
    """Where a campaign's time went (seconds, rates; this process's peak memory)."""

    wall_s: float
    cluster_start_s: float
    runs_s: float
    client_cpu_s: float  # this process (client, and the scheduler of a local cluster) meanwhile
    runs_per_s: float
    steps_per_s: float
    steps_per_s_per_worker: float
    loop_s_median: float
    batch_cpu_s: float
    client_peak_rss_mb: float  # Linux: independent of --runs when streamed into a folder
    steps_per_batch_cpu_s: float | None
    note: str


@dataclass(frozen=True)
class CampaignOptions(Result):
    """A campaign's options as summary.json records them: the design by name or path, ``vary`` as ``P%``."""

    design: str
    runs: int
    vary: dict[str, str]
    noise_counts: float
    delay_samples: int
    controller: str
    seed: int
    t_end: float | None
    workers: int | None
    scheduler: str | None


@dataclass(frozen=True)
class CampaignSummary(Result):
    """summary.json of a campaign (:meth:`as_dict`, fields in the file's order)."""

    design: str
    controller: str
    loop: str
    runs: int
    passed: int
    pass_fraction: float
    diverged: int
    seed: int
    options: CampaignOptions
    command_line: tuple[str, ...] | None
    nominal: dict[str, float]
    percentiles: dict[str, Percentiles]
    percentile_method: str
    rank_correlation_with_final_error: dict[str, float]
    rank_correlation_runs: int
    workers: int
    runs_per_task: int
    claims: tuple[ClaimRate, ...]
    t_end: float
    t_end_from: str
    failures: dict[str, int]
    likeliest_failure: str | None
    timing: CampaignTiming


@dataclass(frozen=True)
class Campaign(Result):
    """A finished campaign: one row per run, the summary, the files to write (``runs.csv`` ...).

    A campaign streamed into a folder (``run_campaign(..., folder=...)``) has written ``runs.csv``
    there and keeps no run in memory: ``runs`` is empty and ``files`` holds the rest. :meth:`as_dict` is
    ``summary.json``, :meth:`to_pandas` the runs (``runs.csv``'s rows).
    """

    spec: CampaignSpec
    runs: tuple[CampaignRun, ...]
    summary: CampaignSummary
    files: dict[str, str | bytes] = field(repr=False)
    context: RunContext | None = field(repr=False, default=None)

    def as_dict(self) -> JSONObject:
        """The campaign's summary.json (as written: non-finite numbers null, other values as text)."""
        return json.loads(escape.json_text(self.summary.as_dict(), default=str))

    def rows(self) -> list[JSONObject]:
        """One row per run, as runs.csv has them."""
        return [r.as_dict() for r in self.runs]

    def trajectory(self, index: int) -> Trajectory:
        """Run ``index`` again in this process (deterministic) and return its Trajectory."""
        if not 0 <= index < self.spec.runs:
            raise IndexError(f"run {index} is not in a campaign of {self.spec.runs} runs")
        if self.context is None:
            raise AdaptiveOfError("this campaign has no run context to replay its runs from")
        ((_, p, seed),) = sample_range(self.context, index, index + 1)
        traj, _ = _one(self.context, p, seed)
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
    return _plants(p_values, p_names, vary, u), seeds


def _plants(p_values: tuple[float, ...], p_names: tuple[str, ...], vary: tuple[tuple[str, float], ...],
            u: np.ndarray) -> np.ndarray:  # fmt: skip
    p = np.tile(np.asarray(p_values, dtype=float), (len(u), 1))
    for j, (name, pct) in enumerate(vary):
        i = p_names.index(name)
        p[:, i] = p_values[i] * (1.0 + pct / 100.0 * u[:, j])
    return p


# --- one run (in a worker process) --------------------------------------------------------------

_WORKER_CACHE: dict[str, Any] = {}


def _built(spec: Spec, cls: Any) -> dict[str, Any]:
    """The design, step and truth function of a spec, built once per worker process."""
    key = spec.sha256 + spec.source
    if key not in _WORKER_CACHE:
        from ..codegen import build_step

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
    from ..sim import estimates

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
        from ..sim import exit_status

        raise AdaptiveOfError(f"the C loop failed ({exit_status(res.returncode)}): {err.strip()[:200] or 'no message'}")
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


def _one(ctx: RunContext, p: list[float], noise_seed: int) -> tuple[Any, float]:
    """One run: its Trajectory (the sampled truth for the estimates) and the loop's wall time."""
    from ..sim import c_program, loop_trajectory, trajectory

    spec: Spec = ctx.spec
    cls = ctx.plant_class  # sent with the task: a class registered only in the client works in a worker too
    if cls.name not in plants.names():
        plants.register_plant_class(cls)
    built = _built(spec, cls)
    design, step = built["design"], built["step"]
    seed = noise_seed if ctx.noise_counts > 0 else 0
    t0 = time.perf_counter()
    if ctx.controller == "design":
        exe = ctx.exe
        if not Path(exe).is_file():  # a worker on another file system: build it there (cached)
            exe = str(c_program(design))
        args = ["--p", ",".join(repr(float(v)) for v in p)]
        if ctx.noise_counts > 0:
            args += ["--noise-counts", repr(float(ctx.noise_counts)), "--seed", str(seed)]
        if ctx.delay_samples > 0:
            args += ["--delay-samples", str(ctx.delay_samples)]
        raw, stats = _run_c_binary(exe, ctx.t_end, ctx.every, args)
        wall = time.perf_counter() - t0
        traj = loop_trajectory(design, step, "c", raw, stats)
    else:
        baseline = cls.baselines(design)[ctx.baseline]
        model = cls.model(spec)
        disturbance = loop.Disturbance(tuple(p), ctx.noise_counts, ctx.delay_samples, seed)
        with loop.disturbed(disturbance):
            cols, _ = loop.run(baseline.controller(), model, spec, ctx.t_end, every=1)
        wall = time.perf_counter() - t0
        dac_max, dac_min = float(spec.target.dac_max), float(spec.target.dac_min)
        saturated = int(np.sum((cols["u_unsat"] > dac_max) | (cols["u_unsat"] < dac_min)))
        unsat = np.abs(cols["u_unsat"])
        n = int(math.floor(ctx.t_end * spec.target.rate_hz + 0.5)) + 1
        diverged = len(cols["t"]) < n
        stats = LoopStats(len(cols["t"]), 1, saturated, float(np.max(unsat)) * step.u_per_dac,
                          diverged, float(cols["t"][-1]) if diverged else None)  # fmt: skip
        traj = trajectory(design, f"python {ctx.controller}", _baseline_columns(step, cols), stats=stats)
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


def metrics(traj: Any, summary: RunSummary) -> dict[str, Any]:
    """The per-run numbers of a campaign, from a run and its summary.

    ``settling_time_s`` is :func:`adaptive_of.sim.summary.settling_time` of the velocity error for a
    velocity step (of e1 for other tracking, of the position for stabilization), None if it does
    not settle; ``max_abs_e_after_settling`` the largest |velocity error| from then on (|x2|
    for stabilization); ``final_error`` the largest |settling signal| over the last second, the
    failure score (inf when diverged); ``pass``: not diverged and every claim of the plant class
    holds.
    """
    from ..sim import settling_time

    t = traj.columns["t"]
    _, sig, e2 = _settle_signal(traj)
    settle = settling_time(t, sig)
    after = None if settle is None else float(np.max(np.abs(e2[t >= settle])))
    diverged = bool(summary.diverged)
    tail = t >= t[-1] - TAIL_S
    final = math.inf if diverged else float(np.max(np.abs(sig[tail])))
    out: dict[str, Any] = {
        "peak_abs_u": float(summary.peak_abs_u),
        "saturated_samples": int(summary.saturated_samples),
        "settling_time_s": settle,
        "max_abs_e_after_settling": after,
        "final_error": final,
        "diverged": diverged,
    }
    for k, v in summary.final_estimates.items():
        out[k] = v.estimate
        out[f"{k}_true"] = v.true
        out[f"{k}_rel_error"] = v.rel_error
    out.update(verdict_columns(summary.claims, summary.requirements, diverged, out["saturated_samples"]))
    return out


def verdict_columns(claims: Sequence[Claim], reqs: Sequence[RequirementResult], diverged: bool,
                    saturated: int) -> dict[str, Any]:  # fmt: skip
    """A run's verdict as campaign columns: ``claim_i`` (1 held, 0 not, empty: not applicable), ``claims_failed``,
    ``pass`` and ``fail_reason``.

    A run passes when it did not diverge, every requirement holds and every claim holds: not applicable
    counts neither way; a claim not yet met is no pass (the run is shorter than the loop needs), and the
    likeliest reason of a failure is named: divergence, a failed requirement (with saturation when the
    command saturated), a contradicted claim, not settled within the horizon.
    """
    out: dict[str, Any] = {}
    for i, c in enumerate(claims):
        out[f"claim_{i + 1}"] = None if c.status == "not applicable" else c.status == "holds"
    open_ = [c.claim for c in claims if c.status not in ("holds", "not applicable")]
    failed = [r.requirement for r in reqs if r.status == "fails"]
    out["claims_failed"] = len(open_)
    out["pass"] = not diverged and not open_ and not failed
    why = ""
    if diverged:
        why = "diverged"
    elif failed:
        why = ("saturated; " if saturated else "") + "requirement " + ", ".join(failed)
    elif any(c.status == "fails" for c in claims):
        why = "claim contradicted"
    elif open_:
        why = "not settled within the horizon"
    out["fail_reason"] = why
    return out


def _fast_row(ctx: RunContext, truth: list[float], rec: np.ndarray) -> dict[str, Any]:
    """:func:`metrics` of a run from its batch record: the same numbers, measured in C on the same rows."""
    from ..sim import DIVERGED

    v = dict(zip(BATCH_FIELDS, (float(x) for x in rec[: len(BATCH_FIELDS)]), strict=True))
    peak = v["peak_u_counts"] * ctx.u_per_dac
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
    numbers = dict(ctx.numbers, saturated_samples=int(v["saturated"]), peak_abs_u=peak, overshoot=v["overshoot"],
                   crossings=v["crossings"], tail_abs_e2=v["tail_abs_e2"])  # fmt: skip
    claims = plants.get(ctx.spec.plant_class).campaign_claims(ctx.spec, numbers)
    reqs = _batch_requirements(numbers)
    out.update(verdict_columns(claims, reqs, diverged, out["saturated_samples"]))
    out["samples"] = int(v["samples"])
    out["_claims"] = [c.claim for c in claims]
    out["_estimates"] = [f"est_{i + 1}" for i in range(len(truth))]
    return out


def _batch_requirements(numbers: dict[str, Any]) -> list[RequirementResult]:
    """The requirements a batch record measures (the fast path takes only specs asking these): the velocity band
    over the last second, the peak command, no saturation; as :func:`adaptive_of.sim.requirements.evaluate`."""
    out = []
    wanted = numbers["requirements"]

    def put(key: str, limit: float, unit: str, measured: float) -> None:
        status = "holds" if measured <= limit else "fails"
        text = f"{key} <= {limit:g} {unit}: measured {measured:.4g} {unit}"
        out.append(RequirementResult(key, limit, unit, measured, status, text))

    if "velocity_band" in wanted:
        put("velocity_band", wanted["velocity_band"], numbers["velocity_unit"], float(numbers["tail_abs_e2"]))
    if "peak_command" in wanted:
        put("peak_command", wanted["peak_command"], numbers["control_unit"], float(numbers["peak_abs_u"]))
    if numbers.get("saturation") and numbers["u_max"] is not None:
        put("no_saturation", 0, "samples", float(numbers["saturated_samples"]))
    return out


def run_batch(ctx: RunContext, items: list[tuple[int, list[float], int]], want: bool | set[int] | None = None,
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
    from ..sim import c_program

    want = (not ctx.fast) if want is None else want
    wanted = [bool(want) if isinstance(want, bool) else index in want for index, _, _ in items]
    exe = ctx.batch_exe
    if not Path(exe).is_file():  # a worker on another file system: build it there (cached)
        exe = str(c_program(_built(ctx.spec, ctx.plant_class)["design"], program="batch"))
    payload = b"".join(np.asarray(p, dtype=np.float64).tobytes() + np.array([seed, w], dtype=np.uint64).tobytes()
                       for (_, p, seed), w in zip(items, wanted, strict=True))  # fmt: skip
    args = ["--t-end", repr(ctx.t_end), "--every", str(ctx.every), "--band", repr(ctx.band),
            *ctx.batch_args]  # fmt: skip
    if ctx.noise_counts > 0:
        args += ["--noise-counts", repr(float(ctx.noise_counts))]
    if ctx.delay_samples > 0:
        args += ["--delay-samples", str(ctx.delay_samples)]
    res = subprocess.run([exe, *args], input=payload, capture_output=True)
    if res.returncode != 0:
        from ..sim import exit_status

        why = res.stderr.decode(errors="replace").strip()[:200] or "no message"
        raise AdaptiveOfError(f"the C batch failed ({exit_status(res.returncode)}): {why}")
    header, _, body = res.stdout.partition(b"\n")
    names = header.decode().split(",")
    data = np.frombuffer(body, dtype=np.float64)
    n_rec = len(BATCH_FIELDS) + ctx.n_est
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


def sample_range(ctx: RunContext, start: int, stop: int) -> list[tuple[int, list[float], int]]:
    """The runs ``start:stop`` of a campaign (index, plant, noise seed): :func:`sample`'s numbers, drawn here.

    The uniform draws are reached by advancing the generator; the noise seeds (bounded draws of
    variable length) by drawing those before ``start``, a block at a time: milliseconds a task.
    """
    vary, runs, seed = ctx.sampling
    k = len(vary)
    draws = np.random.default_rng(seed)
    draws.bit_generator.advance(start * k)
    u = draws.uniform(-1.0, 1.0, size=(stop - start, k))
    seeds = np.random.default_rng(seed)
    seeds.bit_generator.advance(runs * k)
    for at in range(0, start, MAX_TASK_RUNS):  # the draws before this task's, not kept
        seeds.integers(0, 2**63 - 1, size=min(MAX_TASK_RUNS, start - at), dtype=np.int64)
    mine = seeds.integers(0, 2**63 - 1, size=stop - start, dtype=np.int64)
    p = _plants(ctx.p_values, ctx.p_names, vary, u)
    return [(start + i, [float(v) for v in p[i]], int(mine[i])) for i in range(stop - start)]


def _chunk_range(ctx: RunContext, start: int, stop: int) -> list[dict[str, Any]]:
    """A Dask task given by its runs' range: the arguments stay a few bytes whatever the task's size (the
    distributed client kept every task's arguments: 0.75 MB a task of 2000 runs as lists)."""
    return _chunk(ctx, sample_range(ctx, start, stop))


def _chunk(ctx: RunContext, items: list[tuple[int, list[float], int]]) -> list[dict[str, Any]]:
    """A Dask task: several runs one after the other, so that a task's overhead is spread over them.

    The design's runs go to one process of the C batch (harness/batch.c) that returns per-run
    metrics; a baseline's runs through the Python loop, one after the other.
    """
    if ctx.controller == "design":
        return _chunk_batch(ctx, items)
    out = []
    for index, p, noise_seed in items:
        traj, wall = _one(ctx, p, noise_seed)
        row: dict[str, Any] = {"run": index, "noise_seed": noise_seed}
        row.update({f"p_{n}": v for n, v in zip(ctx.p_names, p, strict=True)})
        summary = traj.summary()
        row.update(metrics(traj, summary))
        row["samples"] = int(traj.stats.samples)
        row["_loop_s"] = wall
        row["_claims"] = [c.claim for c in summary.claims]
        row["_estimates"] = list(summary.final_estimates)
        out.append(row)
    return out


def _chunk_batch(ctx: RunContext, items: list[tuple[int, list[float], int]]) -> list[dict[str, Any]]:
    """A task of the design's runs in one C batch process: rows built from its metrics (or its rows)."""
    from ..sim import loop_trajectory

    cls = ctx.plant_class
    if cls.name not in plants.names():
        plants.register_plant_class(cls)
    # the measured runs need only the truth Function (sent with the task); the rows' path the design
    built = {"truth": ctx.truth} if ctx.fast else _built(ctx.spec, cls)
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
        row.update({f"p_{n}": v for n, v in zip(ctx.p_names, p, strict=True)})
        if raw is None:
            row.update(_fast_row(ctx, true, rec))
        else:
            traj = loop_trajectory(built["design"], built["step"], "c", raw, _batch_stats(ctx, rec))
            truth = dict(zip(traj.truth, true, strict=True))
            traj = replace(traj, truth={k: v for k, v in truth.items() if k in traj.columns})
            summary = traj.summary()
            row.update(metrics(traj, summary))
            row["samples"] = int(traj.stats.samples)
            row["_claims"] = [c.claim for c in summary.claims]
            row["_estimates"] = list(summary.final_estimates)
        samples = row.pop("samples")
        claims = row.pop("_claims")
        row["samples"] = samples
        row["_loop_s"] = wall
        row["_cpu_s"] = cpu
        row["_claims"] = claims
        out.append(row)
    return out


def _batch_stats(ctx: RunContext, rec: np.ndarray) -> LoopStats:
    """The full-rate statistics of a batch run, as the C loop's ``--stats`` line gives them."""
    v = dict(zip(BATCH_FIELDS, (float(x) for x in rec[: len(BATCH_FIELDS)]), strict=True))
    stopped = bool(v["stopped"])
    return LoopStats(int(v["samples"]), ctx.every, int(v["saturated"]), v["peak_u_counts"], stopped,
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
    from ..sim import check_t_end

    if spec.target is None:
        raise SpecError("a Monte Carlo campaign runs the target loop: the spec needs a [target] table",
                        spec.source, "target")  # fmt: skip
    if cs.t_end is not None:
        check_t_end(cs.t_end, spec.target.rate_hz)
    model = plants.get(spec.plant_class).model(spec)
    unknown = _unknown_names(spec)
    for name, _ in cs.vary:
        if name not in model.p_names:
            why = " (an unknown, but not a parameter of the simulated plant)" if name in unknown else ""
            raise SpecError(f"--vary {name}: no such plant parameter{why}; allowed: {', '.join(model.p_names)}")
    return model


def _context(cs: CampaignSpec, d: Derivation, t_end_from: str = "--t-end") -> RunContext:
    """What every task needs (small and picklable): the spec, the loop, the options."""
    from ..sim import c_program

    spec: Spec = d.spec
    model = _validate(cs, spec)
    common = {
        "spec": spec,
        "plant_class": plants.get(spec.plant_class),
        "p_names": tuple(model.p_names),
        "p_values": tuple(float(v) for v in model.p_values),
        "controller": cs.controller,
        "t_end": float(cs.t_end),
        "t_end_from": t_end_from,
        "every": loop.decimation(cs.t_end, spec.target.rate_hz),
        "noise_counts": float(cs.noise_counts),
        "delay_samples": int(cs.delay_samples),
        "sampling": (tuple(cs.vary), int(cs.runs), int(cs.seed)),  # a task draws its own plants (sample_range)
    }
    if cs.controller == "design":
        return RunContext(**common, exe=str(c_program(d.design)), batch_exe=str(c_program(d.design, program="batch")),
                          **_batch_options(d.design))  # fmt: skip
    names = [k for k in plants.get(spec.plant_class).baselines(d.design) if k != "design"]
    if cs.controller not in names:
        raise SpecError(f"--controller {cs.controller}: expected design or one of the class's baselines: "
                        f"{', '.join(names) or 'none'}")  # fmt: skip
    title = plants.get(spec.plant_class).baselines(d.design)[cs.controller].title
    return RunContext(**common, baseline=cs.controller, title=title)


def _batch_options(design: Design) -> dict[str, object]:
    """How harness/batch.c measures a design's runs: its options, and whether the claims come from its numbers.

    The settling signal is the velocity error of a velocity step, the position error of other
    tracking, max |x1_i| when regulating (as :func:`_settle_signal`); the references as the run's
    columns have them (``sim.runs``: the loop's counts reference in the plant's unit, or the
    generator's states). ``fast``: the plant class measures its claims from the batch's numbers
    (``campaign_claims``) and the reference is not an expression of t, so that no run's rows are
    read; otherwise every run's rows come back and the metrics are computed from them.
    """
    from ..codegen import build_step
    from ..sim import SETTLING_BAND, requirements, tracking_of, units_of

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
    wanted, _, saturation = requirements.asked(spec, dict(cls.requirements(spec)))
    args = ["--mode", str(mode), "--r1-index", str(r1_index), "--r2-index", str(r2_index),
            "--r2-offset", repr(r2_offset), "--tail", repr(TAIL_S)]  # fmt: skip
    # the batch's numbers measure these requirements too (the velocity over the last second, the peak command)
    measured = set(wanted) <= {"velocity_band", "peak_command"}
    return {
        "batch_args": tuple(args),
        "fast": hook is not None and known and spec.reference.kind != "expression" and measured,
        "numbers": {
            "tracking": tracking,
            "u_max": spec.target.u_max,
            "velocity_unit": units_of(design)[1],
            "control_unit": units_of(design)[2],
            "requirements": dict(wanted),
            "saturation": saturation,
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
    of work a task at BATCH_STEPS_PER_S, in a whole number of tasks per worker (no worker idle at the end);
    never more than MAX_TASK_RUNS (the client holds a few tasks' rows at a time)."""
    size = math.ceil(runs / (TASKS_PER_WORKER * workers))
    if batch:
        size = min(max(size, math.ceil(TASK_S * BATCH_STEPS_PER_S / max(samples, 1.0))), MAX_TASK_RUNS)
        tasks = math.ceil(math.ceil(runs / size) / workers) * workers  # a whole number of tasks per worker
        size = math.ceil(runs / tasks)
    return max(1, min(size, MAX_TASK_RUNS))


class RunStream:
    """A campaign's runs as their tasks finish: runs.csv written in run order, the summary's numbers in constant memory.

    Tasks may finish in any order; a finished task waits until those before it are written, so the
    file is the same whatever the order (at most the tasks in flight wait). Each metric goes into
    a :class:`~adaptive_of.experiments.sketch.QuantileSketch` (every run) and, for the first
    :data:`SAMPLE_RUNS` runs, into a column kept in memory.

    Parameters
    ----------
    out : text file
        Where runs.csv is written.
    keep : bool
        Also keep every row (``rows``): the library's in-memory campaigns.
    """

    def __init__(self, out: Any, keep: bool = False):
        self.out, self.keep = out, keep
        self.writer = csv.writer(out, lineterminator="\n")
        self.names: list[str] | None = None
        self.rows: list[dict[str, Any]] = []
        self.claims: list[str] = []
        self.estimates: list[str] = []
        self.n = self.passed = self.diverged = self.samples = 0
        self.held: list[int] = []
        self.applicable: list[int] = []  # runs where each claim applies (not applicable counts neither way)
        self.reasons: dict[str, int] = {}  # why runs failed, by reason
        self.cpu_s = 0.0
        self.sketches: dict[str, QuantileSketch] = {}
        self._sample: dict[str, np.ndarray] = {}
        self._pending: dict[int, list[dict[str, Any]]] = {}
        self._next = 0

    def add(self, task: int, rows: list[dict[str, Any]]) -> int:
        """Take the rows of task number ``task`` (numbered from 0); returns the runs written so far."""
        self._pending[task] = rows
        while self._next in self._pending:
            self._write(self._pending.pop(self._next))
            self._next += 1
        return self.n

    @staticmethod
    def measured(row: dict[str, Any]) -> list[str]:
        """The columns summarised by percentiles: the metrics and the estimates' relative errors."""
        return [*METRICS, *[k for k in row if k.endswith("_rel_error")]]

    def _write(self, rows: list[dict[str, Any]]) -> None:
        if not rows:
            return
        loop_s = [r.pop("_loop_s") for r in rows]
        self.cpu_s += sum(r.pop("_cpu_s", 0.0) for r in rows)  # the C batch processes' CPU time (the design's runs)
        claims = [r.pop("_claims") for r in rows][0]  # the plant class's claims, the same for every run
        self.estimates = [r.pop("_estimates", []) for r in rows][0]  # their columns' names, the same too
        if self.names is None:
            self.names = list(rows[0])
            self.writer.writerow(self.names)
            self.claims = claims
            self.held = [0] * len(claims)
            self.applicable = [0] * len(claims)
        cell, names = escape.csv_cell, self.names
        self.writer.writerows([cell(r.get(k)) for k in names] for r in rows)
        self.passed += sum(bool(r["pass"]) for r in rows)
        self.diverged += sum(bool(r["diverged"]) for r in rows)
        self.samples += sum(int(r["samples"]) for r in rows)
        for i in range(len(self.held)):
            self.held[i] += sum(bool(r.get(f"claim_{i + 1}")) for r in rows)
            self.applicable[i] += sum(r.get(f"claim_{i + 1}") is not None for r in rows)
        for r in rows:
            if not r["pass"]:
                why = r.get("fail_reason") or "unknown"
                self.reasons[why] = self.reasons.get(why, 0) + 1
        columns = {m: [math.nan if r.get(m) is None else float(r[m]) for r in rows] for m in self.measured(rows[0])}
        columns["_loop_s"] = loop_s
        for m, values in columns.items():
            self.sketches.setdefault(m, QuantileSketch()).add(values)
        room = SAMPLE_RUNS - min(self.n, SAMPLE_RUNS)
        if room:  # the sample's columns are allocated whole at the first task: the same memory at any --runs
            kept = {**columns, "pass": [float(r["pass"]) for r in rows]}
            kept |= {k: [float(r[k]) for r in rows] for k in rows[0] if k.startswith("p_")}
            for m, values in kept.items():
                column = self._sample.setdefault(m, np.full(SAMPLE_RUNS, np.nan))
                take = values[:room]
                column[self.n : self.n + len(take)] = take
        self.n += len(rows)
        if self.keep:
            self.rows.extend(rows)

    @classmethod
    def of(cls, runs: Sequence[CampaignRun], claims: list[str]) -> RunStream:
        """A stream of finished runs (a campaign's ``runs``), summarised again: its sketches, sample and counts."""
        stream = cls(io.StringIO(), keep=False)
        stream.add(0, [dict(r.as_dict(), _loop_s=0.0, _claims=claims, _estimates=list(r.estimates)) for r in runs])
        return stream

    @property
    def waiting(self) -> int:
        """Tasks finished but not yet written (an earlier one has not finished)."""
        return len(self._pending)

    @property
    def sample(self) -> dict[str, np.ndarray]:
        """The first :data:`SAMPLE_RUNS` runs' columns (metrics, ``pass``, ``p_<name>``), as many as ran."""
        k = min(self.n, SAMPLE_RUNS)
        return {m: v[:k] for m, v in self._sample.items()}

    @property
    def exact(self) -> bool:
        """Every run is in the sample: percentiles and correlations are the exact ones."""
        return self.n <= SAMPLE_RUNS

    def percentiles(self, m: str, qs: tuple[int, ...] = (0, 5, 50, 95, 100)) -> Percentiles:
        """``runs_with_value`` and the percentiles ``p<q>`` of metric ``m`` (finite values only)."""
        sk = self.sketches[m]
        if not sk.count:
            return Percentiles(sk.count)
        if self.exact:
            vals = self.sample[m][np.isfinite(self.sample[m])]
            return Percentiles(sk.count, **{f"p{q}": float(np.percentile(vals, q)) for q in qs})
        return Percentiles(sk.count, **{f"p{q}": sk.quantile(q / 100.0) for q in qs})


def run_campaign(cs: CampaignSpec, client: Any = None, progress: bool = True, argv: list[str] | None = None,
                 derivation: Any = None, folder: str | Path | None = None) -> Campaign:  # fmt: skip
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
    folder : str or Path, optional
        Stream ``runs.csv`` into this folder as the tasks finish and keep no run in memory (the
        command line: memory independent of ``cs.runs``). Without it every row is kept
        (``.runs``) and runs.csv is in ``.files``.

    Returns
    -------
    Campaign
        ``.runs`` (one CampaignRun per run, by run index; empty with ``folder``), ``.summary`` (a
        CampaignSummary: summary.json), ``.files``
        (runs.csv unless streamed, summary.json, histograms.png, pass_fail.png).

    Raises
    ------
    SpecError
        For bad options (an unknown --vary name lists the allowed ones).
    ProofError
        If the design fails a check.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> cs = aof.CampaignSpec("pendulum", runs=4, vary=(("theta_1", 10.0),), t_end=1.0)
    >>> from distributed import Client  # here an in-process one; by default a local cluster of cs.workers processes
    >>> with Client(processes=False, n_workers=1, dashboard_address=None) as client:
    ...     campaign = aof.run_campaign(cs, client=client, progress=False)
    >>> campaign.summary.runs, len(campaign.runs)
    (4, 4)
    """
    import tempfile

    from ..core import Progress
    from ..pipeline import as_derivation, as_spec, require_proof

    refuse_in_worker_start("run_campaign")
    _check(cs)
    t_start = time.perf_counter()
    _validate(cs, as_spec(derivation if derivation is not None else cs.design))  # bad input: before the proofs
    d = as_derivation(derivation if derivation is not None else cs.design)
    require_proof(d, "run a Monte Carlo campaign of")
    t_end_from = "--t-end"
    if cs.t_end is None:  # the design's own run length, as run uses
        from ..sim import run_length

        rl = run_length(d.design)
        cs, t_end_from = replace(cs, t_end=rl.seconds), rl.text()
    ctx = _context(cs, d, t_end_from)
    own = client is None
    t0 = time.perf_counter()
    cluster = None
    if own:
        client, cluster, n_workers = _client(cs)
    else:
        n_workers = max(1, len(client.scheduler_info()["workers"]))
    t_cluster = time.perf_counter() - t0
    scratch = None
    if folder is None:
        scratch = tempfile.TemporaryDirectory(prefix="aof-campaign-")
    where = Path(folder if folder is not None else scratch.name) / "runs.csv"
    try:
        size = task_size(cs.runs, n_workers, cs.t_end * d.spec.target.rate_hz, cs.controller == "design")
        bar = Progress(f"montecarlo {d.spec.name} ({cs.controller})", float(cs.runs),
                       5.0 if progress else 0.0, unit="runs")  # fmt: skip
        with open(where, "w", encoding="utf-8", newline="") as fh:
            stream = RunStream(fh, keep=folder is None)
            t1, c1 = time.perf_counter(), time.process_time()
            _stream_tasks(client, ctx, cs.runs, size, n_workers, stream, bar)
            t_runs, c_runs = time.perf_counter() - t1, time.process_time() - c1
        runs_text = where.read_text(encoding="utf-8") if folder is None else None
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
        if scratch is not None:
            scratch.cleanup()
    timing = CampaignTiming(
        wall_s=round(time.perf_counter() - t_start, 3),
        cluster_start_s=round(t_cluster, 3),
        runs_s=round(t_runs, 3),
        client_cpu_s=round(c_runs, 3),
        runs_per_s=round(cs.runs / t_runs, 3),
        steps_per_s=round(stream.samples / t_runs, 1),
        steps_per_s_per_worker=round(stream.samples / t_runs / n_workers, 1),
        loop_s_median=round(float(stream.percentiles("_loop_s", (50,)).p50), 6),
        batch_cpu_s=round(stream.cpu_s, 3),
        client_peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        steps_per_batch_cpu_s=round(stream.samples / stream.cpu_s, 1) if stream.cpu_s > 0 else None,
        note="the Python loop with the baseline law: much slower than the compiled C loop of the design"
        if cs.controller != "design"
        else "the compiled C batch (harness/batch.c): one process per task, metrics in C",
    )
    summary = _summary(cs, ctx, stream, n_workers, size, argv, timing)
    files: dict[str, str | bytes] = {"runs.csv": runs_text} if runs_text is not None else {}
    files["summary.json"] = escape.json_text(summary.as_dict(), default=str) + "\n"
    from ..sim import estimates as design_estimates

    meanings = [c.shown for c in design_estimates(d.design)]
    files.update(figures(stream, summary, d.spec.name, metric_axes(d.spec, stream.claims, meanings)))
    runs = tuple(CampaignRun.from_row(r, ctx.p_names, stream.estimates, len(stream.claims)) for r in stream.rows)
    return Campaign(cs, runs, summary, files, ctx)


def _stream_tasks(client: Any, ctx: RunContext, runs: int, size: int, workers: int, stream: RunStream,
                  bar: Any) -> None:  # fmt: skip
    """Submit the tasks a few at a time and stream each result as it finishes.

    The context goes to the workers once; a task is its runs' range (it draws its plants itself). At
    most IN_FLIGHT_PER_WORKER tasks a worker are running or waiting, finished, for an earlier one
    (runs.csv is written in run order): a slow task holds back the submissions, never the memory.
    """
    from distributed import as_completed

    window = IN_FLIGHT_PER_WORKER * workers
    shared = client.scatter(ctx, broadcast=True)
    task_of: dict[str, int] = {}
    ranges = enumerate(range(0, runs, size))
    queue = as_completed([])

    def refill() -> None:
        while len(task_of) + stream.waiting < window:
            following = next(ranges, None)
            if following is None:
                return
            task, start = following
            fut = client.submit(_chunk_range, shared, start, min(start + size, runs), pure=False)
            task_of[fut.key] = task
            queue.add(fut)

    refill()
    for fut in queue:
        try:
            rows = fut.result()
        except AdaptiveOfError:
            raise
        except Exception as exc:  # a worker that cannot import adaptive_of, a killed worker: one line
            raise AdaptiveOfError(f"a campaign task failed on a Dask worker: {type(exc).__name__}: {exc}") from exc
        task = task_of.pop(fut.key)
        fut.release()
        bar.update(float(stream.add(task, rows)))
        del rows
        refill()


def likeliest_failure(reasons: dict[str, int], runs: int, t_end: float) -> str | None:
    """When no run passes: the commonest reason and how many runs it stopped (None when some run passes)."""
    if sum(reasons.values()) < runs or not reasons:
        return None
    why, n = max(reasons.items(), key=lambda kv: kv[1])
    hint = {
        "not settled within the horizon": f" (the {t_end:g} s runs are shorter than the loops need: a longer "
        "--t-end shows whether they settle)",
        "diverged": " (a plant the design does not hold: narrow --vary, or retune)",
    }.get(why, "")
    return f"no run passed; the likeliest reason: {why} in {n} of {runs} runs{hint}"


def _rank(x: np.ndarray) -> np.ndarray:
    """Ranks with ties averaged (Spearman's convention), in O(n log n)."""
    x = np.asarray(x)
    order = np.argsort(x, kind="stable")
    xs = x[order]
    starts = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]]) if len(xs) else np.zeros(0, dtype=int)
    ends = np.r_[starts[1:], len(xs)]
    ranks = np.empty(len(x))
    ranks[order] = np.repeat((starts + ends - 1) / 2.0, ends - starts)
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


def _summary(cs: CampaignSpec, ctx: RunContext, stream: RunStream, workers: int, chunk: int,
             argv: list[str] | None, timing: CampaignTiming) -> CampaignSummary:  # fmt: skip
    n = stream.n
    measured = [m for m in stream.sketches if not m.startswith("_")]
    score = np.array(stream.sample["final_error"], dtype=float)
    influence = {name: round(rank_correlation(np.array(stream.sample[f"p_{name}"]), score), 6) for name, _ in cs.vary}
    design = ctx.spec.source if not isinstance(cs.design, str | Path) else str(cs.design)
    options = CampaignOptions(design, cs.runs, {k: f"{v:g}%" for k, v in cs.vary}, cs.noise_counts, cs.delay_samples,
                              cs.controller, cs.seed, cs.t_end, cs.workers, cs.scheduler)  # fmt: skip
    method = "exact (every run)" if stream.exact else (
        f"streaming sketch of every run, within {100 * QuantileSketch().accuracy:g} % of the exact value (p0 and "
        "p100 exact)")  # fmt: skip
    claims = tuple(ClaimRate(f"claim_{i + 1}", c, stream.applicable[i],
                             stream.held[i] / stream.applicable[i] if stream.applicable[i] else None)
                   for i, c in enumerate(stream.claims))  # fmt: skip
    return CampaignSummary(
        design=ctx.spec.name,
        controller=cs.controller,
        loop="compiled C target loop" if cs.controller == "design" else f"Python loop, baseline {ctx.title}",
        runs=n,
        passed=int(stream.passed),
        pass_fraction=stream.passed / n,
        diverged=int(stream.diverged),
        seed=cs.seed,
        options=options,
        command_line=None if argv is None else tuple(argv),
        nominal=dict(zip(ctx.p_names, ctx.p_values, strict=True)),
        percentiles={m: stream.percentiles(m) for m in measured},
        percentile_method=method,
        rank_correlation_with_final_error=influence,
        rank_correlation_runs=len(score),
        workers=workers,
        runs_per_task=chunk,
        claims=claims,
        t_end=ctx.t_end,
        t_end_from=ctx.t_end_from,
        failures=dict(stream.reasons),
        likeliest_failure=likeliest_failure(stream.reasons, n, ctx.t_end),
        timing=timing,
    )


def runs_csv(rows: list[dict[str, Any]]) -> str:
    """runs.csv: one row per run (floats round-trip; an empty cell is a run that never settled)."""
    buf = io.StringIO()
    names = list(rows[0])
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for r in rows:
        w.writerow([escape.csv_cell(r.get(k)) for k in names])
    return buf.getvalue()


def metric_axes(spec: Spec, claims: list[str], meanings: list[str]) -> dict[str, tuple[str, str, list]]:
    """What each histogram shows: metric -> (quantity, unit, thresholds), a threshold (value, kind, text).

    The thresholds are what a run is judged by: the saturation and a peak-command requirement on
    |u|, the claims' band on the final error (a run passes when every claim holds), the
    requirements' settling time and velocity band; the 1 % of the estimates' convergence claim
    (which applies only under persistent excitation) on their relative errors.
    """
    from ..sim import DEFAULT_BAND_COUNTS, asked
    from ..sim import plotkit as kit

    t = spec.target
    pu, uu = t.position_unit, t.u_unit
    vu = f"{pu}/s"
    wanted, _, saturation = asked(spec, dict(plants.get(spec.plant_class).requirements(spec)))
    velocity = spec.reference.velocity
    tracking = spec.reference.kind != "none"
    if velocity:
        band, e_unit, signal = wanted.get("velocity_band"), vu, "x2 - r2"
    else:
        counts = wanted.get("position_band_counts", DEFAULT_BAND_COUNTS)
        band = wanted.get("position_band", counts / t.counts_per_position_unit)
        e_unit, signal = pu, "x1 - r1" if tracking else "x1"
    peak = [(t.u_max, "saturation", f"saturation {kit.number(t.u_max, uu)}")]
    if "peak_command" in wanted:
        peak.append((wanted["peak_command"], "requirement", f"requirement {kit.number(wanted['peak_command'], uu)}"))
    no_sat = saturation or any("saturation" in c for c in claims)
    settle = [(wanted["settling_time"], "requirement", f"requirement {wanted['settling_time']:g} s")
              ] if "settling_time" in wanted else []  # fmt: skip
    vband = wanted.get("velocity_band")
    out = {
        "peak_abs_u": ("peak |u|", uu, peak),
        "saturated_samples": ("saturated samples", "count",
                              [(0.5, "pass", "pass: no sample saturated")] if no_sat else []),  # fmt: skip
        "settling_time_s": (f"settling time of {signal}", "s", settle),
        "max_abs_e_after_settling": (f"max |{'x2 - r2' if tracking else 'x2'}| after settling", vu,
                                     [(vband, "requirement", f"requirement {kit.number(vband, vu)}")] if vband else []),
        "final_error": (f"final error: max |{signal}| over the last second", e_unit,
                        [(band, "pass", f"pass: within {kit.number(band, e_unit)}")] if band else []),
    }  # fmt: skip
    for i, meaning in enumerate(meanings, 1):
        out[f"est_{i}_rel_error"] = (f"relative error of the estimate of {meaning}", "1",
                                     [(0.01, "pass", "1 %: the convergence claim (with excitation)")])  # fmt: skip
    return out


def figures(stream: RunStream, summary: CampaignSummary, name: str,
            axes_info: dict[str, tuple[str, str, list]] | None = None) -> dict[str, bytes]:  # fmt: skip
    """histograms.png of the metrics (every run, from the sketches; each in its unit, its thresholds drawn) and
    pass_fail.png over the two most influential varied parameters (the sampled runs)."""
    from ..sim import plotkit as kit

    hist, scatter = campaign_figures(stream, summary, name, axes_info)
    return {"histograms.png": kit.png_bytes(hist), "pass_fail.png": kit.png_bytes(scatter)}


def campaign_figures(stream: RunStream, summary: CampaignSummary, name: str,
                     axes_info: dict[str, tuple[str, str, list]] | None = None) -> tuple[Any, Any]:  # fmt: skip
    """The two figures of a campaign, as matplotlib Figures: the metrics' histograms and pass / fail."""
    from ..sim import plotkit as kit

    n = stream.n
    info = axes_info or {}
    sketches = {m: sk for m, sk in stream.sketches.items() if not m.startswith("_")}
    shown = [m for m, sk in sketches.items() if sk.count or m.endswith("_rel_error")]
    cols = 3
    nrows = math.ceil(len(shown) / cols)
    fig, axes = kit.figure(3.6 * cols, 2.9 * nrows, nrows, cols)
    axes = axes.ravel()
    for ax, m in zip(axes, shown, strict=False):
        sk = stream.sketches[m]
        counts, edges = sk.histogram(min(30, max(5, sk.count // 5)))
        quantity, unit, thresholds = info.get(m, (m, "spec units", []))
        kit.histogram(ax, counts, edges, quantity, unit, thresholds, missing=n - sk.count)
    for ax in axes[len(shown) :]:
        ax.set_visible(False)
    kit.title(fig, f"{name}: {summary.runs} sampled runs ({summary.controller}), pass fraction "
                   f"{summary.pass_fraction:.3g}: each metric over the runs, with what a run is judged by",
              "A run passes when it does not diverge and every claim of its plant class holds (the final error "
              "within the claims' band, no saturation where that is claimed); requirements as the spec asks "
              "them.")  # fmt: skip
    hist = fig
    infl = summary.rank_correlation_with_final_error
    top = sorted(infl, key=lambda k: -abs(infl[k]))[:2]
    fig, axes = kit.figure(6.5, 5)
    ax = axes[0, 0]
    s = stream.sample
    ok = np.array(s["pass"], dtype=bool)
    of = "" if stream.exact else f" (the first {len(ok)} of {n} runs)"
    if top:
        x = np.array(s[f"p_{top[0]}"])
        y = np.array(s[f"p_{top[1]}"]) if len(top) > 1 else np.minimum(np.array(s["final_error"]), 1e300)
        ax.scatter(x[ok], y[ok], s=14, c="C2", label=f"pass ({int(ok.sum())})")
        ax.scatter(x[~ok], y[~ok], s=18, c="C3", marker="x", label=f"fail ({int((~ok).sum())})")
        final = info.get("final_error", ("final error", "spec units", []))
        kit.label(ax, x=(f"{top[0]} (rank correlation with the final error {infl[top[0]]:+.2f})", "spec units"),
                  y=(f"{top[1]} ({infl[top[1]]:+.2f})", "spec units") if len(top) > 1 else final[:2])  # fmt: skip
        if len(top) == 1:
            ax.set_yscale("symlog")
        kit.legend(ax)
    else:
        ax.text(0.5, 0.5, f"no parameter varied: {stream.passed} of {n} runs pass", ha="center",
                transform=ax.transAxes)  # fmt: skip
    kit.title(fig, f"{name}: pass / fail of each run over the two most influential sampled parameters{of}")
    return hist, fig


def text(c: Campaign) -> str:
    """The campaign's few lines for a terminal."""
    s, t = c.summary, c.summary.timing
    lines = [
        f"{s.design} montecarlo ({s.loop}): {s.runs} runs of {s.t_end:g} s ({s.t_end_from}), "
        f"pass {s.passed}/{s.runs} ({100 * s.pass_fraction:.1f} %), diverged {s.diverged}, seed {s.seed}",
        f"wall {t.wall_s:.1f} s (cluster {t.cluster_start_s:.1f} s), {t.runs_per_s:.3g} runs/s, "
        f"{t.steps_per_s_per_worker:.3g} steps/s per worker on {s.workers} workers; {t.note}",
    ]
    for m in ("peak_abs_u", "settling_time_s", "max_abs_e_after_settling", "final_error"):
        q = s.percentiles[m]
        if q.p50 is not None:
            lines.append(f"  {m}: median {q.p50:.4g}, 5-95 % {q.p5:.4g} .. {q.p95:.4g}")
    for c in s.claims:
        if c.held_fraction is None:
            lines.append(f"    not applicable in any run: {c.claim}")
        else:
            lines.append(f"  {100 * c.held_fraction:5.1f} % of {c.applicable_runs} runs: {c.claim}")
    if s.likeliest_failure:
        lines.append(f"  {s.likeliest_failure}")
    if s.rank_correlation_with_final_error:
        infl = ", ".join(f"{k} {v:+.2f}" for k, v in s.rank_correlation_with_final_error.items())
        lines.append(f"  rank correlation with the final error: {infl}")
    return "\n".join(lines)
