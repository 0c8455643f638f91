"""The symbolic design: named CasADi definitions, the closed-loop field and the proof claims."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import casadi as ca
import sympy as sp

from ..core import DesignError, Role, SpecError, SymbolTable, element_names, numeric, parse_casadi, symbol, to_sympy1
from ..core import sympy_to_casadi as to_casadi
from ..spec import Spec, Unknown, true_value

#: Kinds of definitions that are laws: printed by derive, overridable in [laws].
LAW_KINDS = ("signal", "gain", "filter", "beta", "update", "control")
#: Kinds the realizable check requires to be free of unmeasured signals.
REALIZABLE_KINDS = ("gain", "filter", "beta", "update", "control", "switch")


@dataclass(frozen=True, eq=False)
class Definition:
    """One named quantity: ``name := expr``, where expr may use earlier names' placeholders."""

    name: str
    kind: str
    expr: ca.SX
    placeholder: ca.SX
    doc: str = ""

    @property
    def size(self) -> int | None:
        """None for a scalar, else the vector length."""
        return None if not self.is_vector else self.expr.numel()

    @property
    def is_vector(self) -> bool:
        return self.placeholder.numel() > 1 or self.placeholder[0].name().endswith("[1]")


@dataclass(frozen=True, eq=False)
class EstimateClaim:
    """``d/dt estimate == needed`` along the closed loop: what the Lyapunov argument requires.

    ``truth`` is the value the estimate stands for, in the unknown parameters (``c/b``), or None
    for an error signal that should vanish (Ch. 3's filtered W estimate error); ``meaning`` names it for
    legends and reports.
    """

    label: str
    estimate: ca.SX
    needed: ca.SX
    source: str  # the report equation it stands for
    truth: ca.SX | None = None
    meaning: str = ""

    @property
    def shown(self) -> str:
        """What a legend calls the estimate: its meaning, else its label."""
        return self.meaning or self.label


@dataclass(frozen=True, eq=False)
class Decay:
    """A vanishing signal: ``d/dt signal == -rate * signal`` along the closed loop."""

    label: str
    signal: ca.SX
    rate: ca.SX


@dataclass(frozen=True, eq=False)
class Lyapunov:
    """V, the claimed closed form of V-dot, and the decaying perturbation terms, if any.

    The identity checked is ``dV/dt == claimed + perturbation``, with every ``Decay``
    shown to vanish exponentially (so that the perturbation does too).
    """

    V: ca.SX
    claimed: ca.SX
    perturbation: ca.SX
    decays: tuple[Decay, ...]
    V_text: str
    claimed_text: str
    leakage: ca.SX = field(default_factory=lambda: ca.SX(0))  # the part of claimed a robust term adds: not signed


@dataclass(frozen=True, eq=False)
class Robust:
    r"""A robust modification of the update laws (beyond the report), for the ``lyapunov_bound`` check.

    ``kind`` is ``sigma`` (leakage: :math:`\tfrac{d}{dt}(\hat\theta_i + \beta_i) = N_i - \sigma
    (\hat\theta_i + \beta_i - \theta_{0,i})`) or ``dead_zone`` (:math:`\dot{\hat\theta} = 0` while
    :math:`|e_1| \le W`, through the switch definition ``switch``). ``weights`` are the
    :math:`w_i` of V's parameter part :math:`\tfrac12 \sum_i w_i \tilde\theta_i^2`; ``true`` the
    :math:`\theta^*_i` in the unknowns.
    """

    kind: str
    estimates: tuple[ca.SX, ...]
    tildes: tuple[ca.SX, ...]
    true: tuple[ca.SX, ...]
    weights: tuple[ca.SX, ...]
    updates: tuple[str, ...]
    betas: tuple[str, ...]
    sigma: ca.SX | None = None
    theta_0: ca.SX | None = None
    switch: str | None = None
    clip: str | None = None
    width: ca.SX | None = None
    edge: ca.SX | None = None
    signal: ca.SX | None = None
    width_text: str = ""

    def leak(self, i: int) -> ca.SX:
        """The leakage of estimate i in its derivative (0 for a dead zone)."""
        if self.kind != "sigma":
            return ca.SX(0)
        return -self.sigma * (self.estimates[i] - self.theta_0[i])

    @property
    def leakage(self) -> ca.SX:
        r"""What the leakage adds to V-dot.

        :math:`-\sigma \sum_i w_i \tilde\theta_i (\hat\theta_i + \beta_i - \theta_{0,i})`.
        """
        return sum((self.weights[i] * self.tildes[i] * self.leak(i) for i in range(len(self.tildes))), ca.SX(0))

    @property
    def claimed_text(self) -> str:
        """The leakage in V-dot, as text to append to the claimed form."""
        if self.kind != "sigma":
            return ""
        return " - sigma sum_i w_i e_i (theta_hat_i + beta_i - theta_0_i), e_i = theta_hat_i + beta_i - theta*_i"


def claims_with(
    rob: Robust | None,
    V: ca.SX,
    V_text: str,
    claimed: ca.SX,
    claimed_text: str,
    refs: str,
    weights_text: str,
    estimates: list[tuple[str, ca.SX, ca.SX, str, ca.SX, str]],
) -> tuple[Lyapunov, tuple[EstimateClaim, ...]]:
    """The Lyapunov and estimate claims of a design, with what a robust modification adds to them.

    ``estimates`` holds (label, estimate, needed derivative, report equations, truth, meaning) per
    estimate; with
    a sigma-modification each needed derivative gains its leakage and V-dot the sum of them.
    """
    leakage = rob.leakage if rob is not None else ca.SX(0)
    suffix = f"{rob.claimed_text}, w_i = {weights_text}" if rob is not None and rob.claimed_text else ""
    lyap = Lyapunov(
        V=V,
        claimed=claimed + leakage,
        perturbation=ca.SX(0),
        decays=(),
        V_text=V_text,
        claimed_text=f"{claimed_text}{suffix}   ({refs})",
        leakage=leakage,
    )
    leaky = rob is not None and rob.kind == "sigma"
    claims = tuple(
        EstimateClaim(
            label,
            est,
            needed + (rob.leak(i) if rob is not None else 0),
            src + (" with leakage" if leaky else ""),
            truth,
            meaning,
        )
        for i, (label, est, needed, src, truth, meaning) in enumerate(estimates)
    )
    return lyap, claims


@dataclass(frozen=True, eq=False)
class NegSquare:
    """The term ``-coef * |vec|^2``; nonpositive when coef > 0 over the known bounds."""

    coef: ca.SX
    vec: ca.SX
    label: str = "s"


@dataclass(frozen=True, eq=False)
class QuadForm:
    """The term ``-xi^T (A kron I_n) xi`` with xi = blocks stacked; A must be positive definite."""

    A: tuple[tuple[ca.SX, ...], ...]
    blocks: tuple[ca.SX, ...]
    schur_label: str


@dataclass(frozen=True, eq=False)
class Sector:
    """The term ``-gain * s * (g(A) + g(B))`` with ``A + B == slope * s``; g is tanh unless given.

    Nonpositive for gain >= 0 and slope > 0: for tanh since tanh A + tanh B =
    sinh(A+B)/(cosh A cosh B) and s sinh(slope s) >= 0; for a given ``g`` (an expression in the
    symbol ``var``) when g is odd and non-decreasing, so that g(A) + g(B) = g(A) - g(-B) has the
    sign of A + B.
    """

    gain: ca.SX
    s: ca.SX
    A: ca.SX
    B: ca.SX
    slope: ca.SX
    g: ca.SX | None = None
    var: ca.SX | None = None


SignTerm = NegSquare | QuadForm | Sector


def robust_constraints(spec: Spec) -> tuple[Constraint, ...]:
    """The discretisation condition of a sigma-modification: sigma T < 0.5 at the target's rate.

    Forward Euler multiplies theta_hat by 1 - sigma T each step; below 0.5 it stays well away
    from the sign flip at 1 (a constant sigma, unlike an |s|-scaled leakage, cannot grow past it).
    """
    cfg = spec.design.get("robust")
    if cfg is None or cfg["kind"] != "sigma" or spec.target is None:
        return ()
    sigma, rate = cfg["sigma"], spec.target.rate_hz
    return (
        Constraint(
            "Euler leakage",
            "sigma * T < 0.5 (forward Euler factor 1 - sigma T stays positive)",
            sigma / rate < 0.5,
            f"sigma = {sigma:g}, T = {1.0 / rate:g}, sigma T = {sigma / rate:g}",
            "design.robust.sigma, target.rate_hz",
        ),
    )


@dataclass(frozen=True)
class Constraint:
    """One of the report's parameter conditions, evaluated on the spec's numbers."""

    label: str
    text: str
    holds: bool
    values: str
    keys: str = "design"  # the spec keys the inequality is made of
    invalid_spec: bool = True  # violated: the spec's numbers are invalid (exit 2); False: the design fails (exit 1)


@dataclass(frozen=True, eq=False)
class Design:
    """A complete symbolic design, ready for verification, printing and code generation."""

    spec: Spec
    symbols: SymbolTable
    definitions: tuple[Definition, ...]
    field: tuple[tuple[str, ca.SX], ...]
    states: tuple[tuple[str, str], ...]
    lyapunov: Lyapunov
    estimates: tuple[EstimateClaim, ...]
    certificate: tuple[SignTerm, ...]
    constraints: tuple[Constraint, ...]
    values: Mapping[str, float]
    bounds: Mapping[str, tuple[float | None, float | None]]
    notes: tuple[str, ...]
    overridden: frozenset[str]
    _expansions: Mapping[str, ca.SX] = field(repr=False)
    robust: Robust | None = None
    monitors: tuple[tuple[str, ca.SX], ...] = ()  # error signals a run logs and plots (Ch. 3's W estimate error)
    #: (lo, hi): the open interval of x1 the law holds on (a measured input gain h(x1) non-zero), None: no end
    domain: tuple[float | None, float | None] | None = None

    def numeric(self, expr: ca.SX, unknowns: Mapping[str, ca.SX | float] | None = None) -> ca.SX:
        """``expr`` in numbers: known parameters by their values, unknowns by ``unknowns`` (default: the
        spec's true values), exact constants rounded once.

        Parameters
        ----------
        expr : casadi.SX
            An expression in the design's symbols (placeholders are expanded first).
        unknowns : mapping, optional
            A value or an SX (of other symbols, e.g. a sampled plant's parameters) per unknown name.

        Raises
        ------
        SpecError
            When an unknown's value is needed and the spec gives none.
        """
        syms, vals = [], []
        for s in self.symbols.elements():
            if s.role is Role.KNOWN_PARAMETER:
                syms.append(s.sx)
                vals.append(ca.SX(self.values[s.name]))
            elif s.role is Role.UNKNOWN_PARAMETER:
                syms.append(s.sx)
                given = unknowns is not None and s.name in unknowns
                value = unknowns[s.name] if given else true_value(self.spec, s.name)
                vals.append(ca.SX(value))
        return numeric(ca.substitute([self.expand(ca.SX(expr))], syms, vals)[0])

    def switched(self, values: Mapping[str, float | ca.SX]) -> Design:
        """The design with each named switch definition replaced by a value (one branch of it).

        The proofs of a dead-zone design run on ``switched({"adapt": 1, "e1_dz": e1_edge})``: the
        laws outside the dead zone, exactly as the controller runs them there. A value may use
        earlier definitions' placeholders.
        """
        expansions: dict[str, ca.SX] = {}
        phs: list[ca.SX] = []
        vals: list[ca.SX] = []
        for d in self.definitions:  # already in dependency order
            expr = ca.SX(values[d.name]) if d.name in values else d.expr
            expansions[d.name] = ca.substitute([expr], phs, vals)[0] if phs else expr
            phs.append(d.placeholder)
            vals.append(expansions[d.name])
        return replace(self, _expansions=MappingProxyType(expansions))

    def require_constraints(self) -> None:
        """Raise a SpecError naming the first of the report's conditions the numbers violate."""
        for c in self.constraints:
            if not c.holds and c.invalid_spec:
                raise SpecError(f"constraint {c.label} violated: {c.text} with {c.values}", self.spec.source, c.keys)

    @property
    def adapted_states(self) -> tuple[str, ...]:
        """The states an update law drives (the estimates' own states: theta_hat, and phi_hat in Ch. 3), in order."""
        return tuple(s for s, law in self.states if self.definition(law).kind == "update")

    def definition(self, name: str) -> Definition:
        for d in self.definitions:
            if d.name == name:
                return d
        raise KeyError(name)

    def laws(self) -> list[Definition]:
        """The definitions derive prints and [laws] may override, in dependency order."""
        return [d for d in self.definitions if d.kind in LAW_KINDS]

    def expand(self, expr: ca.SX) -> ca.SX:
        """Replace every placeholder in ``expr`` by its definition in base symbols."""
        if not self._expansions:
            return expr
        phs, vals = [], []
        for d in self.definitions:
            phs.append(d.placeholder)
            vals.append(self._expansions[d.name])
        return ca.substitute([expr], phs, vals)[0]

    def expanded(self, name: str) -> ca.SX:
        return self._expansions[name]

    def owner(self, element: str) -> str | None:
        """The definition a placeholder element belongs to, if any."""
        for d in self.definitions:
            if element in element_names(d.name, d.size):
                return d.name
        return None


class DesignBuilder:
    """Builds a Design step by step: symbols, definitions, the closed-loop field, claims."""

    def __init__(self, spec: Spec):
        self.spec = spec
        self.symbols = SymbolTable()
        self._defs: dict[str, Definition] = {}
        self._owner: dict[str, str] = {}
        self._field: dict[str, ca.SX] = {}
        self._states: list[tuple[str, str]] = []
        self._dcache: dict[str, ca.SX] = {}
        self.values: dict[str, float] = {}
        self.bounds: dict[str, tuple[float | None, float | None]] = {}
        self.notes: list[str] = []
        self.derivative_of: dict[str, str] = {}  # a defined signal -> the name of its time derivative (r1 -> r2)

    # symbols -----------------------------------------------------------------
    def signal(self, name: str, role: Role, n: int | None = None) -> ca.SX:
        return self.symbols.add(name, role, n)

    def known(self, name: str, value: float | tuple[float, ...]) -> ca.SX:
        """A known parameter with its numeric value (scalar or vector)."""
        if isinstance(value, tuple):
            sx = self.symbols.add(name, Role.KNOWN_PARAMETER, len(value))
            for el, v in zip(element_names(name, len(value)), value, strict=True):
                self.values[el] = float(v)
        else:
            sx = self.symbols.add(name, Role.KNOWN_PARAMETER)
            self.values[name] = float(value)
        return sx

    def unknown(self, name: str, info: Unknown) -> ca.SX:
        sx = self.symbols.add(name, Role.UNKNOWN_PARAMETER)
        self.bounds[name] = (info.lower, info.upper)
        return sx

    def state(self, name: str, n: int | None = None) -> ca.SX:
        return self.symbols.add(name, Role.CONTROLLER_STATE, n)

    # definitions ---------------------------------------------------------------
    def define(self, name: str, kind: str, expr: ca.SX, doc: str = "", vector: bool = False) -> ca.SX:
        """Add ``name := expr`` and return its placeholder (used by later definitions)."""
        if name in self._defs or name in self.symbols:
            raise ValueError(f"name {name!r} defined twice")
        # dense: a structurally zero entry (the derivative of a constant) cannot be substituted for
        # the placeholder, whose one entry is a symbol; densified, it is an explicit 0
        expr = ca.densify(ca.SX(expr))
        n = expr.numel() if (vector or expr.numel() > 1) else None
        ph = ca.vertcat(*[ca.SX.sym(el) for el in element_names(name, n)])
        for el in element_names(name, n):
            self._owner[el] = name
        self._defs[name] = Definition(name, kind, expr, ph, doc)
        return ph

    def has(self, name: str) -> bool:
        return name in self._defs

    def field_names(self) -> set[str]:
        return set(self._field)

    def field_of(self, element: str) -> ca.SX:
        return self._field[element]

    def placeholder(self, name: str) -> ca.SX:
        return self._defs[name].placeholder

    def dynamics(self, state: str, derivative: ca.SX, law: str | None = None) -> None:
        """Register ``d/dt state = derivative`` (elementwise for vectors)."""
        sx = self.symbols[state] if state in self.symbols else None
        if sx is None:
            raise ValueError(f"unknown state {state!r}")
        derivative = ca.SX(derivative)
        self._dcache.clear()  # cached derivatives may have used the old field
        n = None if state not in self.symbols.vectors else sx.numel()
        for i, el in enumerate(element_names(state, n)):
            self._field[el] = derivative[i]
        if law is not None:
            self._states.append((state, law))

    def table(self) -> dict[str, ca.SX]:
        """Everything a law may refer to: symbols and defined names."""
        table = self.symbols.groups()
        table.update({n: d.placeholder for n, d in self._defs.items()})
        return table

    def vectors(self) -> frozenset[str]:
        return self.symbols.vectors | {n for n, d in self._defs.items() if d.is_vector}

    def D(self, expr: ca.SX) -> ca.SX:
        """Time derivative along the closed loop, kept in terms of named placeholders.

        ``D(e) = sum_v (d e / d v) * D(v)`` over the symbols and placeholders of ``e``,
        where ``D(v)`` is the field for states and ``D(definition)`` for placeholders.
        """
        expr = ca.SX(expr)
        out = ca.SX.zeros(expr.shape)
        for v in ca.symvar(expr):
            name = v.name()
            if name in self._field:
                dv = self._field[name]
            elif name in self._owner:
                dv = self._d_placeholder(name)
            else:
                continue
            out += ca.jacobian(expr, v) * dv
        return out

    def _d_placeholder(self, element: str) -> ca.SX:
        if element not in self._dcache:
            self._dcache[element] = self.D(self._element_expr(element))
        return self._dcache[element]

    def expand(self, expr: ca.SX, keep: tuple[str, ...] = ()) -> ca.SX:
        """Substitute definitions into ``expr`` until only symbols and ``keep`` names remain."""
        expr = ca.SX(expr)
        for _ in range(len(self._defs) + 1):
            phs = [v for v in ca.symvar(expr) if v.name() in self._owner and self._owner[v.name()] not in keep]
            if not phs:
                return expr
            vals = [self._element_expr(v.name()) for v in phs]
            expr = ca.substitute([expr], phs, vals)[0]
        raise ValueError("definitions refer to each other in a cycle")

    def _element_expr(self, element: str) -> ca.SX:
        d = self._defs[self._owner[element]]
        return d.expr[element_names(d.name, d.size).index(element)]

    def parse(self, text: str, context: str) -> ca.SX:
        return parse_casadi(text, self.table(), context, self.vectors())

    # robust modifications (beyond the report) -------------------------------------
    def robust(
        self,
        theta_hat: list[ca.SX],
        betas: list[ca.SX],
        true: tuple[ca.SX, ...],
        weights: list[ca.SX],
        tildes: list[ca.SX],
        e1: ca.SX,
        origin: ca.SX,
    ) -> Robust | None:
        """Apply the spec's ``[design] robust`` to the update laws ``theta_hat_<i>_dot``; None without one.

        ``sigma``: ``theta_hat_i_dot = (velocity-free law) - sigma (theta_hat_i + beta_i - theta_0_i)``,
        leakage on the estimate in use (computable: beta is measured). ``dead_zone``: the switch
        ``adapt = 1 if |e1| > width else 0`` multiplies every update law and each beta is taken
        minus its value at ``e1_dz = clip(e1, -width, width)``, so that the estimate in use, not
        only theta_hat, stops inside the zone. The switch is on the measured position error
        ``e1 = x1 - origin``, since a switch on s would need the velocity.

        Raises
        ------
        SpecError
            For ``width_counts`` without a [target] to convert the counts.
        """
        cfg = self.spec.design.get("robust")
        if cfg is None:
            return None
        n = len(theta_hat)
        laws = dict(self._states)  # each state's update law, as the class registered it
        names = tuple(laws[th.name()] for th in theta_hat)
        common = {
            "estimates": tuple(theta_hat[i] + betas[i] for i in range(n)),
            "tildes": tuple(tildes),
            "true": tuple(true),
            "weights": tuple(weights),
            "updates": names,
            "betas": tuple(self._owner[ca.SX(b).name()] for b in betas),
        }
        if cfg["kind"] == "sigma":
            sigma = self.known("sigma", cfg["sigma"])
            theta_0 = self.known("theta_0", tuple(cfg["theta_0"]))
            rob = Robust("sigma", sigma=sigma, theta_0=theta_0, **common)
            for i, name in enumerate(names):
                d = self._defs[name]
                doc = d.doc + "; sigma-modification: leakage toward theta_0 (beyond the report)"
                self._defs[name] = Definition(name, d.kind, d.expr + rob.leak(i), d.placeholder, doc)
            theta_0_text = ", ".join(f"{v:g}" for v in cfg["theta_0"])
            what = f"sigma = {cfg['sigma']:g}, theta_0 = [{theta_0_text}]"
            self.notes.append(f"robust: sigma-modification (beyond the report), {what}")
            return rob
        if "width_counts" in cfg:
            if self.spec.target is None:
                raise SpecError("width_counts needs [target] to convert counts", self.spec.source, "design.robust")
            value = cfg["width_counts"] / self.spec.target.counts_per_position_unit
            text = f"{cfg['width_counts']:g} counts"
            if self.spec.target.position_unit != "counts":
                text += f" = {value:.6g} {self.spec.target.position_unit}"
        else:
            value = cfg["width"]
            text = f"{value:g}"
        width = self.known("width", value)
        edge = self.known("e1_edge", value)  # proofs only: e1_dz outside the zone, a constant (+-width)
        adapt = self.define(
            "adapt", "switch", ca.if_else(ca.fabs(e1) > width, 1, 0), "dead zone: 0 while |e1| <= width, else 1"
        )
        e1_dz = self.define("e1_dz", "switch", ca.fmin(ca.fmax(e1, -width), width), "e1 clipped to the dead zone")
        x1, c = symbol("x1"), ca.SX.sym("e1_const")
        keep = tuple(r for r in ("r1", "r2", "r3", "r4") if r in self._defs)  # an expression reference
        table = {el.name: el.sx for el in self.symbols.elements()}
        pretty = keep + tuple(n for n in ("e1", "zdot") if n in self._defs)  # for the printed law only
        table.update({r: self._defs[r].placeholder for r in pretty})
        table["e1_const"] = e1_dz
        # beta meets the position error as e1 (x1 without a reference) and through zdot
        src, dst = [e1], [c]
        if "zdot" in self._defs:
            zd = self._defs["zdot"]
            src.append(zd.placeholder)
            dst.append(ca.substitute([zd.expr], [e1], [c])[0])
        for i, name in enumerate(names):
            # beta_dz(e1) = beta(e1) - beta(clip(e1)) = integral of adapt * g de1: 0 inside the zone
            # (the same graph at the same number: exactly 0 in the step), and outside, where
            # clip(e1) = +-width is constant, d/dt(theta_hat + beta_dz) = N exactly.
            bname = common["betas"][i]
            bd = self._defs[bname]
            at_c = ca.substitute([bd.expr], src, dst)[0]
            at_edge = to_sympy1(self.expand(at_c, keep))
            if x1 in at_edge.free_symbols:
                raise DesignError(f"{self.spec.source}: {bname} meets x1 other than through e1 and zdot: no dead zone")
            d_edge = sp.S.Zero  # its time derivative with e1_const held constant, in SymPy (lncosh' = tanh)
            for v in at_edge.free_symbols:
                if v.name in self._field:
                    d_edge += sp.diff(at_edge, v) * to_sympy1(self.expand(self._field[v.name], pretty))
                elif v.name in self.derivative_of:  # a reference signal: its derivative is the next one
                    d_edge += sp.diff(at_edge, v) * symbol(self.derivative_of[v.name])
            doc = bd.doc + " minus its value at e1_dz (dead zone: 0 for |e1| <= width)"
            beta_dz = bd.expr - ca.substitute([at_c], [c], [e1_dz])[0]
            self._defs[bname] = Definition(bname, bd.kind, beta_dz, bd.placeholder, doc)
            d = self._defs[name]
            doc = d.doc + "; frozen in the dead zone |e1| <= width (beyond the report)"
            law = adapt * (d.expr + to_casadi(d_edge, table))
            self._defs[name] = Definition(name, d.kind, law, d.placeholder, doc)
        self.notes.append(
            f"robust: dead zone on the position error (beyond the report), width = {text}: adapt = 1 if |e1| > width "
            f"else 0 multiplies every update law and beta_i is taken minus its value at e1_dz = clip(e1, -width, "
            f"width), so the estimate in use is frozen for |e1| <= width (adapt and e1_dz are no laws of the spec "
            f"syntax)"
        )
        return Robust(
            "dead_zone", switch="adapt", clip="e1_dz", width=width, edge=edge, signal=e1, width_text=text, **common
        )

    # finishing -----------------------------------------------------------------
    def finish(
        self,
        lyapunov: Lyapunov,
        estimates: tuple[EstimateClaim, ...],
        certificate: tuple[SignTerm, ...],
        constraints: tuple[Constraint, ...],
        robust: Robust | None = None,
        monitors: tuple[tuple[str, ca.SX], ...] = (),
    ) -> Design:
        """Apply the spec's [laws] overrides, order the definitions and expand them."""
        overridden = self._apply_overrides()
        order = self._topological_order()
        expansions: dict[str, ca.SX] = {}
        phs: list[ca.SX] = []
        vals: list[ca.SX] = []
        for name in order:
            d = self._defs[name]
            expansions[name] = ca.substitute([d.expr], phs, vals)[0] if phs else d.expr
            phs.append(d.placeholder)
            vals.append(expansions[name])
        return Design(
            spec=self.spec,
            symbols=self.symbols,
            definitions=tuple(self._defs[n] for n in order),
            field=tuple(self._field.items()),
            states=tuple(self._states),
            lyapunov=lyapunov,
            estimates=estimates,
            certificate=certificate,
            constraints=constraints,
            values=MappingProxyType(dict(self.values)),
            bounds=MappingProxyType(dict(self.bounds)),
            notes=tuple(self.notes),
            overridden=frozenset(overridden),
            _expansions=MappingProxyType(expansions),
            robust=robust,
            monitors=monitors,
        )

    def _apply_overrides(self) -> set[str]:
        done = set()
        source = self.spec.source
        for name, text in self.spec.laws.items():
            key = f"laws.{name}"
            d = self._defs.get(name)
            if d is None or d.kind not in LAW_KINDS:
                names = ", ".join(n for n, dd in self._defs.items() if dd.kind in LAW_KINDS)
                raise SpecError(f"no law named {name!r}; laws: {names}", source, key)
            if d.is_vector != isinstance(text, tuple):
                want = f"an array of {d.size} expressions" if d.is_vector else "one expression string"
                raise SpecError(f"{name!r} needs {want}", source, key)
            texts = text if isinstance(text, tuple) else (text,)
            if d.is_vector and len(texts) != d.size:
                raise SpecError(f"{name!r} has {d.size} entries, got {len(texts)}", source, key)
            try:
                expr = ca.vertcat(*[self.parse(t, f"laws.{name}") for t in texts])
            except SpecError as exc:
                raise exc.located(source, key) from None
            self._defs[name] = Definition(name, d.kind, expr, d.placeholder, d.doc + " (from the spec's [laws])")
            done.add(name)
        return done

    def _topological_order(self) -> list[str]:
        deps = {
            n: {self._owner[v.name()] for v in ca.symvar(d.expr) if v.name() in self._owner}
            for n, d in self._defs.items()
        }
        order: list[str] = []
        state: dict[str, int] = {}

        def visit(n: str, path: list[str]) -> None:
            if state.get(n) == 2:
                return
            if state.get(n) == 1:
                cycle = " -> ".join(path[path.index(n) :] + [n])
                raise SpecError(f"the laws refer to each other in a cycle: {cycle}", self.spec.source, "laws")
            state[n] = 1
            for m in sorted(deps[n], key=list(self._defs).index):
                visit(m, path + [n])
            state[n] = 2
            order.append(n)

        for n in self._defs:
            visit(n, [])
        return order
