"""The fixed-step controller step: forward Euler on every controller state, one CasADi Function.

Discretisation (documented in the README): at sample k the law is evaluated on the
measured position and the states, then ``x_c[k+1] = x_c[k] + T * f_c(x_c[k], y[k])`` for the
filter z, the estimates theta_hat and the reference generator. The estimate in use is
``theta_hat[k] + beta(y[k], ...)``. The position reference r1 of a velocity reference (a
``velocity_step`` or a ``step`` of the velocity) is kept outside the Function as integer counts
plus a fraction (``dr1 = T * r2`` is an output), so that the position error
``e1 = (counts - r1_int) - r1_frac`` is formed in integer arithmetic before any rounding to
floating point; the position step's generator states (r1 included) are states of the Function.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import casadi as ca
import numpy as np

from ..core import Role, SpecError, numeric
from ..design import Design
from .shared_exp import share_exp

#: Names of the step Function's inputs and outputs: these are the C API of the law.
INPUTS = ("y", "xc")
OUTPUTS = ("u", "u_sat", "dxc", "est", "beta", "dr1", "xc_lo", "xc_hi")
BIG = 3.0e38  # "no bound" for xc_lo / xc_hi: finite in float (FLT_MAX 3.4e38)
FLUSH = 1e-30  # smaller states are set to 0; above float's smallest normal number, 1.2e-38
#: The states a reference generator may have (r1..r7: a velocity step of order 6), all starting at rest.
GENERATOR = tuple(f"r{k}" for k in range(1, 8))


@dataclass(frozen=True, eq=False)
class Step:
    """The discrete controller of a design at its target rate.

    The Function's input ``y`` is in encoder counts (the position, or for a tracked r1 the
    position error formed in integers); its command outputs are in DAC counts. The conversion
    to and from the plant's units happens inside, with constants rounded once.
    """

    prefix: str
    function: ca.Function
    state_names: tuple[str, ...]
    x0: tuple[float, ...]
    est_names: tuple[str, ...]
    dt: float
    u_max: float  # the command limit in DAC counts (the generated C's U_MAX)
    position0: tuple[int, ...]
    r1_tracked: bool  # r1 kept as integer + fraction (counts) outside the Function (a velocity reference met via e1)
    r2_offset: float  # the state "r2_dev" is r2 - r2_offset (any velocity reference; 0.0 without one)
    counts_per_unit: float = 1.0  # encoder counts per unit of x1
    u_per_dac: float = 1.0  # the plant's u per DAC count
    clamped: bool = False  # projection: states clamped to [xc_lo, xc_hi] (else the C keeps no bounds)
    #: (lo, hi) counts: the positions the law holds on (a measured input gain), inclusive; else None
    domain: tuple[int, int] | None = None
    commands: int | None = None  # number of commands when it is not ny (a quaternion measured, 3 torques)
    u_min: float | None = None  # the lowest command in DAC counts (the generated C's U_MIN); None: -u_max
    #: the Function before tanh and ln cosh shared one expm1 (a libm saving): the fixed-point step's graph
    graph: ca.Function | None = None

    @property
    def u_lo(self) -> float:
        """The lowest command in DAC counts: -u_max for a symmetric actuator."""
        return -self.u_max if self.u_min is None else self.u_min

    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def ny(self) -> int:
        """Number of measured positions (and, unless ``commands`` says otherwise, of commands)."""
        return len(self.position0)

    @property
    def nu(self) -> int:
        """Number of commands."""
        return self.ny if self.commands is None else self.commands


def initial_value(design: Design, name: str) -> float:
    """The spec's initial value of a controller state element (``theta_hat_2`` -> theta_hat[2])."""
    spec = design.spec
    group = design.symbols.element(name.replace("_dev", "")).group
    if group in GENERATOR or group == "t":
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


def _realizable_estimates(design: Design) -> list[tuple[str, ca.SX]]:
    """(name, expanded SX) of each estimate element the controller can compute (no unknowns)."""
    out = []
    for claim in design.estimates:
        expr = design.expand(claim.estimate)
        roles = {design.symbols.element(v.name()).role for v in ca.symvar(expr) if design.symbols.has_element(v.name())}
        if roles & {Role.UNKNOWN_PARAMETER, Role.UNMEASURED}:
            continue  # an error signal (an estimate error of Ch. 3): analysis only
        n = expr.numel()
        out += [(claim.label if n == 1 else f"{claim.label}[{i + 1}]", expr[i]) for i in range(n)]
    return out


def _r1_only_in_e1(design: Design, x1: ca.SX, y_unit: ca.SX) -> bool:
    """Does the law of a velocity reference meet r1 only through e1 = x1 - r1 (then r1 may be held in counts)?

    The rotor's laws do; a plant nonlinear in the position (the pendulum's ``cos(r1)`` in beta)
    needs r1 itself, which then stays a state of the Function.
    """
    r1 = design.symbols.element("r1").sx
    field = dict(design.field)
    names = [s.name for s in design.symbols.elements() if s.role is Role.CONTROLLER_STATE and s.name != "r1"]
    exprs = [design.expand(design.definition("u").placeholder)] + [design.expand(field[n]) for n in names]
    exprs += [e for _, e in _realizable_estimates(design)]
    exprs += [design.expand(d.placeholder) for d in design.definitions if d.kind == "beta"]
    return not ca.depends_on(ca.substitute([ca.vertcat(*exprs)], [x1], [y_unit + r1])[0], r1)


def build_step(design: Design, exogenous: Sequence[ca.SX] = ()) -> Step:
    """The named CasADi Function ``<prefix>_law: (y, xc) -> (u, u_sat, dxc, est, beta, dr1, xc_lo, xc_hi)``.

    ``dxc = T * f(xc, y)`` is the Euler increment; the caller adds it with compensated
    (Kahan) summation, clamps to ``[xc_lo, xc_hi]`` and flushes tiny states (:class:`Controller`
    and the generated C do the same, operation for operation).

    ``y`` is in encoder counts: the position error e1 when r1 is tracked in integer counts
    (a velocity reference), else the position (a vector for several positions). The
    position enters the law as ``y / counts_per_unit`` and the command leaves as
    ``u / u_per_dac`` DAC counts, saturated at ``dac_max``. Every parameter is replaced by
    its number and every exact constant rounded, here, once.

    ``exogenous``: symbols the laws may still depend on, a third input ``w`` of the Function (the
    certificate's step with the reference values as inputs, ``design.switched({"r1": w1, ...})``);
    the C API has none.

    Raises
    ------
    SpecError
        If the spec has no [target].
    """
    spec = design.spec
    if spec.target is None:
        raise SpecError("codegen needs a [target] table (rate_hz, u_max, ...)", spec.source, "target")
    target = spec.target
    dt = 1.0 / target.rate_hz
    x1 = design.symbols["x1"]
    ny = int(x1.numel())
    field = dict(design.field)
    cpu = target.counts_per_position_unit
    per_count = 1.0 / cpu  # rounded once; counts (1.0) multiply exactly
    y = ca.SX.sym("y", ny)
    y_unit = y if cpu == 1.0 else y * per_count
    velocity = spec.reference.velocity
    r1_tracked = velocity and _r1_only_in_e1(design, x1, y_unit)
    states = [
        s.name
        for s in design.symbols.elements()
        if (s.role is Role.CONTROLLER_STATE or s.name == "t") and not (r1_tracked and s.name == "r1")
    ]
    if r1_tracked:
        r1 = design.symbols.element("r1").sx
        subs_from, subs_to = [x1], [y_unit + r1]
    else:
        subs_from, subs_to = [x1], [y_unit]
    u = design.expand(design.definition("u").placeholder)
    rates = ca.vertcat(*[design.expand(field[n]) for n in states])
    estimates = _realizable_estimates(design)
    est = ca.vertcat(*[e for _, e in estimates]) if estimates else ca.SX.zeros(0, 1)
    betas = [d for d in design.definitions if d.kind == "beta"]
    beta = ca.vertcat(*[design.expand(d.placeholder) for d in betas]) if betas else ca.SX.zeros(0, 1)
    # r2 / rate, not T * r2: 1/1000 is inexact in float, and T * 30000 would put r1 ahead of r2
    # by 1.4e-6 counts a sample, a ramp that the adaptation integrates into drift.
    dr1 = ca.SX(0)
    if r1_tracked:
        r2_counts = design.expand(field["r1"]) if cpu == 1.0 else design.expand(field["r1"]) * cpu
        dr1 = r2_counts / target.rate_hz
    outs = [u, rates, est, beta, dr1]
    outs = ca.substitute(outs, subs_from, subs_to)
    params = [s.sx for s in design.symbols.elements() if s.role is Role.KNOWN_PARAMETER]
    values = [design.values[s.name] for s in design.symbols.elements() if s.role is Role.KNOWN_PARAMETER]
    outs = ca.substitute(outs, params, [ca.SX(v) for v in values])
    outs = [numeric(o) for o in outs]
    state_sx = [design.symbols.element(n).sx for n in states]
    r2_offset = 0.0
    if velocity:
        # The velocity reference is held as its deviation r2 - Omega, which decays to 0 with
        # full relative precision; r2 itself would stall short of Omega in float (ulp 2e-3).
        r2_offset = float(spec.reference.setpoint)
        r2_dev = ca.SX.sym("r2_dev")
        outs = ca.substitute(outs, [state_sx[states.index("r2")]], [r2_offset + r2_dev])
        state_sx[states.index("r2")] = r2_dev
        states[states.index("r2")] = "r2_dev"
    xc = ca.vertcat(*state_sx)
    u, rates, est, beta, dr1 = outs
    w = ca.vertcat(*exogenous) if exogenous else None
    allowed = {w[i].name() for i in range(w.numel())} if w is not None else set()
    leftover = (
        {v.name() for v in ca.symvar(ca.vertcat(*outs))} - {y[i].name() for i in range(ny)} - set(states) - allowed
    )
    if leftover:
        raise SpecError(f"the discrete step still depends on {sorted(leftover)}", spec.source)
    lo = [-BIG] * len(states)
    hi = [BIG] * len(states)
    box = spec.design.get("projection")
    if box is not None:  # a design without I&I terms (procedure axes' filtered states) clips theta_hat itself
        u, est = _projection(box, states, state_sx, u, beta if beta.numel() else ca.SX.zeros(len(box)), lo, hi)
    u_per_dac = target.u_per_dac_count
    if u_per_dac != 1.0:
        u = u * (1.0 / u_per_dac)  # to DAC counts
    u_max = float(target.dac_max)
    u_sat = ca.fmin(ca.fmax(u, float(target.dac_min)), u_max)
    dxc = dt * rates
    xc_lo, xc_hi = ca.vertcat(*lo), ca.vertcat(*hi)
    name = f"{spec.name}_law"
    args, arg_names = ([y, xc], list(INPUTS)) if w is None else ([y, xc, w], [*INPUTS, "w"])
    fun = ca.Function(name, args, [u, u_sat, dxc, est, beta, dr1, xc_lo, xc_hi], arg_names, list(OUTPUTS))
    graph = fun
    fun = share_exp(fun)  # tanh and ln cosh of one argument: one expm1 (the twin evaluates this Function too)
    est_names = tuple(n for n, _ in estimates)
    x0 = tuple(initial_value(design, n) - (r2_offset if n == "r2_dev" else 0.0) for n in states)
    x1_0 = spec.initial["x1"]
    x1_0 = x1_0 if isinstance(x1_0, tuple) else (x1_0,)
    position0 = tuple(math.floor(v * cpu) for v in x1_0)
    nu = int(u.numel())
    if ny == 1 and nu != 1:
        # the C step would take it (u[<P>_NU]); the one-position conveniences (Controller.step(int), the
        # scalar FMU and python-control signals, certify) return one command, so it stays refused
        raise SpecError(f"one measured position with {nu} commands: a one-position design has one command",
                        spec.source)  # fmt: skip
    return Step(
        spec.name, fun, tuple(states), x0, est_names, dt, u_max, position0, r1_tracked, r2_offset, cpu, u_per_dac,
        box is not None, domain_counts(design.domain, cpu), None if nu == ny else nu,
        None if target.symmetric else float(target.dac_min), graph,
    )  # fmt: skip


def _projection(box: Sequence[tuple[float, float]], states: list[str], state_sx: list[ca.SX], u: ca.SX,
                beta: ca.SX, lo: list, hi: list) -> tuple[ca.SX, ca.SX]:  # fmt: skip
    """The law with each estimate clipped to its box, and the states' clamps that keep it there (``lo``, ``hi``).

    Projection (beyond the report): the law uses Theta_i = clip(theta_hat_i + beta_i, lo_i, hi_i), and
    theta_hat_i is clamped after its Euler step to keep theta_hat_i + beta_i (this sample's beta) in the box:
    no wind-up while the actuator saturates. Returns the command and the estimates in use."""
    idx = [states.index(f"theta_hat_{i + 1}") for i in range(len(box))]
    clipped = [
        ca.fmin(ca.fmax(state_sx[j] + beta[i], b_lo), b_hi)
        for i, (j, (b_lo, b_hi)) in enumerate(zip(idx, box, strict=True))
    ]
    u = ca.substitute([u], [state_sx[j] for j in idx], [c - beta[i] for i, c in enumerate(clipped)])[0]
    for i, (j, (b_lo, b_hi)) in enumerate(zip(idx, box, strict=True)):
        lo[j], hi[j] = b_lo - beta[i], b_hi - beta[i]
    return u, ca.vertcat(*clipped)


#: A domain's missing end, in counts: beyond any position a run reaches, within int64 without warnings.
NO_END = 2**62


def domain_counts(domain: tuple[float | None, float | None] | None, cpu: float) -> tuple[int, int] | None:
    """The whole counts p with lo < p / cpu < hi (open interval of x1), as the inclusive (LO, HI)."""
    if domain is None:
        return None
    lo, hi = domain
    first = -NO_END if lo is None else math.floor(lo * cpu) + 1
    last = NO_END if hi is None else math.ceil(hi * cpu) - 1
    return first, last


def integrate(
    xc: list[float], comp: list[float], dxc: list[float], lo: list[float] | None, hi: list[float] | None
) -> tuple[list[float], list[float]]:
    """x + dx by compensated (Kahan) summation, clamped to [lo, hi] (None: no clamp), tiny values flushed to 0.

    The generated C performs exactly these operations in this order. Kahan summation keeps
    increments far below one ulp of a state (T * theta_hat_dot against theta_hat) from being
    rounded away, which in float made the estimates drift.
    """
    xn, cn = [], []
    n = len(xc)
    for x, c, d, a, b in zip(xc, comp, dxc, lo if lo is not None else [None] * n, hi if hi is not None else [None] * n,
                             strict=True):  # fmt: skip
        y = float(d) - c
        t = x + y
        c = (t - x) - y
        if a is not None and t < a:
            t, c = float(a), 0.0
        elif b is not None and t > b:
            t, c = float(b), 0.0
        if -FLUSH < t < FLUSH:
            t, c = 0.0, 0.0
        xn.append(t)
        cn.append(c)
    return xn, cn


class Counting(Protocol):
    """What :func:`read_counters` keeps of a controller twin (the C wrapper's counter state)."""

    position: list[int]
    last_counts: list[int]
    started: bool
    fault: bool
    counter_mask: int


def read_counters(ctl: Counting, step: Step, counts: int | Sequence[int]) -> bool:
    """One sample's counters into ``ctl.position`` as the C wrapper does; True when ``counts`` is one number.

    Once started, each counter's change since the last sample, wrapped at the counter's width
    (``counter_mask``: a 16- or 32-bit hardware counter), is added to its position; a position
    outside the step's domain (a measured input gain's, where u = v / h(x1) is not defined)
    latches the fault (command 0, as the C)."""
    one = isinstance(counts, (int, np.integer))
    raw = [int(counts)] if one else [int(c) for c in counts]
    if ctl.started:
        mask = ctl.counter_mask
        for i, c in enumerate(raw):
            d = (c - ctl.last_counts[i]) & mask
            ctl.position[i] += d - (mask + 1) if d > mask >> 1 else d
    ctl.started = True
    ctl.last_counts = raw
    if step.domain is not None and not step.domain[0] <= ctl.position[0] <= step.domain[1]:
        ctl.fault = True
    return one


@dataclass
class Controller:
    """The embedded step in Python, integer arithmetic included: the C wrapper's twin.

    Positions, counters and commands are lists of ``step.ny`` entries; :meth:`step` takes and
    returns a plain number when there is one position.
    """

    step_: Step
    xc: list[float]
    comp: list[float] = field(default_factory=list)  # Kahan compensation of each state
    position: list[int] = field(default_factory=list)
    last_counts: list[int] = field(default_factory=list)
    started: bool = False
    r1_int: int = 0
    r1_frac: float = 0.0
    fault: bool = False
    counter_mask: int = 0xFFFFFFFF  # 0xFFFF for a 16-bit counter
    u: list[float] = field(default_factory=list)
    est: tuple[float, ...] = ()
    beta: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        ny = self.step_.ny
        if not self.comp:
            self.comp = [0.0] * len(self.xc)
        if isinstance(self.position, int):
            self.position = [self.position]
        if isinstance(self.last_counts, int):
            self.last_counts = [self.last_counts]
        self.position = list(self.position) or list(self.step_.position0)
        self.last_counts = list(self.last_counts) or [0] * ny
        self.u = list(self.u) or [0.0] * self.step_.nu

    @classmethod
    def start(cls, step: Step) -> Controller:
        return cls(step, list(step.x0), position=list(step.position0))

    def step(self, counts: int | Sequence[int]) -> float | list[float]:
        """One sample: unwrap the hardware counters, form e1 in integers, evaluate, Euler update."""
        s = self.step_
        one = read_counters(self, s, counts)
        if s.r1_tracked:
            y = [float(self.position[0] - self.r1_int) - self.r1_frac]
        else:
            y = [float(p) for p in self.position]
        out = self._evaluate(y)
        return out[0] if one else out

    def _evaluate(self, y: list[float]) -> list[float]:
        s = self.step_
        u, u_sat, dxc, est, beta, dr1, lo, hi = s.function(y, self.xc)
        self.u = [float(v) for v in np.asarray(u).ravel()]
        self.est = tuple(float(v) for v in np.asarray(est).ravel())
        self.beta = tuple(float(v) for v in np.asarray(beta).ravel())
        if s.clamped:
            lo_, hi_ = np.asarray(lo).ravel().tolist(), np.asarray(hi).ravel().tolist()
        else:  # no projection: the generated C keeps no bounds and clamps nothing
            lo_ = hi_ = None
        xn, cn = integrate(self.xc, self.comp, np.asarray(dxc).ravel(), lo_, hi_)
        if self.fault or not all(math.isfinite(v) for v in [*self.u, *xn, float(dr1)]):
            self.fault = True
            return [0.0] * s.nu
        self.xc, self.comp = xn, cn
        if s.r1_tracked:
            frac = self.r1_frac + float(dr1)
            k = math.floor(frac)
            self.r1_int += k
            self.r1_frac = frac - k
        return [float(v) for v in np.asarray(u_sat).ravel()]

    def step_real(self, x1: float | Sequence[float]) -> float | list[float]:
        """One sample from an unquantised position in counts (reference runs without an encoder)."""
        one = isinstance(x1, (int, float))
        xs = [float(x1)] if one else [float(v) for v in x1]
        if self.step_.domain is not None and not self.step_.domain[0] <= xs[0] <= self.step_.domain[1]:
            self.fault = True
        y = [xs[0] - (self.r1_int + self.r1_frac)] if self.step_.r1_tracked else xs
        out = self._evaluate(y)
        return out[0] if one else out

    def reference(self) -> tuple[float, float]:
        """(r1, r2) for logging, r1 as a float in counts."""
        names = self.step_.state_names
        r2 = self.step_.r2_offset + self.xc[names.index("r2_dev")] if "r2_dev" in names else 0.0
        return float(self.r1_int) + self.r1_frac, r2
