"""The checker on known-bad laws, through the library: every one-law mutation, leaks, report typos, broken bounds."""

import casadi as ca
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.pipeline.loading import load_spec, parse_spec
from adaptive_of.pipeline.steps import build_design, law_texts
from adaptive_of.proof.prover import Prover, _identity, prove_zero

from ..conftest import BUILTINS, SPECS, spec_text


def _derive(name, replace=None, laws=None):
    """derive of a built-in spec with line replacements and [laws] overrides."""
    return aof.derive(aof.parse_spec(spec_text(name, replace, laws), f"{name}_variant.toml"))


def _checks(d):
    return {c.name: c for c in d.checks}


def _mutations():
    for name in BUILTINS:
        for law, text in law_texts(build_design(load_spec(name))).items():
            for kind, fmt in (("x1.01", "1.01*({})"), ("negated", "-({})")):
                new = [fmt.format(text[0]), *text[1:]] if isinstance(text, list) else fmt.format(text)
                yield pytest.param(name, law, new, id=f"{name}-{law}-{kind}")


@pytest.mark.parametrize("name, law, new", list(_mutations()))
def test_every_one_law_mutation_fails_a_check(name, law, new):
    d = _derive(name, laws={law: new})
    assert d.failed and "constraints" not in d.failed
    assert d.design.overridden == {law}


ROBUST_LINE = 'robust = { kind = "sigma", sigma = 3e-3, theta_0 = [0.0, 2000.0, 1.0] }'
ROBUST_VARIANTS = {"sigma": {}, "dead_zone": {ROBUST_LINE: 'robust = { kind = "dead_zone", width_counts = 2 }'}}


def _robust_mutations():
    """The laws a robust modification changes, mutated as above and in the modification itself."""
    for kind, replace in ROBUST_VARIANTS.items():
        texts = law_texts(build_design(parse_spec(spec_text("cmg_rotor_robust", replace))))
        changed = [f"theta_hat_{i}_dot" for i in (1, 2, 3)] + (
            [f"beta_{i}" for i in (1, 2, 3)] if kind == "dead_zone" else []
        )
        for law in changed:
            text = texts[law]
            for what, new in (("x1.01", f"1.01*({text})"), ("negated", f"-({text})")):
                yield pytest.param(kind, law, new, id=f"{kind}-{law}-{what}")
            if kind == "sigma":  # the leakage's sign flipped: theta_hat_dot = ... + sigma (...)
                flipped = text.replace("-sigma*", "sigma*").replace("- sigma*", "+ sigma*")
                assert text.count("sigma*") == 1 and flipped != text, text
                yield pytest.param(kind, law, flipped, id=f"{kind}-{law}-leak-sign")
            elif law.startswith("beta"):  # theta_hat frozen but beta not: the estimate keeps moving inside
                plain = law_texts(build_design(parse_spec(spec_text("cmg_rotor_robust", {ROBUST_LINE: ""}))))[law]
                yield pytest.param(kind, law, plain, id=f"{kind}-{law}-unswitched")


@pytest.mark.parametrize("kind, law, new", list(_robust_mutations()))
def test_every_mutation_of_a_robust_law_fails_a_check(kind, law, new):
    d = _derive("cmg_rotor_robust", ROBUST_VARIANTS[kind], laws={law: new})
    assert d.failed and "constraints" not in d.failed
    assert d.design.overridden == {law}


def test_velocity_in_a_beta_is_named_with_its_path():
    realizable = _checks(_derive("scalar_stabilization", laws={"beta_1": "gamma_1*x1*x2"}))["realizable"]
    assert not realizable.passed and "u <- beta_1 <- x2 (unmeasured)" in realizable.detail


def test_unknown_parameter_in_the_control_is_a_leak():
    law = "-(theta_hat_1 + beta_1)*f - theta_2*xhat2 - kp*x1 - kz*zdot"
    realizable = _checks(_derive("scalar_stabilization", laws={"u": law}))["realizable"]
    assert not realizable.passed and "u <- theta_2 (unknown parameter)" in realizable.detail


def test_report_eq_2_55_as_printed_fails():
    failed = set(aof.derive(str(SPECS / "report_eq_2_55.toml")).failed)
    assert {"lyapunov_identity", "estimate_derivative"} <= failed and "constraints" not in failed


def test_report_eq_3_63_as_printed_fails():
    failed = set(aof.derive(str(SPECS / "report_eq_3_63.toml")).failed)
    assert "lyapunov_identity" in failed and "constraints" not in failed


def test_report_eqs_4_35_to_4_40_as_printed_verify():
    d = aof.derive(str(SPECS / "report_eqs_4_35_4_40.toml"))
    assert d.passed, d.checks
    assert len(d.design.overridden) == 6


def test_report_scalar_laws_as_printed_verify():
    # 2.35-2.38 (stabilization) and 2.67-2.70 (tracking, 2.68 read as theta_hat_2 dot)
    stab = {
        "theta_hat_1_dot": "gamma_1*(alpha*x1 - zdot)*f",
        "theta_hat_2_dot": "gamma_2*(lambda*x1*zdot - (alpha*x1 - zdot)**2)",
        "beta_1": "gamma_1*x1**2/2",
        "beta_2": "gamma_2*x1*(-(alpha + eta)/2*x1 + zdot)",
    }
    track = {
        "theta_hat_1_dot": "gamma_1*(alpha*e1 - zdot - r2)*f",
        "theta_hat_2_dot": "gamma_2*(e1*(-r3 + lambda*zdot) + (alpha*e1 - zdot)*(r2 - alpha*e1 + zdot))",
        "beta_1": "gamma_1*x1**2/2",
        "beta_2": "gamma_2*e1*(r2 - (alpha + eta)/2*e1 + zdot)",
    }
    assert _derive("scalar_stabilization", laws=stab).passed
    assert _derive("scalar_tracking", laws=track).passed


def test_report_eq_3_71_reconstruction_verifies():
    u = [
        f"-(theta_hat_1_dot*Uf_1[{i}] + theta_hat_1*Uf_1_dot[{i}] + nu*theta_hat_1*Uf_1[{i}])"
        f" - (phi_hat_1_dot*W_hat_1[{i}] + phi_hat_1*W_hat_1_dot[{i}] + nu*phi_hat_1*W_hat_1[{i}])"
        f" - kp*x1[{i}] - kz*(eta*ydot[{i}] + (nu - lambda)*zdot[{i}])"
        for i in (1, 2, 3)
    ]
    d = _derive("coupled3", laws={"u": u})
    assert d.passed, d.checks


def test_bound_too_loose_breaks_the_sign():
    checks = _checks(_derive("scalar_stabilization", {"upper = 3.0": "upper = 5.0"}))
    assert not checks["constraints"].passed and not checks["lyapunov_sign"].passed  # 2.25 violated
    assert "coefficient can be -1" in checks["lyapunov_sign"].detail
    assert checks["lyapunov_identity"].passed  # the identity does not depend on the numbers


def test_missing_bound_is_named():
    d = _derive("scalar_stabilization", {"theta_2 = { true = 2.0, upper = 3.0 }": "theta_2 = { true = 2.0 }"})
    checks = _checks(d)
    assert not checks["constraints"].passed and "theta_2 has no known upper bound" in checks["lyapunov_sign"].detail


def test_schur_condition_3_54():
    checks = _checks(_derive("coupled3", {"abs_bound = 2.0": "abs_bound = 4.0"}))
    assert not checks["lyapunov_sign"].passed and "-0.333333" in checks["lyapunov_sign"].detail
    assert not checks["constraints"].passed  # 3.54 is violated


def test_friction_of_unknown_sign_cannot_be_signed():
    checks = _checks(_derive("cmg_rotor", {'f = { true = 1799.3, sign = "positive" }': "f = { true = 1799.3 }"}))
    assert checks["constraints"].passed
    assert not checks["lyapunov_sign"].passed and checks["lyapunov_identity"].passed


@pytest.mark.parametrize(
    "laws, fragment",
    [
        ({"beta_1": "u"}, "cycle"),
        ({"nope": "x1"}, "no law named 'nope'"),
        ({"u": "x1 +"}, "laws.u"),
        ({"zdot": ["x1", "x1"]}, "one expression string"),
        ({"u": "theta_hat_9"}, "unknown symbol 'theta_hat_9'"),
    ],
)
def test_bad_overrides_are_spec_errors(laws, fragment):
    with pytest.raises(aof.SpecError) as exc:
        _derive("scalar_stabilization", laws=laws)
    assert fragment in exc.value.one_line() and "\n" not in exc.value.one_line()


def test_a_bad_override_exits_2_from_the_command_line(cli, make_spec):
    rc, out, err = cli("derive", make_spec("scalar_stabilization", laws={"u": "x1 +"}))
    assert rc == 2 and out == "" and "laws.u" in err and len(err.strip().splitlines()) == 1


def test_prove_zero_decides_and_refuses():
    x, a, b = sp.symbols("x a b", real=True)
    assert prove_zero((x + 1) ** 2 - x**2 - 2 * x - 1)[0]
    assert prove_zero(a * x / (a - b) - b * x / (a - b) - x)[0]
    ok, residual = prove_zero(sp.sin(x) - x)
    assert not ok and residual != 0
    assert not prove_zero(x * (a - b) - x * a)[0]


def test_a_rounded_coefficient_is_not_the_exact_one():
    # f = x1**2: beta_1 = gamma_1 x1**3/3 exactly; the double nearest 1/3 is a different law
    replace = {'f = "x1"': 'f = "x1**2"'}
    assert _derive("scalar_stabilization", replace, laws={"beta_1": "gamma_1*x1**3/3"}).passed
    rounded = {"beta_1": f"{1 / 3!r}*gamma_1*x1**3"}
    assert "estimate_derivative" in _derive("scalar_stabilization", replace, laws=rounded).failed


def test_exact_constants_are_not_leaks():
    d = _derive("scalar_stabilization", {'f = "x1"': 'f = "sin(0.3*x1)/3"'})
    assert d.passed and "#" not in _checks(d)["realizable"].detail


def _identically_zero(e: sp.Expr) -> bool:
    """SymPy's own test (not the prover's): expanded, then over a common denominator.

    expand alone leaves 1/(3*(a - b)**2) and 1/(6*(a - b)**2) apart, so a sum that is 0 can expand
    to a nonzero form, depending on the order the terms were built in.
    """
    e = sp.expand(e)
    return e == 0 or sp.expand(sp.fraction(sp.together(e))[0]) == 0


@pytest.mark.parametrize("name", ["cmg_rotor", "coupled3", "underwater_drag"])
def test_the_time_derivative_term_by_term_is_the_whole_expression_s(name):
    design = build_design(load_spec(name))
    prover = Prover(design)
    (V,) = prover.sym(design.lyapunov.V)
    states = sorted((v for v in V.free_symbols if v in prover.field), key=str)
    # the chain rule over the whole expression, state by state (an independent computation)
    whole = sum((sp.diff(V, v) * prover.field[v] for v in states), sp.S.Zero)
    assert _identically_zero(prover.D(V) - whole)
    assert prover.D(V) != 0 and prover.D(sp.S(7)) == 0
    # linear: a term added to V adds its own derivative, for every state (not one picked by hash order)
    for s in states:
        assert _identically_zero(prover.D(s**2 + V) - whole - 2 * s * prover.field[s]), s


def _vector_claim():
    """coupled3's W_tilde estimate (3 components): the prover, the claim, D of each component and the needed."""
    design = build_design(load_spec("coupled3"))
    prover = Prover(design)
    claim = next(c for c in design.estimates if c.estimate.numel() == 3)
    return prover, claim, [prover.D(e) for e in prover.sym(claim.estimate)], prover.sym(claim.needed)


def test_a_vector_identity_holds_and_a_wrong_component_is_named():
    prover, claim, lhs, rhs = _vector_claim()
    assert _identity(prover, lhs, rhs, prover.D_sx(claim.estimate), claim.needed)[0]
    for i in range(3):
        wrong = [r + (sp.Symbol("x1[1]") if k == i else 0) for k, r in enumerate(rhs)]
        ok, detail = _identity(prover, lhs, wrong, prover.D_sx(claim.estimate), claim.needed)
        assert not ok and detail.startswith(f"component {i + 1}: residual")


def test_the_one_numeric_cross_check_covers_every_component():
    prover, claim, lhs, rhs = _vector_claim()
    for i in range(3):  # SymPy's side right, CasADi's off in component i only: a converter fault
        off = ca.vertcat(*[claim.needed[k] + (1e-3 if k == i else 0) for k in range(3)])
        ok, detail = _identity(prover, lhs, rhs, prover.D_sx(claim.estimate), off)
        assert not ok and "CasADi disagrees" in detail
