r"""Several axes with unknown input gains: Ch. 3's filtered states with Ch. 4's division by the gain, per axis.

The plant (n axes; per axis i an unknown input gain b_i of known sign, its own viscous term
-c_i x2_i and position regressors rho_ij of the whole position vector, each with its own
unknown kappa_ij):

.. math:: \dot x_{2,i} = -c_i x_{2,i} + \sum_j \kappa_{ij}\,\rho_{ij}(x_1) + b_i u_i .

Ch. 4's I&I split does not carry over: beta_ij of the axis-i estimate would need
:math:`\partial\beta_{ij}/\partial x_{1,i} \propto \rho_{ij}` and then meets
:math:`\partial\beta_{ij}/\partial x_{1,k}\,x_{2,k}` for every other axis k that rho_ij
depends on (a spring between two masses): an unmeasured velocity. Ch. 3's filters remove it:
with :math:`y' = -\nu y + x_1` (so :math:`\dot y = -\nu y + x_1` is measured),
:math:`U_{f,ij}' = -\nu U_{f,ij} + \rho_{ij}(x_1)` and :math:`u = u_f' + \nu u_f`, the signal

.. math:: \varepsilon_i = (x_{2,i} - \nu \dot y_i) - \sum_j \kappa_{ij} U_{f,ij} + c_i \dot y_i - b_i u_{f,i}

obeys :math:`\varepsilon' = -\nu\varepsilon` exactly (3.16-3.18 with the gain), so the filtered
plant :math:`\ddot y_i = \sum_j \kappa_{ij} U_{f,ij} - c_i \dot y_i + b_i u_{f,i} + \varepsilon_i`
has a measured velocity. With :math:`s_i = \dot y_i + \alpha y_i - \dot z_i` (measured),
:math:`\bar s_i = s_i - \dot y_i`, :math:`w_i = k_p y_i + k_z \dot z_i` and Ch. 4's division by b_i
(4.14-4.16): :math:`s_i' = -(\eta - \alpha + c_i) s_i + b_i \theta^{*T}_i \phi_i + b_i u_{f,i} +
\varepsilon_i` with :math:`\phi_i = (\bar s_i, U_{f,i1}, \dots, w_i)` and :math:`\theta^*_i = (c_i/b_i,
\kappa_{ij}/b_i, 1/b_i)`. The law :math:`u_{f,i} = -\hat\theta_i^T \phi_i` holds no filtered
velocity (its derivative, hence u, is velocity-free); the update :math:`\dot{\hat\theta}_i =
\Gamma_i \operatorname{sgn}(b_i) s_i \phi_i` needs no beta, s being measured; and with
:math:`V = \sum_i (s_i^2 + |b_i| \tilde\theta_i^T \Gamma_i^{-1} \tilde\theta_i)/2`,
:math:`\dot V = -\sum_i (\eta - \alpha + c_i) s_i^2 + \sum_i s_i \varepsilon_i`. No estimator of a
filtered velocity (Ch. 3's W_hat) is needed: the own damping -c_i x2_i enters as Ch. 4's c does,
one more regressor sbar_i and one more square.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca

from ..core import DesignError, Role, SpecError, parse_casadi
from ..design import (
    PROJECTION_LAYER,
    Decay,
    Design,
    DesignBuilder,
    EstimateClaim,
    Lyapunov,
    NegSquare,
    Sector,
    build_references,
    claims_with,
    projected,
    projection_term,
    target_gains,
)
from ..spec import Spec, Table, initial_estimates, learning_rates, positive, projection
from .coupled import filter_laws, filter_states
from .rotor_friction.procedure import constraints
from .scalar import split_estimate


def read_numbers(root: Table, n: int, regressors: int, estimates: int, direct: bool = False) -> tuple[dict, dict]:
    """[design] and [initial] for n axes, ``regressors`` filtered position regressors and ``estimates`` estimates;
    ``direct`` (Ch. 4 on every axis, no filtered states): no nu, y, Uf or yr."""
    design_t = root.table("design")
    keys = ("alpha", "eta", "lambda") if direct else ("alpha", "eta", "lambda", "nu")
    design: dict[str, Any] = {k: design_t.number(k) for k in keys}
    design["gamma"] = learning_rates(design_t, "gamma", estimates)
    for k, v in design.items():
        positive(design_t, k, v)
    projection(design_t, design, estimates)
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.numbers(k, n) for k in ("x1", "x2", "z") + (() if direct else ("y",))}
    if not direct:
        initial["Uf"] = init_t.numbers("Uf", regressors) if init_t.has("Uf") else (0.0,) * regressors
        # the filtered reference of a tracking design, yr' = -nu yr + r1 (at rest: 0; r1(0)/nu starts yrdot at 0)
        initial["yr"] = init_t.numbers("yr", n) if init_t.has("yr") else (0.0,) * n
    initial["theta_hat"] = initial_estimates(init_t, "theta_hat", estimates)
    init_t.done()
    return design, initial


def _regressor(spec: Spec, text: str, x1: ca.SX, axis: int) -> ca.SX:
    try:
        return parse_casadi(text, {"x1": x1}, "plant.x2_dot", frozenset({"x1"}))
    except SpecError as exc:
        raise exc.located(spec.source, f"plant.x2_dot[{axis}]") from None


def build(spec: Spec, meanings: tuple[str, ...]) -> Design:
    r"""The filtered-state design with per-axis division by the input gain (module docstring), symbolically.

    ``spec.plant`` holds ``n`` and ``axes``: per axis the keys of its unknowns ``b`` and ``c``
    (None: no own velocity term), its position regressors ``rho`` (texts in the vector x1) and
    their coefficients' keys ``kappa``. The estimates are, axis by axis, of c_i/b_i, kappa_ij/b_i
    and 1/b_i, labelled theta_1, theta_2, ... in that order; ``meanings`` says what each stands for.
    """
    if spec.plant.get("mode") == "direct":
        return build_direct(spec, meanings)
    n, axes = spec.plant["n"], spec.plant["axes"]
    b = DesignBuilder(spec)
    x1 = b.signal("x1", Role.MEASURED, n)
    x2 = b.signal("x2", Role.UNMEASURED, n)
    rho = [_regressor(spec, text, x1, i + 1) for i, ax in enumerate(axes) for text in ax["rho"]]
    # position terms whose kappa/b_i is known (the unknowns cancel): filtered too, after the estimated ones
    known = [(i, _regressor(spec, text, x1, i + 1), value) for i, ax in enumerate(axes)
             for text, value in ax.get("rho_known", ())]  # fmt: skip
    y, Uf, z = filter_states(b, n, len(rho) + len(known), None)
    refs = build_references(b, n)
    counts = [int(ax["c"] is not None) + len(ax["rho"]) + 1 for ax in axes]
    N = sum(counts)
    th_hat, (alpha, eta, lam), gam, (gains, sgn, damp, kap) = _parameters(b, spec, N)
    nu = b.known("nu", spec.design["nu"])
    b.notes.append(
        "several axes with unknown input gains: Ch. 4's I&I split would meet d beta_ij/d x1[k] x2[k] for each other "
        "axis k a regressor of axis i depends on (an unmeasured velocity); Ch. 3's filtered states give the "
        "filtered plant a measured velocity ydot, so the estimates need no beta and, with only each axis's own "
        "damping, no estimate of a filtered velocity (Ch. 3's W_hat); each axis is divided by its gain as in Ch. 4"
    )
    target = None
    yr_dot = yr_ddot = ca.SX.zeros(n)
    if refs.tracking:
        # the reference filtered as the position is, yr' = -nu yr + r1: y - yr is the filtered position error,
        # and the regulation design on it tracks (its derivatives yrdot, yrddot from r1 and r2, measured)
        yr = b.state("yr", n)
        r1, r2 = refs.r[0], refs.r[1]
        yr_dot = b.define("yrdot", "filter", -nu * yr + r1, "filtered reference yr' = -nu yr + r1", vector=True)
        b.dynamics("yr", yr_dot, "yrdot")
        yr_ddot = b.define("yrddot", "filter", -nu * yr_dot + r2, "yrdot' = -nu yrdot + r2", vector=True)
        target = (yr, yr_dot)
        b.notes.append(
            "tracking on several axes: each r1[i] filtered as x1[i] is (yr' = -nu yr + r1), so that y - yr is the "
            "filtered position error and Ch. 4's tracking terms enter by substitution on the filtered plant: "
            "sbar = -yrdot + alpha (y - yr) - zdot, w = kp (y - yr) + kz zdot - yrddot"
        )
    f = filter_laws(b, x1, (y, Uf, z), rho + [r for _, r, _ in known], "rho", "position regressor rho(x1)",
                    (alpha, eta, lam, nu), vec=False, reference=target)  # fmt: skip
    Ks = [(i, b.known(f"K_{j + 1}", value), Uf[len(rho) + j]) for j, (i, _, value) in enumerate(known)]
    s, ydot, e = f.s, f.ydot, f.e
    sbar = b.define("sbar", "signal", -yr_dot + alpha * e - f.zdot, "s - ydot, free of the filtered velocity",
                    vector=True)  # fmt: skip
    w = b.define("w", "signal", f.kp * e + f.kz * f.zdot - yr_ddot, "regressor of 1/b_i: kp e + kz zdot - yrddot",
                 vector=True)  # fmt: skip
    phi, star, axis_of = _regressors(axes, counts, sbar, Uf, w, (damp, kap, gains))
    uf = ca.vertcat(*[-sum((th_hat[k] * phi[k] for k in range(N) if axis_of[k] == i), ca.SX(0))
                      - sum((K * g for j, K, g in Ks if j == i), ca.SX(0)) for i in range(n)])  # fmt: skip
    uf = b.define(
        "uf", "signal", uf, "filtered control: u_f[i] = -theta_hat_i' phi_i (3.64 divided by b_i)", vector=True
    )
    needed = [gam[k] * sgn[axis_of[k]] * s[axis_of[k]] * phi[k] for k in range(N)]
    abs_b = [sgn[i] * gains[i] for i in range(n)]
    box = spec.design.get("projection")
    proj = _update_laws(b, box, th_hat, star, needed, [abs_b[axis_of[k]] / gam[k] for k in range(N)])
    u = b.define("u", "control", b.D(uf) + nu * uf, "control u = uf' + nu uf, velocity-free (3.69-3.71)", vector=True)
    b.dynamics("x1", x2)
    positions = [sum((kap[i][j] * rho[sum(len(a["rho"]) for a in axes[:i]) + j] for j in range(len(ax["rho"]))),
                     ca.SX(0)) for i, ax in enumerate(axes)]  # fmt: skip
    for (i, r, _), (_, K, _) in zip(known, Ks, strict=True):  # kappa = K b_i: kappa/b_i = K known
        positions[i] = positions[i] + K * gains[i] * r
    b.dynamics("x2", ca.vertcat(*[-damp[i] * x2[i] + positions[i] + gains[i] * u[i] for i in range(n)]))

    # Analysis: the filtered model holds up to eps, which decays at rate nu (3.16-3.18 with the gain).
    tilde = [b.define(f"theta_tilde_{k + 1}", "analysis", th_hat[k] - star[k], "estimate error") for k in range(N)]
    eps_rows = []
    r = 0
    for i, ax in enumerate(axes):
        filtered = sum((kap[i][j] * Uf[r + j] for j in range(len(ax["rho"]))), ca.SX(0))
        filtered = filtered + sum((K * gains[i] * g for j, K, g in Ks if j == i), ca.SX(0))
        r += len(ax["rho"])
        eps_rows.append((x2[i] - nu * ydot[i]) - filtered + damp[i] * ydot[i] - gains[i] * uf[i])
    eps = b.define("eps", "analysis", ca.vertcat(*eps_rows), "filter transient: y'' - model", vector=True)
    V = 0.5 * sum((s[i] ** 2 for i in range(n)), ca.SX(0)) + 0.5 * sum(
        (abs_b[axis_of[k]] * tilde[k] ** 2 / gam[k] for k in range(N)), ca.SX(0)
    )
    nominal = -sum(((eta - alpha + damp[i]) * s[i] ** 2 for i in range(n)), ca.SX(0))
    lyap = Lyapunov(
        V=V,
        claimed=nominal + (proj.part if proj is not None else 0),
        perturbation=ca.dot(s, eps),
        decays=(Decay("eps' = -nu eps (3.16-3.18 with the input gains, the filter transient)", eps, nu),),
        V_text="V = sum_i (s_i^2 + |b_i| sum_(k of axis i) theta_tilde_k^2 / gamma_k) / 2   (3.42 with 4.24)",
        claimed_text="V' = -sum_i (eta - alpha + c_i) s_i^2 + s'eps"
        + (" + sum_k |b_i|/gamma_k theta_tilde_k (Proj_k - tau_k)" if proj is not None else "")
        + "   (3.47 with 4.30)",
    )
    V0 = 0.5 * ca.dot(s, s)
    need = _needed(b, V0, nominal + lyap.perturbation, th_hat, star, [abs_b[axis_of[k]] / gam[k] for k in range(N)])
    if proj is not None:  # what V-dot needs, projected: the law is Proj of it
        need = [projected(th_hat[k], need[k], *box[k]) for k in range(N)]
    source = "4.32-4.34 on the filtered plant" + (", projected" if proj is not None else "")
    estimates = tuple(
        EstimateClaim(f"theta_{k + 1}", th_hat[k], need[k], source, star[k], meanings[k]) for k in range(N)
    )
    certificate: tuple = tuple(NegSquare(eta - alpha + damp[i], s[i], f"s[{i + 1}]") for i in range(n))
    if proj is not None:
        certificate = (*certificate, proj)
    return b.finish(lyap, estimates, certificate, constraints(spec))


def _regressors(axes: list[dict], counts: list[int], sbar: ca.SX, Uf: ca.SX, w: ca.SX,
                unknowns: tuple) -> tuple[list[ca.SX], list[ca.SX], list[int]]:  # fmt: skip
    """Axis by axis, each estimate's regressor (sbar_i for c_i, the filtered position regressors, w_i for 1/b_i),
    the value it stands for (c_i/b_i, kappa_ij/b_i, 1/b_i) and its axis."""
    damp, kap, gains = unknowns
    phi: list[ca.SX] = []
    star: list[ca.SX] = []
    axis_of: list[int] = []
    r = 0
    for i, ax in enumerate(axes):
        if ax["c"] is not None:
            phi.append(sbar[i])
            star.append(damp[i] / gains[i])
        for j in range(len(ax["rho"])):
            phi.append(Uf[r])
            star.append(kap[i][j] / gains[i])
            r += 1
        phi.append(w[i])
        star.append(1 / gains[i])
        axis_of += [i] * counts[i]
    return phi, star, axis_of


def _update_laws(b: DesignBuilder, box: Any, th_hat: list[ca.SX], star: list[ca.SX], needed: list[ca.SX],
                 weights: list[ca.SX]) -> Any:  # fmt: skip
    """Each estimate's update law, ``needed`` (gamma_k sgn(b_i) s_i phi_k), projected onto ``box`` when the spec asks
    for one (``weights``: V's |b_i| / gamma_k); the projection's term, else None."""
    N = len(th_hat)
    proj = None
    laws, doc = needed, "update law gamma sgn(b_i) s_i phi (4.32 on ydot)"
    if box is not None:  # the laws projected onto the box, in the law itself: u = uf' + nu uf sees the projected rate
        proj = projection_term(weights, th_hat, star, needed, box)
        laws, doc = list(proj.laws), doc + ", projected onto the box (beyond the report)"
        b.notes.append(
            "projection (beyond the report): each update law Proj(theta_hat, tau) fades outward updates to 0 across "
            f"the inner {PROJECTION_LAYER:g} of its box, so theta_hat stays in it; V-dot gains sum_k w_k "
            "theta_tilde_k (Proj_k - tau_k) <= 0 while each true value is in the inner box"
        )
    for k in range(N):
        b.define(f"theta_hat_{k + 1}_dot", "update", laws[k], doc)
        b.dynamics(f"theta_hat_{k + 1}", b.placeholder(f"theta_hat_{k + 1}_dot"), f"theta_hat_{k + 1}_dot")
    return proj


def _needed(
    b: DesignBuilder, V0: ca.SX, target: ca.SX, th_hat: list[ca.SX], star: list[ca.SX], weights: list[ca.SX]
) -> list[ca.SX]:
    r"""What each update law must be for V-dot to be ``target``, found from V and the target, not from the laws.

    With :math:`V = V_0 + \sum_k w_k \tilde\theta_k^2/2`, :math:`\dot V = \text{target}` needs
    :math:`\dot{\hat\theta}_k = \partial(\text{target} - \dot V_0)/\partial\tilde\theta_k / w_k` after
    writing every :math:`\hat\theta_k = \tilde\theta_k + \theta^*_k` (the rest affine in the errors).
    """
    t = [ca.SX.sym(f"theta_tilde_{k + 1}_") for k in range(len(th_hat))]
    rest = b.expand(target - b.D(V0))
    rest = ca.substitute([rest], th_hat, [t[k] + star[k] for k in range(len(t))])[0]
    J = ca.jacobian(rest, ca.vertcat(*t))
    if ca.depends_on(J, ca.vertcat(*t)):
        raise DesignError("the claimed V-dot is not affine in the parameter errors: no update law can match it")
    return [J[k] / weights[k] for k in range(len(t))]


def build_direct(spec: Spec, meanings: tuple[str, ...]) -> Design:
    r"""Ch. 4's divided design on every axis (no filtered states), with odd non-decreasing frictions per axis.

    Axis i of :math:`\dot x_{2,i} = -c_i x_{2,i} - \sum_k f_{ik} g_{ik}(x_{2,i}) + \sum_j \kappa_{ij}
    \rho_{ij}(x_{1,i}) + b_i u_i`: each term of its own position and velocity, so that Ch. 4's I&I
    split per axis (4.32-4.40, beta of x1[i], z[i] and the reference of axis i) needs no other axis's
    velocity. A filter of g(x2) (Ch. 3's way round the coupling) would need the velocity, so a plant
    whose axes are coupled through the positions and has a friction term is named instead (the plan).
    Per axis, as :func:`~adaptive_of.plants.rotor_friction.procedure.build_divided` for one:
    :math:`s_i = x_{2,i} - r_{2,i} + \alpha e_{1,i} - \dot z_i`, the regressors
    :math:`(\bar s_i, g_{ik}(\bar s_i), \rho_{ij}, w_i)` of :math:`(c_i, f_{ik}, \kappa_{ij}, 1)/b_i`, the law
    :math:`u_i = -\sum (\hat\theta + \beta)\phi`, :math:`V = \sum_i (s_i^2 + |b_i| \sum \tilde\theta^2/\gamma)/2`
    and :math:`\dot V = -\sum_i [(\eta - \alpha + c_i) s_i^2 + \sum_k f_{ik} s_i (g_{ik}(\bar s_i) +
    g_{ik}(x_{2,i}))]`, one sector term per friction, each proved by the sector lemma (and checked in numbers).
    """
    n, axes = spec.plant["n"], spec.plant["axes"]
    b = DesignBuilder(spec)
    x1 = b.signal("x1", Role.MEASURED, n)
    x2 = b.signal("x2", Role.UNMEASURED, n)
    z = b.state("z", n)
    rho = [[_regressor(spec, text, x1, i + 1) for text in ax["rho"]] for i, ax in enumerate(axes)]
    counts = [int(ax["c"] is not None) + len(ax["frictions"]) + len(ax["rho"]) + 1 for ax in axes]
    known = [(i, _regressor(spec, text, x1, i + 1), value) for i, ax in enumerate(axes)
             for text, value in ax.get("rho_known", ())]  # fmt: skip
    N = sum(counts)
    th_hat, (alpha, eta, lam), gam, (gains, sgn, damp, kap) = _parameters(b, spec, N)
    weight = [[b.unknown(fr["unknown"], spec.unknowns[fr["unknown"]]) for fr in ax["frictions"]] for ax in axes]
    var = ca.SX.sym("x")
    shapes = [[_shape(spec, fr, i + 1) for fr in ax["frictions"]] for i, ax in enumerate(axes)]
    refs = build_references(b, n)
    r1, r2, r3 = refs.r[0], refs.r[1], refs.r[2]
    e1 = b.define("e1", "signal", x1 - r1, "position error (4.9)", vector=True) if refs.tracking else x1
    zdot = b.define("zdot", "filter", -lam * z + eta * e1, "position filter z' (4.12)", vector=True)
    b.dynamics("z", zdot, "zdot")
    kp_sx, kz_sx = target_gains(alpha, eta, lam)
    kp = b.define("kp", "gain", kp_sx, "4.26")
    kz = b.define("kz", "gain", kz_sx, "4.27")
    sbar = b.define("sbar", "signal", -r2 + alpha * e1 - zdot, "s - x2, free of velocity (4.18)", vector=True)
    w = b.define("w", "signal", kp * e1 + kz * zdot - r3, "regressor of 1/b_i: kp e1 + kz zdot - r3", vector=True)
    s = b.define("s", "signal", x2 - r2 + alpha * e1 - zdot, "s = e2 + alpha e1 - zdot per axis (4.17)", vector=True)
    phi: list[ca.SX] = []
    star: list[ca.SX] = []
    axis_of: list[int] = []
    for i, ax in enumerate(axes):
        if ax["c"] is not None:
            phi.append(sbar[i])
            star.append(damp[i] / gains[i])
        for k, g in enumerate(shapes[i]):
            phi.append(g(sbar[i]))
            star.append(weight[i][k] / gains[i])
        for j, r in enumerate(rho[i]):
            phi.append(r)
            star.append(kap[i][j] / gains[i])
        phi.append(w[i])
        star.append(1 / gains[i])
        axis_of += [i] * counts[i]
    needed = [gam[k] * sgn[axis_of[k]] * s[axis_of[k]] * phi[k] for k in range(N)]
    betas = [split_estimate(b, str(k + 1), needed[k], refs, zdot[axis_of[k]], axis_of[k]) for k in range(N)]
    for k in range(N):
        b.dynamics(f"theta_hat_{k + 1}", b.placeholder(f"theta_hat_{k + 1}_dot"), f"theta_hat_{k + 1}_dot")
    Ks = [(i, b.known(f"K_{j + 1}", value), r) for j, (i, r, value) in enumerate(known)]  # kappa/b_i known
    law = [-sum(((th_hat[k] + betas[k]) * phi[k] for k in range(N) if axis_of[k] == i), ca.SX(0))
           - sum((K * r for j, K, r in Ks if j == i), ca.SX(0)) for i in range(n)]  # fmt: skip
    u = b.define("u", "control", ca.vertcat(*law), "control law (4.19) per axis, before saturation", vector=True)
    b.dynamics("x1", x2)
    b.dynamics("x2", ca.vertcat(*[
        -damp[i] * x2[i] - sum((weight[i][k] * g(x2[i]) for k, g in enumerate(shapes[i])), ca.SX(0))
        + sum((kap[i][j] * r for j, r in enumerate(rho[i])), ca.SX(0)) + gains[i] * u[i]
        + sum((K * gains[i] * r for j, K, r in Ks if j == i), ca.SX(0))
        for i in range(n)
    ]))  # fmt: skip

    tilde = [
        b.define(f"theta_tilde_{k + 1}", "analysis", th_hat[k] + betas[k] - star[k], "estimate error (4.21-4.23)")
        for k in range(N)
    ]
    abs_b = [sgn[i] * gains[i] for i in range(n)]
    V = 0.5 * sum((s[i] ** 2 for i in range(n)), ca.SX(0)) + 0.5 * sum(
        (abs_b[axis_of[k]] * tilde[k] ** 2 / gam[k] for k in range(N)), ca.SX(0)
    )
    claimed = -sum(((eta - alpha + damp[i]) * s[i] ** 2 for i in range(n)), ca.SX(0))
    certificate: list = [NegSquare(eta - alpha + damp[i], s[i], f"s[{i + 1}]") for i in range(n)]
    texts = []
    for i, ax in enumerate(axes):
        for k, fr in enumerate(ax["frictions"]):
            g = shapes[i][k]
            claimed = claimed - weight[i][k] * s[i] * (g(sbar[i]) + g(x2[i]))
            texts.append(f" - {fr['unknown']} s[{i + 1}] (g(sbar[{i + 1}]) + g(x2[{i + 1}])), g(x2) = {_g_text(fr)}")
            certificate.append(Sector(weight[i][k], s[i], sbar[i], x2[i], ca.SX(1), g(var), var))
    lyap, estimates = claims_with(
        None,
        V,
        "V = sum_i (s_i^2 + |b_i| sum_(k of axis i) theta_tilde_k^2 / gamma_k) / 2   (4.24 per axis)",
        claimed,
        "V' = -sum_i (eta - alpha + c_i) s_i^2" + "".join(texts),
        "4.30-4.31 per axis",
        "|b_i|/gamma_k",
        [(f"theta_{k + 1}", th_hat[k] + betas[k], needed[k], "4.32-4.34", star[k], meanings[k]) for k in range(N)],
    )
    return b.finish(lyap, estimates, tuple(certificate), constraints(spec))


def _parameters(b: DesignBuilder, spec: Spec, N: int) -> tuple:
    """The N estimates' states, alpha, eta, lambda, the gammas, and per axis b_i, sgn(b_i), c_i and the kappa_ij."""
    axes = spec.plant["axes"]
    th_hat = [b.state(f"theta_hat_{k + 1}") for k in range(N)]
    numbers = tuple(b.known(k, spec.design[k]) for k in ("alpha", "eta", "lambda"))
    gam = [b.known(f"gamma_{k + 1}", g) for k, g in enumerate(spec.design["gamma"])]
    gains = [b.unknown(ax["b"], spec.unknowns[ax["b"]]) for ax in axes]
    sgn = [float(spec.unknowns[ax["b"]].sign) for ax in axes]
    damp = [ca.SX(0) if ax["c"] is None else b.unknown(ax["c"], spec.unknowns[ax["c"]]) for ax in axes]
    kap = [[b.unknown(k, spec.unknowns[k]) for k in ax["kappa"]] for ax in axes]
    return th_hat, numbers, gam, (gains, sgn, damp, kap)


def _g_text(fr: dict) -> str:
    return f"tanh({fr['a']!r}*x2)" if "a" in fr else fr["g"]


def _shape(spec: Spec, fr: dict, axis: int) -> Callable[[ca.SX], ca.SX]:
    """The friction's g as a function of one velocity (the plan's text in x2; tanh(a x2) by its slope)."""
    if "a" in fr:
        return lambda v, a=fr["a"]: ca.tanh(a * v)
    try:
        x = ca.SX.sym("x2")
        g = parse_casadi(fr["g"], {"x2": x}, "plant.x2_dot")
    except SpecError as exc:
        raise exc.located(spec.source, f"plant.x2_dot[{axis}]") from None
    return lambda v, g=g, x=x: ca.substitute(g, x, v)
