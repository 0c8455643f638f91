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

from typing import Any

import casadi as ca

from ..core.errors import DesignError, SpecError
from ..core.expr import parse_casadi
from ..core.roles import Role
from ..design.model import Decay, Design, DesignBuilder, EstimateClaim, Lyapunov, NegSquare
from ..spec.model import Spec
from ..spec.tables import Table, positive
from .coupled import filter_laws, filter_states
from .rotor_friction.procedure import constraints


def read_numbers(root: Table, n: int, regressors: int, estimates: int) -> tuple[dict, dict]:
    """[design] and [initial] for n axes, ``regressors`` filtered position regressors and ``estimates`` estimates."""
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("alpha", "eta", "lambda", "nu")}
    design["gamma"] = design_t.numbers("gamma", estimates)
    for k, v in design.items():
        positive(design_t, k, v)
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.numbers(k, n) for k in ("x1", "x2", "y", "z")}
    initial["Uf"] = init_t.numbers("Uf", regressors) if init_t.has("Uf") else (0.0,) * regressors
    initial["theta_hat"] = init_t.numbers("theta_hat", estimates)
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
    if spec.reference.kind != "none":
        raise SpecError("tracking is not implemented for several axes with unknown gains", spec.source, "reference")
    n, axes = spec.plant["n"], spec.plant["axes"]
    b = DesignBuilder(spec)
    x1 = b.signal("x1", Role.MEASURED, n)
    x2 = b.signal("x2", Role.UNMEASURED, n)
    rho = [_regressor(spec, text, x1, i + 1) for i, ax in enumerate(axes) for text in ax["rho"]]
    y, Uf, z = filter_states(b, n, len(rho), None)
    counts = [int(ax["c"] is not None) + len(ax["rho"]) + 1 for ax in axes]
    N = sum(counts)
    th_hat = [b.state(f"theta_hat_{k + 1}") for k in range(N)]
    alpha = b.known("alpha", spec.design["alpha"])
    eta = b.known("eta", spec.design["eta"])
    lam = b.known("lambda", spec.design["lambda"])
    nu = b.known("nu", spec.design["nu"])
    gam = [b.known(f"gamma_{k + 1}", g) for k, g in enumerate(spec.design["gamma"])]
    gains = [b.unknown(ax["b"], spec.unknowns[ax["b"]]) for ax in axes]
    sgn = [float(spec.unknowns[ax["b"]].sign) for ax in axes]
    damp = [ca.SX(0) if ax["c"] is None else b.unknown(ax["c"], spec.unknowns[ax["c"]]) for ax in axes]
    kap = [[b.unknown(k, spec.unknowns[k]) for k in ax["kappa"]] for ax in axes]
    b.notes.append(
        "several axes with unknown input gains: Ch. 4's I&I split would meet d beta_ij/d x1[k] x2[k] for each other "
        "axis k a regressor of axis i depends on (an unmeasured velocity); Ch. 3's filtered states give the "
        "filtered plant a measured velocity ydot, so the estimates need no beta and, with only each axis's own "
        "damping, no estimate of a filtered velocity (Ch. 3's W_hat); each axis is divided by its gain as in Ch. 4"
    )
    f = filter_laws(b, x1, (y, Uf, z), rho, "rho", "position regressor rho(x1)", (alpha, eta, lam, nu), vec=False)
    s, ydot = f.s, f.ydot
    sbar = b.define("sbar", "signal", alpha * y - f.zdot, "s - ydot, free of the filtered velocity", vector=True)
    w = b.define("w", "signal", f.kp * y + f.kz * f.zdot, "regressor of 1/b_i: kp y + kz zdot", vector=True)
    phi: list[ca.SX] = []  # the regressors, axis by axis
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
    uf = ca.vertcat(*[-sum((th_hat[k] * phi[k] for k in range(N) if axis_of[k] == i), ca.SX(0)) for i in range(n)])
    uf = b.define(
        "uf", "signal", uf, "filtered control: u_f[i] = -theta_hat_i' phi_i (3.64 divided by b_i)", vector=True
    )
    needed = [gam[k] * sgn[axis_of[k]] * s[axis_of[k]] * phi[k] for k in range(N)]
    for k in range(N):
        b.define(f"theta_hat_{k + 1}_dot", "update", needed[k], "update law gamma sgn(b_i) s_i phi (4.32 on ydot)")
        b.dynamics(f"theta_hat_{k + 1}", b.placeholder(f"theta_hat_{k + 1}_dot"), f"theta_hat_{k + 1}_dot")
    u = b.define("u", "control", b.D(uf) + nu * uf, "control u = uf' + nu uf, velocity-free (3.69-3.71)", vector=True)
    b.dynamics("x1", x2)
    positions = [sum((kap[i][j] * rho[sum(len(a["rho"]) for a in axes[:i]) + j] for j in range(len(ax["rho"]))),
                     ca.SX(0)) for i, ax in enumerate(axes)]  # fmt: skip
    b.dynamics("x2", ca.vertcat(*[-damp[i] * x2[i] + positions[i] + gains[i] * u[i] for i in range(n)]))

    # Analysis: the filtered model holds up to eps, which decays at rate nu (3.16-3.18 with the gain).
    tilde = [b.define(f"theta_tilde_{k + 1}", "analysis", th_hat[k] - star[k], "estimate error") for k in range(N)]
    eps_rows = []
    r = 0
    for i, ax in enumerate(axes):
        filtered = sum((kap[i][j] * Uf[r + j] for j in range(len(ax["rho"]))), ca.SX(0))
        r += len(ax["rho"])
        eps_rows.append((x2[i] - nu * ydot[i]) - filtered + damp[i] * ydot[i] - gains[i] * uf[i])
    eps = b.define("eps", "analysis", ca.vertcat(*eps_rows), "filter transient: y'' - model", vector=True)
    abs_b = [sgn[i] * gains[i] for i in range(n)]
    V = 0.5 * sum((s[i] ** 2 for i in range(n)), ca.SX(0)) + 0.5 * sum(
        (abs_b[axis_of[k]] * tilde[k] ** 2 / gam[k] for k in range(N)), ca.SX(0)
    )
    claimed = -sum(((eta - alpha + damp[i]) * s[i] ** 2 for i in range(n)), ca.SX(0))
    lyap = Lyapunov(
        V=V,
        claimed=claimed,
        perturbation=ca.dot(s, eps),
        decays=(Decay("eps' = -nu eps (3.16-3.18 with the input gains, the filter transient)", eps, nu),),
        V_text="V = sum_i (s_i^2 + |b_i| sum_(k of axis i) theta_tilde_k^2 / gamma_k) / 2   (3.42 with 4.24)",
        claimed_text="V' = -sum_i (eta - alpha + c_i) s_i^2 + s'eps   (3.47 with 4.30)",
    )
    V0 = 0.5 * ca.dot(s, s)
    need = _needed(b, V0, claimed + lyap.perturbation, th_hat, star, [abs_b[axis_of[k]] / gam[k] for k in range(N)])
    estimates = tuple(
        EstimateClaim(f"theta_{k + 1}", th_hat[k], need[k], "4.32-4.34 on the filtered plant", star[k], meanings[k])
        for k in range(N)
    )
    certificate = tuple(NegSquare(eta - alpha + damp[i], s[i], f"s[{i + 1}]") for i in range(n))
    return b.finish(lyap, estimates, certificate, constraints(spec))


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
