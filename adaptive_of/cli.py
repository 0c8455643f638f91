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
