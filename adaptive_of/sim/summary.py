"""Numbers of a simulated run: peaks, saturation, settling, final errors and estimates, and the report's claims."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import plants
from ..plants.claims import shrinking
from ..plants.protocol import Claim
from . import requirements
from .twin import DIVERGED

SETTLING_BAND = 0.02  # settled: stays within 2 % of the signal's peak from then on


def settling_time(t: np.ndarray, e: np.ndarray, band: float = SETTLING_BAND) -> float | None:
    """Last time |e| leaves the band ``band * max|e|`` (None if it never settles before the end)."""
    peak = float(np.max(np.abs(e)))
    if peak == 0.0:
        return 0.0
    outside = np.nonzero(np.abs(e) > band * peak)[0]
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


def summarize(traj: Any) -> dict[str, Any]:
    """summary.json of a run."""
    c, t = traj.columns, traj.columns["t"]
    us = traj.series("u")
    stats = traj.stats
    unsat = traj.series("u_unsat") or us
    if stats is not None and stats.peak_abs_u is not None:  # the loop's full-rate figures, whatever the decimation
        peak_u, saturated = float(stats.peak_abs_u), int(stats.saturated)
    else:
        peak_u = max(float(np.max(np.abs(u))) for u in unsat)
        lo, hi = traj.u_range or (-np.inf, np.inf)
        saturated = int(sum(np.sum((u > hi) | (u < lo)) for u in unsat))
    errs = traj.errors()
    V = c["V"]
    dV = np.diff(V)
    scale = max(float(np.max(np.abs(V))), 1e-300)
    finals = {}
    for k, true in traj.truth.items():
        est = float(c[k][-1])
        finals[k] = {"estimate": est, "true": true, "rel_error": abs(est - true) / max(abs(true), 1e-300)}
    summary: dict[str, Any] = {
        "design": traj.design,
        "mode": traj.mode,
        "t_end": float(t[-1]),
        "samples": len(t),
        "peak_abs_u": peak_u,
        "saturated_samples": saturated,
        "u_max": traj.u_max,
        "u_min": None if traj.u_range is None else traj.u_range[0],
        "settling_time_s": {k: settling_time(t, v) for k, v in errs.items()},
        "settling_band": SETTLING_BAND,
        "final_errors": {k: float(v[-1]) for k, v in errs.items()},
        "final_estimates": finals,
        "V_initial": float(V[0]),
        "V_final": float(V[-1]),
        "V_monotone": bool(np.all(dV <= 1e-9 * scale)),
        "V_max_increase": float(max(np.max(dV), 0.0)) if dV.size else 0.0,  # one row: a run that failed at once
        "units": {"position": traj.units[0], "velocity": traj.units[1], "control": traj.units[2]},
        "decimation": {
            "every": traj.every,
            "note": "one row kept every `every` samples; peak |u| and saturated samples are counted at the full rate"
            if traj.every > 1
            else "every sample kept",
        },
        "diverged": bool(stats is not None and stats.diverged),
        "diverged_at": None if stats is None else stats.diverged_at,
        "diverged_reason": None if stats is None else stats.why,  # a stop that is not a state beyond 1e12
        "excitation": dict(traj.excitation),
        "unproven": traj.unproven,
    }
    _divergence(traj, summary)
    wanted, source, saturation = requirements.asked(
        traj.spec, dict(plants.get(traj.spec.plant_class).requirements(traj.spec))
    )
    summary["requirements_source"] = source
    summary["requirements"] = requirements.evaluate(traj, summary, wanted, saturation)
    claims = plants.claims_of(traj.spec, traj, summary)
    if traj.certificate is not None and "counts" in traj.columns:  # the quantised loops: what was certified
        claims.append(certificate_claim(traj))
    summary["claims"] = [c.as_dict() for c in claims]
    return summary


def certificate_claim(traj: Any) -> Claim:
    """The run stays within its certificate's bounds (position counts, velocity, command) after settling.

    Measured over the run's last quarter as deviations from the certified operating point; a
    bound exceeded is a failed claim, unless the deviation is still shrinking (not yet met: the
    run is shorter than its transient).
    """
    cert = traj.certificate
    t = traj.columns["t"]
    late = t >= t[-1] - 0.25 * (t[-1] - t[0])
    cpu = traj.counts_per_unit

    def ref(name: str, i: int, default: Any) -> Any:
        r = traj.reference(name, i)
        return default if r is None else r

    pos = np.max(np.vstack([np.abs(x * cpu - ref("r1", i, 0.0) * cpu - cert["pos_operating"][i])
                            for i, x in enumerate(traj.series("x1"))]), axis=0)  # fmt: skip
    vel = np.max(np.vstack([np.abs(x - ref("r2", i, cert["x2_operating"][i]))
                            for i, x in enumerate(traj.series("x2"))]), axis=0)  # fmt: skip
    cmd = np.max(np.vstack([np.abs(u - cert["u_operating"][i]) for i, u in enumerate(traj.series("u"))]), axis=0)
    bounds = cert["bounds"]
    measured = {"position_counts": pos, "velocity": vel, "command": cmd}
    parts, over, shrinking_all = [], [], True
    for key, series in measured.items():
        m = float(np.max(series[late]))
        parts.append(f"{key} {m:.4g} / {bounds[key]:.4g}")
        if not m <= bounds[key]:
            over.append(key)
            shrinking_all &= shrinking(t, series)
    claim = "the quantised loop stays within its certified bounds (measured / certified, over the last quarter)"
    value = ", ".join(parts)
    if not over:
        return Claim(claim, True, value)
    return Claim(claim, False, value + f"; beyond: {', '.join(over)}", "not yet met" if shrinking_all else "fails")


def _divergence(traj: Any, summary: dict[str, Any]) -> None:
    """A run diverged when a state, of the plant or of the controller, or the command is non-finite or
    beyond 1e12 (the loops stop on the plant's; a command of 5e230 behind a saturated DAC counts too)."""
    if summary["diverged"]:
        return
    peak = summary["peak_abs_u"]
    bad = [k for k, v in traj.columns.items() if k != "V" and not np.all(np.isfinite(v) & (np.abs(v) <= DIVERGED))]
    if not math.isfinite(peak) or peak > DIVERGED or bad:
        what = bad[0] if bad else "the unsaturated command"
        t = traj.columns["t"]
        at = (
            float(t[np.argmax(~(np.isfinite(traj.columns[what]) & (np.abs(traj.columns[what]) <= DIVERGED)))])
            if bad
            else None
        )
        summary["diverged"] = True
        summary["diverged_at"] = at
        summary["diverged_signal"] = what
