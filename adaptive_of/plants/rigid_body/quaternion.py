"""Unit-quaternion algebra on CasADi column vectors, scalar part first: q = (q_0, q_v)."""

from __future__ import annotations

import casadi as ca


def qmul(p: ca.SX, q: ca.SX) -> ca.SX:
    r"""The Hamilton product :math:`p \otimes q = (p_0 q_0 - p_v \cdot q_v,\ p_0 q_v + q_0 p_v + p_v \times q_v)`."""
    p0, pv, q0, qv = p[0], p[1:4], q[0], q[1:4]
    return ca.vertcat(p0 * q0 - ca.dot(pv, qv), p0 * qv + q0 * pv + ca.cross(pv, qv))


def conj(q: ca.SX) -> ca.SX:
    """The conjugate (0, -q_v) + q_0: the inverse of a unit quaternion, polynomial in q."""
    return ca.vertcat(q[0], -q[1:4])


def pure(v: ca.SX) -> ca.SX:
    """The pure quaternion (0, v) of a 3-vector."""
    return ca.vertcat(ca.SX(0), v)


def vec(q: ca.SX) -> ca.SX:
    """The vector part q_v."""
    return q[1:4]


def matrix(entries: tuple[ca.SX, ...]) -> ca.SX:
    """The symmetric 3x3 matrix of (J_11, J_22, J_33, J_12, J_13, J_23)."""
    j11, j22, j33, j12, j13, j23 = entries
    return ca.vertcat(ca.horzcat(j11, j12, j13), ca.horzcat(j12, j22, j23), ca.horzcat(j13, j23, j33))


def adjugate(m: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The adjugate and the determinant of a 3x3 matrix, written out (so that J^-1 = adj J / det J is rational)."""
    c = [[m[(i + 1) % 3, (j + 1) % 3] * m[(i + 2) % 3, (j + 2) % 3]
          - m[(i + 1) % 3, (j + 2) % 3] * m[(i + 2) % 3, (j + 1) % 3] for j in range(3)] for i in range(3)]  # fmt: skip
    adj = ca.vertcat(*[ca.horzcat(*[c[j][i] for j in range(3)]) for i in range(3)])  # the transposed cofactors
    det = m[0, 0] * c[0][0] + m[0, 1] * c[0][1] + m[0, 2] * c[0][2]
    return adj, det
