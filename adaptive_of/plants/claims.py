"""Claims a plant class may measure a run against: convergence, regulation, settling, saturation, tracking.

Each takes a run (a :class:`~adaptive_of.sim.trajectory.Trajectory`, used through its columns,
``series`` and ``errors``) and returns :class:`~adaptive_of.plants.protocol.Claim` objects.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .protocol import Claim


def _position_counts(traj: Any) -> np.ndarray:
    """|position error| per row in encoder counts: what the encoder reads in a loop, the true error scaled
    in the continuous run (the tracking error, or the position itself when regulating)."""
    c = traj.columns
    zero = np.zeros_like(c["t"])

    def ref(i: int) -> np.ndarray:
        r = traj.reference("r1", i)
        return zero if r is None else r

    if "counts" in c or "counts_1" in c:  # each axis's reading against its reference, the worst axis
        counts = traj.series("counts")
        return np.max(np.vstack([np.abs(k - np.floor(ref(i) * traj.counts_per_unit)) for i, k in enumerate(counts)]),
                      axis=0)  # fmt: skip
    errs = [np.abs(x - ref(i)) for i, x in enumerate(traj.series("x1"))]
    return np.max(np.vstack(errs), axis=0) * traj.counts_per_unit


def _band_counts(traj: Any, summary: dict[str, Any]) -> float | None:
    """The position band the run is held to, in counts: the requirement's, else two counts of a [target]."""
    for r in summary.get("requirements", ()):
        if r["requirement"] == "position_band_counts":
            return float(r["limit"])
        if r["requirement"] == "position_band":
            return float(r["limit"]) * traj.counts_per_unit
    return 2.0 if traj.spec is not None and traj.spec.target is not None else None


def _tail(t: np.ndarray) -> np.ndarray:
    return t >= t[-1] - min(1.0, 0.5 * (t[-1] - t[0]))


def shrinking(t: np.ndarray, err: np.ndarray) -> bool:
    """Is the error's envelope shrinking: its largest value over the last quarter of the run at least 2 %
    below that over the quarter before (an asymptotic claim whose trend is right in a finite run; a flat
    or growing envelope is not)?"""
    span = t[-1] - t[0]
    last = err[t >= t[-1] - 0.25 * span]
    before = err[(t >= t[-1] - 0.5 * span) & (t < t[-1] - 0.25 * span)]
    if len(last) == 0 or len(before) == 0 or not np.all(np.isfinite(err)):
        return False
    return float(np.max(last)) < 0.98 * float(np.max(before))


def _converges(claim: str, t: np.ndarray, err: np.ndarray, band: float, unit: str) -> Claim:
    """Holds within the band over the last second; not yet met where the error still shrinks; else fails."""
    worst = float(np.max(err[_tail(t)]))
    value = f"max {worst:.3g} {unit} over the last second (band {band:g} {unit})"
    if worst <= band:
        return Claim(claim, True, value)
    if shrinking(t, err):
        return Claim(claim, False, value + "; still shrinking at the end of the run", "not yet met")
    return Claim(claim, False, value)


def _position_claim(traj: Any, summary: dict[str, Any], claim: str) -> Claim:
    t = traj.columns["t"]
    band = _band_counts(traj, summary)
    if band is not None:
        return _converges(claim, t, _position_counts(traj), band, "counts")
    # no encoder: within 1 % of the initial error, in the plant's unit
    err = _position_counts(traj)
    x0 = max(float(err[0]), max(abs(float(v[0])) for v in traj.series("x2")))
    return _converges(claim, t, err, 1e-2 * x0 if x0 > 0 else 1e-9, traj.units[0])


def excited(summary: dict[str, Any]) -> tuple[bool, str]:
    """Is the run persistently exciting, by the measure of its summary, and the numbers saying so."""
    pe = summary.get("excitation") or {}
    measure, threshold = pe.get("measure"), pe.get("threshold")
    if measure is None:
        return False, "no regressor measure for this design"
    text = (
        f"excitation sqrt(lambda_min) of the scaled regressors' Gram matrix over the last {pe['window_s']:.3g} s "
        f"= {measure:.3g} against {threshold:.3g} (what the actuator resolves)"
    )
    return measure > threshold, text


def claim_estimates_converge(traj: Any, summary: dict[str, Any], where: str) -> Claim:
    """Under persistent excitation the estimates converge to the true values; not applicable without it."""
    claim = f"{where}: under persistent excitation the estimates converge to the true values"
    ok, why = excited(summary)
    if not ok:
        return Claim(claim, False, f"not persistently exciting: {why}", "not applicable")
    c, t = traj.columns, traj.columns["t"]
    rel = {k: np.abs(c[k] - v) / max(abs(v), 1e-300) for k, v in traj.truth.items() if k in c}
    worst = np.max(np.vstack(list(rel.values())), axis=0) if rel else np.zeros_like(t)
    final = float(worst[-1])
    value = f"largest final relative error {final:.3g} (within 1 %: {final < 0.01}); {why}"
    if final < 0.01:
        return Claim(claim, True, value)
    if shrinking(t, worst):
        return Claim(claim, False, value + "; still shrinking", "not yet met")
    return Claim(claim, False, value)


def claims_tracking_converges(traj: Any, summary: dict[str, Any], where: str) -> list[Claim]:
    """The position error goes to zero (within the position band) and, under persistent excitation, the
    estimates to the true values."""
    return [
        _position_claim(traj, summary, f"{where}: the tracking error converges to zero"),
        claim_estimates_converge(traj, summary, where),
    ]


def claim_regulated(traj: Any, summary: dict[str, Any], where: str) -> Claim:
    """The states are regulated to zero: the position within the band (2 counts with a target; 1 % of the
    initial state without), the velocity reported."""
    what = "the positions track their references" if traj.tracking else "the states are regulated to zero"
    out = _position_claim(traj, summary, f"{where}: {what}")
    v = max(abs(float(x[-1])) for x in traj.series("x2"))
    return Claim(out.claim, out.holds, f"{out.value}; final |x2| {v:.3g} {traj.units[1]}", out.status)


def claim_estimates_settle(traj: Any, summary: dict[str, Any], where: str) -> Claim:
    """The estimates stay bounded and settle (without excitation, to constants that need not be the truth)."""
    c, t = traj.columns, traj.columns["t"]
    final_rel = {k: v["rel_error"] for k, v in summary["final_estimates"].items()}
    names = [k for k in c if k.startswith("est_")]
    if not names:
        return Claim(f"{where}: the estimates stay bounded and settle", False, "no estimates", "not applicable")
    scale = {k: max(float(np.max(np.abs(c[k]))), 1e-300) for k in names}
    change = np.max(np.vstack([np.abs(np.gradient(c[k], t)) / scale[k] for k in names]), axis=0)
    tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
    drift = max(float(np.ptp(c[k][tail])) / scale[k] for k in names)
    value = f"relative change over the last 10 % of the run {drift:.3g}; final relative errors " + ", ".join(
        f"{k} {v:.3g}" for k, v in final_rel.items()
    )
    claim = f"{where}: the estimates stay bounded and settle"
    if drift < 1e-3:
        return Claim(claim, True, value)
    if shrinking(t, change):
        return Claim(claim, False, value + "; still slowing down", "not yet met")
    return Claim(claim, False, value)


#: How far V may rise above V(0) in a claim that the estimates stay bounded: the share of a decaying perturbation
#: (the filter transient s'eps of Ch. 3's filtered states) and of the quantisers.
V_RISE = 0.01


def claim_estimates_bounded(traj: Any, where: str) -> Claim:
    """The estimates stay bounded while a reference moves (it keeps them moving: the Lyapunov argument bounds them,
    nothing settles them): V, which holds every estimate's error, stays at most its initial value (1 + V_RISE)."""
    V = traj.columns.get("V")
    claim = f"{where}: the estimates stay bounded while the reference moves (V, holding every estimate error)"
    if V is None or len(V) < 2 or not V[0] > 0:
        return Claim(claim, False, "no V to bound them by", "not applicable")
    rise = float(np.max(V)) / float(V[0]) if np.all(np.isfinite(V)) else np.inf
    value = f"max V / V(0) = {rise:.4g} (at most {1 + V_RISE:g}); V(end) / V(0) = {float(V[-1]) / float(V[0]):.3g}"
    return Claim(claim, bool(rise <= 1 + V_RISE), value)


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
    return velocity_step_claims(where, over, crossings, final_err, traj.units[1], overshoot, band)


def velocity_step_claims(where: str, over: float, crossings: int, final_err: float, unit: str,
                         overshoot: float = 0.005, band: float = 3.0) -> list[Claim]:  # fmt: skip
    """The two claims of :func:`claims_velocity_step` from its numbers (a campaign's batch measures them in C).

    Parameters
    ----------
    where : str
        The report's section.
    over : float
        Velocity overshoot, a fraction of the final reference: ``(max x2 - r2_end) / |r2_end|``.
    crossings : int
        Sign changes of x2 - r2 beyond 1 velocity unit in the second half of the run.
    final_err : float
        Largest |x2 - r2| over the last second.
    unit : str
        The velocity's unit.
    overshoot, band : float
        The limits of the two claims.
    """
    return [
        Claim(
            f"{where}: a non-oscillatory response",
            over < overshoot,
            f"velocity overshoot {100 * over:.3g} % of the final reference; "
            f"sign changes of x2 - r2 beyond 1 {unit} in the second half: {crossings}",
        ),
        Claim(
            f"{where}: the velocity tracks the reference",
            final_err < band,
            f"max |x2 - r2| over the last second {final_err:.3g} {unit}",
        ),
    ]
