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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; exit 0 on success, 1 when a check or the design fails, 2 on invalid input."""
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except SpecError as exc:
        print(f"adaptive-of: error: {exc.one_line()}", file=sys.stderr)
        return 2
    except DesignError as exc:
        print(f"adaptive-of: design fails: {exc}", file=sys.stderr)
        return 1
    except (VerificationError, AdaptiveOfError) as exc:
        print(f"adaptive-of: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
