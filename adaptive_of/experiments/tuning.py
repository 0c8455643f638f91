"""Gain tuning: search a design's numbers, within the proof's constraints, to meet its requirements on the C loop.

The search is CMA-ES (the ``cma`` package) over the logarithms of the design numbers of
``[design]`` (alpha, eta, lambda, nu, k, the learning rates ...). Why CMA-ES: the objective is
the quantised, saturated C loop, whose cost is piecewise constant in the gains (encoder counts,
DAC codes) and has no useful gradient; with a handful of numbers CMA-ES converges in tens of
evaluations, is invariant to the scale of each number (it adapts a covariance), and needs no
derivative. Every candidate is a full design: it must derive with every check passing and the
report's parameter conditions holding, else it is infeasible (the proof's constraints are hard
constraints); a feasible candidate runs the C target loop on the nominal plant and on the
sampled plants of a campaign (``--vary``, the same sampling as Monte Carlo), in parallel on Dask.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import AdaptiveOfError, DesignError, JSONObject, Progress, Result, SpecError, escape
from ..sim import RequirementResult, RunSummary
from ..spec import DESIGNS_DIR, Spec

if TYPE_CHECKING:
    from ..pipeline import Derivation

MAX_EVALUATIONS = 10_000
INFEASIBLE = 1e6  # the cost of a candidate that does not derive, violates a condition or diverges
FACTOR = 100.0  # each number is searched within a factor of 100 of the spec's ...
AUTO_DECADES = 3.0  # ... and a number the tool chose (gamma = "auto") within 3 decades of its choice
SIGMA = 0.7  # CMA-ES's first step in ln of a number (a factor 2) ...
AUTO_SIGMA = math.log(10.0)  # ... and a decade for a number the tool chose


@dataclass(frozen=True)
class TuneSpec:
    """What a tuning searches.

    Parameters
    ----------
    design : str, Path, Spec or Derivation
        A built-in design name, a spec path, or a spec or derivation read from a file (tune rewrites
        that file's text into ``tuned.toml``); the spec needs a [target].
    runs : int
        Sampled plants besides the nominal one.
    vary : tuple of (str, float)
        ``(name, percent)`` of the plant parameters sampled (as ``montecarlo --vary``).
    budget_s : float
        Wall-clock budget of the search, seconds.
    t_end : float, optional
        Seconds of each C-loop run; None (the default): the design's own run length, the one ``run`` uses.
    seed : int
        Seed of the search and of the sampling.
    workers, scheduler
        The Dask cluster, as for a campaign.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> aof.TuneSpec("cmg_rotor", budget_s=60.0).budget_s
    60.0
    """

    design: str | Path | Spec | Derivation
    runs: int = 0
    vary: tuple[tuple[str, float], ...] = ()
    budget_s: float = 120.0
    t_end: float | None = None
    seed: int = 0
    workers: int | None = None
    scheduler: str | None = None


@dataclass(frozen=True)
class TuningStep(Result):
    """One evaluated candidate of a search: its cost, whether it derived and proved, whether it met every
    requirement on the nominal plant."""

    evaluation: int
    cost: float
    feasible: bool
    met: bool


@dataclass(frozen=True)
class TuningSummary(Result):
    """tuning.json: the search's outcome, the numbers before and after, the requirements and the cost's history
    (:meth:`as_dict`, fields in the file's order)."""

    design: str
    met_on_nominal: bool
    pass_fraction: float
    plants: int
    evaluations: int
    feasible_evaluations: int
    wall_s: float
    workers: int
    optimizer: str
    numbers_before: dict[str, float | list[float]]
    numbers_after: dict[str, float | list[float]]
    chosen_by_the_tool: tuple[str, ...]  # the numbers the tool chose (gamma = "auto"), design.<key>
    search: str
    t_end: float
    t_end_from: str
    requirements_before: tuple[RequirementResult, ...]  # on the nominal plant
    requirements_after: tuple[RequirementResult, ...]
    cost_before: float
    cost_after: float
    cost_definition: str
    history: tuple[TuningStep, ...]


@dataclass(frozen=True)
class Tuning(Result):
    """A finished search: the best numbers, before/after per requirement, the files to write (:meth:`as_dict`:
    tuning.json)."""

    spec: TuneSpec
    met: bool
    numbers: dict[str, float | list[float]]
    summary: TuningSummary
    files: dict[str, str | bytes] = field(repr=False)

    def as_dict(self) -> JSONObject:
        """tuning.json (as written: non-finite numbers null, other values as text)."""
        return json.loads(escape.json_text(self.summary.as_dict(), default=str))


def _tunable(spec: Spec) -> list[tuple[str, int | None, float]]:
    """(key, index or None, value) of every positive design number a search may change."""
    out = []
    for key, value in spec.design.items():
        if isinstance(value, float):
            out.append((key, None, value))
        elif isinstance(value, tuple) and value and all(isinstance(v, float) for v in value):
            out += [(key, i, v) for i, v in enumerate(value)]
    return out


def _span(spec: Spec, names: list[tuple[str, int | None, float]]) -> np.ndarray:
    """How far (ln) each number may move: FACTOR, or AUTO_DECADES decades for a number the tool chose."""
    chosen = {a.key for a in spec.auto}
    return np.array([AUTO_DECADES * math.log(10.0) if _key(k, i) in chosen else math.log(FACTOR) for k, i, _ in names])


def _key(key: str, index: int | None) -> str:
    """A design number's name as the spec would write it (``design.gamma[2]``)."""
    return f"design.{key}" + ("" if index is None else f"[{index + 1}]")


def _numbers(base: dict[str, Any], names: list[tuple[str, int | None, float]], x: np.ndarray,
             span: np.ndarray | None = None) -> dict[str, Any]:  # fmt: skip
    """The [design] table of a candidate: each tunable number times exp(x_i), x_i within its span."""
    design = copy.deepcopy(base)
    span = np.full(len(names), math.log(FACTOR)) if span is None else span
    for (key, index, v0), xi, w in zip(names, x, span, strict=True):
        value = float(v0 * math.exp(float(np.clip(xi, -w, w))))
        if index is None:
            design[key] = value
        else:
            design[key][index] = value
    return design


#: The cost of a candidate, as tuning.json and convergence.png state it (:func:`_cost`).
COST_DEFINITION = (
    "cost = sum over the runs and requirements of max(0, ln(measured/limit)) + 0.001 min(measured/limit, 1); a band "
    "never met adds 10, saturation ln(1 + saturated samples), a diverged run 1e5, a candidate that does not derive or "
    "prove 1e6: never negative, at most 0.001 per requirement and run when all are met"
)


def _cost(summaries: list[RunSummary]) -> tuple[float, int]:
    """The sum over runs of each requirement's shortfall (log of measured over limit, where above), and
    how many runs meet every requirement; a tie-break of 1e-3 min(measured/limit, 1) pulls below the
    limits and keeps the cost non-negative (:data:`COST_DEFINITION`)."""
    total, passed = 0.0, 0
    for s in summaries:
        if s.diverged:
            total += INFEASIBLE / 10
            continue
        ok = True
        for r in s.requirements:
            limit, measured = r.limit, r.measured
            if r.status in ("not applicable", "not measured"):  # counts neither way
                continue
            if measured is None:  # never settled
                total += 10.0
                ok = False
                continue
            if r.requirement == "no_saturation":
                total += math.log1p(measured)
                ok &= measured == 0
                continue
            ratio = (measured + 1e-12) / max(limit, 1e-12)
            total += max(0.0, math.log(ratio)) + 1e-3 * min(ratio, 1.0)
            ok &= bool(r.held)
        passed += ok
    return total, passed


def evaluate(data: dict[str, Any], source: str, p_sets: list[list[float]], t_end: float) -> dict[str, Any]:
    """One candidate, in a worker: derive it (every check), build its C loop, run it on every plant.

    Returns
    -------
    dict
        ``feasible``, ``why`` (when not), ``cost``, ``passed`` (runs meeting every requirement),
        and the nominal run's requirements (``requirements``).
    """
    from ..pipeline import derive, spec_from_dict
    from ..sim import decimation
    from ..sim import runs as sim_runs

    try:
        spec = spec_from_dict(data, source)
        d = derive(spec)
        d.design.require_constraints()
    except (SpecError, DesignError) as exc:
        return {"feasible": False, "why": str(exc), "cost": INFEASIBLE, "passed": 0}
    if not d.passed:
        return {"feasible": False, "why": f"fails {', '.join(d.failed)}", "cost": INFEASIBLE, "passed": 0}
    from ..codegen import build_step

    step = build_step(d.design)
    exe = sim_runs.c_program(d.design)
    every = decimation(t_end, spec.target.rate_hz)
    summaries = []
    for p in p_sets:
        args = ["--p", ",".join(repr(float(v)) for v in p)] if p else []
        # the requirements on every sample, as run measures them
        summaries.append(sim_runs.measured_c_run(d.design, step, exe, t_end, every, *args).summary())
    cost, passed = _cost(summaries)
    nominal = summaries[0].as_dict()  # the tuning's record (JSON, sent back from the worker)
    return {"feasible": True, "cost": cost, "passed": passed, "requirements": nominal["requirements"],
            "claims": nominal["claims"]}  # fmt: skip


def _check(ts: TuneSpec) -> None:
    if not (isinstance(ts.budget_s, (int, float)) and math.isfinite(ts.budget_s) and ts.budget_s > 0):
        raise SpecError(f"--budget-s must be a positive number of seconds, got {ts.budget_s!r}")
    if not (isinstance(ts.runs, int) and 0 <= ts.runs <= 1000):
        raise SpecError(f"--runs must be a whole number from 0 to 1000, got {ts.runs!r}")
    if ts.t_end is not None and not (isinstance(ts.t_end, (int, float)) and math.isfinite(ts.t_end)
                                     and 0 < ts.t_end <= 3600):  # fmt: skip
        raise SpecError(f"--t-end must be a positive number of seconds up to 3600, got {ts.t_end!r}")
    if ts.vary and ts.runs == 0:
        raise SpecError("--vary samples plants: give --runs N as well")


def tune(ts: TuneSpec, client: Any = None, progress: bool = True) -> Tuning:
    """Search the design numbers of a spec to meet its requirements on the quantised C loop.

    Parameters
    ----------
    ts : TuneSpec
        The spec, the sampled plants, the budget.
    client : distributed.Client, optional
        An existing Dask client; else one is made from ``ts.workers`` / ``ts.scheduler``.
    progress : bool
        A progress bar on a terminal (stderr).

    Returns
    -------
    Tuning
        ``met`` is True when the best numbers meet every requirement on the nominal plant.

    Raises
    ------
    SpecError
        For bad options or a spec without [target]; ProofError-like refusal is a feasible search
        that never finds a candidate (``met`` False).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> from distributed import Client  # here an in-process one; by default a local cluster of ts.workers processes
    >>> with Client(processes=False, n_workers=1, dashboard_address=None) as client:
    ...     tuning = aof.tune(aof.TuneSpec("pendulum", budget_s=1.0), client=client, progress=False)
    >>> tuning.met
    True
    """
    import cma

    from .. import plants
    from ..pipeline import as_spec
    from .montecarlo import connect, refuse_in_worker_start, sample

    refuse_in_worker_start("tune")
    _check(ts)
    spec = as_spec(ts.design)
    if spec.target is None:
        raise SpecError("tune runs the C target loop: the spec needs a [target] table", spec.source, "target")
    text = _spec_text(spec)
    data = tomllib.loads(text)
    names = _tunable(spec)
    if not names:
        raise SpecError("the spec's [design] has no number to tune", spec.source, "design")
    model = plants.get(spec.plant_class).model(spec)
    for name, _ in ts.vary:
        if name not in model.p_names:
            raise SpecError(f"--vary {name}: no such plant parameter; allowed: {', '.join(model.p_names)}")
    p, _ = sample(tuple(model.p_names), tuple(model.p_values), ts.vary, ts.runs, ts.seed) if ts.runs else ([], None)
    p_sets = [list(model.p_values)] + [list(map(float, row)) for row in p]
    # the numbers as the spec resolves them (gamma = "auto": the tool's choice), the centre of the search
    base = {k: (list(v) if isinstance(v, tuple) else v) for k, v in spec.design.items() if k in data["design"]}
    span = _span(spec, names)
    t_end, t_end_from = _run_length(spec, ts.t_end)
    t0 = time.perf_counter()
    own = client is None
    cluster = None
    if own:
        client, cluster, n_workers = connect(ts.workers, ts.scheduler)
    else:
        n_workers = max(1, len(client.scheduler_info()["workers"]))
    history: list[dict[str, Any]] = []
    try:

        def run(xs: list[np.ndarray]) -> list[dict[str, Any]]:
            cands = [dict(data, design=dict(data["design"], **_numbers(base, names, x, span))) for x in xs]
            futures = client.map(evaluate, cands, [spec.source] * len(cands), [p_sets] * len(cands),
                                 [float(t_end)] * len(cands), pure=False)  # fmt: skip
            try:
                return client.gather(futures)
            except AdaptiveOfError:
                raise
            except Exception as exc:  # a worker that fails: one line
                raise AdaptiveOfError(f"a tuning task failed on a Dask worker: {type(exc).__name__}: {exc}") from exc

        start = run([np.zeros(len(names))])[0]
        history.append({"x": [0.0] * len(names), **start})
        bar = Progress(f"tune {spec.name}", float(ts.budget_s), float(ts.budget_s) if progress else 0.0)
        popsize = max(4, 2 * n_workers)
        chosen = {a.key for a in spec.auto}
        stds = [AUTO_SIGMA if _key(k, i) in chosen else SIGMA for k, i, _ in names]
        es = cma.CMAEvolutionStrategy(
            np.zeros(len(names)), 1.0,
            {"seed": ts.seed + 1, "popsize": popsize, "bounds": [list(-span), list(span)], "CMA_stds": stds,
             "verbose": -9},
        )  # fmt: skip
        done = _met(start, len(p_sets))
        while not done and time.perf_counter() - t0 < ts.budget_s and len(history) < MAX_EVALUATIONS:
            xs = es.ask()
            results = run(xs)
            es.tell(xs, [r["cost"] for r in results])
            for x, r in zip(xs, results, strict=True):
                history.append({"x": [float(v) for v in x], **r})
            bar.update(min(time.perf_counter() - t0, float(ts.budget_s)))
            done = any(_met(r, len(p_sets)) for r in results)
        bar.update(float(ts.budget_s))
    finally:
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - t0
    best = min(history, key=lambda h: (not _met(h, len(p_sets)), not _met(h, 1), h["cost"]))
    design = _numbers(base, names, np.array(best["x"]), span)
    tuned = tuned_toml(text, design, base, {a.key for a in spec.auto})
    met = _met(best, 1) and best["feasible"]
    summary = _summary(spec, names, base, design, start, best, history, len(p_sets), met, wall, n_workers, t_end,
                       t_end_from)  # fmt: skip
    files = {
        "tuned.toml": tuned,
        "tuning.json": escape.json_text(summary.as_dict(), default=str) + "\n",
        "convergence.png": _figure(summary),
    }
    return Tuning(ts, met, {k: design[k] for k, _, _ in names}, summary, files)


def _run_length(spec: Spec, t_end: float | None) -> tuple[float, str]:
    """Each C-loop run's seconds and where the number comes from: --t-end, else the design's own run length."""
    if t_end is not None:
        return t_end, "--t-end"
    from ..pipeline import derive
    from ..sim import run_length

    rl = run_length(derive(spec).design)
    return rl.seconds, rl.text()


def _requirements(record: dict[str, Any]) -> tuple[RequirementResult, ...]:
    """The nominal run's requirements of a candidate's record (their JSON, sent back from the worker)."""
    return tuple(RequirementResult(r["requirement"], r["limit"], r["unit"], r["measured"], r["status"], r["text"])
                 for r in record.get("requirements", []))  # fmt: skip


def _summary(spec: Spec, names: list, base: dict[str, Any], design: dict[str, Any], start: dict[str, Any],
             best: dict[str, Any], history: list[dict[str, Any]], n_plants: int, met: bool, wall: float,
             n_workers: int, t_end: float, t_end_from: str) -> TuningSummary:  # fmt: skip
    """tuning.json: the search's outcome, the numbers before and after, the requirements and the cost's history."""
    return TuningSummary(
        design=spec.name,
        met_on_nominal=met,
        pass_fraction=best["passed"] / n_plants if best["feasible"] else 0.0,
        plants=n_plants,
        evaluations=len(history),
        feasible_evaluations=sum(h["feasible"] for h in history),
        wall_s=round(wall, 3),
        workers=n_workers,
        optimizer="CMA-ES (cma) over log(design numbers), every candidate derived and proved",
        numbers_before={k: base[k] for k, _, _ in names},
        numbers_after={k: design[k] for k, _, _ in names},
        chosen_by_the_tool=tuple(sorted(a.key for a in spec.auto if a.key.startswith("design."))),
        search=f"CMA-ES in ln of each number: within a factor {FACTOR:g} of the spec's, within "
        f"{AUTO_DECADES:g} decades of a number the tool chose (its first step a decade)",
        t_end=t_end,
        t_end_from=t_end_from,
        requirements_before=_requirements(start),
        requirements_after=_requirements(best),
        cost_before=start["cost"],
        cost_after=best["cost"],
        cost_definition=COST_DEFINITION,
        history=tuple(TuningStep(i, h["cost"], h["feasible"], _met(h, 1)) for i, h in enumerate(history)),
    )


def _spec_text(spec: Spec) -> str:
    """The text of the file a spec was read from (tune rewrites it), found by its source and checked by its hash.

    Raises
    ------
    SpecError
        For a spec made from a string or a dict, or whose file has changed since it was read.
    """
    for path in (DESIGNS_DIR / spec.source, Path(spec.source)):
        if path.is_file():
            raw = path.read_bytes()
            if hashlib.sha256(raw).hexdigest() == spec.sha256:
                return raw.decode("utf-8")
    raise SpecError(
        "tune rewrites the spec's own file into tuned.toml, and no file with this spec's text is at "
        "its source: give the file's path (a spec made from a string or a dict has none)",
        spec.source,
    )


def _met(result: dict[str, Any], plants_needed: int) -> bool:
    """Does a candidate meet every requirement on the nominal plant (and on ``plants_needed`` plants)?"""
    if not result.get("feasible"):
        return False
    nominal = not any(r.get("status", "holds" if r["held"] else "fails") == "fails"
                      for r in result.get("requirements", []))  # fmt: skip
    return nominal and result["passed"] >= plants_needed


def _format(value: float | list[float]) -> str:
    """TOML of a number or an array, to the last bit (the rewritten spec is the one evaluated)."""
    if isinstance(value, list):
        return "[" + ", ".join(repr(float(v)) for v in value) + "]"
    return repr(float(value))


def tuned_toml(text: str, design: dict[str, Any], before: dict[str, Any], chosen: set[str] | None = None) -> str:
    """The spec's text with the [design] numbers replaced, each changed line saying what it was (for a number the
    tool chose, ``"auto"`` and its choice: ``chosen`` names them, ``design.gamma[2]``).

    Raises
    ------
    AdaptiveOfError
        When a number's line cannot be found (a layout this rewrite does not handle).
    """
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.strip() == "[design]"), None)
    if start is None:
        raise AdaptiveOfError("tune writes tuned.toml from the spec's [design] table, which it did not find")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")), len(lines))
    for key, value in design.items():
        if value == before.get(key) or not isinstance(value, (float, list)):
            continue
        pattern = re.compile(rf"^(\s*){re.escape(key)}\s*=\s*([^#]*?)\s*(#.*)?$")
        for i in range(start + 1, end):
            m = pattern.match(lines[i])
            if m:
                was = m.group(2)
                if "auto" in was and chosen:
                    was += f" = {_format(before[key])}"
                lines[i] = f"{m.group(1)}{key} = {_format(value)}  # tuned by adaptive-of tune; was {was}"
                break
        else:
            raise AdaptiveOfError(f"tune cannot find the line of design.{key} to rewrite")
    out = "\n".join(lines) + "\n"
    check = tomllib.loads(out)["design"]
    for key, value in design.items():
        if isinstance(value, (float, list)) and check[key] != value:
            raise AdaptiveOfError(f"tune's rewrite of design.{key} does not read back")
    return out


def _changed(lines: list[str], same: list[str], name: str, before: float, after: float, auto: bool) -> None:
    """One line for a number the search changed (and the factor), or its name among the unchanged ones."""
    if after == before:
        same.append(name)
        return
    lines.append(f"  {name}: {before:.4g}{' (auto)' if auto else ''} -> {after:.4g} (x{after / before:.3g})")


def _figure(summary: TuningSummary) -> bytes:
    from ..sim import plotkit as kit

    return kit.png_bytes(convergence_figure(summary))


def convergence_figure(summary: TuningSummary):  # noqa: ANN201 - a Figure
    """convergence.png: each candidate's cost, those meeting every requirement marked, the best so far."""
    from ..sim import plotkit as kit

    fig, axes = kit.figure(7, 4)
    ax = axes[0, 0]
    hist = summary.history
    best, run = [], math.inf
    for h in hist:
        run = min(run, h.cost)
        best.append(run)
    for label, color, keep in (("candidate (feasible)", "C0", lambda h: h.feasible and not h.met),
                               ("candidate meeting every requirement", "C2", lambda h: h.met)):  # fmt: skip
        pts = [(h.evaluation, h.cost) for h in hist if keep(h)]
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=12, c=color, label=label)
    ax.plot(range(len(best)), best, "C3-", label="best so far")
    costs = [h.cost for h in hist]
    if costs and min(costs) > 0 and max(costs) / min(costs) > 1e3:  # decades apart: a log axis, with its numbers
        ax.set_yscale("log")
    kit.label(ax, x=("evaluation", "count"), y=("cost", "1"))
    kit.legend(ax)
    title = (f"{summary.design}: tuning the design numbers on the quantised C loop, {summary.evaluations} "
             f"evaluations in {summary.wall_s:.0f} s")  # fmt: skip
    return kit.title(fig, title, COST_DEFINITION)


def text(result: Tuning) -> str:
    """The tuning's few lines for a terminal: the numbers and each requirement before and after."""
    s = result.summary
    lines = [
        f"{s.design} tune: {'meets' if result.met else 'does NOT meet'} every requirement on the nominal plant; "
        f"pass {s.pass_fraction:.3g} of {s.plants} plants; {s.evaluations} evaluations "
        f"({s.feasible_evaluations} feasible) in {s.wall_s:.1f} s on {s.workers} workers",
    ]
    chosen = set(s.chosen_by_the_tool)
    same = []
    for k, v in s.numbers_after.items():
        old = s.numbers_before[k]
        if isinstance(v, list):
            for i, (a, b) in enumerate(zip(old, v, strict=True)):
                name = f"{k}[{i + 1}]"
                _changed(lines, same, name, a, b, f"design.{name}" in chosen)
        else:
            _changed(lines, same, k, old, v, f"design.{k}" in chosen)
    if same:
        lines.append(f"  unchanged: {', '.join(same)}")
    lines.append(f"  each run {s.t_end:g} s ({s.t_end_from}); {s.search}")
    before = {r.requirement: r for r in s.requirements_before}
    for r in s.requirements_after:
        b = before.get(r.requirement)
        was = "n/a" if b is None or b.measured is None else f"{b.measured:.4g}"
        now = "n/a" if r.measured is None else f"{r.measured:.4g}"
        verdict = "holds" if r.held else "FAILS"
        lines.append(f"  {r.requirement} <= {r.limit:g} {r.unit}: {was} -> {now} ({verdict})")
    return "\n".join(lines)
