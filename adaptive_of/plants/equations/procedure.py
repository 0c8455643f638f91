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
   so that the laws and the proofs are the built-in code;
5. where no procedure applies, raises :class:`Obstruction` naming the equation, the term and
   the report's assumption it breaks, after designing and proving the rest (:func:`rest_of`).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import casadi as ca
import sympy as sp

from ...core.constants import exact, numeric
from ...core.errors import DesignError, ExprError, SpecError
from ...core.expr import FUNCTIONS, BinOp, Call, Const, Name, Neg, Node, Num, names_in, parse, postorder, to_casadi
from ...core.sympy_bridge import symbol, to_sympy, to_text
from ...design.model import Design
from ...proof.interval import interval
from ...proof.prover import verify
from ...spec.model import Spec, Unknown
from ...spec.tables import Table, matrix, one_position, positive, unknown
from .. import coupled, scalar
from ..protocol import Claim, PlantModel, SimplePlantClass
from ..rotor_friction import procedure as rotor_friction

#: Names the user may not declare as an unknown or a constant.
RESERVED = frozenset({"x1", "x2", "u", "t", "pi", *FUNCTIONS})
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,47}")

#: The procedures and the built-in class each one is carried out by.
PROCEDURES = {
    "scalar": "report Ch. 2: x2' = theta_1 f_1(x1) + ... + theta_(m+1) x2 + u, I&I split (class scalar)",
    "coupled": "report Ch. 3: filtered states for n coupled plants, x2' = theta U(x1) + phi W(x2) + u (class coupled)",
    "rotor_friction": (
        "report Ch. 4: x2' = -c x2 - f tanh(a x2) + b u divided by b, theta* = (c/b, f/b, 1/b) (class rotor_friction)"
    ),
    "gain": (
        "report Ch. 4's division by the unknown input gain b, extended by this tool to position regressors: "
        "x2' = -c x2 [- f tanh(a x2)] + sum_j kappa_j rho_j(x1) + b u, theta* = (c/b, [f/b,] kappa_j/b, 1/b); "
        "beyond the report, proved by the tool's own checks"
    ),
}

_LINEAR_VELOCITY = "the method needs velocity to enter linearly (report Ch. 3 assumption W(x2) = M x2, conclusion)"
_SCALAR_VELOCITY = (
    "the method needs velocity to enter linearly, or as the friction tanh(a x2) of Ch. 4 "
    "(report eqs 2.1 and 4.6, conclusion)"
)
_LINEAR_PARAMETERS = (
    "the method needs the unknowns to enter linearly, as theta* times a regressor (report eqs 2.1, 3.1)"
)
_NO_DRIFT = (
    "the report's plants have no known drift: every term of F carries an unknown (report eqs 2.1, 3.1, 4.6); "
    "cancel it in u or give it an unknown"
)
_INPUT = (
    "the method needs one input per velocity, x2' = F + G u with G constant and diagonal (report eq 3.1, conclusion)"
)
_GAIN_CH4 = (
    "report Ch. 4 divides by an unknown input gain b only for the friction form -c x2 - f tanh(a x2) + b u (eq 4.6)"
)


class Obstruction(DesignError):  # noqa: N818 - the issue names it so; it is a DesignError
    """The equations are outside the method: one term breaks one of the report's assumptions (exit 1).

    Parameters
    ----------
    equation : str
        The spec key of the equation, e.g. ``x2_dot[1]``.
    term : str
        The offending term in the spec syntax, e.g. ``p_1*x2[2]*x2[3]``.
    reason : str
        What is wrong with the term, e.g. ``is quadratic in the unmeasured velocity``.
    assumption : str
        The report's assumption it breaks, with its reference.
    rest : dict, optional
        What the rest of the equations (without the offending terms) gives: see :func:`rest_of`.
    """

    def __init__(self, equation: str, term: str, reason: str, assumption: str, rest: dict | None = None):
        self.equation = equation
        self.term = term
        self.reason = reason
        self.assumption = assumption
        self.rest = rest
        self.design: str | None = None  # the spec's name, set by build
        message = f"{equation}: {term} {reason}; {assumption}"
        if rest is not None:
            message += f"; {rest['message']}"
        self.message = message
        super().__init__(message)

    def as_dict(self) -> dict[str, Any]:
        """The ``obstruction`` object of ``derive --json``: equation, term, reason, assumption, message, rest."""
        return {
            "equation": self.equation,
            "term": self.term,
            "reason": self.reason,
            "assumption": self.assumption,
            "message": self.message,
            "rest": self.rest,
        }


@dataclass(frozen=True)
class _Term:
    """One additive term of one equation: ``param * state`` (param 1 for a known term)."""

    eq: int  # 0-based equation index
    param: sp.Expr  # a function of the unknowns only (1: known term)
    state: sp.Expr  # a function of x1, x2 and constants only
    node: Node  # the state part as a syntax tree (the user's own where it could be kept)
    kind: str = ""  # position | velocity | sector | other
    why: str = ""  # for kind == other

    def text(self) -> str:
        return to_text(self.param * self.state)


@dataclass(frozen=True)
class _Problem:
    """An offending term (or input gain) and why."""

    eq: int
    term: str
    reason: str
    assumption: str
    removable: bool  # dropping it leaves a plant that may still be designed


# Syntax trees ----------------------------------------------------------------------------------


def _ast_text(node: Node) -> str:
    """Spec-syntax text of a syntax tree, parenthesised so that it parses back to the same tree."""
    out: dict[int, str] = {}
    for n in postorder(node):  # children first, without Python recursion
        if isinstance(n, Num):
            out[id(n)] = n.text or str(n.value)
        elif isinstance(n, Const):
            out[id(n)] = n.name
        elif isinstance(n, Name):
            out[id(n)] = n.name if n.index is None else f"{n.name}[{n.index}]"
        elif isinstance(n, Call):
            out[id(n)] = f"{n.func}({out[id(n.arg)]})"
        elif isinstance(n, Neg):
            out[id(n)] = f"-({out[id(n.operand)]})"
        else:
            out[id(n)] = f"({out[id(n.left)]}){n.op}({out[id(n.right)]})"
    return out[id(node)]


def _substitute_constants(node: Node, constants: dict[str, Fraction]) -> Node:
    """The tree with every named constant replaced by its number (a fresh tree; the input is kept)."""
    memo: dict[int, Node] = {}
    for n in postorder(node):  # children first, without Python recursion
        if isinstance(n, Name) and n.name in constants and n.index is None:
            v = constants[n.name]
            memo[id(n)] = Num(v, _fraction_text(v))
        elif isinstance(n, BinOp):
            memo[id(n)] = BinOp(n.op, memo[id(n.left)], memo[id(n.right)])
        elif isinstance(n, Call):
            memo[id(n)] = Call(n.func, memo[id(n.arg)])
        elif isinstance(n, Neg):
            memo[id(n)] = Neg(memo[id(n.operand)])
        else:
            memo[id(n)] = n
    return memo[id(node)]


def _fraction_text(v: Fraction) -> str:
    text = repr(float(v))
    return text if Fraction(text) == v else f"{v.numerator}/{v.denominator}"


def _sum_terms(node: Node) -> list[tuple[int, Node]]:
    """The top-level additive terms of a tree with their signs (+1/-1)."""
    out: list[tuple[int, Node]] = []
    stack = [(1, node)]
    while stack:
        sign, n = stack.pop()
        if isinstance(n, BinOp) and n.op in "+-":
            stack.append((sign if n.op == "+" else -sign, n.right))
            stack.append((sign, n.left))
        elif isinstance(n, Neg):
            stack.append((-sign, n.operand))
        else:
            out.append((sign, n))
    return out


def _factors(node: Node) -> list[tuple[str, Node]]:
    """The factors of a product/quotient chain, each with the operator that joins it ('*' first)."""
    out: list[tuple[str, Node]] = []
    n = node
    while isinstance(n, BinOp) and n.op in ("*", "/"):
        out.append((n.op, n.right))
        n = n.left
    out.append(("*", n))
    return out[::-1]


def _product(factors: list[tuple[str, Node]]) -> Node:
    if not factors:
        return Num(Fraction(1), "1")
    op0, node = factors[0]
    if op0 == "/":
        node = BinOp("/", Num(Fraction(1), "1"), node)
    for op, f in factors[1:]:
        node = BinOp(op, node, f)
    return node


# The parsed plant -------------------------------------------------------------------------------


@dataclass
class _Plant:
    """The equations as read: symbols, exact expressions and syntax trees."""

    source: str
    n: int
    texts: tuple[str, ...]
    keys: tuple[str, ...]
    unknowns: dict[str, Unknown]
    constants: dict[str, Fraction]
    trees: list[Node]
    F: list[sp.Expr]  # the whole right-hand side per equation
    x1: list[sp.Symbol]
    x2: list[sp.Symbol]
    u: list[sp.Symbol]
    syms: dict[str, sp.Symbol]  # unknown name -> symbol
    derived: dict[str, sp.Expr] = field(default_factory=dict)  # a plan's parameters in the user's unknowns


def _names(n: int, base: str) -> list[str]:
    return [base] if n == 1 else [f"{base}[{i + 1}]" for i in range(n)]


def _read_plant(root: Table, plant: Table) -> _Plant:
    source = root.source
    n = plant.integer("n", required=False)
    if n is None:
        n = 1
    if n < 1:
        raise plant.err("n", f"must be at least 1, got {n}")
    value = plant.raw("x2_dot")
    if n == 1:
        if isinstance(value, list) and len(value) == 1 and isinstance(value[0], str):
            value = value[0]
        if not isinstance(value, str):
            raise plant.err("x2_dot", f"expected one expression string for n = 1, got {str(value)[:200]}")
        texts: tuple[str, ...] = (value,)
        keys: tuple[str, ...] = ("plant.x2_dot",)
    else:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise plant.err("x2_dot", f"expected an array of {n} expression strings, got {str(value)[:200]}")
        if len(value) != n:
            raise plant.err("x2_dot", f"expected {n} expressions (n = {n}), got {len(value)}")
        texts = tuple(value)
        keys = tuple(f"plant.x2_dot[{i + 1}]" for i in range(n))

    constants: dict[str, Fraction] = {}
    ct = root.table("constants", required=False)
    if ct is not None:
        for name in list(ct.data):
            if not isinstance(name, str) or not _IDENT.fullmatch(name) or name in RESERVED:
                raise ct.err(str(name), f"a constant needs a name that is not reserved ({', '.join(sorted(RESERVED))})")
            constants[name] = Fraction(repr(ct.number(name)))
        ct.done()

    ut = root.table("unknowns")
    unknowns: dict[str, Unknown] = {}
    for name in list(ut.data):
        if not isinstance(name, str) or not _IDENT.fullmatch(name) or name in RESERVED or name in constants:
            raise ut.err(str(name), "an unknown needs an identifier that is neither reserved nor a constant's name")
        unknowns[name] = unknown(name, ut.raw(name), source, f"unknowns.{name}")
    ut.done()
    if not unknowns:
        raise SpecError("declare at least one unknown", source, "unknowns")

    x1 = [ca.SX.sym(v) for v in _names(n, "x1")]
    x2 = [ca.SX.sym(v) for v in _names(n, "x2")]
    u = [ca.SX.sym(v) for v in _names(n, "u")]
    table: dict[str, Any] = {"x1": x1, "x2": x2, "u": u}
    for k in unknowns:
        table[k] = ca.SX.sym(k)
    for k, v in constants.items():
        table[k] = exact(sp.Rational(v.numerator, v.denominator))
    vectors = {"x1", "x2", "u"} if n > 1 else set()
    allowed = ", ".join(sorted(table))

    trees, F = [], []
    for text, key in zip(texts, keys, strict=True):

        def resolve(name: str, index: int | None, key: str = key) -> ca.SX:
            if name not in table:
                raise ExprError(f"unknown symbol {name!r}; allowed: {allowed}")
            v = table[name]
            if isinstance(v, list):
                if name not in vectors:
                    if index is not None:
                        raise ExprError(f"{name!r} is a scalar for n = 1 and cannot be indexed")
                    return v[0]
                if index is None:
                    raise ExprError(f"{name!r} is a vector of {n}; index it as {name}[1]..{name}[{n}]")
                if index > n:
                    raise ExprError(f"index {name}[{index}] is out of range 1..{n}")
                return v[index - 1]
            if index is not None:
                raise ExprError(f"{name!r} is a scalar and cannot be indexed")
            return v

        try:
            tree = parse(text)
            sx = to_casadi(tree, resolve, text)
        except SpecError as exc:
            raise exc.located(source, key) from None
        trees.append(tree)
        F.append(to_sympy([ca.SX(sx)])[0])
    return _Plant(
        source,
        n,
        texts,
        keys,
        unknowns,
        constants,
        trees,
        F,
        [symbol(v) for v in _names(n, "x1")],
        [symbol(v) for v in _names(n, "x2")],
        [symbol(v) for v in _names(n, "u")],
        {k: symbol(k) for k in unknowns},
    )


def _expand(e: sp.Expr) -> sp.Expr:
    return sp.expand(e, power_exp=False, power_base=False, log=False)


def _eq_name(p: _Plant, i: int) -> str:
    return p.keys[i].removeprefix("plant.")


# Step 1: the input -------------------------------------------------------------------------------


def _input_gains(p: _Plant) -> tuple[list[sp.Expr], list[_Problem]]:
    """G_ii per equation (u affine, G diagonal), or the problems; u inside a nonlinearity is a SpecError."""
    gains: list[sp.Expr] = []
    problems: list[_Problem] = []
    for i, F in enumerate(p.F):
        for j, uj in enumerate(p.u):
            d = sp.diff(F, uj)
            if any(_expand(sp.diff(d, uk)) != 0 for uk in p.u):
                bad = next(
                    (t for t in sp.Add.make_args(_expand(F)) if any(_expand(sp.diff(t, uk, 2)) != 0 for uk in p.u)),
                    F,
                )
                raise SpecError(
                    f"u must enter affinely (x2' = F + G u); {to_text(bad)} is nonlinear in {p.u[j].name}",
                    p.source,
                    p.keys[i],
                )
            d = _expand(d)
            if j == i:
                gains.append(d)
            if d == 0:
                continue
            if j != i:
                problems.append(_Problem(i, to_text(d * uj), f"lets {uj.name} act on {_eq_name(p, i)}", _INPUT, False))
            elif d.free_symbols & set(p.x1 + p.x2):
                problems.append(
                    _Problem(i, to_text(d * uj), "has an input gain that depends on the state", _INPUT, False)
                )
        if gains[i] == 0:
            problems.append(_Problem(i, p.u[i].name, f"does not enter {_eq_name(p, i)}", _INPUT, False))
    return gains, problems


# Step 2 and 3: the terms -----------------------------------------------------------------------


def _classify(p: _Plant, state: sp.Expr) -> tuple[str, str]:
    """How a state function depends on the velocity: position | velocity | sector | other (with why)."""
    xs2 = set(p.x2)
    free = state.free_symbols
    if not free & xs2:
        return "position", ""
    coef, rest = state.as_independent(*p.x2, as_Add=False)
    if rest in xs2 and not coef.free_symbols & set(p.x1):
        return "velocity", ""
    if p.n == 1 and isinstance(rest, sp.tanh) and not coef.free_symbols & set(p.x1):
        k, arg = rest.args[0].as_independent(*p.x2, as_Add=False)
        if arg == p.x2[0] and k.is_number and k > 0:
            return "sector", ""
    if state.is_polynomial(*p.x2):
        deg = sp.Poly(state, *p.x2).total_degree()
        if deg >= 2:
            words = {2: "quadratic", 3: "cubic"}
            return "other", f"is {words.get(deg, f'of degree {deg}')} in the unmeasured velocity"
        return "other", "multiplies the unmeasured velocity by a function of the position"
    return "other", "is nonlinear in the unmeasured velocity"


def _kind(p: _Plant, state: sp.Expr) -> tuple[str, str]:
    """The kind shared by every expanded term of ``state`` (``other`` with the first reason otherwise)."""
    found = [_classify(p, t) for t in sp.Add.make_args(_expand(state))]
    kinds = {k for k, _ in found}
    if len(kinds) == 1:
        return found[0] if found[0][0] != "velocity" else ("velocity", "")
    return next(((k, w) for k, w in found if k == "other"), ("other", "mixes kinds of velocity dependence"))


def _terms(p: _Plant, gains: list[sp.Expr]) -> tuple[list[_Term], list[_Problem]]:
    """Every additive term of every F - G u, split as param * state and classified."""
    unknown_syms = set(p.syms.values())
    terms: list[_Term] = []
    problems: list[_Problem] = []
    for i, F in enumerate(p.F):
        drift = _expand(F - gains[i] * p.u[i]) if gains[i] != 0 else F
        drift = _expand(drift.subs({uj: 0 for uj in p.u}))
        found = _structural(p, i, unknown_syms)
        if found is None or _expand(sum((t.param * t.state for t in found), sp.S.Zero) - drift) != 0:
            found = []
            for t in sp.Add.make_args(drift):
                if t == 0:
                    continue
                state, param = t.as_independent(*unknown_syms, as_Add=False)
                found.append(_Term(i, param, state, parse(to_text(state))))
        for t in found:
            if t.param.free_symbols - unknown_syms:
                problems.append(
                    _Problem(
                        i,
                        t.text(),
                        "is not a product of an unknown and a function of the state",
                        _LINEAR_PARAMETERS,
                        True,
                    )
                )
                continue
            if t.param == 1 or not t.param.free_symbols:
                problems.append(_Problem(i, t.text(), "is a known term (no unknown multiplies it)", _NO_DRIFT, True))
                continue
            kind, why = _kind(p, t.state)
            terms.append(dataclasses.replace(t, kind=kind, why=why))
    return terms, problems


def _structural(p: _Plant, i: int, unknown_syms: set[sp.Symbol]) -> list[_Term] | None:
    """The terms of equation i read off its syntax tree (so that regressors keep the user's form).

    None when a term mixes unknowns and state inside one factor, or has several state parts of
    different kinds; the caller then factors the expanded SymPy expression instead.
    """
    names = set(p.unknowns)
    out: list[_Term] = []
    for sign, node in _sum_terms(p.trees[i]):
        used = {n for n, _ in names_in(node)}
        if "u" in used:
            continue  # the input part, checked by _input_gains
        param_f, state_f = [], []
        for op, f in _factors(node):
            fnames = {n for n, _ in names_in(f)}
            if fnames & names and fnames - names - set(p.constants):
                return None
            (param_f if fnames & names else state_f).append((op, f))
        param = _sympy_of(p, _product(param_f)) if param_f else sp.S.One
        state_node = _substitute_constants(_product(state_f), p.constants)
        if sign < 0:
            state_node = Neg(state_node)
        state = _sympy_of(p, state_node)
        if param.free_symbols - unknown_syms or state.free_symbols & unknown_syms:
            return None
        kinds = {_classify(p, t)[0] for t in sp.Add.make_args(_expand(state))}
        if len(kinds) > 1:
            return None
        out.append(_Term(i, param, state, state_node))
    return out


def _sympy_of(p: _Plant, node: Node) -> sp.Expr:
    table: dict[str, ca.SX] = {k: ca.SX.sym(k) for k in p.unknowns}
    for k, v in p.constants.items():
        table[k] = exact(sp.Rational(v.numerator, v.denominator))
    for base in ("x1", "x2", "u"):
        for v in _names(p.n, base):
            table[v] = ca.SX.sym(v)

    def resolve(name: str, index: int | None) -> ca.SX:
        return table[name if index is None or p.n == 1 else f"{name}[{index}]"]

    return to_sympy([ca.SX(to_casadi(node, resolve))])[0]


# Derived parameters: bounds and true values ------------------------------------------------------


def _derived(p: _Plant, name: str, e: sp.Expr) -> Unknown:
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


def _sum_nodes(nodes: list[Node]) -> Node:
    node = nodes[0]
    for nd in nodes[1:]:
        if isinstance(nd, Neg):
            node = BinOp("-", node, nd.operand)
        else:
            node = BinOp("+", node, nd)
    return node


def _grouped(terms: list[_Term], kinds: tuple[str, ...], order: list[sp.Symbol]) -> list[tuple[sp.Expr, list[_Term]]]:
    """Terms of these kinds grouped by parameter, parameters in the order the unknowns were declared."""
    groups: dict[sp.Expr, list[_Term]] = {}
    for t in terms:
        if t.kind in kinds:
            groups.setdefault(t.param, []).append(t)

    def key(e: sp.Expr) -> tuple:
        return (sorted(order.index(s) for s in e.free_symbols), sp.srepr(e))

    return [(e, groups[e]) for e in sorted(groups, key=key)]


def _plan(p: _Plant, gains: list[sp.Expr], terms: list[_Term]) -> tuple[_Plan | None, list[_Problem]]:
    """The procedure for the classified terms, with each of its parameters in the user's unknowns."""
    p.derived.clear()
    plan, problems = _plan_for(p, gains, terms)
    if plan is not None:
        plan = dataclasses.replace(plan, derived=dict(p.derived))
    return plan, problems


def _plan_for(p: _Plant, gains: list[sp.Expr], terms: list[_Term]) -> tuple[_Plan | None, list[_Problem]]:
    order = list(p.syms.values())
    kinds = {t.kind for t in terms}
    unit = all(g == 1 for g in gains)
    if p.n > 1:
        if not unit:
            i = next(i for i, g in enumerate(gains) if g != 1)
            reason = f"has the input gain {to_text(gains[i])}; Ch. 3 takes a unit input gain"
            return None, [_Problem(i, to_text(gains[i] * p.u[i]), reason, _INPUT, False)]
        return _plan_coupled(p, terms, order), []
    g = gains[0]
    if unit and "sector" not in kinds:
        return _plan_scalar(p, terms, order), []
    if not g.free_symbols and g != 1:
        reason = (
            f"has the known input gain {to_text(g)}; Ch. 2 takes x2' = ... + u: write the plant in ({to_text(g)})*u"
        )
        return None, [_Problem(0, to_text(g * p.u[0]), reason, _GAIN_CH4, False)]
    return _plan_rotor(p, g, terms, order)


def _param_unknown(p: _Plant, name: str, e: sp.Expr) -> Unknown:
    """The known bounds of parameter ``e``: the user's own where it is one unknown, else derived."""
    p.derived[name] = e
    for k, s in p.syms.items():
        if e == s:
            return dataclasses.replace(p.unknowns[k], name=name)
    return _derived(p, name, e)


def _plan_scalar(p: _Plant, terms: list[_Term], order: list[sp.Symbol]) -> _Plan:
    texts, unknowns, lines, names = [], {}, [], []
    for e, ts in _grouped(terms, ("position",), order):
        k = len(texts) + 1
        texts.append(_ast_text(_sum_nodes([t.node for t in ts])))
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


def _plan_coupled(p: _Plant, terms: list[_Term], order: list[sp.Symbol]) -> _Plan:
    U, W, th, ph, lines, names = [], [], [], [], [], []
    for kinds, cols, unks, base in ((("position",), U, th, "theta"), (("velocity",), W, ph, "phi")):
        for e, ts in _grouped(terms, kinds, order):
            k = len(cols) + 1
            col = []
            for i in range(p.n):
                nodes = [t.node for t in ts if t.eq == i]
                col.append(_ast_text(_sum_nodes(nodes)) if nodes else "0")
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


def _plan_rotor(
    p: _Plant, g: sp.Expr, terms: list[_Term], order: list[sp.Symbol]
) -> tuple[_Plan | None, list[_Problem]]:
    """Ch. 4 (the rotor class) for -c x2 - f tanh(a x2) + b u; with position terms, or without the
    friction tanh, the tool's extension of Ch. 4 (procedure ``gain``)."""
    c = sp.S.Zero
    f = sp.S.Zero
    slopes = set()
    for t in terms:
        if t.kind == "velocity":
            c -= t.param * (t.state / p.x2[0])
        elif t.kind == "sector":
            coef, th = t.state.as_independent(p.x2[0], as_Add=False)
            slopes.add(th.args[0] / p.x2[0])
            f -= t.param * coef
    if len(slopes) > 1:
        text = ", ".join(sorted(to_text(sp.tanh(s * p.x2[0])) for s in slopes))
        return None, [_Problem(0, text, "are several friction slopes; Ch. 4 has one", _GAIN_CH4, False)]
    b = _derived(p, "b", g)
    if g == 1:
        b = Unknown("b", 1.0, 1.0, 1.0, 1)
    if b.sign is None:
        reason = "has an input gain of unknown sign"
        return None, [
            _Problem(0, to_text(g * p.u[0]), reason, "report Ch. 4 needs the sign of b (§4.1, eq 4.14)", False)
        ]
    c, f = sp.expand(c), sp.expand(f)
    sgn = "positive" if b.sign > 0 else "negative"
    positions = _grouped(terms, ("position",), order)
    if not positions and slopes and c != 0:
        (a,) = slopes
        unknowns = {"b": b, "c": _derived(p, "c", c), "f": _derived(p, "f", f)}
        lines = [
            f"b = {to_text(g)}: the input gain (sign {sgn}); theta_3 estimates 1/b",
            f"c = {to_text(c)}, regressor -x2 (linear in velocity); theta_1 estimates c/b",
            f"f = {to_text(f)}, regressor -tanh({to_text(a)}*x2) (odd, sector-bounded velocity); theta_2 estimates f/b",
        ]
        names = [to_text(sp.simplify(c / g)), to_text(sp.simplify(f / g)), to_text(sp.simplify(1 / g))]
        return _Plan("rotor_friction", {"a": float(a)}, unknowns, lines, names), []
    unknowns: dict[str, Unknown] = {"b": b}
    lines = [f"b = {to_text(g)}: the input gain (sign {sgn})"]
    names: list[str] = []
    k = 0
    if c != 0:
        k += 1
        unknowns["c"] = _derived(p, "c", c)
        lines.append(f"theta_{k} = c/b = {to_text(sp.simplify(c / g))} of sbar = s - x2 (c = {to_text(c)} of -x2)")
        names.append(to_text(sp.simplify(c / g)))
    a = None
    if slopes:
        (a,) = slopes
        k += 1
        unknowns["f"] = _derived(p, "f", f)
        lines.append(
            f"theta_{k} = f/b = {to_text(sp.simplify(f / g))} of tanh(a sbar) (f = {to_text(f)}, a = {to_text(a)})"
        )
        names.append(to_text(sp.simplify(f / g)))
    rho = []
    for j, (e, ts) in enumerate(positions, start=1):
        k += 1
        rho.append(_ast_text(_sum_nodes([t.node for t in ts])))
        unknowns[f"kappa_{j}"] = _derived(p, f"kappa_{j}", e)
        state = to_text(sum((t.state for t in ts), sp.S.Zero))
        lines.append(f"theta_{k} = kappa_{j}/b = {to_text(sp.simplify(e / g))} of rho_{j} = {state} (position only)")
        names.append(to_text(sp.simplify(e / g)))
    k += 1
    lines.append(f"theta_{k} = 1/b = {to_text(sp.simplify(1 / g))} of w = kp e1 + kz zdot - r3")
    names.append(to_text(sp.simplify(1 / g)))
    plant = {"a": None if a is None else float(a), "rho": tuple(rho), "has_c": c != 0}
    return _Plan("gain", plant, unknowns, lines, names), []


def _build_gain(spec: Spec) -> Design:
    """The tool's extension of the Ch. 4 design to position regressors (and to no friction tanh): the
    rotor class's builder with the classified regressors."""
    inner = spec.plant["inner"]
    rho = tuple(lambda x1, text=text: _parse_x1(spec, text, x1) for text in inner["rho"])
    return rotor_friction.build_divided(spec, inner["a"], inner["has_c"], rho, tuple(spec.plant["estimate_names"]))


def _parse_x1(spec: Spec, text: str, x1: ca.SX) -> ca.SX:
    from ...core.expr import parse_casadi

    try:
        return parse_casadi(text, {"x1": x1}, "plant.x2_dot")
    except SpecError as exc:
        raise exc.located(spec.source, "plant.x2_dot") from None


# Reading the spec --------------------------------------------------------------------------------


@dataclass
class _Analysis:
    plan: _Plan | None
    problems: list[_Problem]


def _analyse(p: _Plant) -> tuple[_Analysis, _Analysis | None, list[str]]:
    """The analysis of the whole plant, of the rest without the removable offending terms, and the removed terms."""
    gains, problems = _input_gains(p)
    terms, tproblems = _terms(p, gains)
    problems += tproblems
    for t in terms:
        if t.kind == "other":
            assumption = _LINEAR_VELOCITY if p.n > 1 else _SCALAR_VELOCITY
            problems.append(_Problem(t.eq, t.text(), t.why, assumption, True))
        if t.kind == "sector" and p.n > 1:
            problems.append(
                _Problem(t.eq, t.text(), "is the friction tanh of Ch. 4, which is scalar", _LINEAR_VELOCITY, True)
            )
    used = set()
    for F in p.F:
        used |= F.free_symbols
    for name, s in p.syms.items():
        if s not in used:
            raise SpecError(f"the unknown {name!r} appears in no equation", p.source, f"unknowns.{name}")
    if any(not q.removable for q in problems):
        return _Analysis(None, problems), None, []
    good = [t for t in terms if t.kind in ("position", "velocity", "sector") and not (t.kind == "sector" and p.n > 1)]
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
    p = _read_plant(root, plant)
    whole, rest, removed = _analyse(p)
    use = whole if whole.plan is not None else rest
    data: dict[str, Any] = {
        "n": p.n,
        "x2_dot": p.texts if p.n > 1 else p.texts[0],
        "constants": {k: float(v) for k, v in p.constants.items()},
        "trues": {k: u.true for k, u in p.unknowns.items()},
        "problems": tuple(
            {
                "equation": _eq_name(p, q.eq),
                "term": q.term,
                "reason": q.reason,
                "assumption": q.assumption,
                "removable": q.removable,
            }
            for q in whole.problems
        ),
        "removed": tuple(removed),
        "rest_problems": tuple(
            {"equation": _eq_name(p, q.eq), "term": q.term, "reason": q.reason, "assumption": q.assumption}
            for q in (rest.problems if rest is not None else ())
        ),
    }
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
    if plan.procedure == "coupled":
        design, initial = _read_coupled_numbers(root, p.n, len(plan.unknowns["theta"]), len(plan.unknowns["phi"]))
        return data, plan.unknowns, design, initial
    raw_unknowns = {k: _raw_unknown(u) for k, u in plan.unknowns.items()}
    if plan.procedure == "gain":
        shadow = Table({"unknowns": {}, "design": root.raw("design"), "initial": root.raw("initial")}, root.source, "")
        names = tuple(f"theta_{i + 1}" for i in range(len(plan.estimate_names)))
        shadow.data["unknowns"] = {n: {} for n in names}
        _, design, initial = one_position(shadow, names)
        return data, plan.unknowns, design, initial
    shadow = Table(
        {"unknowns": raw_unknowns, "design": root.raw("design"), "initial": root.raw("initial")}, root.source, ""
    )
    as_toml = {k: list(v) if isinstance(v, tuple) else v for k, v in plan.plant.items()}  # arrays, as TOML gives
    inner_plant = Table(as_toml, root.source, "plant")
    _, _, design, initial = _INNER[plan.procedure].read(shadow, inner_plant)
    return data, plan.unknowns, design, initial


def _raw_unknown(u: Unknown) -> dict:
    out: dict[str, Any] = {k: v for k, v in (("true", u.true), ("lower", u.lower), ("upper", u.upper)) if v is not None}
    if u.sign is not None:
        out["sign"] = "positive" if u.sign > 0 else "negative"
    return out


def _read_coupled_numbers(root: Table, n: int, p: int, q: int) -> tuple[dict, dict]:
    """[design] and [initial] of the Ch. 3 procedure (as the coupled class reads them; p or q may be 0)."""
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("alpha", "eta", "lambda", "nu")}
    design["k"] = design_t.numbers("k", q) if q or design_t.has("k") else ()
    design["gamma_theta"] = design_t.numbers("gamma_theta", p) if p or design_t.has("gamma_theta") else ()
    design["gamma_phi"] = design_t.numbers("gamma_phi", q) if q or design_t.has("gamma_phi") else ()
    for k, v in design.items():
        positive(design_t, k, v)
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.numbers(k, n) for k in ("x1", "x2", "y", "z")}
    uf = init_t.raw("Uf", required=False)
    initial["Uf"] = matrix(uf, p, n, init_t, "Uf") if uf is not None else tuple((0.0,) * n for _ in range(p))
    wh = init_t.raw("W_hat", required=q > 0)
    initial["W_hat"] = matrix(wh, q, n, init_t, "W_hat") if wh is not None else ()
    initial["theta_hat"] = init_t.numbers("theta_hat", p) if p or init_t.has("theta_hat") else ()
    initial["phi_hat"] = init_t.numbers("phi_hat", q) if q or init_t.has("phi_hat") else ()
    init_t.done()
    return design, initial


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
    out = [f"equations: procedure {PROCEDURES[spec.plant['procedure']]}"]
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
        if spec.plant["procedure"] is not None:
            rest = rest_of(spec).as_dict()
        elif spec.plant["removed"]:
            kept = [q for q in problems if not q.get("removable", True)] + list(spec.plant["rest_problems"])
            why = kept[0] if kept else None
            text = f"{why['equation']}: {why['term']} {why['reason']}" if why else "no procedure applies"
            rest = {"message": f"the rest (without {', '.join(spec.plant['removed'])}) does not design: {text}"}
        exc = _problem(problems[0], rest)
        exc.design = spec.name
        raise exc
    if spec.plant["procedure"] == "gain":
        design = _build_gain(spec)
    else:
        design = _INNER[spec.plant["procedure"]].build(_inner(spec))
    # the estimates stand for the user's own parameters (c/m), not the procedure's names
    labels = [c.label for c in design.estimates if c.truth is not None]
    meanings = dict(zip(labels, spec.plant["estimate_names"], strict=True))
    estimates = tuple(dataclasses.replace(c, meaning=meanings.get(c.label, c.meaning)) for c in design.estimates)
    return dataclasses.replace(design, spec=spec, estimates=estimates, notes=(*notes(spec), *design.notes))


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
    return PlantModel(x1, x2, u, p, numeric(accel), names, tuple(values), unknowns)


def claims(run: Any, summary: dict[str, Any]) -> list[Claim]:
    """The claims of the built-in class of the procedure (the scalar class's for the extended Ch. 4)."""
    procedure = run.spec.plant["procedure"]
    return list(_INNER["scalar" if procedure == "gain" else procedure].claims(run, summary))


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
)
