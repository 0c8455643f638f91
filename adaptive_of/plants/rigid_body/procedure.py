r"""Rate-free attitude set-point control of a rigid body of unknown inertia: Tayebi's auxiliary quaternion.

The plant (x1 = q the attitude, a unit quaternion measured by a star tracker; x2 = w the body
rate, unmeasured; J the inertia, unknown, symmetric positive definite):

.. math:: \dot q = \tfrac12 q \otimes (0, \omega), \qquad J \dot\omega = -\omega \times J\omega + \tau.

The law (A. Tayebi, "Unit quaternion-based output feedback for the attitude tracking problem",
IEEE TAC 53(6), 2008, in its set-point form): the attitude error :math:`\tilde q = q_d^* \otimes
q`, an auxiliary unit quaternion b (the controller's state) with :math:`\dot b = \tfrac12 b
\otimes (0, \Omega)`, :math:`\Omega = \Gamma \bar b_v`, :math:`\bar b = b^* \otimes \tilde q`, and
the torque :math:`\tau = -k_p \tilde q_v - k_d \bar b_v`. With :math:`V = \tfrac12 \omega^T J
\omega + 2 k_p (1 - \tilde q_0) + 2 k_d (1 - \bar b_0)`, :math:`\dot V = -k_d \Gamma |\bar b_v|^2`
for any symmetric J, since :math:`\omega^T(\omega \times J\omega) = 0`. Conjugates stand for
inverses, so the identity is polynomial (rational in J through :math:`J^{-1} = \operatorname{adj}
J / \det J`) and needs no unit-norm substitution; the norms of q and b are conserved
(proved too), which is what makes V positive definite on the unit spheres.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ...core import Role, SpecError, numeric
from ...design import Constraint, Decay, Design, DesignBuilder, Lyapunov, NegSquare
from ...spec import Spec, Table, positive, true_value, unknown
from ..claims import asymptotic, claim_no_saturation
from ..protocol import Claim, PlantModel, RunNumbers, SimplePlantClass
from .quaternion import adjugate, conj, matrix, pure, qmul, vec

#: The inertia's unknowns: principal moments, then products, in kg m^2.
INERTIA = ("J_11", "J_22", "J_33", "J_12", "J_13", "J_23")
#: How far from 1 a given unit quaternion's norm may be (the spec's decimals).
UNIT_TOLERANCE = 1e-9
#: The settling band of the attitude claim, in star-tracker counts of each error component.
BAND_COUNTS = 10.0
SOURCE = 'A. Tayebi, "Unit quaternion-based output feedback for the attitude tracking problem", IEEE TAC 53(6), 2008'


def _unit(t: Table, key: str, value: tuple[float, ...]) -> None:
    norm = float(np.sqrt(sum(v * v for v in value)))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise t.err(key, f"must be a unit quaternion (scalar part first), got norm {norm!r}")


def read(root: Table, plant: Table) -> tuple[dict, dict, dict, dict]:
    """[unknowns] J_11 .. J_23, [design] kp, kd, gamma, q_d and [initial] x1 (q), x2 (w), b."""
    unknowns_t = root.table("unknowns")
    unknowns = {n: unknown(n, unknowns_t.raw(n), root.source, f"unknowns.{n}") for n in INERTIA}
    unknowns_t.done()
    trues = [unknowns[n].true for n in INERTIA]
    if all(v is not None for v in trues):
        eig = np.linalg.eigvalsh(np.array([[trues[0], trues[3], trues[4]], [trues[3], trues[1], trues[5]],
                                           [trues[4], trues[5], trues[2]]]))  # fmt: skip
        if eig[0] <= 0:
            raise SpecError(f"the true inertia must be positive definite, its eigenvalues are {eig.tolist()}",
                            root.source, "unknowns")  # fmt: skip
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("kp", "kd", "gamma")}
    for k, v in design.items():
        positive(design_t, k, v)
    design["q_d"] = design_t.numbers("q_d", 4)
    _unit(design_t, "q_d", design["q_d"])
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.numbers(k, n) for k, n in (("x1", 4), ("x2", 3), ("b", 4))}
    _unit(init_t, "x1", initial["x1"])
    _unit(init_t, "b", initial["b"])
    init_t.done()
    return {}, unknowns, design, initial


def constraints(spec: Spec) -> tuple[Constraint, ...]:
    """The set-point is a unit quaternion; with a [target], the torque can never reach the wheels' limit."""
    d = spec.design
    norm2 = sum(v * v for v in d["q_d"])
    out = [
        Constraint(
            "unit set-point",
            "|q_d| = 1 (V >= 0 needs |q_d^* (x) q| = 1)",
            abs(norm2 - 1.0) <= 2 * UNIT_TOLERANCE,
            f"|q_d|^2 = {norm2!r}",
            "design.q_d",
        ),  # fmt: skip
    ]
    if spec.target is not None:
        kp, kd, u_max = d["kp"], d["kd"], spec.target.u_max
        out.append(
            Constraint(
                "no saturation",
                "kp + kd < u_max: |tau_i| <= kp |q~_v,i| + kd |bbar_v,i| <= kp + kd for unit quaternions, so the "
                "torque never reaches the limit and the proof covers the saturated actuator",
                kp + kd < u_max,
                f"kp + kd = {kp + kd:g}, u_max = {u_max:g} (margin {100 * (1 - (kp + kd) / u_max):.3g} %)",
                "design.kp, design.kd, target.u_max",
            )
        )
    return tuple(out)


def build(spec: Spec) -> Design:
    """Tayebi's set-point law in CasADi, with V, its claimed derivative and the conserved norms."""
    if spec.reference.kind != "none":
        raise SpecError(
            "the rigid_body class regulates to the set-point design.q_d; tracking a moving attitude with "
            "unknown J needs the rate w in the regressor (w x J w does not vanish for w_d != 0)",
            spec.source,
            "reference",
        )
    b_ = DesignBuilder(spec)
    q = b_.signal("x1", Role.MEASURED, 4)
    w = b_.signal("x2", Role.UNMEASURED, 3)
    b = b_.state("b", 4)
    kp = b_.known("kp", spec.design["kp"])
    kd = b_.known("kd", spec.design["kd"])
    gamma = b_.known("gamma", spec.design["gamma"])
    q_d = b_.known("q_d", tuple(spec.design["q_d"]))
    J = matrix(tuple(b_.unknown(n, spec.unknowns[n]) for n in INERTIA))
    b_.notes.append(
        f"procedure: {SOURCE}, set-point form (q_d constant): the auxiliary quaternion b is the controller's "
        "state; no rate gyro (w is unmeasured) and no inertia in the law (J unknown, not estimated: V-dot "
        "does not depend on J because w'(w x J w) = 0, so no adaptation is needed)"
    )
    b_.notes.append(
        "conjugates stand for inverses (q^-1 = q^* on the unit sphere): the V-dot identity is then polynomial in "
        "q, b, q_d (rational in J through adj J / det J) and holds without substituting the unit norms; the "
        "norms of x1 and b are conserved (the two rate-0 lines of the identity check), which gives V >= 0"
    )
    b_.notes.append(
        "V-dot = -kd gamma |bbar_v|^2 <= 0 is negative semi-definite: convergence of the attitude error is "
        "LaSalle's step, argued, not checked by the tool: on V-dot = 0, bbar_v = 0, so b' = 0 and bbar_v' = "
        "bbar_0 w / 2 = 0 with bbar_0 = +-1, so w = 0, w' = 0, tau = -kp q~_v = 0: q~_v -> 0, almost "
        "globally (q~_0 = -1, the same attitude, is the other equilibrium; with b it is unstable)"
    )
    b_.notes.append(
        "honest limit: tracking a moving q_d(t) with unknown J needs w in the regressor (J w_d' and "
        "w x J w_d do not vanish), which this design does not have: the slew is a set-point"
    )
    q_err = b_.define("q_err", "signal", qmul(conj(q_d), q), "attitude error q~ = q_d^* (x) q (measured)", vector=True)
    bbar = b_.define("bbar", "signal", qmul(conj(b), q_err), "bbar = b^* (x) q~", vector=True)
    omega = b_.define("Omega", "filter", gamma * vec(bbar), "the auxiliary quaternion's rate Omega = gamma bbar_v",
                      vector=True)  # fmt: skip
    b_dot = b_.define("b_dot", "filter", 0.5 * qmul(b, pure(omega)), "b' = b (x) (0, Omega) / 2", vector=True)
    b_.dynamics("b", b_dot, "b_dot")
    u = b_.define("u", "control", -kp * vec(q_err) - kd * vec(bbar), "torque tau = -kp q~_v - kd bbar_v",
                  vector=True)  # fmt: skip
    adj, det = adjugate(J)
    b_.dynamics("x1", 0.5 * qmul(q, pure(w)))
    b_.dynamics("x2", (adj @ (-ca.cross(w, J @ w) + u)) / det)

    # The claims, written again from the base symbols: a changed law is measured against them.
    qe = qmul(conj(q_d), q)
    be = qmul(conj(b), qe)
    V = 0.5 * ca.dot(w, J @ w) + 2 * kp * (1 - qe[0]) + 2 * kd * (1 - be[0])
    claimed = -kd * gamma * ca.dot(vec(be), vec(be))
    lyap = Lyapunov(
        V=V,
        claimed=claimed,
        perturbation=ca.SX(0),
        decays=(
            Decay("|x1|^2 - 1 conserved (rate 0: the attitude stays a unit quaternion)", ca.dot(q, q) - 1, ca.SX(0)),
            Decay("|b|^2 - 1 conserved (rate 0: b stays a unit quaternion)", ca.dot(b, b) - 1, ca.SX(0)),
        ),
        V_text="V = w'J w/2 + 2 kp (1 - q~_0) + 2 kd (1 - bbar_0)",
        claimed_text="V' = -kd gamma |bbar_v|^2   (Tayebi 2008, set-point form)",
    )
    certificate = (NegSquare(kd * gamma, vec(be), "bbar_v"),)
    monitors = (("q_err", qe), ("b_norm", ca.sqrt(ca.dot(b, b))))
    return b_.finish(lyap, (), certificate, constraints(spec), monitors=monitors)


def _inertia(p: ca.SX) -> ca.SX:
    return matrix(tuple(p[i] for i in range(6)))


def model(spec: Spec) -> PlantModel:
    """q' = q (x) (0, w) / 2 (renormalised after every sample), J w' = -w x J w + tau, with the true J."""
    x1, x2, u = ca.SX.sym("x1", 4), ca.SX.sym("x2", 3), ca.SX.sym("u", 3)
    p = ca.SX.sym("p", 6)
    J = _inertia(p)
    adj, det = adjugate(J)
    accel = (adj @ (-ca.cross(x2, J @ x2) + u)) / det
    values = tuple(true_value(spec, n) for n in INERTIA)
    return PlantModel(x1, x2, u, p, numeric(accel), INERTIA, values, {n: p[i] for i, n in enumerate(INERTIA)},
                      rate=numeric(0.5 * qmul(x1, pure(x2))), unit_norm=True)  # fmt: skip


def attitude_error(spec: Spec, q: np.ndarray) -> np.ndarray:
    """The error quaternion q_d^* (x) q per row (4 x rows), for a run's columns."""
    qd = np.asarray(spec.design["q_d"], dtype=float)
    d0, dv = qd[0], -qd[1:]
    q0, qv = q[0], q[1:]
    e0 = d0 * q0 - dv @ qv
    ev = d0 * qv + np.outer(dv, q0) + np.cross(dv[:, None], qv, axis=0)
    return np.vstack([e0, ev])


def claims(run: Any, summary: RunNumbers) -> list[Claim]:
    """The attitude error settles within ten star-tracker counts; no saturation; the wheels' torque margin."""
    spec, t = run.spec, run.columns["t"]
    q = np.vstack(run.series("x1"))
    err = attitude_error(spec, q)
    cpu = spec.target.counts_per_position_unit if spec.target is not None else 1e5
    band = BAND_COUNTS / cpu
    tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
    size = np.max(np.abs(err[1:]), axis=0)
    worst = float(np.max(size[tail]))
    angle = float(np.degrees(2 * np.arcsin(min(1.0, float(np.max(np.linalg.norm(err[1:, tail], axis=0)))))))
    first = float(np.degrees(2 * np.arcsin(min(1.0, float(np.linalg.norm(err[1:, 0]))))))
    value = (
        f"max |q~_v,i| over the last 10 % of the run {worst:.3g} ({worst * cpu:.3g} counts), error angle "
        f"{angle:.3g} deg, from {first:.3g} deg at t = 0"
    )
    claim = f"the attitude error settles within {BAND_COUNTS:g} star-tracker counts ({band:.3g} per component)"
    # the trend of the error's size |q~_v| (the angle's sine of half): a component can grow while the angle shrinks
    out = [
        asymptotic(claim, t, np.linalg.norm(err[1:], axis=0), band, "(|q~_v|)", value, worst <= band, run.columns["V"])
    ]
    if run.u_max is not None:
        out.append(
            claim_no_saturation(
                summary.saturated_samples,
                summary.peak_abs_u,
                "Tayebi's law within the wheels' limit",
                spec.target.u_unit,
            )
        )
    return out


def requirements(spec: Spec) -> dict[str, float]:
    """The torque never beyond the wheels' limit (the attitude band is the class's claim: the generic position
    band would read the quaternion's components as errors)."""
    return {"peak_command": spec.target.u_max} if spec.target is not None else {}


PLANT_CLASS = SimplePlantClass(
    name="rigid_body",
    description="rigid-body attitude q' = q (x) (0, w)/2, J w' = -w x J w + tau: rate-free, J unknown (Tayebi 2008)",
    read=read,
    build=build,
    model=model,
    claims=claims,
    requirements=requirements,
    learning=lambda spec: ((), ()),  # no estimates: gamma is the auxiliary quaternion's gain, not a learning rate
)
