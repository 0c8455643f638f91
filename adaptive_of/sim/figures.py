"""Figures of simulated runs (PNG): states, errors, control, estimates, V(t), and the report's figures."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from .. import plants

MODE_STYLE = {"continuous": ("C0", "-"), "discrete": ("C1", "--"), "c": ("C2", ":")}


def _series(cols: dict[str, np.ndarray], name: str) -> list[tuple[str, np.ndarray]]:
    if name in cols:
        return [(name, cols[name])]
    out, i = [], 1
    while f"{name}_{i}" in cols:
        out.append((f"{name}_{i}", cols[f"{name}_{i}"]))
        i += 1
    return out


def _subplots(figsize: tuple[float, float], *args: int, **kw: object) -> tuple[Figure, object]:
    """A Figure and its axes without pyplot: no global state, the user's backend untouched."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


def estimate_labels(traj: Any) -> dict[str, str]:
    """What each estimate column stands for (``est_1`` -> ``c/b``), for legends and titles.

    Parameters
    ----------
    traj : Trajectory
        A simulated run; its ``labels`` come from the design's estimates.

    Returns
    -------
    dict
        Estimate column (a key of ``traj.truth``) -> the parameter it estimates, else the column name.
    """
    return {k: traj.labels.get(k, k) for k in traj.truth}


def _figure_ref(traj: Any, figure: str) -> str | None:
    """The report figure this run reproduces (only a shipped spec does), or None."""
    if traj.spec is None:
        return None
    return plants.get(traj.spec.plant_class).figure_ref(traj.spec, figure)


def _finish(fig: Figure, title: str) -> Figure:
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def _states(ax_pos: Axes, ax_vel: Axes, traj: Any) -> None:
    c, t = traj.columns, traj.columns["t"]
    pu, vu, _ = traj.units
    for name, v in _series(c, "x1"):
        ax_pos.plot(t, _clipped(v), label=name)
    for name, v in _series(c, "x2"):
        ax_vel.plot(t, _clipped(v), label=name)
    if traj.tracking:
        ax_pos.plot(t, c["r1"], "k--", lw=1, label="r1")
        ax_vel.plot(t, c["r2"], "k--", lw=1, label="r2")
    ax_pos.set_ylabel(f"position x1 [{pu}]")
    ax_vel.set_ylabel(f"velocity x2 [{vu}]")
    ax_vel.set_xlabel("t [s]")  # the axes share t: label it once, at the bottom
    for ax in (ax_pos, ax_vel):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)


def _control(ax: Axes, traj: Any) -> None:
    c, t = traj.columns, traj.columns["t"]
    for name, v in _series(c, "u"):
        ax.plot(t, _clipped(v), lw=0.8, label=name)
    if traj.u_max is not None:
        for sign in (1, -1):
            ax.axhline(sign * traj.u_max, color="r", ls="--", lw=1, label="saturation" if sign > 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"control u [{traj.units[2]}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _estimates(axes: list[Axes], traj: Any) -> None:
    c, t = traj.columns, traj.columns["t"]
    labels = estimate_labels(traj)
    for ax, (name, true) in zip(axes, traj.truth.items(), strict=False):
        ax.plot(t, _clipped(c[name]), label=f"estimate of {labels[name]}")
        ax.axhline(true, color="k", ls="--", lw=1, label=f"true {labels[name]} = {true:.4g}")
        ax.set_ylabel(labels[name])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")


def states_figure(traj: Any) -> Figure:
    fig, (a, b) = _subplots((8, 6), 2, 1, sharex=True)
    _states(a, b, traj)
    return _finish(fig, f"{traj.design} ({traj.mode}): states and references")


def errors_figure(traj: Any) -> Figure:
    errs = traj.errors()
    fig, axes = _subplots((8, 2.2 * len(errs)), len(errs), 1, sharex=True, squeeze=False)
    pu, vu, _ = traj.units
    for ax, (name, e) in zip(axes[:, 0], errs.items(), strict=True):
        ax.plot(traj.columns["t"], _clipped(e))
        unit = pu if name.startswith(("e1", "x1")) else vu
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    title = "tracking errors e1 = x1 - r1, e2 = x2 - r2" if traj.tracking else "states (regulation errors)"
    return _finish(fig, f"{traj.design} ({traj.mode}): {title}")


def control_figure(traj: Any) -> Figure:
    fig, ax = _subplots((8, 3.5))
    _control(ax, traj)
    return _finish(fig, f"{traj.design} ({traj.mode}): control")


def estimates_figure(traj: Any) -> Figure:
    n = len(traj.truth)
    fig, axes = _subplots((8, 2.4 * n), n, 1, sharex=True, squeeze=False)
    _estimates(axes[:, 0], traj)
    names = ", ".join(estimate_labels(traj).values())
    return _finish(fig, f"{traj.design} ({traj.mode}): estimates of {names} (theta_hat + beta) against the true values")


def lyapunov_figure(traj: Any) -> Figure:
    fig, ax = _subplots((8, 3.5))
    V = traj.columns["V"]
    ax.plot(traj.columns["t"], _clipped(V))
    if np.all(np.isfinite(V) & (V > 0)):
        ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V (true parameters)")
    ax.grid(alpha=0.3, which="both")
    return _finish(fig, f"{traj.design} ({traj.mode}): Lyapunov function V(t)")


def report_figure(traj: Any) -> Figure:
    """The counterpart of the report's figure for this design: states, estimates, control, last panel."""
    fig, axes = _subplots((11, 7), 2, 2, sharex=True)
    _states(axes[0, 0], axes[1, 0], traj)
    c, t = traj.columns, traj.columns["t"]
    labels = estimate_labels(traj)
    ax = axes[0, 1]
    trues = [abs(v) for v in traj.truth.values()]
    if trues and min(trues) > 0.0 and max(trues) > 100 * min(trues):  # a true value of 0 has no ratio
        # estimates of very different size (Ch. 4: 1e-2 to 2e3): plot each relative to its true value
        for name, true in traj.truth.items():
            ax.plot(t, _clipped(c[name] / true), label=f"{labels[name]} / {true:.4g}")
        ax.axhline(1.0, color="k", ls="--", lw=1, label="true value")
        ax.set_ylabel("estimate / true value")
    else:
        for name, true in traj.truth.items():
            line = ax.plot(t, _clipped(c[name]), label=f"estimate of {labels[name]}")[0]
            ax.axhline(true, color=line.get_color(), ls="--", lw=1, label=f"true {labels[name]} = {true:.4g}")
        ax.set_ylabel("estimates theta_hat + beta")
    ax.grid(alpha=0.3)  # t is labelled on the bottom axes of this column
    if traj.truth:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no parameter estimates (the law adapts nothing)", ha="center", transform=ax.transAxes)
    monitored = [(k, c[k]) for k in traj.monitors if k in c]
    if monitored:  # the design's own error signals (Ch. 3: W_hat_f - W_f) take the last panel
        ax = axes[1, 1]
        for k, v in monitored:
            ax.plot(t, _clipped(v), label=k)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("error signals")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    else:
        _control(axes[1, 1], traj)
    ref = _figure_ref(traj, "run")
    title = f"{traj.design}: counterpart of report {ref}" if ref else f"{traj.design}: overview"
    return _finish(fig, f"{title} ({traj.mode}){' - UNPROVEN design' if traj.unproven else ''}")


def _tracks_velocity(traj: Any) -> bool:
    """Is the task velocity tracking (only a velocity band asked), so that the velocity error is the one shown?"""
    from .requirements import asked

    if traj.spec is None:
        return False
    wanted, _, _ = asked(traj.spec, dict(plants.get(traj.spec.plant_class).requirements(traj.spec)))
    return "velocity_band" in wanted and not {"position_band", "position_band_counts"} & set(wanted)


def _clipped(v: np.ndarray) -> np.ndarray:
    """Finite values for plotting: a diverged run's huge or non-finite samples drawn at +-1e12 (or left out)."""
    return np.clip(np.where(np.isfinite(v), v, np.nan), -1e12, 1e12)


def _limits_after_transient(ax: Axes, t: np.ndarray, series: list[np.ndarray]) -> None:
    """The y axis from the data after the first tenth of the run, so that the start does not flatten the rest."""
    late = t >= t[0] + 0.1 * (t[-1] - t[0])
    vals = np.concatenate([np.abs(_clipped(v)[late]) for v in series]) if series else np.array([])
    vals = vals[np.isfinite(vals)]
    if len(vals):
        top = max(float(np.max(vals)) * 1.2, 1e-12)
        ax.set_ylim(-top, top)


def modes_figure(runs: list[Any]) -> Figure:
    """Continuous, discrete-quantised and C runs on one plot: the tracked signal, its error and the command."""
    fig, axes = _subplots((9, 8), 3, 1, sharex=True)
    velocity = _tracks_velocity(runs[0])  # the velocity error for velocity tracking, else the position's
    shown = []
    for traj in runs:
        color, ls = MODE_STYLE[traj.mode]
        c, t = traj.columns, traj.columns["t"]
        for name, v in _series(c, "x2" if velocity else "x1"):
            axes[0].plot(t, _clipped(v), color=color, ls=ls, label=f"{traj.mode} {name}")
        errs = traj.errors()
        key = ("e2" if velocity else "e1") if traj.tracking else ("x2" if velocity else "x1")
        for name, e in errs.items():
            if name == key or name.startswith(key + "_"):
                axes[1].plot(t, _clipped(e), color=color, ls=ls, lw=0.8, label=f"{traj.mode} {name}")
                shown.append((t, e))
        for name, v in _series(c, "u"):
            axes[2].plot(t, _clipped(v), color=color, ls=ls, lw=0.8, label=f"{traj.mode} {name}")
    pu, vu, cu = runs[0].units
    unit = vu if velocity else pu
    signal = "x2" if velocity else "x1"
    axes[0].set_ylabel(f"{signal} [{unit}]")
    what = ("x2 - r2" if velocity else "x1 - r1") if runs[0].tracking else signal
    axes[1].set_ylabel(f"{what} [{unit}]")
    if shown:
        _limits_after_transient(axes[1], shown[0][0], [e for _, e in shown if len(e) == len(shown[0][0])])
    axes[2].set_ylabel(f"u [{cu}]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    spec = runs[0].spec
    ref = _figure_ref(runs[0], "modes")  # only a shipped spec reproduces a report figure
    cf = f" (cf. report {ref})" if ref else ""
    rate = f"{spec.target.rate_hz:g} Hz" if spec is not None and spec.target is not None else "sampled"
    return _finish(fig, f"{runs[0].design}: continuous vs discrete ({rate}, encoder, DAC) vs C loop{cf}")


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


def figures(traj: Any) -> dict[str, Figure]:
    """Every figure of one run, by file name."""
    return {name: make(traj) for name, make in _makers(traj).items()}


def pngs(traj: Any) -> dict[str, bytes]:
    """Every figure of one run as PNG bytes, rendered one at a time (a long run's figures are large)."""
    return {name: png_bytes(make(traj)) for name, make in _makers(traj).items()}


def png_bytes(fig: Figure) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    return buf.getvalue()
