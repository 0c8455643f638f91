"""The spec reader: built-ins load, and each kind of malformed spec names its file and key."""

import hashlib

import pytest

from adaptive_of.core.errors import SpecError
from adaptive_of.pipeline.loading import load_spec, parse_spec
from adaptive_of.spec.reader import DESIGNS_DIR, builtin_names

from ..conftest import ALL_BUILTINS, BUILTINS, EXIT_1_BUILTINS, spec_text


def test_builtins_are_the_four_report_designs_and_the_pendulum():
    assert sorted(builtin_names()) == sorted(ALL_BUILTINS + EXIT_1_BUILTINS)


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_loads_and_hashes_its_bytes(name):
    spec = load_spec(name)
    assert spec.name == name
    assert spec.sha256 == hashlib.sha256((DESIGNS_DIR / f"{name}.toml").read_bytes()).hexdigest()


def test_report_values_are_in_the_specs():
    cmg = load_spec("cmg_rotor")
    assert cmg.plant == {"a": 0.003}
    assert (cmg.unknowns["b"].true, cmg.unknowns["c"].true, cmg.unknowns["f"].true) == (0.8065, 0.0096, 1799.3)
    assert cmg.design["gamma"] == (1e-7, 10.0, 1e-6)
    assert cmg.initial["theta_hat"] == (0.0, 2000.0, 1.0)
    assert cmg.reference.omega == 3e4 and cmg.reference.omega_n == 1.0 and cmg.reference.zeta == 1.0
    assert (cmg.target.rate_hz, cmg.target.counts_per_rev, cmg.target.u_max) == (1000.0, 6667, 32767.0)
    st = load_spec("scalar_stabilization")
    assert st.unknowns["theta_2"].upper == 3.0 and st.initial["z"] == -0.25


def bad(name: str, old: str, new: str) -> str:
    text = spec_text(name, {old: new})
    with pytest.raises(SpecError) as info:
        parse_spec(text, "bad.toml")
    return str(info.value)


@pytest.mark.parametrize(
    "old, new, fragment",
    [
        ("alpha = 1.0", "alpha = 1.0\nalpah = 2.0", "design.alpah: unknown key"),
        ("alpha = 1.0\n", "", "design.alpha: missing key"),
        ("alpha = 1.0", 'alpha = "one"', "design.alpha: expected a number"),
        ("alpha = 1.0", "alpha = true", "design.alpha: expected a number, got bool"),
        ("alpha = 1.0", "alpha = nan", "design.alpha: non-finite"),
        ("eta = 5.0", "eta = inf", "design.eta: non-finite"),
        ("gamma = [1.0, 1.0]", "gamma = [1.0]", "design.gamma: expected 2 values, got 1"),
        ("alpha = 1.0", "alpha = -1.0", "design.alpha: must be positive"),
        ('class = "scalar"', 'class = "quadratic"', "plant.class: expected one of"),
        ("alpha = 1.0", "alpha = 1.0 2.0", "TOML syntax error"),
        (
            "theta_2 = { true = 2.0, upper = 3.0 }",
            "theta_2 = { true = 4.0, upper = 3.0 }",
            "violates its own known bounds",
        ),
        ('f = "x1"', "f = 3", "plant.f: expected a string"),
        ("x1 = -1.0", "x1 = [-1.0]", "initial.x1: expected a number"),
        ('name = "scalar_stabilization"', 'name = "scalar_stabilization"\n[[x', "TOML syntax error"),
    ],
)
def test_malformed_scalar_specs(old, new, fragment):
    message = bad("scalar_stabilization", old, new)
    assert message.startswith("bad.toml")
    assert fragment in message


def test_coupled_sizes_are_checked():
    assert "expected 3 expressions" in bad("coupled3", '"0.5*x2[3]"]', '"0.5*x2[3]", "x2[1]"]')
    assert "initial.y: expected 3 values" in bad("coupled3", "y = [0.2, 0.4, -0.2]", "y = [0.2, 0.4]")
    assert "design.k: expected 1 values" in bad("coupled3", "k = [3.0]", "k = [3.0, 1.0]")


def test_sign_and_abs_bound_become_bounds():
    cmg = load_spec("cmg_rotor")
    assert (cmg.unknowns["b"].lower, cmg.unknowns["b"].upper, cmg.unknowns["b"].sign) == (0.0, None, 1)
    phi = load_spec("coupled3").unknowns["phi"][0]
    assert (phi.lower, phi.upper) == (-2.0, 2.0)


def test_unknown_builtin_or_missing_file():
    with pytest.raises(SpecError, match="unknown design 'nope'"):
        load_spec("nope")
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec("/nonexistent/x.toml")
