"""The controllers the report argues against, in the same 1 kHz quantised rotor loop as the design.

All run against the RK4 rotor of ``loop.py`` with the floor encoder and the 16-bit DAC, track
the same discrete reference (forward Euler of the eq 4.42 generator) and use gains that put
their closed-loop poles where the velocity-free design's target loop has them (-4, -8):

- ``observer``: eqs 2.2-2.5 carried to the rotor with the parameters known: the reduced-order
  observer ``w = x2 - L x1``, ``w' = acc(xhat2, u) - L xhat2`` (L = 40 /s) feeding a
  feedback-linearising tracking law;
- ``ce_true_velocity``: the certainty-equivalence full-state adaptive law of eqs 2.6-2.13 for
  this plant, ``u = theta_hat' phi``, ``phi = (v, tanh(a v), r3 - k e2 - K s)``,
  ``s = e2 + k e1``, ``theta_hat' = -Gamma sgn(b) s phi``, fed the true velocity;
- ``ce_backward_difference``: the same law fed ``(counts[k] - counts[k-1]) / T``;
- ``ce_dirty_derivative``: the same law fed a dirty derivative ``v = (x1 - q)/tau``, ``q' = v``,
  tau = 20 ms (a 50 rad/s filter, six times the loop's fastest pole).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import loop
from .design import Design
from .discrete import build_step
from .loop import dac, rotor_plant
from .spec import Spec

K_POS, K_S = 4.0, 8.0  # s = e2 + 4 e1 decays at 8 /s: poles -4, -8 as the target loop's
L_OBSERVER = 40.0
TAU_DIRTY = 0.02
TRANSIENT_S = 20.0


@dataclass
class Reference:
    """The eq 4.42 velocity step, forward Euler with r1 advanced by r2 / rate, as in the generated step."""

    omega: float
    wn: float
    zeta: float
    rate: float
    r1: float = 0.0
    r2: float = 0.0
    r3: float = 0.0

    def advance(self) -> None:
        dt = 1.0 / self.rate
        r4 = -2 * self.zeta * self.wn * self.r3 - self.wn**2 * (self.r2 - self.omega)
        self.r1, self.r2, self.r3 = self.r1 + self.r2 / self.rate, self.r2 + dt * self.r3, self.r3 + dt * r4


@dataclass
class CE:
    """Certainty-equivalence adaptive tracking law with a velocity source."""

    spec: Spec
    velocity: str  # "true" | "backward" | "dirty"
    theta: list[float] = field(default_factory=list)
    prev: int | None = None
    q: float | None = None
    u_unsat: float = 0.0

    def __post_init__(self) -> None:
        self.theta = list(self.spec.initial["theta_hat"])
        self.gamma = self.spec.design["gamma"]
        self.sgn_b = float(self.spec.unknowns["b"].sign)
        self.a = self.spec.plant["a"]

    def estimates(self) -> tuple[float, ...]:
        return tuple(self.theta)

    def applied(self, u: float) -> None:
        """The command the DAC applied (the CE laws do not need it)."""

    def command(self, counts: int, x2: float, ref: Reference, dt: float) -> float:
        if self.velocity == "true":
            v = x2
        elif self.velocity == "backward":
            v = 0.0 if self.prev is None else (counts - self.prev) / dt
            self.prev = counts
        else:
            if self.q is None:
                self.q = float(counts)
            v = (counts - self.q) / TAU_DIRTY
            self.q += dt * v
        e1, e2 = counts - ref.r1, v - ref.r2
        s = e2 + K_POS * e1
        phi = (v, math.tanh(self.a * v), ref.r3 - K_POS * e2 - K_S * s)
        u = sum(t * p for t, p in zip(self.theta, phi, strict=True))
        self.u_unsat = u
        for i in range(3):
            self.theta[i] -= dt * self.gamma[i] * self.sgn_b * s * phi[i]
        return u


@dataclass
class Observer:
    """Reduced-order velocity observer and feedback-linearising law, plant parameters known."""

    spec: Spec
    w: float | None = None
    u_last: float = 0.0
    u_unsat: float = 0.0

    def estimates(self) -> tuple[float, ...]:
        return ()

    def applied(self, u: float) -> None:
        """The observer integrates the plant model with the command the DAC applied."""
        self.u_last = u

    def command(self, counts: int, x2: float, ref: Reference, dt: float) -> float:
        u_ = self.spec.unknowns
        a, b, c, f = self.spec.plant["a"], u_["b"].true, u_["c"].true, u_["f"].true
        if self.w is None:
            self.w = -L_OBSERVER * counts  # xhat2(0) = 0
        xhat2 = self.w + L_OBSERVER * counts
        e1, e2 = counts - ref.r1, xhat2 - ref.r2
        s = e2 + K_POS * e1
        u = (c * xhat2 + f * math.tanh(a * xhat2) + ref.r3 - K_POS * e2 - K_S * s) / b
        self.u_unsat = u
        acc = -c * xhat2 - f * math.tanh(a * xhat2) + b * self.u_last
        self.w += dt * (acc - L_OBSERVER * xhat2)
        return u


Baseline = CE | Observer
Progress = Callable[[float], None] | None


def run(controller: Baseline, spec: Spec, t_end: float, progress: Progress = None) -> dict[str, np.ndarray]:
    """One baseline in the quantised loop; returns t, x2, r2, u, u_unsat and the estimates."""
    plant = rotor_plant(spec)
    rate = spec.target.rate_hz
    dt = 1.0 / rate
    r = spec.reference
    ref = Reference(r.omega, r.omega_n, r.zeta, rate)
    u_max = spec.target.u_max
    n = int(math.floor(t_end * rate + 0.5))
    rows = []
    for k in range(n + 1):
        if progress is not None and k % 2000 == 0:
            progress(k / rate)
        counts = math.floor(plant.x1)
        cmd = controller.command(counts, plant.x2, ref, dt)
        cmd = min(max(cmd, -u_max), u_max) if math.isfinite(cmd) else 0.0
        u = dac(cmd, float(int(u_max)))
        controller.applied(u)
        rows.append([k * dt, plant.x2, ref.r2, u, controller.u_unsat, *controller.estimates()])
        ref.advance()
        plant.step(u, dt)
    if progress is not None:
        progress(t_end)
    data = np.array(rows)
    cols = {name: data[:, i] for i, name in enumerate(("t", "x2", "r2", "u", "u_unsat"))}
    for i in range(data.shape[1] - 5):
        cols[f"est_{i + 1}"] = data[:, 5 + i]
    return cols


Runner = Callable[[float, Progress], dict[str, np.ndarray]]


def runners(design: Design) -> dict[str, Runner]:
    """The five controllers of the comparison, each as ``run(t_end, progress) -> columns``.

    The design runs through the generated step's twin, ``loop.run``, the very loop the C is
    held to; the baselines through :func:`run`, with the same plant, encoder and DAC.
    """
    spec = design.spec
    step = build_step(design)
    baselines: dict[str, Callable[[], Baseline]] = {
        "observer (2.2-2.5, known parameters)": lambda: Observer(spec),
        "CE full state (2.6-2.13), true velocity": lambda: CE(spec, "true"),
        "CE, backward difference": lambda: CE(spec, "backward"),
        "CE, dirty derivative (tau 20 ms)": lambda: CE(spec, "dirty"),
    }
    out: dict[str, Runner] = {
        "velocity_free (this design)": lambda t_end, progress: loop.run(step, spec, t_end, progress=progress)
    }
    for name, make in baselines.items():
        out[name] = lambda t_end, progress, make=make: run(make(), spec, t_end, progress)
    return out


def metrics(cols: dict[str, np.ndarray], truth: list[float], u_max: float) -> dict[str, float | int | None]:
    """rms velocity error and chatter after the transient, saturated samples, estimate drift."""
    t = cols["t"]
    late = t >= TRANSIENT_S
    e = cols["x2"][late] - cols["r2"][late]
    du = np.diff(cols["u"][late])
    drift = None
    ests = [k for k in cols if k.startswith("est_")]
    if ests:
        i0 = int(np.argmax(late))
        drift = max(abs(float(cols[k][-1] - cols[k][i0])) / abs(tr) for k, tr in zip(ests, truth, strict=True))
    return {
        "rms_velocity_error": float(np.sqrt(np.mean(e**2))),
        "chatter_rms_du": float(np.sqrt(np.mean(du**2))),
        "saturated_samples": int(np.sum(np.abs(cols["u_unsat"]) > u_max)),
        "estimate_drift": drift,
    }


def table_markdown(rows: dict[str, dict[str, float | int | None]], t_end: float) -> str:
    """The comparison table (Markdown)."""
    out = [
        f"| controller (1 kHz, 6667 counts/rev floor encoder, 16-bit DAC, {t_end:g} s) | rms x2 - r2 after "
        f"{TRANSIENT_S:g} s [counts/s] | chatter: rms of u[k] - u[k-1] [counts] | saturated samples | "
        f"estimate drift {TRANSIENT_S:g}-{t_end:g} s (max relative) |",
        "|---|---|---|---|---|",
    ]
    for name, m in rows.items():
        drift = "n/a (no estimates)" if m["estimate_drift"] is None else f"{m['estimate_drift']:.3g}"
        rms, chatter, sat = m["rms_velocity_error"], m["chatter_rms_du"], m["saturated_samples"]
        out.append(f"| {name} | {rms:.3g} | {chatter:.3g} | {sat} | {drift} |")
    return "\n".join(out) + "\n"


def figure(runs: dict[str, dict[str, np.ndarray]], units: str = "counts"):  # noqa: ANN201 - a Figure
    """One plot: velocity error and command of every controller, one row each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 2, figsize=(12, 2.3 * len(runs)), sharex=True, squeeze=False)
    for row, (name, cols) in zip(axes, runs.items(), strict=True):
        t = cols["t"]
        row[0].plot(t, cols["x2"] - cols["r2"], lw=0.6)
        row[0].set_ylim(-25, 25)
        row[0].set_ylabel(f"x2 - r2 [{units}/s]")
        row[0].set_title(name, fontsize=9, loc="left")
        row[1].plot(t, cols["u"], lw=0.6)
        row[1].set_ylabel(f"u [{units}]")
        row[1].set_title(name, fontsize=9, loc="left")
        for ax in row:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("cmg_rotor in the quantised 1 kHz loop: velocity error (clipped to +-25) and command", fontsize=11)
    fig.tight_layout()
    return fig
