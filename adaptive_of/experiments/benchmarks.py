"""Benchmarks (printed numbers, never tests): the generated step against the alternatives, in one run."""

from __future__ import annotations

import math
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

import casadi as ca
import sympy as sp

from ..codegen import (
    HARNESS,
    Generated,
    banner,
    build_loop,
    build_step,
    casadi_code,
    flags,
    generate,
    plant_function,
    plant_substeps,
    target_header,
)
from ..core import AdaptiveOfError, DesignError, JSONObject, Result, SpecError, symbol, to_sympy
from ..pipeline import build_design, derive, load_spec, parse_spec
from ..plants import HEADLINE_DESIGN
from ..plants import get as plant_class
from ..sim import simulate, state_column
from ..spec import builtin_names

if TYPE_CHECKING:
    from ..codegen import Step
    from ..design import Design
    from ..spec import Spec

STEPS, REPS = 1_000_000, 7
FINE_SUBSTEPS = 64  # the reference the loop's plant integration is measured against
DERIVE_AXES = (4, 8, 16, 32)  # generated coupled plants of derive_scaling
MC_REPEATS = 3  # campaigns per cluster size, the fastest kept
TRANSCENDENTAL = {ca.OP_TANH, ca.OP_EXP, ca.OP_LOG, ca.OP_LOG1P, ca.OP_SQRT, ca.OP_SIN, ca.OP_COS, ca.OP_TAN,
                  ca.OP_SINH, ca.OP_COSH, ca.OP_POW, ca.OP_EXPM1}  # fmt: skip
STRICT = [*flags.STRICT, "-O2"]


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": ca.__version__,
        "gcc": gcc[0] if gcc else None,
    }


def op_counts(fun: ca.Function) -> dict[str, Any]:
    names = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}
    counts = Counter(fun.instruction_id(k) for k in range(fun.n_instructions()))
    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}
    ops = sum(v for k, v in counts.items() if k not in skip)
    trans = {names[k]: v for k, v in counts.items() if k in TRANSCENDENTAL}
    return {"operations": ops, "transcendentals": sum(trans.values()), "transcendental_calls": trans}


def _median_ns(call, n: int, reps: int = 5) -> float:  # noqa: ANN001 - a callable
    per = []
    for _ in range(reps):
        t0 = time.perf_counter_ns()
        for _ in range(n):
            call()
        per.append((time.perf_counter_ns() - t0) / n)
    return statistics.median(per)


def _run(cmd: list[str], **kw: Any) -> str:
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if res.returncode != 0:
        raise AdaptiveOfError(f"{Path(cmd[0]).name} failed: {res.stderr.strip()[:300]}")
    return res.stdout


def _value(text: str, key: str) -> float:
    m = re.search(rf"^{key} (\S+)$", text, re.M)
    if not m:
        raise AdaptiveOfError(f"no {key} in the benchmark output")
    return float(m.group(1))


def _stack(su_files: list[Path], names: tuple[str, ...]) -> dict[str, int]:
    out = {}
    for su in su_files:
        for line in su.read_text().splitlines():
            parts = line.split()
            fn = parts[0].rsplit(":", 1)[-1]
            if fn in names:
                out[fn] = int(parts[1])
    return out


Numbers: TypeAlias = Mapping[str, float]


@dataclass(frozen=True, kw_only=True)
class Bench(Result):
    """Every measurement of ``adaptive-of bench``, in the order ``--json`` writes them (:meth:`as_dict`).

    Times are seconds (``_s``) or nanoseconds (``_ns``), the ratios plain numbers; ``derive_scaling`` maps each
    number of axes to its derive's seconds (or the error that stopped it); the Cortex-M numbers are None, with
    ``mcu_skipped`` saying why, without the cross toolchain or QEMU. Shown in a notebook as :func:`table`.
    ``measured``: the parts of :data:`PARTS` measured (``bench(only=...)``); the fields of the others are None
    and left out of the JSON.

    Examples
    --------
    >>> from adaptive_of.experiments import Bench
    >>> Bench.measured  # the parts of a whole bench; aof.bench(only=("step",)) measures one (see bench)
    ('derive', 'step', 'alternatives', 'loop', 'montecarlo', 'mcu', 'proof')
    """

    machine: Mapping[str, str | int | None]
    derive_s: Numbers
    derive_scaling: Mapping[str, float | str | None]
    derive_tracking_cpu_s: Numbers
    step_ops: Mapping[str, int | Mapping[str, int]]
    codegen_compile_s: float
    stack_bytes: Mapping[str, Mapping[str, int]]
    step_ns_double: float
    static_ram_bytes_double: int
    step_ns_float: float
    static_ram_bytes_float: int
    casadi_function_ns: float
    casadi_vm_ns: float | None
    sympy_lambdify_ns: float
    realtime_factor: float
    realtime_factor_cpu: float
    plant_substeps: Numbers
    accuracy_vs_fine_20s: Numbers
    realtime_factor_4_substeps: float
    machine_scaling_2_processes: float
    mc_steps_per_s_per_core: float
    mc_over_single_loop: float
    mc_runs_per_s_1_worker: float
    mc_runs_per_s_2_workers: float
    mc_scaling_2_workers: float
    mc_steps_per_batch_cpu_s: float
    mc_load_average: float
    mc_campaign: str
    mc_cpu_over_single_loop_cpu: float
    insns_per_step: Numbers | None
    flash_bytes_controller: int | None
    mcu_ram_bytes: int | None = None
    mcu_u_bitexact: bool | None = None
    mcu_skipped: str | None = None
    proof_s: Numbers | None = None
    proof_work: Mapping[str, int] | None = None
    proof_over_60s: Numbers | None = None
    proof_load_average: float | None = None
    ratios: Mapping[str, float | None]
    measured: tuple[str, ...] = ("derive", "step", "alternatives", "loop", "montecarlo", "mcu", "proof")

    @classmethod
    def of(cls, parts: Sequence[str], **numbers: object) -> Bench:
        """The measurements of ``parts``: exactly their fields (and ``machine``), the others None.

        Raises
        ------
        TypeError
            For a measurement of these parts missing, or one that is not theirs.
        """
        own = {"machine", *(n for p in parts for n in PARTS[p])}
        optional = {f.name for f in fields(cls) if f.default is None}
        if not (own - optional <= set(numbers) <= own):
            missing, extra = sorted(own - optional - set(numbers)), sorted(set(numbers) - own)
            raise TypeError(f"bench of {', '.join(parts)}: missing {missing or 'none'}, not theirs {extra or 'none'}")
        rest = {f.name: None for f in fields(cls) if f.name not in own and f.name != "measured"}
        return cls(**numbers, **rest, measured=tuple(parts))  # type: ignore[arg-type]

    def as_dict(self) -> JSONObject:
        """The JSON of ``adaptive-of bench --json``: the parts measured, the Cortex-M keys of the case measured
        (ran or skipped)."""
        out = super().as_dict()
        del out["measured"]
        for key in ("mcu_ram_bytes", "mcu_u_bitexact", "mcu_skipped", *PARTS["proof"]):  # proof: a Bench by hand
            if key in out and out[key] is None:
                del out[key]
        for part, names in PARTS.items():
            if part not in self.measured:
                for key in names:
                    out.pop(key, None)
        return out

    def _repr_markdown_(self) -> str:
        return table(self) if set(self.measured) == set(PARTS) else super()._repr_markdown_()


#: bench's parts, in the order it measures them, and Bench's fields each one measures (``machine``: always).
PARTS: Mapping[str, tuple[str, ...]] = {
    "derive": ("derive_s", "derive_scaling", "derive_tracking_cpu_s"),
    "step": ("step_ops", "codegen_compile_s", "stack_bytes", "step_ns_double", "static_ram_bytes_double",
             "step_ns_float", "static_ram_bytes_float", "casadi_function_ns"),
    "alternatives": ("casadi_vm_ns", "sympy_lambdify_ns", "ratios"),
    "loop": ("realtime_factor", "realtime_factor_cpu", "plant_substeps", "accuracy_vs_fine_20s",
             "realtime_factor_4_substeps", "machine_scaling_2_processes"),
    "montecarlo": ("mc_steps_per_s_per_core", "mc_over_single_loop", "mc_runs_per_s_1_worker",
                   "mc_runs_per_s_2_workers", "mc_scaling_2_workers", "mc_steps_per_batch_cpu_s", "mc_load_average",
                   "mc_campaign", "mc_cpu_over_single_loop_cpu"),
    "mcu": ("insns_per_step", "flash_bytes_controller", "mcu_ram_bytes", "mcu_u_bitexact", "mcu_skipped"),
    "proof": ("proof_s", "proof_work", "proof_over_60s", "proof_load_average"),
}  # fmt: skip
#: What a part needs measured first: a campaign's rate is compared with the single loop's.
NEEDS = {"alternatives": ("step",), "montecarlo": ("loop",)}


def parts_of(only: Sequence[str] | None) -> tuple[str, ...]:
    """The parts ``only`` names (every part when None) and those they need, in bench's order.

    Raises
    ------
    SpecError
        Naming an unknown part and the known ones.
    """
    if only is None:
        return tuple(PARTS)
    unknown = [p for p in only if p not in PARTS]
    if unknown or not only:
        raise SpecError(f"bench --only {', '.join(unknown) or '(none)'}: expected some of {', '.join(PARTS)}")
    wanted = set(only) | {n for p in only for n in NEEDS.get(p, ())}
    return tuple(p for p in PARTS if p in wanted)


def bench(progress: bool = True, only: Sequence[str] | None = None) -> Bench:
    """Every measurement of ``adaptive-of bench`` (about a minute on 2 cores), or those of the parts ``only``
    names (:data:`PARTS`: ``derive``, ``step``, ``alternatives``, ``loop``, ``montecarlo``, ``mcu``, ``proof``; a part
    another needs is measured too: the alternatives are compared with the generated step, the campaigns' rate
    with the loop's).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> b = aof.bench(progress=False, only=("step",))  # the generated step alone: seconds, not a minute
    >>> b.measured, b.step_ns_double < b.casadi_function_ns, b.derive_s is None, "ratios" in b.as_dict()
    (('step',), True, True, False)
    """
    parts = parts_of(only)
    if shutil.which("gcc") is None or shutil.which("make") is None:
        raise AdaptiveOfError("bench needs gcc and make")

    def say(msg: str) -> None:
        if progress:
            print(f"bench: {msg}", file=__import__("sys").stderr, flush=True)

    results: dict[str, Any] = {"machine": machine()}
    if "derive" in parts:
        results |= _bench_derive(say)
    name = HEADLINE_DESIGN
    spec = load_spec(name)
    design = build_design(spec)
    step = build_step(design)
    model = plant_class(spec.plant_class).model(spec)
    if "step" in parts:
        say("the operating point: 20 s of the closed loop")
        d = simulate(design, "c", 20.0).columns
        point = [float(d["counts"][-1] - d["r1"][-1])] + [float(d[state_column(n)][-1]) for n in step.state_names]
        results |= _bench_step(say, spec, design, step, point)
    if "alternatives" in parts:
        results |= _bench_alternatives(say, step, point, results)
    if "loop" in parts:
        say("closed-loop real-time factor of the C loop (one simulated hour)")
        exe = build_loop(generate(step, spec, "double", model))
        results["realtime_factor"], results["realtime_factor_cpu"] = _realtime_factor(exe)
        sub = plant_substeps(model, spec)
        results["plant_substeps"] = {"n": sub.n, "bound_counts_20s": sub.bound_counts, "local_counts": sub.local_counts}
        say(f"the plant's {sub.n} RK4 substeps against a fine reference of {FINE_SUBSTEPS} (20 s)")
        fine = build_loop(_with_substeps(generate(step, spec, "double", model), step, spec, model, FINE_SUBSTEPS))
        results["accuracy_vs_fine_20s"] = _agreement(exe, fine, spec.target.counts_per_position_unit)
        say("the C loop with the former fixed 4 RK4 substeps")
        exe4 = build_loop(_with_substeps(generate(step, spec, "double", model), step, spec, model, 4))
        results["realtime_factor_4_substeps"], _ = _realtime_factor(exe4)
        say("two loops at once against one")
        results["machine_scaling_2_processes"] = _machine_scaling(exe)
    if "montecarlo" in parts:
        say("Monte Carlo batch runner on Dask: 1 worker, then 2")
        results.update(_montecarlo(results["realtime_factor"] * spec.target.rate_hz))
        # per CPU second, batch over single loop: what the other jobs on a shared machine do not change
        results["mc_cpu_over_single_loop_cpu"] = round(
            results["mc_steps_per_batch_cpu_s"] / (results["realtime_factor_cpu"] * spec.target.rate_hz), 3
        )
    if "mcu" in parts:
        say("the float controller on a Cortex-M4F under QEMU (20 s replayed)")
        results.update(_mcu())
    if "proof" in parts:
        results |= _bench_proof(say)
    return Bench.of(parts, **results)


def _bench_proof(say: Callable[[str], None]) -> dict[str, Any]:
    """certify's proof of each built-in that has one: its seconds (numbers to compare in one run; the tests assert
    counts, never seconds), the work its budget counts (boxes enclosed: the same on any machine), and its seconds
    over issue 32's line of 60 s; the load average over the part."""
    from ..verify import certify as certification  # the module (its function has the same name)

    say("certify's proof of each built-in (no box check)")
    seconds: dict[str, float] = {}
    work: dict[str, int] = {}
    load = os.getloadavg()[0]
    for name in builtin_names():
        try:
            proof = certification.certify(name, run_check=False).proof
        except AdaptiveOfError:  # out of certify's scope (it names the step that fails): no proof to time
            continue
        if proof is not None:
            seconds[name], work[name] = round(proof.seconds, 2), int(proof.work)
    return {"proof_s": seconds, "proof_work": work,
            "proof_over_60s": {k: round(v / 60.0, 3) for k, v in seconds.items()},
            "proof_load_average": round(0.5 * (load + os.getloadavg()[0]), 2)}  # fmt: skip


def _bench_derive(say: Callable[[str], None]) -> dict[str, Any]:
    """derive's seconds per built-in design, of generated coupled plants, of set-point tracking (fresh processes)."""
    out: dict[str, Any] = {}
    say("derive, with all checks, per design")
    out["derive_s"] = {}
    for name in builtin_names():
        try:
            out["derive_s"][name] = round(derive(name).seconds, 3)
        except DesignError:  # a built-in that names the term the method cannot treat (attitude, ...)
            continue
    out["derive_s"]["total"] = round(sum(out["derive_s"].values()), 3)
    say(f"derive of generated coupled plants of {', '.join(map(str, DERIVE_AXES))} axes")
    out["derive_scaling"] = _derive_scaling(out["derive_s"][HEADLINE_DESIGN])
    say(f"derive CPU time of set-point tracking with {', '.join(TRACKING_SECTORS)} (a fresh process each)")
    out["derive_tracking_cpu_s"] = {g: round(derive_cpu_seconds(sector_tracking_spec_text(g)), 2)
                                    for g in TRACKING_SECTORS}  # fmt: skip
    return out


def _bench_step(say: Callable[[str], None], spec: Spec, design: Design, step: Step,
                point: list[float]) -> dict[str, Any]:  # fmt: skip
    """The generated step at ``point``: its operations, codegen and compile, stack, ns per step (double, float) in
    a tight C loop, and casadi.Function called from Python."""
    name = spec.name
    results: dict[str, Any] = {"step_ops": op_counts(step.function)}
    args = [repr(v) for v in point]
    src = HARNESS
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        say("codegen plus compile")
        t0 = time.perf_counter()
        model = plant_class(spec.plant_class).model(spec)
        gens = {real: generate(build_step(design), spec, real, model) for real in ("double", "float")}
        for g in gens.values():
            folder = tmp / g.folder
            folder.mkdir()
            for file, text in g.files.items():  # not `name`: the design's, used below
                (folder / file).parent.mkdir(parents=True, exist_ok=True)
                (folder / file).write_text(text)
            for c in (f"{name}.c", f"{name}_law.c"):
                _run(["gcc", *STRICT, "-fstack-usage", "-c", str(folder / c), "-o", str(folder / (c + ".o"))],
                     cwd=folder)  # fmt: skip
        results["codegen_compile_s"] = round(time.perf_counter() - t0, 3)
        results["stack_bytes"] = {}
        for real, g in gens.items():
            folder = tmp / g.folder
            su = _stack(sorted(folder.glob("*.su")), (f"{name}_step", f"{name}_law", f"{name}_law_f0"))
            su["call_chain"] = sum(su.values())
            results["stack_bytes"][real] = su
        say("the generated step in a tight C loop")
        for real, g in gens.items():
            folder = tmp / g.folder
            exe = tmp / f"bench_{real}"
            _run(["gcc", *STRICT, f"-I{folder}", f"-I{folder / 'sim'}", "-o", str(exe), str(src / "bench.c"),
                  str(folder / f"{name}.c"),
                  str(folder / f"{name}_law.c"), "-lm"])  # fmt: skip
            out = _run([str(exe), str(STEPS), str(REPS), *args])
            results[f"step_ns_{real}"] = round(_value(out, "ns_per_step_median"), 2)
            results[f"static_ram_bytes_{real}"] = int(_value(out, "state_bytes"))
        say("casadi.Function called from Python")
        fun = step.function
        xc = ca.DM(point[1:])  # prebuilt: the fastest way to call it, fair to the alternative
        results["casadi_function_ns"] = round(_median_ns(lambda: fun(point[0], xc), 20000), 1)
    return results


def _bench_alternatives(say: Callable[[str], None], step: Step, point: list[float],
                        measured: Mapping[str, Any]) -> dict[str, Any]:  # fmt: skip
    """CasADi's virtual machine from C++ and SymPy's lambdify at ``point``, and every alternative's ns over the
    generated step's (the ``step`` part's ``measured`` numbers)."""
    results: dict[str, Any] = {}
    base = measured["step_ns_double"]
    say("CasADi's virtual machine from C++")
    with tempfile.TemporaryDirectory() as tmp:
        results["casadi_vm_ns"] = _vm(step.function, Path(tmp), HARNESS, [repr(v) for v in point])
    say("SymPy lambdify")
    results["sympy_lambdify_ns"] = _lambdify_ns(step, point)
    results["ratios"] = {
        "casadi_function_over_generated": round(measured["casadi_function_ns"] / base, 1),
        "casadi_vm_over_generated": None
        if results["casadi_vm_ns"] is None
        else round(results["casadi_vm_ns"] / base, 1),
        "sympy_lambdify_over_generated": round(results["sympy_lambdify_ns"] / base, 1),
        "float_over_double": round(measured["step_ns_float"] / base, 2),
    }
    return results


#: The odd non-decreasing velocity terms of derive_tracking_cpu_s: Norrbin's yaw damping, quadratic drag, atan.
TRACKING_SECTORS = ("x2**3", "x2*abs(x2)", "atan(3*x2)")


def sector_tracking_spec_text(g: str) -> str:
    """A set-point tracking spec of ``x2' = -x2/T - n3/T g(x2) + K/T u`` (T, K, n3 unknown): Ch. 4's division by
    the gain with an odd non-decreasing g, for the CPU time of its derive (bench's ``derive_tracking_cpu_s``)."""
    return "\n".join([
        'name = "sector_tracking"', "[plant]", 'class = "equations"', f'x2_dot = "-x2/T - n3/T*{g} + K/T*u"',
        "[unknowns]", 'T = { true = 10.0, lower = 2.0, upper = 40.0, sign = "positive" }',
        'K = { true = 0.5, lower = 0.1, upper = 2.0, sign = "positive" }', "n3 = { true = 5.0, lower = 0.0 }",
        "[design]", "alpha = 1.0", "eta = 3.0", "lambda = 10.0", "gamma = [1.0, 1.0, 1.0]", "[reference]",
        'kind = "step"', "value = 0.5", "order = 3", "bandwidth = 2.0", "[initial]", "x1 = 0.0", "x2 = 0.0",
        "z = 0.0", "theta_hat = [0.0, 0.0, 10.0]", "",
    ])  # fmt: skip


def derive_cpu_seconds(text: str) -> float:
    """CPU seconds (user + sys) of ``adaptive-of derive`` of a spec text in a fresh process, imports included.

    Raises
    ------
    AdaptiveOfError
        When the derive does not pass.
    """
    import sys

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "spec.toml"
        path.write_text(text)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        res = subprocess.run([sys.executable, "-m", "adaptive_of", "derive", str(path), "--max-seconds", "0"],
                             capture_output=True, text=True)  # fmt: skip
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise AdaptiveOfError(f"derive failed: {(res.stderr or res.stdout).strip()[-300:]}")
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def _derive_scaling(headline_s: float) -> dict[str, Any]:
    """Seconds of derive (all checks) of generated coupled plants of DERIVE_AXES axes, and the largest over
    ``headline_s``, the headline design's first derive in the same run (a derive beyond the CPU budget is
    recorded as its error)."""
    from ..core import AdaptiveOfError as Failed
    from ..plants import scaling_spec_text

    out: dict[str, Any] = {}
    for n in DERIVE_AXES:
        t0 = time.perf_counter()
        try:
            d = derive(parse_spec(scaling_spec_text(n), f"axes_{n}.toml"))
            out[str(n)] = round(d.seconds, 3)
        except Failed as exc:
            out[str(n)] = f"{type(exc).__name__} after {time.perf_counter() - t0:.1f} s: {str(exc)[:120]}"
    out["headline_s"] = headline_s
    last = out[str(DERIVE_AXES[-1])]
    out[f"n{DERIVE_AXES[-1]}_over_headline"] = round(last / headline_s, 2) if isinstance(last, float) else None
    return out


def _realtime_factor(exe: Path, seconds: float = 3600.0) -> tuple[float, float]:
    """Simulated over wall seconds of the C loop without per-step output (median of 3), and over its CPU
    seconds (user + system of the process: what a machine shared with other jobs does not change)."""
    walls, cpus = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        _run([str(exe), "--t-end", repr(seconds), "--every", "1000000000"])
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        walls.append(time.perf_counter() - t0)
        cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return round(seconds / statistics.median(walls), 1), round(seconds / max(statistics.median(cpus), 1e-9), 1)


def _machine_scaling(exe: Path, seconds: float = 3600.0) -> float:
    """Two C loops at once over one, in throughput (the best of 3 each): what this machine allows any 2-worker
    campaign, the ceiling against which ``mc_scaling_2_workers`` reads (a shared VM's second core is often less
    than a core)."""

    def wall(k: int) -> float:
        t0 = time.perf_counter()
        cmd = [str(exe), "--t-end", repr(seconds), "--every", "1000000000"]
        procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(k)]
        if any(pr.wait() != 0 for pr in procs):
            raise AdaptiveOfError(f"{exe.name} failed in the 2-process measurement")
        return time.perf_counter() - t0

    one = min(wall(1) for _ in range(3))
    two = min(wall(2) for _ in range(3))
    return round(2.0 * one / two, 3)


def _with_substeps(g: Generated, step: Any, spec: Any, model: Any, substeps: int) -> Generated:
    """The generated files with the simulated plant integrated by ``substeps`` RK4 steps a sample."""
    p = step.prefix
    plant = plant_function(model, f"{p}_plant", substeps=substeps)
    code, header = casadi_code(plant, "double")
    ban = banner(spec, f"plant, double, {substeps} RK4 substeps")
    files = dict(g.files)
    files[f"sim/{p}_plant.c"] = ban + code
    files[f"sim/{p}_plant.h"] = ban + header
    files[f"sim/{p}_target.h"] = target_header(step, spec, model, plant)
    return Generated(g.folder, files)


def _agreement(exe: Path, other: Path, cpu: float, seconds: float = 20.0) -> dict[str, float]:
    """Largest differences of position (counts), velocity and command between two loops (x1 times ``cpu``)."""
    from ..sim import run_c

    a, _ = run_c(exe, seconds, 1)
    b, _ = run_c(other, seconds, 1)
    return {
        "max_abs_x1_counts": float(max(abs(a["x1"] - b["x1"]))) * cpu,
        "max_abs_x2": float(max(abs(a["x2"] - b["x2"]))),
        "max_abs_u": float(max(abs(a["u"] - b["u"]))),
        "count_readings_differing": int(sum(a["counts"] != b["counts"])),
    }


def _montecarlo(loop_steps_per_s: float, runs: int = 2400, t_end: float = 10.0) -> dict[str, Any]:
    """Closed-loop steps per second per core of the batch runner, and its throughput on 2 workers over 1.

    Each cluster is warmed up first (worker start, the design and its C batch built in each worker),
    so that the figures are of the runs alone: the C batch, its per-run metrics and claims, Dask;
    the fastest of MC_REPEATS campaigns per cluster size.
    ``loop_steps_per_s`` is the single C loop's rate in the same bench (``realtime_factor`` x rate).
    """
    from distributed import Client, LocalCluster

    from .montecarlo import CampaignSpec, run_campaign

    d = derive(HEADLINE_DESIGN)
    model = plant_class(d.spec.plant_class).model(d.spec)
    unknown = {u.name for v in d.spec.unknowns.values() for u in (v if isinstance(v, tuple) else (v,))}
    vary = tuple((n, 30.0) for n in model.p_names if n in unknown)  # every unknown of the plant, +-30 %
    cs = CampaignSpec(HEADLINE_DESIGN, runs, vary, seed=1, t_end=t_end)
    rate = {}
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:  # fmt: skip
            warm = CampaignSpec(HEADLINE_DESIGN, 2 * n, t_end=5.0)
            run_campaign(warm, client=client, progress=False, derivation=d)
            # the best of MC_REPEATS: on a machine shared with other jobs, the least disturbed one
            tries = [run_campaign(cs, client=client, progress=False, derivation=d).summary.timing
                     for _ in range(MC_REPEATS)]  # fmt: skip
            rate[n] = max(tries, key=lambda t: t.runs_per_s)
    per_core = rate[1].steps_per_s_per_worker
    return {
        "mc_steps_per_s_per_core": round(per_core, 1),
        "mc_over_single_loop": round(per_core / loop_steps_per_s, 3),
        "mc_runs_per_s_1_worker": rate[1].runs_per_s,
        "mc_runs_per_s_2_workers": rate[2].runs_per_s,
        "mc_scaling_2_workers": round(rate[2].runs_per_s / rate[1].runs_per_s, 3),
        "mc_steps_per_batch_cpu_s": rate[1].steps_per_batch_cpu_s,  # what the machine's load does not change
        "mc_load_average": round(os.getloadavg()[0], 2),
        "mc_campaign": f"{runs} runs of {t_end:g} s, +-30 % on {', '.join(n for n, _ in vary)}",
    }


def _mcu() -> dict[str, Any]:
    """insns_per_step and flash_bytes_controller of the headline design in float on Cortex-M4F (None without QEMU)."""
    from ..verify import run_mcu

    try:
        r = run_mcu(HEADLINE_DESIGN, "cortex-m4f", 20.0)
    except AdaptiveOfError as exc:  # no cross toolchain or QEMU here: say so in the numbers
        return {"insns_per_step": None, "flash_bytes_controller": None, "mcu_skipped": str(exc)}
    return {
        "insns_per_step": r.insns_per_step,
        "flash_bytes_controller": r.flash_bytes_controller,
        "mcu_ram_bytes": r.ram_bytes,
        "mcu_u_bitexact": r.bitexact,
    }


def _vm(fun: ca.Function, tmp: Path, src: Path, args: list[str]) -> float | None:
    if shutil.which("g++") is None:
        return None
    root = Path(ca.__file__).parent
    if not (root / "include" / "casadi" / "casadi.hpp").is_file():
        return None
    path = tmp / "law.casadi"
    fun.save(str(path))
    exe = tmp / "bench_vm"
    _run(["g++", "-O2", "-std=c++17", f"-I{root / 'include'}", "-o", str(exe), str(src / "bench_vm.cpp"),
          f"-L{root}", "-lcasadi", f"-Wl,-rpath,{root}"])  # fmt: skip
    out = _run([str(exe), str(path), str(STEPS // 4), str(REPS), *args])
    return round(_value(out, "ns_per_call_median"), 1)


def _lambdify_ns(step: Any, point: list[float]) -> float:
    fun = step.function
    outs = [fun.sx_out(i) for i in range(fun.n_out())]
    y, xc = fun.sx_in(0), fun.sx_in(1)
    exprs = to_sympy([fun.call([y, xc])[i] for i in range(len(outs))])
    syms = [symbol(y.name())] + [symbol(xc[i].name()) for i in range(xc.numel())]
    f = sp.lambdify(
        syms, exprs, modules=[{"lncosh": lambda v: abs(v) + math.log1p(math.exp(-2 * abs(v))) - math.log(2)}, "math"]
    )
    return round(_median_ns(lambda: f(*point), 5000), 1)


def table(r: Bench) -> str:
    """The README table."""
    m = r.machine
    ratios = r.ratios
    vm = "skipped (no g++ or no CasADi headers)" if r.casadi_vm_ns is None else f"{r.casadi_vm_ns:.1f} ns"
    ops = r.step_ops
    trans = ", ".join(f"{k} {v}" for k, v in sorted(ops["transcendental_calls"].items()))
    trans = f"{ops['operations']} / {ops['transcendentals']} ({trans})"
    fn = f"{r.casadi_function_ns:.0f} ns ({ratios['casadi_function_over_generated']}x)"
    lam = f"{r.sympy_lambdify_ns:.0f} ns ({ratios['sympy_lambdify_over_generated']}x)"
    rows = [
        ("generated C step, double (-O2, 10^6 steps, median of 7)", f"{r.step_ns_double:.1f} ns"),
        ("generated C step, float", f"{r.step_ns_float:.1f} ns ({ratios['float_over_double']}x double)"),
        ("casadi.Function called from Python (x slower than the generated step)", fn),
        ("CasADi virtual machine from C++ (libcasadi)", f"{vm} ({ratios['casadi_vm_over_generated']}x)"),
        ("SymPy lambdify (math module)", lam),
        ("step: operations / transcendental calls", trans),
        (f"closed-loop C real-time factor (1 kHz, plant of {r.plant_substeps['n']} RK4 substep(s), no per-step "
         "output; wall / CPU time)", f"{r.realtime_factor:.0f} / {r.realtime_factor_cpu:.0f}"),
        (f"its accuracy: largest x1 difference to {FINE_SUBSTEPS} substeps over 20 s (bound from step doubling)",
         f"{r.accuracy_vs_fine_20s['max_abs_x1_counts']:.2g} counts "
         f"(<= {r.plant_substeps['bound_counts_20s']:.2g})"),
        ("the same loop with the former fixed 4 RK4 substeps (wall)", f"{r.realtime_factor_4_substeps:.0f}"),
        ("Monte Carlo (C batch per Dask task, metrics and claims in C): closed-loop steps/s per core "
         "(x the single loop's); per CPU second of the batch", f"{r.mc_steps_per_s_per_core:.3g} "
         f"({r.mc_over_single_loop:.2f}x); {r.mc_steps_per_batch_cpu_s:.3g} "
         f"({r.mc_cpu_over_single_loop_cpu:.2f}x)"),
        ("Monte Carlo throughput, 2 workers over 1 (this machine's own: 2 C loops at once over 1; load average)",
         f"{r.mc_scaling_2_workers:.2f}x ({r.machine_scaling_2_processes:.2f}x; "
         f"load {r.mc_load_average:.1f})"),
        ("derive of generated coupled plants, n = " + ", ".join(k for k in r.derive_scaling if k.isdigit())
         + f" (n = {DERIVE_AXES[-1]} over {HEADLINE_DESIGN}'s derive)",
         ", ".join(f"{v:.1f} s" if isinstance(v, float) else "over budget" for k, v in r.derive_scaling.items()
                   if k.isdigit()) + f" ({r.derive_scaling[f'n{DERIVE_AXES[-1]}_over_headline']}x)"),
        (f"{HEADLINE_DESIGN} float on Cortex-M4F (QEMU): instructions per step min / median / max",
         "skipped" if r.insns_per_step is None else
         " / ".join(f"{r.insns_per_step[k]:.0f}" for k in ("min", "median", "max"))),
        (f"{HEADLINE_DESIGN} float on Cortex-M4F: controller flash",
         "skipped" if r.flash_bytes_controller is None else f"{r.flash_bytes_controller} bytes"),
        ("derive CPU time (user + sys, imports included) of set-point tracking with an odd non-decreasing "
         "friction: " + ", ".join(r.derive_tracking_cpu_s), ", ".join(f"{v:.1f} s" for v in
                                                                        r.derive_tracking_cpu_s.values())),
        ("derive, all checks: " + ", ".join(f"{k} {v:.2f} s" for k, v in r.derive_s.items() if k != "total"),
         f"{r.derive_s['total']:.2f} s total"),
        ("codegen (double + float) plus gcc -O2 -c", f"{r.codegen_compile_s:.2f} s"),
        ("static RAM of the controller state (double / float)",
         f"{r.static_ram_bytes_double} / {r.static_ram_bytes_float} bytes"),
        ("stack of step + law (double / float, -fstack-usage; CasADi's f0 is inlined)",
         f"{r.stack_bytes['double']['call_chain']} / {r.stack_bytes['float']['call_chain']} bytes"),
    ]  # fmt: skip
    if r.proof_s is not None:
        each = [f"{k} {v:.1f} s ({r.proof_work[k]}; {r.proof_over_60s[k]:.2f})" for k, v in r.proof_s.items()]
        rows.append((f"certify's proof per built-in: seconds (boxes enclosed; seconds over 60 s), load "
                     f"{r.proof_load_average}", ", ".join(each)))  # fmt: skip
    out = [f"Measured on {m['cpu']}, {m['cores']} cores, {m['gcc']}, Python {m['python']}, casadi {m['casadi']}.", "",
           "| measurement | result |", "|---|---|"]  # fmt: skip
    out += [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(out) + "\n"
