"""The files of simulated runs (CSV, summary, plots, the modes' agreement), each summary computed once."""

from __future__ import annotations

import math

import numpy as np

from ..core import JSONObject, escape
from ..sim import RunSummary, Trajectory, summarize, to_csv
from ..sim import figures as plots


def _relative(value: float, base: float) -> float:
    """|value - base| / |base|; 0 when both are equal, inf (null in JSON) against a base of 0 or not finite."""
    if value == base:
        return 0.0
    with np.errstate(all="ignore"):
        rel = abs(value - base) / abs(base) if base != 0 else math.inf
    return float(rel) if math.isfinite(rel) else math.inf


def agreement(runs: list[Trajectory], summaries: list[RunSummary]) -> JSONObject:
    """agreement.json: how far the modes are apart, peaks and final estimates relative to the first (continuous) run."""
    base = summaries[0]
    modes: JSONObject = {}
    for traj, s in zip(runs[1:], summaries[1:], strict=True):
        est: JSONObject = {
            k: _relative(v.estimate, base.final_estimates[k].estimate) for k, v in s.final_estimates.items()
        }
        modes[traj.mode] = {"peak_abs_u_rel_diff": _relative(s.peak_abs_u, base.peak_abs_u),
                            "final_estimate_rel_diff": est}  # fmt: skip
    return {"reference_mode": runs[0].mode, "modes": modes}


def run_files(
    runs: list[Trajectory], prefix: str = "", always_folders: bool = False
) -> tuple[dict[str, str | bytes], list[RunSummary]]:
    """Every output file of the runs, by path, and their summaries.

    One run writes ``trajectory.csv``, ``summary.json`` and the PNGs at the top; several runs
    each write them in a folder named by the mode, plus ``modes.png`` and ``agreement.json``.
    """
    summaries = [summarize(traj) for traj in runs]
    files: dict[str, str | bytes] = {}
    for traj, summary in zip(runs, summaries, strict=True):
        where = prefix if len(runs) == 1 and not always_folders else f"{prefix}{traj.mode}/"
        files[f"{where}trajectory.csv"] = to_csv(traj)
        files[f"{where}summary.json"] = escape.json_text(summary.as_dict()) + "\n"
        for name, png in plots.pngs(traj, summary).items():
            files[where + name] = png
    if len(runs) > 1:
        files[f"{prefix}modes.png"] = plots.png_bytes(plots.modes_figure(runs, summaries))
        files[f"{prefix}agreement.json"] = escape.json_text(agreement(runs, summaries)) + "\n"
    return files, summaries
