"""Tracking integrands: every regressor of the project's corpus that splits for stabilization splits for tracking."""

from __future__ import annotations

import json
import tomllib

import casadi as ca
import pytest
import sympy as sp

from adaptive_of.core.expr import parse_casadi
from adaptive_of.core.sympy_bridge import lncosh, symbol, to_sympy1
from adaptive_of.design.split import scalar_split
from adaptive_of.pipeline.loading import parse_spec
from adaptive_of.pipeline.steps import derive
from adaptive_of.spec.reader import DESIGNS_DIR

from ..conftest import SPECS, spec_text
from ..proof.test_corpus import CORPUS

x1, x2, r1, r2 = (symbol(n) for n in ("x1", "x2", "r1", "r2"))
POINTS = (sp.Rational(-7, 5), sp.Rational(1, 7), sp.Rational(17, 10))
R1 = (sp.Rational(-2, 3), sp.Rational(5, 4))


def _own_fs() -> list[str]:
    """The regressors f of the built-ins and the test specs of class scalar (the project's own)."""
    out = []
    for path in [*DESIGNS_DIR.glob("*.toml"), *SPECS.glob("*.toml")]:
        plant = tomllib.loads(path.read_text()).get("plant", {})
        if plant.get("class") == "scalar":
            f = plant["f"]
            out += [f] if isinstance(f, str) else list(f)
    return sorted(set(out))


FS = sorted({t for t, _ in CORPUS} | set(_own_fs()))


def _sympy_f(text: str) -> sp.Expr:
    return to_sympy1(parse_casadi(text, {"x1": ca.SX.sym("x1")}, "f"))


@pytest.mark.parametrize("text", FS)
def test_the_tracking_split_of_every_corpus_f_exists_and_integrates_f_from_r1(text):
    f = _sympy_f(text)
    # stabilization: r1 = 0; tracking: r1 a signal with r1' = r2 (the beta of N = f(x1) x2)
    for r in (sp.S.Zero, r1):
        split = scalar_split(f * x2, x1, x2, r, {r1: r2} if r != 0 else {}, {})
        beta = split.beta.replace(lncosh, lambda u: sp.log(sp.cosh(u)))
        for p in POINTS:
            for q in R1 if r != 0 else (sp.S.Zero,):
                at = {x1: p, r1: q}
                # d beta/d x1 == f, and beta == 0 at x1 = r1 (integrated from the reference), to 40 digits
                assert abs(sp.N((sp.diff(beta, x1) - f).subs(at), 50)) < 1e-40, (text, p, q)
                assert abs(sp.N(beta.subs({x1: q, r1: q}), 50)) < 1e-40, (text, q)
        assert not split.update.has(x2)


@pytest.mark.parametrize("text", ["2*x1*cos(x1**2)", "exp(-x1**2)"])
def test_a_formerly_refused_tracking_integrand_derives_5_of_5(text):
    """Integrated in e1 = x1 - r1 these had no closed form; integrated in x1 first they have."""
    d = derive(parse_spec(spec_text("scalar_tracking", {'f = "x1"': f"f = {json.dumps(text)}"}), "t.toml"))
    assert d.passed and len(d.checks) == 5, d.failed
