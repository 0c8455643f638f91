"""Design procedure of report Ch. 4: the rotor x2' = -c x2 - f tanh(a x2) + b u (CMG speed tracking)."""

from __future__ import annotations

import casadi as ca

from .design import Constraint, Design, DesignBuilder, EstimateClaim, Lyapunov, NegSquare, Sector
from .reference import build_references
from .roles import Role
from .scalar import split_estimate
from .spec import Spec
from .target import target_gains


def constraints(spec: Spec) -> tuple[Constraint, ...]:
    """Report eqs 4.28-4.29 on the spec's numbers."""
    d = spec.design
    alpha, eta, lam = d["alpha"], d["eta"], d["lambda"]
    return (
        Constraint("4.28", "eta > alpha", eta > alpha, f"eta = {eta:g}, alpha = {alpha:g}", "design.eta, design.alpha"),
        Constraint(
            "4.29",
            "lambda > eta - alpha",
            lam > eta - alpha,
            f"lambda = {lam:g}, eta - alpha = {eta - alpha:g}",
            "design.lambda, design.eta, design.alpha",
        ),
    )


def build(spec: Spec) -> Design:
    r"""Derive the Ch. 4 design (4.17-4.19, 4.26-4.27, 4.35-4.40) symbolically.

    The unknowns enter as :math:`\theta^* = (c/b, f/b, 1/b)` (4.14-4.16); the known sign of b
    is a number in the laws, so that :math:`\operatorname{sgn}(b)|b| = b` holds exactly.
    """
    b_ = DesignBuilder(spec)
    x1 = b_.signal("x1", Role.MEASURED)
    x2 = b_.signal("x2", Role.UNMEASURED)
    z = b_.state("z")
    th_hat = [b_.state(f"theta_hat_{i}") for i in (1, 2, 3)]
    alpha = b_.known("alpha", spec.design["alpha"])
    eta = b_.known("eta", spec.design["eta"])
    lam = b_.known("lambda", spec.design["lambda"])
    gam = [b_.known(f"gamma_{i + 1}", g) for i, g in enumerate(spec.design["gamma"])]
    a = b_.known("a", spec.plant["a"])
    b = b_.unknown("b", spec.unknowns["b"])
    c = b_.unknown("c", spec.unknowns["c"])
    f = b_.unknown("f", spec.unknowns["f"])
    sgn_b = float(spec.unknowns["b"].sign)
    refs = build_references(b_)
    r1, r2, r3, _ = refs.r

    e1 = b_.define("e1", "signal", x1 - r1, "position error (4.9)") if refs.tracking else x1
    zdot = b_.define("zdot", "filter", -lam * z + eta * e1, "position filter z' (4.12)")
    b_.dynamics("z", zdot, "zdot")
    kp_sx, kz_sx = target_gains(alpha, eta, lam)
    kp = b_.define("kp", "gain", kp_sx, "4.26")
    kz = b_.define("kz", "gain", kz_sx, "4.27")
    sbar = b_.define("sbar", "signal", -r2 + alpha * e1 - zdot, "s - x2, free of velocity (4.18)")
    w = b_.define("w", "signal", kp * e1 + kz * zdot - r3, "regressor of theta_3: kp e1 + kz zdot - r3")
    s = b_.define("s", "signal", x2 - r2 + alpha * e1 - zdot, "auxiliary variable s = e2 + alpha e1 - zdot (4.17)")
    regressors = (sbar, ca.tanh(a * sbar), w)
    needed = [gam[i] * sgn_b * s * regressors[i] for i in range(3)]
    betas = [split_estimate(b_, str(i + 1), needed[i], refs, zdot) for i in range(3)]
    u = b_.define(
        "u",
        "control",
        -sum((th_hat[i] + betas[i]) * regressors[i] for i in range(3)),
        "control law (4.19), before saturation",
    )
    b_.dynamics("x1", x2)
    b_.dynamics("x2", -c * x2 - f * ca.tanh(a * x2) + b * u)
    for i in (1, 2, 3):
        b_.dynamics(f"theta_hat_{i}", b_.placeholder(f"theta_hat_{i}_dot"), f"theta_hat_{i}_dot")

    th_star = (c / b, f / b, 1 / b)
    tilde = [
        b_.define(f"theta_tilde_{i + 1}", "analysis", th_hat[i] + betas[i] - th_star[i], "estimate error (4.21-4.23)")
        for i in range(3)
    ]
    abs_b = sgn_b * b
    V = 0.5 * (s**2 + abs_b * sum(tilde[i] ** 2 / gam[i] for i in range(3)))
    claimed = -(eta - alpha + c) * s**2 - f * s * (ca.tanh(a * sbar) + ca.tanh(a * x2))
    lyap = Lyapunov(
        V=V,
        claimed=claimed,
        perturbation=ca.SX(0),
        decays=(),
        V_text="V = (s^2 + |b| sum_i theta_tilde_i^2 / gamma_i) / 2   (4.24)",
        claimed_text="V' = -(eta - alpha + c) s^2 - f s (tanh(a sbar) + tanh(a x2))   (4.30-4.31)",
    )
    estimates = tuple(EstimateClaim(f"theta_{i + 1}", th_hat[i] + betas[i], needed[i], "4.32-4.34") for i in range(3))
    certificate = (NegSquare(eta - alpha + c, s), Sector(f, s, a * sbar, a * x2, a))
    return b_.finish(lyap, estimates, certificate, constraints(spec))
