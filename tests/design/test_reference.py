"""reference: r1(t) of any smooth expression, the velocity step of report eq 4.42 and the prefiltered step.

Each is checked against an independent computation: hand derivatives, the closed form of a
critically damped step response, the characteristic polynomial of the generator, the C loop
against its Python twin bit for bit.
"""

import math
import re

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.codegen.step import Controller, build_step
from adaptive_of.core.errors import SpecError
from adaptive_of.core.sympy_bridge import to_sympy1
from adaptive_of.design.reference import smoothness_violation

from ..conftest import spec_text


def with_reference(name: str, lines: str, extra: dict[str, str] | None = None) -> aof.Spec:
    """A built-in spec with its [reference] replaced by (or given) ``lines``."""
    text = spec_text(name, extra)
    text = re.sub(r"\[reference\][^\[]*", "", text)
    text = text.replace("[initial]", f"[reference]\n{lines}\n\n[initial]", 1)
    return aof.parse_spec(text, f"{name}_ref.toml")


def expression(r1: str) -> str:
    return f'kind = "expression"\nr1 = "{r1}"'


def step(value: float, order: int, bandwidth: float, of: str = "position") -> str:
    return f'kind = "step"\nof = "{of}"\nvalue = {value!r}\norder = {order}\nbandwidth = {bandwidth!r}'


def closed_form(value: float, order: int, lam: float, t: np.ndarray) -> np.ndarray:
    """The step response of lam^n / (s + lam)^n from rest: value (1 - e^(-lam t) sum_(k<n) (lam t)^k / k!)."""
    partial = sum((lam * t) ** k / math.factorial(k) for k in range(order))
    return value * (1.0 - np.exp(-lam * t) * partial)


def closed_form_integral(value: float, order: int, lam: float, t: np.ndarray) -> np.ndarray:
    """Its integral from 0: value (t - n/lam + e^(-lam t) sum_(k<n) (n - k) (lam t)^k / (k! lam))."""
    tail = sum((order - k) * (lam * t) ** k / math.factorial(k) for k in range(order))
    return value * (t - order / lam + np.exp(-lam * t) * tail / lam)


# the velocity step of report eq 4.42 ------------------------------------------------------------


def test_the_velocity_step_is_the_critically_damped_closed_form():
    t = aof.simulate("cmg_rotor", "continuous", 6.0)
    omega, wn = 3.0e4, 1.0  # the spec's omega and omega_n, zeta = 1
    tt = t["t"]
    r2 = omega * (1.0 - (1.0 + wn * tt) * np.exp(-wn * tt))  # critically damped step response
    r1 = omega * (tt - 2.0 / wn + (tt + 2.0 / wn) * np.exp(-wn * tt))  # its integral from 0
    assert np.max(np.abs(t["r2"] - r2)) < 1e-5 * omega
    assert np.max(np.abs(t["r1"] - r1)) < 1e-5 * omega


# r1(t): any smooth expression --------------------------------------------------------------------


def test_an_expression_reference_gives_its_derivatives():
    t = aof.simulate("scalar_tracking", "continuous", 2.0)
    assert np.max(np.abs(t["r1"] - np.sin(t["t"]))) < 1e-12
    assert np.max(np.abs(t["r2"] - np.cos(t["t"]))) < 1e-12


# r1 text -> (r1, r2, r3, r4) by hand, as functions of t
HAND = {
    "1": (lambda t: 1.0, lambda t: 0.0, lambda t: 0.0, lambda t: 0.0),
    "pi/4": (lambda t: math.pi / 4, lambda t: 0.0, lambda t: 0.0, lambda t: 0.0),
    "pi/4 + 0*t": (lambda t: math.pi / 4, lambda t: 0.0, lambda t: 0.0, lambda t: 0.0),
    "0.1*t": (lambda t: 0.1 * t, lambda t: 0.1, lambda t: 0.0, lambda t: 0.0),
    "t**2/10": (lambda t: t * t / 10, lambda t: t / 5, lambda t: 0.2, lambda t: 0.0),
    "t**3": (lambda t: t**3, lambda t: 3 * t**2, lambda t: 6 * t, lambda t: 6.0),
    "exp(-t)*sin(2*t)": (
        lambda t: math.exp(-t) * math.sin(2 * t),
        lambda t: math.exp(-t) * (2 * math.cos(2 * t) - math.sin(2 * t)),
        lambda t: math.exp(-t) * (-3 * math.sin(2 * t) - 4 * math.cos(2 * t)),
        lambda t: math.exp(-t) * (11 * math.sin(2 * t) - 2 * math.cos(2 * t)),
    ),
    "sqrt(1 + t)": (
        lambda t: (1 + t) ** 0.5,
        lambda t: 0.5 * (1 + t) ** -0.5,
        lambda t: -0.25 * (1 + t) ** -1.5,
        lambda t: 0.375 * (1 + t) ** -2.5,
    ),
}


@pytest.mark.parametrize("name", ["pendulum", "pendulum_eq"])
@pytest.mark.parametrize("r1", list(HAND))
def test_smooth_references_derive_and_their_derivatives_are_the_hand_ones(name, r1):
    """Constants, ramps and polynomials (structurally zero derivatives) prove 5/5, scalar and equations class."""
    d = aof.derive(with_reference(name, expression(r1)))
    assert d.passed, d.failed
    assert len(d.checks) == 5
    design = d.design
    t = design.symbols.element("t").sx
    rs = ca.vertcat(*[design.numeric(design.expanded(k)) for k in ("r1", "r2", "r3", "r4")])
    f = ca.Function("r", [t], [rs])
    for tt in (0.0, 0.3, 1.7, 12.5):
        got = np.asarray(f(tt)).ravel()
        want = [h(tt) for h in HAND[r1]]
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12), (r1, tt)


@pytest.mark.parametrize("r1", ["1", "pi/4", "0.1*t", "t**2/10", "pi/4 + 0*t"])
def test_the_derivatives_of_a_polynomial_vanish_exactly(r1):
    """r2..r4 that are zero are exact zeros in the design (SymPy 0), not tiny numbers."""
    design = aof.derive(with_reference("scalar_tracking", expression(r1))).design
    degree = {"1": 0, "pi/4": 0, "pi/4 + 0*t": 0, "0.1*t": 1, "t**2/10": 2}[r1]
    for k in range(degree + 1, 4):
        assert to_sympy1(design.expanded(f"r{k + 1}")) == 0
    if r1.startswith("pi/4"):
        assert to_sympy1(design.expanded("r1")) == sp.pi / 4  # the exact constant, not its double


@pytest.mark.parametrize("r1", ["1", "pi/4", "0.1*t", "t**2/10", "pi/4 + 0*t"])
def test_smooth_references_derive_for_the_mass_spring_damper(r1):
    d = aof.derive(with_reference("mass_spring_damper", expression(r1)))
    assert d.passed, d.failed


@pytest.mark.parametrize("name, checks", [("cmg_rotor", 5), ("cmg_rotor_robust", 6)])
def test_a_constant_rotor_velocity_as_a_ramp_derives(name, checks):
    d = aof.derive(with_reference(name, expression("3000*t")))
    assert d.passed and len(d.checks) == checks, d.failed
    f = ca.Function("r2", [d.design.symbols.element("t").sx], [d.design.numeric(d.design.expanded("r2"))])
    assert float(f(7.0)) == 3000.0


@pytest.mark.parametrize(
    "r1, fragment",
    [
        ("abs(t)", "abs(t) needs t != 0"),
        ("sqrt(t)", "sqrt(t) needs t > 0"),
        ("t**0.5", "base t of the power"),
        ("log(t)", "log(t) needs t > 0"),
        ("1/t", "denominator t"),
        ("t**-2", "base t of a negative power"),
        ("tan(t)", "needs cos(t) != 0"),
        ("lncosh(t)", "lncosh(t) needs t != 0"),
        ("abs(t - 1)", "needs t - 1 != 0"),
        ("1/(1 + t - t**2/100)", "not proved nonzero"),  # conservative: its root is at t = 100.99
        ("t**t", "not proved positive"),
    ],
)
def test_a_reference_that_is_not_smooth_on_t_ge_0_is_refused_naming_reference_r1(r1, fragment):
    assert fragment in smoothness_violation(r1)
    with pytest.raises(SpecError) as info:
        aof.derive(with_reference("pendulum", expression(r1)))
    assert "reference.r1" in str(info.value) and "not a smooth reference" in str(info.value)


@pytest.mark.parametrize(
    "r1", ["sqrt(1 + t)", "log(1 + t**2)", "1/(2 + sin(t))", "abs(t + 1)", "(1 + t)**0.5", "2**t", "lncosh(t + 1)"]
)
def test_functions_away_from_their_singularities_are_smooth(r1):
    assert smoothness_violation(r1) is None


def test_the_smoothness_rule_is_honest_about_lncosh_at_zero():
    """Why lncosh(a) needs a != 0: CasADi's second derivative of its |x| graph is 0 at 0, not sech(0)^2 = 1."""
    from adaptive_of.core.expr import lncosh

    x = ca.SX.sym("x")
    d2 = ca.jacobian(ca.jacobian(lncosh(x), x), x)
    assert float(ca.Function("d2", [x], [d2])(0.0)) == 0.0
    assert float(ca.Function("d2", [x], [d2])(1e-9)) == pytest.approx(1.0)


@pytest.mark.parametrize("r1, message", [("1/0", "non-finite"), ("log(0*t)", "non-finite"), ("x1", "unknown symbol")])
def test_a_non_finite_or_foreign_reference_is_exit_2_on_one_line(cli, tmp_path, r1, message):
    path = tmp_path / "bad.toml"
    text = spec_text("pendulum").replace("[initial]", f'[reference]\nkind = "expression"\nr1 = "{r1}"\n\n[initial]')
    path.write_text(text)
    rc, out, err = cli("derive", str(path))
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "reference.r1" in err and message in err


def test_an_unsmooth_reference_is_exit_2_on_one_line(cli, tmp_path):
    path = tmp_path / "bad.toml"
    ref = '[reference]\nkind = "expression"\nr1 = "sqrt(t)"\n\n[initial]'
    path.write_text(spec_text("pendulum").replace("[initial]", ref))
    rc, out, err = cli("simulate", str(path), "--out", str(tmp_path / "out"))
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "reference.r1" in err and not (tmp_path / "out").exists()


# the step through a critically damped prefilter ------------------------------------------------------


@pytest.mark.parametrize(
    "of, order", [("position", 3), ("position", 4), ("position", 6), ("velocity", 2), ("velocity", 5)]
)
def test_the_generator_is_the_prefilter_of_its_order(of, order):
    """Exactly, in SymPy: the generator's matrix has the characteristic polynomial (s + bandwidth)^order, and its
    rest point is the set-point."""
    d = aof.derive(with_reference("scalar_tracking", step(1.5, order, 2.0, of)))
    assert d.passed, d.failed
    design = d.design
    field = dict(design.field)
    first = 2 if of == "velocity" else 1  # the filter's states: r2.. (velocity) or r1.. (position)
    names = [f"r{k}" for k in range(first, first + order)]
    xs = [design.symbols.element(n).sx for n in names]
    rates = [to_sympy1(design.expand(field[n])) for n in names]
    syms = [to_sympy1(x) for x in xs]
    A = sp.Matrix([[sp.diff(r, v) for v in syms] for r in rates])
    s, lam, value = sp.Symbol("s"), sp.Symbol("omega_r", real=True), sp.Symbol("r_set", real=True)
    assert sp.expand(A.charpoly(s).as_expr() - (s + lam) ** order) == 0
    rest = {v: (value if i == 0 else 0) for i, v in enumerate(syms)}
    assert all(sp.simplify(r.subs(rest)) == 0 for r in rates)
    assert {n: design.values[n] for n in ("r_set", "omega_r")} == {"r_set": 1.5, "omega_r": 2.0}
    if of == "velocity":  # r1 integrates r2
        assert to_sympy1(design.expand(field["r1"])) == syms[0]


@pytest.mark.parametrize("order", [3, 5])
def test_a_position_step_follows_the_closed_form(order):
    t = aof.simulate(with_reference("pendulum", step(0.785, order, 5.0)), "continuous", 4.0)
    tt = t["t"]
    assert np.max(np.abs(t["r1"] - closed_form(0.785, order, 5.0, tt))) < 1e-8
    lam = 5.0  # r2 = value lam^n t^(n-1) e^(-lam t) / (n-1)!, the impulse response
    r2 = 0.785 * lam**order * tt ** (order - 1) * np.exp(-lam * tt) / math.factorial(order - 1)
    assert np.max(np.abs(t["r2"] - r2)) < 1e-7


def test_a_velocity_step_follows_the_closed_form():
    t = aof.simulate(with_reference("cmg_rotor", step(3.0e4, 4, 2.0, "velocity")), "continuous", 6.0)
    tt = t["t"]
    assert np.max(np.abs(t["r2"] - closed_form(3.0e4, 4, 2.0, tt))) < 1e-6 * 3.0e4
    assert np.max(np.abs(t["r1"] - closed_form_integral(3.0e4, 4, 2.0, tt))) < 1e-6 * 3.0e4


def test_a_velocity_step_of_order_2_is_the_velocity_step_bit_for_bit():
    """A velocity step of order 2, bandwidth omega_n, reproduces eq 4.42 with zeta = 1: the same Function."""
    a = build_step(aof.derive("cmg_rotor").design)
    b = build_step(aof.derive(with_reference("cmg_rotor", step(3.0e4, 2, 1.0, "velocity"))).design)
    assert (a.state_names, a.x0, a.r1_tracked, a.r2_offset) == (b.state_names, b.x0, b.r1_tracked, b.r2_offset)
    assert a.state_names[-2:] == ("r2_dev", "r3") and a.r1_tracked
    rng = np.random.default_rng(17)
    scale = np.array([10.0, 1e-5, 1e3, 1.0, 1e3, 1e2])
    for _ in range(200):
        y, xc = float(rng.normal() * 50), rng.normal(size=a.nx) * scale
        for p, q in zip(a.function(y, xc), b.function(y, xc), strict=True):
            assert np.array_equal(np.asarray(p), np.asarray(q))
    ca_, cb = Controller.start(a), Controller.start(b)
    for k in range(3000):
        assert ca_.step(k // 3) == cb.step(k // 3)
    assert (ca_.r1_int, ca_.r1_frac, ca_.xc) == (cb.r1_int, cb.r1_frac, cb.xc)


def _bitwise(d: aof.Derivation, t_end: float) -> tuple:
    c = aof.simulate(d, "c", t_end)
    py = aof.simulate(d, "discrete", t_end)
    assert list(c.columns) == list(py.columns)
    for name in c.columns:
        assert np.array_equal(c[name], py[name]), name
    return c, py


def test_a_pendulum_set_point_runs_in_c_equal_to_its_twin_bit_for_bit():
    d = aof.derive(with_reference("pendulum", step(0.785, 3, 5.0)))
    step_ = build_step(d.design)
    assert not step_.r1_tracked and step_.state_names[-3:] == ("r1", "r2", "r3")
    c, _ = _bitwise(d, 3.0)
    # the loop's r1 is the generator's forward Euler, close to the closed form at 1 kHz
    assert np.max(np.abs(c["r1"] - closed_form(0.785, 3, 5.0, c["t"]))) < 2e-3
    assert abs(c["r1"][-1] - 0.785) < 1e-3 and "xc_r1" in c.columns


def test_a_constant_expression_runs_in_c_equal_to_its_twin_bit_for_bit():
    d = aof.derive(with_reference("pendulum", expression("pi/4")))
    c, _ = _bitwise(d, 2.0)
    assert np.all(c["r1"] == math.pi / 4) and np.all(c["r2"] == 0.0)


def test_a_pendulum_velocity_step_keeps_r1_a_state_and_logs_r2_in_rad_per_s():
    """The pendulum's beta meets cos(r1): r1 cannot be held in counts outside the law; r2 is in x1's unit per second."""
    d = aof.derive(with_reference("pendulum", step(2.0, 2, 3.0, "velocity")))
    assert d.passed, d.failed
    step_ = build_step(d.design)
    assert not step_.r1_tracked and "r1" in step_.state_names and "r2_dev" in step_.state_names
    assert step_.r2_offset == 2.0
    c, _ = _bitwise(d, 2.0)
    assert np.max(np.abs(c["r2"] - closed_form(2.0, 2, 3.0, c["t"]))) < 1e-2
    assert np.max(np.abs(c["r1"] - closed_form_integral(2.0, 2, 3.0, c["t"]))) < 1e-2


def test_a_rotor_velocity_step_in_rad_logs_r2_in_rad_per_s():
    """r1 in counts is divided by counts per rad; r2, offset plus deviation, is in rad/s already."""
    extra = {"counts_per_rev = 6667": 'position_unit = "rad"\ncounts_per_rev = 6667\ndac_max = 32767'}
    spec = with_reference("cmg_rotor", step(30.0, 3, 1.0, "velocity"), extra)
    d = aof.derive(spec)
    assert build_step(d.design).r1_tracked
    t = aof.simulate(d, "discrete", 3.0)
    assert np.max(np.abs(t["r2"] - closed_form(30.0, 3, 1.0, t["t"]))) < 0.05
    assert np.max(np.abs(t["r1"] - closed_form_integral(30.0, 3, 1.0, t["t"]))) < 0.05


@pytest.mark.parametrize(
    ("name", "of", "order", "value"),
    [("pendulum_eq", "position", 3, 0.5), ("mass_spring_damper", "position", 4, 0.01), ("cmg_rotor", "velocity", 2,
     3.0e4), ("cmg_rotor", "velocity", 3, 1.0e4)],
)  # fmt: skip
def test_a_step_set_point_derives_for_the_equations_and_rotor_classes(name, of, order, value):
    d = aof.derive(with_reference(name, step(value, order, 2.0, of)))
    assert d.passed and len(d.checks) == 5, d.failed
