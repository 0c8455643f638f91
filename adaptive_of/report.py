"""Render a Derivation as terminal text, as a JSON object and as a Markdown derivation report."""

from __future__ import annotations

import json
from typing import Any

import casadi as ca
import sympy as sp

from . import __version__
from .pipeline import Derivation
from .roles import Role
from .sympy_bridge import latex_name, to_latex, to_sympy, to_text


def _plant_lines(d: Derivation) -> list[tuple[str, sp.Expr]]:
    design = d.design
    out = []
    for name, expr in design.field:
        if design.symbols.element(name).role in (Role.MEASURED, Role.UNMEASURED):
            out.append((name, to_sympy([expr])[0]))
    return out


def _roles(d: Derivation) -> dict[str, list[str]]:
    roles: dict[str, list[str]] = {}
    for s in d.design.symbols.elements():
        group = roles.setdefault(s.role.value, [])
        if s.group not in group:
            group.append(s.group)
    return roles


def _unknown_text(d: Derivation) -> str:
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


def text(d: Derivation) -> str:
    """The human-readable derive output."""
    lines = [f"{d.spec.name}: {d.spec.title}", f"  plant class {d.spec.plant_class}, spec {d.spec.source}", "plant:"]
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
    lines.append("checks:")
    for c in d.checks:
        lines.append(f"  {'PASS' if c.passed else 'FAIL'} {c.name}: {c.detail}")
    n_ok = sum(c.passed for c in d.checks)
    lines.append(f"{n_ok}/{len(d.checks)} checks passed in {d.seconds:.2f} s")
    return "\n".join(lines)


def as_json(d: Derivation) -> dict[str, Any]:
    """The machine-readable report of ``derive --json``."""
    return {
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


def json_text(d: Derivation) -> str:
    return json.dumps(as_json(d), indent=2)


def _latex_vec(exprs: list[sp.Expr]) -> str:
    if len(exprs) == 1:
        return to_latex(exprs[0])
    return r"\begin{bmatrix}" + r" \\ ".join(to_latex(e) for e in exprs) + r"\end{bmatrix}"


def markdown(d: Derivation) -> str:
    """The derivation report: plant, laws in LaTeX, V and V-dot, verdicts, provenance."""
    design = d.design
    out = [f"# Derivation report: {d.spec.name}", "", d.spec.title, "", "## Plant", ""]
    out.append(f"Plant class `{d.spec.plant_class}`.")
    out.append("")
    out.append("$$")
    out.append(r" \\ ".join(rf"\dot{{{latex_name(name)}}} = {to_latex(rhs)}" for name, rhs in _plant_lines(d)))
    out.append("$$")
    out.append("")
    out.append("| role | symbols |")
    out.append("|---|---|")
    for role, groups in _roles(d).items():
        out.append(f"| {role} | {', '.join(f'`{g}`' for g in groups)} |")
    out.append("")
    out.append(f"Known of the unknown parameters: {_unknown_text(d)}.")
    out.append("")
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
    (V,) = to_sympy([design.lyapunov.V])
    (claimed,) = to_sympy([design.lyapunov.claimed + design.lyapunov.perturbation])
    out.append(f"$$V = {to_latex(V)}$$")
    out.append("")
    out.append(f"Claimed along closed-loop trajectories: $$\\dot V = {to_latex(claimed)}$$")
    out.append("")
    out.append(f"`{design.lyapunov.V_text}`; `{design.lyapunov.claimed_text}`")
    out.append("")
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
        f"Provenance: spec `{d.spec.source}` SHA-256 `{d.spec.sha256}`; adaptive-of {__version__}, "
        f"casadi {ca.__version__}, sympy {sp.__version__}."
    )
    out.append("")
    return "\n".join(out)
