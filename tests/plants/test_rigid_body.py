"""The rigid-body class (Tayebi 2008, set-point form): the proof, an independent V-dot by hand, mutations, no rate."""

import casadi as ca
import numpy as np
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.pipeline.steps import law_texts
from adaptive_of.proof.prover import CHECKS

from ..conftest import spec_text

NAME = "attitude_ratefree"


@pytest.fixture(scope="module")
def derived():
    return aof.derive(NAME)


def test_derive_passes_every_check(derived):
    assert derived.passed, [(c.name, c.detail) for c in derived.checks]
    assert [c.name for c in derived.checks] == list(CHECKS)
    identity = next(c for c in derived.checks if c.name == "lyapunov_identity")
    assert identity.detail.count("holds") == 2  # the two conserved norms, besides the V-dot identity


def test_the_laws_read_no_rate_and_no_inertia(derived):
    d = derived.design
    for law in ("u", "b_dot", "Omega"):
        names = {v.name() for v in ca.symvar(d.expanded(law))}
        assert not any(n.startswith("x2") or n.startswith("J_") for n in names), (law, names)
        assert any(n.startswith("x1") for n in names) or law != "u"


def _qmul(p, q):
    """The Hamilton product written out once more, in SymPy (scalar part first)."""
    p0, pv, q0, qv = p[0], sp.Matrix(p[1:]), q[0], sp.Matrix(q[1:])
    return [p0 * q0 - pv.dot(qv), *list(p0 * qv + q0 * pv + pv.cross(qv))]


def test_v_dot_by_hand_is_minus_kd_gamma_bbar_v_squared_for_any_symmetric_inertia():
    # independent of the class: J w' = -w x J w + tau is used as it stands (J w' needs no inverse), the
    # kinematics q' = q (x) (0, w)/2 and b' = b (x) (0, Omega)/2 in SymPy's own algebra, no unit norm assumed
    q, b, qd = sp.symbols("q0:4", real=True), sp.symbols("b0:4", real=True), sp.symbols("d0:4", real=True)
    w = sp.Matrix(sp.symbols("w1:4", real=True))
    j = sp.symbols("j11 j22 j33 j12 j13 j23", real=True)
    J = sp.Matrix([[j[0], j[3], j[4]], [j[3], j[1], j[5]], [j[4], j[5], j[2]]])
    kp, kd, g = sp.symbols("kp kd gamma", positive=True)
    conj = lambda x: [x[0], -x[1], -x[2], -x[3]]  # noqa: E731
    qe = _qmul(conj(qd), q)
    be = _qmul(conj(b), qe)
    tau = -kp * sp.Matrix(qe[1:]) - kd * sp.Matrix(be[1:])
    Omega = g * sp.Matrix(be[1:])
    qdot = [x / 2 for x in _qmul(q, [0, *w])]
    bdot = [x / 2 for x in _qmul(b, [0, *Omega])]
    V_rest = 2 * kp * (1 - qe[0]) + 2 * kd * (1 - be[0])
    Vdot = w.dot(-w.cross(J * w) + tau) + sum(sp.diff(V_rest, s) * v for s, v in zip(q + b, qdot + bdot, strict=True))
    assert sp.expand(Vdot + kd * g * sum(x**2 for x in be[1:])) == 0
    # and the law the class generated is this one: same torque at a random point
    d = aof.derive(NAME).design
    vals = {"x1": [0.7, 0.1, -0.5, 0.5], "b": [0.9, -0.3, 0.2, 0.25]}
    syms = [s.sx for s in d.symbols.elements() if s.group in vals]
    nums = [vals[s.group][int(s.name[-2]) - 1] for s in d.symbols.elements() if s.group in vals]
    got = ca.evalf(ca.substitute(d.numeric(d.expanded("u")), ca.vertcat(*syms), ca.DM(nums)))
    spec = d.spec.design
    sub = {kp: spec["kp"], kd: spec["kd"]}
    for syms_, values in ((q, vals["x1"]), (b, vals["b"]), (qd, spec["q_d"])):
        sub.update(zip(syms_, values, strict=True))
    want = [float(x.subs(sub)) for x in tau]
    assert [float(v) for v in got.full().ravel()] == pytest.approx(want, rel=1e-12, abs=1e-18)


def _mutated(law, text):
    return aof.derive(aof.parse_spec(spec_text(NAME, None, {law: text}), f"{NAME}_variant.toml"))


MUTATED_COMPONENT = {"q_err": 1, "bbar": 1, "Omega": 0, "b_dot": 0, "u": 0}  # the component changed (0-based)


@pytest.mark.parametrize("law", sorted(MUTATED_COMPONENT))
def test_a_mutation_of_each_law_fails_the_lyapunov_identity(derived, law):
    texts = law_texts(derived.design)
    assert set(texts) == set(MUTATED_COMPONENT)
    new = list(texts[law])
    i = MUTATED_COMPONENT[law]
    new[i] = f"-({new[i]})"
    d = _mutated(law, new)
    assert d.failed == ("lyapunov_identity",) and d.design.overridden == {law}


def test_bbar_0_is_read_by_no_law(derived):
    # why the scalar part of bbar is not among the mutations: negating it changes neither law
    texts = law_texts(derived.design)
    new = [f"-({texts['bbar'][0]})", *texts["bbar"][1:]]
    d = _mutated("bbar", new)
    rng = np.random.default_rng(1)
    point = {n: rng.uniform(-1, 1) for n in [f"x1[{i}]" for i in range(1, 5)] + [f"b[{i}]" for i in range(1, 5)]}
    for law in ("u", "b_dot"):
        values = []
        for design in (d.design, derived.design):
            e = design.numeric(design.expanded(law))
            syms = ca.symvar(e)
            values.append(ca.Function("f", syms, [e])(*[point[v.name()] for v in syms]).full().ravel())
        assert values[0] == pytest.approx(values[1], rel=1e-14, abs=1e-300)
    assert d.passed


def test_bad_inputs_are_named():
    with pytest.raises(aof.SpecError, match="unit quaternion"):
        aof.parse_spec(spec_text(NAME, {"x1 = [1.0, 0.0, 0.0, 0.0]   # the attitude q (scalar part first)":
                                        "x1 = [1.0, 0.1, 0.0, 0.0]"}))  # fmt: skip
    with pytest.raises(aof.SpecError, match="positive definite"):
        aof.parse_spec(spec_text(NAME, {"J_12 = { true = 0.002 }": "J_12 = { true = 0.2 }"}))
    big = spec_text(NAME, {"kd = 3.5e-3      # N m per unit of bbar_v (kp + kd = 4.5 mN m < 5 mN m: the wheels "
                           "never saturate)": "kd = 4.0e-3"})  # fmt: skip
    d = aof.derive(aof.parse_spec(big))
    assert d.failed == ("constraints",)


SLEW_T = 300.0  # s: the 40 deg slew settles by about 120 s at 10 Hz


@pytest.fixture(scope="module")
def loops(derived):
    return {mode: aof.simulate(derived, mode, t_end=SLEW_T) for mode in ("discrete", "c")}


def _error(q, qd):
    """q_d^* (x) q per row, written out with numpy (independent of the class's helper)."""
    d0, dv = qd[0], -np.asarray(qd[1:])
    e0 = d0 * q[:, 0] - q[:, 1:] @ dv
    ev = d0 * q[:, 1:] + np.outer(q[:, 0], dv) + np.cross(np.broadcast_to(dv, q[:, 1:].shape), q[:, 1:])
    return e0, ev


def test_the_c_loop_slews_and_settles_within_ten_star_tracker_counts_without_saturating(derived, loops):
    spec = derived.spec
    c = loops["c"].columns
    q = np.column_stack([c[f"x1_{i}"] for i in range(1, 5)])
    assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)) < 1e-14  # the plant's quaternion is renormalised
    e0, ev = _error(q, spec.design["q_d"])
    angle = np.degrees(2 * np.arctan2(np.linalg.norm(ev, axis=1), np.abs(e0)))
    assert angle[0] >= 30.0
    resolution = 1.0 / spec.target.counts_per_position_unit
    late = c["t"] >= 200.0
    assert np.max(np.abs(ev[late])) <= 10 * resolution
    u = np.column_stack([c[f"u_unsat_{i}"] for i in range(1, 4)])
    assert np.max(np.abs(u)) <= spec.design["kp"] + spec.design["kd"] < spec.target.u_max
    assert loops["c"].stats.saturated == 0
    assert all(s["status"] == "holds" for s in loops["c"].summary().as_dict()["claims"])


def test_the_python_twin_agrees_with_the_c_loop_to_the_last_bit(loops):
    a, b = loops["discrete"].columns, loops["c"].columns
    assert set(a) == set(b) and len(a["t"]) == int(SLEW_T * 10) + 1
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_monte_carlo_over_thirty_percent_of_each_principal_inertia_passes(derived):
    from adaptive_of.experiments import montecarlo

    vary = (("J_11", 30.0), ("J_22", 30.0), ("J_33", 30.0))
    cs = montecarlo.CampaignSpec(NAME, 24, vary, t_end=SLEW_T, workers=1, seed=3)
    camp = montecarlo.run_campaign(cs, progress=False, derivation=derived)
    p = np.array([[r.parameters[n] for n in ("J_11", "J_22", "J_33")] for r in camp.runs])
    nominal = np.array([0.05, 0.06, 0.04])
    assert np.all(np.abs(p / nominal - 1) <= 0.3) and np.max(np.abs(p / nominal - 1)) > 0.2  # the band is used
    assert camp.summary.pass_fraction >= 0.95
    assert all(r.saturated_samples == 0 and not r.diverged for r in camp.runs)


@pytest.mark.parametrize("cpu", ["cortex-m4f", "cortex-m7d"])
def test_the_controller_runs_bit_exact_on_an_emulated_cortex_m(cpu):
    import shutil

    from adaptive_of.verify import mcu

    missing = [t for t in ("arm-none-eabi-gcc", "qemu-system-arm", "gcc") if shutil.which(t) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed: apt-get install -y {mcu.DEBIAN_PACKAGES}")
    report = mcu.run_mcu(NAME, cpu, 60.0)  # 601 samples of 4 counters and 3 torques
    assert report.steps == 601 and report.flash_bytes_counts == 4 * 4 * 601
    assert report.u_bitexact_steps == report.steps and report.first_diff_step is None and report.fault == 0


def test_a_run_shorter_than_the_slew_is_not_yet_met_not_failed(derived):
    run = aof.simulate(derived, "discrete", t_end=20.0)
    first = run.summary().as_dict()["claims"][0]
    # the slew swings back through the set-point at 10 s (the error grows again) while V keeps falling: on its way
    assert first["status"] == "not yet met" and "envelope" in first["value"] and "would have met it" in first["value"]


def test_a_sample_of_several_commands_is_bit_exact_only_when_all_of_them_are():
    from adaptive_of.verify.mcu import compare

    host = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).view(np.uint64)
    target = np.array([1.0, 2.0, 3.0, 4.0, 5.5, 6.0]).view(np.uint64)
    assert compare(host.tolist(), target.tolist(), "double", 3) == (1, 0.5, 1)
    assert compare(host.tolist(), host.tolist(), "double", 3) == (2, 0.0, None)


def test_a_moving_reference_is_refused_with_the_reason():
    text = spec_text(NAME) + '\n[reference]\nkind = "expression"\nr1 = "sin(t)"\n'
    with pytest.raises(aof.SpecError, match="needs the rate w in the regressor"):
        aof.derive(aof.parse_spec(text))


def test_noise_on_four_counters_and_a_delay_of_three_torques_agree_bit_for_bit(derived):
    from adaptive_of.codegen.step import build_step
    from adaptive_of.sim import runs, twin
    from adaptive_of.sim.schema import column

    step = build_step(derived.design)
    model = aof.plant_class("rigid_body").model(derived.spec)
    py, _ = twin.run(twin.DesignController(step), model, derived.spec, 60.0, every=1, noise_counts=2.0,
                     delay_samples=2, seed=7)  # fmt: skip
    c, _ = runs.run_c(runs.c_program(derived.design), 60.0, 1, "--noise-counts", "2.0", "--delay-samples", "2",
                      "--seed", "7")  # fmt: skip
    c = {column(k): v for k, v in c.items()}  # the C names a state xc_b[1], the twin xc_b_1
    assert set(py) == set(c)
    for k in py:
        assert np.array_equal(py[k], c[k]), k
    assert np.all(py["u_1"][:2] == 0.0) and np.any(py["counts_2"] != np.floor(py["x1_2"] * 1e5))  # delayed, noisy


# --- the firmware header's one step signature, with three commands for four counters -------------


def test_the_header_declares_nu_apart_and_the_u_arrays_of_nu(derived, tmp_path):
    """``<P>_NU`` only where the commands are not one per counter; state.u and the step's u are of NU."""
    import re
    import shutil
    import subprocess
    from pathlib import Path

    from ..codegen.test_header import _asserts, _stated_sizes

    aof.generate_c(derived).write(tmp_path)
    P = NAME.upper()
    for real in ("double", "float"):
        folder = tmp_path / f"{NAME}_{real}"
        header = (folder / f"{NAME}.h").read_text()
        assert f"#define {P}_NY 4 " in header and f"#define {P}_NU 3 " in header
        decl = f"void {NAME}_step({NAME}_state *s, const int32_t counts[{P}_NY], {NAME}_real u[{P}_NU]);"
        assert decl in header
        assert re.search(rf"{NAME}_real u\[{P}_NU\];", header)  # the state's commands before saturation
        if shutil.which("gcc"):
            (tmp_path / "sizes.c").write_text(_asserts(NAME, _stated_sizes(header, NAME), "LP64", 8))
            cmd = ["gcc", "-std=c11", "-Wall", "-Werror", f"-I{folder}", "-c", str(tmp_path / "sizes.c"), "-o",
                   str(tmp_path / "sizes.o")]  # fmt: skip
            res = subprocess.run(cmd, capture_output=True, text=True)
            assert res.returncode == 0, res.stderr
    # a design with one command per counter keeps the header it had: no NU macro at all
    rotor = (Path(__file__).resolve().parents[2] / "generated" / "cmg_rotor_float" / "cmg_rotor.h").read_text()
    assert "_NU" not in rotor


def test_the_fmus_carry_four_counters_and_three_commands_and_close_the_c_loop(derived, tmp_path):
    pytest.importorskip("fmpy")
    from fmpy.validation import validate_fmu

    from adaptive_of.interop.fmi import cosimulate, run_controller
    from adaptive_of.sim.runs import c_program, run_c

    controller = aof.export_fmu(derived, tmp_path / "c", "double", 3)[0]
    _, plant = aof.export_fmu(derived, tmp_path / "p", "double", 2, plant=True)  # FMI 3 and 2 in one loop
    assert validate_fmu(str(controller)) == [] and validate_fmu(str(plant)) == []
    raw = run_c(c_program(derived.design), 30.0, 1)[0]
    got = cosimulate(controller, plant, 30.0)
    assert {f"u_{i}" for i in (1, 2, 3)} <= set(got) and "u_4" not in got and "x2_4" not in got
    for k in (*(f"counts_{i}" for i in range(1, 5)), *(f"x1_{i}" for i in range(1, 5)), "x2_1", "x2_2", "x2_3"):
        assert np.array_equal(got[k], raw[k]), k
    for i in (1, 2, 3):
        assert np.array_equal(got[f"u_{i}"], raw[f"u_cmd_{i}"]), i
    fed = run_controller(controller, np.column_stack([raw[f"counts_{i}"] for i in range(1, 5)]).astype(np.int64))
    assert all(np.array_equal(fed[f"u_{i}"], raw[f"u_cmd_{i}"]) for i in (1, 2, 3))


def test_the_sampled_python_control_loop_is_the_twin_bit_for_bit(derived):
    ct = pytest.importorskip("control")
    from adaptive_of.codegen.step import build_step
    from adaptive_of.sim import twin

    s = aof.to_control(derived)
    assert list(s.plant.input_labels) == ["u_1", "u_2", "u_3"] and len(s.plant.output_labels) == 4
    assert len(s.sampled_plant.state_labels) == 7 and list(s.sampled_controller.output_labels) == ["u_1", "u_2", "u_3"]
    step = build_step(derived.design)
    model = aof.plant_class("rigid_body").model(derived.spec)
    raw, _ = twin.run(twin.DesignController(step), model, derived.spec, 20.0, every=1)
    res = ct.input_output_response(s.sampled_loop, raw["t"], 0, X0=s.sampled_x0)
    out = list(s.sampled_loop.output_labels)
    for i in (1, 2, 3, 4):
        assert np.array_equal(res.outputs[out.index(f"counts_{i}")], raw[f"counts_{i}"]), i
    for i in (1, 2, 3):
        assert np.array_equal(res.outputs[out.index(f"u_{i}")], raw[f"u_cmd_{i}"]), i


def test_prove_c_finds_no_alarm_over_the_envelope_of_the_c_run(derived, tmp_path):
    """certify declines the plant: the envelope is the C run's (no projection box here), the counters' change
    per sample bounded by the quaternion kinematics on the run's states, and it holds the run's changes."""
    import shutil

    from adaptive_of.sim import runs
    from adaptive_of.verify.prove_c import envelope, prove_c

    env = envelope(derived)
    assert "certify" in env.sources["certificate"] and "x1'" in env.sources["change_1"]
    raw, _ = runs.run_c(runs.c_program(derived.design), 600.0, 1)
    for i in range(4):
        assert np.max(np.abs(np.diff(raw[f"counts_{i + 1}"]))) <= env.max_change[i], i
    if shutil.which("frama-c") is None:
        pytest.skip("frama-c not installed (apt-get install -y frama-c-base)")
    r = prove_c(derived, "double", tmp_path / "pc", env)
    assert r.alarms == (), r.text()
