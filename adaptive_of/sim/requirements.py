"""The user's requirements measured on every sample of a run, in the spec's own units: held, failed or not applicable.

A run's samples reach :class:`SampleMonitor` chunk by chunk while the loop runs (the C loop's
binary rows, the twin's samples, the continuous run's output grid), whatever rows the run keeps
afterwards; :func:`evaluate` turns the monitor's :class:`Measures` into one
:class:`RequirementResult` per requirement. A run without them (a row-based run made elsewhere)
is measured on its kept rows, and says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import JSONObject, Result, position_error_counts, positions, reference, stacked, velocity_error
from ..spec import REQUIREMENT_KEYS

#: Without a [requirements] table and without a class default: the position within 2 counts, no saturation.
DEFAULT_BAND_COUNTS = 2.0
TAIL_S = 1.0  # without a settling time, a band is measured over the run's last second (half the run at most)
#: A generated reference is a set-point when, over the run's second half, it stays within this fraction of its
#: own range of its final value and never turns back (scale-free: the same in m, rad or counts).
SETTLED_REFERENCE = 1e-3
#: The verdicts of a requirement: ``not applicable`` (no set-point to overshoot) and ``not measured`` (no
#: sample after settling_time) are neither held nor failed.
STATUSES = ("holds", "fails", "not applicable", "not measured")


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


def asked_of(spec: Any) -> tuple[dict[str, float], str, bool]:
    """:func:`asked` with the spec's plant class's defaults."""
    from .. import plants

    return asked(spec, dict(plants.get(spec.plant_class).requirements(spec)))


def position_band_counts(wanted: dict[str, float], cpu: float) -> float:
    """The position band, in counts, that settling is measured against (the default's when none is asked)."""
    if "position_band_counts" in wanted:
        return float(wanted["position_band_counts"])
    if "position_band" in wanted:
        return float(wanted["position_band"]) * cpu
    return DEFAULT_BAND_COUNTS


@dataclass(frozen=True)
class Measures:
    """What every sample of a run gives its requirements.

    ``every`` is 1 when the monitor saw every sample, k when only the run's kept rows (every k-th).
    Errors are in counts (position) and x1's unit per second (velocity); ``*_settled_at`` is the time
    of the first sample from which the error stays within its band (None: outside at the last
    sample); ``*_from`` the largest error from ``start`` on (None: no sample there); ``*_tail`` the
    largest over the last ``tail_s`` seconds; ``position_*`` the extremes of each axis's position
    (counts in the loops, x1's unit in the continuous run), ``velocity_*`` of each velocity.
    """

    samples: int
    every: int
    t_first: float
    t_last: float
    start: float | None
    band_counts: float
    velocity_band: float | None
    position_settled_at: float | None
    velocity_settled_at: float | None
    position_from: float | None
    velocity_from: float | None
    tail_s: float
    position_tail: float
    velocity_tail: float
    in_counts: bool
    position_first: tuple[float, ...]
    position_max: tuple[float, ...]
    position_min: tuple[float, ...]
    velocity_first: tuple[float, ...]
    velocity_max: tuple[float, ...]
    velocity_min: tuple[float, ...]
    peak_abs_u: float | None = None
    saturated: int | None = None


@dataclass
class SampleMonitor:
    """Measures a run's samples chunk by chunk (in the columns of a :class:`~adaptive_of.sim.trajectory.Trajectory`).

    Parameters
    ----------
    wanted : dict
        The requirements asked (:func:`asked`): the bands settling is measured against, ``settling_time``.
    cpu : float
        Encoder counts per unit of x1.
    u_range : (float, float), optional
        The actuator's range in u's unit (lowest, highest): saturated samples are counted against it.
    every : int
        1 when every sample is fed; k when the run's rows (every k-th sample) are.
    """

    wanted: dict[str, float]
    cpu: float
    u_range: tuple[float, float] | None = None
    every: int = 1
    _n: int = 0
    _t0: float = math.nan
    _t1: float = math.nan
    _settled: dict[str, float | None] = field(default_factory=dict)
    _from: dict[str, float] = field(default_factory=dict)
    _tail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    _pos: dict[str, np.ndarray] = field(default_factory=dict)
    _peak: float = 0.0
    _sat: int = 0
    _has_u: bool = False
    _in_counts: bool = False

    def update(self, cols: dict[str, np.ndarray]) -> None:
        """Feed the next consecutive samples (any number, at least one)."""
        t = np.asarray(cols["t"], dtype=float)
        if len(t) == 0:
            return
        first = self._n == 0
        if first:
            self._t0 = float(t[0])
        self._n += len(t)
        self._t1 = float(t[-1])
        e_p = position_error_counts(cols, self.cpu)
        e_v = velocity_error(cols)
        bands = {"position": position_band_counts(self.wanted, self.cpu), "velocity": self.wanted.get("velocity_band")}
        signals = {"position": e_p, "velocity": e_v}
        start = self.wanted.get("settling_time")
        for key, e in signals.items():
            band = bands[key]
            if band is not None:
                out = np.nonzero(~(e <= band))[0]  # NaN counts as outside
                if len(out):
                    self._settled[key] = None if out[-1] == len(t) - 1 else float(t[out[-1] + 1])
                elif first:
                    self._settled[key] = float(t[0])
                elif self._settled.get(key) is None:  # the last chunk ended outside: settled from here
                    self._settled[key] = float(t[0])
            if start is not None:
                late = t >= start
                if np.any(late):
                    worst = _nanmax(e[late])
                    self._from[key] = worst if key not in self._from else _nanmax([self._from[key], worst])
        # the last TAIL_S seconds of both errors, for the bands without a settling time
        tt, tp, tv = (t, e_p, e_v) if self._tail is None else tuple(
            np.concatenate([a, b]) for a, b in zip(self._tail, (t, e_p, e_v), strict=True))  # fmt: skip
        keep = tt >= tt[-1] - TAIL_S
        self._tail = (tt[keep], tp[keep], tv[keep])
        pos, self._in_counts = positions(cols)
        vel = stacked(cols, "x2")
        for name, rows in (("position", pos), ("velocity", vel)):
            if first:
                self._pos[f"{name}_first"] = rows[:, 0].copy()
                self._pos[f"{name}_max"] = np.full(rows.shape[0], -np.inf)
                self._pos[f"{name}_min"] = np.full(rows.shape[0], np.inf)
            self._pos[f"{name}_max"] = np.fmax(self._pos[f"{name}_max"], np.max(rows, axis=1))
            self._pos[f"{name}_min"] = np.fmin(self._pos[f"{name}_min"], np.min(rows, axis=1))
        unsat = stacked(cols, "u_unsat")
        if not unsat.shape[0]:
            unsat = stacked(cols, "u")
        if unsat.shape[0]:
            self._has_u = True
            self._peak = _nanmax([self._peak, _nanmax(np.abs(unsat))])
            if self.u_range is not None:
                lo, hi = self.u_range
                self._sat += int(np.sum((unsat > hi) | (unsat < lo)))

    def result(self) -> Measures:
        """The measures of the samples fed so far."""
        if self._n == 0:
            raise ValueError("no sample was measured")
        tt, tp, tv = self._tail
        span = self._t1 - self._t0
        tail_s = min(TAIL_S, 0.5 * span)
        win = tt >= self._t1 - tail_s
        p = {k: tuple(float(x) for x in v) for k, v in self._pos.items()}
        return Measures(
            samples=self._n,
            every=self.every,
            t_first=self._t0,
            t_last=self._t1,
            start=self.wanted.get("settling_time"),
            band_counts=position_band_counts(self.wanted, self.cpu),
            velocity_band=self.wanted.get("velocity_band"),
            position_settled_at=self._settled.get("position"),
            velocity_settled_at=self._settled.get("velocity"),
            position_from=self._from.get("position"),
            velocity_from=self._from.get("velocity"),
            tail_s=float(tail_s),
            position_tail=_nanmax(tp[win]),
            velocity_tail=_nanmax(tv[win]),
            in_counts=self._in_counts,
            position_first=p["position_first"],
            position_max=p["position_max"],
            position_min=p["position_min"],
            velocity_first=p["velocity_first"],
            velocity_max=p["velocity_max"],
            velocity_min=p["velocity_min"],
            peak_abs_u=self._peak if self._has_u else None,
            saturated=self._sat if self._has_u and self.u_range is not None else None,
        )


def _nanmax(values: Any) -> float:
    """numpy's max of a non-empty array: NaN as soon as one value is NaN."""
    return float(np.max(np.asarray(values, dtype=float)))


def measures_of(traj: Any, wanted: dict[str, float]) -> Measures:
    """The run's own every-sample measures when they were taken for these requirements, else its kept rows'."""
    m = getattr(traj, "every_sample", None)
    if m is not None and m.start == wanted.get("settling_time") and m.velocity_band == wanted.get("velocity_band") \
            and m.band_counts == position_band_counts(wanted, traj.counts_per_unit):  # fmt: skip
        return m
    u_range = getattr(traj, "u_range", None)
    if u_range is None and getattr(traj, "u_max", None) is not None:
        u_range = (-traj.u_max, traj.u_max)
    monitor = SampleMonitor(dict(wanted), traj.counts_per_unit, u_range, getattr(traj, "every", 1))
    monitor.update(traj.columns)
    return monitor.result()


@dataclass(frozen=True)
class RequirementResult(Result):
    """One requirement on one run: its limit and unit, the measured value, the verdict, one line of text."""

    requirement: str
    limit: float
    unit: str
    measured: float | None
    status: str
    text: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"a requirement's status is one of {', '.join(STATUSES)}, got {self.status!r}")

    @property
    def held(self) -> bool | None:
        """True when it holds, False when it fails, None when neither (not applicable, not measured)."""
        return {"holds": True, "fails": False}.get(self.status)

    def as_dict(self) -> JSONObject:
        return {"requirement": self.requirement, "limit": self.limit, "unit": self.unit, "measured": self.measured,
                "status": self.status, "held": self.held, "text": self.text}  # fmt: skip


def counted(results: Sequence[RequirementResult]) -> tuple[int, int, int]:
    """(held, failed, neither) of a run's requirements: not applicable and not measured count as neither."""
    held = sum(r.status == "holds" for r in results)
    failed = sum(r.status == "fails" for r in results)
    return held, failed, len(results) - held - failed


@dataclass(frozen=True)
class SetPoint:
    """What an overshoot is measured against: per axis, the final value and the start, in the measured signal."""

    goal: tuple[float, ...]
    first: tuple[float, ...]
    highest: tuple[float, ...]
    lowest: tuple[float, ...]
    of: str  # "position" or "velocity"


def _reference_settles(r1: np.ndarray, t: np.ndarray) -> tuple[bool, str]:
    """Is a sampled r1 a set-point: monotone and, over the run's second half, within SETTLED_REFERENCE of its own
    range of its final value (a test in the reference's own scale, whatever x1's unit)?"""
    r1, t = np.asarray(r1, dtype=float), np.asarray(t, dtype=float)
    span = float(np.max(r1) - np.min(r1))
    if span == 0.0:
        return True, ""
    late = t >= t[0] + 0.5 * (t[-1] - t[0])
    moving = float(np.max(np.abs(r1[late] - r1[-1]))) / span
    turns = np.any(np.diff(r1) * math.copysign(1.0, r1[-1] - r1[0]) < -SETTLED_REFERENCE * span)
    if turns:
        return False, "the reference turns back: it is no set-point"
    if moving > SETTLED_REFERENCE:
        return False, f"the reference still moves by {moving:.3g} of its range over the run's second half"
    return True, ""


def set_point(traj: Any, m: Measures) -> tuple[SetPoint | None, str]:
    """The set-point a run's overshoot is measured against, or None and why there is none.

    From the spec where it says it: stabilization (every position to 0), a step of the position
    (``value``) or of the velocity (the speed ``value``; the overshoot is then the velocity's); else
    from the sampled r1 when it settles (:func:`_reference_settles`). Positions are compared as the
    run measured them (counts in the loops).
    """
    spec = getattr(traj, "spec", None)
    ref = getattr(spec, "reference", None)
    cpu = traj.counts_per_unit if m.in_counts else 1.0
    n = len(m.position_first)
    if ref is not None and ref.velocity:
        goal = float(ref.setpoint)
        return SetPoint((goal,) * len(m.velocity_first), m.velocity_first, m.velocity_max, m.velocity_min,
                        "velocity"), ""  # fmt: skip
    c = traj.columns
    if ref is not None and ref.kind == "step":
        goals = ref.value if isinstance(ref.value, tuple) else (ref.value,) * n  # one set-point per axis, or one
    elif not stacked(c, "r1").shape[0]:
        goals = (0.0,) * n
    else:
        goals = []
        for r1 in reference(c, "r1", n):
            ok, why = _reference_settles(r1, c["t"])
            if not ok:
                return None, why
            goals.append(float(r1[-1]))
    return SetPoint(tuple(float(g) * cpu for g in goals), m.position_first, m.position_max, m.position_min,
                    "position"), ""  # fmt: skip


def overshoot_percent(sp: SetPoint) -> float | None:
    """The largest overshoot past the set-point, in percent of the step, over the axes (None: no step at all)."""
    worst = None
    for goal, first, hi, lo in zip(sp.goal, sp.first, sp.highest, sp.lowest, strict=True):
        step = goal - first
        if step == 0.0:
            continue
        past = (hi - goal) if step > 0 else (goal - lo)
        value = 100.0 * max(past, 0.0) / abs(step)
        worst = value if worst is None else max(worst, value)
    return worst


def evaluate(traj: Any, peak_abs_u: float, saturated_samples: int, wanted: dict[str, float],
             saturation: bool) -> list[RequirementResult]:  # fmt: skip
    """Each requirement on one run, measured on every sample where the run measured them (:class:`SampleMonitor`),
    else on its kept rows; ``peak_abs_u`` and ``saturated_samples`` are the run's full-rate ones.

    Bands are measured from ``settling_time`` on when it is given, else over the run's last second
    (half the run at most); ``settling_time`` itself is when the position error (the velocity error,
    when only a velocity band is asked) enters its band for good.
    """
    pos_unit, vel_unit, u_unit = traj.units
    m = measures_of(traj, wanted)
    cpu = traj.counts_per_unit
    start = wanted.get("settling_time")
    out: list[RequirementResult] = []
    rows = "" if m.every == 1 else f" (on the kept rows: one every {m.every} samples)"

    def put(key: str, limit: float, unit: str, measured: float | None, ok: bool, where: str) -> None:
        shown = "n/a" if measured is None else f"{measured:.4g} {unit}"
        status = "holds" if ok else "fails"
        text = f"{key} <= {limit:g} {unit}: measured {shown} {where}{rows}: {'holds' if ok else 'FAILS'}"
        out.append(RequirementResult(key, limit, unit, measured, status, text))

    where = f"from {start:g} s on" if start is not None else f"over the last {m.tail_s:g} s"

    def band(key: str, limit: float, unit: str, worst_from: float | None, worst_tail: float, scale: float) -> None:
        if start is not None and worst_from is None:  # settling_time at or beyond the run's end: no sample
            text = f"{key}: not measured (the run ends at {m.t_last:g} s, before settling_time = {start:g} s)"
            out.append(RequirementResult(key, limit, unit, None, "not measured", text))
            return
        worst = (worst_from if start is not None else worst_tail) / scale
        put(key, limit, unit, worst, worst <= limit, where)

    if "position_band_counts" in wanted:
        band("position_band_counts", wanted["position_band_counts"], "counts", m.position_from, m.position_tail, 1.0)
    if "position_band" in wanted:
        band("position_band", wanted["position_band"], pos_unit, m.position_from, m.position_tail, cpu)
    if "velocity_band" in wanted:
        band("velocity_band", wanted["velocity_band"], vel_unit, m.velocity_from, m.velocity_tail, 1.0)
    if "settling_time" in wanted:
        position = "position_band" in wanted or "position_band_counts" in wanted or "velocity_band" not in wanted
        settled = m.position_settled_at if position else m.velocity_settled_at
        held = settled is not None and settled <= wanted["settling_time"]
        what = "the position error" if position else "the velocity error"
        put("settling_time", wanted["settling_time"], "s", settled, held, f"({what} entering its band for good)")
    if "peak_command" in wanted:
        peak = float(peak_abs_u)
        put("peak_command", wanted["peak_command"], u_unit, peak, peak <= wanted["peak_command"], "over the run")
    if "overshoot" in wanted:
        sp, why = set_point(traj, m)
        over = overshoot_percent(sp) if sp is not None else None
        if over is None:
            why = why or "the run starts at its set-point: no step to overshoot"
            out.append(RequirementResult("overshoot", wanted["overshoot"], "%", None, "not applicable",
                                         f"overshoot: not applicable ({why})"))  # fmt: skip
        else:
            of = "" if sp.of == "position" else " (of the velocity)"
            put("overshoot", wanted["overshoot"], "%", over, over <= wanted["overshoot"], f"of the step{of}")
    if saturation and traj.u_max is not None:
        sat = int(saturated_samples)
        put("no_saturation", 0, "samples", float(sat), sat == 0, "saturated")
    return out
