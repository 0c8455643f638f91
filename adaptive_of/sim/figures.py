"""Figures of simulated runs (PNG): states, errors, control, estimates, V(t), the report's figures, the modes.

Every figure is drawn with :mod:`adaptive_of.sim.plotkit`'s conventions: each axis in its unit
(the position's, the velocity's, ``[target] u_unit`` for u), the requirements of the run where they
are measured, the saturation, the certified bounds of a quantised run, a note where a verdict needs
one (estimates without excitation, V in a sampled loop), read from the run's summary.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .. import plants
from ..plants import Claim
from . import plotkit as kit
from .plotkit import png_bytes  # noqa: F401 - the figures' PNG, where the studies take it from
from .requirements import TAIL_S, asked
from .summary import RunSummary

MODE_STYLE = {"continuous": ("C0", "-"), "discrete": ("C1", "--"), "c": ("C2", ":")}
SPEC_UNITS = "spec units"  # an estimate of a ratio of unknowns: no unit of its own is declared
MODE_TEXT = {"continuous": "continuous", "discrete": "discrete (Python twin)", "c": "C loop"}


def _series(cols: dict[str, np.ndarray], name: str) -> list[tuple[str, np.ndarray]]:
    if name in cols:
        return [(name, cols[name])]
    out, i = [], 1
    while f"{name}_{i}" in cols:
        out.append((f"{name}_{i}", cols[f"{name}_{i}"]))
        i += 1
    return out


def estimate_labels(traj: Any) -> dict[str, str]:
    """What each estimate column stands for (``est_1`` -> ``c/b``), for legends and titles: one text per estimate.

    Parameters
    ----------
    traj : Trajectory
        A simulated run; its ``labels`` come from the design's estimates.

    Returns
    -------
    dict
        Estimate column (a key of ``traj.truth``) -> the parameter it estimates, else the column name;
        two estimates of the same expression (maglev's kappa_1/b and 1/b with kappa_1 = 1) are told
        apart by their column.
    """
    shown = {k: traj.labels.get(k, k) for k in traj.truth}
    texts = list(shown.values())
    return {k: (f"{k}: {v}" if texts.count(v) > 1 else v) for k, v in shown.items()}


def _figure_ref(traj: Any, figure: str) -> str | None:
    """The report figure this run reproduces (only a shipped spec does), or None."""
    if traj.spec is None:
        return None
    return plants.get(traj.spec.plant_class).figure_ref(traj.spec, figure)


def _summary(traj: Any, summary: RunSummary | None) -> RunSummary:
    return summary if summary is not None else traj.summary()


def _mode(traj: Any) -> str:
    rate = traj.spec.target.rate_hz if traj.spec is not None and traj.spec.target is not None else None
    if traj.mode == "continuous":
        return "continuous loop"
    where = f"{rate:g} Hz, encoder, DAC" if rate else "sampled"
    return f"{MODE_TEXT.get(traj.mode, traj.mode)}, {where}"


def _head(traj: Any, what: str) -> str:
    unproven = " - UNPROVEN design" if traj.unproven else ""
    return f"{traj.design} ({_mode(traj)}): {what}{unproven}"


def _requirements(summary: RunSummary) -> dict[str, float]:
    """The limit of each requirement asked of the run, by name."""
    return {r.requirement: r.limit for r in summary.requirements}


def _window(traj: Any, summary: RunSummary) -> np.ndarray:
    """The samples a band requirement is measured on: from settling_time on, else the run's last second."""
    t = traj.columns["t"]
    start = _requirements(summary).get("settling_time")
    if start is not None:
        return t >= start
    return t >= t[-1] - min(TAIL_S, 0.5 * (t[-1] - t[0]))


def _position_band(traj: Any, summary: RunSummary) -> tuple[float, str] | None:
    """The position band asked of the run in x1's unit, and its text (with the counts it is)."""
    req = _requirements(summary)
    pu, cpu = traj.units[0], traj.counts_per_unit
    if "position_band" in req:
        v = req["position_band"]
        return v, f"requirement |x1 - r1| <= {kit.number(v, pu)}"
    if "position_band_counts" in req:
        n = req["position_band_counts"]
        v = n / cpu
        extra = f" = {n:g} counts" if pu != "counts" else ""
        return v, f"requirement |x1 - r1| <= {kit.number(v, pu)}{extra}"
    return None


def _status_line(claim: Claim) -> str:
    return f"{claim.claim}: {claim.status}"


def _draw_band(ax: Axes, traj: Any, summary: RunSummary, limit: float, text: str) -> None:
    t = traj.columns["t"]
    win = _window(traj, summary)
    if np.any(win):
        kit.band(ax, -limit, limit, "requirement", text, center=np.zeros(int(np.sum(win))), t=t[win])


def _saturation(ax: Axes, traj: Any) -> None:
    if traj.u_range is None:
        return
    lo, hi = traj.u_range  # [-u_max, u_max], or a one-sided actuator's [u_min, u_max]
    if lo == -hi:
        text = f"saturation +-{kit.number(hi, traj.units[2])}"
    else:
        text = f"saturation [{kit.number(lo, traj.units[2])}, {kit.number(hi, traj.units[2])}]"
    kit.threshold(ax, [hi, lo], "saturation", text)


def _states(ax_pos: Axes, ax_vel: Axes, traj: Any) -> None:
    c, t = traj.columns, traj.columns["t"]
    pu, vu, _ = traj.units
    for name, v in _series(c, "x1"):
        ax_pos.plot(t, kit.finite(v), label=name)
    for name, v in _series(c, "x2"):
        ax_vel.plot(t, kit.finite(v), label=name)
    if traj.tracking:
        for ax, name in ((ax_pos, "r1"), (ax_vel, "r2")):  # one reference per axis for several
            for i, (label, v) in enumerate(_series(c, name)):
                ax.plot(t, v, "k--" if i == 0 else "k:", lw=1, label=f"reference {label}")
    kit.label(ax_pos, y=("position x1", pu))
    kit.label(ax_vel, x=("t", "s"), y=("velocity x2", vu))  # the axes share t: labelled once, at the bottom
    kit.legend(ax_pos)
    kit.legend(ax_vel)


def _control(ax: Axes, traj: Any, summary: RunSummary) -> None:
    c, t = traj.columns, traj.columns["t"]
    uu = traj.units[2]
    for name, v in _series(c, "u"):
        ax.plot(t, kit.finite(v), lw=0.8, label=name)
    _saturation(ax, traj)
    peak = _requirements(summary).get("peak_command")
    if peak is not None:
        kit.threshold(ax, [peak, -peak], "requirement", f"requirement |u| <= {kit.number(peak, uu)}")  # fmt: skip
    cert = traj.certificate
    if cert is not None and len(_series(c, "u")) == 1:
        late = t >= t[-1] - 0.25 * (t[-1] - t[0])  # where the certificate's claim measures
        b, op = cert.bounds["command"], cert.u_operating[0]
        kit.band(ax, -b, b, "certified", f"certified |u - u*| <= {kit.number(b, uu)} (last quarter)",
                 center=np.full(int(np.sum(late)), op), t=t[late])  # fmt: skip
    kit.label(ax, x=("t", "s"), y=("control u", uu))
    kit.legend(ax)


def _excitation_note(summary: RunSummary) -> str | None:
    """What the run's claims say of the estimates' convergence where it is not expected (no excitation)."""
    for claim in summary.claims:
        if claim.status == "not applicable" and "estimate" in claim.claim:
            return f"{_status_line(claim)}: {claim.value}"
    pe = summary.excitation
    if pe.get("measure") is not None and pe.get("threshold") is not None and pe["measure"] <= pe["threshold"]:
        return (f"no persistent excitation: {pe['measure']:.3g} <= {pe['threshold']:.3g} over the last "
                f"{pe['window_s']:.3g} s (the run's measure): the estimates settle where the error vanished and "
                "need not reach the true values")  # fmt: skip
    return None


def _estimates(axes: list[Axes], traj: Any, summary: RunSummary) -> None:
    c, t = traj.columns, traj.columns["t"]
    labels = estimate_labels(traj)
    for ax, (name, true) in zip(axes, traj.truth.items(), strict=False):
        ax.plot(t, kit.finite(c[name]), label=f"estimate {labels[name]}")
        kit.threshold(ax, true, "truth", f"true value {true:.4g}")
        kit.label(ax, y=(labels[name] if len(labels[name]) <= 14 else name, SPEC_UNITS))  # the legend says it in full
        kit.legend(ax)
    axes[-1].set_xlabel(kit.axis_text("t", "s"))
    why = _excitation_note(summary)
    if why:
        kit.note(axes[0], why)


def states_figure(traj: Any, summary: RunSummary | None = None) -> Figure:
    fig, axes = kit.figure(8, 6, 2, 1, sharex=True)
    _states(axes[0, 0], axes[1, 0], traj)
    return kit.title(fig, _head(traj, "position and velocity" + (" against their references" if traj.tracking else "")))


def errors_figure(traj: Any, summary: RunSummary | None = None) -> Figure:
    summary = _summary(traj, summary)
    errs = traj.errors()
    fig, axes = kit.figure(8, 2.4 * len(errs), len(errs), 1, sharex=True)
    pu, vu, _ = traj.units
    t = traj.columns["t"]
    req = _requirements(summary)
    pos_band = _position_band(traj, summary)
    for ax, (name, e) in zip(axes[:, 0], errs.items(), strict=True):
        position = name.startswith(("e1", "x1"))
        unit = pu if position else vu
        ax.plot(t, kit.finite(e), lw=0.8, label=name)
        keep: list[float] = []
        if position and pos_band is not None:
            _draw_band(ax, traj, summary, pos_band[0], pos_band[1])
            keep.append(pos_band[0])
        if not position and "velocity_band" in req:
            v = req["velocity_band"]
            _draw_band(ax, traj, summary, v, f"requirement |x2 - r2| <= {kit.number(v, vu)}")
            keep.append(v)
        if "settling_time" in req:
            kit.threshold(ax, req["settling_time"], "requirement",
                          f"requirement: settled by {req['settling_time']:g} s", axis="x")  # fmt: skip
        what = {"e1": "position error e1 = x1 - r1", "e2": "velocity error e2 = x2 - r2"}.get(name, name)
        kit.label(ax, y=(what, unit))
        kit.limits_after_transient(ax, t, [e], unit, keep)
        kit.legend(ax)
    axes[-1, 0].set_xlabel(kit.axis_text("t", "s"))
    what = "tracking errors" if traj.tracking else "states (regulation errors)"
    return kit.title(fig, _head(traj, f"{what} and the requirements, from where they are measured"))


def control_figure(traj: Any, summary: RunSummary | None = None) -> Figure:
    summary = _summary(traj, summary)
    fig, axes = kit.figure(8, 3.5)
    _control(axes[0, 0], traj, summary)
    return kit.title(fig, _head(traj, "command and its limits"))


def estimates_figure(traj: Any, summary: RunSummary | None = None) -> Figure:
    summary = _summary(traj, summary)
    n = len(traj.truth)
    fig, axes = kit.figure(8, 2.4 * n, n, 1, sharex=True)
    _estimates(list(axes[:, 0]), traj, summary)
    names = ", ".join(estimate_labels(traj).values())
    return kit.title(fig, _head(traj, f"estimates (theta_hat + beta) of {names} against their true values"))


def lyapunov_figure(traj: Any, summary: RunSummary | None = None) -> Figure:
    summary = _summary(traj, summary)
    fig, axes = kit.figure(8, 3.5)
    ax = axes[0, 0]
    V = traj.columns["V"]
    ax.plot(traj.columns["t"], kit.finite(V), label="V along the run")
    if np.all(np.isfinite(V) & (V > 0)):
        ax.set_yscale("log")
    kit.label(ax, x=("t", "s"), y=("V with the true parameters", f"({traj.units[1]})^2"))
    kit.legend(ax)
    if traj.mode != "continuous" and not summary.V_monotone:
        rise = summary.V_max_increase
        kit.note(ax, f"V-dot <= 0 is proven for the continuous loop; in the sampled loop with the encoder and the "
                     f"DAC V can rise (here by up to {rise:.3g} in one sample): the quantisation and the zero-order "
                     "hold are not in that proof (adaptive-of certify bounds their effect)")  # fmt: skip
    return kit.title(fig, _head(traj, "Lyapunov function V(t)"))


def report_figure(traj: Any, summary: RunSummary | None = None) -> Figure:
    """The counterpart of the report's figure for this design: states, estimates, control, last panel."""
    summary = _summary(traj, summary)
    fig, axes = kit.figure(11, 7, 2, 2, sharex=True)
    _states(axes[0, 0], axes[1, 0], traj)
    c, t = traj.columns, traj.columns["t"]
    labels = estimate_labels(traj)
    ax = axes[0, 1]
    trues = [abs(v) for v in traj.truth.values()]
    if trues and min(trues) > 0.0 and max(trues) > 100 * min(trues):  # a true value of 0 has no ratio
        # estimates of very different size (Ch. 4: 1e-2 to 2e3): plot each relative to its true value
        for name, true in traj.truth.items():
            ax.plot(t, kit.finite(c[name] / true), label=f"{labels[name]} / {true:.4g}")
        kit.threshold(ax, 1.0, "truth", "true value")
        kit.label(ax, y=("estimate / true value", "1"))
    else:
        for name, true in traj.truth.items():
            line = ax.plot(t, kit.finite(c[name]), label=f"estimate {labels[name]}")[0]
            ax.axhline(true, color=line.get_color(), ls="--", lw=1, label=f"true {labels[name]} = {true:.4g}",
                       gid="threshold:truth")  # fmt: skip
        kit.label(ax, y=("estimates theta_hat + beta", SPEC_UNITS))
    if traj.truth:
        kit.legend(ax)
        why = _excitation_note(summary)
        if why:
            kit.note(ax, why)
    else:
        ax.text(0.5, 0.5, "no parameter estimates (the law adapts nothing)", ha="center", transform=ax.transAxes)
        kit.label(ax, y=("estimates", "-"))
    monitored = [(k, c[k]) for k in traj.monitors if k in c]
    if monitored:  # the design's own error signals (Ch. 3: W_hat_f - W_f) take the last panel
        ax = axes[1, 1]
        for k, v in monitored:
            ax.plot(t, kit.finite(v), label=k)
        kit.label(ax, x=("t", "s"), y=("error signals", SPEC_UNITS))
        kit.legend(ax)
    else:
        _control(axes[1, 1], traj, summary)
    ref = _figure_ref(traj, "run")
    what = f"counterpart of report {ref}" if ref else "states, estimates and command"
    return kit.title(fig, _head(traj, what))


def _tracks_velocity(traj: Any) -> bool:
    """Is the task velocity tracking (only a velocity band asked), so that the velocity error is the one shown?"""
    if traj.spec is None:
        return False
    wanted, _, _ = asked(traj.spec, dict(plants.get(traj.spec.plant_class).requirements(traj.spec)))
    return "velocity_band" in wanted and not {"position_band", "position_band_counts"} & set(wanted)


def modes_figure(runs: list[Any], summaries: list[RunSummary] | None = None) -> Figure:
    """Continuous, discrete-quantised and C runs on one plot: the tracked signal, its error and the command."""
    fig, axes = kit.figure(9, 8, 3, 1, sharex=True)
    axes = axes[:, 0]
    velocity = _tracks_velocity(runs[0])  # the velocity error for velocity tracking, else the position's
    shown = []
    for traj in runs:
        color, ls = MODE_STYLE[traj.mode]
        c, t = traj.columns, traj.columns["t"]
        for name, v in _series(c, "x2" if velocity else "x1"):
            axes[0].plot(t, kit.finite(v), color=color, ls=ls, label=f"{MODE_TEXT[traj.mode]}: {name}")
        errs = traj.errors()
        key = ("e2" if velocity else "e1") if traj.tracking else ("x2" if velocity else "x1")
        for name, e in errs.items():
            if name == key or name.startswith(key + "_"):
                axes[1].plot(t, kit.finite(e), color=color, ls=ls, lw=0.8, label=f"{MODE_TEXT[traj.mode]}: {name}")
                shown.append((t, e))
        for name, v in _series(c, "u"):
            axes[2].plot(t, kit.finite(v), color=color, ls=ls, lw=0.8, label=f"{MODE_TEXT[traj.mode]}: {name}")
    first = runs[0]
    pu, vu, cu = first.units
    unit = vu if velocity else pu
    signal = "velocity x2" if velocity else "position x1"
    kit.label(axes[0], y=(signal, unit))
    if first.tracking:
        what = "velocity error x2 - r2" if velocity else "position error x1 - r1"
    else:
        what = f"{signal} about its set-point 0 (regulation error)"
    kit.label(axes[1], y=(what, unit))
    k = next((i for i, r in enumerate(runs) if r.mode != "continuous"), 0)
    quantised = runs[k]
    summary = summaries[k] if summaries is not None else quantised.summary()
    keep: list[float] = []
    req = _requirements(summary)
    if velocity and "velocity_band" in req:
        v = req["velocity_band"]
        _draw_band(axes[1], quantised, summary, v, f"requirement |x2 - r2| <= {kit.number(v, vu)}")
        keep.append(v)
    elif not velocity:
        band = _position_band(quantised, summary)
        if band is not None:
            _draw_band(axes[1], quantised, summary, band[0], band[1])
            keep.append(band[0])
    if shown:
        same = [e for tt, e in shown if len(tt) == len(shown[0][0])]
        kit.limits_after_transient(axes[1], shown[0][0], same, unit, keep)
    _saturation(axes[2], quantised)
    kit.label(axes[2], x=("t", "s"), y=("command u", cu))
    for ax in axes:
        kit.legend(ax)
    spec = first.spec
    ref = _figure_ref(first, "modes")  # only a shipped spec reproduces a report figure
    cf = f" (cf. report {ref})" if ref else ""
    rate = f"{spec.target.rate_hz:g} Hz" if spec is not None and spec.target is not None else "sampled"
    names = " vs ".join(MODE_TEXT[r.mode] if r.mode != "discrete" else f"discrete ({rate}, encoder, DAC)"
                        for r in runs)  # fmt: skip
    return kit.title(fig, f"{first.design}: {names}{cf}")


FIGURES = {
    "states.png": states_figure,
    "errors.png": errors_figure,
    "control.png": control_figure,
    "estimates.png": estimates_figure,
    "lyapunov.png": lyapunov_figure,
    "report_figure.png": report_figure,
}


def _makers(traj: Any) -> dict[str, Any]:
    """The figures a run has: no estimates figure for a design that estimates nothing."""
    return {name: make for name, make in FIGURES.items() if traj.truth or name != "estimates.png"}


def figures(traj: Any, summary: RunSummary | None = None) -> dict[str, Figure]:
    """Every figure of one run, by file name (its summary computed once, or the one given)."""
    summary = _summary(traj, summary)
    return {name: make(traj, summary) for name, make in _makers(traj).items()}


def pngs(traj: Any, summary: RunSummary | None = None) -> dict[str, bytes]:
    """Every figure of one run as PNG bytes, rendered one at a time (a long run's figures are large)."""
    summary = _summary(traj, summary)
    return {name: kit.png_bytes(make(traj, summary)) for name, make in _makers(traj).items()}
