"""Design procedure of report Ch. 2: the scalar plant x2' = theta_1 f(x1) + theta_2 x2 + u.

With several regressors, ``f = [f_1, ..., f_m]``, the plant is
x2' = theta_1 f_1(x1) + ... + theta_m f_m(x1) + theta_(m+1) x2 + u: the report's construction
applies term by term (one estimate, beta and update law per unknown), and theta_(m+1) of the
velocity keeps the role of the report's theta_2 in V-dot and in constraint 2.25.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import sympy as sp

from ..core import DesignError, Role, SpecError, numeric, parse_casadi, symbol, to_sympy1
from ..core import sympy_to_casadi as to_casadi
from ..design import (
    Constraint,
    Design,
    DesignBuilder,
    NegSquare,
    References,
    build_references,
    claims_with,
    robust_constraints,
    scalar_split,
    target_gains,
)
from ..spec import Spec, Table, is_builtin, one_position, true_value
from .claims import claim_estimates_settle, claim_regulated, claims_tracking_converges
from .protocol import Claim, PlantModel, RunNumbers, SimplePlantClass


def split_estimate(
    b: DesignBuilder, name: str, needed: ca.SX, refs: References, zdot: ca.SX, axis: int | None = None
) -> ca.SX:
    """Construct ``beta_<name>`` and ``theta_hat_<name>_dot`` from the needed derivative; return beta's placeholder.

    The split is computed in SymPy (antiderivative and chain rule) and converted to SX,
    written in e1 and zdot where those names exist; verification re-derives it independently.
    With ``axis`` (0-based) the split is of that axis of a design of several (x1[i], x2[i], e1[i],
    zdot[i], z[i], r1[i]: ``zdot`` is then that axis's entry), the other axes' signals held.
    """
    keep = refs.keep

    def own(base: str) -> str:
        return base if axis is None else f"{base}[{axis + 1}]"

    N = to_sympy1(b.expand(needed, keep))
    x1, x2 = symbol(own("x1")), symbol(own("x2"))
    derivs = refs.derivs(axis)
    for v in N.free_symbols:
        if v in (x1, x2) or v in derivs or not b.symbols.has_element(v.name):
            continue
        if b.symbols.element(v.name).role in (Role.CONTROLLER_STATE, Role.MEASURED):
            if v.name not in b.field_names():
                raise ValueError(f"the split needs d/dt {v.name}, which is not defined yet")
            derivs[v] = to_sympy1(b.expand(b.field_of(v.name), keep))
    zd_expr = to_sympy1(b.expand(zdot, keep))
    r1 = symbol(own("r1")) if refs.tracking else sp.S.Zero
    pretty: dict[sp.Symbol, sp.Expr] = {}
    if refs.tracking:
        pretty[x1] = symbol(own("e1")) + r1
        zd_expr = zd_expr.subs(x1, symbol(own("e1")) + r1)
    (z_of_zdot,) = sp.solve(sp.Eq(symbol(own("zdot")), zd_expr), symbol(own("z")))
    pretty[symbol(own("z"))] = z_of_zdot
    try:
        split = scalar_split(N, x1, x2, r1, derivs, pretty)
    except DesignError as exc:  # say which file and which estimate, on one line
        raise DesignError(f"{b.spec.source}: beta_{name}: {exc}") from None
    table = {s.name: s.sx for s in b.symbols.elements()}
    for n in ("e1", "zdot", "r1", "r2", "r3", "r4"):
        if b.has(n):  # a placeholder, by element for several axes
            ph = b.placeholder(n)
            table.update({n: ph} if axis is None else {f"{n}[{i + 1}]": ph[i] for i in range(ph.numel())})
    beta = b.define(f"beta_{name}", "beta", to_casadi(split.beta, table), "I&I part of the estimate (split)")
    b.define(f"theta_hat_{name}_dot", "update", to_casadi(split.update, table), "update law: the velocity-free rest")
    return beta


def _parse_f(spec: Spec, x1: ca.SX) -> list[ca.SX]:
    texts = _regressor_texts(spec)
    out = []
    for i, text in enumerate(texts):
        key = "plant.f" if isinstance(spec.plant["f"], str) else f"plant.f[{i + 1}]"
        try:
            out.append(parse_casadi(text, {"x1": x1}, key))
        except SpecError as exc:
            raise exc.located(spec.source, key) from None
    return out


def read(root: Table, plant: Table) -> tuple[dict, dict, dict, dict]:
    """``f`` is one regressor (a string) or several (an array): theta_1..theta_m, theta_(m+1) of x2."""
    value = plant.raw("f")
    if isinstance(value, str):
        f: str | tuple[str, ...] = value
        m = 1
    elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        f = tuple(value)
        m = len(f)
    else:
        got = f"{type(value).__name__} {str(value)[:200]}"
        raise plant.err("f", f"expected a string (an expression) or a non-empty array of expression strings, got {got}")
    unknowns, design, initial = one_position(root, tuple(f"theta_{i}" for i in range(1, m + 2)))
    return {"f": f}, unknowns, design, initial


def constraints(spec: Spec) -> tuple[Constraint, ...]:
    """Report eqs 2.24-2.25 on the spec's numbers (theta_(m+1), of the velocity, in 2.25)."""
    d = spec.design
    alpha, eta, lam = d["alpha"], d["eta"], d["lambda"]
    v = f"theta_{len(_regressor_texts(spec)) + 1}"
    upper = spec.unknowns[v].upper
    c1 = Constraint(
        "2.24", "eta > alpha > 0", eta > alpha > 0, f"eta = {eta:g}, alpha = {alpha:g}", "design.eta, design.alpha"
    )
    keys = f"design.lambda, design.eta, design.alpha, unknowns.{v}.upper"
    text = f"lambda > eta - alpha > max({v}_bar, 0)"
    if upper is None:
        c2 = Constraint("2.25", text, False, f"no upper bound on {v} is given (unknowns.{v}.upper)", keys)
    else:
        c2 = Constraint(
            "2.25",
            text,
            lam > eta - alpha > max(upper, 0.0),
            f"lambda = {lam:g}, eta - alpha = {eta - alpha:g}, {v}_bar = {upper:g}",
            keys,
        )
    return (c1, c2)


def build(spec: Spec) -> Design:
    """Derive the Ch. 2 design (stabilization 2.54-2.59 or tracking 2.65-2.70) symbolically."""
    b = DesignBuilder(spec)
    x1 = b.signal("x1", Role.MEASURED)
    x2 = b.signal("x2", Role.UNMEASURED)
    z = b.state("z")
    fs_sx = _parse_f(spec, x1)
    m = len(fs_sx)
    n = m + 1  # unknowns: theta_1..theta_m of the regressors, theta_(m+1) of the velocity
    th_hat = [b.state(f"theta_hat_{i}") for i in range(1, n + 1)]
    alpha = b.known("alpha", spec.design["alpha"])
    eta = b.known("eta", spec.design["eta"])
    lam = b.known("lambda", spec.design["lambda"])
    gam = [b.known(f"gamma_{i + 1}", g) for i, g in enumerate(spec.design["gamma"])]
    th = [b.unknown(f"theta_{i}", spec.unknowns[f"theta_{i}"]) for i in range(1, n + 1)]
    refs = build_references(b)
    r1, r2, r3, _ = refs.r

    if m == 1:  # one regressor keeps today's name "f"
        fs = [b.define("f", "plant", fs_sx[0], "regressor f(x1) of the plant")]
    else:
        fs = [b.define(f"f_{i + 1}", "plant", e, f"regressor f_{i + 1}(x1) of the plant") for i, e in enumerate(fs_sx)]
    e1 = b.define("e1", "signal", x1 - r1, "position error (2.60)") if refs.tracking else x1
    zdot = b.define("zdot", "filter", -lam * z + eta * e1, "position filter z' (2.16, 2.63)")
    kp_sx, kz_sx = target_gains(alpha, eta, lam)
    kp = b.define("kp", "gain", kp_sx, "2.26")
    kz = b.define("kz", "gain", kz_sx, "2.27")
    xhat2 = b.define("xhat2", "signal", r2 - alpha * e1 + zdot, "velocity replacement (2.28)")
    s = b.define("s", "signal", x2 - r2 + alpha * e1 - zdot, "auxiliary variable s = e2 + alpha e1 - zdot (2.21)")
    b.dynamics("z", zdot, "zdot")
    regressors = (*fs, xhat2)
    needed = [gam[i] * s * regressors[i] for i in range(n)]
    betas = [split_estimate(b, str(i + 1), needed[i], refs, zdot) for i in range(n)]
    certainty = sum(((th_hat[i] + betas[i]) * regressors[i] for i in range(n)), ca.SX(0))
    u = b.define("u", "control", -certainty + r3 - kp * e1 - kz * zdot, "control law (2.54, 2.65)")
    b.dynamics("x1", x2)
    b.dynamics("x2", sum((th[i] * fs[i] for i in range(m)), ca.SX(0)) + th[m] * x2 + u)
    for i in range(1, n + 1):
        b.dynamics(f"theta_hat_{i}", b.placeholder(f"theta_hat_{i}_dot"), f"theta_hat_{i}_dot")

    tilde = [
        b.define(f"theta_tilde_{i + 1}", "analysis", th_hat[i] + betas[i] - th[i], "estimate error (2.20)")
        for i in range(n)
    ]
    rob = b.robust(
        th_hat, betas, tuple(th), [1 / gam[i] for i in range(n)], tilde, e1, r1 if refs.tracking else ca.SX(0)
    )
    V = 0.5 * s**2 + sum(tilde[i] ** 2 / (2 * gam[i]) for i in range(n))
    rate = eta - alpha - th[m]
    lyap, estimates = claims_with(
        rob,
        V,
        "V = s^2/2 + sum_i theta_tilde_i^2 / (2 gamma_i)   (2.22)",
        -rate * s**2,
        f"V' = -(eta - alpha - theta_{n}) s^2",
        "2.39, 2.72",
        "1/gamma_i",
        [(f"theta_{i + 1}", th_hat[i] + betas[i], needed[i], "2.30-2.31", th[i], f"theta_{i + 1}") for i in range(n)],
    )
    return b.finish(lyap, estimates, (NegSquare(rate, s),), constraints(spec) + robust_constraints(spec), rob)


# The plant class (plugin) --------------------------------------------------------------------


def _regressor_texts(spec: Spec) -> tuple[str, ...]:
    f = spec.plant["f"]
    return (f,) if isinstance(f, str) else tuple(f)


def model(spec: Spec) -> PlantModel:
    """x2' = sum_i theta_i f_i(x1) + theta_(m+1) x2 + u with the spec's true thetas."""
    x1, x2, u = ca.SX.sym("x1"), ca.SX.sym("x2"), ca.SX.sym("u")
    fs = []
    for i, text in enumerate(_regressor_texts(spec)):
        try:
            fs.append(parse_casadi(text, {"x1": x1}, "plant.f"))
        except SpecError as exc:
            raise exc.located(spec.source, "plant.f" if len(fs) == 0 and i == 0 else f"plant.f[{i + 1}]") from None
    names = tuple(f"theta_{i + 1}" for i in range(len(fs) + 1))
    p = ca.SX.sym("p", len(names))
    acc = sum((p[i] * f for i, f in enumerate(fs)), ca.SX(0)) + p[len(fs)] * x2 + u
    values = tuple(true_value(spec, n) for n in names)
    return PlantModel(x1, x2, u, p, numeric(acc), names, values, {n: p[i] for i, n in enumerate(names)})


def claims(run: Any, summary: RunNumbers) -> list[Claim]:
    """Report §2.3-2.4: tracking errors and (excited) estimates converge; or regulation and settling."""
    where = "report §2.4.2" if run.tracking else "report §2.4.1"
    if run.tracking:
        return claims_tracking_converges(run, summary, where)
    return [claim_regulated(run, summary, where), claim_estimates_settle(run, summary, where)]


def _figure_ref(spec: Spec, figure: str) -> str | None:
    if figure != "run":
        return None
    if is_builtin(spec, "scalar_stabilization"):
        return "Fig. 2.3"
    if is_builtin(spec, "scalar_tracking"):
        return "Fig. 2.4"
    return None


PLANT_CLASS = SimplePlantClass(
    name="scalar",
    description="x2' = theta_1 f_1(x1) + ... + theta_m f_m(x1) + theta_(m+1) x2 + u (report Ch. 2)",
    read=read,
    build=build,
    model=model,
    claims=claims,
    figure_ref=_figure_ref,
)
