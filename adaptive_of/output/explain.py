"""The derivation's steps, for a student to follow: how each beta was built, how V-dot reduces, the sign lemmas.

Every step is computed from the design (in SymPy, exact) and checked where it is printed: a
step that cannot be shown for a design (a V whose parts the reduction does not solve for) says
so instead of printing an equation that was not checked. The proofs themselves are the prover's
(``derivation.md``'s Verdicts); these sections show the algebra they confirm.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import sympy as sp

from ..core import Role, escape, latex_name, symbol, to_latex, to_sympy1, to_text
from ..design import NegSquare, QuadForm, Sector, tidy
from ..proof import prove_zero

#: Terms of an expression beyond which it is described, not printed.
MAX_TERMS = 40


def _zero(expr: sp.Expr) -> bool:
    """Is ``expr`` identically 0? The prover's own test (a proof when True)."""
    return prove_zero(expr)[0]


def _tex(expr: sp.Expr) -> str:
    if len(sp.Add.make_args(sp.expand(expr))) > MAX_TERMS:
        return r"\text{(" + str(len(sp.Add.make_args(sp.expand(expr)))) + r" terms)}"
    return to_latex(expr)


def _code(expr: sp.Expr) -> str:
    text = to_text(expr)
    return f"`{text}`" if len(text) <= 600 else f"({len(text)} characters)"


@dataclass(eq=False)
class _Loop:
    """The SymPy view of a design the steps need: symbols by role, each definition expanded."""

    design: Any
    measured: list[sp.Symbol] = field(default_factory=list)
    unmeasured: list[sp.Symbol] = field(default_factory=list)

    def __post_init__(self) -> None:
        for el in self.design.symbols.elements():
            if el.role is Role.MEASURED and el.group == "x1":  # the positions (not the clock of an r1(t))
                self.measured.append(symbol(el.name))
            elif el.role is Role.UNMEASURED:
                self.unmeasured.append(symbol(el.name))
        self.field = {symbol(n): to_sympy1(self.design.expand(e)) for n, e in self.design.field}
        # the betas kept as names: V-dot's reduction replaces theta_hat by theta_tilde + theta* - beta, and a
        # beta written out in full would only be expanded to cancel
        self.betas = tuple(d.name for d in self.design.definitions if d.kind == "beta")
        self.field_kept = {symbol(n): self.kept(e) for n, e in self.design.field}

    def kept(self, sx: ca.SX) -> sp.Expr:
        """``sx`` in the plant's and controller's symbols, each beta by its name."""
        expr = ca.SX(sx)
        defs = [d for d in self.design.definitions if d.name not in self.betas]
        for _ in range(len(defs) + 1):  # a definition may use earlier ones: substitute until none is left
            present = {v.name() for v in ca.symvar(expr)}
            todo = [d for d in defs if any(el.name() in present for el in ca.vertsplit(d.placeholder))]
            if not todo:
                break
            expr = ca.substitute([expr], [d.placeholder for d in todo], [d.expr for d in todo])[0]
        return to_sympy1(expr)

    def D_kept(self, expr: sp.Expr) -> sp.Expr:
        """Time derivative along the closed loop of an expression free of the betas."""
        return sp.Add(*(sp.diff(expr, v) * dv for v, dv in self.field_kept.items() if v in expr.free_symbols))

    @functools.cache  # noqa: B019 - one loop per derivation's report, dropped with it
    def signals(self, filters: bool = True) -> list[tuple[sp.Symbol, sp.Expr]]:
        """How the design writes its own states: x1 = e1 + r1 (the position error), and with ``filters``
        z = (eta e1 - zdot)/lambda (a filter's state from its rate), in the order to substitute them."""
        adapted = {self.state_in(c.estimate) for c in self.design.estimates}
        measured, filtered = [], []
        done: set[sp.Symbol] = set()
        for d in self.design.definitions:
            if d.is_vector or d.kind not in ("signal", "filter") or (d.kind == "filter" and not filters):
                continue
            e = sp.expand(self.full(d.placeholder))
            # a filter's rate is solved for its own state (z from zdot), a signal for the measured position
            own = [symbol(st) for st, law in self.design.states if law == d.name and st not in adapted]
            pool = self.measured if d.kind == "signal" else own
            for v in sorted(pool, key=lambda s: s.name):
                c = sp.diff(e, v)
                if v in done or c == 0 or c.free_symbols & set(self.field) or (d.kind == "signal" and c != 1):
                    continue
                done.add(v)
                (measured if d.kind == "signal" else filtered).append(
                    (v, sp.expand((symbol(d.name) - (e - c * v)) / c))
                )
                break
        return filtered + measured

    def pretty(self, expr: sp.Expr, filters: bool = True) -> sp.Expr:
        """``expr`` (in the plant's symbols) written in the design's signals (e1, zdot), collected for reading."""
        for v, e in self.signals(filters):
            expr = expr.xreplace({v: e})
        return tidy(expr)

    def reference(self) -> sp.Expr:
        """The position reference r1 (a state, or an expression of t), or 0 for stabilization."""
        if self.design.symbols.has_element("r1"):
            return symbol("r1")
        if any(d.name == "r1" for d in self.design.definitions):
            return self.full(self.design.definition("r1").placeholder)
        return sp.S.Zero

    def full(self, sx: ca.SX) -> sp.Expr:
        """``sx`` in the plant's and controller's own symbols (every definition substituted)."""
        return to_sympy1(self.design.expand(sx))

    def shown(self, sx: ca.SX) -> sp.Expr:
        """``sx`` as the design writes it (its definitions' names kept)."""
        return to_sympy1(sx)

    def D(self, expr: sp.Expr) -> sp.Expr:
        """Time derivative along the closed loop."""
        return sp.Add(*(sp.diff(expr, v) * dv for v, dv in self.field.items() if v in expr.free_symbols))

    def definition_of(self, sx: ca.SX, kind: str) -> Any:
        """The definition of ``kind`` whose placeholder appears in ``sx``, or None."""
        for v in ca.symvar(ca.SX(sx)):
            owner = self.design.owner(v.name())
            if owner is not None and self.design.definition(owner).kind == kind:
                return self.design.definition(owner)
        return None

    def state_in(self, sx: ca.SX) -> str | None:
        for v in ca.symvar(ca.SX(sx)):
            if self.design.symbols.has_element(v.name()) and (
                    self.design.symbols.element(v.name()).role is Role.CONTROLLER_STATE):  # fmt: skip
                return v.name()
        return None


def _uses(design: Any, names: set[str]) -> list[str]:
    """Rows defining the signals of the design that a shown expression uses, in the design's order."""
    rows = []
    for d in design.definitions:
        if d.name in names and d.kind in ("signal", "filter", "reference", "plant") and not d.is_vector:
            rows.append(f"${latex_name(d.name)} = {to_latex(to_sympy1(d.expr))}$")
    return rows


def beta_steps(d: Any) -> list[str]:
    """Per estimate: the derivative V-dot needs, its velocity part, the integral that gives beta, the update law."""
    loop = _Loop(d.design)
    out = ["## How each estimate was built (Immersion and Invariance)", ""]
    out.append(
        "The Lyapunov argument below needs each estimate in use, $\\hat\\theta_i + \\beta_i$, to change at a rate "
        "$N_i$ that contains the unmeasured velocity. Write $N_i = N_{i,0} + g_i\\,x_2$ (affine in $x_2$). "
        "Choose $\\beta_i$ with $\\partial\\beta_i/\\partial x_1 = g_i$: then $\\dot\\beta_i = g_i x_2 + "
        "\\sum_v (\\partial\\beta_i/\\partial v)\\,\\dot v$ over the measured signals and controller states $v$, "
        "and the update law $\\dot{\\hat\\theta}_i = N_i - \\dot\\beta_i$ is free of $x_2$. Such a $\\beta_i$ is the "
        "integral of $g_i$ over the position error, with the other signals held constant; the tool computes it "
        "in closed form and checks each step below (each `text` line is the same expression in the spec's syntax)."
    )
    out.append("")
    estimates = [c for c in d.design.estimates if c.truth is not None]
    if not estimates:
        out += ["This design estimates nothing: there is no beta to build.", ""]
        return out
    x2s = loop.unmeasured
    x1s = loop.measured
    for i, claim in enumerate(estimates, 1):
        beta_def = loop.definition_of(claim.estimate, "beta")
        state = loop.state_in(claim.estimate)
        out.append(f"### Estimate {i}: {claim.shown} (`{claim.label}`, report eq. {claim.source})")
        out.append("")
        N_shown = loop.shown(claim.needed) if ca.SX(claim.needed).numel() == 1 else None
        N = loop.full(claim.needed) if N_shown is not None else None
        if N is None or beta_def is None or beta_def.is_vector or state is None:
            out += ["The estimate is a vector or has no beta of its own: its derivative is checked by the "
                    "prover (estimate_derivative) and not shown step by step here.", ""]  # fmt: skip
            continue
        truth = to_sympy1(claim.truth)
        th = sp.Symbol(latex_name(state))
        out.append(f"1. What V-dot needs: $\\frac{{d}}{{dt}}({th} + {latex_name(beta_def.name)}) = N_{i} = "
                   f"{_tex(N_shown)}$, the estimate standing for ${to_latex(truth)}$. "
                   f"Text: `N_{i} = {to_text(N)}`")  # fmt: skip
        g = [sp.expand(sp.diff(N, v)) for v in x2s]
        if any(sp.expand(sp.diff(gj, v)) != 0 for gj in g for v in x2s):
            out += [f"   $N_{i}$ is not affine in the velocity: no beta exists (the prover says so).", ""]
            continue
        beta_full = loop.full(beta_def.placeholder)
        gtext = ", ".join(f"$g_{{{i}}} = \\partial N_{i}/\\partial {latex_name(v.name)} = "
                          f"{_tex(loop.pretty(gj, filters=False))}$" for v, gj in zip(x2s, g, strict=True))  # fmt: skip
        out.append(f"2. Its velocity part: {gtext} (velocity-free). Text: `g_{i} = {to_text(g[0])}`"
                   if len(g) == 1 else f"2. Its velocity part: {gtext}.")  # fmt: skip
        sigma = sp.Symbol("sigma")
        r1 = loop.reference()
        refs = [r1] if r1 != 0 else []
        if len(x1s) == 1:
            x1 = x1s[0]
            integrand = g[0].subs(x1, r1 + sigma)
            e1 = sp.Symbol("e_1") if refs else x1
            held = sorted({v.name for v in g[0].free_symbols} - {x1.name}, key=str)
            held_text = ", ".join(f"`{h}`" for h in held) or "nothing"
            at = f"$x_1 = {to_latex(r1)} + \\sigma$" if refs else "$x_1 = \\sigma$"
            inner = _tex(integrand).replace("sigma", "\\sigma ")
            out.append(
                f"3. The integral over the position error from 0 ({at}), with {held_text} held constant: "
                f"$\\beta_{{{i}}} = \\int_0^{{{to_latex(e1)}}} \\left({inner}\\right) d\\sigma = "
                f"{_tex(loop.pretty(beta_full, filters=False))}$. "
                f"Text: `beta_{i} = {to_text(beta_full)}`"
            )
            ok_grad = _zero(sp.diff(beta_full, x1) - g[0])
            ok_zero = _zero(beta_full.subs(x1, r1))
        elif len(x1s) != len(x2s):
            out += ["3. The positions and the velocities differ in number here: beta's construction is checked by the "
                    "prover (estimate_derivative) and not shown step by step.", ""]  # fmt: skip
            continue
        else:
            grads = [sp.diff(beta_full, v) for v in x1s]
            ok_grad = all(_zero(a - b) for a, b in zip(grads, g, strict=True))
            ok_zero = _zero(beta_full.subs({v: 0 for v in x1s}))
            out.append(
                f"3. The potential of $g_{{{i}}}$ (a line integral from 0 along the position): "
                f"$\\beta_{{{i}}} = {_tex(beta_full)}$, whose gradient in the positions is $g_{{{i}}}$ (the Jacobian "
                f"of $g_{{{i}}}$ is symmetric). Text: `beta_{i} = {to_text(beta_full)}`"
            )
        shown_beta = loop.shown(beta_def.expr)
        names = {v.name.split("[")[0] for v in shown_beta.free_symbols}
        subs = _uses(d.design, names)
        out.append(
            f"4. Checked: $\\partial\\beta_{{{i}}}/\\partial x_1 = g_{{{i}}}$ {'holds' if ok_grad else 'FAILS'}, "
            f"$\\beta_{{{i}}} = 0$ at zero position error {'holds' if ok_zero else 'FAILS'}. "
            "Substituting the design's signals"
            + (f" ({', '.join(subs)})" if subs else "")
            + f", the law writes it $\\beta_{{{i}}} = {_tex(shown_beta)}$."
        )
        law = dict(d.design.states).get(state)
        if law is not None:
            update = loop.shown(d.design.definition(law).expr)
            out.append(
                f"5. The update law: $\\dot{{{th}}} = N_{i} - \\dot\\beta_{{{i}}}$, where the $x_2$ terms cancel "
                f"because $\\partial\\beta_{{{i}}}/\\partial x_1 = g_{{{i}}}$: $\\dot{{{th}}} = {_tex(update)}$ "
                "(velocity-free: the realizable check)."
            )
        out.append("")
    return out


def _solve_parts(loop: _Loop, parts: dict[sp.Symbol, sp.Expr], adapted: set[str]) -> dict[sp.Symbol, sp.Expr] | None:
    """For each part p of V, the state it stands in for, solved: x2 = s - (...) for s, theta_hat = ... for an
    estimate's error; None when a part is no such affine function of an unmeasured or an estimate's state."""
    states = set(loop.field)
    out: dict[sp.Symbol, sp.Expr] = {}
    for p, expr in parts.items():
        free = expr.free_symbols & states
        candidates = [v for v in loop.unmeasured if v in free] + sorted(
            (v for v in free if v.name in adapted), key=lambda s: s.name)  # fmt: skip
        for v in candidates:
            c = sp.diff(expr, v)
            if v in out or c == 0 or c.free_symbols & states or sp.diff(expr, v, 2) != 0:
                continue
            out[v] = sp.expand((p - (expr - c * v)) / c)
            break
        else:
            return None
    return out


def _outside_functions(expr: sp.Expr, subs: dict[sp.Symbol, sp.Expr]) -> sp.Expr:
    """``expr`` with ``subs`` made only outside function arguments (tanh(a x2) stays in x2)."""
    funcs = sorted(expr.atoms(sp.Function), key=sp.default_sort_key)
    hidden = {f: sp.Dummy(f"f{k}") for k, f in enumerate(funcs)}
    e = expr.xreplace(hidden).xreplace(subs)
    return e.xreplace({v: k for k, v in hidden.items()})


def lyapunov_steps(d: Any) -> list[str]:
    """V-dot by the chain rule over V's parts, each part's derivative along the loop, the cancellation, the form."""
    design = d.design
    L = design.lyapunov
    loop = _Loop(design)
    out = ["## V-dot, step by step", ""]
    V = loop.shown(L.V)
    part_names = sorted({v.name for v in V.free_symbols if design.owner(v.name) is not None}, key=str)
    parts = {symbol(n): loop.kept(design.definition(design.owner(n)).placeholder) for n in part_names}
    claimed = loop.kept(L.claimed + L.perturbation)
    out.append(f"$$V = {_tex(V)}$$")
    out.append("")
    chain = sp.Add(*(sp.diff(V, p) * sp.Symbol(f"\\dot{{{latex_name(p.name)}}}") for p in parts))
    out.append(f"1. The chain rule over V's parts ({', '.join(f'${latex_name(p.name)}$' for p in parts)}): "
               f"$\\dot V = {to_latex(chain)}$.")  # fmt: skip
    estimates = {loop.state_in(c.estimate): c for c in design.estimates if c.truth is not None}
    solved = _solve_parts(loop, parts, set(estimates)) if parts else None
    if not parts or solved is None or L.decays:
        out += ["", "V's parts are not each solved for one state here (vectors, or decaying perturbations): "
                "the identity is proved by the prover (lyapunov_identity), not reduced step by step.", ""]  # fmt: skip
        return out
    tildes = [p for p in parts if any(p in e.free_symbols and v.name in estimates for v, e in solved.items())]
    lines, contributions = [], {}
    for p, expr in parts.items():
        state = next((v for v, e in solved.items() if p in e.free_symbols), None)
        if state is not None and state.name in estimates:  # an estimate's error: its rate is N (checked above)
            dp = loop.kept(estimates[state.name].needed)
            lines.append(f"   - $\\dot{{{latex_name(p.name)}}} = N$ of the estimate of "
                         f"${to_latex(to_sympy1(estimates[state.name].truth))}$ (a constant), by the construction "
                         "above.")  # fmt: skip
        else:
            dp = loop.D_kept(expr)
        reduced = sp.expand(_outside_functions(sp.expand(dp), solved))
        if state is None or state.name not in estimates:
            shown = sp.collect(sp.expand(loop.pretty(reduced)), [*tildes, *parts], func=sp.factor)
            subs = []
            for v, e in solved.items():
                c = estimates.get(v.name)
                if c is not None:  # theta_hat = theta_tilde + theta* - beta
                    beta = loop.definition_of(c.estimate, "beta")
                    t = next(q for q in tildes if q in e.free_symbols)
                    subs.append(f"${latex_name(v.name)} = {latex_name(t.name)} + {to_latex(to_sympy1(c.truth))}"
                                f" - {latex_name(beta.name)}$")  # fmt: skip
                else:
                    subs.append(f"${latex_name(v.name)} = {to_latex(loop.pretty(e))}$")
            lines.append(f"   - $\\dot{{{latex_name(p.name)}}} = {_tex(shown)}$ along the closed loop, with "
                         f"{', '.join(subs)} substituted. Text: `{p.name}' = {to_text(shown)}`")  # fmt: skip
        contributions[p] = sp.expand(sp.diff(V, p) * reduced)
    out.append("2. Each part's rate, written in V's parts:")
    out += lines
    total = sp.expand(sp.Add(*contributions.values()))
    claimed_r = sp.expand(_outside_functions(sp.expand(claimed), solved))
    # a robust leakage adds terms in the estimate errors on purpose: they are set apart, then added back
    leak = sp.expand(_outside_functions(sp.expand(loop.kept(L.leakage)), solved))
    total = sp.expand(total - leak)
    claimed_r = sp.expand(claimed_r - leak)
    cancel = []
    rest = total
    for t in tildes:
        coef = rest.coeff(t)
        pieces = [f"${to_latex(loop.pretty(c))}$ from ${to_latex(sp.diff(V, p))}\\,\\dot{{{latex_name(p.name)}}}$"
                  for p, c in ((p, contributions[p].coeff(t)) for p in parts) if c != 0]  # fmt: skip
        ok = _zero(coef)
        cancel.append(f"${latex_name(t.name)}$: " + " and ".join(pieces) + (", sum 0" if ok else ", NOT 0"))
        rest = sp.expand(rest - coef * t)
    out.append(
        "3. Substituted and expanded, the terms in each estimate error cancel (this is what the choice of N was "
        "for). Coefficient of " + "; of ".join(cancel) + "."
    )
    same = _zero(rest - claimed_r)
    shown_claim = to_latex(loop.shown(L.claimed + L.perturbation))
    rest_shown = loop.pretty(rest)
    if leak != 0:
        out.append(f"   The robust modification's leakage, ${_tex(loop.pretty(leak))}$, is set apart here and "
                   "added back to the closed form (it is the claimed form's unsigned term).")  # fmt: skip
    out.append(
        f"4. What remains is the closed form: $\\dot V = {_tex(rest_shown)}$ "
        f"({'equal to' if same else 'NOT equal to'} the claimed ${shown_claim}$). Text: `V' = {to_text(rest_shown)}`"
    )
    out.append("")
    return out


def sign_steps(d: Any) -> list[str]:
    """The lemmas the sign argument uses, one per term of the certificate, with the numbers the prover found."""
    design = d.design
    loop = _Loop(design)
    check = next((c for c in d.checks if c.name == "lyapunov_sign"), None)
    detail = check.detail if check is not None else ""
    head, _, rest = detail.partition(": ")
    reasons = rest.split("; ") if rest else []
    out = ["## Why V-dot <= 0 (the sign argument)", ""]
    out.append("The closed form is a sum of terms, each shown non-positive by one lemma over the known bounds "
               "of the unknowns; the lyapunov_sign verdict says which held.")  # fmt: skip
    out.append("")
    for k, term in enumerate(design.certificate, 1):
        why = reasons[k - 1] if k - 1 < len(reasons) else ""
        if isinstance(term, NegSquare):
            coef = loop.shown(term.coef)
            name = latex_name(term.label)
            out.append(f"- **Lemma {k} (a negative square).** $-k\\,|{name}|^2 \\le 0$ for every ${name}$ when "
                       f"$k > 0$. Here $k = {to_latex(coef)}$, whose smallest value over the bounds is what the "
                       f"prover found: {why}.")  # fmt: skip
        elif isinstance(term, Sector) and term.g is None:
            A, B, s = loop.shown(term.A), loop.shown(term.B), loop.shown(term.s)
            sl = to_latex(s)
            out.append(f"- **Lemma {k} (the tanh sector).** $\\tanh A + \\tanh B = \\sinh(A + B)/(\\cosh A "
                       f"\\cosh B)$ (proved on plain symbols), so with $A + B = k\\,{sl}$ and $k > 0$, "
                       f"${sl}(\\tanh A + \\tanh B) = {sl} \\sinh(k {sl})/(\\cosh A \\cosh B) \\ge 0$. Here "
                       f"$A = {to_latex(A)}$, $B = {to_latex(B)}$: {why}.")  # fmt: skip
        elif isinstance(term, Sector):
            g = loop.shown(term.g)
            out.append(
                f"- **Lemma {k} (an odd non-decreasing sector).** If $g$ is odd and non-decreasing, "
                f"$g(A) + g(B) = g(A) - g(-B)$ has the sign of $A + B$; here $g = {to_latex(g)}$: {why}."
            )
        elif isinstance(term, QuadForm):
            out.append(f"- **Lemma {k} (a positive definite form).** $-\\xi^T (A \\otimes I)\\xi \\le 0$ when $A$ is "
                       f"positive definite, shown by its leading block and its Schur complement: {why}.")  # fmt: skip
    if not design.lyapunov.leakage.is_zero():
        out.append("- The robust modification's leakage term has no sign: the lyapunov_bound verdict bounds it.")
    out.append("")
    out.append(f"Verdict: {head or 'no sign check'} ({'holds' if check is not None and check.passed else 'FAILS'}).")
    out.append("")
    return out


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.10g}"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    return escape.markdown(str(value))


def number_tables(d: Any) -> list[str]:
    """The numbers a reader needs beside the symbols: the unknowns (bounds, true values), initial
    conditions, units, the reference and the target (rate, encoder, DAC), each in a table."""
    spec = d.spec
    t = spec.target
    pu = t.position_unit if t is not None else "unit of x1"
    vu = f"{pu}/s"
    out = ["### The unknown parameters", ""]
    out.append("What the design knows of each (its bounds and sign) and the true value the simulations use "
               "(never the design, nor its proof).")  # fmt: skip
    out += ["", "| unknown | stands for | lower bound | upper bound | sign | true value (simulation only) |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    meaning = {c.label: c.shown for c in d.design.estimates}  # an equations spec's theta_1 is its user's p
    for value in spec.unknowns.values():
        for u in value if isinstance(value, tuple) else (value,):
            sign = {1: "positive", -1: "negative"}.get(u.sign, "-")
            what = escape.markdown(meaning.get(u.name, u.name))
            out.append(f"| `{u.name}` | {what} | {_cell(u.lower)} | {_cell(u.upper)} | {sign} | {_cell(u.true)} |")
    out += ["", "### Initial conditions", "", "| state | value | unit |", "|---|---|---|"]
    units = {"x1": pu, "x2": vu, "z": pu}
    for name, value in spec.initial.items():
        out.append(f"| `{name}` | {_cell(value)} | {units.get(name, 'spec units')} |")
    uu = t.u_unit if t is not None else "unit of u"
    out += ["", "### Units", "", "| quantity | unit |", "|---|---|",
            f"| position x1 | {escape.markdown(pu)} |", f"| velocity x2 | {escape.markdown(vu)} |",
            f"| command u | {escape.markdown(uu)} |", "| time t | s |"]  # fmt: skip
    r = spec.reference
    out += ["", "### Reference", "", "| key | value |", "|---|---|", f"| kind | {r.kind} |"]
    for key in ("r1", "omega", "omega_n", "zeta", "value", "of", "order", "bandwidth"):
        v = getattr(r, key)
        if v is not None and not (key == "of" and r.kind != "step"):
            out.append(f"| {key} | {_cell(v)} |")
    if t is not None:
        cpu = t.counts_per_position_unit
        out += ["", "### The target: rate, encoder, DAC", "", "| quantity | value |", "|---|---|",
                f"| sample rate | {t.rate_hz:.10g} Hz |", f"| sample period | {1.0 / t.rate_hz:.10g} s |"]  # fmt: skip
        if t.counts_per_rev is not None:
            out.append(f"| encoder | {t.counts_per_rev} counts per revolution |")
        out.append(f"| counts per {escape.markdown(pu)} | {cpu:.10g} |")
        out.append(f"| one count | {1.0 / cpu:.10g} {escape.markdown(pu)} (floor quantisation) |")
        out.append(f"| DAC full scale | +-{t.dac_max} codes = +-{t.u_max:.10g} {escape.markdown(uu)} |")
        out.append(f"| one DAC code | {t.u_max / t.dac_max:.10g} {escape.markdown(uu)} |")
    out.append("")
    return out


def figure_links(figures: list[str]) -> list[str]:
    """The section linking the figures a run wrote beside this report, each by its path."""
    if not figures:
        return []
    out = ["## Figures", "", "Written beside this report by the same run:", ""]
    out += [f"- [{escape.markdown(f)}]({f})" for f in figures]
    out.append("")
    return out
