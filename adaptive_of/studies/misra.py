"""The MISRA C:2012 report of a design's generated controller files, every remaining rule with its deviation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..codegen.misra import MisraReport, check_files
from ..codegen.sources import controller_files


def misra_report(design: Any, real: str | None = None) -> MisraReport:
    """Generate a design's controller C and report its MISRA C:2012 findings (cppcheck's misra addon).

    Parameters
    ----------
    design : Derivation, Spec, str or Path
        A built-in name, a spec path, a spec or a derivation with a ``[target]`` (proved first).
    real : {"double", "float"}, optional
        One precision; both by default (each folder analysed on its own).

    Returns
    -------
    MisraReport
        Findings per rule, each rule with its written deviation (``codegen/misra_deviations.toml``)
        or listed in ``undeviated``; ``passed`` when none is.

    Raises
    ------
    SpecError
        For a spec without ``[target]`` or a bad ``real``.
    ProofError
        When the design fails a check.
    MisraToolError
        When cppcheck is not installed.
    """
    from ..pipeline.steps import generate_c

    code = generate_c(design, real, plant=False)
    embedded = {}
    for name, text in code.files.items():
        folder, _, base = name.partition("/")
        if base in controller_files(folder.rsplit("_", 1)[0]):
            embedded[str(Path(folder, base))] = text
    return check_files(embedded)
