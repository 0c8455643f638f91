"""Numbers of a simulated run: peaks, saturation, settling, final errors and estimates, and the report's claims."""

from __future__ import annotations

from typing import Any

import numpy as np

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


def _claims(traj: Trajectory, summary: dict[str, Any]) -> list[dict[str, Any]]:
    c, t = traj.columns, traj.columns["t"]
    claims: list[dict[str, Any]] = []
    final_rel = {k: v["rel_error"] for k, v in summary["final_estimates"].items()}
    if traj.tracking and traj.u_max is None:
        e = errors(traj)
        worst = max(abs(float(v[-1])) for v in e.values())
        claims.append(
            _claim("report §2.3: the state errors converge to zero", worst < 1e-3, f"final max |e| = {worst:.3g}")
        )
        worst_est = max(final_rel.values())
        claims.append(
            _claim(
                "report §2.4.2: under persistent excitation the estimates converge to the true values",
                worst_est < 0.01,
                f"largest final relative error {worst_est:.3g} (within 1 %: {worst_est < 0.01})",
            )
        )
    elif not traj.tracking:
        x0 = max(abs(float(v[0])) for v in _vector(c, "x1") + _vector(c, "x2"))
        xf = max(abs(float(v[-1])) for v in _vector(c, "x1") + _vector(c, "x2"))
        coupled = any(k.startswith("W_tilde") for k in c)
        where = "report §3.6" if coupled else "report §2.4.1"
        claims.append(
            _claim(f"{where}: the states are regulated to zero", xf < 1e-2 * x0, f"max |x| {x0:.3g} -> {xf:.3g}")
        )
        if coupled:
            wpeak = max(float(np.max(np.abs(v))) for k, v in c.items() if k.startswith("W_tilde"))
            wf = max(abs(float(v[-1])) for k, v in c.items() if k.startswith("W_tilde"))
            claims.append(
                _claim(
                    "report §3.6: the W_f estimate error tends to zero",
                    wf < 1e-2 * wpeak,
                    f"max |W_tilde| {wpeak:.3g} (peak) -> {wf:.3g} (final)",
                )
            )
        tail = t >= t[-1] - 0.1 * t[-1]
        drift = max(float(np.ptp(c[k][tail])) for k in c if k.startswith("est_"))
        claims.append(
            _claim(
                f"{where}: the estimates stay bounded and settle to constants (not the true values)",
                drift < 1e-3 and max(final_rel.values()) > 0.01,
                f"change over the last 10 % of the run {drift:.3g}; final relative errors "
                + ", ".join(f"{k} {v:.3g}" for k, v in final_rel.items()),
            )
        )
    if traj.u_max is not None:
        sat = summary["saturated_samples"]
        claims.append(
            _claim(
                "report §4.4: no control saturation",
                sat == 0,
                f"{sat} saturated samples, peak |u| {summary['peak_abs_u']:.6g}",
            )
        )
        if traj.tracking:
            r_end = float(c["r2"][-1])
            over = (float(np.max(c["x2"])) - r_end) / abs(r_end)
            e2 = c["x2"] - c["r2"]
            late = t >= 0.5 * t[-1]
            crossings = int(np.sum(np.diff(np.sign(e2[late][np.abs(e2[late]) > 1.0])) != 0))
            claims.append(
                _claim(
                    "report §4.4: a non-oscillatory response",
                    over < 0.005,
                    f"velocity overshoot {100 * over:.3g} % of the final reference; "
                    f"sign changes of x2 - r2 beyond 1 count/s in the second half: {crossings}",
                )
            )
            final_err = float(np.max(np.abs(e2[t >= t[-1] - 1.0])))
            claims.append(
                _claim(
                    "report §4.5: the velocity tracks the reference",
                    final_err < 3.0,
                    f"max |x2 - r2| over the last second {final_err:.3g} counts/s",
                )
            )
    return claims


def _claim(text: str, holds: bool, value: str) -> dict[str, Any]:
    return {"claim": text, "holds": bool(holds), "value": value}


def summarize(traj: Trajectory) -> dict[str, Any]:
    """summary.json of a run."""
    c, t = traj.columns, traj.columns["t"]
    us = _vector(c, "u")
    peak_u = max(float(np.max(np.abs(u))) for u in us)
    unsat = _vector(c, "u_unsat") or us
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
    }
    summary["claims"] = _claims(traj, summary)
    return summary
