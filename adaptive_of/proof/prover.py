"""The proofs: constraints, realizability, estimate derivatives, the V-dot identity and its sign."""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from functools import cache

import casadi as ca
import numpy as np
import sympy as sp

from ..core import Role, lncosh, nearest_double, symbol, to_sympy, to_text, value_of
from ..core import check as spent
from ..design import (
    REALIZABLE_KINDS,
    Design,
    NegSquare,
    Projected,
    QuadForm,
    Sector,
    projection_layer,
    sign_as_abs,
    zero_by_exponentials,
)
from .interval import Interval, interval
from .laurent import Expander, NotExpandableError

CHECKS = ("constraints", "realizable", "estimate_derivative", "lyapunov_identity", "lyapunov_sign")
#: The sixth check, run only for a design with a robust modification (``[design] robust``).
BOUND_CHECK = "lyapunov_bound"


@dataclass(frozen=True)
class CheckResult:
    """The verdict of one named check, with the reason."""

    name: str
    passed: bool
    detail: str


def _short(expr: sp.Expr, limit: int = 400) -> str:
    text = to_text(expr) if not isinstance(expr, str) else expr
    return text if len(text) <= limit else text[: limit - 3] + "..."


def prove_zero(expr: sp.Expr) -> tuple[bool, sp.Expr]:
    """Decide ``expr == 0`` identically by expansion, then over a common denominator.

    The expansion is tried first exactly over the rationals (:class:`~.laurent.Expander`): a 0
    there is a proof and ends the test; anything else (not 0, or refused) goes on to SymPy's.

    Transcendental atoms (tanh, lncosh, sin, ...) are treated as independent symbols, so a
    True answer is a proof; a False answer returns the simplified residual. A residual with
    trigonometric atoms is retried with them written as exponentials. ``sign(u)`` is
    read as ``|u|/u`` (the derivative of ``u|u|/2``, equal away from u = 0 and by continuity).
    """
    spent()  # the derive's budget: a stop here too, where no signal reaches (a worker thread)
    try:  # exact Laurent expansion first, sign(u) as |u|/u without a common denominator: fast, and 0 is a proof
        if Expander().is_zero(expr):
            return True, sp.S.Zero
    except NotExpandableError:  # oo, 1/0, an unknown object in it: SymPy's own rules decide
        pass
    e = sign_as_abs(expr)
    e = sp.expand(e)
    if e == 0:
        return True, sp.S.Zero
    spent()
    num, den = sp.fraction(sp.together(e))
    num = sp.expand(num)
    if num == 0 or zero_by_exponentials(num):
        return True, sp.S.Zero
    return False, sp.factor_terms(num) / den


@cache
def lemma_lncosh() -> bool:
    r""":math:`|x| + \ln(1 + e^{-2|x|}) - \ln 2 = \ln\cosh x` for x > 0 and x < 0, and
    :math:`\frac{d}{dx}\ln\cosh x = \tanh x` (so SymPy's ``lncosh`` may stand for the CasADi graph)."""
    xp = sp.Symbol("x", positive=True)
    xn = sp.Symbol("x", negative=True)
    pos = sp.simplify((sp.exp(xp + sp.log(1 + sp.exp(-2 * xp)) - sp.log(2)) - sp.cosh(xp)).rewrite(sp.exp))
    neg = sp.simplify((sp.exp(-xn + sp.log(1 + sp.exp(2 * xn)) - sp.log(2)) - sp.cosh(xn)).rewrite(sp.exp))
    y = sp.Symbol("y", real=True)
    der = sp.simplify(sp.diff(sp.log(sp.cosh(y)), y) - sp.tanh(y))
    return pos == 0 and neg == 0 and der == 0


@cache
def lemma_tanh_sum() -> bool:
    r""":math:`(\tanh A + \tanh B)\cosh A \cosh B = \sinh(A + B)` on plain symbols."""
    A, B = sp.symbols("A B", real=True)
    e = (sp.tanh(A) + sp.tanh(B)) * sp.cosh(A) * sp.cosh(B) - sp.sinh(A + B)
    return sp.simplify(sp.expand(sp.expand_trig(e.rewrite(sp.sinh)))) == 0


#: The forms a derivative is tried in, cheapest first, until SymPy's assumptions decide it is >= 0.
_DERIVATIVE_FORMS = (
    lambda d: d,
    lambda d: sp.factor(sp.together(d.rewrite(sp.exp))),
    lambda d: sp.simplify(d.rewrite(sp.exp)),
)


@cache
def lemma_odd_nondecreasing(g: sp.Expr, x: sp.Symbol) -> bool:
    r"""``g`` is odd and non-decreasing on the reals: the sector step of Ch. 4 generalised.

    Odd: :math:`g(x) + g(-x) = 0` by :func:`prove_zero`. Non-decreasing: each additive term of
    g has a derivative that SymPy's assumptions show non-negative for real x (written with
    exponentials where that decides it; ``sign(x)`` read as ``|x|/x``), and a sum of
    non-decreasing terms is non-decreasing. Then :math:`g(A) + g(B) = g(A) - g(-B)` has the
    sign of :math:`A - (-B) = A + B` (or is 0), so :math:`s\,(g(A) + g(B)) \ge 0` when
    :math:`A + B = k s` with k > 0. A False answer is "not shown", not a disproof.
    """
    y = sp.Symbol("y_sector", real=True)
    h = g.subs(x, y)
    if h.free_symbols - {y} or not prove_zero(h + h.subs(y, -y))[0]:
        return False
    for term in sp.Add.make_args(sp.expand(h)):
        d = sign_as_abs(sp.diff(term, y))
        if not any(form(d).is_nonnegative for form in _DERIVATIVE_FORMS):
            return False
    return True


#: The velocities the numeric sector check pairs: 0 and +-10^-4 .. 10^1.5 (60 a decade-spread side).
SECTOR_GRID = np.concatenate([-np.logspace(-4, 1.5, 60)[::-1], [0.0], np.logspace(-4, 1.5, 60)])


def sector_numeric(g: ca.SX, var: ca.SX) -> float:
    r"""The least :math:`(g(A) + g(B))(A + B) / (1 + |A| + |B|)^4` over every pair of :data:`SECTOR_GRID`, by
    CasADi's own evaluation of g: the sector step checked in numbers, independently of the lemma's SymPy proof
    (a value below -1e-12 is a pair that breaks it)."""
    f = ca.Function("g", [var], [g])
    A, B = np.meshgrid(SECTOR_GRID, SECTOR_GRID)
    gv = np.asarray(f.map(SECTOR_GRID.size)(SECTOR_GRID.reshape(1, -1))).ravel()
    gA, gB = np.meshgrid(gv, gv)
    with np.errstate(all="ignore"):
        value = (gA + gB) * (A + B) / (1.0 + np.abs(A) + np.abs(B)) ** 4
    return float(np.min(value)) if np.all(np.isfinite(value)) else -math.inf


def magnitude(exprs: list[ca.SX]) -> list[ca.SX]:
    r"""A bound on the size of the numbers double evaluation of each expression goes through.

    Built instruction by instruction beside the graph: :math:`M(a \pm b) = M(a) + M(b)`,
    :math:`M(ab) = M(a) M(b)`, :math:`M(a/b) = M(a)/|b| + |a| M(b)/b^2` and, for a function,
    :math:`M(h(a)) = |h(a)| + |h'(a)| M(a)`. The rounding error of the evaluation is a small
    multiple of machine epsilon times M, so the numeric cross-check measures disagreement
    against M: an identity with large cancelling terms (a high-degree polynomial beta) is not
    mistaken for a converter fault.
    """
    flat = [e for e in exprs]
    inputs = ca.symvar(ca.vertcat(*flat))
    fun = ca.Function("magnitude", inputs, flat)
    val: dict[int, ca.SX] = {}
    mag: dict[int, ca.SX] = {}
    out: list[ca.SX] = [ca.SX(0)] * len(flat)
    t, w = ca.SX.sym("t"), ca.SX.sym("w")
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        ins = fun.instruction_input(k)
        outs = fun.instruction_output(k)
        if op == ca.OP_INPUT:
            v = inputs[ins[0]]
            val[outs[0]], mag[outs[0]] = v, ca.fabs(v)
            continue
        if op == ca.OP_OUTPUT:
            out[outs[0]] = mag[ins[0]]
            continue
        if op == ca.OP_CONST:
            c = ca.SX(float(fun.instruction_constant(k)))
            val[outs[0]], mag[outs[0]] = c, ca.fabs(c)
            continue
        a = ins[0]
        if len(ins) == 1 or op in (ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_INV, ca.OP_ASSIGN):
            v = ca.SX.unary(op, val[a])
            if op in (ca.OP_NEG, ca.OP_ASSIGN):
                m = mag[a]
            else:
                h = ca.jacobian(ca.SX.unary(op, t), t)
                m = ca.fabs(v) + ca.fabs(ca.substitute(h, t, val[a])) * mag[a]
        else:
            b = ins[1]
            va, vb, ma, mb = val[a], val[b], mag[a], mag[b]
            v = ca.SX.binary(op, va, vb)
            if op in (ca.OP_ADD, ca.OP_SUB):
                m = ma + mb
            elif op == ca.OP_MUL:
                m = ma * mb
            elif op == ca.OP_DIV:
                m = ma / ca.fabs(vb) + ca.fabs(va) * mb / vb**2
            else:
                h = ca.SX.binary(op, t, w)
                da = ca.substitute([ca.jacobian(h, t)], [t, w], [va, vb])[0]
                db = ca.substitute([ca.jacobian(h, w)], [t, w], [va, vb])[0]
                m = ca.fabs(v) + ca.fabs(da) * ma
                if op != ca.OP_CONSTPOW:  # d/dw t**w = t**w log t: nan for t < 0, and w is exact anyway
                    m = m + ca.fabs(db) * mb
        val[outs[0]], mag[outs[0]] = v, m
    return out


class Prover:
    """SymPy and numeric views of one design's closed loop, shared by the checks."""

    def __init__(self, design: Design, seed: int = 0):
        self.design = design
        names = [n for n, _ in design.field]
        exprs = to_sympy([design.expand(e) for _, e in design.field])
        self.field = {symbol(n): e for n, e in zip(names, exprs, strict=True)}
        self.rng = np.random.default_rng(seed)
        self._states = ca.vertcat(*[design.symbols.element(n).sx for n in names])
        self._field_sx = ca.vertcat(*[design.expand(e) for _, e in design.field])

    def sym(self, sx: ca.SX) -> list[sp.Expr]:
        return to_sympy([self.design.expand(sx)])

    def D(self, expr: sp.Expr) -> sp.Expr:
        r"""Time derivative along the closed loop: :math:`\sum_v \partial_v e \cdot \dot v`."""
        # term by term: a sum's terms each hold few of the states, so differentiating each term only by the
        # states in it is O(size), where diff(expr, v) for every state walks the whole sum each time (O(size *
        # states)); the terms' derivatives by v are summed before the product with v-dot, as diff(expr, v) is
        by_state: dict[sp.Symbol, list[sp.Expr]] = {}
        for term in sp.Add.make_args(expr):
            spent()
            for v in term.free_symbols:
                if v in self.field:
                    by_state.setdefault(v, []).append(sp.diff(term, v))
        return sp.Add(*(sp.Add(*parts) * self.field[v] for v, parts in by_state.items()))

    def D_sx(self, sx: ca.SX) -> ca.SX:
        """The same derivative computed by CasADi alone (for the numeric cross-check)."""
        e = self.design.expand(sx)
        return ca.jtimes(e, self._states, self._field_sx)

    def numeric_max(self, lhs: ca.SX, rhs: ca.SX, points: int = 100) -> float:
        """Max over random points of |lhs - rhs| / (1 + |lhs| + |rhs| + M), evaluated by CasADi.

        M (:func:`magnitude`) bounds the intermediate numbers of both evaluations, so that
        rounding in cancelling terms is not read as disagreement.
        """
        lhs = ca.vec(self.design.expand(lhs))
        rhs = ca.vec(self.design.expand(rhs))
        n = lhs.numel()
        mags = magnitude([lhs[i] for i in range(n)] + [rhs[i] for i in range(n)])
        size = ca.vertcat(*mags[:n]) + ca.vertcat(*mags[n:])
        syms = ca.symvar(ca.vertcat(lhs, rhs, size))
        fun = ca.Function("crosscheck", syms, [lhs, rhs, size])
        # every point's draws in the order of one point after the other (the stream of _sample, one
        # double per drawn symbol), then all points in one mapped call
        kinds = [self._sampler(s.name()) for s in syms]
        drawn = [i for i, (fixed, _, _, _) in enumerate(kinds) if fixed is None]
        u = self.rng.random((points, len(drawn)))
        args = []
        col = {i: j for j, i in enumerate(drawn)}
        for i, (fixed, lo, width, scale) in enumerate(kinds):
            if fixed is not None:
                args.append(np.full((1, points), fixed))
            else:
                args.append((scale * (lo + width * u[:, col[i]])).reshape(1, -1))
        # dense doubles: an output that is structurally zero (a term that vanishes, g = 0) is a sparse DM
        # (a list from call(): with no symbol left, fun() with no argument would return a dict)
        a, b, m = (np.asarray(ca.DM(v).full(), dtype=float) for v in fun.map(points).call(args))
        m = np.where(np.isfinite(m), m, 0.0)  # no bound (overflow): fall back to the values alone
        with np.errstate(all="ignore"):  # inf - inf at an extreme spec: nan, reported below
            rel = np.abs(a - b) / (1 + np.abs(a) + np.abs(b) + m)
        if not np.all(np.isfinite(rel)):
            return math.inf
        return float(np.max(rel)) if rel.size else 0.0

    def _sampler(self, name: str) -> tuple[float | None, float, float, float]:
        """How a point draws ``name``: (a fixed value, else None; low, width, scale): scale * U(low, low + width).

        An exact constant is its double, never perturbed; a known parameter stays near the spec's
        value (identities hold for all values); an unknown one has the sign the spec knows; the
        clock of an r1(t) reference is drawn from t >= 0 (a reference is smooth there only).
        """
        known = value_of(name)
        if known is not None:
            return nearest_double(known), 0.0, 0.0, 1.0
        sym = self.design.symbols.element(name)
        if sym.role is Role.KNOWN_PARAMETER:
            return None, 0.8, 1.25 - 0.8, self.design.values[name]
        if sym.role is Role.UNKNOWN_PARAMETER:
            lo, hi = self.design.bounds[name]
            if lo is not None and lo >= 0:
                return None, 0.5, 2.0 - 0.5, 1.0
            if hi is not None and hi <= 0:
                return None, 0.5, 2.0 - 0.5, -1.0
            return None, -2.0, 2.0 - -2.0, 1.0
        if name == "t":
            return None, 0.0, 2.0, 1.0
        return None, -2.0, 2.0 - -2.0, 1.0


def _identity(prover: Prover, lhs: list[sp.Expr], rhs: list[sp.Expr], lhs_sx: ca.SX, rhs_sx: ca.SX) -> tuple[bool, str]:
    """``lhs == rhs`` component by component in SymPy, then one numeric cross-check of the whole vector.

    The cross-check runs once over all components (one graph, shared subexpressions), not once per
    component: a vector of n components costs O(n), not O(n^2).
    """
    for i, (left, right) in enumerate(zip(lhs, rhs, strict=True)):
        ok, residual = prove_zero(left - right)
        if not ok:
            where = f"component {i + 1}: " if len(lhs) > 1 else ""
            x2 = any(s.name.startswith("x2") for s in residual.free_symbols)
            return False, f"{where}residual {_short(residual)}{' (it contains the unmeasured x2)' if x2 else ''}"
    num = prover.numeric_max(lhs_sx, rhs_sx)
    if math.isinf(num):
        return False, "SymPy proves it, but at the spec's numbers CasADi evaluates it to inf or nan"
    if num > 1e-8:
        return False, f"SymPy proves it but CasADi disagrees numerically ({num:.2e}): converter fault"
    return True, f"numeric cross-check {num:.1e}"


def check_constraints(design: Design) -> CheckResult:
    parts = [f"{c.label}: {c.text} [{c.values}] {'holds' if c.holds else 'VIOLATED'}" for c in design.constraints]
    return CheckResult("constraints", all(c.holds for c in design.constraints), "; ".join(parts))


def leak_path(design: Design, name: str) -> list[str] | None:
    """The chain of definitions from ``name`` to an unavailable symbol, if there is one."""
    by_name = {d.name: d for d in design.definitions}
    seen: set[str] = set()

    def walk(n: str) -> list[str] | None:
        if n in seen:
            return None
        seen.add(n)
        for v in ca.symvar(by_name[n].expr):
            vname = v.name()
            if value_of(vname) is not None:  # an exact constant, not a signal
                continue
            if design.symbols.has_element(vname):
                if not design.symbols.element(vname).role.available:
                    return [n, f"{vname} ({design.symbols.element(vname).role.value})"]
                continue
            owner = design.owner(vname)
            if owner is not None:
                sub = walk(owner)
                if sub:
                    return [n, *sub]
        return None

    return walk(name)


def check_realizable(design: Design) -> CheckResult:
    checked = [d for d in design.definitions if d.kind in REALIZABLE_KINDS or d.kind == "reference"]
    leaks = []
    for d in checked:
        path = leak_path(design, d.name)
        if path:
            leaks.append(" <- ".join(path))
    if leaks:
        return CheckResult("realizable", False, "leak: " + "; ".join(leaks))
    used: dict[str, set[str]] = {}
    for d in checked:
        for v in ca.symvar(design.expanded(d.name)):
            if value_of(v.name()) is not None:
                continue
            sym = design.symbols.element(v.name())
            used.setdefault(sym.role.value, set()).add(sym.group)
    roles = "; ".join(f"{role}: {', '.join(sorted(g))}" for role, g in sorted(used.items()))
    return CheckResult("realizable", True, f"{len(checked)} laws use only {roles}")


def check_estimates(design: Design, prover: Prover) -> CheckResult:
    parts, ok_all = [], True
    for claim in design.estimates:
        lhs_list = [prover.D(e) for e in prover.sym(claim.estimate)]
        rhs_list = prover.sym(claim.needed)
        ok, detail = _identity(prover, lhs_list, rhs_list, prover.D_sx(claim.estimate), claim.needed)
        ok_all &= ok
        verdict = "holds" if ok else "FAILS"
        parts.append(f"{claim.label} ({claim.source}) {verdict}: {detail}")
    if not design.estimates:  # a law with nothing adapted (an unknown the law does not need)
        parts.append("no parameter estimates: the design adapts nothing, so there is no update law to check")
    return CheckResult("estimate_derivative", ok_all, "; ".join(parts))


def _uses_lncosh(exprs: list[sp.Expr]) -> bool:
    return any(e.has(lncosh) for e in exprs)


def check_identity(design: Design, prover: Prover) -> CheckResult:
    L = design.lyapunov
    (V,) = prover.sym(L.V)
    (claimed,) = prover.sym(L.claimed)
    (pert,) = prover.sym(L.perturbation)
    Vdot = prover.D(V)
    lemmas = ""
    if _uses_lncosh([V, Vdot]):
        if not lemma_lncosh():
            return CheckResult("lyapunov_identity", False, "lemma ln cosh = stable form failed")
        lemmas = "; lemma |x| + log1p(exp(-2|x|)) - ln 2 = ln cosh x, (ln cosh)' = tanh: proved"
    ok, detail = _identity(prover, [Vdot], [claimed + pert], prover.D_sx(L.V), L.claimed + L.perturbation)
    parts = [f"dV/dt - ({L.claimed_text}) {'== 0' if ok else 'is not 0'}: {detail}"]
    for decay in L.decays:
        sig = prover.sym(decay.signal)
        (rate,) = prover.sym(decay.rate)
        lhs = [prover.D(e) for e in sig]
        dok, ddetail = _identity(
            prover, lhs, [-rate * e for e in sig], prover.D_sx(decay.signal), -decay.rate * decay.signal
        )
        ok &= dok
        parts.append(f"{decay.label} {'holds' if dok else 'FAILS'}: {ddetail}")
    return CheckResult("lyapunov_identity", ok, "; ".join(parts) + lemmas)


def _lower_bound(design: Design, coef: sp.Expr) -> tuple[float | None, str]:
    """Infimum of an expression affine in the unknown parameters, over their known bounds."""
    values = {symbol(k): sp.Rational(repr(v)) for k, v in design.values.items()}
    e = sp.expand(coef.subs(values))
    unknowns = [s for s in e.free_symbols if s.name in design.bounds]
    poly = sp.Poly(e, *unknowns) if unknowns else None
    if poly is not None and poly.total_degree() > 1:
        return None, f"{_short(coef)} is not affine in the unknowns"
    if e.free_symbols - set(unknowns):
        return None, f"{_short(coef)} depends on signals"
    total = e.subs({u: 0 for u in unknowns})
    why = []
    for u in unknowns:
        c = e.coeff(u)
        lo, hi = design.bounds[u.name]
        bound = lo if c > 0 else hi
        if bound is None:
            side = "lower" if c > 0 else "upper"
            return None, f"{u.name} has no known {side} bound"
        total += c * sp.Rational(repr(bound))
        why.append(f"{u.name} {'>=' if c > 0 else '<='} {bound:g}")
    return float(total), ", ".join(why)


def check_sign(design: Design, prover: Prover) -> CheckResult:
    (claimed,) = prover.sym(design.lyapunov.claimed - design.lyapunov.leakage)
    total = sp.S.Zero
    reasons, ok_all = [], True
    for term in design.certificate:
        if isinstance(term, NegSquare):
            (coef,) = prover.sym(term.coef)
            vec = prover.sym(term.vec)
            total += -coef * sum(v**2 for v in vec)
            low, why = _lower_bound(design, coef)
            ok = low is not None and low > 0
            reasons.append(
                f"-({_short(coef)})*|{term.label}|^2 <= 0: coefficient >= {low:.6g} > 0" + (f" ({why})" if why else "")
                if ok
                else f"square term not signed: {why if low is None else f'coefficient can be {low:.6g}'}"
            )
        elif isinstance(term, Sector):
            (gain,) = prover.sym(term.gain)
            (s,) = prover.sym(term.s)
            (A,) = prover.sym(term.A)
            (B,) = prover.sym(term.B)
            (slope,) = prover.sym(term.slope)
            sum_ok, _ = prove_zero(A + B - slope * s)
            low_gain, why_gain = _lower_bound(design, gain)
            low_slope, _ = _lower_bound(design, slope)
            signs_ok = sum_ok and low_gain is not None and low_gain >= 0 and (low_slope or 0) > 0
            gain_text = f"gain >= {low_gain} ({why_gain})" if low_gain is not None else f"gain NOT signed: {why_gain}"
            if term.g is not None:
                (g,) = prover.sym(term.g)
                (var,) = prover.sym(term.var)
                total += -gain * s * (g.subs(var, A) + g.subs(var, B))
                lemma = lemma_odd_nondecreasing(g, var)
                low = sector_numeric(design.numeric(term.g), term.var)
                ok = lemma and signs_ok and low >= -1e-12
                reasons.append(
                    f"-{_short(gain)}*s*(g(A) + g(B)) <= 0 for g(x) = {_short(g.subs(var, symbol('x')))}: lemma g odd "
                    f"and non-decreasing {'proved' if lemma else 'NOT shown'}, so g(A) + g(B) = g(A) - g(-B) has the "
                    f"sign of A + B; A + B == {_short(slope)}*s {'proved' if sum_ok else 'FAILS'}, "
                    f"k = {low_slope} > 0, {gain_text}; in numbers, (g(A) + g(B))(A + B) "
                    + (f">= 0 on all {SECTOR_GRID.size}^2 pairs of A, B in +-[1e-4, 10^1.5] and 0"
                       if low >= -1e-12 else f"< 0 at a pair of A, B (scaled {low:.3g})")
                )  # fmt: skip
                ok_all &= ok
                continue
            total += -gain * s * (sp.tanh(A) + sp.tanh(B))
            ok = lemma_tanh_sum() and signs_ok
            reasons.append(
                f"-{_short(gain)}*s*(tanh(A) + tanh(B)) = -{_short(gain)}*s*sinh({_short(slope)}*s)/(cosh A cosh B)"
                f" <= 0: lemma tanh A + tanh B = sinh(A+B)/(cosh A cosh B) proved, A + B == {_short(slope)}*s "
                f"{'proved' if sum_ok else 'FAILS'}, s*sinh(k s) >= 0 for k = {low_slope} > 0, {gain_text}"
            )
        elif isinstance(term, QuadForm):
            ok, reason, part = _quadform(design, prover, term)
            total += part
            reasons.append(reason)
        elif isinstance(term, Projected):
            ok, reason, part = _projected(design, prover, term)
            total += part
            reasons.append(reason)
        ok_all &= ok
    same, residual = prove_zero(claimed - total)
    if not same:
        return CheckResult("lyapunov_sign", False, f"the claimed V-dot is not the certified sum: {_short(residual)}")
    head = "V-dot <= 0: "
    if not design.lyapunov.leakage.is_zero():  # structurally: no robust term (a proof is not needed to label it)
        head = "V-dot = (certified terms <= 0) + the leakage term, which has no sign (lyapunov_bound bounds it): "
    return CheckResult("lyapunov_sign", ok_all, head + "; ".join(reasons))


@cache
def lemma_projection() -> bool:
    r"""The projection's term :math:`\tilde\theta(\operatorname{Proj} - \tau) = -\tilde\theta(h_+ \max(\tau, 0) + h_-
    \min(\tau, 0))` is :math:`\le 0` for the true value in :math:`[a_\circ, b_\circ]`, decided by SymPy's assumptions
    on each of the three regions of the estimate (:math:`h_\pm \in [0, 1]`; above :math:`b_\circ` only :math:`h_+`
    can be non-zero, below :math:`a_\circ` only :math:`h_-`, between both are 0)."""
    p, q, t, h = sp.symbols("p q t h", nonnegative=True)
    upper = (p + q) * -(h * t)  # theta_hat = b_in + p, theta* = b_in - q, max(tau, 0) = t, h_- = 0
    lower = (-p - q) * -(h * -t)  # theta_hat = a_in - p, theta* = a_in + q, min(tau, 0) = -t, h_+ = 0
    return bool(sp.expand(upper).is_nonpositive and sp.expand(lower).is_nonpositive)


def _projected(design: Design, prover: Prover, term: Projected) -> tuple[bool, str, sp.Expr]:
    """The projection's term in V-dot: each law is Proj of its tau (rebuilt here from the box), the lemma, each
    weight > 0 over the known bounds, and each true value in its inner box (from the declared bounds, or, where
    they are wider, the assumption named and the spec's true value checked)."""
    part = sp.S.Zero
    ok, why = lemma_projection(), []
    known = _known_values(design)
    for k, (lo, hi) in enumerate(term.box):
        (th,) = prover.sym(term.estimates[k])
        (tau,) = prover.sym(term.taus[k])
        (law,) = prover.sym(term.laws[k])
        (w,) = prover.sym(term.weights[k])
        (truth,) = prover.sym(term.truths[k])
        part += w * (th - truth) * (law - tau)
        a_in, b_in, delta = (sp.Rational(repr(v)) for v in projection_layer(lo, hi))
        h_up = sp.Min(sp.Max((th - b_in) / delta, 0), 1)
        h_lo = sp.Min(sp.Max((a_in - th) / delta, 0), 1)
        form, _ = prove_zero(law - (tau - h_up * sp.Max(tau, 0) - h_lo * sp.Min(tau, 0)))
        low, why_w = _lower_bound(design, w)
        box, missing = _unknown_box(design, [truth])
        hull = interval(truth.subs(known), box) if not missing else None
        inside = hull is not None and a_in <= hull[0] and hull[1] <= b_in
        value = float(ca.evalf(design.numeric(term.truths[k]))) if not inside else math.nan
        assumed = not inside and float(a_in) <= value <= float(b_in)
        good = form and low is not None and low > 0 and (inside or assumed)
        ok &= good
        where = (f"theta*_{k + 1} in [{float(hull[0]):.6g}, {float(hull[1]):.6g}] by the declared bounds" if inside
                 else f"theta*_{k + 1} in the inner box ASSUMED (the declared bounds do not confine it), its true "
                      f"value {value:.6g} {'is' if assumed else 'is NOT'} inside")  # fmt: skip
        why.append(f"{k + 1}: box [{lo:g}, {hi:g}], inner [{float(a_in):.6g}, {float(b_in):.6g}], law "
                   f"{'= Proj(tau)' if form else 'NOT Proj(tau)'}, weight >= {low if low is None else f'{low:.6g}'}"
                   f"{'' if low is not None else f' ({why_w})'}, {where}")  # fmt: skip
    reason = (f"sum_k w_k (theta_hat_k - theta*_k)(Proj_k - tau_k) <= 0: lemma (h_+ > 0 only above the inner box, h_- "
              f"only below) {'proved' if lemma_projection() else 'FAILS'}; " + "; ".join(why))  # fmt: skip
    return ok, reason, part


def _quadform(design: Design, prover: Prover, term: QuadForm) -> tuple[bool, str, sp.Expr]:
    A = sp.Matrix([[prover.sym(a)[0] for a in row] for row in term.A])
    blocks = [prover.sym(b) for b in term.blocks]
    m = len(blocks)
    part = -sum(
        A[i, j] * sum(x * y for x, y in zip(blocks[i], blocks[j], strict=True)) for i in range(m) for j in range(m)
    )
    q = m - 1
    diag_ok = all(prove_zero(A[i, j])[0] for i in range(q) for j in range(q) if i != j)
    sym_ok = all(prove_zero(A[i, j] - A[j, i])[0] for i in range(m) for j in range(m))
    if not (diag_ok and sym_ok):
        return False, "A is not symmetric with a diagonal leading block", part
    mu = A[q, q] - sum(A[j, q] ** 2 / A[j, j] for j in range(q))
    det_ok, _ = prove_zero(A.det() - mu * sp.prod([A[j, j] for j in range(q)]))
    lows = [_lower_bound(design, A[j, j]) for j in range(q)]
    k_ok = all(low is not None and low > 0 for low, _ in lows)
    # mu is decreasing in each phi_j^2: its worst case is at |phi_j| = phi_bar_j.
    values = {symbol(k): sp.Rational(repr(v)) for k, v in design.values.items()}
    worst = mu.subs(values)
    why = []
    for s in sorted(worst.free_symbols, key=lambda s: s.name):
        lo, hi = design.bounds.get(s.name, (None, None))
        if lo is None or hi is None:
            return False, f"{s.name} needs a known bound |{s.name}| <= bar for {term.schur_label}", part
        bar = max(abs(lo), abs(hi))
        if sp.expand(sp.diff(worst, s, 1).subs(s, 0)) != 0 or sp.diff(worst, s, 2).subs(values).free_symbols:
            return False, f"Schur complement is not even in {s.name}", part
        worst = worst.subs(s, sp.Rational(repr(bar)))
        why.append(f"|{s.name}| <= {bar:g}")
    mu_min = float(worst)
    ok = k_ok and det_ok and mu_min > 0
    reason = (
        f"-xi^T (A kron I) xi <= 0 with A positive definite: k_j > 0, det A = mu * prod k_j "
        f"{'proved' if det_ok else 'FAILS'} (3.53), Schur complement mu = {_short(mu)} >= {mu_min:.6g} > 0 "
        f"({', '.join(why)}; {term.schur_label})"
    )
    return ok, reason, part


# Robust modifications: the sixth check ---------------------------------------------------


def _unknown_box(design: Design, exprs: list[sp.Expr]) -> tuple[dict[sp.Symbol, Interval], list[str]]:
    """Exact intervals of the unknowns in ``exprs`` from the spec's bounds, and the missing bound keys."""
    box: dict[sp.Symbol, Interval] = {}
    missing: list[str] = []
    for sym_ in sorted(set().union(*(e.free_symbols for e in exprs)), key=lambda v: v.name):
        if sym_.name not in design.bounds:
            continue
        lo, hi = design.bounds[sym_.name]
        missing += [f"unknowns.{sym_.name}.{side}" for side, v in (("lower", lo), ("upper", hi)) if v is None]
        if lo is not None and hi is not None:
            box[sym_] = (sp.Rational(repr(lo)), sp.Rational(repr(hi)))
    return box, missing


def _known_values(design: Design) -> dict[sp.Symbol, sp.Expr]:
    return {symbol(k): sp.Rational(repr(v)) for k, v in design.values.items()}


def _s_rate(design: Design) -> tuple[float | None, str]:
    """k_min: the lower bound of the coefficient of -s^2 in the certificate."""
    for term in design.certificate:
        if isinstance(term, NegSquare) and term.label == "s":
            (coef,) = to_sympy([design.expand(term.coef)])
            return _lower_bound(design, coef)
    return None, "no -k s^2 term in the certificate"


def _up(x: Fraction, root: bool = False, digits: int = 6) -> str:
    """The smallest decimal of ``digits`` significant digits >= x (or >= sqrt(x)): a printed upper bound."""
    if x <= 0:
        return "0"
    guess = math.sqrt(x) if root else float(x)
    exp = math.floor(math.log10(guess)) - digits + 1
    unit = Fraction(10) ** exp
    n = math.ceil(Fraction(guess) / unit) - 1  # start just below, then step up until it bounds x exactly
    while (n * unit) ** (2 if root else 1) < x:
        n += 1
    return f"{float(n * unit):.{digits}g}"


def check_bound_sigma(design: Design, prover: Prover) -> CheckResult:
    r"""V-dot <= -k s^2 [- sector] - (sigma/2)|e|_w^2 + (sigma/2)|theta* - theta_0|_w^2, and its numbers.

    The difference is exhibited as :math:`-\tfrac{\sigma}{2}\sum_i w_i (\hat\theta_i + \beta_i -
    \theta_{0,i})^2` and proved identical; each coefficient is shown >= 0 over the bounds.
    """
    r, L = design.robust, design.lyapunov
    n = len(r.tildes)
    half = r.sigma / 2
    d = [r.true[i] - r.theta_0[i] for i in range(n)]
    nominal = L.claimed - L.leakage
    bound_sx = (
        nominal
        - half * sum((r.weights[i] * r.tildes[i] ** 2 for i in range(n)), ca.SX(0))
        + half * sum((r.weights[i] * d[i] ** 2 for i in range(n)), ca.SX(0))
    )
    cert_sx = -half * sum((r.weights[i] * (r.estimates[i] - r.theta_0[i]) ** 2 for i in range(n)), ca.SX(0))
    (lhs,) = prover.sym(L.claimed)
    (rhs,) = prover.sym(bound_sx + cert_sx)
    ok, detail = _identity(prover, [lhs], [rhs], L.claimed, bound_sx + cert_sx)
    parts = [
        "V-dot = -k s^2 [- sector] - (sigma/2)|e|_w^2 + (sigma/2)|theta* - theta_0|_w^2 (e = theta_hat + beta - theta*)"
        f" - (sigma/2) sum_i w_i (theta_hat_i + beta_i - theta_0_i)^2 {'proved' if ok else 'FAILS'} ({detail})"
    ]
    for i in range(n):
        (coef,) = prover.sym(half * r.weights[i])
        low, why = _lower_bound(design, coef)
        good = low is not None and low >= 0
        ok &= good
        parts.append(
            f"coefficient (sigma/2) w_{i + 1} >= {low:.6g} ({why})" if good else f"w_{i + 1} not signed: {why}"
        )
    known = _known_values(design)
    terms = [sp.together((prover.sym(r.weights[i])[0] * prover.sym(d[i])[0] ** 2).subs(known)) for i in range(n)]
    box, missing = _unknown_box(design, terms)
    k_min, why_k = _s_rate(design)
    if missing:
        parts.append(f"no number: the bound D^2 needs {', '.join(missing)}")
        return CheckResult(BOUND_CHECK, False, "; ".join(parts))
    hulls = [interval(t, box) for t in terms]
    if any(h is None for h in hulls) or k_min is None or k_min <= 0:
        parts.append(f"no number: {'interval arithmetic failed' if k_min else why_k}")
        return CheckResult(BOUND_CHECK, False, "; ".join(parts))
    D2 = Fraction(str(sum((h[1] for h in hulls), sp.S.Zero)))  # exact
    sigma = Fraction(repr(design.values["sigma"]))
    k = Fraction(k_min)
    c_star = max(D2 / 2, sigma * D2 / (4 * k))
    names = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in sorted(design.bounds.items()) if symbol(k) in box)
    parts.append(
        f"D^2 = max |theta* - theta_0|_w^2 <= {_up(D2)} (exact interval arithmetic over {names}; printed bounds "
        f"rounded up); k_min = {k_min:.6g} ({why_k}); so V-dot < 0 outside E = {{k_min s^2 + (sigma/2)"
        f"|e|_w^2 <= (sigma/2) D^2}}, and E lies in |s| <= sqrt(sigma D^2/(2 k_min)) = "
        f"{_up(sigma * D2 / (2 * k), root=True)}, |e|_w <= D = {_up(D2, root=True)}; uniformly "
        f"ultimately bounded: the solutions enter and stay in V <= c* = max(D^2/2, sigma D^2/(4 k_min)) = "
        f"{_up(c_star)}, i.e. |s| <= {_up(2 * c_star, root=True)} and |e|_w <= "
        f"{_up(2 * c_star, root=True)} ultimately"
    )
    w_low = [_lower_bound(design, prover.sym(w)[0])[0] for w in r.weights]
    if all(w is not None and w > 0 for w in w_low):  # in each estimate's own unit: w_i >= w_i,min
        each = ", ".join(f"|e_{i + 1}| <= {_up(2 * c_star / Fraction(w), root=True)}" for i, w in enumerate(w_low))
        parts.append(f"per estimate (w_i >= its lower bound): {each}")
    return CheckResult(BOUND_CHECK, ok, "; ".join(parts))


def check_bound_dead_zone(design: Design) -> CheckResult:
    """Outside the dead zone the law is the proven one; inside, the estimate is frozen and V-dot's rest has no sign.

    Outside (``adapt = 1``, ``e1_dz`` the constant ``e1_edge``) is where the five checks ran.
    Inside (``adapt = 0``, ``e1_dz = e1``) every beta_i is proved to be 0 and
    ``V-dot = claimed - sum_i w_i e_i N_i`` (N_i the needed derivative) is proved.
    """
    r, L = design.robust, design.lyapunov
    n = len(r.tildes)
    parts = [
        f"outside the dead zone (|e1| > width = {r.width_text}) {r.switch} = 1 and {r.clip} = +-width is constant: "
        f"there the laws are exactly the ones the five checks proved (with {r.clip} an arbitrary constant), so "
        f"V-dot = claimed <= 0 for |e1| > width (proved)"
    ]
    inside = design.switched({r.switch: 0, r.clip: r.signal})
    pin = Prover(inside)
    zero = [prove_zero(to_sympy([inside.expanded(b)])[0])[0] for b in r.betas]
    (V,) = pin.sym(L.V)
    needed = [c.needed for c in design.estimates]  # N_i: no switch in it
    rest = inside.expand(L.claimed - sum((r.weights[i] * r.tildes[i] * needed[i] for i in range(n)), ca.SX(0)))
    (rhs,) = to_sympy([rest])
    ok, detail = _identity(pin, [pin.D(V)], [rhs], pin.D_sx(L.V), rest)
    ok &= all(zero)
    frozen = "proved" if all(zero) else f"FAILS for {', '.join(b for b, z in zip(r.betas, zero, strict=True) if not z)}"
    parts.append(
        f"inside (|e1| <= width) theta_hat_dot = 0 and beta_i = 0 ({frozen}), so every estimate in use is frozen "
        f"and V-dot = claimed - sum_i w_i e_i N_i {'proved' if ok else 'FAILS'} ({detail}); that rest "
        f"has no sign: V-dot <= 0 inside the zone is NOT proven, only that the estimates stay where they entered it"
    )
    return CheckResult(BOUND_CHECK, ok, "; ".join(parts))


def verify(design: Design) -> tuple[CheckResult, ...]:
    """Run every check on a design, in the order of :data:`CHECKS`, then :data:`BOUND_CHECK` if robust.

    A dead-zone design is proved on its laws outside the zone (the switch at 1); realizability
    is checked on the laws as they run, switch included.
    """
    rob = design.robust
    proof = design.switched({rob.switch: 1, rob.clip: rob.edge}) if rob is not None and rob.switch else design
    prover = Prover(proof)
    out = [
        check_constraints(proof),
        check_realizable(design),
        check_estimates(proof, prover),
        check_identity(proof, prover),
        check_sign(proof, prover),
    ]
    if rob is not None:
        sigma = rob.kind == "sigma"
        out.append(check_bound_sigma(proof, prover) if sigma else check_bound_dead_zone(design))
    return tuple(out)
