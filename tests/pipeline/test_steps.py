"""derive on the report's designs and on a user's plant: every check passes, laws print and parse back."""

import hashlib
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from adaptive_of.core.expr import parse_casadi
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design, law_texts
from adaptive_of.proof.prover import CHECKS
from adaptive_of.spec.reader import DESIGNS_DIR

from ..conftest import BUILTINS


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_design_passes_every_check(cli, name):
    rc, out, err = cli("derive", name, "--json")
    report = json.loads(out)
    assert rc == 0, [c for c in report["checks"] if not c["passed"]]
    assert err == ""
    assert report["design"] == name
    assert [c["name"] for c in report["checks"]] == list(CHECKS)
    assert all(c["passed"] for c in report["checks"])
    assert report["constraints"] and all(c["holds"] for c in report["constraints"])
    assert "u" in report["laws"]


def test_user_scalar_plant_with_only_its_f(cli, tmp_path):
    spec = (DESIGNS_DIR / "scalar_stabilization.toml").read_text().replace('f = "x1"', 'f = "sin(x1) + x1**3"')
    path = tmp_path / "mine.toml"
    path.write_text(spec.replace('name = "scalar_stabilization"', 'name = "mine"'))
    rc, out, _ = cli("derive", str(path), "--json")
    report = json.loads(out)
    assert rc == 0, report["checks"]
    # independently of the verifier: d beta_1 / d x1 must be gamma_1 f(x1) (report 2.32, 2.37)
    x1, g1 = sp.symbols("x1 gamma_1")
    beta_1 = sp.parse_expr(report["laws"]["beta_1"], local_dict={"x1": x1, "gamma_1": g1})
    assert sp.simplify(sp.diff(beta_1, x1) - g1 * (sp.sin(x1) + x1**3)) == 0
    assert beta_1.subs(x1, 0) == 0


@pytest.mark.parametrize("name", BUILTINS)
def test_law_texts_parse_back_to_the_same_function(name):
    design = build_design(load_spec(name))
    table = design.symbols.groups()
    table.update({d.name: d.placeholder for d in design.definitions})
    vectors = design.symbols.vectors | {d.name for d in design.definitions if d.is_vector}
    rng = np.random.default_rng(3)
    for law_name, text in law_texts(design).items():
        law = design.definition(law_name)
        texts = text if isinstance(text, list) else [text]
        parsed = ca.vertcat(*[parse_casadi(t, table, law_name, vectors) for t in texts])
        a, b = design.expand(law.expr), design.expand(parsed)
        syms = ca.symvar(ca.vertcat(a, b))
        f = ca.Function("f", syms, [a - b, a])
        for _ in range(5):
            diff, val = (np.array(v) for v in f(*rng.uniform(0.5, 1.5, len(syms))))
            assert np.all(np.abs(diff) <= 1e-12 * (1 + np.abs(val))), law_name


def test_markdown_report_has_its_parts(cli, tmp_path):
    out = tmp_path / "cmg.md"
    rc, _, _ = cli("derive", "cmg_rotor", "--report", str(out))
    assert rc == 0
    md = out.read_text()
    for part in ("## Plant", "## Laws", "$$", "## Lyapunov function", "## Verdicts", "Provenance"):
        assert part in md
    sha = hashlib.sha256((DESIGNS_DIR / "cmg_rotor.toml").read_bytes()).hexdigest()
    assert sha in md
    assert f"casadi {ca.__version__}" in md and f"sympy {sp.__version__}" in md
    assert md.count("| pass |") == 5


def test_coupled_reports_the_integrability_obstacle(cli):
    rc, out, _ = cli("derive", "coupled3", "--json")
    notes = json.loads(out)["notes"]
    assert rc == 0 and any("no direct I&I split" in n and "U[1]" in n for n in notes)


def test_the_documented_spec_example_verifies(cli, tmp_path):
    """The spec example of the docs' Spec format page (moved there from the README) proves as written."""
    page = (Path(__file__).resolve().parents[2] / "docs" / "guide" / "spec-format.md").read_text()
    block = page[page.index("```toml") + len("```toml") :]
    path = tmp_path / "example.toml"
    path.write_text(block[: block.index("```")])
    rc, out, err = cli("derive", str(path), "--json")
    assert rc == 0, (err, [c for c in json.loads(out)["checks"] if not c["passed"]])
    assert json.loads(out)["overridden"] == ["theta_hat_2_dot"]


def test_coupled_w_with_a_decimal_coefficient_proves_exactly():
    """0.3 is 3/10: the W map of the coupled class stays exact in the proof (it once read 'not linear')."""
    import adaptive_of as aof

    from ..conftest import spec_text

    text = spec_text("coupled3").replace(
        'W = [["x2[2]", "-x2[1]", "0.5*x2[3]"]]', 'W = [["0.3*x2[2]", "-x2[1]", "0.5*x2[3]"]]'
    )
    d = aof.derive(aof.parse_spec(text, "coupled_decimal.toml"))
    assert d.passed, [c for c in d.checks if not c.passed]
    assert "3*ydot[2]/10" in d.laws["W_tilde_1"][0]  # exact, not 0.29999999999999999


def test_a_structurally_zero_w_entry_converts_to_zero():
    """CasADi emits no instruction for an entry it knows is 0; the bridge once returned None (exit 3)."""
    import adaptive_of as aof

    from ..conftest import spec_text

    old, new = 'W = [["x2[2]", "-x2[1]", "0.5*x2[3]"]]', 'W = [["0", "-x2[1]", "0.5*x2[3]"]]'
    assert aof.derive(aof.parse_spec(spec_text("coupled3").replace(old, new), "coupled_zero.toml")).passed


def test_a_derive_beyond_its_cpu_budget_exits_2_naming_the_limit(cli, tmp_path):
    import time

    from ..conftest import spec_text

    path = tmp_path / "big.toml"
    path.write_text(spec_text("scalar_stabilization", {'f = "x1"': 'f = "(x1+1)**1000"'}))  # minutes of SymPy
    t0 = time.perf_counter()
    rc, out, err = cli("derive", str(path), "--max-seconds", "2")
    assert rc == 2 and "too expensive" in err and "2 s" in err and len(err.strip().splitlines()) == 1, err
    assert time.perf_counter() - t0 < 30.0  # it stopped at its limit, not minutes later
    import adaptive_of as aof

    assert aof.derive("scalar_stabilization", max_seconds=30.0).passed  # a budget that suffices changes nothing


def test_the_budget_from_the_environment_must_be_a_number(cli, monkeypatch):
    monkeypatch.setenv("ADAPTIVE_OF_MAX_SECONDS", "soon")
    rc, _, err = cli("derive", "scalar_stabilization")
    assert rc == 2 and "ADAPTIVE_OF_MAX_SECONDS" in err
