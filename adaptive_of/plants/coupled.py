"""Design procedure of report Ch. 3: n coupled plants x2' = sum theta_i U_i(x1) + sum phi_j W_j(x2) + u."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp

from ..core import DesignError, Role, SpecError, numeric, parse_casadi, symbol, to_sympy, value_of
from ..design import (
    Constraint,
    Decay,
    Design,
    DesignBuilder,
    EstimateClaim,
    Lyapunov,
    QuadForm,
    integrability_obstacle,
    target_gains,
)
from ..spec import (
    Spec,
    Table,
    expressions,
    initial_estimates,
    is_builtin,
    learning_rates,
    matrix,
    positive,
    true_value,
    unknown_list,
)
from .claims import asymptotic, claim_estimates_settle, claim_regulated
from .protocol import Claim, PlantModel, RunNumbers, SimplePlantClass


def _columns(spec: Spec, key: str, var: str, sx: ca.SX) -> list[ca.SX]:
    cols = []
    for j, col in enumerate(spec.plant[key]):
        entries = []
        for i, text in enumerate(col):
            try:
                entries.append(parse_casadi(text, {var: sx}, f"plant.{key}", frozenset({var})))
            except SpecError as exc:
                raise exc.located(spec.source, f"plant.{key}[{j + 1}][{i + 1}]") from None
        cols.append(ca.vertcat(*entries))
    return cols


def _linear_maps(spec: Spec, W: list[ca.SX], x2: ca.SX) -> list[ca.SX]:
    """W_j(x2) = M_j x2 with a constant matrix M_j (report 3.3-3.4), or a SpecError.

    M_j is kept as SX so that exact constants (0.3 is 3/10) stay exact in the proof; it may hold
    no symbol but those constants.
    """
    maps = []
    zero = ca.DM.zeros(x2.shape)
    for j, col in enumerate(W):
        M = ca.jacobian(col, x2)
        at0 = numeric(ca.substitute(col, x2, zero))
        free = [v for v in ca.symvar(M) if value_of(v.name()) is None]
        if free or ca.symvar(at0) or float(ca.norm_inf(ca.evalf(at0))) != 0.0:
            raise SpecError(
                f"W[{j + 1}] must be linear in x2, W(x2) = M x2; got {col}", spec.source, f"plant.W[{j + 1}]"
            )
        maps.append(M)
    return maps


def read(root: Table, plant: Table) -> tuple[dict, dict, dict, dict]:
    n = plant.integer("n")
    if n < 1:
        raise plant.err("n", f"must be at least 1, got {n}")
    U = expressions(plant.raw("U"), plant, "U")
    W = expressions(plant.raw("W"), plant, "W")
    for name, cols in (("U", U), ("W", W)):
        for j, col in enumerate(cols):
            if len(col) != n:
                raise plant.err(f"{name}[{j + 1}]", f"expected {n} expressions (n = {n}), got {len(col)}")
    p, q = len(U), len(W)
    unknowns_t = root.table("unknowns")
    unknowns = {"theta": unknown_list(unknowns_t, "theta", p), "phi": unknown_list(unknowns_t, "phi", q)}
    unknowns_t.done()
    design, initial = read_numbers(root, n, p, q)
    return {"n": n, "U": U, "W": W}, unknowns, design, initial


def read_numbers(root: Table, n: int, p: int, q: int) -> tuple[dict, dict]:
    """[design] and [initial] of the Ch. 3 procedure for n positions, p U columns and q W columns (p or q may be 0:
    the equations class plans plants without one of them)."""
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("alpha", "eta", "lambda", "nu")}
    design["k"] = design_t.numbers("k", q) if q or design_t.has("k") else ()
    design["gamma_theta"] = learning_rates(design_t, "gamma_theta", p) if p or design_t.has("gamma_theta") else ()
    design["gamma_phi"] = learning_rates(design_t, "gamma_phi", q) if q or design_t.has("gamma_phi") else ()
    for k, v in design.items():
        positive(design_t, k, v)
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.numbers(k, n) for k in ("x1", "x2", "y", "z")}
    uf = init_t.raw("Uf", required=False)
    initial["Uf"] = matrix(uf, p, n, init_t, "Uf") if uf is not None else tuple((0.0,) * n for _ in range(p))
    wh = init_t.raw("W_hat", required=q > 0)
    initial["W_hat"] = matrix(wh, q, n, init_t, "W_hat") if wh is not None else ()
    initial["theta_hat"] = initial_estimates(init_t, "theta_hat", p) if p or init_t.has("theta_hat") else ()
    initial["phi_hat"] = initial_estimates(init_t, "phi_hat", q) if q or init_t.has("phi_hat") else ()
    init_t.done()
    return design, initial


def constraints(spec: Spec) -> tuple[Constraint, ...]:
    """Report eqs 3.38, 3.39 and 3.54 on the spec's numbers."""
    d = spec.design
    alpha, eta, lam, ks = d["alpha"], d["eta"], d["lambda"], d["k"]
    bars = []
    for u in spec.unknowns["phi"]:
        bars.append(None if u.lower is None or u.upper is None else max(abs(u.lower), abs(u.upper)))
    out = [
        Constraint("3.38", "eta > alpha", eta > alpha, f"eta = {eta:g}, alpha = {alpha:g}", "design.eta, design.alpha"),
        Constraint(
            "3.39",
            "lambda > eta - alpha",
            lam > eta - alpha,
            f"lambda = {lam:g}, eta - alpha = {eta - alpha:g}",
            "design.lambda, design.eta, design.alpha",
        ),
    ]
    if any(b is None for b in bars):
        out.append(
            Constraint(
                "3.54",
                "eta - alpha > sum_j phi_bar_j^2 / (4 k_j)",
                False,
                "a bound |phi_j| <= phi_bar_j is missing (unknowns.phi[j].abs_bound)",
                "unknowns.phi",
            )
        )
    else:
        rhs = sum(b * b / (4 * k) for b, k in zip(bars, ks, strict=True))
        out.append(
            Constraint(
                "3.54",
                "eta - alpha > sum_j phi_bar_j^2 / (4 k_j)",
                eta - alpha > rhs,
                f"eta - alpha = {eta - alpha:g}, sum = {rhs:.6g}",
                "design.eta, design.alpha, design.k, unknowns.phi",
            )
        )
    return tuple(out)


def _obstacle_note(U: list[ca.SX], maps: list[ca.SX], x1: ca.SX, alpha: ca.SX, eta: ca.SX) -> str:
    """Report why the Ch. 2 split fails on the vector plant (the integrability obstacle)."""
    xs = [symbol(x1[i].name()) for i in range(x1.numel())]
    reasons = []
    for i, col in enumerate(U):
        g = sp.Matrix(to_sympy([col]))
        why = integrability_obstacle(g, xs)
        if why:
            reasons.append(f"U[{i + 1}]: {why}")
    for j, M in enumerate(maps):
        g = sp.Matrix(to_sympy([(eta - alpha) * (ca.SX(M) @ x1)]))
        why = integrability_obstacle(g, xs)
        if why:
            reasons.append(f"W[{j + 1}](xhat2): {why}")
    if reasons:
        return (
            "no direct I&I split (report Ch. 2 on the vector plant): beta with d beta/d x1 = g needs a "
            "symmetric Jacobian of g, and " + "; ".join(reasons) + ". Using the filtered-state design of Ch. 3."
        )
    return "a direct I&I split would exist for these regressors; the filtered-state design of Ch. 3 is used."


def filter_states(b: DesignBuilder, n: int, p: int, size: int | None) -> tuple[ca.SX, list[ca.SX], ca.SX]:
    """The filtered states of Ch. 3 (3.10, 3.61-3.62): y and z (n each) and one Uf_i per regressor (``size`` each)."""
    y = b.state("y", n)
    Uf = [b.state(f"Uf_{i + 1}", size) for i in range(p)]
    z = b.state("z", n)
    return y, Uf, z


@dataclass(frozen=True, eq=False)
class Filters:
    """The filtered plant of Ch. 3: the regressors U_i, y' = ydot, zdot, the gains kp, kz and s (velocity-free)."""

    U: list[ca.SX]
    ydot: ca.SX
    zdot: ca.SX
    kp: ca.SX
    kz: ca.SX
    s: ca.SX
    e: ca.SX | None = None  # the filtered position error z and s are built on: y, or y - yr when tracking


def filter_laws(
    b: DesignBuilder,
    x1: ca.SX,
    states: tuple[ca.SX, list[ca.SX], ca.SX],
    U: list[ca.SX],
    name: str,
    doc: str,
    numbers: tuple[ca.SX, ca.SX, ca.SX, ca.SX],
    vec: bool = True,
    reference: tuple[ca.SX, ca.SX] | None = None,
) -> Filters:
    r"""Ch. 3's filters and s: y' = -nu y + x1 (3.61), Uf_i' = -nu Uf_i + U_i(x1) (3.10), z' = -lambda z + eta y
    (3.62), s = ydot + alpha y - zdot (3.34, 3.63).

    The filtered plant has the measured velocity ``ydot = -nu y + x1``, so s is measured; the
    regressors U_i (of the names ``<name>_<i>``: vectors, Ch. 3's columns, or with ``vec`` False scalars)
    are filtered without any velocity.

    With ``reference = (yr, yrdot)``, the filtered reference (``yr' = -nu yr + r1``), z and s track it:
    ``z' = -lambda z + eta (y - yr)`` and ``s = (ydot - yrdot) + alpha (y - yr) - zdot``: the regulation
    design with the filtered position error in place of y (Ch. 2's and Ch. 4's e1 = x1 - r1, filtered).
    """
    y, Uf, z = states
    alpha, eta, lam, nu = numbers
    Ureg = [b.define(f"{name}_{i + 1}", "plant", col, doc, vector=vec) for i, col in enumerate(U)]
    ydot = b.define("ydot", "filter", -nu * y + x1, "position filter y' (3.61)", vector=True)
    b.dynamics("y", ydot, "ydot")
    for i, reg in enumerate(Ureg):
        uf_dot = b.define(f"Uf_{i + 1}_dot", "filter", -nu * Uf[i] + reg, "regressor filter (3.10)", vector=vec)
        b.dynamics(f"Uf_{i + 1}", uf_dot, f"Uf_{i + 1}_dot")
    e, edot = y, ydot
    if reference is not None:
        yr, yrdot = reference
        e = b.define("ey", "signal", y - yr, "filtered position error y - yr", vector=True)
        edot = ydot - yrdot
    zdot = b.define("zdot", "filter", -lam * z + eta * e, "filter of y (3.62)", vector=True)
    b.dynamics("z", zdot, "zdot")
    kp_sx, kz_sx = target_gains(alpha, eta, lam)
    kp = b.define("kp", "gain", kp_sx, "3.36")
    kz = b.define("kz", "gain", kz_sx, "3.37")
    s = b.define(
        "s", "signal", edot + alpha * e - zdot, "auxiliary variable (3.34; 3.63 with its sign fixed)", vector=True
    )
    return Filters(Ureg, ydot, zdot, kp, kz, s, e)


def build(spec: Spec) -> Design:
    """Derive the Ch. 3 filtered-state design (3.61-3.71) symbolically."""
    if spec.reference.kind != "none":
        raise SpecError(
            "tracking is not implemented for the coupled class (Ch. 3 with unit input gains and W_hat); several "
            "axes track by procedure axes of class equations, each gain an unknown of known sign",
            spec.source,
            "reference",
        )
    n = spec.plant["n"]
    b = DesignBuilder(spec)
    x1 = b.signal("x1", Role.MEASURED, n)
    x2 = b.signal("x2", Role.UNMEASURED, n)
    U = _columns(spec, "U", "x1", x1)
    W = _columns(spec, "W", "x2", x2)
    p, q = len(U), len(W)
    maps = _linear_maps(spec, W, x2)
    y, Uf, z = filter_states(b, n, p, n)
    W_hat = [b.state(f"W_hat_{j + 1}", n) for j in range(q)]
    th_hat = [b.state(f"theta_hat_{i + 1}") for i in range(p)]
    ph_hat = [b.state(f"phi_hat_{j + 1}") for j in range(q)]
    alpha = b.known("alpha", spec.design["alpha"])
    eta = b.known("eta", spec.design["eta"])
    lam = b.known("lambda", spec.design["lambda"])
    nu = b.known("nu", spec.design["nu"])
    k = [b.known(f"k_{j + 1}", v) for j, v in enumerate(spec.design["k"])]
    gam = [b.known(f"gamma_{i + 1}", v) for i, v in enumerate(spec.design["gamma_theta"])]
    gamp = [b.known(f"gamma_phi_{j + 1}", v) for j, v in enumerate(spec.design["gamma_phi"])]
    th = [b.unknown(f"theta_{i + 1}", u) for i, u in enumerate(spec.unknowns["theta"])]
    ph = [b.unknown(f"phi_{j + 1}", u) for j, u in enumerate(spec.unknowns["phi"])]
    b.notes.append(_obstacle_note(U, maps, x1, alpha, eta))
    Mx = [ca.SX(M) for M in maps]

    f = filter_laws(b, x1, (y, Uf, z), U, "U", "regressor column U_i(x1)", (alpha, eta, lam, nu))
    Ureg, ydot, zdot, kp, kz, s = f.U, f.ydot, f.zdot, f.kp, f.kz, f.s
    Wt = [
        b.define(f"W_tilde_{j + 1}", "signal", W_hat[j] - Mx[j] @ ydot, "W_f estimate error (3.68)", vector=True)
        for j in range(q)
    ]
    uf = b.define(
        "uf",
        "signal",
        -sum((th_hat[i] * Uf[i] for i in range(p)), ca.SX.zeros(n))
        - sum((ph_hat[j] * W_hat[j] for j in range(q)), ca.SX.zeros(n))
        - kp * y
        - kz * zdot,
        "filtered control (3.64)",
        vector=True,
    )
    _update_laws(b, (n, p, q), (k, gam, gamp), s, Uf, W_hat, Wt, Mx, ydot, th_hat, ph_hat, uf)
    u = b.define("u", "control", b.D(uf) + nu * uf, "control u = uf' + nu uf, velocity-free (3.69-3.71)", vector=True)
    b.dynamics("x1", x2)
    b.dynamics(
        "x2",
        sum((th[i] * Ureg[i] for i in range(p)), ca.SX.zeros(n))
        + sum((ph[j] * W[j] for j in range(q)), ca.SX.zeros(n))
        + u,
    )

    # Analysis: the filtered model holds up to eps, which decays at rate nu (3.16-3.18).
    th_t = [b.define(f"theta_tilde_{i + 1}", "analysis", th_hat[i] - th[i], "3.31") for i in range(p)]
    ph_t = [b.define(f"phi_tilde_{j + 1}", "analysis", ph_hat[j] - ph[j], "3.32") for j in range(q)]
    eps = b.define(
        "eps",
        "analysis",
        (x2 - nu * ydot)
        - sum((th[i] * Uf[i] for i in range(p)), ca.SX.zeros(n))
        - sum((ph[j] * (Mx[j] @ ydot) for j in range(q)), ca.SX.zeros(n))
        - uf,
        "filter transient eps2 = y2' - model (3.17)",
        vector=True,
    )
    V0 = 0.5 * ca.dot(s, s) + 0.5 * sum((ca.dot(Wt[j], Wt[j]) for j in range(q)), ca.SX(0))
    V = (
        V0
        + sum((th_t[i] ** 2 / (2 * gam[i]) for i in range(p)), ca.SX(0))
        + sum((ph_t[j] ** 2 / (2 * gamp[j]) for j in range(q)), ca.SX(0))
    )
    claimed = (
        -(eta - alpha) * ca.dot(s, s)
        - sum((ph[j] * ca.dot(s, Wt[j]) for j in range(q)), ca.SX(0))
        - sum((k[j] * ca.dot(Wt[j], Wt[j]) for j in range(q)), ca.SX(0))
    )
    pert = ca.dot(s, eps) - sum((ca.dot(Wt[j], Mx[j] @ eps) for j in range(q)), ca.SX(0))
    lyap = Lyapunov(
        V=V,
        claimed=claimed,
        perturbation=pert,
        decays=(Decay("eps' = -nu eps (3.16-3.18, the filter transient)", eps, nu),),
        V_text=(
            "V = s's/2 + sum_j W_tilde_j'W_tilde_j/2 + sum_i theta_tilde_i^2/(2 gamma_i)"
            " + sum_j phi_tilde_j^2/(2 gamma_phi_j)   (3.42)"
        ),
        claimed_text=(
            "V' = -(eta - alpha) s's - sum_j phi_j s'W_tilde_j - sum_j k_j W_tilde_j'W_tilde_j"
            " + s'eps - sum_j W_tilde_j'W_j(eps)   (3.47)"
        ),
    )
    estimates = _estimate_claims(b, V0, claimed + pert, th, ph, th_hat, ph_hat, gam, gamp)
    for j in range(q):
        err_dyn = (
            -k[j] * Wt[j]
            + sum((th_t[i] * (Mx[j] @ Uf[i]) for i in range(p)), ca.SX.zeros(n))
            + sum((ph_t[i] * (Mx[j] @ (Mx[i] @ ydot)) for i in range(q)), ca.SX.zeros(n))
            - Mx[j] @ eps
        )
        estimates += (EstimateClaim(f"W_tilde_{j + 1}", Wt[j], err_dyn, "3.41"),)
    A = [[ca.SX(0)] * (q + 1) for _ in range(q + 1)]
    for j in range(q):
        A[j][j] = k[j]
        A[j][q] = A[q][j] = ph[j] / 2
    A[q][q] = eta - alpha
    certificate = (QuadForm(tuple(tuple(r) for r in A), tuple(Wt) + (s,), "3.49-3.54"),)
    monitors = tuple((f"W_tilde_{j + 1}", Wt[j]) for j in range(q))  # W_hat_f - W_f, for the runs' plots
    return b.finish(lyap, estimates, certificate, constraints(spec), monitors=monitors)


def _update_laws(b: DesignBuilder, sizes: tuple[int, int, int], gains: tuple[list, list, list], s: ca.SX, Uf: list,
                 W_hat: list, Wt: list, Mx: list, ydot: ca.SX, th_hat: list, ph_hat: list,
                 uf: ca.SX) -> None:  # fmt: skip
    """The update laws of the W_f estimates (3.65), of theta_hat (3.66) and of phi_hat (3.67), with their dynamics."""
    n, p, q = sizes
    k, gam, gamp = gains
    for j in range(q):
        law = (
            -k[j] * Wt[j]
            + sum((th_hat[i] * (Mx[j] @ Uf[i]) for i in range(p)), ca.SX.zeros(n))
            + sum((ph_hat[i] * (Mx[j] @ (Mx[i] @ ydot)) for i in range(q)), ca.SX.zeros(n))
            + Mx[j] @ uf
        )
        ph_law = b.define(f"W_hat_{j + 1}_dot", "update", law, "W_f estimate update (3.65)", vector=True)
        b.dynamics(f"W_hat_{j + 1}", ph_law, f"W_hat_{j + 1}_dot")
    for i in range(p):
        law = gam[i] * (ca.dot(s, Uf[i]) - sum((ca.dot(Wt[j], Mx[j] @ Uf[i]) for j in range(q)), ca.SX(0)))
        b.define(f"theta_hat_{i + 1}_dot", "update", law, "update law (3.66)")
        b.dynamics(f"theta_hat_{i + 1}", b.placeholder(f"theta_hat_{i + 1}_dot"), f"theta_hat_{i + 1}_dot")
    for i in range(q):
        law = gamp[i] * (ca.dot(s, W_hat[i]) - sum((ca.dot(Wt[j], Mx[j] @ (Mx[i] @ ydot)) for j in range(q)), ca.SX(0)))
        b.define(f"phi_hat_{i + 1}_dot", "update", law, "update law (3.67)")
        b.dynamics(f"phi_hat_{i + 1}", b.placeholder(f"phi_hat_{i + 1}_dot"), f"phi_hat_{i + 1}_dot")


def _estimate_claims(
    b: DesignBuilder,
    V0: ca.SX,
    target: ca.SX,
    th: list[ca.SX],
    ph: list[ca.SX],
    th_hat: list[ca.SX],
    ph_hat: list[ca.SX],
    gam: list[ca.SX],
    gamp: list[ca.SX],
) -> tuple[EstimateClaim, ...]:
    r"""What each update law must be, found independently of the laws.

    With :math:`V = V_0 + \sum \tilde\theta_i^2/(2\gamma_i) + \dots`, the identity
    :math:`\dot V = \text{target}` needs :math:`\dot{\hat\theta}_i = \gamma_i\,
    \partial(\text{target} - \dot V_0)/\partial\tilde\theta_i` after writing every
    :math:`\theta^* = \hat\theta - \tilde\theta` (likewise for phi).
    """
    th_t = [ca.SX.sym(f"theta_tilde_{i + 1}_") for i in range(len(th))]
    ph_t = [ca.SX.sym(f"phi_tilde_{j + 1}_") for j in range(len(ph))]
    rest = b.expand(target - b.D(V0))
    rest = ca.substitute(
        [rest],
        [*th, *ph],
        [th_hat[i] - th_t[i] for i in range(len(th))] + [ph_hat[j] - ph_t[j] for j in range(len(ph))],
    )[0]
    if ca.depends_on(ca.jacobian(rest, ca.vertcat(*th_t, *ph_t)), ca.vertcat(*th_t, *ph_t)):
        raise DesignError("the claimed V-dot is not affine in the parameter errors: no update law can match it")
    claims = []
    for i in range(len(th)):
        need = gam[i] * ca.jacobian(rest, th_t[i])
        claims.append(EstimateClaim(f"theta_{i + 1}", th_hat[i], need, "3.44-3.45", th[i], f"theta_{i + 1}"))
    for j in range(len(ph)):
        need = gamp[j] * ca.jacobian(rest, ph_t[j])
        claims.append(EstimateClaim(f"phi_{j + 1}", ph_hat[j], need, "3.44, 3.46", ph[j], f"phi_{j + 1}"))
    return tuple(claims)


def model(spec: Spec) -> PlantModel:
    """x2' = sum_i theta_i U_i(x1) + sum_j phi_j W_j(x2) + u with the spec's true theta, phi."""
    n = spec.plant["n"]
    x1, x2, u = ca.SX.sym("x1", n), ca.SX.sym("x2", n), ca.SX.sym("u", n)
    U = _columns(spec, "U", "x1", x1)
    W = _columns(spec, "W", "x2", x2)
    unknowns = [*spec.unknowns["theta"], *spec.unknowns["phi"]]
    p = ca.SX.sym("p", len(unknowns))
    acc = u + sum((p[i] * col for i, col in enumerate(U + W)), ca.SX.zeros(n))
    values = tuple(true_value(spec, k.name) for k in unknowns)
    names = tuple(k.name for k in unknowns)
    return PlantModel(x1, x2, u, p, numeric(acc), names, values, {k: p[i] for i, k in enumerate(names)})


def claims(run: Any, summary: RunNumbers) -> list[Claim]:
    """Report §3.6: the states and the W_f estimate error go to zero; the estimates settle."""
    c = run.columns
    out = [claim_regulated(run, summary, "report §3.6")]
    wt = [v for k, v in c.items() if k.startswith("W_tilde")]
    if wt:
        wpeak = max(float(np.max(np.abs(v))) for v in wt)
        wf = max(abs(float(v[-1])) for v in wt)
        value = f"max |W_tilde| {wpeak:.3g} (peak) -> {wf:.3g} (final)"
        claim = "report §3.6: the W_f estimate error tends to zero"
        err = np.max(np.abs(np.vstack(wt)), axis=0)
        out.append(asymptotic(claim, c["t"], err, 1e-2 * wpeak, "", value, wf < 1e-2 * wpeak, c.get("V")))
    out.append(claim_estimates_settle(run, summary, "report §3.6"))
    return out


PLANT_CLASS = SimplePlantClass(
    name="coupled",
    description="n coupled double integrators, x2' = sum theta_i U_i(x1) + sum phi_j W_j(x2) + u (report Ch. 3)",
    read=read,
    build=build,
    model=model,
    claims=claims,
    figure_ref=lambda spec, figure: "Fig. 3.1" if figure == "run" and is_builtin(spec, "coupled3") else None,
    learning=lambda spec: LEARNING,
)

#: The learning rates (of theta, then phi) and the initial estimates of Ch. 3, in the order of the estimates.
LEARNING = (("gamma_theta", "gamma_phi"), ("theta_hat", "phi_hat"))


def scaling_spec_text(n: int) -> str:
    """A spec of n coupled axes in the form of the shipped three (sin couplings across, W a rotation), for
    measuring derive's cost against the number of axes (bench's ``derive_scaling``)."""
    mirror = [n - 1 - i for i in range(n)]  # axis i couples to axis n - 1 - i
    u = ", ".join(f'"2*sin(x1[{mirror[i] + 1}])"' for i in range(n))
    w = []
    for i in range(n):
        j = mirror[i]
        w.append(f'"x2[{j + 1}]"' if i < j else (f'"-x2[{j + 1}]"' if i > j else f'"0.5*x2[{i + 1}]"'))
    x1 = [float(i % 3 - 1) for i in range(n)]
    x2 = [float(2 * (i % 2) - 1) for i in range(n)]

    def vec(v: list[float]) -> str:
        return "[" + ", ".join(repr(x) for x in v) + "]"

    zeros = vec([0.0] * n)
    return "\n".join([
        f'name = "coupled_n{n}"', f'title = "{n} coupled double integrators (generated)"', "[plant]",
        'class = "coupled"', f"n = {n}", f"U = [[{u}]]", f"W = [[{', '.join(w)}]]", "[unknowns]",
        "theta = [{ true = 2.0 }]", "phi = [{ true = 1.0, abs_bound = 2.0 }]", "[design]", "alpha = 1.0",
        "eta = 2.0", "lambda = 5.0", "nu = 5.0", "k = [3.0]", "gamma_theta = [1.0]", "gamma_phi = [1.0]",
        "[initial]", f"x1 = {vec(x1)}", f"x2 = {vec(x2)}", f"y = {vec([0.2 * v for v in x1])}",
        f"z = {vec([0.08 * v for v in x1])}", f"Uf = [{zeros}]", f"W_hat = [{zeros}]", "theta_hat = [3.0]",
        "phi_hat = [0.0]", "",
    ])  # fmt: skip
