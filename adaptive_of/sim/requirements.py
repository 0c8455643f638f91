"""The user's requirements measured on a run, in the spec's own units: held or failed, with the measured value."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..spec.model import REQUIREMENT_KEYS

#: Without a [requirements] table and without a class default: the position within 2 counts, no saturation.
DEFAULT_BAND_COUNTS = 2.0
TAIL_S = 1.0  # without a settling time, a band is measured over the run's last second


def asked(spec: Any, class_defaults: dict[str, float]) -> tuple[dict[str, float], str, bool]:
    """The requirements that apply to a spec's runs, and where they come from.

    The spec's own ``[requirements]`` when it has the table; else the plant class's defaults
    for the task (a velocity band for velocity tracking); else, with a [target], the position
    within two encoder counts of its reference. The third value: whether "no saturation" is asked
    too (by default, without the table; a table's ``peak_command`` says how much command is allowed).
    """
    if spec.requirements is not None:
        return spec.requirements.given(), "the spec's [requirements]", False
    out = dict(class_defaults)
    where = "the plant class's defaults for the task" if out else "the target's defaults"
    if not out and spec.target is not None:
        out["position_band_counts"] = DEFAULT_BAND_COUNTS
    unknown = set(out) - set(REQUIREMENT_KEYS)
    if unknown:
        raise ValueError(f"unknown default requirements {sorted(unknown)}")
    return out, where, spec.target is not None


def _window(t: np.ndarray, start: float | None) -> np.ndarray:
    if start is not None:
        return t >= start
    return t >= t[-1] - min(TAIL_S, 0.5 * (t[-1] - t[0]))


def position_error(traj: Any) -> tuple[np.ndarray, float]:
    """|position error| per row in encoder counts, as the encoder sees it in the loops (true position, scaled,
    in the continuous run), and the counts per unit of x1 (1 without a target)."""
    c = traj.columns
    cpu = traj.counts_per_unit
    zero = np.zeros_like(c["t"])
    if "counts" in c or "counts_1" in c:  # the encoder's reading against each axis's reference, the worst axis
        counts = [c["counts"]] if "counts" in c else [c[f"counts_{i}"] for i in range(1, len(c) + 1)
                                                      if f"counts_{i}" in c]  # fmt: skip
        errs = [np.abs(k - np.floor(_or(_reference(traj, "r1", i), zero) * cpu)) for i, k in enumerate(counts)]
        return np.max(np.vstack(errs), axis=0), cpu
    xs = traj.series("x1")
    errs = [np.abs(x - _or(_reference(traj, "r1", i), 0.0)) for i, x in enumerate(xs)]
    return np.max(np.vstack(errs), axis=0) * cpu, cpu


def _or(value: Any, default: Any) -> Any:
    return default if value is None else value


def _reference(traj: Any, name: str, i: int) -> np.ndarray | None:
    """Axis i's reference column (``r1``, or ``r1_<i+1>`` on several axes), from the run's columns; None: none."""
    c = traj.columns
    if name in c:
        return c[name]
    return c.get(f"{name}_{i + 1}")


def velocity_error(traj: Any) -> np.ndarray:
    """|x2 - r2| per row (the true velocity), the largest over the positions."""
    return np.max(np.abs(np.vstack([x - _or(_reference(traj, "r2", i), 0.0) for i, x in enumerate(traj.series("x2"))])),
                  axis=0)  # fmt: skip


def _settled_at(t: np.ndarray, err: np.ndarray, band: float) -> float | None:
    """The time from which the error stays within the band (None if it is outside at the end)."""
    outside = np.nonzero(~(err <= band))[0]  # NaN counts as outside
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    return None if last == len(t) - 1 else float(t[last + 1])


def _overshoot(traj: Any) -> float | None:
    """Percent overshoot of the position past its final set-point, or None where the task has no set-point."""
    c = traj.columns
    x = traj.series("x1")
    if len(x) != 1:
        return None
    x = x[0]
    if "r1" in c:
        r1, r2 = c["r1"], c["r2"] if "r2" in c else np.gradient(c["r1"], c["t"])
        late = c["t"] >= 0.5 * c["t"][-1]
        moving = float(np.max(np.abs(r2[late]))) > 1e-9 * max(1.0, float(np.max(np.abs(r1))))
        if moving or np.any(np.diff(r1) * np.sign(r1[-1] - r1[0]) < -1e-12 * max(1.0, abs(r1[-1]))):
            return None  # a moving or non-monotone reference: no set-point to overshoot
        goal = float(r1[-1])
    else:
        goal = 0.0
    step = goal - float(x[0])
    if step == 0.0:
        return None
    past = float(np.max((x - goal) * math.copysign(1.0, step)))
    return 100.0 * max(past, 0.0) / abs(step)


def evaluate(traj: Any, summary: dict[str, Any], wanted: dict[str, float], saturation: bool) -> list[dict[str, Any]]:
    """Each requirement on one run: ``requirement``, ``limit``, ``unit``, ``measured``, ``held``, ``text``.

    Bands are measured from ``settling_time`` on when it is given, else over the run's last
    second; ``settling_time`` itself is when the position error (the velocity error, when only a
    velocity band is asked) enters its band for good.
    """
    t = traj.columns["t"]
    pos_unit, vel_unit, u_unit = traj.units
    start = wanted.get("settling_time")
    win = _window(t, start)
    e_counts, cpu = position_error(traj)
    out: list[dict[str, Any]] = []

    def put(key: str, limit: float, unit: str, measured: float | None, held: bool, where: str) -> None:
        shown = "n/a" if measured is None else f"{measured:.4g} {unit}"
        verdict = "holds" if held else "FAILS"
        text = f"{key} <= {limit:g} {unit}: measured {shown} {where}: {verdict}"
        out.append({"requirement": key, "limit": limit, "unit": unit, "measured": measured, "held": bool(held),
                    "text": text})  # fmt: skip

    where = f"from {start:g} s on" if start is not None else "over the last second"

    def band(key: str, limit: float, unit: str, err: np.ndarray, scale: float = 1.0) -> None:
        if not np.any(win):  # settling_time at or beyond the run's end: no sample to hold the band on
            text = f"{key}: not measured (the run ends at {float(t[-1]):g} s, before settling_time = {start:g} s)"
            out.append({"requirement": key, "limit": limit, "unit": unit, "measured": None, "held": True,
                        "text": text})  # fmt: skip
            return
        worst = float(np.max(err[win])) / scale
        put(key, limit, unit, worst, worst <= limit, where)

    band_counts = None
    if "position_band_counts" in wanted:
        band_counts = wanted["position_band_counts"]
        band("position_band_counts", band_counts, "counts", e_counts)
    if "position_band" in wanted:
        band_counts = wanted["position_band"] * cpu
        band("position_band", wanted["position_band"], pos_unit, e_counts, cpu)
    e_vel = velocity_error(traj)
    if "velocity_band" in wanted:
        band("velocity_band", wanted["velocity_band"], vel_unit, e_vel)
    if "settling_time" in wanted:
        if band_counts is not None or "velocity_band" not in wanted:
            band = band_counts if band_counts is not None else DEFAULT_BAND_COUNTS
            settled = _settled_at(t, e_counts, band)
        else:
            settled = _settled_at(t, e_vel, wanted["velocity_band"])
        held = settled is not None and settled <= wanted["settling_time"]
        put("settling_time", wanted["settling_time"], "s", settled, held, "(entering its band for good)")
    if "peak_command" in wanted:
        peak = float(summary["peak_abs_u"])
        put("peak_command", wanted["peak_command"], u_unit, peak, peak <= wanted["peak_command"], "over the run")
    if "overshoot" in wanted:
        over = _overshoot(traj)
        if over is None:
            out.append({"requirement": "overshoot", "limit": wanted["overshoot"], "unit": "%", "measured": None,
                        "held": True, "text": "overshoot: not applicable (the reference is no set-point)"})  # fmt: skip
        else:
            put("overshoot", wanted["overshoot"], "%", over, over <= wanted["overshoot"], "of the step")
    if saturation and traj.u_max is not None:
        sat = int(summary["saturated_samples"])
        put("no_saturation", 0, "samples", float(sat), sat == 0, "saturated")
    return out
