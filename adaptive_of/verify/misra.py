"""The MISRA C:2012 report of a design's generated controller files, every remaining rule with its deviation."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..codegen import MisraReport, casadi_as_written, check_files, controller_files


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
        Findings per rule and per precision (``by_folder``), each rule with its written deviation
        (``codegen/misra_deviations.toml``) or listed in ``undeviated``; ``passed`` when none is;
        ``before``: the same analysis with the law file as CasADi writes it (the count codegen's
        MISRA fixes start from).

    Raises
    ------
    SpecError
        For a spec without ``[target]`` or a bad ``real``.
    ProofError
        When the design fails a check.
    MisraToolError
        When cppcheck is not installed.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> report = aof.misra_report("pendulum", real="float")
    >>> report.passed
    True
    """
    from ..codegen import build_step
    from ..pipeline import as_derivation, generate_c

    d = as_derivation(design)
    code = generate_c(d, real, plant=False)
    embedded, before = {}, {}
    function = build_step(d.design).function  # the law CasADi writes, before codegen cuts and rewrites it
    for name, text in code.files.items():
        folder, _, base = name.partition("/")
        if base in controller_files(folder.rpartition("_")[0]):
            embedded[str(Path(folder, base))] = text
            before[str(Path(folder, base))] = text
    for folder in {str(Path(name).parent) for name in embedded}:
        prefix, _, precision = folder.rpartition("_")
        code_c, code_h = casadi_as_written(function, precision)
        before[str(Path(folder, f"{prefix}_law.c"))], before[str(Path(folder, f"{prefix}_law.h"))] = code_c, code_h
    with ThreadPoolExecutor(2) as pool:  # two cppcheck processes at once: the before and the after
        after, was = pool.map(check_files, (embedded, before))
    return replace(after, before=was)
