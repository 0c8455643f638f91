"""The loop in python-control: the continuous closed loop against simulate --mode continuous, the sampled
controller and plant against the Python twin (bit for bit), and the linearised loop against the certificate."""

from __future__ import annotations

import sys

import casadi as ca
import numpy as np
import pytest

ct = pytest.importorskip("control")
from scipy.optimize import linear_sum_assignment  # noqa: E402

import adaptive_of as aof  # noqa: E402
from adaptive_of import plants  # noqa: E402
from adaptive_of.codegen.step import build_step  # noqa: E402
from adaptive_of.core.errors import MissingExtraError  # noqa: E402
from adaptive_of.pipeline.steps import build_design  # noqa: E402
from adaptive_of.sim import runs, twin  # noqa: E402
from adaptive_of.verify.certify import loop_map  # noqa: E402


def _design(name: str):
    return build_design(aof.load_spec(name))


@pytest.mark.parametrize("name", ["pendulum", "cmg_rotor"])
def test_closed_loop_matches_simulate_continuous_over_20_s(name):
    design = _design(name)
    s = aof.to_control(design)
    assert set(s.plant.input_labels) == {"u"} and set(s.plant.output_labels) == {"y"}
    assert set(s.controller.input_labels) == {"y"} and set(s.controller.output_labels) == {"u"}
    ref = runs.continuous(design, 20.0)
    t = ref.columns["t"]
    res = ct.input_output_response(s.closed_loop, t, 0, X0=s.x0, solve_ivp_method="DOP853",
                                   solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-10})  # fmt: skip
    compared = 0
    for i, label in enumerate(s.closed_loop.state_labels):
        col = label.split("_", 1)[1]
        if col not in ref.columns:
            continue
        want, got = ref.columns[col], res.states[i]
        # 1e-6 absolute, or 1e-6 of the column's peak for the rotor's positions in counts (x1 and r1 reach
        # 5.4e5): there the reference's own CVODES tolerance (reltol 1e-10) allows 5.4e-5
        assert np.max(np.abs(got - want)) <= 1e-6 * max(1.0, np.max(np.abs(want))), col
        compared += 1
    assert compared == len(s.closed_loop.state_labels)
    u = res.outputs[list(s.closed_loop.output_labels).index("u")]
    assert np.max(np.abs(u - ref.columns["u"])) <= 1e-6 * max(1.0, np.max(np.abs(ref.columns["u"])))


def test_the_sampled_controller_returns_the_twins_commands_bit_for_bit():
    design = _design("cmg_rotor")
    s = aof.to_control(design)
    assert s.sampled_controller.dt == 1.0 / design.spec.target.rate_hz
    step = build_step(design)
    model = plants.get(design.spec.plant_class).model(design.spec)
    raw, _ = twin.run(twin.DesignController(step), model, design.spec, 2.0, every=1)
    res = ct.input_output_response(s.sampled_controller, raw["t"], raw["counts"].reshape(1, -1),
                                   X0=s.sampled_x0[2:])  # fmt: skip
    assert np.array_equal(res.outputs, raw["u_cmd"])


def test_the_sampled_loop_is_simulate_discrete_to_the_last_bit():
    design = _design("pendulum")
    s = aof.to_control(design)
    step = build_step(design)
    model = plants.get(design.spec.plant_class).model(design.spec)
    raw, _ = twin.run(twin.DesignController(step), model, design.spec, 2.0, every=1)
    res = ct.input_output_response(s.sampled_loop, raw["t"], 0, X0=s.sampled_x0)
    out = list(s.sampled_loop.output_labels)
    assert np.array_equal(res.outputs[out.index("u")], raw["u_cmd"])
    assert np.array_equal(res.outputs[out.index("counts")], raw["counts"])
    assert np.array_equal(res.states[0], raw["x1"]) and np.array_equal(res.states[1], raw["x2"])


@pytest.mark.parametrize("name", ["cmg_rotor", "pendulum"])
def test_linearised_closed_loop_has_the_certificates_eigenvalues(name):
    """control.linearize at the certificate's operating point against the one-period map's Jacobian there.

    The certificate's A is the Jacobian of the sampled loop's one-period map ``loop_map(d).phi``
    (built here from it as the certificate builds it). A continuous eigenvalue lambda appears in
    it as mu ~ exp(lambda T), up to the discretisation (Euler states, command held over the
    period): log(mu) / T - lambda is first order in T. So (a) at the certificate's period every
    eigenvalue pairs with one of log(mu) / T to within T * rho^2 (rho the continuous spectral
    radius), and (b) the map's phi at T / 100 brings every simple eigenvalue 50 times closer.
    (The rotor's reference generator has a double pole at -1: a defective pair that
    control.linearize's finite differences split by ~6e-4, so (b) leaves it out.)
    """
    d = aof.derive(name)
    cert = aof.certify(d, run_check=False, prove=False)  # the operating point alone
    op = cert.region.operating_point
    lm = loop_map(d)
    T0 = lm.step.dt
    X, T = ca.SX.sym("X", len(lm.names)), ca.SX.sym("T")
    jac = ca.Function("A", [X, T], [ca.jacobian(lm.phi(X, T, ca.DM.zeros(2 * lm.ny)), X)])
    X0 = ca.DM([op[n] for n in lm.names])
    s = aof.to_control(d)
    cpu, r2_offset = lm.step.counts_per_unit, lm.step.r2_offset
    point = []
    for label in s.closed_loop.state_labels:
        n = label.split("_", 1)[1]
        # the certificate's position is the error x1 * cpu - r1 when r1 is tracked: put r1 at 0
        point.append({"x1": op["pos_1"] / cpu, "x2": op["x2_1"], "r1": 0.0,
                      "r2": op.get("r2_dev", 0.0) + r2_offset}.get(n, op.get(n)))  # fmt: skip
    lam = np.linalg.eigvals(ct.linearize(s.closed_loop, np.array(point, dtype=float), []).A)
    if len(lam) == len(lm.names) + 1:  # the continuous loop keeps x1 and r1 apart: one more eigenvalue, 0
        lam = np.delete(lam, np.argmin(np.abs(lam)))
    assert len(lam) == len(lm.names)

    def errors(period: float) -> np.ndarray:
        rates = np.log(np.linalg.eigvals(np.array(jac(X0, period))).astype(complex)) / period
        cost = np.abs(lam[:, None] - rates[None, :])
        i, j = linear_sum_assignment(cost)
        return cost[i, j][np.argsort(i)]

    e0, e1 = errors(T0), errors(T0 / 100)
    rho = np.max(np.abs(lam))
    assert np.all(e0 <= T0 * rho**2), (lam, e0)
    gaps = np.array([np.min(np.abs(np.delete(lam, k) - lam[k])) for k in range(len(lam))])
    simple = (gaps > 1e-2) & (e0 > 1e-9)
    assert simple.sum() >= 3 and np.all(e1[simple] <= e0[simple] / 50), (lam, e0, e1)


def test_without_python_control_the_extra_is_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(MissingExtraError, match=r"adaptive-of\[control\]"):
        aof.to_control("pendulum")
