"""The controller on an emulated Cortex-M: bit for bit against the host build, with its size and cost."""

import dataclasses
import importlib
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.core.errors import AdaptiveOfError, SpecError
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design
from adaptive_of.verify import mcu
from adaptive_of.verify.mcu import HARNESS, HARNESS_FILES, McuError, ToolchainError, compare, run_mcu

T_END = 2.0  # 2001 samples: the start-up transient, where the libm arguments vary most
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm", "qemu-system-arm", "gcc")
KEYS = {
    "cpu",
    "machine",
    "steps",
    "u_bitexact_steps",
    "max_abs_u_diff",
    "flash_bytes_controller",
    "flash_bytes_image",
    "ram_bytes",
    "stack_bytes",
    "insns_per_step",
    "fraction_of_1ms_at_168mhz",
    "libm_ulps",
}


@pytest.fixture(scope="module")
def toolchain():
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed: apt-get install -y {mcu.DEBIAN_PACKAGES} (.ci/run does)")


@pytest.fixture(scope="module")
def m4f(toolchain):
    return run_mcu("cmg_rotor", "cortex-m4f", T_END)


@pytest.fixture(scope="module")
def m7d(toolchain):
    # a Derivation, as aof.derive returns it: the library's functions take a design in every form
    return run_mcu(aof.derive("cmg_rotor"), "cortex-m7d", T_END)


@pytest.fixture(params=["m4f", "m7d"])
def report(request):
    return request.getfixturevalue(request.param)


def test_harness_is_package_data():
    for name in HARNESS_FILES:
        assert (HARNESS / name).is_file(), name


def test_every_command_is_bit_identical_to_the_host(report):
    assert report.steps == 2001
    assert report.u_bitexact_steps == report.steps
    assert report.max_abs_u_diff == 0.0 and report.first_diff_step is None
    assert report.fault == 0


def test_the_target_and_precision_are_the_ones_asked_for(m4f, m7d):
    # read from the images by binutils (the build attributes), not from the tool's own table
    assert 'Tag_CPU_name: "7E-M"' in m4f.elf_attributes and 'Tag_CPU_name: "7E-M"' in m7d.elf_attributes
    assert "Tag_FP_arch: VFPv4-D16" in m4f.elf_attributes and "Tag_ABI_HardFP_use: SP only" in m4f.elf_attributes
    assert "Tag_FP_arch: FPv5/FP-D16 for ARMv8" in m7d.elf_attributes
    assert "Tag_ABI_HardFP_use" not in m7d.elf_attributes  # single and double precision in hardware
    assert "Tag_ABI_VFP_args: VFP registers" in m4f.elf_attributes  # the hard-float ABI
    assert (m4f.real, m7d.real) == ("float", "double")
    # tanh and ln cosh of the law through one expm1 (codegen.shared_exp): no tanh, no exp left
    assert {"expm1f", "log1pf"} <= set(m4f.libm_calls) and not {"tanhf", "expf"} & set(m4f.libm_calls)
    assert {"expm1", "log1p"} <= set(m7d.libm_calls) and not {"tanh", "exp"} & set(m7d.libm_calls)
    # the double state holds twice the bytes per real
    assert m7d.state_bytes > m4f.state_bytes


def test_libm_is_compared_on_the_arguments_of_the_run(report):
    """glibc and newlib may differ in the last bit; the table names each function and the ulps."""
    assert set(report.libm_ulps) == set(report.libm_calls)
    for f in ("expm1", "log1p"):  # the law's libm calls (tanh and ln cosh share expm1)
        row = report.libm_ulps[f + "f" if report.real == "float" else f]
        assert row["target_calls"] == row["host_calls"] > 0
        assert 0 < row["compared"] <= row["target_calls"]
        assert row["max_ulp"] <= 2 and row["differing"] <= row["compared"]
    assert "ulp" in report.text()


def test_libm_table_counts_ulps_across_zero():
    host = [(0 << 96) | (1 << 64) | (0 << 32) | 0x80000001, (0 << 96) | (2 << 64) | 0x3F800000]
    target = [(0 << 96) | (1 << 64) | (0 << 32) | 0x00000001, (0 << 96) | (3 << 64) | 0x3F800000]
    row = mcu._libm_table(["tanhf"], host, target, "float")["tanhf"]
    # -tiny vs +tiny is 2 ulps; the second target call has arguments the host never saw
    assert row == {"target_calls": 2, "host_calls": 2, "compared": 1, "differing": 1, "max_ulp": 2}


def test_report_keys_and_json(report):
    d = report.as_dict()
    assert KEYS <= set(d)
    assert set(d["insns_per_step"]) >= {"min", "median", "max"}
    assert set(d["stack_bytes"]) == {"painted", "su"}
    json.dumps(d)  # JSON-ready
    text = report.text()
    assert f"{report.u_bitexact_steps}/{report.steps} bit-identical" in text
    assert "assuming one instruction per cycle" in text and "subtracted" in text


def test_flash_ram_and_stack_figures_are_consistent(report):
    assert 0 < report.flash_bytes_controller < report.flash_bytes_image
    assert report.flash_bytes_counts == 4 * report.steps
    parts = report.flash_bytes_controller + report.flash_bytes_libm + report.flash_bytes_counts
    assert report.flash_bytes_image > parts  # plus the harness and newlib's stdio
    assert report.flash_bytes_libm > 0
    st = report.stack_bytes
    # the painted high-water includes libm's frames, -fstack-usage only the controller's
    assert 0 < st["su"] <= st["painted"] < 4096
    assert report.ram_bytes == report.state_bytes + st["painted"]


def test_the_m4f_state_is_the_header_s_ilp32_size_and_the_ram_within_420_bytes(m4f):
    """sizeof on the target (printed by the image) is the ILP32 size the float header states; RAM budget 420 B."""
    header = (Path(__file__).resolve().parents[2] / "generated" / "cmg_rotor_float" / "cmg_rotor.h").read_text()
    stated = re.search(r"sizeof\(cmg_rotor_state\) = \d+ B on LP64.*?, (\d+) B on ILP32", header)
    assert stated and m4f.state_bytes == int(stated.group(1))
    assert m4f.ram_bytes <= 420, (m4f.state_bytes, m4f.stack_bytes)


def test_instruction_counts_are_plausible(report):
    ins = report.insns_per_step
    assert report.insns_per_tick == 40.0  # 25 MHz SysTick, 1 ns per instruction
    assert 100 < ins["min"] <= ins["median"] <= ins["max"] < 10000
    assert ins["min"] <= ins["mean"] <= ins["max"]
    assert report.overhead_insns > 0
    assert math.isclose(report.fraction_of_1ms_at_168mhz["median"], ins["median"] / 168000)


def _without_c_loop(monkeypatch) -> None:
    """Make mode ``c`` fail as it does where no C compiler is found; the other modes run as before."""
    sim = importlib.import_module("adaptive_of.sim.runs")  # the module, whatever the package re-exports
    real_simulate = sim.simulate

    def no_c_loop(design, mode, t_end, every=None):
        if mode == "c":
            raise AdaptiveOfError("mode c needs make and a C compiler")
        return real_simulate(design, mode, t_end, every=every)

    monkeypatch.setattr(sim, "simulate", no_c_loop)


def test_counts_from_the_python_twin_outside_a_checkout(toolchain, monkeypatch):
    """Where the C loop cannot be built the counts come from its Python twin, and still replay bit-exactly."""
    _without_c_loop(monkeypatch)
    r = run_mcu("cmg_rotor", "cortex-m4f", 0.5)
    assert "Python twin" in r.counts_source
    assert r.steps == 501 and r.u_bitexact_steps == r.steps


@pytest.mark.parametrize("mode", ["c", "discrete"])
def test_the_replayed_counts_are_every_sample_where_a_simulation_decimates(mode, monkeypatch):
    """The host loop is run undecimated: a simulation of this length would keep one row in 7."""
    sim = importlib.import_module("adaptive_of.sim.runs")
    twin = importlib.import_module("adaptive_of.sim.twin")
    design = build_design(load_spec("maglev"))  # 2 kHz
    t_end = 0.5
    monkeypatch.setattr(twin, "decimation", lambda t_end, rate, max_rows=twin.MAX_ROWS: 7)
    decimated = sim.simulate(design, mode, t_end).columns["counts"]
    assert len(decimated) == 143  # ceil(1001 / 7): what the replay refused before
    if mode == "discrete":
        _without_c_loop(monkeypatch)
    counts, source = mcu._counts(design, t_end)
    assert len(counts) == 1001 and ("Python twin" in source) == (mode == "discrete")
    assert np.array_equal(counts[::7], decimated)


def test_a_2khz_design_past_the_decimation_length_gives_every_sample():
    """maglev at 2 kHz for 13 s: 26001 samples, beyond the 25,000 rows a simulation keeps, all logged."""
    twin = importlib.import_module("adaptive_of.sim.twin")
    design = build_design(load_spec("maglev"))
    assert twin.decimation(13.0, design.spec.target.rate_hz) == 2
    counts, source = mcu._counts(design, 13.0)
    assert len(counts) == 26001 and "host C loop" in source
    with pytest.raises(ValueError, match="every"):
        importlib.import_module("adaptive_of.sim.runs").simulate(design, "c", 1.0, every=0)


def test_compare_detects_one_ulp():
    u = np.array([0.0, 15920.0, -3.25, 1e-3], dtype=np.float32)
    bits = u.view(np.uint32).tolist()
    assert compare(bits, bits, "float") == (4, 0.0, None)
    bad = list(bits)
    bad[2] += 1  # the next float after -3.25 in magnitude
    equal, diff, first = compare(bits, bad, "float")
    assert (equal, first) == (3, 2)
    assert diff == pytest.approx(float(np.spacing(np.float32(3.25))))
    d = np.array([1.0, 2.0]).view(np.uint64).tolist()
    assert compare(d, [d[0], d[1] ^ 1], "double")[0] == 1
    with pytest.raises(McuError):
        compare(bits, bits[:-1], "float")


@pytest.mark.parametrize("cpu", ["cortex-m3", "m4f", ""])
def test_bad_cpu(cpu):
    with pytest.raises(SpecError, match="unknown cpu"):
        run_mcu("cmg_rotor", cpu)


@pytest.mark.parametrize("t_end", [0.0, -1.0, math.nan, math.inf, 51.0])
def test_bad_t_end(t_end):
    with pytest.raises(SpecError, match="t_end"):
        run_mcu("cmg_rotor", "cortex-m4f", t_end)


def test_a_design_without_target_or_unknown_is_a_spec_error():
    with pytest.raises(SpecError, match=r"\[target\]"):
        run_mcu("scalar_stabilization")
    with pytest.raises(SpecError):
        run_mcu("no_such_design")


def test_missing_toolchain_names_the_packages(monkeypatch):
    monkeypatch.setattr(mcu.shutil, "which", lambda name: None)
    with pytest.raises(ToolchainError, match="gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm") as exc:
        run_mcu("cmg_rotor")
    assert "\n" not in str(exc.value)


def test_refuses_a_design_failing_verification(toolchain):
    # a Derivation is taken as it is, its verdicts included: one whose sign check failed is refused
    ver = importlib.import_module("adaptive_of.proof.prover")
    failing = dataclasses.replace(aof.derive("cmg_rotor"), checks=(ver.CheckResult("lyapunov_sign", False, "x"),))
    with pytest.raises(McuError, match="refusing .* lyapunov_sign"):
        run_mcu(failing, "cortex-m4f", 0.1)


def test_the_pendulum_in_radians_on_cortex_m4f(toolchain, cli):
    """A user's plant in its own units on the M4F: every command bit-identical, or each difference
    below 1e-3 DAC codes with the libm functions that differ named in the table (newlib's sinf and
    cosf against glibc's, measured: 1 ulp)."""
    r = run_mcu("pendulum", "cortex-m4f", T_END)
    assert r.steps == 2001 and r.real == "float"
    if not r.bitexact:
        assert r.max_abs_u_diff < 1e-3
        differing = {f for f, row in r.libm_ulps.items() if row["differing"]}
        assert differing and differing <= {"sinf", "cosf", "sincosf", "expf", "log1pf", "tanhf"}, r.libm_ulps
    rc, out, err = cli("mcu", "pendulum", "--t-end", "1", "--json")
    assert rc == 0, err
    assert json.loads(out)["cpu"] == "cortex-m4f"


def test_two_axes_with_unknown_gains_are_bit_identical_on_the_m4f(toolchain):
    """two_mass_springs (procedure axes, two commands per step): every command of the replay bit for bit."""
    r = run_mcu("two_mass_springs", "cortex-m4f", T_END)
    assert r.steps == 2001 and r.u_bitexact_steps == r.steps and r.max_abs_u_diff == 0.0 and r.fault == 0
