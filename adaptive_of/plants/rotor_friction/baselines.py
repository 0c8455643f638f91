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

from ...core import dac
from ...design import Design
from ...spec import Spec
from ..protocol import Baseline as Comparison

K_POS, K_S = 4.0, 8.0  # s = e2 + 4 e1 decays at 8 /s: poles -4, -8 as the target loop's
L_OBSERVER = 40.0
TAU_DIRTY = 0.02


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


@dataclass
class InLoop:
    """A baseline law as a controller of the generic quantised loop (loop.run)."""

    law: Baseline
    spec: Spec
    quantize: bool = True
    ref: Reference = field(init=False)

    def __post_init__(self) -> None:
        r, rate = self.spec.reference, self.spec.target.rate_hz
        self.ref = Reference(r.omega, r.omega_n, r.zeta, rate)

    def before(self) -> dict[str, float]:
        return {"r1": self.ref.r1, "r2": self.ref.r2}

    def command(self, raw: list[int], counts: list[int], x2: list[float], x1_counts: list[float]) -> list[float]:
        t = self.spec.target
        cmd = self.law.command(counts[0], x2[0], self.ref, 1.0 / t.rate_hz)
        cmd = min(max(cmd, t.u_low), t.u_max) if math.isfinite(cmd) else 0.0
        self.law.applied(dac(cmd, float(t.dac_max), float(t.dac_min)))  # what the DAC will apply
        return [cmd]

    def after(self) -> dict[str, float]:
        row = {"u_unsat": self.law.u_unsat}
        row.update({f"est_{i + 1}": v for i, v in enumerate(self.law.estimates())})
        self.ref.advance()
        return row


def runners(design: Design) -> dict[str, Comparison]:
    """The four baselines of the comparison, each a controller of the generic quantised loop.

    The loop (plant, encoder, DAC) is the one the design's generated step runs in; each baseline
    brings only its own law.
    """
    spec = design.spec
    laws: dict[str, tuple[str, Callable[[], Baseline]]] = {
        "observer": ("observer (2.2-2.5, known parameters)", lambda: Observer(spec)),
        "true_velocity": ("CE full state (2.6-2.13), true velocity", lambda: CE(spec, "true")),
        "backward_difference": ("CE, backward difference", lambda: CE(spec, "backward")),
        "dirty_derivative": ("CE, dirty derivative (tau 20 ms)", lambda: CE(spec, "dirty")),
    }
    return {key: Comparison(title, lambda make=make: InLoop(make(), spec)) for key, (title, make) in laws.items()}
