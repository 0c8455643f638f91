"""Robust modifications (issue #13): [design] robust, the sixth check lyapunov_bound, the step, 24 h drift."""

import dataclasses
import importlib
import itertools
import json
import re
import shutil
import subprocess
import tempfile
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.codegen import flags
from adaptive_of.codegen.step import build_step
from adaptive_of.design.model import Definition
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design
from adaptive_of.proof.prover import BOUND_CHECK, CHECKS, _up, check_realizable, interval

simulate = importlib.import_module("adaptive_of.sim.runs")

SIGMA = 'robust = { kind = "sigma", sigma = 3e-3, theta_0 = [0.0, 2000.0, 1.0] }'
DEAD_ZONE = 'robust = { kind = "dead_zone", width_counts = 2 }'
UNMODIFIED_MAX_ERR = 1.88494  # cmg_rotor, 24 h C loop: max |x2 - r2| after 20 s (README notes, measured)


def _detail(report: dict, name: str) -> str:
    return next(c["detail"] for c in report["checks"] if c["name"] == name)


def _number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, (pattern, text)
    return float(m.group(1))


def test_cmg_rotor_robust_passes_six_checks_with_its_bound(cli):
    rc, out, _ = cli("derive", "cmg_rotor_robust", "--json")
    report = json.loads(out)
    assert rc == 0, [c for c in report["checks"] if not c["passed"]]
    assert [c["name"] for c in report["checks"]] == [*CHECKS, BOUND_CHECK]
    detail = _detail(report, BOUND_CHECK)
    D2 = _number(r"D\^2 = max \|theta\* - theta_0\|_w\^2 <= (\S+) ", detail)
    # independently: |theta* - theta_0|_w^2 = sum_i (p_i - theta_0_i b)^2 / (gamma_i b), p = (c, f, 1), over the
    # box b in [0.6, 1], c in [0, 0.02], f in [1200, 2400]; the check's enclosure is max(num^2) / (gamma b_lo)
    gam, th0, b_lo, b_hi = (1e-7, 10.0, 1e-6), (0.0, 2000.0, 1.0), 0.6, 1.0
    boxes = ((0.0, 0.02), (1200.0, 2400.0), (1.0, 1.0))
    enclosure = sum(
        max((p_lo - t * b_hi) ** 2, (p_hi - t * b_lo) ** 2) / (g * b_lo)
        for g, t, (p_lo, p_hi) in zip(gam, th0, boxes, strict=True)
    )
    assert enclosure <= D2 <= enclosure * (1 + 1e-5)  # printed rounded up to 6 digits
    grid = np.linspace(0, 1, 21)
    true_max = max(
        sum((p - t * b) ** 2 / (g * b) for g, t, p in zip(gam, th0, (c, f, 1.0), strict=True))
        for b, c, f in itertools.product(b_lo + 0.4 * grid, 0.02 * grid, 1200 + 1200 * grid)
    )
    assert true_max <= D2 <= 2.0 * true_max  # a valid bound, and not a vacuous one
    k_min = _number(r"k_min = (\S+) ", detail)
    assert k_min == 8.0  # eta - alpha + c with c >= 0
    s_e = _number(r"sqrt\(sigma D\^2/\(2 k_min\)\) = (\S+),", detail)
    assert s_e == pytest.approx(np.sqrt(3e-3 * D2 / (2 * k_min)), rel=1e-5)
    assert "V-dot < 0 outside E" in detail and "uniformly ultimately bounded" in detail
    assert "Euler leakage" in _detail(report, "constraints")


def test_unmodified_designs_keep_five_checks(cli):
    rc, out, _ = cli("derive", "cmg_rotor", "--json")
    assert rc == 0 and [c["name"] for c in json.loads(out)["checks"]] == list(CHECKS)


def test_a_missing_bound_fails_lyapunov_bound_naming_it(cli, make_spec):
    spec = make_spec("cmg_rotor", {"gamma = [1e-7, 10.0, 1e-6]": "gamma = [1e-7, 10.0, 1e-6]\n" + SIGMA})
    rc, out, _ = cli("derive", spec, "--json")
    report = json.loads(out)
    failed = [c["name"] for c in report["checks"] if not c["passed"]]
    assert rc == 1 and failed == [BOUND_CHECK]
    assert "unknowns.b.upper" in _detail(report, BOUND_CHECK) and "unknowns.f.upper" in _detail(report, BOUND_CHECK)


def test_scalar_class_with_sigma_passes_six(cli, make_spec):
    spec = make_spec(
        "scalar_tracking",
        {
            "theta_1 = { true = 2.0 }": "theta_1 = { true = 2.0, lower = 0.0, upper = 4.0 }",
            "theta_2 = { true = 2.0, upper = 3.0 }": "theta_2 = { true = 2.0, lower = 1.0, upper = 3.0 }",
            "gamma = [1.0, 1.0]": 'gamma = [1.0, 1.0]\nrobust = { kind = "sigma", sigma = 0.1, theta_0 = [1.0, 1.0] }',
        },
    )
    rc, out, _ = cli("derive", spec, "--json")
    report = json.loads(out)
    assert rc == 0, [c for c in report["checks"] if not c["passed"]]
    # w_i = 1/gamma_i = 1: D^2 <= max (theta_1 - 1)^2 + max (theta_2 - 1)^2 = 9 + 4; k_min = 5 - 1 - 3 = 1
    detail = _detail(report, BOUND_CHECK)
    assert _number(r"<= (\S+) \(exact interval", detail) == 13.0
    assert _number(r"k_min = (\S+) ", detail) == 1.0


def test_scalar_class_with_dead_zone_passes_six(cli, make_spec):
    spec = make_spec(
        "scalar_tracking", {"gamma = [1.0, 1.0]": 'gamma = [1.0, 1.0]\nrobust = { kind = "dead_zone", width = 0.05 }'}
    )
    rc, out, _ = cli("derive", spec, "--json")
    report = json.loads(out)
    assert rc == 0, [c for c in report["checks"] if not c["passed"]]
    assert "NOT proven" in _detail(report, BOUND_CHECK)


@pytest.mark.parametrize(
    "robust, key, message",
    [
        ('{ kind = "sigma", sigma = 1e-2 }', "design.robust.theta_0", "missing key"),
        ('{ kind = "sigma", sigma = 1e-2, theta_0 = [0.0, 1.0] }', "design.robust.theta_0", "expected 3 values"),
        ('{ kind = "sigma", sigma = -1e-2, theta_0 = [0.0, 1.0, 1.0] }', "design.robust.sigma", "must be positive"),
        ('{ kind = "sigma", sigma = 0.0, theta_0 = [0.0, 1.0, 1.0] }', "design.robust.sigma", "must be positive"),
        ('{ kind = "sigma", sigma = 1e-2, theta_0 = [0, 1, 1], rate = 2 }', "design.robust.rate", "unknown key"),
        ('{ kind = "leak" }', "design.robust.kind", "expected one of"),
        ('{ kind = "dead_zone" }', "design.robust.width", "exactly one of"),
        ('{ kind = "dead_zone", width = 1.0, width_counts = 2 }', "design.robust.width", "exactly one of"),
        ('{ kind = "dead_zone", width_counts = 0 }', "design.robust.width_counts", "must be positive"),
        ('{ kind = "dead_zone", width = "2" }', "design.robust.width", "expected a number"),
        ('{ kind = "sigma", sigma = 600.0, theta_0 = [0.0, 1.0, 1.0] }', "design.robust.sigma", "sigma * T < 0.5"),
        ('"sigma"', "design.robust", "expected a table"),
    ],
)
def test_bad_robust_tables_exit_2_naming_the_key(cli, make_spec, robust, key, message):
    spec = make_spec("cmg_rotor_robust", {SIGMA: f"robust = {robust}"})
    rc, _, err = cli("derive", spec)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    located = err.split(".toml: ", 1)[1]
    assert located.startswith(key) and message in located, err


def test_width_counts_needs_a_target(cli, make_spec):
    spec = make_spec(
        "scalar_stabilization",
        {"gamma = [1.0, 1.0]": 'gamma = [1.0, 1.0]\nrobust = { kind = "dead_zone", width_counts = 2 }'},
    )
    rc, _, err = cli("derive", spec)
    assert rc == 2 and "design.robust" in err and "[target]" in err


def test_a_dead_zone_on_s_is_caught_by_the_realizable_check(make_spec):
    """The issue's "adaptation stops while |s| <= W" needs the velocity: s = x2 - r2 + alpha e1 - zdot."""
    design = build_design(load_spec(make_spec("cmg_rotor_robust", {SIGMA: DEAD_ZONE})))
    assert check_realizable(design).passed  # the shipped switch is on the measured e1
    adapt = design.definition("adapt")
    s, width = design.definition("s").placeholder, design.symbols["width"]
    on_s = Definition("adapt", "switch", ca.if_else(ca.fabs(s) > width, 1, 0), adapt.placeholder)
    defs = tuple(on_s if d.name == "adapt" else d for d in design.definitions)
    result = check_realizable(dataclasses.replace(design, definitions=defs))
    assert not result.passed and "adapt <- s <- x2 (unmeasured)" in result.detail


def _steps(make_spec, robust: str):
    plain = build_step(build_design(load_spec(make_spec("cmg_rotor_robust", {SIGMA: ""}))))
    mod = build_step(build_design(load_spec(make_spec("cmg_rotor_robust", {SIGMA: robust}))))
    assert plain.state_names == mod.state_names == ("z", "theta_hat_1", "theta_hat_2", "theta_hat_3", "r2_dev", "r3")
    return plain, mod


def _state(rng) -> np.ndarray:
    """A controller state near operation: z, theta_hat_1..3, r2 - Omega, r3."""
    return np.array(
        [
            rng.normal(0, 2),
            rng.uniform(0, 0.03),
            rng.uniform(1000, 3000),
            rng.uniform(0.5, 2),
            rng.uniform(-3e4, 0),
            rng.normal(0, 1e3),
        ]
    )


def test_the_sigma_step_is_forward_euler_of_the_leakage(make_spec):
    plain, mod = _steps(make_spec, SIGMA)
    idx = [plain.state_names.index(f"theta_hat_{i}") for i in (1, 2, 3)]
    rng = np.random.default_rng(5)
    th0 = np.array([0.0, 2000.0, 1.0])
    for _ in range(50):
        y = rng.uniform(-50, 50)
        xc = _state(rng)
        p, m = plain.function(y, xc), mod.function(y, xc)
        est = np.asarray(p[3]).ravel()  # theta_hat + beta: the same in both (the leak is in theta_hat_dot only)
        assert np.allclose(np.asarray(m[3]).ravel(), est, rtol=0, atol=0)
        d_plain, d_mod = np.asarray(p[2]).ravel()[idx], np.asarray(m[2]).ravel()[idx]
        assert np.allclose(d_mod - d_plain, -1e-3 * 3e-3 * (est - th0), rtol=1e-9, atol=1e-15)


def test_the_dead_zone_step_freezes_the_estimate_inside(make_spec):
    plain, mod = _steps(make_spec, DEAD_ZONE)
    idx = [plain.state_names.index(f"theta_hat_{i}") for i in (1, 2, 3)]
    rng = np.random.default_rng(6)
    for _ in range(50):
        xc = _state(rng)
        y_in = rng.uniform(-2, 2)
        m = mod.function(y_in, xc)
        assert np.all(np.asarray(m[2]).ravel()[idx] == 0.0)  # theta_hat frozen
        assert np.all(np.asarray(m[4]).ravel() == 0.0)  # beta_dz = 0: the estimate in use is theta_hat
        y_out = rng.choice([-1, 1]) * rng.uniform(2.5, 40)
        edge = np.sign(y_out) * 2.0
        beta_out, beta_edge = np.asarray(plain.function(y_out, xc)[4]), np.asarray(plain.function(edge, xc)[4])
        assert np.allclose(np.asarray(mod.function(y_out, xc)[4]), beta_out - beta_edge, rtol=1e-9, atol=1e-12)


def test_derivation_markdown_shows_the_sixth_verdict(tmp_path, cli):
    out = tmp_path / "robust.md"
    rc, _, _ = cli("derive", "cmg_rotor_robust", "--report", str(out))
    assert rc == 0 and out.read_text().count("| pass |") == 6


@pytest.mark.slow
def test_24_hours_at_1khz_no_drift_and_tracking_within_the_unmodified():
    """The claim of cmg_rotor_robust.toml, measured: ~15 s of the C loop at 1 kHz with the encoder.

    Each estimate changes less than 1 % between hour 1 and hour 24, and max |x2 - r2| after 20 s
    stays within the unmodified cmg_rotor's figure (1.885 counts/s; its theta_hat_3 drifts 33 %).
    """
    design = aof.derive("cmg_rotor_robust").design
    exe = simulate.c_program(design)
    with tempfile.TemporaryFile("w+") as out:
        res = subprocess.run(
            [str(exe), "--t-end", "86400", "--every", "1000", "--stats-after", "20"],
            stdout=out,
            stderr=subprocess.PIPE,
            text=True,
            check=True,
        )
        out.seek(0)
        names = out.readline().strip().split(",")
        data = np.loadtxt(out, delimiter=",", ndmin=2)
    cols = {n: data[:, i] for i, n in enumerate(names)}
    h1 = int(np.argmin(np.abs(cols["t"] - 3600.0)))
    assert cols["t"][-1] == 86400.0
    for i in (1, 2, 3):
        est = cols[f"est_{i}"]
        assert abs(est[-1] - est[h1]) < 0.01 * abs(est[h1]), (i, est[h1], est[-1])
    max_err = _number(r"max \|x2 - r2\| after 20 s (\S+),", res.stderr)
    assert max_err < UNMODIFIED_MAX_ERR


STRICT = [*flags.STRICT, "-O2", "-c"]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("robust", [SIGMA, DEAD_ZONE], ids=["sigma", "dead_zone"])
def test_the_modified_law_compiles_strict_in_both_precisions(tmp_path, make_spec, robust):
    d = aof.derive(make_spec("cmg_rotor_robust", {SIGMA: robust}))
    assert d.passed, d.failed
    aof.generate_c(d).write(tmp_path)
    for real in ("double", "float"):
        folder = tmp_path / f"cmg_rotor_robust_{real}"
        law = (folder / "cmg_rotor_robust_law.c").read_text()
        if robust == DEAD_ZONE:  # the switch and the clip reach the C
            assert ("fabsf(" if real == "float" else "fabs(") in law
        if real == "float":
            assert not re.search(r"\b(tanh|exp|log1p|fabs|fmin|fmax)\(", law[law.index("_law_f0(const") :])
        extra = ["-Wdouble-promotion"] if real == "float" else []
        for src in ("cmg_rotor_robust.c", "cmg_rotor_robust_law.c"):
            res = subprocess.run(
                ["gcc", *STRICT, *extra, str(folder / src), "-o", str(tmp_path / f"{real}_{src}.o")],
                capture_output=True,
                text=True,
            )
            assert res.returncode == 0 and res.stderr == "", res.stderr


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("robust", [SIGMA, DEAD_ZONE], ids=["sigma", "dead_zone"])
def test_the_c_loop_equals_the_python_twin(make_spec, robust):
    d = aof.derive(make_spec("cmg_rotor_robust", {SIGMA: robust}))
    c, py = aof.simulate(d, "c", 5.0), aof.simulate(d, "discrete", 5.0)
    assert list(c.columns) == list(py.columns)
    for name in c.columns:
        assert np.all(np.abs(c[name] - py[name]) <= 1e-9 * np.maximum(np.abs(py[name]), 1.0)), name


def test_interval_arithmetic_is_exact_and_refuses_what_it_cannot_bound():
    b, c, z = (sp.Symbol(n, real=True) for n in ("b", "c", "z"))
    box = {b: (sp.Rational(3, 5), sp.S.One), c: (sp.S.Zero, sp.Rational(1, 50))}
    # c - 2b in [-2, -1.18], squared in [1.18^2, 4], times 1/b in [1, 1/0.6]
    assert interval((c - 2 * b) ** 2 / b, box) == (sp.Rational(59, 50) ** 2, sp.Rational(20, 3))
    assert interval(3 * sp.tanh(z), box) == (-3, 3)  # z unbounded, tanh is not
    assert interval(z * c, box) == (-sp.oo, sp.oo)
    assert interval(1 / (b - 1), box) is None  # 1/x over an interval containing 0
    assert interval(sp.exp(b), box) is None  # not supported: no number rather than a wrong one


def test_printed_upper_bounds_round_up():
    assert _up(Fraction(1540000, 3)) == "513334" and _up(Fraction(2), root=True) == "1.41422"
    assert _up(Fraction(8)) == "8" and _up(Fraction(100), root=True) == "10"
