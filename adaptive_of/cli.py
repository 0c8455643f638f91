"""The adaptive-of command line: thin wrappers over the pipeline."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .errors import AdaptiveOfError, DesignError, SpecError, VerificationError
from .spec import builtin_names, resolve_path


def _designs(args: argparse.Namespace) -> int:
    if args.path:
        print(resolve_path(args.path))
        return 0
    from .spec import load_spec

    for name in builtin_names():
        print(f"{name:22s} {load_spec(name).title}")
    return 0


def _derive(args: argparse.Namespace) -> int:
    from . import report
    from .fsio import write_text_atomic
    from .pipeline import derive

    if args.report and not Path(args.report).parent.resolve().is_dir():
        raise SpecError(f"cannot write the report: no folder {Path(args.report).parent}")
    d = derive(args.design)
    print(report.json_text(d) if args.json else report.text(d))
    if args.report:
        write_text_atomic(args.report, report.markdown(d))
    d.design.require_constraints()  # numbers that violate the report's conditions: an invalid spec, exit 2
    return 0 if d.passed else 1


def _codegen(args: argparse.Namespace) -> int:
    from .codegen import generate
    from .discrete import build_step
    from .fsio import replace_dir_atomic
    from .pipeline import build_design
    from .spec import load_spec
    from .verify import verify

    spec = load_spec(args.design)
    design = build_design(spec)
    design.require_constraints()
    step = build_step(design)
    if not args.no_verify:
        failed = [c.name for c in verify(design) if not c.passed]
        if failed:
            print(f"adaptive-of: refusing to generate code for a law that fails {', '.join(failed)}", file=sys.stderr)
            return 1
    reals = [args.real] if args.real else ["double", "float"]
    outputs = [generate(step, spec, real) for real in reals]
    out = Path(args.out)
    if args.check:
        stale = []
        for g in outputs:
            folder = out / g.folder
            have = {p.name for p in folder.iterdir() if p.is_file()} if folder.is_dir() else set()
            for name, text in sorted(g.files.items()):
                path = folder / name
                if name not in have or path.read_text(encoding="utf-8") != text:
                    stale.append(str(path))
            stale += [str(folder / n) for n in sorted(have - set(g.files))]
        if stale:
            print(f"adaptive-of: stale generated code: {', '.join(stale)}", file=sys.stderr)
            return 1
        print(f"generated code in {out} is up to date ({sum(len(g.files) for g in outputs)} files)")
        return 0
    for g in outputs:
        replace_dir_atomic(out / g.folder, g.files)
        print(f"wrote {out / g.folder}: {', '.join(sorted(g.files))}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from .fsio import write_files
    from .pipeline import build_design
    from .results import run_files
    from .simulate import MODES, simulate
    from .spec import load_spec

    if not (args.t_end > 0 and args.t_end < 1e6):
        raise SpecError(f"--t-end must be a positive number of seconds below 1e6, got {args.t_end!r}")
    spec = load_spec(args.design)
    design = build_design(spec)
    design.require_constraints()
    modes = list(MODES) if args.mode == "all" else [args.mode]
    runs = [simulate(design, mode, args.t_end) for mode in modes]
    files, summaries = run_files(runs)
    write_files(args.out, files)
    for traj, s in zip(runs, summaries, strict=True):
        held = sum(c["holds"] for c in s["claims"])
        print(
            f"{spec.name} {traj.mode}: {s['samples']} samples to t = {s['t_end']:g} s, peak |u| {s['peak_abs_u']:.6g}, "
            f"saturated {s['saturated_samples']}, V monotone {s['V_monotone']}, claims held {held}/{len(s['claims'])}"
        )
        for c in s["claims"]:
            print(f"  {'holds' if c['holds'] else 'FAILS'}: {c['claim']}: {c['value']}")
    print(f"wrote {args.out}: {', '.join(sorted(files))}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    import json

    from . import baselines, plots
    from .fsio import write_files
    from .pipeline import build_design
    from .simulate import Progress, _truth
    from .spec import load_spec

    if not (args.t_end > baselines.TRANSIENT_S and args.t_end < 1e5):
        raise SpecError(f"--t-end must be more than {baselines.TRANSIENT_S:g} s (the transient), got {args.t_end!r}")
    spec = load_spec(args.design)
    if spec.plant_class != "rotor_friction" or spec.target is None or spec.reference.kind != "velocity_step":
        raise SpecError(
            "compare runs the report's baselines on a rotor_friction design with a [target] and a velocity step"
        )
    design = build_design(spec)
    design.require_constraints()
    truth = list(_truth(design).values())
    runs, rows = {}, {}
    for name, runner in baselines.runners(design).items():
        prog = Progress(f"compare: {name}", args.t_end, args.t_end * 0.05)
        runs[name] = runner(args.t_end, prog.update)
        rows[name] = baselines.metrics(runs[name], truth, spec.target.u_max)
    table = baselines.table_markdown(rows, args.t_end)
    files = {
        "comparison.md": table,
        "comparison.json": json.dumps({"t_end": args.t_end, "controllers": rows}, indent=2) + "\n",
        "comparison.png": plots.png_bytes(baselines.figure(runs)),
    }
    write_files(args.out, files)
    print(table, end="")
    free = rows["velocity_free (this design)"]["chatter_rms_du"]
    bd = rows["CE, backward difference"]["chatter_rms_du"]
    print(f"chatter of the backward-difference CE baseline / this design: {bd / free:.3g}")
    print(f"wrote {args.out}: {', '.join(sorted(files))}")
    return 0


def _run(args: argparse.Namespace) -> int:
    """The main job: derive and prove, generate the C, simulate (continuous, discrete, C loop), plot."""
    from . import report
    from .codegen import generate
    from .discrete import build_step
    from .fsio import write_files
    from .pipeline import derive
    from .results import run_files
    from .simulate import simulate

    d = derive(args.design)
    print(report.text(d))
    d.design.require_constraints()
    if not d.passed:
        print("adaptive-of: the law fails its proof; no code generated, nothing simulated", file=sys.stderr)
        return 1
    files: dict[str, str | bytes] = {"derivation.md": report.markdown(d), "derivation.json": report.json_text(d) + "\n"}
    modes = ["continuous"]
    if d.spec.target is not None:
        step = build_step(d.design)
        for real in ("double", "float"):
            g = generate(step, d.spec, real)
            files.update({f"generated/{g.folder}/{n}": t for n, t in g.files.items()})
        if d.spec.plant_class == "rotor_friction":
            modes += ["discrete", "c"]
    runs = [simulate(d.design, mode, args.t_end) for mode in modes]
    sim_files, summaries = run_files(runs, "simulation/")
    files.update(sim_files)
    for traj, s in zip(runs, summaries, strict=True):
        held = sum(c["holds"] for c in s["claims"])
        print(f"simulated {traj.mode}: peak |u| {s['peak_abs_u']:.6g}, saturated {s['saturated_samples']}, "
              f"claims held {held}/{len(s['claims'])}")  # fmt: skip
    write_files(args.out, files)
    print(f"wrote {args.out}: derivation.md, generated/, simulation/ ({len(files)} files)")
    return 0


def _bench(args: argparse.Namespace) -> int:
    import json

    from . import bench

    results = bench.run()
    print(json.dumps(results, indent=2) if args.json else bench.table(results), end="\n" if args.json else "")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="adaptive-of",
        description="Derive, prove and generate code for adaptive output-feedback controllers (position only).",
    )
    p.add_argument("--version", action="version", version=f"adaptive-of {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("designs", help="list the built-in designs")
    d.add_argument("--path", metavar="NAME", help="print the path of a design's spec file")
    d.set_defaults(run=_designs)
    v = sub.add_parser("derive", help="build a design's laws symbolically and prove them")
    v.add_argument("design", metavar="NAME|PATH", help="a built-in design name or a path to a TOML spec")
    v.add_argument("--json", action="store_true", help="print a machine-readable report")
    v.add_argument("--report", metavar="FILE.md", help="also write a Markdown derivation report")
    v.set_defaults(run=_derive)
    c = sub.add_parser("codegen", help="generate the C controller step (verified first)")
    c.add_argument("design", metavar="NAME|PATH", help="a built-in design name or a path to a TOML spec")
    c.add_argument("--out", default="generated", metavar="DIR", help="output folder (default: generated)")
    c.add_argument("--real", choices=("double", "float"), help="one precision only (default: both)")
    c.add_argument("--check", action="store_true", help="fail, naming the file, if DIR is stale")
    c.add_argument("--no-verify", action="store_true", help="skip the proofs before generating")
    c.set_defaults(run=_codegen)
    s = sub.add_parser("simulate", help="simulate the closed loop, write CSV, summary and plots")
    s.add_argument("design", metavar="NAME|PATH", help="a built-in design name or a path to a TOML spec")
    s.add_argument("--out", required=True, metavar="DIR", help="output folder")
    s.add_argument("--mode", choices=("continuous", "discrete", "c", "all"), default="continuous")
    s.add_argument("--t-end", type=float, default=20.0, metavar="T", help="simulated seconds (default 20)")
    s.set_defaults(run=_simulate)
    k = sub.add_parser("compare", help="run the report's baseline controllers beside the design")
    k.add_argument("design", metavar="NAME|PATH", help="a rotor_friction design (cmg_rotor)")
    k.add_argument("--out", required=True, metavar="DIR", help="output folder")
    k.add_argument("--t-end", type=float, default=300.0, metavar="T", help="simulated seconds (default 300)")
    k.set_defaults(run=_compare)
    r = sub.add_parser("run", help="the main job: derive, prove, generate C, simulate all modes, plot")
    r.add_argument("design", metavar="NAME|PATH", help="a built-in design name or a path to a TOML spec")
    r.add_argument("--out", required=True, metavar="DIR", help="output folder")
    r.add_argument("--t-end", type=float, default=20.0, metavar="T", help="simulated seconds (default 20)")
    r.set_defaults(run=_run)
    b = sub.add_parser("bench", help="measure the generated step, derive and codegen against the alternatives")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(run=_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit 0 on success, 1 when a check or the design fails, 2 on invalid input."""
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except SpecError as exc:
        _say(f"error: {exc.one_line()}")
        return 2
    except DesignError as exc:
        _say(f"design fails: {exc}")
        return 1
    except (VerificationError, AdaptiveOfError) as exc:
        _say(f"error: {exc}")
        return 1
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # a bug: still one line, and an exit code no valid outcome uses
        _say(f"internal error ({type(exc).__name__}: {exc}); please report it")
        return 3


def _say(message: str) -> None:
    """One line on stderr, whatever the message holds."""
    print("adaptive-of: " + " ".join(message.split()), file=sys.stderr)
