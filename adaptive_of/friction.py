"""Design procedure of report Ch. 4: the rotor x2' = -c x2 - f tanh(a x2) + b u (CMG speed tracking)."""

from __future__ import annotations

from typing import Any

import casadi as ca

from .design import (
    Constraint,
    Design,
    DesignBuilder,
    NegSquare,
    Sector,
    claims_with,
    robust_constraints,
)
from .plants import Claim, PlantModel, SimplePlantClass
from .reference import build_references
from .roles import Role
from .scalar import split_estimate
from .spec import Spec, is_builtin, true_value
from .spec import _rotor as read_rotor
from .summary import claim_no_saturation, claims_velocity_step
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
    weights = [abs_b / gam[i] for i in range(3)]  # V's parameter part is sum_i w_i tilde_i^2 / 2
    rob = b_.robust(th_hat, betas, th_star, weights, tilde, e1, r1 if refs.tracking else ca.SX(0))
    V = 0.5 * (s**2 + abs_b * sum(tilde[i] ** 2 / gam[i] for i in range(3)))
    claimed = -(eta - alpha + c) * s**2 - f * s * (ca.tanh(a * sbar) + ca.tanh(a * x2))
    lyap, estimates = claims_with(
        rob,
        V,
        "V = (s^2 + |b| sum_i theta_tilde_i^2 / gamma_i) / 2   (4.24)",
        claimed,
        "V' = -(eta - alpha + c) s^2 - f s (tanh(a sbar) + tanh(a x2))",
        "4.30-4.31",
        "|b|/gamma_i",
        [(f"theta_{i + 1}", th_hat[i] + betas[i], needed[i], "4.32-4.34") for i in range(3)],
    )
    certificate = (NegSquare(eta - alpha + c, s), Sector(f, s, a * sbar, a * x2, a))
    return b_.finish(lyap, estimates, certificate, constraints(spec) + robust_constraints(spec), rob)


def model(spec: Spec) -> PlantModel:
    """The rotor of eq 4.6 with the spec's true b, c, f (counts, counts/s)."""
    x1, x2, u = ca.SX.sym("x1"), ca.SX.sym("x2"), ca.SX.sym("u")
    names = ("a", "b", "c", "f")
    p = ca.SX.sym("p", 4)
    a, b, c, f = (p[i] for i in range(4))
    values = (spec.plant["a"], *(true_value(spec, k) for k in ("b", "c", "f")))
    return PlantModel(x1, x2, u, p, -c * x2 - f * ca.tanh(a * x2) + b * u, names, tuple(values))


def claims(run: Any, summary: dict[str, Any]) -> list[Claim]:
    """Report §4.4-4.5: no saturation, a non-oscillatory response, the velocity tracks."""
    out = [claim_no_saturation(summary, "report §4.4")] if run.u_max is not None else []
    if run.tracking and run.spec.reference.kind == "velocity_step":
        first, second = claims_velocity_step(run, "report §4.4")
        out += [first, Claim(second.claim.replace("§4.4", "§4.5"), second.holds, second.value)]
    return out


def _baselines(design: Design) -> dict[str, Any]:
    from . import baselines  # the rotor's comparison controllers belong to this class

    return baselines.runners(design)


PLANT_CLASS = SimplePlantClass(
    name="rotor_friction",
    description="x2' = -c x2 - f tanh(a x2) + b u, a known, b of known sign (report Ch. 4)",
    read=read_rotor,
    build=build,
    model=model,
    claims=claims,
    figure_ref=lambda spec: "Fig. 4.4" if is_builtin(spec, "cmg_rotor") else None,
    baselines=_baselines,
    estimate_names=lambda spec: ["c/b", "f/b", "1/b"],
)
