"""Claims a plant class may measure a run against: convergence, regulation, settling, saturation, tracking.

Each takes a run (a :class:`~adaptive_of.sim.trajectory.Trajectory`, used through its columns,
``series`` and ``errors``) and returns :class:`~adaptive_of.plants.protocol.Claim` objects.

The report's claims are asymptotic (an error converges, the estimates converge under persistent
excitation): a finite run shows one **holds** when it is already met, **not yet met** while the
error has not reached its band without growing (the message gives the rate it shrinks at, the
rate that would have met it, and when it would be met at the measured rate), and **fails** only
when the run's data contradict it: the error's envelope grows (:data:`GROWTH`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import position_error_counts, positions, true_position_error, velocity_error
from .protocol import Claim, RunNumbers

#: An error's envelope over the run's last quarter this much above the quarter before contradicts convergence.
GROWTH = 1.10
TAIL_S = 1.0  # a claim's band is measured over the run's last second (half the run at most)


def _band_counts(traj: Any, summary: RunNumbers) -> float | None:
    """The position band the run is held to, in counts: the requirement's, else two counts of a [target]."""
    for r in summary.requirements:
        if r.requirement == "position_band_counts":
            return float(r.limit)
        if r.requirement == "position_band":
            return float(r.limit) * traj.counts_per_unit
    return 2.0 if traj.spec is not None and traj.spec.target is not None else None


def tail_s(t: np.ndarray) -> float:
    """The length of a run's tail a band is measured over: a second, at most half the run."""
    return float(min(TAIL_S, 0.5 * (t[-1] - t[0])))


def _tail(t: np.ndarray) -> np.ndarray:
    return t >= t[-1] - tail_s(t)


@dataclass(frozen=True)
class Trend:
    """How an error's envelope moved: its largest value over the run's last quarter (``last``) and the quarter
    before (``before``), their ratio and the rate ``-ln(ratio) / quarter_s`` (1/s; positive when shrinking)."""

    last: float
    before: float
    quarter_s: float

    @property
    def ratio(self) -> float:
        return self.last / self.before if self.before > 0 else (1.0 if self.last == 0 else math.inf)

    @property
    def rate(self) -> float:
        return -math.log(self.ratio) / self.quarter_s if 0 < self.ratio < math.inf else math.nan


def trend(t: np.ndarray, err: np.ndarray) -> Trend | None:
    """The envelope's trend over the run's last two quarters (None: too short, or a non-finite error)."""
    span = t[-1] - t[0]
    last = err[t >= t[-1] - 0.25 * span]
    before = err[(t >= t[-1] - 0.5 * span) & (t < t[-1] - 0.25 * span)]
    if len(last) == 0 or len(before) == 0 or not np.all(np.isfinite(err)) or span <= 0:
        return None
    return Trend(float(np.max(last)), float(np.max(before)), 0.25 * float(span))


def shrinking(t: np.ndarray, err: np.ndarray) -> bool:
    """Is the error's envelope shrinking: its largest value over the last quarter of the run at least 2 %
    below that over the quarter before?"""
    tr = trend(t, err)
    return tr is not None and tr.ratio < 0.98


def growing(t: np.ndarray, err: np.ndarray) -> bool:
    """Does the error's envelope grow: over the last quarter more than :data:`GROWTH` times the quarter before
    (a non-finite error grows)?"""
    if not np.all(np.isfinite(err)):
        return True
    tr = trend(t, err)
    return tr is not None and tr.ratio > GROWTH


def not_yet(t: np.ndarray, err: np.ndarray, target: float, unit: str) -> str:
    """What an asymptotic claim not yet met in this run says: the rate its error shrinks at, the rate that would
    have met it by the run's end, and when it would be met at the measured rate."""
    tr = trend(t, err)
    if tr is None:
        return "the run is too short to show a trend"
    head = f"envelope {tr.before:.3g} -> {tr.last:.3g} {unit} over the last two quarters of the run"
    need = math.log(tr.before / target) / tr.quarter_s if tr.before > target > 0 else math.nan
    wanted = f"; a rate of {need:.3g}/s would have met it by the run's end" if math.isfinite(need) else ""
    rate = tr.rate
    if not rate > 0:
        return f"{head}: not shrinking{wanted}"
    when = float(t[-1]) + math.log(tr.last / target) / rate if tr.last > target > 0 else float(t[-1])
    return f"{head}: shrinking at {rate:.3g}/s{wanted}; at the measured rate, met by t = {when:.3g} s"


def asymptotic(claim: str, t: np.ndarray, err: np.ndarray, target: float, unit: str, value: str,
               met: bool, V: np.ndarray | None = None) -> Claim:  # fmt: skip
    """An asymptotic claim's verdict: holds when ``met``; fails when the error's envelope grows (and, given the
    run's Lyapunov function ``V``, V does not shrink: a transient that swings back while V falls is on its
    way); else not yet met."""
    if met:
        return Claim(claim, True, value)
    falling = V is not None and np.all(np.isfinite(V)) and shrinking(t, np.asarray(V, dtype=float))
    if growing(t, err) and not falling:
        return Claim(claim, False, value + "; the error grows over the run's last quarter: contradicted", "fails")
    return Claim(claim, False, value + "; " + not_yet(t, err, target, unit), "not yet met")


def _converges(claim: str, t: np.ndarray, err: np.ndarray, band: float, unit: str, what: str = "",
               V: np.ndarray | None = None) -> Claim:  # fmt: skip
    """Holds within the band over the tail; not yet met while the error does not grow; else fails."""
    worst = float(np.max(err[_tail(t)]))
    value = f"max {worst:.3g} {unit}{what} over the last {tail_s(t):.3g} s (band {band:.3g} {unit})"
    return asymptotic(claim, t, err, band, unit, value, worst <= band, V)


def _position_claim(traj: Any, summary: RunNumbers, claim: str) -> Claim:
    """Measured as the controller sees it in the loops (the encoder's counts), in x1's unit for the true state of
    the continuous run (the band as the counts it spans)."""
    c, t = traj.columns, traj.columns["t"]
    cpu = traj.counts_per_unit
    band = _band_counts(traj, summary)
    if band is not None:
        if positions(c)[1]:  # the quantised loops: what the encoder reads
            return _converges(claim, t, position_error_counts(c, cpu), band, "counts", " (the encoder)", c.get("V"))
        return _converges(claim, t, true_position_error(c), band / cpu, traj.units[0], " (true position)", c.get("V"))
    # no encoder: within 1 % of the initial error, in the plant's unit
    err = true_position_error(c)
    x0 = max(float(err[0]), max(abs(float(v[0])) for v in traj.series("x2")))
    return _converges(claim, t, err, 1e-2 * x0 if x0 > 0 else 1e-9, traj.units[0], "", c.get("V"))


def excited(summary: RunNumbers) -> tuple[bool, str]:
    """Is the run persistently exciting, by the measure of its summary, and the numbers saying so."""
    pe = summary.excitation
    measure, threshold = pe.get("measure"), pe.get("threshold")
    if measure is None:
        return False, "no regressor measure for this design"
    seen = pe.get("signals", "the run's signals")
    text = (
        f"excitation sqrt(lambda_min) of the scaled regressors' Gram matrix over the last {pe['window_s']:.3g} s "
        f"= {measure:.3g} against {threshold:.3g} (what the actuator resolves), on {seen}"
    )
    return measure > threshold, text


def claim_estimates_converge(traj: Any, summary: RunNumbers, where: str) -> Claim:
    """Under persistent excitation the estimates converge to the true values; not applicable without it.

    The run contradicts it only when, excited, the largest relative estimate error grows; an error that
    shrinks slowly, or not yet measurably, is not yet met (with its rate).
    """
    claim = f"{where}: under persistent excitation the estimates converge to the true values"
    ok, why = excited(summary)
    if not ok:
        return Claim(claim, False, f"not persistently exciting: {why}", "not applicable")
    c, t = traj.columns, traj.columns["t"]
    rel = {k: np.abs(c[k] - v) / max(abs(v), 1e-300) for k, v in traj.truth.items() if k in c}
    worst = np.max(np.vstack(list(rel.values())), axis=0) if rel else np.zeros_like(t)
    final = float(worst[-1])
    value = f"largest final relative error {final:.3g} (within 1 %: {final < 0.01}); {why}"
    return asymptotic(claim, t, worst, 0.01, "(relative)", value, final < 0.01, c.get("V"))


def claims_tracking_converges(traj: Any, summary: RunNumbers, where: str) -> list[Claim]:
    """The position error goes to zero (within the position band) and, under persistent excitation, the
    estimates to the true values."""
    return [
        _position_claim(traj, summary, f"{where}: the tracking error converges to zero"),
        claim_estimates_converge(traj, summary, where),
    ]


def claim_regulated(traj: Any, summary: RunNumbers, where: str) -> Claim:
    """The states are regulated to zero: the position within the band (2 counts with a target; 1 % of the
    initial state without), the true velocity reported in its unit."""
    what = "the positions track their references" if traj.tracking else "the states are regulated to zero"
    out = _position_claim(traj, summary, f"{where}: {what}")
    v = float(velocity_error(traj.columns)[-1])
    what = "|x2 - r2|" if traj.tracking else "|x2|"
    return Claim(out.claim, out.holds, f"{out.value}; final {what} {v:.3g} {traj.units[1]} (true)", out.status)


def claim_estimates_settle(traj: Any, summary: RunNumbers, where: str) -> Claim:
    """The estimates stay bounded and settle (without excitation, to constants that need not be the truth)."""
    c, t = traj.columns, traj.columns["t"]
    final_rel = {k: v.rel_error for k, v in summary.final_estimates.items()}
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
    return asymptotic(claim, t, change, 1e-3 / max(0.1 * float(t[-1] - t[0]), 1e-300), "/s (relative rate)", value,
                      drift < 1e-3, c.get("V"))  # fmt: skip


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


def claim_no_saturation(saturated: int, peak_abs_u: float, where: str, unit: str = "") -> Claim:
    """No sample of the run saturated the DAC (the full-rate count, and the peak unsaturated command)."""
    return Claim(
        f"{where}: no control saturation",
        saturated == 0,
        f"{saturated} saturated samples, peak |u| {peak_abs_u:.6g}{' ' + unit if unit else ''}",
    )


def claim_position_settles(traj: Any, where: str, counts: float) -> Claim:
    """The measured position ends within ``counts`` encoder counts of its target (0 or r1)."""
    c, t = traj.columns, traj.columns["t"]
    if not positions(c)[1]:
        return Claim(
            f"{where}: the position settles within {counts:g} encoder counts", False, "no encoder in this mode",
            "not applicable",
        )  # fmt: skip
    tail = _tail(t)
    worst = float(np.max(position_error_counts(c, traj.counts_per_unit)[tail]))
    return Claim(
        f"{where}: the position settles within {counts:g} encoder counts of the target",
        worst <= counts,
        f"max |counts - target| over the last {tail_s(t):.3g} s {worst:g} counts",
    )


def claims_velocity_step(traj: Any, where: str, overshoot: float = 0.005, band: float = 3.0) -> list[Claim]:
    """A velocity step: a non-oscillatory response, and the velocity tracks the reference."""
    c, t = traj.columns, traj.columns["t"]
    r_end = float(c["r2"][-1])
    over = (float(np.max(c["x2"])) - r_end) / abs(r_end)
    e2 = c["x2"] - c["r2"]
    late = t >= 0.5 * t[-1]
    crossings = int(np.sum(np.diff(np.sign(e2[late][np.abs(e2[late]) > 1.0])) != 0))
    final_err = float(np.max(np.abs(e2[_tail(t)])))
    return velocity_step_claims(where, over, crossings, final_err, traj.units[1], overshoot, band, abs(r_end),
                                tail_s(t))  # fmt: skip


def velocity_step_claims(where: str, over: float, crossings: int, final_err: float, unit: str,
                         overshoot: float = 0.005, band: float = 3.0, speed: float | None = None,
                         tail: float = 1.0) -> list[Claim]:  # fmt: skip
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
        Largest |x2 - r2| over the run's tail (the last second).
    unit : str
        The velocity's unit.
    overshoot, band : float
        The limits of the two claims.
    speed : float, optional
        |r2| at the end: sign changes within ``overshoot * speed`` of the reference are the encoder's ripple,
        not an oscillation (None: every sign change counts).
    tail : float
        The tail's length, seconds.

    A response is non-oscillatory when its overshoot is below the limit and x2 - r2 changes no sign
    beyond the ripple: either none, or all while the error stays within ``overshoot * speed``.
    """
    ripple = None if speed is None else overshoot * speed
    wobble = crossings > 0 and (ripple is None or not final_err <= ripple)
    if crossings == 0:
        why = f"no sign change of x2 - r2 beyond 1 {unit} in the second half"
    elif wobble:
        why = f"x2 - r2 changes sign {crossings} times beyond 1 {unit} in the second half: oscillating"
    else:
        why = (f"x2 - r2 changes sign {crossings} times beyond 1 {unit} in the second half, within {final_err:.3g} "
               f"{unit} over the last {tail:.3g} s ({100 * final_err / speed:.3g} % of the speed, below "
               f"{100 * overshoot:.3g} %): the encoder's ripple, not an oscillation")  # fmt: skip
    return [
        Claim(
            f"{where}: a non-oscillatory response",
            over < overshoot and not wobble,
            f"velocity overshoot {100 * over:.3g} % of the final reference (limit {100 * overshoot:.3g} %); {why}",
        ),
        Claim(
            f"{where}: the velocity tracks the reference",
            final_err < band,
            f"max |x2 - r2| over the last {tail:.3g} s {final_err:.3g} {unit} (band {band:g} {unit})",
        ),
    ]


__all__ = [
    "GROWTH",
    "Trend",
    "asymptotic",
    "claim_estimates_converge",
    "claim_estimates_settle",
    "claim_no_saturation",
    "claim_position_settles",
    "claim_regulated",
    "claims_tracking_converges",
    "claims_velocity_step",
    "excited",
    "growing",
    "shrinking",
    "trend",
    "velocity_step_claims",
]
