"""Gains kp, kz that make s = e2 + alpha e1 - zdot decay on the target system (report 2.17, 4.11)."""

from __future__ import annotations

import casadi as ca


def target_gains(alpha: ca.SX, eta: ca.SX, lam: ca.SX) -> tuple[ca.SX, ca.SX]:
    r"""Solve for the gains of the passivity-based target loop.

    On the target system

    .. math:: \dot e_1 = e_2,\quad \dot e_2 = -k_p e_1 - k_z \dot z,\quad
              \ddot z = -\lambda \dot z + \eta e_2,

    with :math:`s = e_2 + \alpha e_1 - \dot z`, the rate
    :math:`\rho = -\partial \dot s / \partial e_2 = \eta - \alpha` is fixed by the filter,
    and :math:`k_p, k_z` are chosen so that :math:`\dot s + \rho s` has no :math:`e_1` and
    no :math:`\dot z` term, i.e. :math:`\dot s = -\rho s`. The two coefficient equations are
    affine in :math:`(k_p, k_z)` and solved by Cramer's rule, symbolically.

    Returns
    -------
    kp, kz : casadi.SX
        :math:`\alpha(\eta - \alpha)` and :math:`\lambda - (\eta - \alpha)` (report 2.26-2.27),
        as CasADi computes them.
    """
    e1, e2, zd, kp, kz = (ca.SX.sym(n) for n in ("e1", "e2", "zd", "kp", "kz"))
    s = e2 + alpha * e1 - zd
    s_dot = (
        e2 * ca.jacobian(s, e1)
        + (-kp * e1 - kz * zd) * ca.jacobian(s, e2)
        + (-lam * zd + eta * e2) * ca.jacobian(s, zd)
    )
    rho = -ca.jacobian(s_dot, e2)
    residual = s_dot + rho * s
    coeffs = ca.jacobian(residual, ca.vertcat(e1, zd)).T  # affine in (kp, kz)
    gains = ca.vertcat(kp, kz)
    M = ca.jacobian(coeffs, gains)
    c = ca.substitute(coeffs, gains, ca.DM.zeros(2))
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    kp_sol = (-c[0] * M[1, 1] + c[1] * M[0, 1]) / det
    kz_sol = (-c[1] * M[0, 0] + c[0] * M[1, 0]) / det
    return ca.simplify(kp_sol), ca.simplify(kz_sol)
