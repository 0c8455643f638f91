"""Design procedure of report Ch. 4: the rotor x2' = -c x2 - f tanh(a x2) + b u (CMG speed tracking)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca

from ...core import Role, SpecError
from ...design import (
    Constraint,
    Design,
    DesignBuilder,
    NegSquare,
    Sector,
    build_references,
    claims_with,
    robust_constraints,
    target_gains,
)
from ...spec import Spec, Table, is_builtin, one_position, true_value
from ..claims import claim_no_saturation, claims_velocity_step, velocity_step_claims
from ..protocol import Claim, PlantModel, RunNumbers, SimplePlantClass
from ..scalar import split_estimate
from . import baselines


def read(root: Table, plant: Table) -> tuple[dict, dict, dict, dict]:
    a = plant.number("a")
    if a <= 0:
        raise plant.err("a", f"the tanh slope must be positive, got {a!r}")
    unknowns, design, initial = one_position(root, ("b", "c", "f"))
    if unknowns["b"].sign is None:
        raise SpecError("the sign of b must be known (sign = 'positive' or 'negative')", root.source, "unknowns.b")
    return {"a": a}, unknowns, design, initial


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
    a = spec.plant["a"]
    friction = Friction("f", lambda x: ca.tanh(a * x), "tanh(a x2)", a)
    return build_divided(spec, True, (friction,), (), ("c/b", "f/b", "1/b"))


@dataclass(frozen=True)
class Friction:
    """One odd, non-decreasing velocity term ``-f g(x2)`` of the divided plant, f >= 0 unknown.

    Attributes
    ----------
    unknown : str
        The key of its weight f in the spec's unknowns (``f``, ``f_1``, ...).
    g : callable
        g as a function of a CasADi symbol.
    text : str
        g as the user wrote it, in x2 (for the claimed V-dot's text).
    slope : float, optional
        For ``g(x) = tanh(slope x)``: the report's own friction (eq 4.6), proved by its lemma
        tanh A + tanh B = sinh(A+B)/(cosh A cosh B) with the slope a known parameter ``a``.
    """

    unknown: str
    g: Callable[[ca.SX], ca.SX]
    text: str
    slope: float | None = None


@dataclass(frozen=True)
class Drift:
    """A known drift ``D(x1)`` through a known input gain b: cancelled in u.

    Attributes
    ----------
    D : callable
        D as a function of the x1 symbol.
    b : float
        The known input gain (non-zero); b is then a known parameter of the design.
    """

    D: Callable[[ca.SX], ca.SX]
    b: float


@dataclass(frozen=True)
class MeasuredGain:
    """An input gain ``b h(x1)``, h known of the measured position: designed in v = h(x1) u.

    Attributes
    ----------
    h : callable
        h as a function of the x1 symbol.
    domain : tuple
        The open interval (lo, hi) of x1 around 0 where h is non-zero and finite (None: no end).
    """

    h: Callable[[ca.SX], ca.SX]
    domain: tuple[float | None, float | None]


def build_divided(
    spec: Spec,
    has_c: bool,
    frictions: tuple[Friction, ...],
    rho: tuple[Callable[[ca.SX], ca.SX], ...],
    meanings: tuple[str, ...],
    drift: Drift | None = None,
    gain: MeasuredGain | None = None,
    names: Mapping[str, Any] | None = None,
    known: tuple[tuple[Callable[[ca.SX], ca.SX], float], ...] = (),
) -> Design:
    r"""Ch. 4's division by the unknown input gain b, with friction terms and position regressors: the one builder.

    The plant :math:`x_2' = -c x_2 - \sum_k f_k g_k(x_2) + \sum_j \kappa_j \rho_j(x_1) + b u` (the
    ``c`` term when ``has_c``, one odd non-decreasing ``g_k`` per entry of ``frictions``, the
    report's being ``tanh(a x2)``, one ``rho_j`` per entry of ``rho``: a function of the x1
    symbol), divided by b as in report 4.14-4.16: the estimates are of :math:`c/b`, :math:`f_k/b`,
    :math:`\kappa_j/b` and :math:`1/b`, in this order, each split as in 4.32-4.40; the regressor of
    :math:`f_k/b` is :math:`g_k(\bar s)`, a position regressor's split is the one of Ch. 2's f. V is
    that of 4.24; V-dot that of 4.30-4.31 with one sector term :math:`-f_k s (g_k(\bar s) + g_k(x_2))`
    per friction (:math:`\bar s + x_2 = s`); a robust modification of the spec applies to every
    update law. With ``drift`` (a known :math:`D(x_1)` and a known b) the plant has
    :math:`+ D(x_1)` and u has :math:`- D(x_1)/b`: cancelled exactly, V and V-dot unchanged. With
    ``gain`` the plant's input is :math:`b\,h(x_1)\,u`: the law above is v and
    :math:`u = v/h(x_1)`, on the domain of x1 where h is non-zero (the design's ``domain``).
    ``names`` renames the parameters ``b``, ``c`` and the ``kappa`` tuple (where a user's
    unknown of another meaning has the name); the spec's unknowns are keyed by these names.
    ``known`` holds position terms ``(rho, K)`` whose kappa/b is the known number K (the unknowns
    cancel in it): the plant has :math:`+ K b \rho(x_1)` and the law :math:`- K \rho(x_1)`, no estimate.
    """
    names = names or {}
    bn, cn = names.get("b", "b"), names.get("c", "c")
    kn = names.get("kappa", tuple(f"kappa_{j}" for j in range(1, len(rho) + 1)))
    b_ = DesignBuilder(spec)
    x1 = b_.signal("x1", Role.MEASURED)
    x2 = b_.signal("x2", Role.UNMEASURED)
    z = b_.state("z")
    rho_sx = [b_.define(f"rho_{j}", "plant", r(x1), f"position regressor rho_{j}(x1)") for j, r in enumerate(rho, 1)]
    known_sx = [
        (b_.define(f"rho_known_{j}", "plant", r(x1), f"position term rho_known_{j}(x1), kappa/b known"),
         b_.known(f"K_{j}", value))
        for j, (r, value) in enumerate(known, 1)
    ]  # fmt: skip
    N = int(has_c) + len(frictions) + len(rho_sx) + 1
    th_hat = [b_.state(f"theta_hat_{i}") for i in range(1, N + 1)]
    alpha = b_.known("alpha", spec.design["alpha"])
    eta = b_.known("eta", spec.design["eta"])
    lam = b_.known("lambda", spec.design["lambda"])
    gam = [b_.known(f"gamma_{i + 1}", g) for i, g in enumerate(spec.design["gamma"])]
    slopes = [
        None if fr.slope is None else b_.known("a" if len(frictions) == 1 else f"a_{k}", fr.slope)
        for k, fr in enumerate(frictions, 1)
    ]
    b = b_.unknown(bn, spec.unknowns[bn]) if drift is None else b_.known(bn, drift.b)
    c = b_.unknown(cn, spec.unknowns[cn]) if has_c else ca.SX(0)
    f = [b_.unknown(fr.unknown, spec.unknowns[fr.unknown]) for fr in frictions]
    kap = [b_.unknown(kn[j], spec.unknowns[kn[j]]) for j in range(len(rho_sx))]
    sgn_b = float(spec.unknowns[bn].sign) if drift is None else (1.0 if drift.b > 0 else -1.0)
    refs = build_references(b_)
    r1, r2, r3, _ = refs.r

    e1 = b_.define("e1", "signal", x1 - r1, "position error (4.9)") if refs.tracking else x1
    zdot = b_.define("zdot", "filter", -lam * z + eta * e1, "position filter z' (4.12)")
    b_.dynamics("z", zdot, "zdot")
    kp_sx, kz_sx = target_gains(alpha, eta, lam)
    kp = b_.define("kp", "gain", kp_sx, "4.26")
    kz = b_.define("kz", "gain", kz_sx, "4.27")
    sbar = b_.define("sbar", "signal", -r2 + alpha * e1 - zdot, "s - x2, free of velocity (4.18)")
    w = b_.define("w", "signal", kp * e1 + kz * zdot - r3, f"regressor of theta_{N}: kp e1 + kz zdot - r3")
    s = b_.define("s", "signal", x2 - r2 + alpha * e1 - zdot, "auxiliary variable s = e2 + alpha e1 - zdot (4.17)")
    g_of = [(lambda v, a=a: ca.tanh(a * v)) if a is not None else fr.g for fr, a in zip(frictions, slopes, strict=True)]
    regressors, th_star = _regressors(has_c, sbar, g_of, f, c, b, rho_sx, kap, w)
    needed = [gam[i] * sgn_b * s * regressors[i] for i in range(N)]
    betas = [split_estimate(b_, str(i + 1), needed[i], refs, zdot) for i in range(N)]
    law = -sum((th_hat[i] + betas[i]) * regressors[i] for i in range(N))
    law = law - sum((K * r for r, K in known_sx), ca.SX(0))  # the known terms, cancelled exactly
    D = ca.SX(0)
    if drift is not None:
        D = b_.define("D", "plant", drift.D(x1), "the known drift D(x1), cancelled in u")
        law = law - D / b
    h = ca.SX(1)
    if gain is not None:
        h = b_.define("h", "plant", gain.h(x1), "the measured input gain h(x1)")
        v = b_.define("v", "control", law, "the law (4.19) in v = h(x1) u")
        law = v / h
    u = b_.define("u", "control", law, "control law (4.19), before saturation")
    b_.dynamics("x1", x2)
    fric = -sum((f[k] * g_of[k](x2) for k in range(len(frictions))), ca.SX(0))
    positions = sum((kap[j] * rho_sx[j] for j in range(len(rho_sx))), ca.SX(0))
    positions = positions + sum((K * b * r for r, K in known_sx), ca.SX(0))  # kappa = K b: kappa/b = K known
    b_.dynamics("x2", -c * x2 + fric + positions + D + b * h * u)
    for i in range(1, N + 1):
        b_.dynamics(f"theta_hat_{i}", b_.placeholder(f"theta_hat_{i}_dot"), f"theta_hat_{i}_dot")

    tilde = [
        b_.define(f"theta_tilde_{i + 1}", "analysis", th_hat[i] + betas[i] - th_star[i], "estimate error (4.21-4.23)")
        for i in range(N)
    ]
    abs_b = sgn_b * b
    weights = [abs_b / gam[i] for i in range(N)]  # V's parameter part is sum_i w_i tilde_i^2 / 2
    rob = b_.robust(th_hat, betas, tuple(th_star), weights, tilde, e1, r1 if refs.tracking else ca.SX(0))
    V = 0.5 * (s**2 + abs_b * sum(tilde[i] ** 2 / gam[i] for i in range(N)))
    claimed = -(eta - alpha + c) * s**2
    claimed_text = f"V' = -(eta - alpha + {cn}) s^2" if has_c else "V' = -(eta - alpha) s^2"
    certificate: tuple = (NegSquare(eta - alpha + c, s),)
    claimed, claimed_text, certificate = _sector_terms(frictions, slopes, f, g_of, s, sbar, x2, claimed, claimed_text,
                                                       certificate)  # fmt: skip
    lyap, estimates = claims_with(
        rob,
        V,
        f"V = (s^2 + |{bn}| sum_i theta_tilde_i^2 / gamma_i) / 2   (4.24)",
        claimed,
        claimed_text,
        "4.30-4.31",
        f"|{bn}|/gamma_i",
        [(f"theta_{i + 1}", th_hat[i] + betas[i], needed[i], "4.32-4.34", th_star[i], meanings[i]) for i in range(N)],
    )
    design = b_.finish(lyap, estimates, certificate, constraints(spec) + robust_constraints(spec), rob)
    return design if gain is None else dataclasses.replace(design, domain=gain.domain)


def _regressors(has_c: bool, sbar: ca.SX, g_of: list, f: list, c: ca.SX, b: ca.SX, rho_sx: list, kap: list,
                w: ca.SX) -> tuple[list[ca.SX], list[ca.SX]]:  # fmt: skip
    """Each estimate's regressor and the value it estimates: c/b of sbar, f_k/b of g_k(sbar), kappa_j/b of rho_j,
    1/b of w, in this order (report 4.14-4.16)."""
    regressors: list[ca.SX] = []
    th_star: list[ca.SX] = []
    if has_c:
        regressors.append(sbar)
        th_star.append(c / b)
    for k in range(len(f)):
        regressors.append(g_of[k](sbar))
        th_star.append(f[k] / b)
    for j, r in enumerate(rho_sx):
        regressors.append(r)
        th_star.append(kap[j] / b)
    regressors.append(w)
    th_star.append(1 / b)
    return regressors, th_star


def _sector_terms(frictions: tuple[Friction, ...], slopes: list, f: list, g_of: list, s: ca.SX, sbar: ca.SX,
                  x2: ca.SX, claimed: ca.SX, claimed_text: str,
                  certificate: tuple) -> tuple[ca.SX, str, tuple]:  # fmt: skip
    """V-dot's sector term -f_k s (g_k(sbar) + g_k(x2)) of each friction, its text and its certificate (4.30-4.31)."""
    var = ca.SX.sym("x")
    for k, (fr, a) in enumerate(zip(frictions, slopes, strict=True)):
        claimed = claimed - f[k] * s * (g_of[k](sbar) + g_of[k](x2))
        if a is not None:
            name = "a" if len(frictions) == 1 else f"a_{k + 1}"
            claimed_text += f" - {fr.unknown} s (tanh({name} sbar) + tanh({name} x2))"
            certificate += (Sector(f[k], s, a * sbar, a * x2, a),)
        else:
            claimed_text += f" - {fr.unknown} s (g(sbar) + g(x2)), g(x2) = {fr.text}"
            certificate += (Sector(f[k], s, sbar, x2, ca.SX(1), fr.g(var), var),)
    return claimed, claimed_text, certificate


def model(spec: Spec) -> PlantModel:
    """The rotor of eq 4.6 with the spec's true b, c, f (counts, counts/s)."""
    x1, x2, u = ca.SX.sym("x1"), ca.SX.sym("x2"), ca.SX.sym("u")
    names = ("a", "b", "c", "f")
    p = ca.SX.sym("p", 4)
    a, b, c, f = (p[i] for i in range(4))
    values = (spec.plant["a"], *(true_value(spec, k) for k in ("b", "c", "f")))
    accel = -c * x2 - f * ca.tanh(a * x2) + b * u
    return PlantModel(x1, x2, u, p, accel, names, tuple(values), {"b": b, "c": c, "f": f})


def claims(run: Any, summary: RunNumbers) -> list[Claim]:
    """Report §4.4-4.5: no saturation, a non-oscillatory response, the velocity tracks."""
    out = (
        [claim_no_saturation(summary.saturated_samples, summary.peak_abs_u, "report §4.4", run.units[2])]
        if run.u_max is not None
        else []
    )
    if run.tracking and run.spec.reference.velocity:
        band = next((r.limit for r in summary.requirements if r.requirement == "velocity_band"), None)
        first, second = claims_velocity_step(run, "report §4.4", band=VELOCITY_BAND if band is None else band)
        out += [first, dataclasses.replace(second, claim=second.claim.replace("§4.4", "§4.5"))]
    return out


def campaign_claims(spec: Spec, numbers: dict[str, Any]) -> list[Claim]:
    """:func:`claims` of a run from the numbers a campaign's batch measures in C (no trajectory).

    ``numbers`` holds ``tracking``, ``u_max``, ``velocity_unit``, ``requirements`` (the requirements
    asked of the spec's runs), ``saturated_samples``, ``peak_abs_u``, ``overshoot``, ``crossings`` and
    ``tail_abs_e2`` (see :func:`adaptive_of.plants.claims.velocity_step_claims`).
    """
    out = (
        [claim_no_saturation(numbers["saturated_samples"], numbers["peak_abs_u"], "report §4.4")]
        if numbers["u_max"] is not None
        else []
    )
    if numbers["tracking"] and spec.reference.velocity:
        band = numbers["requirements"].get("velocity_band", VELOCITY_BAND)
        first, second = velocity_step_claims("report §4.4", numbers["overshoot"], int(numbers["crossings"]),
                                             numbers["tail_abs_e2"], numbers["velocity_unit"], band=band,
                                             speed=abs(float(spec.reference.setpoint)))  # fmt: skip
        out += [first, dataclasses.replace(second, claim=second.claim.replace("§4.4", "§4.5"))]
    return out


#: The velocity band of report §4.5's claim, counts/s: the task's default requirement.
VELOCITY_BAND = 3.0


def requirements(spec: Spec) -> dict[str, float]:
    """Tracking a velocity: the velocity error within the band of §4.5; else the target's defaults."""
    return {"velocity_band": VELOCITY_BAND} if spec.reference.velocity else {}


def _figure_ref(spec: Spec, figure: str) -> str | None:
    """The shipped rotor reproduces Fig. 4.4 (one run) and Fig. 4.5 (the modes); a user's copy none."""
    if not is_builtin(spec, "cmg_rotor"):
        return None
    return {"run": "Fig. 4.4", "modes": "Fig. 4.5"}.get(figure)


PLANT_CLASS = SimplePlantClass(
    name="rotor_friction",
    description="x2' = -c x2 - f tanh(a x2) + b u, a known, b of known sign (report Ch. 4)",
    read=read,
    build=build,
    model=model,
    claims=claims,
    figure_ref=_figure_ref,
    baselines=baselines.runners,
    requirements=requirements,
    campaign_claims=campaign_claims,
)
