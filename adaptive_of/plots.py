"""Figures of simulated runs (PNG): states, errors, control, estimates, V(t), and the report's figures."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from .simulate import Trajectory  # noqa: E402
from .summary import errors  # noqa: E402

REPORT_FIGURES = {
    "scalar_stabilization": "Fig. 2.3",
    "scalar_tracking": "Fig. 2.4",
    "coupled3": "Fig. 3.1",
    "cmg_rotor": "Fig. 4.4",
}
MODE_STYLE = {"continuous": ("C0", "-"), "discrete": ("C1", "--"), "c": ("C2", ":")}


def _series(cols: dict[str, np.ndarray], name: str) -> list[tuple[str, np.ndarray]]:
    if name in cols:
        return [(name, cols[name])]
    out, i = [], 1
    while f"{name}_{i}" in cols:
        out.append((f"{name}_{i}", cols[f"{name}_{i}"]))
        i += 1
    return out


def _finish(fig: Figure, title: str) -> Figure:
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def _states(ax_pos: Axes, ax_vel: Axes, traj: Trajectory) -> None:
    c, t = traj.columns, traj.columns["t"]
    pu, vu, _ = traj.units
    for name, v in _series(c, "x1"):
        ax_pos.plot(t, v, label=name)
    for name, v in _series(c, "x2"):
        ax_vel.plot(t, v, label=name)
    if traj.tracking:
        ax_pos.plot(t, c["r1"], "k--", lw=1, label="r1")
        ax_vel.plot(t, c["r2"], "k--", lw=1, label="r2")
    ax_pos.set_ylabel(f"position x1 [{pu}]")
    ax_vel.set_ylabel(f"velocity x2 [{vu}]")
    for ax in (ax_pos, ax_vel):
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)


def _control(ax: Axes, traj: Trajectory) -> None:
    c, t = traj.columns, traj.columns["t"]
    for name, v in _series(c, "u"):
        ax.plot(t, v, lw=0.8, label=name)
    if traj.u_max is not None:
        for sign in (1, -1):
            ax.axhline(sign * traj.u_max, color="r", ls="--", lw=1, label="saturation" if sign > 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"control u [{traj.units[2]}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _estimates(axes: list[Axes], traj: Trajectory) -> None:
    c, t = traj.columns, traj.columns["t"]
    for ax, (name, true) in zip(axes, traj.truth.items(), strict=False):
        ax.plot(t, c[name], label=f"{name} (estimate)")
        ax.axhline(true, color="k", ls="--", lw=1, label=f"true {true:.4g}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)


def states_figure(traj: Trajectory) -> Figure:
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    _states(a, b, traj)
    return _finish(fig, f"{traj.design} ({traj.mode}): states and references")


def errors_figure(traj: Trajectory) -> Figure:
    errs = errors(traj)
    fig, axes = plt.subplots(len(errs), 1, figsize=(8, 2.2 * len(errs)), sharex=True, squeeze=False)
    pu, vu, _ = traj.units
    for ax, (name, e) in zip(axes[:, 0], errs.items(), strict=True):
        ax.plot(traj.columns["t"], e)
        unit = pu if name.startswith(("e1", "x1")) else vu
        ax.set_ylabel(f"{name} [{unit}]")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    title = "tracking errors e1 = x1 - r1, e2 = x2 - r2" if traj.tracking else "states (regulation errors)"
    return _finish(fig, f"{traj.design} ({traj.mode}): {title}")


def control_figure(traj: Trajectory) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 3.5))
    _control(ax, traj)
    return _finish(fig, f"{traj.design} ({traj.mode}): control")


def estimates_figure(traj: Trajectory) -> Figure:
    n = len(traj.truth)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n), sharex=True, squeeze=False)
    _estimates(axes[:, 0], traj)
    return _finish(fig, f"{traj.design} ({traj.mode}): estimates theta_hat + beta against the true values")


def lyapunov_figure(traj: Trajectory) -> Figure:
    fig, ax = plt.subplots(figsize=(8, 3.5))
    V = traj.columns["V"]
    ax.plot(traj.columns["t"], V)
    if np.all(V > 0):
        ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V (true parameters)")
    ax.grid(alpha=0.3, which="both")
    return _finish(fig, f"{traj.design} ({traj.mode}): Lyapunov function V(t)")


def report_figure(traj: Trajectory) -> Figure:
    """The counterpart of the report's figure for this design: states, estimates, control, last panel."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    _states(axes[0, 0], axes[1, 0], traj)
    c, t = traj.columns, traj.columns["t"]
    ax = axes[0, 1]
    trues = [abs(v) for v in traj.truth.values()]
    if trues and max(trues) > 100 * max(min(trues), 1e-300):
        # estimates of very different size (Ch. 4: 1e-2 to 2e3): plot each relative to its true value
        for name, true in traj.truth.items():
            ax.plot(t, c[name] / true, label=f"{name} / {true:.4g}")
        ax.axhline(1.0, color="k", ls="--", lw=1, label="true value")
        ax.set_ylabel("estimate / true value")
    else:
        for name, true in traj.truth.items():
            line = ax.plot(t, c[name], label=name)[0]
            ax.axhline(true, color=line.get_color(), ls="--", lw=1, label=f"true {name} = {true:.4g}")
        ax.set_ylabel("estimates theta_hat + beta")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    wt = [(k, v) for k, v in c.items() if k.startswith("W_tilde")]
    if wt:
        ax = axes[1, 1]
        for k, v in wt:
            ax.plot(t, v, label=k)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("W_hat_f - W_f")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    else:
        _control(axes[1, 1], traj)
    ref = REPORT_FIGURES.get(traj.design, "the report's figures")
    return _finish(fig, f"{traj.design}: counterpart of report {ref} ({traj.mode})")


def modes_figure(runs: list[Trajectory]) -> Figure:
    """Counterpart of report Fig. 4.5: continuous, discrete-quantised and C runs on one plot."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for traj in runs:
        color, ls = MODE_STYLE[traj.mode]
        c, t = traj.columns, traj.columns["t"]
        axes[0].plot(t, c["x2"], color=color, ls=ls, label=traj.mode)
        axes[1].plot(t, c["x2"] - c["r2"], color=color, ls=ls, lw=0.8, label=traj.mode)
        axes[2].plot(t, c["u"], color=color, ls=ls, lw=0.8, label=traj.mode)
    pu, vu, cu = runs[0].units
    axes[0].set_ylabel(f"x2 [{vu}]")
    axes[1].set_ylabel(f"x2 - r2 [{vu}]")
    axes[1].set_ylim(-20, 20)
    axes[2].set_ylabel(f"u [{cu}]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _finish(
        fig, f"{runs[0].design}: continuous vs discrete (1 kHz, encoder, DAC) vs C loop (cf. report Fig. 4.5)"
    )


def figures(traj: Trajectory) -> dict[str, Figure]:
    """Every figure of one run, by file name."""
    return {
        "states.png": states_figure(traj),
        "errors.png": errors_figure(traj),
        "control.png": control_figure(traj),
        "estimates.png": estimates_figure(traj),
        "lyapunov.png": lyapunov_figure(traj),
        "report_figure.png": report_figure(traj),
    }


def png_bytes(fig: Figure) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
