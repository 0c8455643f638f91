"""The adaptive-of command line: argparse, printing and exit codes over the library (adaptive_of.pipeline)."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .core import AdaptiveOfError, DesignError, MachineError, SpecError, VerificationError, __version__, escape

if TYPE_CHECKING:  # annotations only: the commands import what they run when they run
    from .sim import RunSummary

#: Seconds of the budget (at most a tenth of it) kept for the exit after a derive stopped at its limit
#: (unwinding SymPy, the interpreter's shutdown with casadi and sympy loaded: 0.6 to 0.9 s measured),
#: so that the command ends within it.
_EXIT_S = 2.0


#: The exit codes (docs/guide/cli.md): 3 is a bug of the tool, never a user's mistake or the machine's.
EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_BUG, EXIT_MACHINE, EXIT_INTERRUPTED = 0, 1, 2, 3, 4, 130


def _output(path: str):  # noqa: ANN202 - an OutputFolder
    """The command's output folder, staged at once: a folder that cannot be written is said before any work."""
    from .output import OutputFolder

    return OutputFolder(path)


def _designs(args: argparse.Namespace) -> int:
    # titles read straight from the shipped files (tests validate every one): a listing needs
    # neither CasADi nor SymPy, so it starts at once
    import tomllib

    from .spec import builtin_names, resolve_path

    if args.path:
        print(resolve_path(args.path).resolve())
        return 0
    for name in builtin_names():
        data = tomllib.loads(resolve_path(name).read_text(encoding="utf-8"))
        print(f"{name:22s} {data.get('title', name)}")
    return 0


def _derive(args: argparse.Namespace) -> int:
    from contextlib import nullcontext

    from .core import limit, watchdog

    seconds = limit(args.max_seconds)  # nan, inf, a negative number: refused before anything is imported
    # the budget counts from the command's start (before casadi and sympy are imported), less the exit's share;
    # a command that owns its process also ends at the limit if the stop inside the derive has not come
    reserve = min(_EXIT_S, seconds / 10.0) if seconds is not None else 0.0
    guard = watchdog(seconds, f"derive of {args.design}", args.started_cpu) if args.own_process else nullcontext()
    with guard:
        d = _derive_within(args, seconds, args.started_cpu - reserve)
    from .output import report, write_text_atomic

    print(report.json_text(d) if args.json else report.text(d))
    d.design.require_constraints()  # numbers that violate the report's conditions: an invalid spec, exit 2
    if args.report:
        write_text_atomic(args.report, report.markdown(d))
    return 0 if d.passed else 1


def _derive_within(args: argparse.Namespace, seconds: float | None, started: float):  # noqa: ANN202 - a Derivation
    """The derive of ``adaptive-of derive``, its imports inside the budget."""
    from .core import budget

    with budget(seconds, f"derive of {args.design}", started):
        from .pipeline import derive

    if args.report:
        where = Path(args.report)
        if where.is_dir():
            raise SpecError(f"--report {args.report} is a folder; give a file name such as derivation.md")
        parent = where.parent.resolve()
        probe = parent
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        if not probe.is_dir():  # a file where a folder is needed: the machine's state, not a typo
            raise MachineError("write the report", where, f"{probe} is a file, not a folder")
        if not parent.is_dir():
            raise SpecError(f"cannot write the report: no folder {where.parent}")
    try:
        return derive(args.design, 0.0 if seconds is None else seconds, started=started,
                      subsystem=args.subsystem)  # fmt: skip
    except DesignError as exc:
        # a plant the method does not cover: --json still gets a structured answer (the class's
        # obstruction: equation, term, assumption), then the one-line error and exit 1
        if args.json and hasattr(exc, "as_dict"):
            print(escape.json_text({"design": getattr(exc, "design", None), "obstruction": exc.as_dict()}))
        raise


def _codegen(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .pipeline import derive, load_spec
    from .verify import generate_c

    out = Path(args.out)
    if args.no_verify:
        from .pipeline import Derivation, build_design

        spec = load_spec(args.design)
        d = Derivation(spec, build_design(spec), {}, (), 0.0)
    else:
        d = derive(args.design)
    code = generate_c(d, args.real, unproven=args.no_verify)
    if args.real is None and (out / f"{d.spec.name}_q31").is_dir() and f"{d.spec.name}_q31" not in code.folder_names:
        # the folder holds the fixed-point step too: it is rewritten (or checked) with the others
        extra = generate_c(d, "q31", unproven=args.no_verify)
        code = replace(code, folders=code.folders + extra.folders)
    if args.check:
        problems = code.check(out)
        if problems:
            print("adaptive-of: generated code differs: " + ", ".join(f"{p} ({why})" for p, why in problems),
                  file=sys.stderr)  # fmt: skip
            return 1
        print(f"generated code in {out} is up to date ({len(code.files)} files)")
        return 0
    for folder in code.write(out):
        print(f"wrote {folder}: {', '.join(sorted(n for n in code.files if n.startswith(folder.name + '/')))}")
    if f"{d.spec.name}_q31" in code.folder_names:
        from .verify import fixed_step

        fx = fixed_step(d)
        print(f"q31: |command - exact law| <= {max(fx.errors['u_sat']):.3g} DAC counts a sample, proven over "
              f"prove-c's envelope ({fx.ranges.source}); {len(fx.law.nodes)} integer operations, tables: "
              + (", ".join(f"{n} (degree {t.degree}, {t.segments} segments)" for n, t in sorted(fx.law.tables.items()))
                 or "none"))  # fmt: skip
    return 0


def _fmu(args: argparse.Namespace) -> int:
    from .output import made_folder
    from .pipeline import export_fmu

    with made_folder(args.out) as out:  # before the work: a folder that cannot be made is said at once
        paths = export_fmu(args.design, out, args.real, args.fmi, args.plant, args.unproven)
    for path in paths:
        print(f"wrote {path} (FMI {args.fmi}.0 co-simulation)")
    return 0


def _print_runs(name: str, runs: list, summaries: list[RunSummary]) -> None:
    from .sim import counted

    for traj, s in zip(runs, summaries, strict=True):
        held = sum(c.status == "holds" for c in s.claims)
        open_claims = sum(c.status == "not applicable" for c in s.claims)
        label = " (UNPROVEN design)" if s.unproven else ""
        met, failed, neither = counted(s.requirements)
        unit = s.units.control
        print(
            f"{name} {traj.mode}{label}: {s.samples} rows to t = {s.t_end:g} s, peak |u| {s.peak_abs_u:.6g}"
            f"{' ' + unit if unit and unit != '-' else ''}, saturated {s.saturated_samples}, requirements met "
            f"{met}/{met + failed}"
            + (f" ({neither} not applicable)" if neither else "")
            + f", claims held {held}/{len(s.claims) - open_claims}"
            + (f" ({open_claims} not applicable)" if open_claims else "")
        )
        for r in s.requirements:
            print(f"  requirement {r.text}")
        for c in s.claims:
            print(f"  {c.status.upper() if c.status == 'fails' else c.status}: {c.claim}: {c.value}")


def _verdicts(runs: list, summaries: list[RunSummary], strict: bool = False) -> int:
    """Exit 1 with one line naming every mode that diverged, failed a requirement or contradicted a claim
    (``strict``: also a claim not yet met)."""
    from .core import messages
    from .pipeline import verdict

    failing = [
        f"{traj.design} {traj.mode}: {why}"
        for traj, s in zip(runs, summaries, strict=True)
        if (why := verdict(s, strict))
    ]
    captured = messages.summary()
    if failing:
        _say(" | ".join(failing) + (f"; {captured}" if captured else ""))
        return 1
    if captured:  # a run that passes: the messages are noted with the outputs, not as an error
        print(f"note: {captured}")
    return 0


def _step_errors(d: object, real: str) -> object:
    """The bounded errors of the step a target runs, for the certificate: the q31 step's proven ones (else None)."""
    if real != "q31":
        return None
    from .verify import fixed_step
    from .verify import fixed_step_errors as step_errors

    return step_errors(fixed_step(d, real))


def _certificate(d: object, run_check: bool = True) -> object:
    """The design's certificate for its quantised runs, or None (no target, or a loop that does not settle).

    ``run_check=False`` (simulate: its claim uses the bounds only) skips the runs on the grid of periods."""
    from .verify import certify as certification  # the module (named as its function): its certify()

    if d.spec.target is None or not d.passed:
        return None
    try:
        cert = certification.certify(
            d, run_check=run_check, step_errors=_step_errors(d, d.spec.target.real), prove=False
        )  # the linearised bounds are what a run is checked against (the proof: certify)
    except DesignError as exc:  # a loop with no operating point to certify: the runs say the rest
        print(f"certificate: none ({exc})")
        return None
    upto = "certified up to" if run_check else "linearised limit (certify also runs the loop)"
    print(f"certificate: period {cert.period_s:.6g} s, {upto} {cert.max_period_s:.6g} s; bounds "
          + ", ".join(f"{k} {v:.4g}" for k, v in cert.bounds.items()) + ("" if cert.passed else f"; NOT certified: "
          f"{cert.reason}"))  # fmt: skip
    return cert


def _simulate(args: argparse.Namespace) -> int:
    from .output import run_files
    from .pipeline import derive, require_proof
    from .sim import MODES, check_t_end
    from .verify import simulate

    if args.t_end is not None:
        check_t_end(args.t_end)
    with _output(args.out) as out:
        d = derive(args.design)
        if not args.unproven:
            require_proof(d, "simulate")
        args.t_end = _run_length(d, args.t_end)
        modes = list(MODES) if args.mode == "all" else [args.mode]
        cert = _certificate(d, run_check=False) if set(modes) - {"continuous"} else None
        check = cert.check() if cert is not None else None
        runs = [simulate(d, mode, args.t_end, unproven=args.unproven, certificate=check) for mode in modes]
        files, summaries = run_files(runs)
        out.write(files)
        out.commit()
    _print_runs(d.spec.name, runs, summaries)
    print(f"wrote {args.out}: {', '.join(sorted(files))}")
    return _verdicts(runs, summaries, args.strict)


def _run_length(d: object, t_end: float | None) -> float:
    """The run's length: the one asked, else the design's own (printed, with why)."""
    if t_end is not None:
        return t_end
    from .sim import run_length

    rl = run_length(d.design)
    print(rl.text())
    return rl.seconds


def _compare(args: argparse.Namespace) -> int:
    from .experiments import compare

    with _output(args.out) as out:
        result = compare(args.design, args.t_end)
        out.write(result.files)
        out.commit()
    print(result.table, end="")
    print(result.headline)
    print(f"wrote {args.out}: {', '.join(sorted(result.files))}")
    return 0


def _run(args: argparse.Namespace) -> int:
    """The main job: derive and prove, generate the C, simulate (continuous, discrete, C loop), plot."""
    from .pipeline import derive, require_proof
    from .sim import check_t_end
    from .verify import run_all

    if args.t_end is not None:
        check_t_end(args.t_end)
    with _output(args.out) as out:
        d = derive(args.design)
        print(d.text())
        if not args.unproven:
            require_proof(d, "run")
        t_end = _run_length(d, args.t_end)
        cert = _certificate(d)
        result = run_all(d, t_end, unproven=args.unproven, certificate=cert)
        _print_runs(d.spec.name, result.runs, result.summaries)
        out.write(result.files)
        out.commit()
    parts = ["derivation.md", "derivation.json"]
    if any(k.startswith("generated/") for k in result.files):
        parts.append("generated/")
    parts.append("simulation/")
    print(f"wrote {args.out}: {', '.join(parts)} ({len(result.files)} files)")
    return _verdicts(result.runs, result.summaries, args.strict)


def _bench(args: argparse.Namespace) -> int:
    from .experiments import bench, table

    results = bench(only=tuple(args.only) if args.only else None)
    shown = table(results) if args.only is None else results._repr_markdown_() + "\n"
    print(escape.json_text(results.as_dict()) if args.json else shown, end="\n" if args.json else "")
    return 0


def _mcu(args: argparse.Namespace) -> int:
    from .verify import run_mcu

    report = run_mcu(args.design, cpu=args.cpu, t_end=args.t_end)
    print(escape.json_text(report.as_dict()) if args.json else report.text())
    # exit 0 when every command is bit-identical, or the differences stay below 1e-3 counts
    # (each explained by the libm ulp table in the report); a fixed-point step must also equal its
    # Python twin and call no floating-point helper
    if report.twin_bitexact_steps is not None and (report.twin_bitexact_steps != report.steps or report.float_helpers):
        return 1
    return 0 if report.bitexact or report.max_abs_u_diff < 1e-3 else 1


def _misra(args: argparse.Namespace) -> int:
    from .verify import misra_report

    report = misra_report(args.design, args.real)
    print(escape.json_text(report.as_dict()) if args.json else report.text())
    if not report.passed:
        _say(f"MISRA C:2012 rules without a written deviation: {', '.join(report.undeviated)}")
        return 1
    return 0


def _montecarlo(args: argparse.Namespace) -> int:
    from .experiments import CampaignSpec, parse_vary, run_campaign
    from .experiments import campaign_text as text

    cs = CampaignSpec(
        args.design,
        args.runs,
        tuple(parse_vary(v) for v in args.vary),
        args.noise_counts,
        args.delay_samples,
        args.controller,
        args.seed,
        args.t_end,
        args.workers,
        args.scheduler,
    )
    with _output(args.out) as out:
        result = run_campaign(cs, argv=sys.argv[1:], folder=out.path)  # runs.csv streamed into the staged folder
        out.write(result.files)
        out.commit()
    print(escape.json_text(result.summary.as_dict()) if args.json else text(result) + f"\nwrote {args.out}: "
          + ", ".join(sorted({"runs.csv", *result.files})))  # fmt: skip
    return 0


def _tune(args: argparse.Namespace) -> int:
    from .experiments import TuneSpec, parse_vary, tune
    from .experiments import tuning_text as text

    ts = TuneSpec(args.design, args.runs, tuple(parse_vary(v) for v in args.vary), args.budget_s, args.t_end,
                  args.seed, args.workers, args.scheduler)  # fmt: skip
    with _output(args.out) as out:
        result = tune(ts, progress=sys.stderr.isatty())
        out.write(result.files)
        out.commit()
    print(escape.json_text(result.summary.as_dict()) if args.json else text(result) + f"\nwrote {args.out}: "
          + ", ".join(sorted(result.files)))  # fmt: skip
    return 0 if result.met else 1


def _certify(args: argparse.Namespace) -> int:
    from contextlib import nullcontext

    from .verify import certify as certification  # the module (named as its function): its certify()

    if not (args.horizon > 0 and math.isfinite(args.horizon)):
        _say(f"--horizon must be a positive number of seconds, got {args.horizon!r}")
        return 2
    work, cap = _count(args.work), _seconds(args.cap_s)
    if work is None or work < 1:
        _say(f"--work must be a whole number of boxes, at least 1, got {args.work!r}")
        return 2
    if cap is None or not cap > 0:
        _say(f"--cap-s must be a positive number of seconds, got {args.cap_s!r}")
        return 2
    with _output(args.out) if args.out else nullcontext() as out:
        d = args.design
        errors = None
        if args.real == "q31":  # the fixed-point step's proven errors as bounded errors of the command and states
            from .pipeline import derive

            d = derive(args.design)
            errors = _step_errors(d, "q31")
        elif args.real in ("double", "float"):  # the C step's round-off bound, over prove-c's envelope
            from .pipeline import derive
            from .verify import accuracy, envelope

            d = derive(args.design)
            errors = accuracy.roundoff(d, args.real, envelope(d), points=0, loop_points=0).step_errors()
            print(f"step errors: {errors.source}: command <= " + ", ".join(f"{c:.3g}" for c in errors.command)
                  + " DAC codes; states " + ", ".join(f"{k} <= {v:.3g}" for k, v in errors.states.items()),
                  file=sys.stderr if args.json else sys.stdout)  # fmt: skip
        cert = certification.certify(
            d, step_errors=errors, horizon_s=args.horizon, work=work, budget_s=cap, witness=args.witness
        )
        body = escape.json_text(cert.as_dict())
        if out is not None:
            out.write({"certificate.json": body + "\n", "certificate.txt": cert.text() + "\n"})
            out.commit()
    print(body if args.json else cert.text())
    if out is not None and not args.json:
        print(f"wrote {args.out}: certificate.json, certificate.txt")
    if not cert.passed:
        _say(f"not certified: {cert.design}: {cert.reason}")
        return 1
    return 0


def _prove_c(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .pipeline import load_spec
    from .verify import prove_c as c_proof  # the module (named as its function): its prove_c()

    spec = load_spec(args.design)
    if spec.target is None:  # before any derive: an invalid input (exit 2) ...
        raise SpecError("prove-c needs a [target] table (rate_hz, u_max, ...)", spec.source, "target")
    c_proof.frama_c()  # ... then a missing analyser (exit 4)
    # Frama-C works in a staged folder, swapped in whole at the end (never into a link found there)
    with _output(str(Path(args.out) / f"{spec.name}_{args.real}")) as out:
        result = c_proof.prove_c(
            spec, args.real, out.path, roundoff=args.roundoff, points=args.points, boxes=args.boxes
        )
        final = out.commit()
    result = replace(result, harness=str(final / Path(result.harness).name))
    print(escape.json_text(result.as_dict()) if args.json else result.text())
    if result.alarms:
        _say(f"prove-c: {spec.name} ({args.real}): {len(result.alarms)} alarm(s), first "
             f"{result.alarms[0].file}:{result.alarms[0].line}: {result.alarms[0].kind}")  # fmt: skip
        return 1
    if result.roundoff is not None and not result.roundoff.sound:
        over = [k for k, o in result.roundoff.outputs.items() if o.measured is not None and o.measured > o.bound]
        _say(f"prove-c: {spec.name} ({args.real}): measured round-off above its bound for {', '.join(over)}")
        return 1
    if result.wp is not None and result.wp.unproven:
        _say(f"prove-c: {spec.name} ({args.real}): WP left {len(result.wp.unproven)} goal(s) unproven: "
             + ", ".join(result.wp.unproven))  # fmt: skip
    return 0


def _count(text: str) -> int | None:
    """``text`` as a whole number, or None."""
    try:
        return int(text)
    except ValueError:
        return None


def _seconds(text: str) -> float | None:
    """``text`` as a number of seconds (inf allowed), or None (not a number, NaN)."""
    try:
        value = float(text)
    except ValueError:
        return None
    return None if math.isnan(value) else value


def _positive_int(text: str) -> int:
    """A whole number >= 1 (argparse's type: a clear error for anything else)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


T_HELP = "simulated seconds (default: the design's own run length, long enough for its nominal loop to settle)"
STRICT_HELP = (
    "exit 1 also when a claim is not yet met within the run, or a requirement not measured (by default "
    "only a failed requirement, a divergence or a claim the run contradicts)"
)


# --- the command table: each command declared once; the parser, the dispatch and docs/guide/cli.md come from it


@dataclass(frozen=True)
class Command:
    """One command of ``adaptive-of``: declared once, in :data:`COMMANDS`, for the parser, the dispatch and the docs.

    Attributes
    ----------
    name, help : str
        The command's name and its one-line help (``--help`` and the docs' table).
    arguments : callable
        Adds the command's arguments to its sub-parser.
    run : callable
        Runs the command on the parsed arguments and returns its exit code.
    library : str
        The library functions it calls (the Python way to the same result).
    exits : tuple of int
        The exit codes it can end with besides 3 (a bug) and 130 (interrupted).
    guide : str
        The documentation page that says more (``docs/<guide>.md``).
    """

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    library: str
    exits: tuple[int, ...]
    guide: str


DESIGN_HELP = "a built-in design name or a path to a TOML spec"
#: The exits of a command that reads a design: done, failed, invalid input, the machine's fault.
_EXITS = (EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_MACHINE)


def _args_designs(d: argparse.ArgumentParser) -> None:
    d.add_argument("--path", metavar="NAME", help="print the path of a design's spec file")


def _args_derive(v: argparse.ArgumentParser) -> None:
    v.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    v.add_argument("--json", action="store_true", help="print a machine-readable report")
    v.add_argument("--report", metavar="FILE.md", help="also write a Markdown derivation report")
    v.add_argument("--max-seconds", type=float, metavar="S",
                   help="CPU budget of the derive (default $ADAPTIVE_OF_MAX_SECONDS, else 30; 0: none)")  # fmt: skip
    v.add_argument("--subsystem", action="store_true",
                   help="an underactuated plant: design its actuated part, the couplings a bounded input")  # fmt: skip


def _args_codegen(c: argparse.ArgumentParser) -> None:
    c.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    c.add_argument("--out", default="generated", metavar="DIR", help="output folder (default: generated)")
    c.add_argument("--real", choices=("double", "float", "q31"),
                   help="one precision (default: double and float, and q31 when [target] real is q31)")  # fmt: skip
    c.add_argument("--check", action="store_true", help="fail, naming each missing or stale file, if DIR differs")
    c.add_argument("--no-verify", action="store_true", help="skip the proofs before generating")


def _args_fmu(f: argparse.ArgumentParser) -> None:
    f.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    f.add_argument("--out", required=True, metavar="DIR", help="output folder")
    f.add_argument("--real", choices=("double", "float"), default="double", help="precision (default: double)")
    f.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default: 2)")
    f.add_argument("--plant", action="store_true", help="also the plant FMU (the spec's true plant, DAC, encoder)")
    f.add_argument("--unproven", action="store_true", help="build for a design that fails a check, labelled so")


def _args_simulate(s: argparse.ArgumentParser) -> None:
    s.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    s.add_argument("--out", required=True, metavar="DIR", help="output folder")
    s.add_argument("--mode", choices=("continuous", "discrete", "c", "all"), default="continuous")
    s.add_argument("--t-end", type=float, metavar="T", help=T_HELP)
    s.add_argument("--unproven", action="store_true", help="simulate a design that fails a check, labelled so")
    s.add_argument("--strict", action="store_true", help=STRICT_HELP)


def _args_compare(k: argparse.ArgumentParser) -> None:
    k.add_argument("design", metavar="NAME|PATH", help="a design whose plant class has baseline controllers")
    k.add_argument("--out", required=True, metavar="DIR", help="output folder")
    k.add_argument("--t-end", type=float, default=300.0, metavar="T", help="simulated seconds (default 300)")


def _args_run(r: argparse.ArgumentParser) -> None:
    r.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    r.add_argument("--out", required=True, metavar="DIR", help="output folder")
    r.add_argument("--t-end", type=float, metavar="T", help=T_HELP)
    r.add_argument("--unproven", action="store_true", help="go on with a design that fails a check, labelled so")
    r.add_argument("--strict", action="store_true", help=STRICT_HELP)


def _args_bench(b: argparse.ArgumentParser) -> None:
    b.add_argument("--json", action="store_true", help="print one JSON object")
    # the parts of experiments.benchmarks.PARTS (tests/test_api.py checks that this help names each)
    b.add_argument("--only", action="append", metavar="PART",
                   help="measure this part alone (repeatable): derive, step (the generated C step: seconds), "
                        "alternatives, loop, montecarlo, mcu or proof (certify's proof of each built-in: seconds "
                        "and boxes enclosed); default: every part (a few minutes)")  # fmt: skip


def _args_mcu(m: argparse.ArgumentParser) -> None:
    m.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    m.add_argument("--cpu", choices=("cortex-m4f", "cortex-m7d", "cortex-m0", "m0"), default="cortex-m4f",
                   help="cortex-m4f (float), cortex-m7d (double) or cortex-m0 (q31, integers only)")  # fmt: skip
    m.add_argument("--t-end", type=float, default=20.0, metavar="S", help="replayed seconds (default 20)")
    m.add_argument("--json", action="store_true", help="print one JSON object")


def _args_misra(x: argparse.ArgumentParser) -> None:
    x.add_argument("design", metavar="NAME|PATH", help="a design with a [target]")
    x.add_argument("--real", choices=("double", "float"), help="one precision (default: both)")
    x.add_argument("--json", action="store_true", help="print one JSON object")


def _args_montecarlo(o: argparse.ArgumentParser) -> None:
    o.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    o.add_argument("--runs", type=int, required=True, metavar="N", help="number of sampled plants")
    o.add_argument("--out", required=True, metavar="DIR", help="output folder (runs.csv, summary.json, plots)")
    o.add_argument("--vary", action="append", default=[], metavar="KEY=P%",
                   help="draw KEY's true value uniformly within +-P %% of the spec's (repeatable)")  # fmt: skip
    o.add_argument("--noise-counts", type=float, default=0.0, metavar="SIGMA", help="Gaussian encoder noise, counts")
    o.add_argument("--delay-samples", type=int, default=0, metavar="K", help="apply each command K samples late")
    o.add_argument("--controller", default="design", metavar="NAME",
                   help="design (the compiled C loop, default) or a baseline of the plant class")  # fmt: skip
    o.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the sampling and the noise (default 0)")
    o.add_argument("--t-end", type=float, metavar="T", help=T_HELP.replace("simulated seconds", "seconds per run"))
    where = o.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="W", help="local Dask worker processes (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    o.add_argument("--json", action="store_true", help="print the summary as JSON")


def _args_tune(u: argparse.ArgumentParser) -> None:
    u.add_argument("design", metavar="NAME|PATH", help=DESIGN_HELP)
    u.add_argument("--out", required=True, metavar="DIR", help="output folder (tuned.toml, tuning.json, plot)")
    u.add_argument("--runs", type=int, default=0, metavar="N", help="sampled plants besides the nominal one")
    u.add_argument("--vary", action="append", default=[], metavar="KEY=P%",
                   help="sample KEY's true value within +-P %% (repeatable, with --runs)")  # fmt: skip
    u.add_argument("--budget-s", type=float, default=120.0, metavar="S", help="wall-clock budget (default 120)")
    u.add_argument("--t-end", type=float, metavar="T",
                   help=T_HELP.replace("simulated seconds", "seconds of each C-loop run"))  # fmt: skip
    u.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the search and the sampling")
    where = u.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="W", help="local Dask worker processes (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler")
    u.add_argument("--json", action="store_true", help="print the summary as JSON")


def _args_certify(f: argparse.ArgumentParser) -> None:
    f.add_argument("design", metavar="NAME|PATH", help="a design with a [target]")
    f.add_argument("--json", action="store_true", help="print one JSON object")
    f.add_argument("--out", metavar="DIR", help="also write certificate.json and certificate.txt into DIR")
    f.add_argument("--real", choices=("exact", "double", "float", "q31"), default="exact",
                   help="the step: in exact arithmetic (default), the double or float C with its round-off bound "
                   "(prove-c --roundoff's), or the q31 step with its proven errors")  # fmt: skip
    f.add_argument("--horizon", type=float, default=3600.0, metavar="S",
                   help="the estimates' horizon and the nominal run's longest (default 3600 s)")  # fmt: skip
    # the defaults are certificate_proof.WORK and CAP_S (not imported here: the parser stays light; a test compares)
    f.add_argument("--work", default="6000", metavar="N",
                   help="the proof's work budget in boxes enclosed: each proof stops after N, the period search "
                   "starts none once the proofs have enclosed N (default 6000; the same result on any "
                   "machine)")  # fmt: skip
    f.add_argument("--cap-s", default="600", metavar="S",
                   help="the proof's outer wall-clock cap (default 600 s; if hit, the certificate says so: its "
                   "result then depends on the machine's load)")  # fmt: skip
    f.add_argument("--witness", action="store_true",
                   help="also seek quantisation errors within range that drive a marginal estimate out of its box: "
                   "a measured upper bracket on the proven horizon (seconds more)")  # fmt: skip


def _args_prove_c(pc: argparse.ArgumentParser) -> None:
    pc.add_argument("design", metavar="NAME|PATH", help="a design with a [target]")
    pc.add_argument("--real", choices=("double", "float", "q31"), default="double",
                    help="precision (default double; q31: the fixed-point step)")  # fmt: skip
    pc.add_argument("--out", default="prove-c", metavar="DIR",
                    help="folder of the harness and generated files (default: prove-c; in DIR/NAME_REAL/)")  # fmt: skip
    pc.add_argument("--json", action="store_true", help="print one JSON object")
    pc.add_argument("--roundoff", action="store_true",
                    help="also bound the step's round-off against the exact law (sound, per output), measure it, "
                    "and prove with WP that the C computes the law")  # fmt: skip
    pc.add_argument("--points", type=_positive_int, default=None, metavar="N",
                    help="--roundoff: envelope points of the measurement (default 100000)")  # fmt: skip
    pc.add_argument("--boxes", type=_positive_int, default=None, metavar="N",
                    help="--roundoff: sub-boxes of the envelope for the bound (default 2048)")  # fmt: skip


#: Every command, in the order of ``--help`` and of the docs' CLI page.
COMMANDS: tuple[Command, ...] = (  # name, help, arguments, run, library, exits, guide
    Command("designs", "list the built-in designs",
            _args_designs, _designs, "aof.builtin_names, aof.designs_path", (EXIT_OK, EXIT_INVALID), "guide/designs"),
    Command("derive", "build a design's laws symbolically and prove them",
            _args_derive, _derive, "aof.derive", _EXITS, "guide/derive"),
    Command("codegen", "generate the C controller step (verified first)",
            _args_codegen, _codegen, "aof.generate_c", _EXITS, "guide/codegen"),
    Command("fmu", "build a co-simulation FMU of the controller (and of the plant)",
            _args_fmu, _fmu, "aof.export_fmu", _EXITS, "guide/fmu"),
    Command("simulate", "simulate the closed loop, write CSV, summary and plots",
            _args_simulate, _simulate, "aof.simulate", _EXITS, "guide/simulation"),
    Command("compare", "run the plant class's baseline controllers beside the design",
            _args_compare, _compare, "aof.compare", _EXITS, "guide/simulation"),
    Command("run", "the main job: derive, prove, generate C, simulate all modes, plot",
            _args_run, _run, "aof.run_all", _EXITS, "guide/quickstart"),
    Command("bench", "measure the generated step, derive and codegen against the alternatives",
            _args_bench, _bench, "aof.bench", (EXIT_OK, EXIT_MACHINE), "guide/benchmarks"),
    Command("mcu", "build the controller for a Cortex-M, run it under QEMU, compare with the host",
            _args_mcu, _mcu, "aof.run_mcu", _EXITS, "guide/mcu"),
    Command("misra", "MISRA C:2012 report of the generated C (cppcheck), each rule's deviation",
            _args_misra, _misra, "aof.misra_report", _EXITS, "guide/misra"),
    Command("montecarlo", "run a Monte Carlo campaign of sampled plants on Dask",
            _args_montecarlo, _montecarlo, "aof.run_campaign", _EXITS, "guide/montecarlo"),
    Command("tune", "search the design numbers to meet the requirements on the C loop",
            _args_tune, _tune, "aof.tune", _EXITS, "guide/tuning"),
    Command("certify", "certify the sampled, quantised loop: largest safe period, error bounds, drift",
            _args_certify, _certify, "aof.certify", _EXITS, "guide/certify"),
    Command("prove-c", "prove the generated step free of run-time errors (NaN, inf) with Frama-C Eva",
            _args_prove_c, _prove_c, "aof.prove_c", _EXITS, "guide/prove-c"),
)  # fmt: skip


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``adaptive-of``, built from :data:`COMMANDS`."""
    p = argparse.ArgumentParser(
        prog="adaptive-of",
        description="Derive, prove and generate code for adaptive output-feedback controllers (position only).",
    )
    p.add_argument("--version", action="version", version=f"adaptive-of {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        one = sub.add_parser(command.name, help=command.help, description=command.help)
        command.arguments(one)
        one.set_defaults(run=command.run)
    return p


def synopsis(command: Command) -> str:
    """The command's one-line synopsis (``adaptive-of NAME ARGS [--opt V] ...``), read off its built parser."""
    one = argparse.ArgumentParser(prog=f"adaptive-of {command.name}", add_help=False)
    command.arguments(one)
    grouped = {id(a): g for g in one._mutually_exclusive_groups for a in g._group_actions}
    words, done = [], set()
    for action in one._actions:
        if id(action) in done:
            continue
        group = grouped.get(id(action))
        members = group._group_actions if group is not None else [action]
        done |= {id(a) for a in members}
        parts = [_usage(a) for a in members]
        if not action.option_strings:
            words.append(parts[0])
        elif group is not None:
            words.append(("" if group.required else "[") + " | ".join(parts) + ("" if group.required else "]"))
        else:
            words.append(parts[0] if action.required else f"[{parts[0]}]")
    return " ".join([f"adaptive-of {command.name}", *words])


def _usage(action: argparse.Action) -> str:
    """One argument as the synopsis writes it: NAME, --flag, --opt VALUE, --opt a|b, --opt V ... (repeatable)."""
    if not action.option_strings:
        return action.metavar or action.dest.upper()
    flag = action.option_strings[0]
    if action.nargs == 0:  # store_true and the like
        return flag
    value = "|".join(str(c) for c in action.choices) if action.choices else (action.metavar or action.dest.upper())
    return f"{flag} {value}" + (" ..." if isinstance(action, argparse._AppendAction) else "")


#: The generated part of docs/guide/cli.md lies between these two lines (docs/_ext/aof_cli.py writes it).
REFERENCE_BEGIN = "<!-- the commands: generated from adaptive_of.cli.COMMANDS by docs/_ext/aof_cli.py; do not edit -->"
REFERENCE_END = "<!-- end of the generated commands -->"


def reference() -> str:
    """The docs' synopsis block and table of the commands (docs/guide/cli.md), from :data:`COMMANDS`."""
    lines = [REFERENCE_BEGIN, "", "```", *(synopsis(c) for c in COMMANDS), "adaptive-of --version",
             "python -m adaptive_of ...          # the same", "```", "",
             "| command | what it does | in Python | exits | more |", "|---|---|---|---|---|"]  # fmt: skip
    for c in COMMANDS:
        python = ", ".join(f"`{name.strip()}`" for name in c.library.split(","))
        page = c.guide.removeprefix("guide/")
        lines.append(f"| `{c.name}` | {c.help} | {python} | {', '.join(map(str, c.exits))} | [{page}]({page}.md) |")
    return "\n".join([*lines, "", REFERENCE_END])


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: exit 0 on success, 1 when a check, a claim or the design fails, 2 on invalid input, 4 when
    the machine cannot do it (an OS error on a path, a missing tool or extra); 3 only for a bug of the tool."""
    started, started_cpu = time.monotonic(), time.process_time()
    own_process = argv is None  # the console script or python -m: the command may end its process
    args = parser().parse_args(argv)
    args.started, args.started_cpu, args.own_process = started, started_cpu, own_process
    from .core import messages

    messages.clear()
    try:
        with messages.recording():  # NumPy's and the solvers' warnings: counted, summarised in the verdict
            return args.run(args)
    except SpecError as exc:
        _say(f"error: {exc.one_line()}")
        return EXIT_INVALID
    except MachineError as exc:  # the OS refused (permissions, a full disk, a file for a folder) or a tool is missing
        _say(f"error: {exc}")
        return EXIT_MACHINE
    except DesignError as exc:
        where = getattr(args, "design", None)
        _say(f"design fails: {where}: {exc}" if where and where not in str(exc) else f"design fails: {exc}")
        return EXIT_FAILED
    except (VerificationError, AdaptiveOfError) as exc:
        _say(f"error: {exc}")
        return EXIT_FAILED
    except BrokenPipeError:
        # the reader went away (adaptive-of designs | head -1): end quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except RecursionError:
        _say("error: an input is nested too deeply to be read")
        return EXIT_INVALID
    except MemoryError:
        _say("error: out of memory")
        return EXIT_MACHINE
    except OSError as exc:  # an OS error no layer named: still the machine's, with the path and the reason
        _say(f"error: {MachineError.from_os('file system operation on', exc.filename or '?', exc)}")
        return EXIT_MACHINE
    except Exception as exc:  # a bug: still one line, and an exit code no valid outcome uses
        _say(f"internal error ({type(exc).__name__}: {exc}); please report it")
        return EXIT_BUG


def _say(message: str) -> None:
    """One line on stderr, whatever the message holds."""
    print("adaptive-of: " + escape.terminal(message), file=sys.stderr)
