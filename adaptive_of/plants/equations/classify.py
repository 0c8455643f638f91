"""The equations read and classified: the input gains, each term by how it meets the unmeasured velocity."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import casadi as ca
import sympy as sp

from ...core import (
    FUNCTIONS,
    ExprError,
    Neg,
    Node,
    SpecError,
    exact,
    names_in,
    parse,
    symbol,
    to_casadi,
    to_sympy,
    to_text,
)
from ...proof import lemma_odd_nondecreasing
from ...spec import Table, Unknown, unknown
from .obstruction import INPUT, LINEAR_PARAMETERS, NO_DRIFT, Problem
from .syntax import factors, product, substitute_constants, sum_terms, written

#: Names the user may not declare as an unknown or a constant.
RESERVED = frozenset({"x1", "x2", "u", "t", "pi", *FUNCTIONS})
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,47}")


@dataclass(frozen=True)
class Term:
    """One additive term of one equation: ``param * state`` (param 1 for a known term)."""

    eq: int  # 0-based equation index
    param: sp.Expr  # a function of the unknowns only (1: known term)
    state: sp.Expr  # a function of x1, x2 and constants only
    node: Node  # the state part as a syntax tree (the user's own where it could be kept)
    kind: str = ""  # position | velocity | sector | other
    why: str = ""  # for kind == other

    def text(self) -> str:
        return to_text(self.param * self.state)


# The parsed plant -------------------------------------------------------------------------------


@dataclass
class Plant:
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
    measured_gain: sp.Expr | None = None  # h(x1) of an input gain b h(x1) (n = 1), else None


def _names(n: int, base: str) -> list[str]:
    return [base] if n == 1 else [f"{base}[{i + 1}]" for i in range(n)]


def read_plant(root: Table, plant: Table) -> Plant:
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
    return Plant(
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


def _as_written(p: Plant, i: int, uj: sp.Symbol) -> str:
    """The terms of equation i that hold the input ``uj``, printed from the user's own syntax tree."""
    base, _, index = uj.name.partition("[")
    want = (base, int(index[:-1]) if index else None)
    hits = [(sign, n) for sign, n in sum_terms(p.trees[i]) if want in set(names_in(n))]
    if not hits:
        return uj.name
    parts = [("-" if sign < 0 else "+", written(n)) for sign, n in hits]
    head = ("-" if parts[0][0] == "-" else "") + parts[0][1]
    return " ".join([head, *(f"{op} {t}" for op, t in parts[1:])])


def eq_name(p: Plant, i: int) -> str:
    return p.keys[i].removeprefix("plant.")


# Step 1: the input -------------------------------------------------------------------------------


def input_gains(p: Plant) -> tuple[list[sp.Expr], list[Problem]]:
    """G_ii per equation (u affine, G diagonal), or the problems; u inside a nonlinearity is a SpecError."""
    gains: list[sp.Expr] = []
    problems: list[Problem] = []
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
                problems.append(Problem(i, to_text(d * uj), f"lets {uj.name} act on {eq_name(p, i)}", INPUT, False))
            elif d.free_symbols & set(p.x1 + p.x2):
                b, h = sp.factor(d).as_independent(*p.x1, *p.x2, as_Add=False)
                if p.n == 1 and not h.free_symbols & set(p.x2) and not h.free_symbols & set(p.syms.values()):
                    p.measured_gain = h  # G = b h(x1): designed in v = h(x1) u
                    gains[i] = b
                    continue
                problems.append(
                    Problem(i, _as_written(p, i, uj), "has an input gain that depends on the state", INPUT, False)
                )
        if gains[i] == 0:
            problems.append(Problem(i, p.u[i].name, f"does not enter {eq_name(p, i)}", INPUT, False))
    return gains, problems


# Step 2 and 3: the terms -----------------------------------------------------------------------


def _classify(p: Plant, state: sp.Expr) -> tuple[str, str]:
    """How a state function depends on the velocity: position | velocity | sector | other (with why)."""
    xs2 = set(p.x2)
    free = state.free_symbols
    if not free & xs2:
        return "position", ""
    coef, rest = state.as_independent(*p.x2, as_Add=False)
    if rest in xs2 and not coef.free_symbols & set(p.x1):
        return "velocity", ""
    velocities = free & xs2
    if not free & set(p.x1) and len(velocities) == 1:  # a function of one velocity alone (per axis for several)
        (v,) = velocities
        if sector_form(state, v) is not None:
            return "sector", ""
    if p.n > 1 and len(velocities) > 1 and not state.is_polynomial(*p.x2):
        return "other", "couples the velocities of several axes nonlinearly (the sector step takes one axis's own)"
    if state.is_polynomial(*p.x2):
        deg = sp.Poly(state, *p.x2).total_degree()
        if deg >= 2:
            words = {2: "quadratic", 3: "cubic"}
            return "other", f"is {words.get(deg, f'of degree {deg}')} in the unmeasured velocity"
        return "other", "multiplies the unmeasured velocity by a function of the position"
    if len(velocities) == 1 and free == velocities:
        (v,) = velocities
        if _expand(state + state.subs(v, -v)) == 0:
            return "other", "is odd in the unmeasured velocity but not shown monotone (no sector step)"
    return "other", "is nonlinear in the unmeasured velocity"


def sector_form(state: sp.Expr, x2: sp.Symbol) -> tuple[sp.Expr, sp.Expr] | None:
    """``(k, g)`` with ``state == -k g(x2)``, k a non-zero number and g odd and non-decreasing; else None.

    A plain ``x2`` is not a sector term (it is linear in velocity); the proof's own lemma decides.
    """
    if state.free_symbols != {x2} or _expand(sp.diff(state, x2, 2)) == 0:
        return None
    k, g = sp.factor_terms(state).as_coeff_Mul()
    if not k.is_number or k == 0:
        return None
    for sign in (1, -1):
        if lemma_odd_nondecreasing(sign * g, x2):
            return -k * sign, sign * g
    return None


def _kind(p: Plant, state: sp.Expr) -> tuple[str, str]:
    """The kind shared by every expanded term of ``state`` (``other`` with the first reason otherwise)."""
    found = [_classify(p, t) for t in sp.Add.make_args(_expand(state))]
    kinds = {k for k, _ in found}
    if len(kinds) == 1:
        return found[0] if found[0][0] != "velocity" else ("velocity", "")
    return next(((k, w) for k, w in found if k == "other"), ("other", "mixes kinds of velocity dependence"))


def classify_terms(p: Plant, gains: list[sp.Expr]) -> tuple[list[Term], list[Problem]]:
    """Every additive term of every F - G u, split as param * state and classified."""
    unknown_syms = set(p.syms.values())
    terms: list[Term] = []
    problems: list[Problem] = []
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
                found.append(Term(i, param, state, parse(to_text(state))))
        for t in found:
            if t.param.free_symbols - unknown_syms:
                problems.append(
                    Problem(
                        i,
                        t.text(),
                        "is not a product of an unknown and a function of the state",
                        LINEAR_PARAMETERS,
                        True,
                    )
                )
                continue
            if (t.param == 1 or not t.param.free_symbols) and p.n > 1 and not gains[i].free_symbols:
                # through an unknown gain a known term is one more regressor (procedure axes); else it is named
                problems.append(Problem(i, t.text(), "is a known term (no unknown multiplies it)", NO_DRIFT, True))
                continue
            kind, why = _kind(p, t.state)
            if kind == "sector" and p.n > 1 and t.state.free_symbols & set(p.x2) != {p.x2[i]}:
                (v,) = t.state.free_symbols & set(p.x2)
                kind, why = "other", f"is nonlinear in the unmeasured velocity of another axis, {v.name} (the sector "
                why += "step takes the axis's own)"
            terms.append(dataclasses.replace(t, kind=kind, why=why))
    return terms, problems


def _structural(p: Plant, i: int, unknown_syms: set[sp.Symbol]) -> list[Term] | None:
    """The terms of equation i read off its syntax tree (so that regressors keep the user's form).

    None when a term mixes unknowns and state inside one factor, or has several state parts of
    different kinds that the procedures take; the caller then factors the expanded SymPy
    expression instead. A term with a part no procedure takes is kept whole, as written
    (a Stribeck friction is named as the user wrote it, not its tanh part designed).
    """
    names = set(p.unknowns)
    out: list[Term] = []
    for sign, node in sum_terms(p.trees[i]):
        used = {n for n, _ in names_in(node)}
        if "u" in used:
            continue  # the input part, checked by input_gains
        param_f, state_f = [], []
        for op, f in factors(node):
            fnames = {n for n, _ in names_in(f)}
            if fnames & names and fnames - names - set(p.constants):
                return None
            (param_f if fnames & names else state_f).append((op, f))
        param = _sympy_of(p, product(param_f)) if param_f else sp.S.One
        state_node = substitute_constants(product(state_f), p.constants)
        if sign < 0:
            state_node = Neg(state_node)
        state = _sympy_of(p, state_node)
        if param.free_symbols - unknown_syms or state.free_symbols & unknown_syms:
            return None
        kinds = {_classify(p, t)[0] for t in sp.Add.make_args(_expand(state))}
        if len(kinds) > 1 and "other" not in kinds:
            return None  # parts of kinds the procedures take: split them (p*(x1 + x2) is two terms)
        out.append(Term(i, param, state, state_node))
    return out


def _sympy_of(p: Plant, node: Node) -> sp.Expr:
    table: dict[str, ca.SX] = {k: ca.SX.sym(k) for k in p.unknowns}
    for k, v in p.constants.items():
        table[k] = exact(sp.Rational(v.numerator, v.denominator))
    for base in ("x1", "x2", "u"):
        for v in _names(p.n, base):
            table[v] = ca.SX.sym(v)

    def resolve(name: str, index: int | None) -> ca.SX:
        return table[name if index is None or p.n == 1 else f"{name}[{index}]"]

    return to_sympy([ca.SX(to_casadi(node, resolve))])[0]
