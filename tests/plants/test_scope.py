"""The equations class beyond the report: odd monotone velocity terms, known drift, measured gains, messages."""

from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.codegen import flags
from adaptive_of.codegen.step import Controller, build_step
from adaptive_of.core.constants import numeric
from adaptive_of.plants.equations import Obstruction
from adaptive_of.proof.prover import lemma_odd_nondecreasing

from ..conftest import SCOPE_BUILTINS, SPECS

#: x2' = -c/m x2 - [weights] g(x2) + u/m, m, c and the weights unknown (m of known sign).
BASE = """name = "scope_case"
[plant]
class = "equations"
x2_dot = "XDOT"
[unknowns]
m = { true = 2.0, lower = 1.0, upper = 4.0, sign = "positive" }
c = { true = 0.5, lower = 0.0 }
UNKNOWNS
[design]
alpha = 2.0
eta = 6.0
lambda = 20.0
gamma = GAMMA
[initial]
x1 = 0.5
x2 = 0.0
z = 0.15
theta_hat = THETA
"""


def _case(xdot: str, weights: dict[str, str], estimates: int) -> str:
    unknowns = "\n".join(f"{k} = {v}" for k, v in weights.items())
    theta = [0.0] * (estimates - 1) + [1.0]
    return (
        BASE.replace("XDOT", xdot)
        .replace("UNKNOWNS", unknowns)
        .replace("GAMMA", str([1.0] * estimates))
        .replace("THETA", str(theta))
    )


POS = "{ true = 3.0, lower = 0.0 }"

#: g as the plant writes it, the weights, the estimate count, and g in NumPy written here (independently).
ODD_MONOTONE = {
    "x2**3": ("-c/m*x2 - d/m*x2**3 + u/m", {"d": POS}, 3, lambda v: v**3),
    "x2*abs(x2)": ("-c/m*x2 - d/m*x2*abs(x2) + u/m", {"d": POS}, 3, lambda v: v * np.abs(v)),
    "atan(3*x2)": ("-c/m*x2 - d/m*atan(3*x2) + u/m", {"d": POS}, 3, lambda v: np.arctan(3 * v)),
    "x2**3 + tanh(2*x2)": (
        "-c/m*x2 - d/m*x2**3 - e/m*tanh(2*x2) + u/m",
        {"d": POS, "e": POS},
        4,
        lambda v: (v**3, np.tanh(2 * v)),  # two weights: each g on its own
    ),
}


def _sector_holds(g, grid: np.ndarray) -> bool:
    """(g(A) + g(B)) (A + B) >= 0 on every pair of the grid: the sector step, by numbers alone."""
    A, B = np.meshgrid(grid, grid)
    return bool(np.all((g(A) + g(B)) * (A + B) >= -1e-12 * (1 + np.abs(A) + np.abs(B)) ** 4))


GRID = np.concatenate([-np.logspace(-4, 1.5, 60), [0.0], np.logspace(-4, 1.5, 60)])


@pytest.mark.parametrize("name", sorted(ODD_MONOTONE))
def test_an_odd_nondecreasing_velocity_term_designs_5_of_5(name):
    xdot, weights, n, g_np = ODD_MONOTONE[name]
    for g in [g_np] if n == 3 else [lambda v, k=k: g_np(v)[k] for k in range(2)]:
        assert _sector_holds(g, GRID), name  # independent of the tool: the inequality on numbers
    spec = aof.parse_spec(_case(xdot, weights, n))
    assert spec.plant["procedure"] == "gain" and not spec.plant["problems"]
    d = aof.derive(spec)
    assert d.passed and len(d.checks) == 5, d.failed
    sign = next(c for c in d.checks if c.name == "lyapunov_sign")
    general = sign.detail.count("lemma g odd and non-decreasing proved")
    report = sign.detail.count("lemma tanh A + tanh B = sinh(A+B)/(cosh A cosh B) proved")  # tanh: Ch. 4's own
    assert (general, report) == ((1, 1) if "tanh" in name else (1, 0)), sign.detail
    # the law uses g of the velocity-free sbar, never x2
    assert "x2" not in str(d.laws["u"])


def test_a_destabilising_weight_fails_the_sign_check():
    """+d x2**3 with d >= 0 is anti-damping (f = -d <= 0): built, and the sign check fails naming the weight."""
    spec = aof.parse_spec(_case("-c/m*x2 + d/m*x2**3 + u/m", {"d": POS}, 3))
    d = aof.derive(spec)
    checks = {c.name: c for c in d.checks}
    assert not checks["lyapunov_sign"].passed and checks["lyapunov_identity"].passed
    detail = checks["lyapunov_sign"].detail
    assert "gain NOT signed: f has no known lower bound" in detail and "None" not in detail, detail


@pytest.mark.parametrize(
    ("g", "proved"),
    [
        ("x**3", True),
        ("x*Abs(x)", True),
        ("atan(3*x)", True),
        ("x**3 + tanh(2*x)", True),
        ("tanh(3*x/1000)", True),
        ("x**5/3 + asinh(x)", True),
        ("x**2", False),  # even
        ("-x**3", False),  # decreasing
        ("x - tanh(2*x)", False),  # odd, decreasing near 0
        ("(1 + 2*exp(-x**2))*tanh(5*x)", False),  # Stribeck: odd, falls after the breakaway
    ],
)
def test_the_lemma_agrees_with_a_numeric_search(g, proved):
    x = sp.Symbol("x", real=True)
    expr = sp.sympify(g, locals={"x": x})
    assert lemma_odd_nondecreasing(expr, x) is proved
    g_np = sp.lambdify(x, expr, "numpy")
    # where the lemma says no, the numbers find a pair that breaks the sector step (or an even part)
    assert _sector_holds(g_np, GRID) is proved


@pytest.mark.parametrize(
    ("xdot", "weights", "term", "reason"),
    [
        (
            "-c/m*x2 - d/m*(1 + 2*exp(-x2**2))*tanh(5*x2) + u/m",
            {"d": POS},
            "-d*(1 + 2*exp(-x2**2))*tanh(5*x2)/m",
            "is odd in the unmeasured velocity but not shown monotone (no sector step)",
        ),
        ("-c/m*x2 - d/m*x2**2 + u/m", {"d": POS}, "-d*x2**2/m", "is quadratic in the unmeasured velocity"),
        ("-c/m*x2 - d/m*x1*x2 + u/m", {"d": POS}, "-d*x1*x2/m", "multiplies the unmeasured velocity"),
    ],
)
def test_out_of_scope_terms_are_still_named_with_the_rest_designed(cli, tmp_path, xdot, weights, term, reason):
    path = tmp_path / "case.toml"
    path.write_text(_case(xdot, weights, 2))  # the rest's two estimates: c and m
    rc, _, err = cli("derive", str(path))
    assert rc == 1, err
    assert len(err.strip().splitlines()) == 1
    assert f"x2_dot: {term} {reason}" in err, err
    assert "the rest designs and proves: 5/5 without" in err, err


def test_an_input_gain_of_unknown_sign_is_still_named():
    text = _case("-c/m*x2 - d/m*x2**3 + u/m", {"d": POS}, 3).replace(', sign = "positive"', "")
    text = text.replace("lower = 1.0, upper = 4.0", "lower = -4.0, upper = 4.0")
    with pytest.raises(Obstruction) as info:
        aof.derive(aof.parse_spec(text))
    assert info.value.term == "u/m" and "unknown sign" in info.value.reason


@pytest.mark.parametrize("name", SCOPE_BUILTINS)
def test_scope_builtin_derives_and_its_c_loop_meets_its_requirements(name):
    d = aof.derive(name)
    assert d.passed and len(d.checks) == 5, d.failed
    s = aof.simulate(d, "c", 20.0).summary().as_dict()
    assert s["requirements"] and all(r["held"] for r in s["requirements"]), s["requirements"]


# Messages -------------------------------------------------------------------------------------


def test_a_wrong_gamma_count_names_the_out_of_scope_term_first(cli, tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(_case("-c/m*x2 - d/m*x2**2 + u/m", {"d": POS}, 3))  # 3 values; the rest has 2 estimates
    rc, _, err = cli("derive", str(path))
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    line = err.strip()
    term = line.index("x2_dot: -d*x2**2/m is quadratic in the unmeasured velocity")
    count = line.index("design.gamma: expected 2 values, got 3 for the rest's estimates (c, m)")
    assert term < count, line


def test_a_wrong_gamma_count_says_which_estimates_it_counts(cli, tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(_case("-c/m*x2 - d/m*x2**3 + u/m", {"d": POS}, 4))
    rc, _, err = cli("derive", str(path))
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "design.gamma: expected 3 values, got 4 (one per estimate: c, d, m)" in err, err


# Known drift ----------------------------------------------------------------------------------

C_ONLY: dict[str, str] = {}  # BASE declares c (and m, commented out for a known gain)


def _u_at(design, point: dict[str, float]) -> float:
    """The law u of a design at a point (CasADi on the design's own graph, every symbol by name)."""
    return _law_at(design, "u", point)


def _law_at(design, name: str, point: dict[str, float]) -> float:
    e = numeric(design.expanded(name))  # exact constants as doubles
    syms = ca.symvar(e)
    values = {**design.values, **point}
    return float(ca.Function("u", syms, [e])(*[values[s.name()] for s in syms]))


def test_a_known_drift_through_a_known_gain_is_cancelled_in_u():
    """x2' = -9.81 sin(x1) + 2 - c x2 + u: 5/5, and u differs from its drift-free law by exactly -D(x1)."""
    drift = aof.derive(aof.parse_spec(_case("-9.81*sin(x1) + 2 - c*x2 + u", C_ONLY, 2).replace("m = {", "#")))
    assert drift.passed and len(drift.checks) == 5, drift.failed
    assert any("known drift D(x1)" in n and "cancelled in u" in n for n in drift.as_dict()["notes"])
    plain = drift.design.switched({"D": 0.0})  # the same law with the drift's definition at 0
    for x1 in (-0.7, 0.2, 1.3):
        point = {"x1": x1, "z": 0.1, "theta_hat_1": 0.3, "theta_hat_2": 0.9}
        D = -9.81 * np.sin(x1) + 2  # the drift written here, by hand
        assert _u_at(drift.design, point) - _u_at(plain, point) == pytest.approx(-D, abs=1e-12)


def test_a_known_drift_with_an_unknown_gain_is_one_more_regressor():
    """x2' = 9.81 - c/m x2 + u/m: cancelling 9.81 needs m, so 9.81 is a regressor of kappa/b = 9.81 m."""
    spec = aof.parse_spec(_case("9.81 - c/m*x2 + u/m", C_ONLY, 3))
    assert not spec.plant["problems"] and spec.plant["procedure"] == "gain"
    d = aof.derive(spec)
    assert d.passed and len(d.checks) == 5, d.failed
    assert "kappa_1/b = m of rho_1 = 9.81 (position only)" in " ".join(spec.plant["regressors"])
    # the drift's coefficient is known (1, bounds [1, 1]); kappa_1/b is unknown through b = 1/m (m = 2)
    kappa, b = spec.unknowns["kappa_1"], spec.unknowns["b"]
    assert (kappa.true, kappa.lower, kappa.upper) == (1.0, 1.0, 1.0) and b.true == 0.5
    meanings = [c.meaning for c in d.design.estimates]
    assert meanings == ["c", "m", "m"], meanings  # c/b = c, kappa_1/b = m, 1/b = m


# Measured input gains -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("xdot", "weights", "domain"),
    [
        ("-c/m*x2 + q*cos(x1)*u", {"q": '{ true = 2.0, lower = 0.5, upper = 4.0, sign = "positive" }'}, "pi/2"),
        ("9.81 - c/m*x2 - u/(m*(0.02 + x1)**2)", {}, "-0.02"),
    ],
)
def test_a_measured_input_gain_designs_in_v_with_its_domain_stated(xdot, weights, domain):
    n = 2 if "cos" in xdot else 3
    spec = aof.parse_spec(_case(xdot, weights, n))
    assert not spec.plant["problems"] and spec.plant["procedure"] == "gain"
    d = aof.derive(spec)
    assert d.passed and len(d.checks) == 5, d.failed
    note = next(n for n in d.as_dict()["notes"] if "measured input gain" in n)
    assert "commanded u = v/h(x1)" in note and "relaxes report eq 4.6's constant input gain" in note
    lo, hi = d.design.domain
    if domain == "pi/2":  # cos(x1) vanishes at -pi/2 and pi/2
        assert (lo, hi) == (pytest.approx(-np.pi / 2, abs=1e-15), pytest.approx(np.pi / 2, abs=1e-15))
    else:  # 1/(0.02 + x1)**2 is singular at x1 = -0.02 and has no zero
        assert lo == pytest.approx(-0.02, abs=1e-17) and hi is None
    # u = v / h(x1): u * h(x1) / v is one constant (h written here; the tool may scale h by a number)
    h = (lambda x: np.cos(x)) if domain == "pi/2" else (lambda x: 1 / (0.02 + x) ** 2)
    ratios = []
    for x1 in (0.3, -0.01, 1.2):
        point = {"x1": x1, "z": 0.1, **{f"theta_hat_{i}": 0.2 * i for i in range(1, n + 1)}}
        ratios.append(_u_at(d.design, point) * h(x1) / _law_at(d.design, "v", point))
    assert ratios == pytest.approx([ratios[0]] * 3, rel=1e-12) and ratios[0] != 0


def test_a_gain_that_vanishes_at_the_set_point_is_named():
    spec = aof.parse_spec(_case("-c/m*x2 + sin(x1)*u/m", {}, 3))
    first = spec.plant["problems"][0]
    assert "vanishes or is singular at x1 = 0" in first["reason"], first


C_DRIVER = r"""
#include <stdio.h>
#include "maglev.h"
int main(void) {
  maglev_state s;
  long long c;
  int32_t counts[MAGLEV_NY] = {0};
  maglev_real u[MAGLEV_NY];
  maglev_init(&s);
  maglev_step(&s, counts, u);
  while (scanf("%lld", &c) == 1) {
    counts[0] = (int32_t)c;
    maglev_step(&s, counts, u);
    printf("%lld %.17g %u\n", (long long)s.position[0], (double)u[0], (unsigned)s.fault);
  }
  return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_the_c_refuses_outside_the_domain_with_a_fault_flag(tmp_path):
    """maglev: x1 > -a with a = 0.01 m, 1e6 counts/m: position -9999 counts is inside, -10000 outside."""
    d = aof.derive("maglev")
    code = aof.generate_c(d, real="double", plant=False)
    code.write(tmp_path)
    folder = next(p for p in tmp_path.iterdir() if p.is_dir())
    (folder / "driver.c").write_text(C_DRIVER)
    exe = tmp_path / "driver"
    subprocess.run(
        ["gcc", *flags.STRICT, "-O2", f"-I{folder}", "-o", str(exe),
         str(folder / "driver.c"), str(folder / "maglev.c"), str(folder / "maglev_law.c"), "-lm"],
        check=True, capture_output=True,
    )  # fmt: skip
    p0 = int(np.floor(0.001 * 1e6))  # the initial position in counts
    edge = -round(0.01 * 1e6)  # x1 = -a in counts, written here
    inside, outside, after = edge + 1 - p0, edge - p0, 0 - p0  # raw counter readings (start at 0)
    res = subprocess.run([str(exe)], input=f"{inside}\n{outside}\n{after}\n", capture_output=True, text=True)
    rows = [line.split() for line in res.stdout.splitlines()]
    assert [int(r[0]) for r in rows] == [edge + 1, edge, 0]
    assert int(rows[0][2]) == 0 and float(rows[0][1]) != 0.0  # inside: a command, no fault
    assert int(rows[1][2]) == 2 and float(rows[1][1]) == 0.0  # outside: FAULT_DOMAIN, command 0
    assert int(rows[2][2]) == 2 and float(rows[2][1]) == 0.0  # latched, back inside
    # the Python step (the discrete twin) refuses at the same count
    ctl = Controller.start(build_step(d.design))
    outs = [ctl.step(c) for c in (0, inside)]
    assert not ctl.fault and outs[1] != 0.0
    assert ctl.step(outside) == 0.0 and ctl.fault


def test_a_constraint_on_a_derived_parameter_names_the_users_keys(cli, tmp_path):
    """theta_2 = p*q has no key in the spec: the message points at unknowns.p and unknowns.q instead."""
    path = tmp_path / "case.toml"
    text = _case("p*x1 + p*q*x2 + u", {"p": "{ true = 1.0 }", "q": "{ true = 0.5 }"}, 2)
    path.write_text(text.replace('m = { true = 2.0, lower = 1.0, upper = 4.0, sign = "positive" }\n', "").replace(
        "c = { true = 0.5, lower = 0.0 }\n", ""))  # fmt: skip
    rc, _, err = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "unknowns.theta_2" not in err, err
    assert "unknowns.p, unknowns.q (of theta_2 = p*q)" in err, err


def test_every_offending_term_is_named_not_only_the_first():
    spec = aof.parse_spec(_case("-c/m*x2 - d/m*x2**2 + e*x1*x2 + u/m", {"d": POS, "e": "{ true = 1.0 }"}, 2))
    with pytest.raises(Obstruction) as info:
        aof.derive(spec)
    exc = info.value
    assert exc.term == "-d*x2**2/m" and exc.others == ("x2_dot: e*x1*x2 multiplies the unmeasured velocity by a "
                                                       "function of the position",)  # fmt: skip
    assert "also x2_dot: e*x1*x2 multiplies the unmeasured velocity" in exc.message
    assert exc.as_dict()["others"] == list(exc.others)


def test_no_none_and_no_empty_parentheses_in_the_checks():
    d = aof.derive("maglev")  # no c: the -s^2 coefficient has no unknown in it
    text = " ".join(c.detail for c in d.checks) + d.design.lyapunov.claimed_text
    assert "None" not in text and "()" not in text, text
    assert "V' = -(eta - alpha) s^2" in d.design.lyapunov.claimed_text


def test_the_procedures_names_do_not_clash_with_the_users_unknowns():
    """The user's b is a mass and c a damping: Ch. 4's b = 1/b and c = c/b are b_ and c_, not b and c."""
    text = _case("-c/b*x2 + u/b", {}, 2).replace("m = {", "b = {")
    spec = aof.parse_spec(text)
    lines = " | ".join(spec.plant["regressors"])
    assert "b_ = 1/b: the input gain" in lines and "theta_1 = c_/b_ = c of sbar" in lines, lines
    d = aof.derive(spec)
    assert d.passed, d.failed
    design_unknowns = {k for k in d.design.bounds}
    assert {"b_", "c_"} <= design_unknowns and not {"b", "c"} & design_unknowns, design_unknowns
    # where the meaning is the same (the rotor twin's b, c, f), the names stay
    twin = aof.parse_spec((SPECS / "eq_cmg_rotor.toml").read_text())
    assert twin.plant["procedure"] == "rotor_friction" and set(twin.unknowns) == {"b", "c", "f"}


def test_an_input_gain_obstruction_prints_the_term_as_written():
    """x2 in the gain is outside (u = v/h needs h of the measured x1): the term as the user wrote it."""
    spec = aof.parse_spec(_case("-c/m*x2 + d*x2*(x1 - 2)**2*u/(m*(x1+1))", {"d": POS}, 3))
    first = spec.plant["problems"][0]
    assert first["term"] == "d*x2*(x1 - 2)**2*u/(m*(x1 + 1))", first
    assert first["reason"] == "has an input gain that depends on the state"
