"""Plant class ``equations``: classify x2' equations, design them by the report procedure that fits, or name what fails.

The user writes ``x2_dot`` (one expression for n = 1, a list of n for n > 1) in x1, x2, u,
the declared [unknowns] and the named known [constants]. The tool

1. checks the form x2' = F(x1, x2, theta) + G(theta) u with G diagonal (u affine);
2. factors F linearly in the unknowns (SymPy on the tool's own parse); a product or ratio of
   unknowns that multiplies a function of the state becomes one new parameter (exact);
3. sorts every term by how it depends on the unmeasured velocity: position only, linear in
   velocity, the odd sector-bounded friction tanh(a x2), or anything else;
4. translates the classified plant into the spec of the matching built-in class (Ch. 2
   ``scalar``, Ch. 3 ``coupled``, Ch. 4 ``rotor_friction``) and calls that class's ``build``,
   so that the laws and the proofs are the built-in code; beyond the report, Ch. 4's division
   extended (``gain``, the one Ch. 4 builder) and several axes with unknown gains (``axes``, on
   Ch. 3's filters);
5. where no procedure applies, raises :class:`Obstruction` naming the equation, the term and
   the report's assumption it breaks, after designing and proving the rest (:func:`rest_of`).
"""

from __future__ import annotations

import copy
import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import casadi as ca
import sympy as sp

from ...core import DesignError, SpecError, exact, numeric, parse, to_casadi, to_text
from ...design import Design
from ...proof import verify
from ...spec import Spec, Table, Unknown, one_position
from .. import axes, coupled, scalar
from ..claims import claim_estimates_bounded
from ..protocol import LEARNING, Claim, PlantModel, RunNumbers, SimplePlantClass
from ..rotor_friction import procedure as rotor_friction
from . import subsystem
from .classify import eq_name, read_plant
from .obstruction import INPUT, UNACTUATED, Obstruction, Problem
from .plan import PROCEDURES, analyse


def _build_gain(spec: Spec) -> Design:
    """The tool's extension of the Ch. 4 design to position regressors (and to no friction tanh): the
    rotor class's builder with the classified regressors."""
    inner = spec.plant["inner"]
    rho = tuple(lambda x1, text=text: _parse_in(spec, text, "x1", x1) for text in inner["rho"])
    frictions = tuple(
        rotor_friction.Friction(fr["unknown"], lambda x, a=fr["a"]: ca.tanh(a * x), f"tanh({fr['a']}*x2)", fr["a"])
        if "a" in fr
        else rotor_friction.Friction(fr["unknown"], lambda x, text=fr["g"]: _parse_in(spec, text, "x2", x), fr["g"])
        for fr in inner["frictions"]
    )
    names = tuple(spec.plant["estimate_names"])
    drift = None
    if inner.get("drift") is not None:
        drift = rotor_friction.Drift(lambda x1, text=inner["drift"]: _parse_in(spec, text, "x1", x1), inner["b_known"])
    gain = None
    if inner.get("measured_gain") is not None:
        gain = rotor_friction.MeasuredGain(
            lambda x1, text=inner["measured_gain"]: _parse_in(spec, text, "x1", x1), tuple(inner["domain"])
        )
    known = tuple((lambda x1, text=text: _parse_in(spec, text, "x1", x1), value)
                  for text, value in inner.get("rho_known", ()))  # fmt: skip
    return rotor_friction.build_divided(spec, inner["has_c"], frictions, rho, names, drift, gain, inner["names"],
                                        known)  # fmt: skip


def _parse_in(spec: Spec, text: str, name: str, x: ca.SX) -> ca.SX:
    """A regressor's text in one variable (x1 for a position regressor, x2 for a friction's g) as SX of ``x``."""
    from ...core import parse_casadi

    try:
        return parse_casadi(text, {name: x}, "plant.x2_dot")
    except SpecError as exc:
        raise exc.located(spec.source, "plant.x2_dot") from None


# Reading the spec --------------------------------------------------------------------------------


def read(root: Table, plant: Table) -> tuple[dict, dict, dict, dict]:
    """Consume ``n``, ``x2_dot``, [constants] and [unknowns]; classify; read [design] and [initial] for the procedure.

    Parameters
    ----------
    root, plant : Table
        The whole spec and its [plant] table.

    Returns
    -------
    tuple
        (plant data, unknowns, design, initial), the last three in the form of the built-in
        class that carries out the procedure (for an obstructed plant: of the rest).
    """
    raw = {k: copy.deepcopy(root.data.get(k)) for k in ("unknowns", "design", "initial", "reference")}  # a subsystem's
    p = read_plant(root, plant)
    whole, rest, removed = analyse(p)
    sub = subsystem.subsystem(p)
    if sub is not None:  # underactuated: the unactuated velocities first, and what is left to design
        whole = dataclasses.replace(whole, problems=_unactuated(p, sub, whole.problems))
    use = whole if whole.plan is not None else rest
    data: dict[str, Any] = {
        "n": p.n,
        "x2_dot": p.texts if p.n > 1 else p.texts[0],
        "constants": {k: float(v) for k, v in p.constants.items()},
        "trues": {k: u.true for k, u in p.unknowns.items()},
        "bounds": {k: (u.lower, u.upper) for k, u in p.unknowns.items()},  # of model()'s parameters
        "problems": tuple(
            {
                "equation": eq_name(p, q.eq),
                "term": q.term,
                "reason": q.reason,
                "assumption": q.assumption,
                "removable": q.removable,
            }
            for q in whole.problems
        ),
        "removed": tuple(removed),
        "rest_problems": tuple(
            {"equation": eq_name(p, q.eq), "term": q.term, "reason": q.reason, "assumption": q.assumption}
            for q in (rest.problems if rest is not None else ())
        ),
    }
    if sub is not None:
        data.update(subsystem=sub.as_dict(), subsystem_message=subsystem.message(p, sub), raw=raw)
    if use is None or use.plan is None:
        root.raw("design", required=False)
        root.raw("initial", required=False)
        data.update(derived={}, procedure=None, inner={}, regressors=(), estimate_names=())
        return data, {}, {}, {}
    plan = use.plan
    data.update(
        derived={k: to_text(e) for k, e in plan.derived.items()},
        procedure=plan.procedure,
        inner=plan.plant,
        regressors=tuple(plan.regressors),
        estimate_names=tuple(plan.estimate_names),
    )
    try:
        design, initial = _numbers(root, p, plan)
    except SpecError as exc:
        raise _numbers_error(exc, p, whole, removed, plan) from None
    return data, plan.unknowns, design, initial


def _unactuated(p: Any, sub: subsystem.Subsystem, problems: list) -> list:
    """The problems of an underactuated plant: each unactuated velocity named first; the input layout of the
    actuated equations (u[j] acting on x2_dot[i]) is the subsystem's business, not a problem of its own."""
    first = [Problem(i, p.x2[i].name, sub.reason(p, i), UNACTUATED, False) for i in sub.unactuated]
    inputs = set(sub.actuated) if not sub.why_not else set()
    rest = [q for q in problems if not (q.assumption == INPUT and (q.eq in inputs or q.eq in sub.unactuated))]
    return first + rest


def _numbers(root: Table, p: Any, plan: Any) -> tuple[dict, dict]:
    """The [design] and [initial] numbers in the form of the procedure's class."""
    if plan.procedure == "coupled":
        design, initial = coupled.read_numbers(root, p.n, len(plan.unknowns["theta"]), len(plan.unknowns["phi"]))
        return design, initial
    if plan.procedure == "axes":
        regressors = sum(len(ax["rho"]) + len(ax.get("rho_known", ())) for ax in plan.plant["axes"])
        direct = plan.plant.get("mode") == "direct"
        return axes.read_numbers(root, p.n, regressors, len(plan.estimate_names), direct)
    raw_unknowns = {k: _raw_unknown(u) for k, u in plan.unknowns.items()}
    if plan.procedure == "gain":
        shadow = Table({"unknowns": {}, "design": root.raw("design"), "initial": root.raw("initial")}, root.source, "")
        names = tuple(f"theta_{i + 1}" for i in range(len(plan.estimate_names)))
        shadow.data["unknowns"] = {n: {} for n in names}
        _, design, initial = one_position(shadow, names)
        return design, initial
    shadow = Table(
        {"unknowns": raw_unknowns, "design": root.raw("design"), "initial": root.raw("initial")}, root.source, ""
    )
    as_toml = {k: list(v) if isinstance(v, tuple) else v for k, v in plan.plant.items()}  # arrays, as TOML gives
    inner_plant = Table(as_toml, root.source, "plant")
    _, _, design, initial = _INNER[plan.procedure].read(shadow, inner_plant)
    return design, initial


def _numbers_error(exc: SpecError, p: Any, whole: Any, removed: list[str], plan: Any) -> SpecError:
    """A count error on the numbers says which estimates it counts, and an obstruction comes first (the rest's
    procedure may ask for other numbers: a friction left out of coupled axes leaves Ch. 3's filters, with nu)."""
    count = "values, got" in exc.message
    if not count and not whole.problems:
        return exc
    names = ", ".join(plan.estimate_names)
    if not whole.problems:
        return SpecError(f"{exc.message} (one per estimate: {names})", exc.source, exc.key)
    q = whole.problems[0]
    rest = f" for the rest's estimates ({names})" if count else f" for the rest's procedure ({plan.procedure})"
    return SpecError(
        f"{eq_name(p, q.eq)}: {q.term} {q.reason}, so it is left out (the rest designs without "
        f"{', '.join(removed)}); then {exc.key}: {exc.message}{rest}",
        exc.source,
    )


def _raw_unknown(u: Unknown) -> dict:
    out: dict[str, Any] = {k: v for k, v in (("true", u.true), ("lower", u.lower), ("upper", u.upper)) if v is not None}
    if u.sign is not None:
        out["sign"] = "positive" if u.sign > 0 else "negative"
    return out


# Building --------------------------------------------------------------------------------------


def _inner(spec: Spec) -> Spec:
    """The spec of the built-in class that carries out the procedure (same name, numbers and reference)."""
    return dataclasses.replace(spec, plant_class=spec.plant["procedure"], plant=spec.plant["inner"])


def _rest_spec(spec: Spec) -> Spec:
    removed = ", ".join(spec.plant["removed"])
    plant = {**spec.plant, "problems": (), "removed": (), "rest_of": removed}
    return dataclasses.replace(spec, plant=plant, title=f"{spec.title} (the rest, without {removed})")


def _problem(d: Mapping[str, Any], rest: dict | None = None) -> Obstruction:
    return Obstruction(d["equation"], d["term"], d["reason"], d["assumption"], rest)


def notes(spec: Spec) -> list[str]:
    """The notes a design of this class carries: the procedure and each estimate's regressor."""
    procedure = spec.plant["procedure"]
    if procedure == "axes" and spec.plant["inner"].get("mode") == "direct":
        procedure = "axes (direct)"
    out = [f"equations: procedure {PROCEDURES[procedure]}"]
    out += [f"equations: {line}" for line in spec.plant["regressors"]]
    if spec.plant.get("rest_of"):
        out.append(f"equations: the rest of the plant, without {spec.plant['rest_of']}")
    return out


def build(spec: Spec) -> Design:
    """The design of the classified equations by the matching built-in class, or an :class:`Obstruction`.

    Raises
    ------
    Obstruction
        Naming the first offending term, its equation and the assumption it breaks; its
        ``rest`` says what the rest of the equations designs and proves to.
    """
    problems = spec.plant["problems"]
    if problems:
        rest = None
        if spec.plant.get("subsystem") is not None:  # underactuated: what is left to design
            rest = {"message": spec.plant["subsystem_message"]}
        elif spec.plant["procedure"] is not None:
            rest = rest_of(spec).as_dict()
        elif spec.plant["removed"]:
            kept = [q for q in problems if not q.get("removable", True)] + list(spec.plant["rest_problems"])
            why = kept[0] if kept else None
            text = f"{why['equation']}: {why['term']} {why['reason']}" if why else "no procedure applies"
            rest = {"message": f"the rest (without {', '.join(spec.plant['removed'])}) does not design: {text}"}
        others = tuple(f"{q['equation']}: {q['term']} {q['reason']}" for q in problems[1:])
        exc = Obstruction(
            problems[0]["equation"], problems[0]["term"], problems[0]["reason"], problems[0]["assumption"], rest, others
        )
        exc.design = spec.name
        raise exc
    if spec.plant["procedure"] == "gain":
        design = _build_gain(spec)
    elif spec.plant["procedure"] == "axes":
        design = axes.build(_inner(spec), tuple(spec.plant["estimate_names"]))
    else:
        design = _INNER[spec.plant["procedure"]].build(_inner(spec))
    # the estimates stand for the user's own parameters (c/m), not the procedure's names
    labels = [c.label for c in design.estimates if c.truth is not None]
    meanings = dict(zip(labels, spec.plant["estimate_names"], strict=True))
    estimates = tuple(dataclasses.replace(c, meaning=meanings.get(c.label, c.meaning)) for c in design.estimates)
    constraints = tuple(
        dataclasses.replace(c, values=_user_keys(spec, c.values), keys=_user_keys(spec, c.keys))
        for c in design.constraints
    )
    return dataclasses.replace(
        design, spec=spec, estimates=estimates, constraints=constraints, notes=(*notes(spec), *design.notes)
    )


_UNKNOWN_KEY = re.compile(r"unknowns\.([A-Za-z][A-Za-z0-9_]*)(?:\[\d+\])?(?:\.(?:lower|upper|abs_bound|true|sign))?")


def _user_keys(spec: Spec, text: str) -> str:
    """``unknowns.theta_2.upper`` of a derived parameter as the user's own keys it comes from.

    A parameter of the procedure (``theta_2 = p*q``) has no key in the user's spec: each of its
    mentions becomes the keys of the user's unknowns in it, with the parameter spelled out.
    """
    derived, own = spec.plant["derived"], spec.plant["trues"]

    def repl(m: re.Match) -> str:
        name = m.group(1)
        if name not in derived or derived[name] == name and name in own:
            return m.group(0)
        users = [u for u in own if re.search(rf"\b{re.escape(u)}\b", derived[name])]
        if not users:
            return f"{name} = {derived[name]} (known)"
        return ", ".join(f"unknowns.{u}" for u in users) + f" (of {name} = {derived[name]})"

    return _UNKNOWN_KEY.sub(repl, text)


@dataclass(frozen=True, eq=False)
class Rest:
    """What the rest of an obstructed plant gives: its design and verdicts without the offending terms.

    Attributes
    ----------
    spec : Spec
        The rest's spec (the offending terms removed).
    design : Design
        The rest's symbolic design.
    checks : tuple
        The prover's verdicts on it.
    removed : tuple of str
        The terms left out.
    message : str
        ``the rest designs and proves: 5/5 without ...``.
    """

    spec: Spec
    design: Design
    checks: tuple[Any, ...]
    removed: tuple[str, ...]
    message: str

    @property
    def passed(self) -> bool:
        """True when every check of the rest passed."""
        return all(c.passed for c in self.checks)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: removed terms, procedure, checks passed of checks, and the message."""
        return {
            "removed": list(self.removed),
            "procedure": self.spec.plant["procedure"],
            "checks_passed": sum(c.passed for c in self.checks),
            "checks": len(self.checks),
            "passed": self.passed,
            "message": self.message,
        }


def rest_of(spec: Spec) -> Rest:
    """Design and prove the rest of an obstructed ``equations`` plant: the offending terms removed.

    Parameters
    ----------
    spec : Spec
        An ``equations`` spec that :func:`build` refuses.

    Returns
    -------
    Rest
        The rest's design and verdicts, the removed terms and the one-line message.

    Raises
    ------
    DesignError
        When the plant is not obstructed, or its rest cannot be designed either.
    """
    if spec.plant_class != "equations" or not spec.plant["problems"]:
        raise DesignError(f"{spec.name}: nothing to leave out; the equations design as they are")
    if spec.plant["procedure"] is None:
        raise DesignError(f"{spec.name}: the rest does not design either")
    rest = _rest_spec(spec)
    design = build(rest)
    checks = verify(design)
    passed = sum(c.passed for c in checks)
    verb = "designs and proves" if all(c.passed for c in checks) else "designs but fails checks"
    removed = tuple(spec.plant["removed"])
    message = f"the rest {verb}: {passed}/{len(checks)} without {', '.join(removed)}"
    return Rest(rest, design, checks, removed, message)


def classification(spec: Spec) -> dict[str, Any]:
    """The classification of an ``equations`` spec as a JSON-ready object (procedure, regressors, problems)."""
    return {
        "procedure": spec.plant["procedure"],
        "regressors": list(spec.plant["regressors"]),
        "estimates": list(spec.plant["estimate_names"]),
        "problems": [{k: v for k, v in q.items() if k != "removable"} for q in spec.plant["problems"]],
    }


def model(spec: Spec) -> PlantModel:
    """The user's own equations with the true values of the user's unknowns, whatever the procedure.

    Each parameter of the design (``theta_1 = k/m``, ``b = 1/m``) is given in the model's
    parameters (the user's unknowns), so that a sampled plant has the right true estimates.
    """
    if spec.plant["procedure"] is None:
        raise _problem(spec.plant["problems"][0])
    n = spec.plant["n"]
    x1, x2, u = ca.SX.sym("x1", n), ca.SX.sym("x2", n), ca.SX.sym("u", n)
    trues = spec.plant["trues"]
    names = tuple(trues)
    p = ca.SX.sym("p", len(names))
    table: dict[str, ca.SX] = {"x1": x1, "x2": x2, "u": u}
    table.update({k: p[i] for i, k in enumerate(names)})
    for k, v in spec.plant["constants"].items():
        f = Fraction(repr(v))
        table[k] = exact(sp.Rational(f.numerator, f.denominator))

    def resolve(name: str, index: int | None) -> ca.SX:
        return table[name] if index is None else table[name][index - 1]

    texts = spec.plant["x2_dot"] if n > 1 else (spec.plant["x2_dot"],)
    accel = ca.vertcat(*[to_casadi(parse(text), resolve, text) for text in texts])
    unknowns = {k: to_casadi(parse(text), resolve, text) for k, text in spec.plant["derived"].items()}
    values = []
    for k in names:
        if trues[k] is None:
            raise SpecError(f"simulation needs the true value of {k}", spec.source, f"unknowns.{k}.true")
        values.append(trues[k])
    domain = spec.plant["inner"].get("domain")  # a measured input gain's: h(x1) non-zero and finite there
    return PlantModel(x1, x2, u, p, numeric(accel), names, tuple(values), unknowns,
                      domain=None if domain is None else tuple(domain))  # fmt: skip


def claims(run: Any, summary: RunNumbers) -> list[Claim]:
    """The claims of the built-in class of the procedure (the scalar class's for the extended Ch. 4)."""
    procedure = run.spec.plant["procedure"]
    inner = {"gain": "scalar", "axes": "coupled"}.get(procedure, procedure)  # the filtered states' claims for axes
    out = list(_INNER[inner].claims(run, summary))
    if procedure == "axes" and run.spec.reference.kind == "expression":  # r1(t) keeps the estimates moving
        where = "report §3.6"
        out = [claim_estimates_bounded(run, where) if c.claim.endswith("estimates stay bounded and settle") else c
               for c in out]  # fmt: skip
    return out


def requirements(spec: Spec) -> dict[str, float]:
    """The default requirements of the procedure's class for the task (the rotor's velocity band ...)."""
    procedure = spec.plant["procedure"]
    if procedure in (None, "gain", "axes"):
        return {}
    return dict(_INNER[procedure].requirements(_inner(spec)))


#: The classes whose procedures this class carries out, by procedure name.
_INNER = {c.name: c for c in (scalar.PLANT_CLASS, coupled.PLANT_CLASS, rotor_friction.PLANT_CLASS)}


PLANT_CLASS = SimplePlantClass(
    name="equations",
    description="x2' = F(x1, x2, theta) + G(theta) u as equations: classified, then designed by Ch. 2, 3 or 4",
    read=read,
    build=build,
    model=model,
    claims=claims,
    classification=classification,
    requirements=requirements,
    subsystem=subsystem.tables,
    learning=lambda spec: (
        _INNER[spec.plant["procedure"]].learning(spec) if spec.plant["procedure"] in _INNER else LEARNING
    ),
)
