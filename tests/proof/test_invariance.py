"""The invariance prover, its coordinates, its Jacobians and its flow, against closed forms and a second evaluator."""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from adaptive_of.proof.coordinates import modal_blocks
from adaptive_of.proof.derivatives import clarke_form, jacobian_function
from adaptive_of.proof.enclosure import Box, Program, enclose
from adaptive_of.proof.flow import TaylorFlow
from adaptive_of.proof.invariance import InvariantMap, prove
from adaptive_of.proof.second_evaluator import recheck


def _toy(rho: float, lam: float, q: float = 0.1, back: float = 0.0):
    """A disc rotated by 0.3 rad and scaled by rho, a real mode scaled by lam, an input q in [-1, 1] on both, and a
    small curvature (``back``: a curvature of the real mode back into the disc): G(s, r, u) as the prover takes it."""
    s, r, u = ca.SX.sym("s", 3), ca.SX.sym("r", 2), ca.SX.sym("u", 1)
    y0 = r[0] * s[0]
    a, b = r[1] * s[1] * ca.cos(s[2]), r[1] * s[1] * ca.sin(s[2])
    c, d = np.cos(0.3), np.sin(0.3)
    y0n = lam * y0 + q * u[0] + 0.01 * a * a
    an = rho * (c * a - d * b) + q * u[0] + back * y0 * y0
    bn = rho * (d * a + c * b)
    G = ca.Function("G", [s, r, u], [ca.vertcat(y0n / r[0], an / r[1], bn / r[1]), ca.vertcat(y0n)])
    return InvariantMap(G, 1, 1, np.array([-1.0]), np.array([1.0]), (False,), (True, True))


def test_a_contracting_map_is_proven_with_the_radii_its_drive_needs_and_the_second_evaluator_agrees():
    m = _toy(0.9, 0.8)
    # the linear loop needs r0 >= 0.1 / 0.2 = 0.5 and r1 >= 0.1 / 0.1 = 1 (plus the curvature's share)
    pr = prove(m, np.array([0.6, 1.2]), np.array([100.0, 100.0]), {2: 8}, contraction=np.array([0.8, 0.9]))
    assert pr.proven, pr.why
    assert pr.r[0] >= 0.5 and pr.r[1] >= 1.0
    assert np.all(pr.worst[:1] < 1.0) and pr.worst[1] < 1.0
    lo, hi = pr.evaluated
    check = recheck(m, pr.r, lo, hi, 1.0)
    assert check.inside and check.boxes == lo.shape[1]
    # the second evaluator can fail: the same boxes with the disc's radius cut by a third leave it
    assert not recheck(m, pr.r * np.array([1.0, 0.67]), lo, hi, 1.0).inside


def test_a_map_that_expands_is_never_proven():
    m = _toy(1.01, 0.8)
    pr = prove(m, np.array([0.6, 1.2]), np.array([50.0, 50.0]), {2: 8}, contraction=np.array([0.8, 1.0]),
               max_rounds=30)  # fmt: skip
    assert not pr.proven and pr.why


def test_a_mutation_the_linearisation_does_not_see_makes_the_proof_fail():
    """The map mutated by a curvature of the real mode back into the disc (zero with its derivative at the origin,
    so the linear part, the start radii and the contractions are the same): no box of this shape is invariant (the
    disc needs r1 >= 10 (0.1 + r0^2) and the real mode r0 >= 5 (0.1 + 0.01 r1^2): no solution), and the prover,
    given room to grow a thousandfold, does not prove one; unmutated, the same call proves."""
    args = (np.array([0.6, 1.2]), np.array([600.0, 1200.0]), {2: 8})
    kw = {"contraction": np.array([0.8, 0.9]), "max_rounds": 40}
    assert prove(_toy(0.9, 0.8), *args, **kw).proven
    pr = prove(_toy(0.9, 0.8, back=1.0), *args, **kw)
    assert not pr.proven and pr.why


def test_the_clarke_form_of_a_saturation_has_a_finite_jacobian_where_it_switches():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.fmin(ca.fmax(3.0 * x, -1.0), 1.0)])
    naive = ca.Function("J", [x], [ca.jacobian(f(x), x)])
    undecided = Box.of([0.2], [0.5])  # 3x crosses 1 inside
    assert not np.isfinite(enclose(Program.of(naive), [undecided])[0].hi[0])  # CasADi's: divides by [0, 2]
    J = enclose(Program.of(jacobian_function(f, [0])), [undecided])[0]
    assert J.lo[0] <= 0.0 and J.hi[0] >= 3.0 and J.hi[0] <= 3.0 + 1e-12  # the hull of the two slopes
    g = clarke_form(f)
    for v in np.linspace(-1, 1, 41):
        assert abs(float(g(v)) - float(f(v))) <= 4e-16  # the same function (b + (a - b) rounds once more)


def test_the_block_modal_coordinates_decouple_a_jordan_block_a_pair_and_real_modes():
    J = np.array([[0.99, 1.0], [0.0, 0.99]])
    R = 0.98 * np.array([[np.cos(0.05), -np.sin(0.05)], [np.sin(0.05), np.cos(0.05)]])
    A0 = np.zeros((5, 5))
    A0[:2, :2], A0[2:4, 2:4], A0[4, 4] = J, R, 0.5
    Q = np.linalg.qr(np.random.default_rng(1).normal(size=(5, 5)))[0]
    A = Q @ A0 @ Q.T
    b = modal_blocks(A)
    assert len(b.real) == 3 and len(b.discs) == 1
    M = np.linalg.solve(b.V, A @ b.V)
    nr = len(b.real)
    for i in range(nr):  # a real coordinate: its contraction plus a coupling within a quarter of its margin
        off = np.sum(np.abs(M[i])) - abs(M[i, i])
        # (a defective block's eigenvalues move by sqrt(eps) in floats: 1e-8)
        assert abs(abs(M[i, i]) - b.real[i]) < 1e-6 and off <= 0.25 * (1 - b.real[i]) + 1e-6
    pair = M[nr:, nr:]
    assert np.allclose(pair[0, 0], pair[1, 1]) and np.allclose(pair[0, 1], -pair[1, 0])  # a rotation-scaling
    assert abs(np.hypot(pair[0, 0], pair[0, 1]) - 0.98) < 1e-9


def test_the_flow_remainder_holds_the_true_solution_of_a_pendulum():
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    flow = TaylorFlow.of(x, p, ca.vertcat(x[1], p[1] * ca.sin(x[0]) - 0.2 * x[1] + p[0]), 4)
    T = 0.05
    x0, pp = ca.SX.sym("x0", 2), ca.SX.sym("pp", 2)
    poly = ca.Function("poly", [x0, pp], [flow.polynomial(x0, pp, T)])
    rng = np.random.default_rng(0)
    c = rng.normal(0, 0.1, (2, 40))
    X = Box.of(c - 0.01, c + 0.01)
    U = Box.of(np.full((1, 40), -1.0), np.full((1, 40), 1.0))
    P = Box.of(np.full((1, 40), 19.0), np.full((1, 40), 20.0))
    R = flow.remainder(X, [Box(np.vstack([U.lo, P.lo]), np.vstack([U.hi, P.hi]))], T)
    assert np.all(np.isfinite(R.lo)) and np.max(R.hi - R.lo) < 1e-4
    for j in range(40):
        xs = c[:, j] + rng.uniform(-0.01, 0.01, 2)
        us, th = rng.uniform(-1, 1), rng.uniform(19, 20)
        sol = solve_ivp(lambda t, y, th=th, us=us: [y[1], th * np.sin(y[0]) - 0.2 * y[1] + us], [0, T], xs, rtol=1e-12,
                        atol=1e-13)  # fmt: skip
        dev = sol.y[:, -1] - np.asarray(poly(xs, [us, th])).ravel()
        assert np.all(R.lo[:, j] - 1e-11 <= dev) and np.all(dev <= R.hi[:, j] + 1e-11), (j, dev, R.lo[:, j])


def test_a_kinked_plant_takes_the_flow_order_its_smoothness_allows_and_its_remainder_holds_across_the_kink():
    """x2' = -k x2 |x2| + u (quadratic drag): x2 is only twice differentiable where it crosses 0, and CasADi's
    derivative of |x2| (sign) drops the jump, so an order-4 Lagrange remainder does not hold there (measured: 1.1e-5
    off with a remainder of 7.4e-10); the order is capped where the Lie derivatives start to jump (1: the second
    holds sign(x2)), and the remainder holds the true solution over steps that cross 0 (an independent integrator)."""
    from adaptive_of.proof.flow import smooth_order  # noqa: PLC0415

    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 1)
    drag = ca.vertcat(x[1], -(2.0 / 3.0) * x[1] * ca.fabs(x[1]) + p[0])
    assert smooth_order(x, p, drag, 4) == 1
    assert smooth_order(x, p, ca.vertcat(x[1], -ca.sign(x[1]) + p[0]), 4) == 0  # a jump in f itself
    assert smooth_order(x, p, ca.vertcat(x[1], -ca.sin(x[0]) + p[0]), 4) == 4  # smooth: as asked
    assert smooth_order(x, p, ca.vertcat(x[1], -ca.tanh(5 * x[1]) + p[0]), 4) == 4  # the tanh's |x| is analytic
    flow = TaylorFlow.of(x, p, drag, 4)
    assert flow.order == 1
    T = 0.01
    x0, pp = ca.SX.sym("x0", 2), ca.SX.sym("pp", 1)
    poly = ca.Function("poly", [x0, pp], [flow.polynomial(x0, pp, T)])
    rough = TaylorFlow(x, p, drag, 4)  # the uncapped order, built by hand: the remainder it would give
    object.__setattr__(rough, "_lie", rough._lie_derivatives(5))
    object.__setattr__(rough, "_rhs", flow._rhs)
    object.__setattr__(rough, "_top", Program.of(ca.Function("top", [x, p], [rough._lie[5]])))
    poly4 = ca.Function("poly4", [x0, pp], [rough.polynomial(x0, pp, T)])
    missed = 0
    for x20, u in ((5e-4, -5.0), (0.02, -5.0), (-0.01, 3.0), (0.0, 1.0), (-3e-3, 0.4)):
        xs = np.array([0.1, x20])
        sol = solve_ivp(lambda t, y, u=u: [y[1], -(2.0 / 3.0) * y[1] * abs(y[1]) + u], [0, T], xs, rtol=1e-13,
                        atol=1e-15, max_step=T / 2000)  # fmt: skip
        point = [Box(xs[:, None].copy(), xs[:, None].copy()), [Box(np.array([[u]]), np.array([[u]]))]]
        R = flow.remainder(point[0], point[1], T)
        dev = sol.y[:, -1] - np.asarray(poly(xs, [u])).ravel()
        assert np.all(R.lo[:, 0] - 1e-12 <= dev) and np.all(dev <= R.hi[:, 0] + 1e-12), (x20, u, dev, R.lo, R.hi)
        R4 = rough.remainder(point[0], point[1], T)
        dev4 = sol.y[:, -1] - np.asarray(poly4(xs, [u])).ravel()
        missed += int(not np.all((R4.lo[:, 0] <= dev4) & (dev4 <= R4.hi[:, 0])))
    assert missed >= 3  # the uncapped order misses the crossings: the check above can fail


def _slow(rho: float = 0.99, cartesian: bool = True):
    """A slow loop like the CMG rotor's: a disc turned by 0.01 rad and scaled by rho, a real mode scaled by 0.995, an
    input q in [-1, 1] and curvatures between them; ``cartesian``: with the map of the Cartesian disc (Gc)."""
    s, r, u = ca.SX.sym("s", 3), ca.SX.sym("r", 2), ca.SX.sym("u", 1)
    c, d = np.cos(0.01), np.sin(0.01)

    def images(y0, a, b):
        y0n = 0.995 * y0 + 0.01 * u[0] + 1e-4 * a * b
        an = rho * (c * a - d * b) + 0.01 * u[0] + 2e-4 * y0 * y0
        bn = rho * (d * a + c * b) + 1e-4 * a * y0
        return ca.vertcat(y0n / r[0], an / r[1], bn / r[1]), ca.vertcat(y0n)

    polar = images(r[0] * s[0], r[1] * s[1] * ca.cos(s[2]), r[1] * s[1] * ca.sin(s[2]))
    G = ca.Function("G", [s, r, u], list(polar))
    Gc = ca.Function("Gc", [s, r, u], list(images(r[0] * s[0], r[1] * s[1], r[1] * s[2]))) if cartesian else None
    return InvariantMap(G, 1, 1, np.array([-1.0]), np.array([1.0]), (False,), (True, True), Gc)


def test_the_second_order_form_bounds_the_map_and_proves_a_slow_loop_the_mean_value_form_cannot():
    """A loop whose modes contract by 0.5 % and 1 % a step (the rotor's kind): with the second-order forms it is
    proven in few boxes; every bound holds the map's own values at 200 random points of each box (an independent
    check of the forms), the Arb evaluator agrees, and a set a fifth smaller is not proven; the mean-value form
    alone does not prove it in the same number of boxes."""
    from adaptive_of.proof.invariance import enclose_boxes  # noqa: PLC0415

    r0, r_max, kw = np.array([2.5, 1.2]), np.array([100.0, 100.0]), {"contraction": np.array([0.995, 0.99])}
    m = _slow()
    pr = prove(m, r0, r_max, {2: 8}, max_boxes=400, **kw)
    assert pr.proven, pr.why
    lo, hi = pr.evaluated
    enc = enclose_boxes(m, pr.r, lo, hi)
    rng = np.random.default_rng(0)
    f = m.G.map(200)
    for j in range(lo.shape[1]):
        pts = lo[:, j : j + 1] + (hi - lo)[:, j : j + 1] * rng.uniform(size=(lo.shape[0], 200))
        v = np.asarray(f(pts[:3], np.tile(pr.r[:, None], (1, 200)), pts[3:])[0])
        assert np.all(np.abs(v[0]) <= enc.bound[0, j]) and np.all(v[1] ** 2 + v[2] ** 2 <= enc.bound[1, j])
    assert recheck(m, pr.r, lo, hi, 1.0).inside
    assert not recheck(m, pr.r * 0.8, lo, hi, 1.0).inside
    mv = prove(_slow(cartesian=False), pr.r, pr.r, {2: 8}, max_boxes=4 * lo.shape[1], **kw)
    assert not mv.proven, mv.boxes
