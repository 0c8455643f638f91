"""The fixed-step controller step: forward Euler on every controller state, one CasADi Function.

Discretisation (documented in the README): at sample k the law is evaluated on the
measured position and the states, then ``x_c[k+1] = x_c[k] + T * f_c(x_c[k], y[k])`` for the
filter z, the estimates theta_hat and the reference generator. The estimate in use is
``theta_hat[k] + beta(y[k], ...)``. The position reference r1 of a velocity-step reference is
kept outside the Function as integer counts plus a fraction (``dr1 = T * r2`` is an output),
so that the position error ``e1 = (counts - r1_int) - r1_frac`` is formed in integer
arithmetic before any rounding to floating point.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import casadi as ca

from .design import Design
from .errors import SpecError
from .roles import Role

#: Names of the step Function's inputs and outputs: these are the C API of the law.
INPUTS = ("y", "xc")
OUTPUTS = ("u", "u_sat", "dxc", "est", "beta", "dr1", "xc_lo", "xc_hi")
BIG = 3.0e38  # "no bound" for xc_lo / xc_hi: finite in float (FLT_MAX 3.4e38)
FLUSH = 1e-30  # smaller states are set to 0; above float's smallest normal number, 1.2e-38


@dataclass(frozen=True, eq=False)
class Step:
    """The discrete controller of a design at its target rate."""

    prefix: str
    function: ca.Function
    state_names: tuple[str, ...]
    x0: tuple[float, ...]
    est_names: tuple[str, ...]
    dt: float
    u_max: float
    position0: int
    r1_tracked: bool  # r1 kept as integer + fraction outside the Function
    r2_offset: float  # the state "r2_dev" is r2 - r2_offset

    @property
    def nx(self) -> int:
        return len(self.state_names)


def initial_value(design: Design, name: str) -> float:
    """The spec's initial value of a controller state element (``theta_hat_2`` -> theta_hat[2])."""
    spec = design.spec
    group = design.symbols.element(name.replace("_dev", "")).group
    if group in ("r1", "r2", "r3", "t"):
        return 0.0  # the reference generator and the clock start at rest (report §4.4)
    if group in spec.initial:
        value = spec.initial[group]
        if isinstance(value, tuple):
            return float(value[int(name[name.index("[") + 1 : -1]) - 1])
        return float(value)
    m = re.fullmatch(r"(.+)_(\d+)", group)
    if m and m.group(1) in spec.initial:
        value = spec.initial[m.group(1)][int(m.group(2)) - 1]
        if isinstance(value, tuple):  # a matrix row: Uf_1[2] is Uf[1][2]
            return float(value[int(name[name.index("[") + 1 : -1]) - 1])
        return float(value)
    raise SpecError(f"no initial value for {name}", spec.source, "initial")


def build_step(design: Design) -> Step:
    """The named CasADi Function ``<prefix>_law: (y, xc) -> (u, u_sat, dxc, est, beta, dr1, xc_lo, xc_hi)``.

    ``dxc = T * f(xc, y)`` is the Euler increment; the caller adds it with compensated
    (Kahan) summation, clamps to ``[xc_lo, xc_hi]`` and flushes tiny states (:class:`Controller`
    and the generated C do the same, operation for operation).

    ``y`` is the position error e1 when r1 is tracked in integer counts (velocity-step
    reference), else the position x1. Every parameter is replaced by its number.

    Raises
    ------
    SpecError
        If the spec has no [target], or the plant's position is a vector.
    """
    spec = design.spec
    if spec.target is None:
        raise SpecError("codegen needs a [target] table (rate_hz, counts_per_rev, u_max)", spec.source, "target")
    if spec.plant_class == "coupled":
        raise SpecError("codegen supports one measured position (classes scalar, rotor_friction)", spec.source)
    dt = 1.0 / spec.target.rate_hz
    x1 = design.symbols.element("x1").sx
    field = dict(design.field)
    states = [
        s.name
        for s in design.symbols.elements()
        if (s.role is Role.CONTROLLER_STATE or s.name == "t") and s.name != "r1"
    ]
    r1_tracked = spec.reference.kind == "velocity_step"
    y = ca.SX.sym("y")
    if r1_tracked:
        r1 = design.symbols.element("r1").sx
        subs_from, subs_to = [x1], [y + r1]
    else:
        subs_from, subs_to = [x1], [y]
    u = design.expand(design.definition("u").placeholder)
    rates = ca.vertcat(*[design.expand(field[n]) for n in states])
    est = ca.vertcat(*[design.expand(c.estimate) for c in design.estimates])
    betas = [d for d in design.definitions if d.kind == "beta"]
    beta = ca.vertcat(*[design.expand(d.placeholder) for d in betas]) if betas else ca.SX.zeros(0, 1)
    # r2 / rate, not T * r2: 1/1000 is inexact in float, and T * 30000 would put r1 ahead of r2
    # by 1.4e-6 counts a sample, a ramp that the adaptation integrates into drift.
    dr1 = design.expand(field["r1"]) / spec.target.rate_hz if r1_tracked else ca.SX(0)
    outs = [u, rates, est, beta, dr1]
    outs = ca.substitute(outs, subs_from, subs_to)
    params = [s.sx for s in design.symbols.elements() if s.role is Role.KNOWN_PARAMETER]
    values = [design.values[s.name] for s in design.symbols.elements() if s.role is Role.KNOWN_PARAMETER]
    outs = ca.substitute(outs, params, [ca.SX(v) for v in values])
    state_sx = [design.symbols.element(n).sx for n in states]
    r2_offset = 0.0
    if r1_tracked:
        # The velocity reference is held as its deviation r2 - Omega, which decays to 0 with
        # full relative precision; r2 itself would stall short of Omega in float (ulp 2e-3).
        r2_offset = float(spec.reference.omega)
        r2_dev = ca.SX.sym("r2_dev")
        outs = ca.substitute(outs, [state_sx[states.index("r2")]], [r2_offset + r2_dev])
        state_sx[states.index("r2")] = r2_dev
        states[states.index("r2")] = "r2_dev"
    xc = ca.vertcat(*state_sx)
    u, rates, est, beta, dr1 = outs
    leftover = {v.name() for v in ca.symvar(ca.vertcat(*outs))} - {y.name()} - set(states)
    if leftover:
        raise SpecError(f"the discrete step still depends on {sorted(leftover)}", spec.source)
    u_max = spec.target.u_max
    lo = [-BIG] * len(states)
    hi = [BIG] * len(states)
    box = spec.design.get("projection")
    if box is not None:
        # Projection (beyond the report): the law uses each estimate clipped to its box,
        # Theta_i = clip(theta_hat_i + beta_i, lo_i, hi_i), and theta_hat_i is clamped after its
        # Euler step to keep theta_hat_i + beta_i (this sample's beta) in the box: no wind-up
        # while the actuator saturates.
        idx = [states.index(f"theta_hat_{i + 1}") for i in range(len(box))]
        clipped = [
            ca.fmin(ca.fmax(state_sx[j] + beta[i], b_lo), b_hi)
            for i, (j, (b_lo, b_hi)) in enumerate(zip(idx, box, strict=True))
        ]
        u = ca.substitute([u], [state_sx[j] for j in idx], [c - beta[i] for i, c in enumerate(clipped)])[0]
        est = ca.vertcat(*clipped)
        for i, (j, (b_lo, b_hi)) in enumerate(zip(idx, box, strict=True)):
            lo[j], hi[j] = b_lo - beta[i], b_hi - beta[i]
    u_sat = ca.fmin(ca.fmax(u, -u_max), u_max)
    dxc = dt * rates
    xc_lo, xc_hi = ca.vertcat(*lo), ca.vertcat(*hi)
    name = f"{spec.name}_law"
    fun = ca.Function(name, [y, xc], [u, u_sat, dxc, est, beta, dr1, xc_lo, xc_hi], list(INPUTS), list(OUTPUTS))
    est_names = tuple(c.label for c in design.estimates)
    x0 = tuple(initial_value(design, n) - (r2_offset if n == "r2_dev" else 0.0) for n in states)
    return Step(
        spec.name, fun, tuple(states), x0, est_names, dt, u_max, math.floor(spec.initial["x1"]), r1_tracked, r2_offset
    )


def integrate(
    xc: list[float], comp: list[float], dxc: list[float], lo: list[float], hi: list[float]
) -> tuple[list[float], list[float]]:
    """x + dx by compensated (Kahan) summation, clamped to [lo, hi], tiny values flushed to 0.

    The generated C performs exactly these operations in this order. Kahan summation keeps
    increments far below one ulp of a state (T * theta_hat_dot against theta_hat) from being
    rounded away, which in float made the estimates drift.
    """
    xn, cn = [], []
    for x, c, d, a, b in zip(xc, comp, dxc, lo, hi, strict=True):
        y = float(d) - c
        t = x + y
        c = (t - x) - y
        if t < a:
            t, c = float(a), 0.0
        elif t > b:
            t, c = float(b), 0.0
        if -FLUSH < t < FLUSH:
            t, c = 0.0, 0.0
        xn.append(t)
        cn.append(c)
    return xn, cn


@dataclass
class Controller:
    """The embedded step in Python, integer arithmetic included: the C wrapper's twin."""

    step_: Step
    xc: list[float]
    comp: list[float] = field(default_factory=list)  # Kahan compensation of each state
    position: int = 0
    last_counts: int = 0
    started: bool = False
    r1_int: int = 0
    r1_frac: float = 0.0
    fault: bool = False
    counter_mask: int = 0xFFFFFFFF  # 0xFFFF for a 16-bit counter
    u: float = 0.0
    est: tuple[float, ...] = ()
    beta: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.comp:
            self.comp = [0.0] * len(self.xc)

    @classmethod
    def start(cls, step: Step) -> Controller:
        return cls(step, list(step.x0), position=step.position0)

    def step(self, counts: int) -> float:
        """One sample: unwrap the hardware counter, form e1 in integers, evaluate, Euler update."""
        if not self.started:
            self.started = True
        else:
            mask = self.counter_mask
            d = (counts - self.last_counts) & mask
            self.position += d - (mask + 1) if d > mask >> 1 else d
        self.last_counts = counts
        s = self.step_
        if s.r1_tracked:
            y = float(self.position - self.r1_int) - self.r1_frac
        else:
            y = float(self.position)
        return self._evaluate(y)

    def _evaluate(self, y: float) -> float:
        s = self.step_
        u, u_sat, dxc, est, beta, dr1, lo, hi = s.function(y, self.xc)
        self.u = float(u)
        self.est = tuple(float(v) for v in est.full().ravel())
        self.beta = tuple(float(v) for v in beta.full().ravel())
        xn, cn = integrate(self.xc, self.comp, dxc.full().ravel(), lo.full().ravel(), hi.full().ravel())
        if self.fault or not all(math.isfinite(v) for v in [self.u, *xn, float(dr1)]):
            self.fault = True
            return 0.0
        self.xc, self.comp = xn, cn
        if s.r1_tracked:
            frac = self.r1_frac + float(dr1)
            k = math.floor(frac)
            self.r1_int += k
            self.r1_frac = frac - k
        return float(u_sat)

    def step_real(self, x1: float) -> float:
        """One sample from an unquantised position (for reference runs without an encoder)."""
        s = self.step_
        y = x1 - (self.r1_int + self.r1_frac) if s.r1_tracked else x1
        return self._evaluate(y)

    def reference(self) -> tuple[float, float]:
        """(r1, r2) for logging, r1 as a float."""
        names = self.step_.state_names
        r2 = self.step_.r2_offset + self.xc[names.index("r2_dev")] if "r2_dev" in names else 0.0
        return float(self.r1_int) + self.r1_frac, r2
