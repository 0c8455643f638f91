"""Reference signals r1..r4 (position, velocity, acceleration, jerk) of a tracking design."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import sympy as sp

from ..core.errors import SpecError
from ..core.expr import parse_casadi
from ..core.roles import Role
from ..core.sympy_bridge import symbol
from .model import DesignBuilder

NAMES = ("r1", "r2", "r3", "r4")


@dataclass(frozen=True, eq=False)
class References:
    """r1..r4 as SX (placeholders, states or zeros) and their chain rule for the split."""

    r: tuple[ca.SX, ca.SX, ca.SX, ca.SX]
    tracking: bool
    keep: tuple[str, ...]

    def derivs(self) -> dict[sp.Symbol, sp.Expr]:
        r"""The chain :math:`\dot r_k = r_{k+1}` (k = 1..3) on SymPy symbols; empty if no reference."""
        if not self.tracking:
            return {}
        return {symbol(NAMES[k]): symbol(NAMES[k + 1]) for k in range(3)}


def build_references(b: DesignBuilder) -> References:
    """Add the spec's reference to the design.

    - ``expression``: r1(t) parsed, r2..r4 its time derivatives by CasADi differentiation.
    - ``velocity_step``: the critically damped generator of report eq 4.42 as controller
      states r1 (integral of r2), r2, r3 = r2', with r4 = r3' = -2 zeta wn r3 - wn^2 (r2 - Omega).
    """
    ref = b.spec.reference
    if ref.kind == "none":
        zero = ca.SX(0)
        return References((zero, zero, zero, zero), False, ())
    if ref.kind == "expression":
        t = b.signal("t", Role.MEASURED)
        try:
            r1 = parse_casadi(ref.r1, {"t": t}, "reference.r1")
        except SpecError as exc:
            raise exc.located(b.spec.source, "reference.r1") from None
        rs = [b.define("r1", "reference", r1, "position reference r1(t)")]
        expr = r1
        for k in range(1, 4):
            expr = ca.jacobian(expr, t)
            rs.append(b.define(NAMES[k], "reference", expr, f"d/dt r{k}"))
        b.dynamics("t", ca.SX(1))
        b.derivative_of.update({NAMES[k]: NAMES[k + 1] for k in range(3)})
        return References(tuple(rs), True, NAMES)
    omega = b.known("Omega", ref.omega)
    wn = b.known("omega_n", ref.omega_n)
    zeta = b.known("zeta", ref.zeta)
    r1, r2, r3 = (b.state(n) for n in NAMES[:3])
    r4 = b.define("r4", "reference", -2 * zeta * wn * r3 - wn**2 * (r2 - omega), "reference jerk r3' (eq 4.42)")
    b.dynamics("r1", r2)
    b.dynamics("r2", r3)
    b.dynamics("r3", r4)
    return References((r1, r2, r3, r4), True, ("r4",))
