"""A corpus of regressors f(x1): each derives and proves 5/5, with beta checked independently.

beta_1 of the stabilization design is gamma_1 * int_0^x1 f. The check here does not reuse the
tool's antiderivative: it differentiates beta_1 (read back from the design's CasADi graph) and
compares with gamma_1 * f at exact rational points in 50-digit arithmetic, compares beta_1
with mpmath quadrature of f, and re-parses every printed law. The f's SymPy form is written
here by hand, not parsed from the spec text.
"""

from __future__ import annotations

import json

import casadi as ca
import mpmath
import pytest
import sympy as sp

from adaptive_of.core.constants import numeric
from adaptive_of.core.expr import parse_casadi
from adaptive_of.core.sympy_bridge import lncosh, symbol, to_sympy1
from adaptive_of.pipeline.steps import derive
from adaptive_of.spec.reader import DESIGNS_DIR

from ..conftest import spec_text

x = symbol("x1")
R = sp.Rational

# (spec text of f, the same f written in SymPy by hand)
CORPUS = [
    # polynomials with coefficients a double does not hold
    ("x1**2", x**2),
    ("x1**5", x**5),
    ("x1**6", x**6),
    ("x1**10", x**10),
    ("0.3*x1**3 - x1/3", R(3, 10) * x**3 - x / 3),
    ("x1**2/7 + 0.1*x1", x**2 / 7 + R(1, 10) * x),
    ("(x1 + 1)**3", (x + 1) ** 3),
    ("(2*x1 - 0.5)**4", (2 * x - R(1, 2)) ** 4),
    ("1e-3*x1**4 + 1.5e2*x1", R(1, 1000) * x**4 + 150 * x),
    # scaled trig, hyperbolic, exp
    ("sin(3*x1)", sp.sin(3 * x)),
    ("sin(0.3*x1)", sp.sin(R(3, 10) * x)),
    ("sin(x1)/3", sp.sin(x) / 3),
    ("cos(x1/3)", sp.cos(x / 3)),
    ("exp(0.3*x1)", sp.exp(R(3, 10) * x)),
    ("tanh(0.3*x1)", sp.tanh(R(3, 10) * x)),
    ("tanh(x1)/3 + 0.25*x1", sp.tanh(x) / 3 + x / 4),
    ("sinh(x1/5)", sp.sinh(x / 5)),
    ("cosh(0.7*x1) - 1", sp.cosh(R(7, 10) * x) - 1),
    ("sin(x1 + 0.1)", sp.sin(x + R(1, 10))),
    # products
    ("x1**2*sin(x1)", x**2 * sp.sin(x)),
    ("x1*exp(-x1/3)", x * sp.exp(-x / 3)),
    ("x1*cos(2*x1)", x * sp.cos(2 * x)),
    ("sin(x1)**2", sp.sin(x) ** 2),
    ("sin(x1)*cos(x1)", sp.sin(x) * sp.cos(x)),
    ("tanh(x1)**2", sp.tanh(x) ** 2),
    # rational and algebraic functions with closed-form integrals
    ("x1/(1 + x1**2)", x / (1 + x**2)),
    ("1/(1 + x1**2)", 1 / (1 + x**2)),
    ("1/(4 + x1**2)", 1 / (4 + x**2)),
    ("x1/(3 + x1**2)**2", x / (3 + x**2) ** 2),
    ("1/sqrt(1 + x1**2)", 1 / sp.sqrt(1 + x**2)),
    ("x1/sqrt(1 + x1**2)", x / sp.sqrt(1 + x**2)),
    ("sqrt(1 + x1**2)", sp.sqrt(1 + x**2)),
    ("log(1 + x1**2)", sp.log(1 + x**2)),
    ("atan(x1)", sp.atan(x)),
    # compositions
    ("exp(sin(x1))*cos(x1)", sp.exp(sp.sin(x)) * sp.cos(x)),
    ("2*x1*cos(x1**2)", 2 * x * sp.cos(x**2)),
    ("x1*exp(-0.5*x1**2)", x * sp.exp(-(x**2) / 2)),
    # exact constants
    ("pi*x1", sp.pi * x),
    ("sqrt(2)*x1 + 1/3", sp.sqrt(2) * x + R(1, 3)),
    # erf and abs
    ("exp(-x1**2)", sp.exp(-(x**2))),
    ("0.1*exp(-x1**2)", sp.exp(-(x**2)) / 10),
    ("erf(x1)", sp.erf(x)),
    ("abs(x1)", sp.Abs(x)),
    ("x1*abs(x1)", x * sp.Abs(x)),
    ("abs(2*x1 - 1)", sp.Abs(2 * x - 1)),
    ("x1**2*abs(0.5*x1 + 1)", x**2 * sp.Abs(x / 2 + 1)),
]

POINTS = (R(-7, 5), R(-1, 3), R(1, 7), R(9, 10), R(17, 10))


def _spec(tmp_path, f: str | list[str], replace: dict[str, str] | None = None) -> str:
    path = tmp_path / "corpus.toml"
    path.write_text(spec_text("scalar_stabilization", {'f = "x1"': f"f = {json.dumps(f)}", **(replace or {})}))
    return str(path)


def _plain(e: sp.Expr) -> sp.Expr:
    return e.replace(lncosh, lambda u: sp.log(sp.cosh(u)))


def _table(design) -> dict[str, ca.SX]:
    table = design.symbols.groups()
    table.update({d.name: d.placeholder for d in design.definitions})
    return table


def test_corpus_is_large_enough():
    assert len(CORPUS) >= 40 and len({t for t, _ in CORPUS}) == len(CORPUS)


@pytest.mark.parametrize("text, f", CORPUS, ids=[t for t, _ in CORPUS])
def test_corpus_proves_and_beta_integrates_f(tmp_path, text, f):
    d = derive(_spec(tmp_path, text))
    assert [c.name for c in d.checks if not c.passed] == [], [c.detail for c in d.checks if not c.passed]
    beta = _plain(to_sympy1(d.design.expanded("beta_1")))
    gamma = symbol("gamma_1")
    assert beta.free_symbols <= {x, gamma}
    assert not beta.has(sp.Float)  # exact numbers all the way
    # d beta / d x1 == gamma_1 f at exact points, to 50 digits (a 1e-16 coefficient error shows)
    dbeta = sp.diff(beta, x) - gamma * f
    for p in POINTS:
        assert abs(sp.N(dbeta.subs({x: p, gamma: 1}), 50)) < sp.Float("1e-40", 50), p
    assert sp.N(beta.subs({x: 0, gamma: 1}), 50) == 0
    # and beta == gamma_1 * int_0^x1 f by quadrature (independent of any antiderivative)
    fn = sp.lambdify(x, f, "mpmath")
    mpmath.mp.dps = 30
    for p in POINTS[:2]:
        quad = mpmath.quad(fn, [0, p])
        assert abs(sp.N(beta.subs({x: p, gamma: 1}), 30) - sp.Float(quad, 30)) < 1e-20


@pytest.mark.parametrize("text, f", CORPUS[::6], ids=[t for t, _ in CORPUS[::6]])
def test_printed_laws_parse_back_to_the_same_law(tmp_path, text, f):
    d = derive(_spec(tmp_path, text))
    table = _table(d.design)
    for name, law in d.laws.items():
        back = d.design.expand(parse_casadi(law, table, name))
        diff = _plain(to_sympy1(back) - to_sympy1(d.design.expanded(name)))
        assert sp.simplify(sp.expand(diff)) == 0, (name, law)


@pytest.mark.parametrize(
    "text, why", [("sin(x1)/x1", "no closed-form antiderivative"), ("exp(x1**2)", "no closed-form antiderivative")]
)
def test_no_closed_form_is_exit_1_one_line_naming_the_file(tmp_path, cli, text, why):
    path = _spec(tmp_path, text)
    rc, out, err = cli("derive", path)
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and path in lines[0] and why in lines[0] and "Traceback" not in err


def test_numeric_makes_a_function_of_a_law_with_exact_constants(tmp_path):
    d = derive(_spec(tmp_path, "x1**2"))
    u = d.design.expanded("u")
    inputs = [s.sx for s in d.design.symbols.elements()]
    with pytest.raises(RuntimeError):  # the symbol for 1/3 is not an input
        ca.Function("u", inputs, [u])
    fun = ca.Function("u", inputs, [numeric(u)])
    beta = ca.Function("b", inputs, [numeric(d.design.expanded("beta_1"))])
    args = {s.name: 0.0 for s in d.design.symbols.elements()}
    args.update(x1=0.9, gamma_1=1.0)
    assert float(beta(*args.values())) == 0.9**3 / 3
    assert fun.n_in() == len(inputs)


# several regressors -------------------------------------------------------------------------

MULTI = {
    "theta_1 = { true = 2.0 }": "theta_1 = { true = 2.0 }\ntheta_2 = { true = 0.5 }",
    "theta_2 = { true = 2.0, upper = 3.0 }": "theta_3 = { true = 2.0, upper = 3.0 }",
    "gamma = [1.0, 1.0]": "gamma = [1.0, 0.5, 1.0]",
    "theta_hat = [0.0, 0.0]": "theta_hat = [0.0, 0.0, 0.0]",
}


def test_several_regressors_prove(tmp_path):
    d = derive(_spec(tmp_path, ["sin(x1)", "x1**3"], MULTI))
    assert all(c.passed for c in d.checks), [c.detail for c in d.checks]
    # one estimate per unknown; theta_3 (of x2) carries the 2.25 bound
    assert [e.label for e in d.design.estimates] == ["theta_1", "theta_2", "theta_3"]
    assert "theta_3_bar = 3" in d.checks[0].detail
    g1, g2 = symbol("gamma_1"), symbol("gamma_2")
    b1 = to_sympy1(d.design.expanded("beta_1"))
    b2 = to_sympy1(d.design.expanded("beta_2"))
    assert sp.simplify(sp.diff(b1, x) - g1 * sp.sin(x)) == 0 and b1.subs(x, 0) == 0
    assert sp.expand(sp.diff(b2, x) - g2 * x**3) == 0 and b2.subs(x, 0) == 0
    # the plant: x2' = theta_1 sin(x1) + theta_2 x1**3 + theta_3 x2 + u
    field = dict(d.design.field)
    acc = to_sympy1(d.design.expand(field["x2"]) - d.design.expanded("u"))
    th = [symbol(f"theta_{i}") for i in (1, 2, 3)]
    assert sp.expand(acc - (th[0] * sp.sin(x) + th[1] * x**3 + th[2] * symbol("x2"))) == 0


def test_several_regressors_wrong_gamma_length_is_exit_2_naming_the_key(tmp_path, cli):
    keep_two = {**MULTI, "gamma = [1.0, 1.0]": "gamma = [1.0, 1.0]"}  # two rates for three unknowns
    path = _spec(tmp_path, ["sin(x1)", "x1**3"], keep_two)
    rc, out, err = cli("derive", path)
    assert rc == 2 and "design.gamma" in err and "expected 3 values, got 2" in err and out == ""


def test_several_regressors_need_the_velocity_bound_on_the_last_unknown(tmp_path, cli):
    replace = {**MULTI, "theta_2 = { true = 2.0, upper = 3.0 }": "theta_3 = { true = 2.0 }"}
    d = derive(_spec(tmp_path, ["sin(x1)", "x1**3"], replace))
    constraints = d.checks[0]
    assert not constraints.passed and "unknowns.theta_3.upper" in constraints.detail


def test_single_string_keeps_two_unknowns(tmp_path):
    d = derive(_spec(tmp_path, "sin(x1)"))
    assert [e.label for e in d.design.estimates] == ["theta_1", "theta_2"]
    assert d.design.definition("f").kind == "plant"


def test_regressor_array_must_hold_strings(tmp_path, cli):
    path = tmp_path / "bad.toml"
    path.write_text((DESIGNS_DIR / "scalar_stabilization.toml").read_text().replace('f = "x1"', "f = [1, 2]"))
    rc, _, err = cli("derive", str(path))
    assert rc == 2 and "plant.f" in err
