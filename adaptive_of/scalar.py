"""Design procedure of report Ch. 2: the scalar plant x2' = theta_1 f(x1) + theta_2 x2 + u."""

from __future__ import annotations

import casadi as ca
import sympy as sp

from .design import (
    Constraint,
    Design,
    DesignBuilder,
    EstimateClaim,
    Lyapunov,
    NegSquare,
)
from .errors import SpecError
from .expr import parse_casadi
from .reference import References, build_references
from .roles import Role
from .spec import Spec
from .split import scalar_split
from .sympy_bridge import symbol, to_casadi, to_sympy1
from .target import target_gains


def split_estimate(b: DesignBuilder, name: str, needed: ca.SX, refs: References, zdot: ca.SX) -> ca.SX:
    """Construct ``beta_<name>`` and ``theta_hat_<name>_dot`` from the needed derivative; return beta's placeholder.

    The split is computed in SymPy (antiderivative and chain rule) and converted to SX,
    written in e1 and zdot where those names exist; verification re-derives it independently.
    """
    keep = refs.keep
    N = to_sympy1(b.expand(needed, keep))
    x1, x2 = symbol("x1"), symbol("x2")
    derivs = refs.derivs()
    for v in N.free_symbols:
        if v in (x1, x2) or v in derivs or not b.symbols.has_element(v.name):
            continue
        if b.symbols.element(v.name).role in (Role.CONTROLLER_STATE, Role.MEASURED):
            if v.name not in b.field_names():
                raise ValueError(f"the split needs d/dt {v.name}, which is not defined yet")
            derivs[v] = to_sympy1(b.expand(b.field_of(v.name), keep))
    zd_expr = to_sympy1(b.expand(zdot, keep))
    r1 = symbol("r1") if refs.tracking else sp.S.Zero
    pretty: dict[sp.Symbol, sp.Expr] = {}
    if refs.tracking:
        pretty[x1] = symbol("e1") + r1
        zd_expr = zd_expr.subs(x1, symbol("e1") + r1)
    (z_of_zdot,) = sp.solve(sp.Eq(symbol("zdot"), zd_expr), symbol("z"))
    pretty[symbol("z")] = z_of_zdot
    split = scalar_split(N, x1, x2, r1, derivs, pretty)
    table = {s.name: s.sx for s in b.symbols.elements()}
    table.update({n: b.placeholder(n) for n in ("e1", "zdot", "r1", "r2", "r3", "r4") if b.has(n)})
    beta = b.define(f"beta_{name}", "beta", to_casadi(split.beta, table), "I&I part of the estimate (split)")
    b.define(f"theta_hat_{name}_dot", "update", to_casadi(split.update, table), "update law: the velocity-free rest")
    return beta


def _parse_f(spec: Spec, x1: ca.SX) -> ca.SX:
    try:
        f = parse_casadi(spec.plant["f"], {"x1": x1}, "plant.f")
    except SpecError as exc:
        raise exc.located(spec.source, "plant.f") from None
    return f


def constraints(spec: Spec) -> tuple[Constraint, ...]:
    """Report eqs 2.24-2.25 on the spec's numbers."""
    d = spec.design
    alpha, eta, lam = d["alpha"], d["eta"], d["lambda"]
    upper = spec.unknowns["theta_2"].upper
    c1 = Constraint(
        "2.24", "eta > alpha > 0", eta > alpha > 0, f"eta = {eta:g}, alpha = {alpha:g}", "design.eta, design.alpha"
    )
    keys = "design.lambda, design.eta, design.alpha, unknowns.theta_2.upper"
    if upper is None:
        c2 = Constraint(
            "2.25",
            "lambda > eta - alpha > max(theta_2_bar, 0)",
            False,
            "no upper bound on theta_2 is given (unknowns.theta_2.upper)",
            keys,
        )
    else:
        c2 = Constraint(
            "2.25",
            "lambda > eta - alpha > max(theta_2_bar, 0)",
            lam > eta - alpha > max(upper, 0.0),
            f"lambda = {lam:g}, eta - alpha = {eta - alpha:g}, theta_2_bar = {upper:g}",
            keys,
        )
    return (c1, c2)


def build(spec: Spec) -> Design:
    """Derive the Ch. 2 design (stabilization 2.54-2.59 or tracking 2.65-2.70) symbolically."""
    b = DesignBuilder(spec)
    x1 = b.signal("x1", Role.MEASURED)
    x2 = b.signal("x2", Role.UNMEASURED)
    z = b.state("z")
    th_hat = [b.state(f"theta_hat_{i}") for i in (1, 2)]
    alpha = b.known("alpha", spec.design["alpha"])
    eta = b.known("eta", spec.design["eta"])
    lam = b.known("lambda", spec.design["lambda"])
    gam = [b.known(f"gamma_{i + 1}", g) for i, g in enumerate(spec.design["gamma"])]
    th = [b.unknown(f"theta_{i}", spec.unknowns[f"theta_{i}"]) for i in (1, 2)]
    refs = build_references(b)
    r1, r2, r3, _ = refs.r

    f = b.define("f", "plant", _parse_f(spec, x1), "regressor f(x1) of the plant")
    e1 = b.define("e1", "signal", x1 - r1, "position error (2.60)") if refs.tracking else x1
    zdot = b.define("zdot", "filter", -lam * z + eta * e1, "position filter z' (2.16, 2.63)")
    kp_sx, kz_sx = target_gains(alpha, eta, lam)
    kp = b.define("kp", "gain", kp_sx, "2.26")
    kz = b.define("kz", "gain", kz_sx, "2.27")
    xhat2 = b.define("xhat2", "signal", r2 - alpha * e1 + zdot, "velocity replacement (2.28)")
    s = b.define("s", "signal", x2 - r2 + alpha * e1 - zdot, "auxiliary variable s = e2 + alpha e1 - zdot (2.21)")
    b.dynamics("z", zdot, "zdot")
    regressors = (f, xhat2)
    needed = [gam[i] * s * regressors[i] for i in range(2)]
    betas = [split_estimate(b, str(i + 1), needed[i], refs, zdot) for i in range(2)]
    u = b.define(
        "u",
        "control",
        -(th_hat[0] + betas[0]) * f - (th_hat[1] + betas[1]) * xhat2 + r3 - kp * e1 - kz * zdot,
        "control law (2.54, 2.65)",
    )
    b.dynamics("x1", x2)
    b.dynamics("x2", th[0] * f + th[1] * x2 + u)
    for i in (1, 2):
        b.dynamics(f"theta_hat_{i}", b.placeholder(f"theta_hat_{i}_dot"), f"theta_hat_{i}_dot")

    tilde = [
        b.define(f"theta_tilde_{i + 1}", "analysis", th_hat[i] + betas[i] - th[i], "estimate error (2.20)")
        for i in range(2)
    ]
    V = 0.5 * s**2 + sum(tilde[i] ** 2 / (2 * gam[i]) for i in range(2))
    rate = eta - alpha - th[1]
    lyap = Lyapunov(
        V=V,
        claimed=-rate * s**2,
        perturbation=ca.SX(0),
        decays=(),
        V_text="V = s^2/2 + sum_i theta_tilde_i^2 / (2 gamma_i)   (2.22)",
        claimed_text="V' = -(eta - alpha - theta_2) s^2   (2.39, 2.72)",
    )
    estimates = tuple(EstimateClaim(f"theta_{i + 1}", th_hat[i] + betas[i], needed[i], "2.30-2.31") for i in range(2))
    return b.finish(lyap, estimates, (NegSquare(rate, s),), constraints(spec))
