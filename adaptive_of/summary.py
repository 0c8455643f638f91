"""Numbers of a simulated run: peaks, saturation, settling, final errors and estimates, and the report's claims."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import plants
from .plants import Claim
from .simulate import Trajectory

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


def _vector(cols: dict[str, np.ndarray], name: str) -> list[np.ndarray]:
    if name in cols:
        return [cols[name]]
    out, i = [], 1
    while f"{name}_{i}" in cols:
        out.append(cols[f"{name}_{i}"])
        i += 1
    return out


def errors(traj: Trajectory) -> dict[str, np.ndarray]:
    """The tracking errors (e1 = x1 - r1, e2 = x2 - r2), or the states for stabilization."""
    c = traj.columns
    if traj.tracking:
        return {"e1": c["x1"] - c["r1"], "e2": c["x2"] - c["r2"]}
    out = {}
    for name in ("x1", "x2"):
        for i, v in enumerate(_vector(c, name)):
            out[name if name in c else f"{name}_{i + 1}"] = v
    return out


# Claims a plant class may measure a run against (the classes choose; nothing here knows them).


def claims_tracking_converges(traj: Trajectory, summary: dict[str, Any], where: str) -> list[Claim]:
    """The errors go to zero and, under persistent excitation, the estimates to the true values."""
    e = errors(traj)
    worst = max(abs(float(v[-1])) for v in e.values())
    final_rel = {k: v["rel_error"] for k, v in summary["final_estimates"].items()}
    worst_est = max(final_rel.values()) if final_rel else 0.0
    return [
        Claim(f"{where}: the state errors converge to zero", worst < 1e-3, f"final max |e| = {worst:.3g}"),
        Claim(
            f"{where}: under persistent excitation the estimates converge to the true values",
            worst_est < 0.01,
            f"largest final relative error {worst_est:.3g} (within 1 %: {worst_est < 0.01})",
        ),
    ]


def claim_regulated(traj: Trajectory, where: str, tolerance: float = 1e-2) -> Claim:
    """The states are regulated to zero: max |x| falls below ``tolerance`` of its start."""
    c = traj.columns
    x0 = max(abs(float(v[0])) for v in _vector(c, "x1") + _vector(c, "x2"))
    xf = max(abs(float(v[-1])) for v in _vector(c, "x1") + _vector(c, "x2"))
    return Claim(f"{where}: the states are regulated to zero", xf < tolerance * x0, f"max |x| {x0:.3g} -> {xf:.3g}")


def claim_estimates_settle(traj: Trajectory, summary: dict[str, Any], where: str) -> Claim:
    """Without excitation the estimates stay bounded and settle, to constants other than the true values."""
    c, t = traj.columns, traj.columns["t"]
    final_rel = {k: v["rel_error"] for k, v in summary["final_estimates"].items()}
    tail = t >= t[-1] - 0.1 * t[-1]
    drift = max(float(np.ptp(c[k][tail])) for k in c if k.startswith("est_"))
    return Claim(
        f"{where}: the estimates stay bounded and settle to constants (not the true values)",
        drift < 1e-3 and max(final_rel.values()) > 0.01,
        f"change over the last 10 % of the run {drift:.3g}; final relative errors "
        + ", ".join(f"{k} {v:.3g}" for k, v in final_rel.items()),
    )


def claim_no_saturation(summary: dict[str, Any], where: str) -> Claim:
    sat = summary["saturated_samples"]
    return Claim(
        f"{where}: no control saturation", sat == 0, f"{sat} saturated samples, peak |u| {summary['peak_abs_u']:.6g}"
    )


def claim_position_settles(traj: Trajectory, where: str, counts: float) -> Claim:
    """The measured position ends within ``counts`` encoder counts of its target (0 or r1)."""
    c = traj.columns
    if "counts" not in c:
        return Claim(
            f"{where}: the position settles within {counts:g} encoder counts", False, "no encoder in this mode"
        )
    target = c["r1"] if "r1" in c else np.zeros_like(c["counts"])
    tail = c["t"] >= c["t"][-1] - 1.0
    worst = float(np.max(np.abs(c["counts"][tail] - np.floor(target[tail] * traj.counts_per_unit))))
    return Claim(
        f"{where}: the position settles within {counts:g} encoder counts of the target",
        worst <= counts,
        f"max |counts - target| over the last second {worst:g} counts",
    )


def claims_velocity_step(traj: Trajectory, where: str, overshoot: float = 0.005, band: float = 3.0) -> list[Claim]:
    """A velocity step: a non-oscillatory response, and the velocity tracks the reference."""
    c, t = traj.columns, traj.columns["t"]
    r_end = float(c["r2"][-1])
    over = (float(np.max(c["x2"])) - r_end) / abs(r_end)
    e2 = c["x2"] - c["r2"]
    late = t >= 0.5 * t[-1]
    crossings = int(np.sum(np.diff(np.sign(e2[late][np.abs(e2[late]) > 1.0])) != 0))
    final_err = float(np.max(np.abs(e2[t >= t[-1] - 1.0])))
    vu = traj.units[1]
    return [
        Claim(
            f"{where}: a non-oscillatory response",
            over < overshoot,
            f"velocity overshoot {100 * over:.3g} % of the final reference; "
            f"sign changes of x2 - r2 beyond 1 {vu} in the second half: {crossings}",
        ),
        Claim(
            f"{where}: the velocity tracks the reference",
            final_err < band,
            f"max |x2 - r2| over the last second {final_err:.3g} {vu}",
        ),
    ]


def summarize(traj: Trajectory) -> dict[str, Any]:
    """summary.json of a run."""
    c, t = traj.columns, traj.columns["t"]
    us = _vector(c, "u")
    stats = traj.stats or {}
    unsat = _vector(c, "u_unsat") or us
    if "peak_abs_u" in stats:  # the loop's full-rate figures, whatever the decimation of the rows
        peak_u, saturated = float(stats["peak_abs_u"]), int(stats["saturated"])
    else:
        peak_u = max(float(np.max(np.abs(u))) for u in unsat)
        saturated = 0 if traj.u_max is None else int(sum(np.sum(np.abs(u) > traj.u_max) for u in unsat))
    errs = errors(traj)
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
        "settling_time_s": {k: settling_time(t, v) for k, v in errs.items()},
        "settling_band": SETTLING_BAND,
        "final_errors": {k: float(v[-1]) for k, v in errs.items()},
        "final_estimates": finals,
        "V_initial": float(V[0]),
        "V_final": float(V[-1]),
        "V_monotone": bool(np.all(dV <= 1e-9 * scale)),
        "V_max_increase": float(max(np.max(dV), 0.0)),
        "units": {"position": traj.units[0], "velocity": traj.units[1], "control": traj.units[2]},
        "decimation": {
            "every": traj.every,
            "note": "one row kept every `every` samples; peak |u| and saturated samples are counted at the full rate"
            if traj.every > 1
            else "every sample kept",
        },
        "diverged": bool(stats.get("diverged", False)),
        "diverged_at": stats.get("diverged_at"),
        "unproven": traj.unproven,
    }
    summary["claims"] = [c.as_dict() for c in plants.claims_of(traj.spec, traj, summary)]
    return summary
