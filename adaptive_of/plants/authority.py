"""The actuator's authority: the command that holds the reference, against a one-sided actuator's range.

The report's proofs assume the command the law asks for is applied: no saturation. A one-sided
actuator (a thrust, a MEMS drive's V^2, a brake's current: ``[target] u_min``) makes that an
assumption about the task, since the law must be able to push both ways about the command that
holds the plant on its reference: the holding command plus the adaptive part. So, for an
asymmetric range, the design carries the constraint ``u_min < u_hold < u_max`` over every plant
the spec's bounds allow, and says how much authority is left on each side.

``u_hold`` solves ``x2' = F(x1, x2, p) + G(p) u`` on the reference: ``G u_hold = r3 - F(r1, r2)``,
with (r1, r2, r3) the set-point (the step's value or 0 at rest; a velocity set-point's r2) or, for an
r1(t) reference, r1(t) and its derivatives for every t >= 0. Its range is an exact interval
enclosure (:func:`adaptive_of.proof.interval.interval`) over the unknowns' declared bounds (and t in
[0, oo)): sound, so a constraint that holds holds for every such plant, and conservative, so it may
ask for bounds a user did not declare (it names them).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import sympy as sp

from ..core import SpecError, parse_casadi, symbol, to_sympy
from ..design import Constraint
from ..proof import interval
from ..spec import Spec, Unknown
from .protocol import PlantModel

LABEL = "authority"


def _bounds(spec: Spec) -> dict[str, tuple[float | None, float | None]]:
    """The declared bounds of the plant model's parameters, by name (the class's own, else its unknowns')."""
    given = spec.plant.get("bounds") if hasattr(spec.plant, "get") else None
    if given is not None:
        return dict(given)
    out: dict[str, tuple[float | None, float | None]] = {}
    for value in spec.unknowns.values():
        for u in value if isinstance(value, tuple) else (value,):
            if isinstance(u, Unknown):
                out[u.name] = (u.lower, u.upper)
    return out


def _rational(v: float | None, infinite: sp.Expr) -> sp.Expr:
    return infinite if v is None else sp.Rational(repr(float(v)))


def _reference(spec: Spec, n: int) -> tuple[list[sp.Expr], list[sp.Expr | None], list[sp.Expr], str]:
    """(r1, r2, r3) per axis on the reference (r1 None: any position, under a velocity set-point) and its words."""
    ref = spec.reference
    zero = [sp.S.Zero] * n
    if ref.kind == "none":
        return zero, zero, zero, "at rest at x1 = 0"
    if ref.velocity:
        v = sp.Rational(repr(float(ref.setpoint)))
        return [None] * n, [v] * n, zero, f"at the velocity set-point r2 = {float(ref.setpoint):g}"
    if ref.kind == "step":
        values = ref.value if isinstance(ref.value, tuple) else (ref.value,) * n
        r1 = [sp.Rational(repr(float(v))) for v in values]
        return r1, zero, zero, "at the set-point r1 = " + ", ".join(f"{float(v):g}" for v in values)
    texts = ref.r1 if isinstance(ref.r1, tuple) else (ref.r1,) * n
    t = ca.SX.sym("t")
    r1 = [to_sympy([parse_casadi(text, {"t": t}, "reference.r1")])[0] for text in texts]
    ts = symbol("t")
    return r1, [sp.diff(r, ts) for r in r1], [sp.diff(r, ts, 2) for r in r1], "on r1(t) for every t >= 0"


def holding_command(spec: Spec, model: PlantModel) -> tuple[list[sp.Expr], dict[sp.Symbol, tuple], list[str]]:
    """u_hold per axis as an expression of the parameters and t, the box it ranges over, and the words for it."""
    x1 = [symbol(model.x1[i].name()) for i in range(model.n)]
    x2 = [symbol(model.x2[i].name()) for i in range(model.n2)]
    us = [symbol(model.u[i].name()) for i in range(int(model.u.numel()))]
    # the parameters under the user's names (m, not p_0), for the constraint's text
    named = {symbol(model.p[i].name()): sp.Symbol(name, real=True) for i, name in enumerate(model.p_names)}
    accel = [a.subs(named) for a in to_sympy([model.accel])]
    r1, r2, r3, where = _reference(spec, model.n)
    bounds = _bounds(spec)
    box: dict[sp.Symbol, tuple] = {}
    fixed: dict[sp.Symbol, sp.Expr] = {}
    for i, name in enumerate(model.p_names):
        s = named[symbol(model.p[i].name())]
        if name in bounds:
            lo, hi = bounds[name]
            box[s] = (_rational(lo, -sp.oo), _rational(hi, sp.oo))
        else:  # a known constant of the plant (the rotor's tanh slope): its value
            fixed[s] = sp.Rational(repr(float(model.p_values[i])))
    box[symbol("t")] = (sp.S.Zero, sp.oo)
    holds = []
    for i, a in enumerate(accel):
        a = a.subs(fixed)
        G = sp.diff(a, us[i])
        F = sp.expand(a - G * us[i])
        at = {x2[k]: r2[k] for k in range(len(x2)) if k < len(r2)}
        at.update({x1[k]: r1[k] for k in range(len(x1)) if r1[k] is not None})
        # one fraction, its numerator expanded: m*(g + w/m) would be enclosed as m*[g + w/m_hi, g + w/m_lo]
        num, den = sp.fraction(sp.cancel((r3[i] - F.subs(at)) / G.subs(at)))
        holds.append(sp.expand(num) / den)
    names = [
        f"{name} in [{_end(box[s][0])}, {_end(box[s][1])}]"
        for s, name in ((named[symbol(model.p[i].name())], name) for i, name in enumerate(model.p_names))
        if name in bounds
    ]
    return holds, box, [where, *names]


def _end(v: sp.Expr) -> str:
    return "oo" if v == sp.oo else "-oo" if v == -sp.oo else f"{float(v):g}"


def authority_constraint(spec: Spec, model_of: Callable[[Spec], PlantModel]) -> Constraint | None:
    """The constraint ``u_min < u_hold < u_max`` of a one-sided (asymmetric) actuator; None for a symmetric one.

    It holds when every axis's holding command ranges, over the declared bounds, strictly inside the
    actuator's range; its values say the range of u_hold and the authority left,
    ``min(u_max - u_hold, u_hold - u_min)``. Not a spec error: a design whose set-point needs more than
    the actuator gives fails its constraints check (exit 1).
    """
    target = spec.target
    if target is None or target.symmetric:
        return None
    lo_u, hi_u = sp.Rational(repr(float(target.u_low))), sp.Rational(repr(float(target.u_max)))
    unit = "" if target.u_unit == "counts" else f" {target.u_unit}"
    keys = "target.u_min, target.u_max, reference, unknowns (the holding command's range)"
    text = "u_min < u_hold < u_max: the command holding the reference leaves authority both ways (one-sided actuator)"
    try:
        holds, box, words = holding_command(spec, model_of(spec))
    except SpecError as exc:  # the plant's model needs what the spec does not give (a true value)
        return Constraint(LABEL, text, False, f"the holding command is not computed: {exc.message}", keys,
                          invalid_spec=False)  # fmt: skip
    parts, ok, margin, short = [], True, None, set()
    for i, h in enumerate(holds):
        name = "u_hold" if len(holds) == 1 else f"u_hold[{i + 1}]"
        enc = interval(h, box, zero_ends_open=True)
        if enc is None or not all(v.is_finite for v in enc):
            ok = False
            parts.append(f"{name} = {h} is not bounded over the declared bounds (declare the unknowns' bounds)")
            continue
        lo, hi = enc
        side = min(hi_u - hi, lo - lo_u)
        margin = side if margin is None else min(margin, side)
        if hi_u - hi <= 0:
            short.add("more than u_max")
        if lo - lo_u <= 0:  # a u_min > 0 above what the set-point needs (a brake's least current)
            short.add("less than u_min")
        ok &= bool(side > 0)
        parts.append(f"{name} = {h} in [{float(lo):.6g}, {float(hi):.6g}]{unit}")
    range_text = f"u_min = {float(lo_u):g}, u_max = {float(hi_u):g}{unit}"
    if margin is not None:
        range_text += f"; authority min(u_max - u_hold, u_hold - u_min) = {float(margin):.6g}{unit}"
        if margin <= 0:
            range_text += f" (the set-point needs {' and '.join(sorted(short))}: the actuator cannot give it)"
    values = "; ".join([*parts, f"{words[0]}, over " + (", ".join(words[1:]) or "no unknown"), range_text])
    return Constraint(LABEL, text, ok, values, keys, invalid_spec=False)
