"""The classified plant planned onto a report procedure: its parameters, their bounds, or the problems."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import sympy as sp

from ...core import SpecError, to_text
from ...proof import interval
from ...spec import Unknown
from .classify import Plant, Term, classify_terms, eq_name, input_gains, sector_form
from .obstruction import AXIS_SECTOR, GAIN_CH4, INPUT, LINEAR_VELOCITY, SCALAR_VELOCITY, Problem
from .syntax import ast_text, sum_nodes

#: The procedures and the built-in class each one is carried out by.
PROCEDURES = {
    "scalar": "report Ch. 2: x2' = theta_1 f_1(x1) + ... + theta_(m+1) x2 + u, I&I split (class scalar)",
    "coupled": "report Ch. 3: filtered states for n coupled plants, x2' = theta U(x1) + phi W(x2) + u (class coupled)",
    "rotor_friction": (
        "report Ch. 4: x2' = -c x2 - f tanh(a x2) + b u divided by b, theta* = (c/b, f/b, 1/b) (class rotor_friction)"
    ),
    "axes": (
        "report Ch. 3's filtered states with Ch. 4's division by the gain, per axis: x2[i]' = -c_i x2[i] + sum_j "
        "kappa_ij rho_ij(x1) + b_i u[i], b_i of known sign, theta*_i = (c_i/b_i, kappa_ij/b_i, 1/b_i) on the "
        "filtered plant; relaxes report eq 3.1's unit gains; beyond the report, proved by the tool's own checks"
    ),
    "axes (direct)": (
        "report Ch. 4's division by the gain on every axis, no filtered states: x2[i]' = -c_i x2[i] - sum_k f_ik "
        "g_ik(x2[i]) + sum_j kappa_ij rho_ij(x1[i]) + b_i u[i], each g odd and non-decreasing (the sector step per "
        "axis), theta*_i = (c_i/b_i, f_ik/b_i, kappa_ij/b_i, 1/b_i); relaxes report eq 4.6 to several axes; beyond "
        "the report, proved by the tool's own checks"
    ),
    "gain": (
        "report Ch. 4's division by the unknown input gain b, extended by this tool to position regressors and to "
        "any odd non-decreasing velocity term g (the report's is tanh(a x2)): x2' = -c x2 - sum_k f_k g_k(x2) + "
        "sum_j kappa_j rho_j(x1) + b u, theta* = (c/b, f_k/b, kappa_j/b, 1/b); relaxes report eq 4.6's "
        "friction to the sector step g(A) + g(B) of the sign of A + B; beyond the report, proved by the tool's own "
        "checks"
    ),
}

# Derived parameters: bounds and true values ------------------------------------------------------


def _derived(p: Plant, name: str, e: sp.Expr) -> Unknown:
    """What is known of a parameter that is a function ``e`` of the user's unknowns."""
    p.derived[name] = e
    box = {}
    trues = {}
    for k, u in p.unknowns.items():
        lower = -sp.oo if u.lower is None else sp.Rational(repr(u.lower))
        box[p.syms[k]] = (lower, sp.oo if u.upper is None else sp.Rational(repr(u.upper)))
        if u.true is not None:
            trues[p.syms[k]] = u.true
    enclosure = interval(e, box, zero_ends_open=True)
    lo, hi = (-math.inf, math.inf) if enclosure is None else (float(enclosure[0]), float(enclosure[1]))
    true = None
    if e.free_symbols <= set(trues):
        true = float(e.subs(trues))
    sign = None
    if lo >= 0:
        sign = 1
    elif hi <= 0:
        sign = -1
    return Unknown(
        name,
        true,
        None if lo == -math.inf else float(lo),
        None if hi == math.inf else float(hi),
        sign,
    )


# Step 4: the procedure ---------------------------------------------------------------------------


@dataclass
class _Plan:
    """The classified plant translated into a built-in class's spec data."""

    procedure: str
    plant: dict
    unknowns: dict
    regressors: list[str]  # one line per estimate, for the notes
    estimate_names: list[str]
    derived: dict[str, sp.Expr] = field(default_factory=dict)  # each parameter in the user's unknowns


def _grouped(terms: list[Term], kinds: tuple[str, ...], order: list[sp.Symbol]) -> list[tuple[sp.Expr, list[Term]]]:
    """Terms of these kinds grouped by parameter, parameters in the order the unknowns were declared."""
    groups: dict[sp.Expr, list[Term]] = {}
    for t in terms:
        if t.kind in kinds:
            groups.setdefault(t.param, []).append(t)

    def key(e: sp.Expr) -> tuple:
        return (sorted(order.index(s) for s in e.free_symbols), sp.srepr(e))

    return [(e, groups[e]) for e in sorted(groups, key=key)]


def _plan(p: Plant, gains: list[sp.Expr], terms: list[Term]) -> tuple[_Plan | None, list[Problem]]:
    """The procedure for the classified terms, with each of its parameters in the user's unknowns."""
    p.derived.clear()
    plan, problems = _plan_for(p, gains, terms)
    if plan is not None:
        plan = dataclasses.replace(plan, derived=dict(p.derived))
    return plan, problems


def _plan_for(p: Plant, gains: list[sp.Expr], terms: list[Term]) -> tuple[_Plan | None, list[Problem]]:
    order = list(p.syms.values())
    kinds = {t.kind for t in terms}
    unit = all(g == 1 for g in gains)
    if p.n > 1:
        if any(g.free_symbols for g in gains) or "sector" in kinds:  # a friction per axis: Ch. 4 per axis
            return _plan_axes(p, gains, terms, order)
        if not unit:  # known gains only: the user scales u (as for n = 1)
            i = next(i for i, g in enumerate(gains) if g != 1)
            g = to_text(gains[i])
            reason = f"has the input gain {g}; Ch. 3 takes a unit input gain (it is known: write the plant in ({g})*u)"
            return None, [Problem(i, to_text(gains[i] * p.u[i]), reason, INPUT, False)]
        return _plan_coupled(p, terms, order), []
    g = gains[0]
    drift = [t for t in terms if t.kind == "position" and not t.param.free_symbols]
    if drift and not g.free_symbols:  # a known drift through a known gain: cancelled in u
        return _plan_rotor(p, g, [t for t in terms if t not in drift], order, drift)
    if p.measured_gain is not None:
        return _plan_rotor(p, g, terms, order)
    if unit and "sector" not in kinds:
        return _plan_scalar(p, terms, order), []
    if not g.free_symbols and g != 1:
        reason = (
            f"has the known input gain {to_text(g)}; Ch. 2 takes x2' = ... + u: write the plant in ({to_text(g)})*u"
        )
        return None, [Problem(0, to_text(g * p.u[0]), reason, GAIN_CH4, False)]
    return _plan_rotor(p, g, terms, order)


def _param_unknown(p: Plant, name: str, e: sp.Expr) -> Unknown:
    """The known bounds of parameter ``e``: the user's own where it is one unknown, else derived."""
    p.derived[name] = e
    for k, s in p.syms.items():
        if e == s:
            return dataclasses.replace(p.unknowns[k], name=name)
    return _derived(p, name, e)


def _plan_scalar(p: Plant, terms: list[Term], order: list[sp.Symbol]) -> _Plan:
    texts, unknowns, lines, names = [], {}, [], []
    for e, ts in _grouped(terms, ("position",), order):
        k = len(texts) + 1
        texts.append(ast_text(sum_nodes([t.node for t in ts])))
        unknowns[f"theta_{k}"] = _param_unknown(p, f"theta_{k}", e)
        lines.append(
            f"theta_{k} estimates {to_text(e)}, regressor f_{k} = {to_text(sum(t.state for t in ts))} (position only)"
        )
        names.append(to_text(e))
    if not texts:  # the scalar class has at least one position regressor: a zero one
        texts.append("0")
        unknowns["theta_1"] = Unknown("theta_1", 0.0, 0.0, 0.0, None)
        lines.append("theta_1 of f_1 = 0: no position term in the plant (true value 0)")
        names.append("0")
    # the velocity: theta_(m+1) = sum of kappa * param over the terms kappa * param * x2
    v = sp.expand(sum((t.param * (t.state / p.x2[0]) for t in terms if t.kind == "velocity"), sp.S.Zero))
    k = len(texts) + 1
    if v == 0:
        unknowns[f"theta_{k}"] = Unknown(f"theta_{k}", 0.0, 0.0, 0.0, None)
        lines.append(f"theta_{k} of x2: no velocity term in the plant (true value 0, known bound 0)")
        names.append("0")
    else:
        unknowns[f"theta_{k}"] = _param_unknown(p, f"theta_{k}", v)
        lines.append(f"theta_{k} estimates {to_text(v)}, regressor x2 (linear in velocity)")
        names.append(to_text(v))
    f: str | tuple[str, ...] = texts[0] if len(texts) == 1 else tuple(texts)
    return _Plan("scalar", {"f": f}, unknowns, lines, names)


def _plan_coupled(p: Plant, terms: list[Term], order: list[sp.Symbol]) -> _Plan:
    U, W, th, ph, lines, names = [], [], [], [], [], []
    for kinds, cols, unks, base in ((("position",), U, th, "theta"), (("velocity",), W, ph, "phi")):
        for e, ts in _grouped(terms, kinds, order):
            k = len(cols) + 1
            col = []
            for i in range(p.n):
                nodes = [t.node for t in ts if t.eq == i]
                col.append(ast_text(sum_nodes(nodes)) if nodes else "0")
            cols.append(tuple(col))
            unks.append(_param_unknown(p, f"{base}_{k}", e))
            what = "U" if base == "theta" else "W"
            state = [to_text(sum((t.state for t in ts if t.eq == i), sp.S.Zero)) for i in range(p.n)]
            kind = "position only" if base == "theta" else "linear in velocity"
            lines.append(f"{base}_{k} estimates {to_text(e)}, regressor {what}_{k} = [{', '.join(state)}] ({kind})")
            names.append(to_text(e))
    return _Plan(
        "coupled",
        {"n": p.n, "U": tuple(U), "W": tuple(W)},
        {"theta": tuple(th), "phi": tuple(ph)},
        lines,
        names,
    )


def _fresh(p: Plant, base: str, meaning: sp.Expr) -> str:
    """The procedure's name of a parameter, with a _ added where it would read as a user's other unknown."""
    name = base
    while name in set(p.unknowns) | set(p.constants) and p.syms.get(name) != meaning:
        name += "_"
    return name


def _axes_problems(
    p: Plant, gains: list[sp.Expr], terms: list[Term]
) -> tuple[list[Problem], list[dict[sp.Expr, sp.Expr]], bool]:
    """What procedure axes cannot take (each term named), each axis's frictions g(x2[i]) -> f, and whether the
    design is Ch. 4's split on every axis (``direct``: some axis has a friction)."""
    problems: list[Problem] = []
    for i, g in enumerate(gains):
        if _derived(p, "b", g).sign is None:
            reason = "has an input gain of unknown sign"
            assumption = "report Ch. 4 needs the sign of b (§4.1, eq 4.14), per axis"
            problems.append(Problem(i, to_text(g * p.u[i]), reason, assumption, False))
    for t in terms:
        if t.kind == "velocity" and not (t.state / p.x2[t.eq]).is_number:
            reason = (
                "couples the velocities of two axes through an unknown input gain (each axis takes its own "
                f"damping -c*{p.x2[t.eq].name} only)"
            )
            problems.append(Problem(t.eq, t.text(), reason, LINEAR_VELOCITY, True))
    sectors: list[dict[sp.Expr, sp.Expr]] = [{} for _ in range(p.n)]  # per axis: g(x2[i]) -> its weight f
    for t in terms:
        if t.kind != "sector":
            continue
        (v,) = t.state.free_symbols
        if v != p.x2[t.eq]:
            reason = f"is a friction of another axis's velocity {v.name} (the sector step takes the axis's own)"
            problems.append(Problem(t.eq, t.text(), reason, AXIS_SECTOR, True))
            continue
        k, shape = sector_form(t.state, v)
        sectors[t.eq][shape] = sectors[t.eq].get(shape, sp.S.Zero) + t.param * k
    direct = any(sectors)
    if direct:
        for t in terms:
            others = (t.state.free_symbols & set(p.x1)) - {p.x1[t.eq]}
            if t.kind == "position" and others:
                for u in terms:
                    if u.kind == "sector":
                        reason = (
                            f"is a friction term on a plant whose axes are coupled through the positions ({t.text()} "
                            f"in {eq_name(p, t.eq)}): Ch. 4's I&I split per axis would meet d beta/d x1[k] x2[k], "
                            "and Ch. 3's filtered states cannot filter g(x2) without the velocity"
                        )
                        problems.append(Problem(u.eq, u.text(), reason, AXIS_SECTOR, True))
                break
    return problems, sectors, direct


def _plan_axes(
    p: Plant, gains: list[sp.Expr], terms: list[Term], order: list[sp.Symbol]
) -> tuple[_Plan | None, list[Problem]]:
    """Several axes with input gains b_i of known sign: Ch. 3's filtered states divided by b_i per axis (``axes``).

    Axis i takes its own damping ``-c_i x2[i]`` and position terms of any axis's position; a
    velocity of another axis in equation i is named (it would need Ch. 3's estimate of a filtered
    velocity, whose update holds the unknown gains). Odd non-decreasing terms of the axis's own
    velocity, ``-f g(x2[i])``, take Ch. 4's sector step per axis: the design is then Ch. 4's I&I
    split on every axis (``mode`` direct, no filters: a filter of g(x2) would need the velocity),
    which needs every axis's position terms to be of its own position (the split's beta of axis i
    meets d beta/d x1[k] x2[k] otherwise); where they are not, the friction terms are named.
    """
    problems, sectors, direct = _axes_problems(p, gains, terms)
    p.derived.clear()
    if problems:
        return None, problems
    axes, unknowns, lines, names = [], {}, [], []
    k = 0
    for i in range(p.n):
        g, ax = gains[i], i + 1
        B = _fresh(p, f"b_{ax}", g)
        unknowns[B] = _param_unknown(p, B, g) if g.free_symbols else _known_gain(p, B, g)
        sign = "positive" if unknowns[B].sign > 0 else "negative"
        lines.append(f"axis {ax}: {B} = {to_text(g)}: the input gain of u[{ax}] (sign {sign})")
        c = sp.expand(-sum((t.param * (t.state / p.x2[i]) for t in terms if t.eq == i and t.kind == "velocity"), 0))
        C = None
        if c != 0:
            k += 1
            C = _fresh(p, f"c_{ax}", c)
            unknowns[C] = _derived(p, C, c)
            lines.append(
                f"theta_{k} = {C}/{B} = {to_text(sp.simplify(c / g))} of sbar[{ax}] = "
                + (f"s[{ax}] - x2[{ax}]" if direct else f"alpha y[{ax}] - zdot[{ax}]")
                + f" ({C} = {to_text(c)} of -x2[{ax}])"
            )
            names.append(to_text(sp.simplify(c / g)))
        frictions = []
        shapes = sorted(sectors[i], key=sp.default_sort_key)
        for j, shape in enumerate(shapes, start=1):
            k += 1
            f = sp.expand(sectors[i][shape])
            F = _fresh(p, f"f_{ax}" if len(shapes) == 1 else f"f_{ax}_{j}", f)
            unknowns[F] = _derived(p, F, f)
            a = _tanh_slope(shape, p.x2[i])
            g_text = to_text(shape.subs(p.x2[i], sp.Symbol("x2", real=True)))  # g of one velocity, as for n = 1
            frictions.append({"unknown": F, "a": float(a)} if a is not None else {"unknown": F, "g": g_text})
            lines.append(
                f"theta_{k} = {F}/{B} = {to_text(sp.simplify(f / g))} of g(sbar[{ax}]), g(x2) = {g_text} odd and "
                f"non-decreasing ({F} = {to_text(f)} of -g(x2[{ax}]), the sector step of Ch. 4 on axis {ax})"
            )
            names.append(to_text(sp.simplify(f / g)))
        positions = _grouped([t for t in terms if t.eq == i], ("position",), order)
        rho, kappas, rho_known, k = _position_regressors(p, positions, g, B, k, (lines, names, unknowns), ax, direct)
        k += 1
        w = f"kp e1[{ax}] + kz zdot[{ax}] - r3[{ax}]" if direct else f"kp y[{ax}] + kz zdot[{ax}]"
        lines.append(f"theta_{k} = 1/{B} = {to_text(sp.simplify(1 / g))} of w[{ax}] = {w}")
        names.append(to_text(sp.simplify(1 / g)))
        axes.append({"b": B, "c": C, "rho": tuple(rho), "kappa": tuple(kappas), "frictions": tuple(frictions),
                     "rho_known": tuple(rho_known)})  # fmt: skip
    if direct:
        lines.append(
            "each axis by Ch. 4's I&I split, no filtered states (a filter of g(x2[i]) would need the velocity): "
            "every axis's terms are of its own position and velocity, so axis i's beta needs no other axis's "
            "velocity; relaxes report eq 4.6's scalar plant and its friction to any odd non-decreasing g per axis"
        )
    lines.append(
        "relaxes report eq 3.1's unit input gains (Ch. 3) to unknown diagonal gains of known sign, each axis "
        "divided by its gain as in Ch. 4 (eqs 4.14-4.16); beyond the report, proved by the tool's own checks"
    )
    plant = {"n": p.n, "axes": tuple(axes), "mode": "direct" if direct else "filtered"}
    return _Plan("axes", plant, unknowns, lines, names), []


def _known_gain(p: Plant, name: str, g: sp.Expr) -> Unknown:
    """A known non-zero gain as a parameter with the bounds [g, g] (1/g still estimated, its true value known)."""
    p.derived[name] = g
    v = float(g)
    return Unknown(name, v, v, v, 1 if v > 0 else -1)


def _rotor_terms(p: Plant, terms: list[Term]) -> tuple[sp.Expr, dict[sp.Expr, sp.Expr]]:
    """The plant's damping c (x2' = -c x2 ...) and its frictions g(x2) -> weight f (x2' = ... - f g(x2))."""
    c = sp.S.Zero
    sectors: dict[sp.Expr, sp.Expr] = {}
    for t in terms:
        if t.kind == "velocity":
            c -= t.param * (t.state / p.x2[0])
        elif t.kind == "sector":
            k, shape = sector_form(t.state, p.x2[0])
            sectors[shape] = sectors.get(shape, sp.S.Zero) + t.param * k
    return c, sectors


def _measured_gain(p: Plant, g: sp.Expr) -> tuple[tuple | None, list[str], list[Problem]]:
    """The domain of x1 where the measured input gain h(x1) is non-zero and finite, the plan's line saying so,
    or the problem that there is none (no gain measured: no domain, no line)."""
    if p.measured_gain is None:
        return None, [], []
    h = p.measured_gain
    domain = gain_domain(h, p.x1[0])
    if domain is None:
        reason = f"has the measured input gain {to_text(h)}, which vanishes or is singular at x1 = 0"
        return None, [], [Problem(0, to_text(g * h * p.u[0]), reason, INPUT, False)]
    where = " < ".join(t for t in (_end(domain[0]), "x1", _end(domain[1])) if t)
    line = (
        f"measured input gain h(x1) = {to_text(h)}: designed in v = h(x1) u, commanded u = v/h(x1) on the domain "
        f"{where} where h is non-zero and finite (assumed: the loop stays there; the C latches a fault outside); "
        "relaxes report eq 4.6's constant input gain b"
    )
    return domain, [line], []


def _plan_rotor(
    p: Plant, g: sp.Expr, terms: list[Term], order: list[sp.Symbol], drift: list[Term] | None = None
) -> tuple[_Plan | None, list[Problem]]:
    """Ch. 4 (the rotor class) for -c x2 - f tanh(a x2) + b u; with position terms, or without the
    friction tanh, the tool's extension of Ch. 4 (procedure ``gain``).

    ``drift``: known terms of the position with a known gain g, cancelled in u (b = g known).
    A known term with an unknown gain is among ``terms``: one more position regressor, its
    coefficient kappa known, kappa/b unknown.
    """
    c, sectors = _rotor_terms(p, terms)

    B = _fresh(p, "b", g)
    b = _derived(p, B, g)
    if g == 1:
        b = Unknown(B, 1.0, 1.0, 1.0, 1)
    if drift:
        p.derived.pop(B)  # a known number of the design, not an unknown
        b = Unknown(B, float(g), float(g), float(g), 1 if g > 0 else -1)
    if b.sign is None:
        reason = "has an input gain of unknown sign"
        return None, [
            Problem(0, to_text(g * p.u[0]), reason, "report Ch. 4 needs the sign of b (§4.1, eq 4.14)", False)
        ]
    c = sp.expand(c)
    sgn = "positive" if b.sign > 0 else "negative"
    positions = _grouped(terms, ("position",), order)
    shapes = sorted(sectors, key=sp.default_sort_key)
    slope = [_tanh_slope(shape, p.x2[0]) for shape in shapes]
    C = _fresh(p, "c", c)
    single = "f" if len(shapes) == 1 else None
    ours = (B, C, _fresh(p, "f", sp.expand(sectors[shapes[0]])) if single else None) == ("b", "c", single)
    if not positions and len(shapes) == 1 and slope[0] is not None and c != 0 and ours:
        a, f = slope[0], sp.expand(sectors[shapes[0]])
        unknowns = {"b": b, "c": _derived(p, "c", c), "f": _derived(p, "f", f)}
        lines = [
            f"b = {to_text(g)}: the input gain (sign {sgn}); theta_3 estimates 1/b",
            f"c = {to_text(c)}, regressor -x2 (linear in velocity); theta_1 estimates c/b",
            f"f = {to_text(f)}, regressor -tanh({to_text(a)}*x2) (odd, sector-bounded velocity); theta_2 estimates f/b",
        ]
        names = [to_text(sp.simplify(c / g)), to_text(sp.simplify(f / g)), to_text(sp.simplify(1 / g))]
        return _Plan("rotor_friction", {"a": float(a)}, unknowns, lines, names), []
    unknowns: dict[str, Unknown] = {} if drift else {B: b}
    lines = [f"{B} = {to_text(g)}: the input gain (sign {sgn})" + (", known" if drift else "")]
    drift_text = None
    if drift:
        drift_text = ast_text(sum_nodes([t.node for t in drift]))
        D = to_text(sum((t.state for t in drift), sp.S.Zero))
        lines.append(
            f"known drift D(x1) = {D} cancelled in u (u = ... - D(x1)/{B}, {B} = {to_text(g)} known); relaxes the "
            "report's 'every term carries an unknown' (eqs 2.1, 4.6)"
        )
    names: list[str] = []
    k = 0
    if c != 0:
        k += 1
        unknowns[C] = _derived(p, C, c)
        lines.append(
            f"theta_{k} = {C}/{B} = {to_text(sp.simplify(c / g))} of sbar = s - x2 ({C} = {to_text(c)} of -x2)"
        )
        names.append(to_text(sp.simplify(c / g)))
    frictions = []
    for j, shape in enumerate(shapes, start=1):
        k += 1
        f = sp.expand(sectors[shape])
        name = _fresh(p, "f" if len(shapes) == 1 else f"f_{j}", f)
        unknowns[name] = _derived(p, name, f)
        a = slope[j - 1]
        if a is not None:
            frictions.append({"unknown": name, "a": float(a)})
            what = f"tanh(a sbar) ({name} = {to_text(f)}, a = {to_text(a)})"
        else:
            frictions.append({"unknown": name, "g": to_text(shape)})
            what = f"g(sbar), g(x2) = {to_text(shape)} odd and non-decreasing ({name} = {to_text(f)} of -g(x2))"
        lines.append(f"theta_{k} = {name}/{B} = {to_text(sp.simplify(f / g))} of {what}")
        names.append(to_text(sp.simplify(f / g)))
    rho, kappas, rho_known, k = _position_regressors(p, positions, g, B, k, (lines, names, unknowns))
    k += 1
    lines.append(f"theta_{k} = 1/{B} = {to_text(sp.simplify(1 / g))} of w = kp e1 + kz zdot - r3")
    names.append(to_text(sp.simplify(1 / g)))
    domain, gain_lines, gain_problems = _measured_gain(p, g)
    if gain_problems:
        return None, gain_problems
    lines += gain_lines
    plant = {
        "measured_gain": None if p.measured_gain is None else to_text(p.measured_gain),
        "domain": domain,
        "frictions": tuple(frictions),
        "rho": tuple(rho),
        "rho_known": tuple(rho_known),
        "has_c": c != 0,
        "drift": drift_text,
        "b_known": float(g) if drift else None,
        "names": {"b": B, "c": C, "kappa": tuple(kappas)},
    }
    return _Plan("gain", plant, unknowns, lines, names), []


def _position_regressors(
    p: Plant,
    positions: list[tuple[sp.Expr, list[Term]]],
    g: sp.Expr,
    B: str,
    k: int,
    out: tuple[list[str], list[str], dict[str, Unknown]],
    axis: int | None = None,
    direct: bool = True,
) -> tuple[list[str], list[str], list[tuple[str, float]], int]:
    """The position terms of one gain ``g`` (``B``), grouped by coefficient: (rho, kappas, rho_known, last theta).

    A group whose coefficient over the gain is a number (the unknowns cancel: :func:`known_ratio`)
    is a known term of the law; any other an unknown kappa_j (kappa_<axis>_j on an axis) estimated
    through ``kappa/b`` with the group as its regressor rho_j (``direct`` False: its filtered
    regressor). ``out``: the plan's lines, estimate names and unknowns, extended in place."""
    lines, names, unknowns = out
    rho: list[str] = []
    kappas: list[str] = []
    rho_known: list[tuple[str, float]] = []
    for e, ts in positions:
        state = to_text(sum((t.state for t in ts), sp.S.Zero))
        ratio = known_ratio(e, g)
        if ratio is not None:  # kappa/b a number: the unknowns cancel, a known term of the law
            rho_known.append((ast_text(sum_nodes([t.node for t in ts])), float(ratio)))
            lines.append(_known_line(f"rho = {state}" + (f" of axis {axis}" if axis is not None else ""), e, g, ratio))
            continue
        j = len(rho) + 1
        k += 1
        rho.append(ast_text(sum_nodes([t.node for t in ts])))
        K = _fresh(p, f"kappa_{axis}_{j}" if axis is not None else f"kappa_{j}", e)
        kappas.append(K)
        unknowns[K] = _derived(p, K, e)
        if axis is None:
            where = f"rho_{j} = {state}"
        else:
            where = f"rho = {state}" if direct else f"the filtered regressor of rho = {state}"
        lines.append(f"theta_{k} = {K}/{B} = {to_text(sp.simplify(e / g))} of {where} (position only)")
        names.append(to_text(sp.simplify(e / g)))
    return rho, kappas, rho_known, k


def known_ratio(e: sp.Expr, g: sp.Expr) -> sp.Expr | None:
    """e/g when the unknowns cancel in it (both hold unknowns, their ratio none): a known combination; else None."""
    if not e.free_symbols or not g.free_symbols:
        return None
    ratio = sp.simplify(sp.cancel(e / g))
    return ratio if not ratio.free_symbols and ratio.is_finite and ratio != 0 else None


def _known_line(what: str, e: sp.Expr, g: sp.Expr, ratio: sp.Expr) -> str:
    return (
        f"known term: {what} through the gain with kappa/b = {to_text(ratio)}, known: the unknowns cancel in "
        f"({to_text(e)})/({to_text(g)}); so it is a known term of the law, not estimated (one estimate fewer)"
    )


def _end(v: float | None) -> str:
    return "" if v is None else f"{v:.17g}"


def gain_domain(h: sp.Expr, x1: sp.Symbol, reach: float = 100.0) -> tuple[float | None, float | None] | None:
    """The open interval around x1 = 0 where h(x1) is non-zero and finite: (lo, hi), None for no end.

    The ends are the real zeros and poles of h (of its numerator and denominator over a common
    denominator) nearest to 0 on each side, searched over |x1| <= ``reach``; None when h vanishes
    or is singular at 0 itself.
    """
    num, den = sp.fraction(sp.together(h))
    ends: list[float] = []
    for part in (num, den):
        if not part.free_symbols:
            continue
        roots = sp.solveset(part, x1, sp.Interval(-reach, reach))
        if not isinstance(roots, sp.FiniteSet):
            return None
        ends += [float(r) for r in roots if r.is_real]
    if any(e == 0 for e in ends) or not sp.sympify(h.subs(x1, 0)).is_finite or h.subs(x1, 0) == 0:
        return None
    lo = max((e for e in ends if e < 0), default=None)
    hi = min((e for e in ends if e > 0), default=None)
    return lo, hi


def _tanh_slope(shape: sp.Expr, x2: sp.Symbol) -> sp.Expr | None:
    """a for ``shape == tanh(a x2)`` (the report's friction, a > 0 a number), else None."""
    if isinstance(shape, sp.tanh):
        a = sp.expand(shape.args[0] / x2)
        if a.is_number and a > 0:
            return a
    return None


@dataclass
class _Analysis:
    plan: _Plan | None
    problems: list[Problem]


def analyse(p: Plant) -> tuple[_Analysis, _Analysis | None, list[str]]:
    """The analysis of the whole plant, of the rest without the removable offending terms, and the removed terms."""
    gains, problems = input_gains(p)
    terms, tproblems = classify_terms(p, gains)
    problems += tproblems
    for t in terms:
        if t.kind == "other":
            assumption = LINEAR_VELOCITY if p.n > 1 else SCALAR_VELOCITY
            problems.append(Problem(t.eq, t.text(), t.why, assumption, True))
    used = set()
    for F in p.F:
        used |= F.free_symbols
    for name, s in p.syms.items():
        if s not in used:
            raise SpecError(f"the unknown {name!r} appears in no equation", p.source, f"unknowns.{name}")
    if any(not q.removable for q in problems):
        return _Analysis(None, problems), None, []
    good = [t for t in terms if t.kind in ("position", "velocity", "sector")]
    plan, pproblems = _plan(p, gains, good)
    whole = _Analysis(plan if not problems else None, problems + pproblems)
    if not whole.problems:
        return whole, None, []
    removed = [q.term for q in whole.problems if q.removable]
    if any(not q.removable for q in whole.problems):
        return whole, None, removed
    kept = [t for t in good if not any(q.term == t.text() and q.eq == t.eq for q in pproblems)]
    plan2, problems2 = _plan(p, gains, kept)
    return whole, _Analysis(plan2, problems2), removed
