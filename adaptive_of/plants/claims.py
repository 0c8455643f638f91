"""Claims a plant class may measure a run against: convergence, regulation, settling, saturation, tracking.

Each takes a run (a :class:`~adaptive_of.sim.trajectory.Trajectory`, used through its columns,
``series`` and ``errors``) and returns :class:`~adaptive_of.plants.protocol.Claim` objects.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .protocol import Claim


def claims_tracking_converges(traj: Any, summary: dict[str, Any], where: str) -> list[Claim]:
    """The errors go to zero and, under persistent excitation, the estimates to the true values."""
    e = traj.errors()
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


def claim_regulated(traj: Any, where: str, tolerance: float = 1e-2) -> Claim:
    """The states are regulated to zero: max |x| falls below ``tolerance`` of its start."""
    x0 = max(abs(float(v[0])) for v in traj.series("x1") + traj.series("x2"))
    xf = max(abs(float(v[-1])) for v in traj.series("x1") + traj.series("x2"))
    return Claim(f"{where}: the states are regulated to zero", xf < tolerance * x0, f"max |x| {x0:.3g} -> {xf:.3g}")


def claim_estimates_settle(traj: Any, summary: dict[str, Any], where: str) -> Claim:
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


def claim_position_settles(traj: Any, where: str, counts: float) -> Claim:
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


def claims_velocity_step(traj: Any, where: str, overshoot: float = 0.005, band: float = 3.0) -> list[Claim]:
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
