"""The gains kp, kz against the closed form 2.26-2.27, and the target loop 2.17 against numpy."""

import casadi as ca
import numpy as np
import pytest

from adaptive_of.design.gains import target_gains


@pytest.mark.parametrize("alpha, eta, lam", [(1.0, 5.0, 20.0), (1.0, 9.0, 16.0), (0.3, 2.0, 7.5)])
def test_gains_closed_form_and_decay_of_s(alpha, eta, lam):
    a, e, lm = (ca.SX.sym(n) for n in ("alpha", "eta", "lambda"))
    kp, kz = target_gains(a, e, lm)
    f = ca.Function("g", [a, e, lm], [kp, kz])
    kp_v, kz_v = (float(v) for v in f(alpha, eta, lam))
    assert kp_v == pytest.approx(alpha * (eta - alpha), rel=1e-15)
    assert kz_v == pytest.approx(lam - (eta - alpha), rel=1e-15)
    # target system (2.17) in (e1, e2, z): s = e2 + alpha e1 - zdot must obey s' = -(eta - alpha) s
    A = np.array([[0, 1, 0], [-(kp_v + eta * kz_v), 0, lam * kz_v], [eta, 0, -lam]])
    c = np.array([alpha - eta, 1.0, lam])  # s = c @ (e1, e2, z) with zdot = -lam z + eta e1
    assert np.allclose(c @ A, -(eta - alpha) * c)
    assert np.all(np.linalg.eigvals(A).real < 0)
