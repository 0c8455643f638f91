"""Render a derivation (an :class:`adaptive_of.Derivation`, read through its attributes) as text, JSON and Markdown."""

from __future__ import annotations

from typing import Any

import casadi as ca
import sympy as sp

from .. import plants
from ..core import JSONObject, Role, __version__, escape, latex_name, to_latex, to_sympy, to_text
from . import explain


def _plant_lines(d: Any) -> list[tuple[str, sp.Expr]]:
    design = d.design
    out = []
    for name, expr in design.field:
        if design.symbols.element(name).role in (Role.MEASURED, Role.UNMEASURED):
            out.append((name, to_sympy([expr])[0]))
    return out


def _roles(d: Any) -> dict[str, list[str]]:
    roles: dict[str, list[str]] = {}
    for s in d.design.symbols.elements():
        group = roles.setdefault(s.role.value, [])
        if s.group not in group:
            group.append(s.group)
    return roles


def _unknown_text(d: Any) -> str:
    parts = []
    signs = {}
    for value in d.spec.unknowns.values():
        for u in value if isinstance(value, tuple) else (value,):
            if u.sign is not None:
                signs[u.name] = u.sign
    for name, (lo, hi) in d.design.bounds.items():
        if name in signs and (lo == 0 or hi == 0):
            other = hi if signs[name] > 0 else lo
            strict = f"{name} > 0" if signs[name] > 0 else f"{name} < 0"
            parts.append(strict if other is None else f"{strict}, {name} {'<=' if signs[name] > 0 else '>='} {other:g}")
        elif lo is not None and hi is not None:
            parts.append(f"{lo:g} <= {name} <= {hi:g}")
        elif lo is not None:
            parts.append(f"{name} >= {lo:g}")
        elif hi is not None:
            parts.append(f"{name} <= {hi:g}")
        else:
            parts.append(f"{name} unbounded")
    return ", ".join(parts)


def text(d: Any) -> str:
    """The human-readable derive output."""
    spec = d.spec
    lines = [f"{spec.name}: {escape.terminal(spec.title)}",
             f"  plant class {spec.plant_class}, spec {escape.terminal(spec.source)}", "plant:"]  # fmt: skip
    for name, rhs in _plant_lines(d):
        lines.append(f"  {name}' = {to_text(rhs)}")
    for role, groups in _roles(d).items():
        lines.append(f"  {role}: {', '.join(groups)}")
    lines.append(f"  known of the unknowns: {_unknown_text(d)}")
    lines.append("laws:")
    for name, law in d.laws.items():
        tag = "  (from [laws])" if name in d.design.overridden else ""
        if isinstance(law, list):
            lines.append(f"  {name} = [{', '.join(law)}]{tag}")
        else:
            lines.append(f"  {name} = {law}{tag}")
    lines.append("Lyapunov:")
    lines.append(f"  {d.design.lyapunov.V_text}")
    lines.append(f"  {d.design.lyapunov.claimed_text}")
    for note in d.design.notes:
        lines.append(f"note: {note}")
    for a in d.spec.auto:
        lines.append(f"chosen: {a.key} = {a.value:.6g} ({a.why})")
    lines.append("checks:")
    for c in d.checks:
        lines.append(f"  {'PASS' if c.passed else 'FAIL'} {c.name}: {c.detail}")
    n_ok = sum(c.passed for c in d.checks)
    lines.append(f"{n_ok}/{len(d.checks)} checks passed in {d.seconds:.2f} s")
    return "\n".join(lines)


def as_json(d: Any) -> JSONObject:
    """The machine-readable report of ``derive --json``.

    A plant class may add a ``classification`` (the equations class: procedure, regressors).
    """
    out = {
        "design": d.spec.name,
        "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail} for c in d.checks],
        "laws": d.laws,
        "constraints": [
            {"label": c.label, "inequality": c.text, "values": c.values, "holds": c.holds} for c in d.design.constraints
        ],
        "notes": list(d.design.notes),
        "overridden": sorted(d.design.overridden),
        "seconds": round(d.seconds, 3),
    }
    if d.spec.auto:  # the numbers the tool chose (gamma = "auto", theta_hat = "nominal")
        out["chosen"] = [{"key": a.key, "value": a.value, "how": a.why} for a in d.spec.auto]
    classification = plants.get(d.spec.plant_class).classification(d.spec)
    if classification is not None:
        out["classification"] = classification
    return out


def json_text(d: Any) -> str:
    """:func:`as_json` as indented JSON text (``derivation.json``, ``derive --json``)."""
    return escape.json_text(as_json(d))


#: What a symbol of each role is, for the Symbols section.
_ROLE_MEANING = {
    Role.MEASURED: "measured output: the one signal the controller reads",
    Role.UNMEASURED: "unmeasured state: no law may use it",
    Role.CONTROLLER_STATE: "controller state: integrated by the controller from its update law",
    Role.KNOWN_PARAMETER: "known parameter (value under Numbers)",
    Role.UNKNOWN_PARAMETER: "unknown plant parameter: estimated, never used by a law",
}


def _group(name: str) -> str:
    """``x1[2]`` -> ``x1``: symbols and definitions are listed once per vector."""
    return name.split("[", 1)[0]


def _free_names(exprs: list[sp.Expr]) -> set[str]:
    return {str(x) for e in exprs for x in e.free_symbols}


def _symbol_rows(d: Any, shown: list[sp.Expr]) -> list[str]:
    """Table rows defining every symbol in ``shown`` and, in turn, in the definitions it adds."""
    design = d.design
    defs = {df.name: df for df in design.definitions}
    law_names = {law.name for law in design.laws()}
    groups: dict[str, str] = {}  # group -> role of a symbol, or "" for a definition
    for el in design.symbols.elements():
        groups.setdefault(el.group, el.role.value)
    pending, seen = sorted(_free_names(shown)), set()
    while pending:  # a non-law definition is written out here, so its own symbols need defining too
        group = _group(pending.pop())
        if group in seen:
            continue
        seen.add(group)
        if group in defs and group not in law_names:
            pending.extend(_free_names(to_sympy([defs[group].expr])))
    rows = []
    sizes: dict[str, int] = {}
    for el in design.symbols.elements():
        sizes[el.group] = sizes.get(el.group, 0) + 1
    order = [g for g in groups if g in seen] + [df.name for df in design.definitions if df.name in seen]
    for group in order:
        if group in groups:
            role = next(el.role for el in design.symbols.elements() if el.group == group)
            n = sizes[group]
            what = _ROLE_MEANING[role] + (f"; a vector of {n} entries `{group}[1]` ... `{group}[{n}]`" if n > 1 else "")
        else:
            df = defs[group]
            what = f"{df.kind}: {df.doc}" if df.doc else df.kind
            if df.size is not None:
                what += f"; a vector of {df.size} entries"
            if group in law_names:
                what += " (law below)"
            else:
                what += f": ${latex_name(group)} = {_latex_vec(to_sympy([df.expr]))}$"
        rows.append(f"| ${latex_name(group)}$ | `{group}` | {what.replace('|', chr(92) + '|')} |")
    return rows


def gain_values(d: Any) -> dict[str, list[float]]:
    """The numbers of the design's gains (definitions of kind ``gain``, e.g. kp and kz).

    Parameters
    ----------
    d : Derivation
        A derived design.

    Returns
    -------
    dict
        Gain name -> its entries' values (one for a scalar), from the design's known numbers;
        a gain that depends on anything but known parameters is left out.
    """
    design = d.design
    known = [el for el in design.symbols.elements() if el.name in design.values]
    syms = ca.vertcat(*[el.sx for el in known]) if known else ca.SX(0, 1)
    vals = ca.DM([design.values[el.name] for el in known]) if known else ca.DM(0, 1)
    out = {}
    for df in design.definitions:
        if df.kind != "gain":
            continue
        expr = ca.substitute([design.expand(df.expr)], [syms], [vals])[0]
        if ca.symvar(expr):
            continue
        out[df.name] = [float(v) for v in ca.evalf(expr).full().ravel()]
    return out


def _number_rows(d: Any) -> list[str]:
    design = d.design
    rows = [f"| ${latex_name(name)}$ | `{name}` | {value:.10g} |" for name, value in design.values.items()]
    for name, values in gain_values(d).items():
        law = to_latex(to_sympy([design.definition(name).expr])[0])
        number = ", ".join(f"{v:.10g}" for v in values)
        rows.append(f"| ${latex_name(name)} = {law}$ | `{name}` | {number} |")
    return rows


def _latex_vec(exprs: list[sp.Expr]) -> str:
    if len(exprs) == 1:
        return to_latex(exprs[0])
    return r"\begin{bmatrix}" + r" \\ ".join(to_latex(e) for e in exprs) + r"\end{bmatrix}"


def markdown(d: Any, figures: list[str] | None = None) -> str:
    """The derivation report (``derivation.md``).

    Parameters
    ----------
    d : Derivation
        A derived design.
    figures : list of str, optional
        Paths (relative to the report) of the figures written beside it, linked in a Figures section.

    Returns
    -------
    str
        Markdown: the plant (an ``aligned`` block), a Symbols table defining every symbol of the
        plant, the laws, V and V-dot, a Numbers table (known parameters and the gains they give),
        the laws in LaTeX, V and V-dot, the verdicts and the provenance.
    """
    design = d.design
    out = [f"# Derivation report: {d.spec.name}", "", escape.markdown(d.spec.title), "", "## Plant", ""]
    out.append(f"Plant class `{d.spec.plant_class}`.")
    out.append("")
    plant = _plant_lines(d)
    out.append("$$")
    out.append(r"\begin{aligned}")
    # one equation per line, aligned at "="; renderers need the aligned environment for the line breaks
    out.append(" \\\\\n".join(rf"\dot{{{latex_name(name)}}} &= {to_latex(rhs)}" for name, rhs in plant))
    out.append(r"\end{aligned}")
    out.append("$$")
    out.append("")
    out.append("| role | symbols |")
    out.append("|---|---|")
    for role, groups in _roles(d).items():
        out.append(f"| {role} | {', '.join(f'`{g}`' for g in groups)} |")
    out.append("")
    out.append(f"Known of the unknown parameters: {_unknown_text(d)}.")
    out.append("")
    (V,) = to_sympy([design.lyapunov.V])
    (claimed,) = to_sympy([design.lyapunov.claimed + design.lyapunov.perturbation])
    shown = [rhs for _, rhs in plant] + [e for law in design.laws() for e in to_sympy([law.expr])] + [V, claimed]
    out.append("## Symbols")
    out.append("")
    out.append("Every symbol of the plant, the laws, V and V-dot.")
    out.append("")
    out.append("| symbol | name | what it is |")
    out.append("|---|---|---|")
    out.extend(_symbol_rows(d, shown))
    out.append("")
    out.append("## Numbers")
    out.append("")
    out.append("The known parameters and design constants of the spec, and the gains they give.")
    out.append("")
    out.append("| symbol | name | value |")
    out.append("|---|---|---|")
    out.extend(_number_rows(d))
    out.append("")
    out.extend(explain.number_tables(d))
    out.extend(auto_markdown(d.spec.auto))
    out.append("## Laws")
    out.append("")
    for law in design.laws():
        exprs = to_sympy([law.expr])
        lhs = to_latex(sp.Symbol(law.name))
        out.append(f"- `{law.name}` ({law.kind}; {law.doc}):")
        out.append("")
        out.append(f"  $${lhs} = {_latex_vec(exprs)}$$")
        out.append("")
    out.append("## Lyapunov function")
    out.append("")
    out.append(f"$$V = {to_latex(V)}$$")
    out.append("")
    out.append(f"Claimed along closed-loop trajectories: $$\\dot V = {to_latex(claimed)}$$")
    out.append("")
    out.append(f"`{design.lyapunov.V_text}`; `{design.lyapunov.claimed_text}`")
    out.append("")
    out.extend(explain.beta_steps(d))
    out.extend(explain.lyapunov_steps(d))
    out.extend(explain.sign_steps(d))
    if design.notes:
        out.append("## Notes")
        out.append("")
        out.extend(f"- {n}" for n in design.notes)
        out.append("")
    out.append("## Verdicts")
    out.append("")
    out.append("| check | verdict | detail |")
    out.append("|---|---|---|")
    for c in d.checks:
        detail = c.detail.replace("|", "\\|")
        out.append(f"| {c.name} | {'pass' if c.passed else '**FAIL**'} | {detail} |")
    out.append("")
    out.append(
        f"Provenance: spec {escape.markdown(escape.safe_name(d.spec.source))} SHA-256 `{d.spec.sha256}`; "
        f"adaptive-of {__version__}, "
        f"casadi {ca.__version__}, sympy {sp.__version__}."
    )
    out.append("")
    out.extend(explain.figure_links(figures or []))
    return "\n".join(out)


def auto_markdown(auto: tuple[Any, ...]) -> list[str]:
    """The section of ``derivation.md`` on the numbers the tool chose (``gamma = "auto"``, ``theta_hat =
    "nominal"``): each with how it was chosen; nothing when the spec chose them all."""
    if not auto:
        return []
    out = ["## Numbers the tool chose", "",
           'The spec left these to the tool (`gamma = "auto"`: from the regressors\' size along the nominal loop and '
           'the requirements\' time scale; `theta_hat = "nominal"`: from the unknowns\' nominal values).', "",
           "| key | value | how |", "|---|---|---|"]  # fmt: skip
    out += [f"| `{a.key}` | {a.value:.6g} | {a.why} |" for a in auto]
    return [*out, ""]
