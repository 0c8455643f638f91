"""The spec reader: built-ins load, and each kind of malformed spec names its file and key."""

import hashlib
import math
from dataclasses import replace

import numpy as np
import pytest

from adaptive_of.core.errors import SpecError
from adaptive_of.pipeline.loading import load_spec, parse_spec
from adaptive_of.pipeline.steps import simulate
from adaptive_of.spec import PrecisionError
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


# [reference] kind = "step": the set-point through a critically damped prefilter ---------------------

TRACKING_REF = 'kind = "expression"\nr1 = "sin(t)"'


def step_ref(**keys: object) -> str:
    body = {"value": "1.0", "order": "3", "bandwidth": "2.0"} | {k: str(v) for k, v in keys.items()}
    return 'kind = "step"\n' + "\n".join(f"{k} = {v}" for k, v in body.items() if v != "None")


def test_a_step_reference_is_read_with_its_defaults():
    spec = parse_spec(spec_text("scalar_tracking", {TRACKING_REF: step_ref()}), "ok.toml")
    ref = spec.reference
    assert (ref.kind, ref.value, ref.of, ref.order, ref.bandwidth) == ("step", 1.0, "position", 3, 2.0)
    assert not ref.velocity and ref.setpoint == 1.0
    vel = parse_spec(spec_text("scalar_tracking", {TRACKING_REF: step_ref(of='"velocity"', order=2)}), "ok.toml")
    assert vel.reference.velocity and vel.reference.order == 2
    cmg = load_spec("cmg_rotor").reference
    assert cmg.velocity and cmg.setpoint == 3.0e4


@pytest.mark.parametrize(
    "keys, fragment",
    [
        ({"bandwidth": "-2.0"}, "reference.bandwidth: must be positive"),
        ({"bandwidth": "0"}, "reference.bandwidth: must be positive"),
        ({"bandwidth": '"fast"'}, "reference.bandwidth: expected a number"),
        ({"bandwidth": "None"}, "reference.bandwidth: missing key"),
        ({"order": "2"}, "reference.order: a position step's prefilter order must be a whole number from 3 to 6"),
        ({"order": "7"}, "reference.order: a position step's prefilter order must be a whole number from 3 to 6"),
        ({"order": "1", "of": '"velocity"'}, "reference.order: a velocity step's prefilter order"),
        ({"order": "-3"}, "reference.order"),
        ({"order": "3.0"}, "reference.order: expected a whole number, got float"),
        ({"order": "true"}, "reference.order: expected a whole number, got bool"),
        ({"value": '"one"'}, "reference.value: expected a number, got str"),
        ({"value": "nan"}, "reference.value: non-finite"),
        ({"value": "inf"}, "reference.value: non-finite"),
        ({"value": "None"}, "reference.value: missing key"),
        ({"value": "1e308"}, "reference.bandwidth: |value| * bandwidth^order"),
        ({"bandwidth": "1e200", "order": "6"}, "overflows a double"),
        ({"of": '"acceleration"'}, "reference.of: expected 'position' or 'velocity'"),
        ({"gain": "1.0"}, "reference.gain: unknown key"),
        ({"omega": "1.0"}, "reference.omega: unknown key"),
        ({"bandwith": "2.0", "bandwidth": "None"}, "reference.bandwith: unknown key 'bandwith' (did you mean"),
    ],
)
def test_bad_step_keys_name_the_key(keys, fragment):
    message = bad("scalar_tracking", TRACKING_REF, step_ref(**keys))
    assert message.startswith("bad.toml") and fragment in message


@pytest.mark.parametrize(
    "ref, fragment",
    [
        ('kind = "ramp"', "reference.kind: expected one of 'expression', 'velocity_step', 'step'"),
        (TRACKING_REF + "\nvalue = 1.0", "reference.value: unknown key"),
        ('kind = "velocity_step"\nomega = 1.0\nomega_n = 1.0\nzeta = 1.0\norder = 2', "reference.order: unknown key"),
    ],
)
def test_keys_of_another_kind_are_refused(ref, fragment):
    assert fragment in bad("scalar_tracking", TRACKING_REF, ref)


@pytest.mark.parametrize("keys", [{"bandwidth": "-1.0"}, {"order": "9"}, {"value": '"x"'}, {"speed": "1"}])
def test_bad_step_input_is_exit_2_on_one_line_and_writes_nothing(cli, tmp_path, keys):
    path = tmp_path / "bad.toml"
    path.write_text(spec_text("scalar_tracking", {TRACKING_REF: step_ref(**keys)}))
    for args in (("derive", str(path)), ("simulate", str(path), "--out", str(tmp_path / "out"))):
        rc, out, err = cli(*args)
        assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1, (args, err)
        assert "reference." in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


# A reference generator the loop's Euler step makes unstable --------------------------------------

CMG_REF = 'kind = "velocity_step"\nomega = 3.0e4\nomega_n = 1.0\nzeta = 1.0'
CMG_RATE = "rate_hz = 1000.0"


def _euler_radius(poly: list[float], T: float) -> float:
    """Largest |1 + T s| over the roots s of the continuous generator's polynomial (numpy, floats)."""
    return float(np.max(np.abs(1.0 + T * np.roots(poly))))


@pytest.mark.parametrize(
    "omega_n, zeta, rate_hz",
    [(1.0, 1.0, 1000.0), (1500.0, 1.0, 1000.0), (2100.0, 1.0, 1000.0), (900.0, 0.3, 1000.0),
     (500.0, 0.3, 1000.0), (300.0, 3.0, 1000.0), (450.0, 3.0, 1000.0), (40.0, 0.7, 20.0), (60.0, 0.7, 20.0)],
)  # fmt: skip
def test_a_velocity_step_generator_is_refused_exactly_when_its_euler_step_is_unstable(omega_n, zeta, rate_hz):
    text = spec_text("cmg_rotor", {CMG_REF: f"kind = \"velocity_step\"\nomega = 3.0e4\nomega_n = {omega_n!r}\n"
                                            f"zeta = {zeta!r}", CMG_RATE: f"rate_hz = {rate_hz!r}"})  # fmt: skip
    radius = _euler_radius([1.0, 2.0 * zeta * omega_n, omega_n**2], 1.0 / rate_hz)
    assert abs(radius - 1.0) > 1e-3  # the cases stay clear of the boundary, where floats could differ
    if radius < 1.0:
        assert parse_spec(text, "ok.toml").reference.omega_n == omega_n
    else:
        with pytest.raises(SpecError, match=r"reference\.omega_n: .*Euler step unstable"):
            parse_spec(text, "bad.toml")


def test_a_step_prefilter_is_refused_from_bandwidth_twice_the_rate_on_and_the_refused_one_diverges():
    def text(bandwidth: float) -> str:
        return spec_text(
            "pendulum", {"[target]": f"[reference]\n{step_ref(value=0.1, bandwidth=bandwidth)}\n\n[target]"}
        )

    rate = load_spec("pendulum").target.rate_hz
    assert parse_spec(text(0.999 * 2 * rate), "ok.toml").reference.bandwidth == 0.999 * 2 * rate
    for factor in (1.0, 1.5):
        with pytest.raises(SpecError, match=r"reference\.bandwidth: .*bandwidth / rate_hz = .*must be below 2"):
            parse_spec(text(factor * 2 * rate), "bad.toml")
    # the loop itself (the Python twin of the C, the same Euler step): the refused bandwidth's
    # reference grows, the accepted one's settles on the set-point
    ok = parse_spec(text(0.95 * 2 * rate), "ok.toml")
    for factor, grows in ((0.95, False), (1.05, True)):
        spec = replace(ok, reference=replace(ok.reference, bandwidth=factor * 2 * rate))
        r1 = simulate(spec, mode="discrete", t_end=0.2)["r1"]
        assert (not np.all(np.isfinite(r1)) or np.max(np.abs(r1)) > 10.0) == grows, (factor, r1[-5:])
        if not grows:
            assert r1[-1] == pytest.approx(0.1, rel=1e-3)  # a triple pole at -0.9: k^2 0.9^k


def test_u_unit_is_read_defaults_to_counts_for_a_dac_code_and_is_checked():
    assert load_spec("cmg_rotor").target.u_unit == "counts"  # u is the DAC code: u_max = dac_max
    assert load_spec("mass_spring_damper").target.u_unit == "N"
    unnamed = spec_text("mass_spring_damper", {'u_unit = "N"\n': ""})
    assert parse_spec(unnamed, "x.toml").target.u_unit == "unit of u"
    named = spec_text("mass_spring_damper", {'u_unit = "N"': 'u_unit = "µN·m"'})
    assert parse_spec(named, "x.toml").target.u_unit == "µN·m"
    for text in ('""', '"N */ m"', '"N\\nm"', '"' + "N" * 33 + '"', "3"):
        assert "target.u_unit" in bad("mass_spring_damper", 'u_unit = "N"', f"u_unit = {text}")


def test_u_min_and_u_range_give_a_one_sided_actuator_and_are_checked():
    t = load_spec("mass_spring_damper").target
    assert t.symmetric and t.u_low == -t.u_max and t.dac_min == -t.dac_max
    one_sided = parse_spec(spec_text("mass_spring_damper", {"u_max = ": "u_min = 0.0\nu_max = "}), "x.toml").target
    assert not one_sided.symmetric and one_sided.u_low == 0.0 and one_sided.dac_min == 0
    ranged = parse_spec(spec_text("mass_spring_damper", {"u_max = 50.0": "u_range = [-2.5, 50.0]"}), "x.toml").target
    # -2.5 N at 10 N per dac_max codes: the code of -2.5 N exactly when dac_max is a multiple of 4, else the next up
    assert ranged.u_low == -2.5 and ranged.dac_min == math.ceil(-2.5 * ranged.dac_max / 50.0)
    assert ranged.dac_min * ranged.u_per_dac_count >= -2.5
    assert "target.u_min" in bad("mass_spring_damper", "u_max = 50.0", "u_min = 50.0\nu_max = 50.0")
    assert "target.u_max" in bad("mass_spring_damper", "u_max = 50.0", "u_range = [0.0, 50.0]\nu_max = 50.0")
    assert "target.u_range" in bad("mass_spring_damper", "u_max = 50.0", "u_range = [5.0]")


# [target] precisions: the steps a design supports, declared and checked ------------------------------------


def test_a_target_supports_every_precision_unless_it_declares_which():
    assert load_spec("pendulum").target.precisions == ("double", "float", "q31")
    assert load_spec("scalar_tracking").target.precisions == ("double", "float")
    spec = parse_spec(spec_text("pendulum", {"[target]": '[target]\nprecisions = ["float", "double"]'}), "ok.toml")
    assert spec.target.precisions == ("double", "float")  # in the tool's order
    spec.target.require("float", "p")  # declared: no refusal
    with pytest.raises(PrecisionError, match=r"^p: \[target\] precisions = \[double, float\] does not include 'q31'"):
        spec.target.require("q31", "p")


@pytest.mark.parametrize(
    "value, fragment",
    [
        ('"double"', "target.precisions: expected a non-empty list of strings"),
        ("[]", "target.precisions: expected a non-empty list of strings"),
        ('["double", 3]', "target.precisions: expected a non-empty list of strings"),
        ('["double", "q15"]', "target.precisions: expected each of double, float, q31, got 'q15'"),
        ('["double", "double"]', "target.precisions: lists a precision twice"),
        ('["float"]', "target.precisions: ['float'] leaves out the target's own real = 'double'"),
    ],
)
def test_a_bad_precisions_list_is_refused_naming_it(value, fragment):
    message = bad("pendulum", "[target]", f"[target]\nprecisions = {value}")
    assert message.startswith("bad.toml") and fragment in message and "\n" not in message
