"""The q31 controllers of cmg_rotor and pendulum: error bound against the exact law, C and twin, loop, M0, Eva.

The bound is checked against the exact law at 1e5 envelope points (the graph in double, an
independent evaluation of the same expressions); the C against its Python twin (two separate
implementations of the same integer operations) and against the floating-point loop's
requirements; the M0 image against both; Eva on the generated C, and on a C made to overflow.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.codegen import flags
from adaptive_of.codegen.fixed_sources import generate_fixed
from adaptive_of.codegen.fixed_step import FixedController
from adaptive_of.sim import runs
from adaptive_of.sim.summary import summarize
from adaptive_of.verify.fixedpoint import error_report, step_errors

DESIGNS = ("cmg_rotor", "pendulum")


@pytest.fixture(scope="module", params=DESIGNS)
def case(request):
    d = aof.derive(request.param)
    return d, aof.fixed_step(d)


def test_the_command_is_within_its_bound_of_the_exact_law_at_1e5_points(case):
    d, fx = case
    rep = error_report(fx, 100_000, seed=1)
    for name, row in rep.outputs.items():
        for b, m in zip(row.bound, row.measured, strict=True):
            assert m <= b, (name, m, b)
    b, m = rep.outputs["u_sat"].bound[0], rep.outputs["u_sat"].measured[0]
    assert m <= b <= 100 * m
    if d.spec.name == "cmg_rotor":
        assert b < 2.0  # DAC codes
    assert step_errors(fx).command == (b,)


_STEP_MAIN = r"""
#include <stdio.h>
#include <stdint.h>
#include "%(p)s.h"
typedef char state_size[sizeof(%(p)s_state) == %(state)d ? 1 : -1];
typedef char work_size[sizeof(%(p)s_work) == %(work)d ? 1 : -1];
int main(void) {
  %(p)s_state s;
  int32_t counts[%(P)s_NY];
  %(p)s_real u[%(P)s_NY];
  long long v;
  int i;
  %(p)s_init(&s);
  s.started = 1u;
  while (scanf("%%lld", &v) == 1) {
    s.position[0] = v;
    for (i = 0; i < %(P)s_NX; ++i) {
      if (scanf("%%lld", &v) != 1) return 1;
      s.xc[i] = v;
    }
    if (scanf("%%lld", &v) != 1) return 1;
    s.r1_int = v;
    if (scanf("%%lld", &v) != 1) return 1;
    s.r1_frac = (uint32_t)v;
    if (scanf("%%lld", &v) != 1) return 1;
    counts[0] = (int32_t)v;
    s.last_counts[0] = 0;
    s.saturated = 0u;
    %(p)s_step(&s, counts, u);
    printf("%%ld", (long)u[0]);
    for (i = 0; i < %(P)s_NX; ++i) printf(" %%lld", (long long)s.xc[i]);
    printf(" %%lld %%lu %%lu\n", (long long)s.r1_int, (unsigned long)s.r1_frac, (unsigned long)s.saturated);
  }
  return 0;
}
"""


def test_the_c_step_equals_its_twin_inside_and_outside_the_envelope(case, tmp_path):
    """Random states and positions, half of them at or beyond the envelope's edges (the saturations), C and twin."""
    d, fx = case
    p = fx.step.prefix
    gen = generate_fixed(fx, d.spec)
    for name, text in gen.files.items():
        (tmp_path / name).write_text(text)
    header = gen.files[f"{p}.h"]
    state = int(re.search(rf"sizeof\({p}_state\) = (\d+) B on LP64", header).group(1))
    work = int(re.search(rf"sizeof\({p}_work\)  = (\d+) B on LP64", header).group(1))
    (tmp_path / "main.c").write_text(_STEP_MAIN % {"p": p, "P": p.upper(), "state": state, "work": work})
    exe = tmp_path / "step"
    subprocess.run([shutil.which("gcc") or "cc", *flags.strict("double"), "-O2", "-I.", "-o", str(exe), "main.c",
                    f"{p}.c", f"{p}_law.c"], cwd=tmp_path, check=True)  # fmt: skip
    rng = np.random.default_rng(7)
    rows, expected = [], []
    ((ylo, yhi),) = fx.y_clamp
    for k in range(3000):
        wide = k % 2  # every other case: the position beyond the envelope, the states at its edges
        acc = []
        for st in fx.states:  # the step keeps its accumulators in the box: a state is never read outside it
            edge = [st.box[0], st.box[1]][int(rng.integers(0, 2))]
            inner = st.box[0] + (st.box[1] - st.box[0]) // 10, st.box[1] - (st.box[1] - st.box[0]) // 10
            acc.append(edge if wide and rng.random() < 0.5 else int(rng.integers(inner[0], inner[1] + 1)))
        r1_int = int(rng.integers(-(10**6), 10**6)) if fx.step.r1_tracked else 0
        e = int(rng.integers(ylo - (yhi - ylo) * wide + 5, yhi + (yhi - ylo) * wide - 5 + 1))  # the change: +-5
        frac = int(rng.integers(0, 2**32)) if fx.step.r1_tracked else 0
        change = int(rng.integers(-5, 6))
        rows.append([r1_int + e, *acc, r1_int, frac, change])
        c = FixedController(fx, acc=list(acc), position=[r1_int + e], last_counts=[0], started=True, r1_int=r1_int,
                            r1_frac=frac)  # fmt: skip
        c.step([change])
        expected.append([c.raw_u[0], *c.acc, c.r1_int, c.r1_frac, c.saturated])
    res = subprocess.run([str(exe)], input="\n".join(" ".join(map(str, r)) for r in rows) + "\n", capture_output=True,
                         text=True, check=True)  # fmt: skip
    got = [[int(v) for v in line.split()] for line in res.stdout.splitlines()]
    assert got == expected
    assert sum(row[-1] for row in expected[1::2]) > 1000  # the saturations were exercised ...
    assert sum(row[-1] for row in expected[0::2]) == 0  # ... and never act well inside the envelope


def test_the_q31_loop_is_its_twin_and_meets_the_requirements_of_the_double_loop(case):
    d, fx = case
    c = runs.simulate(d.design, "c", 2.0, every=1, fixed=fx)
    twin = runs.simulate(d.design, "discrete", 2.0, every=1, fixed=fx)
    assert c.columns.keys() == twin.columns.keys()
    for k in c.columns:
        assert np.array_equal(c.columns[k], twin.columns[k]), k
    q31 = summarize(runs.simulate(d.design, "c", 20.0, fixed=fx))
    double = summarize(runs.simulate(d.design, "c", 20.0))
    assert [r.requirement for r in q31.requirements] == [r.requirement for r in double.requirements]
    assert all(r.held for r in q31.requirements) and all(r.held for r in double.requirements)


def test_the_generated_controller_has_no_floating_point(case):
    d, fx = case
    gen = aof.generate_c(d, real="q31", plant=False)
    (folder,) = gen.folders
    for name, text in folder.files.items():
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        assert not re.search(r"\b(float|double|math\.h)\b|\d\.\d", code), name


@pytest.fixture(scope="module")
def m0():
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        pytest.skip("needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm")
    return aof.run_mcu("cmg_rotor", "m0", 2.0)


def test_the_m0_image_is_bit_identical_to_host_and_twin_within_3000_instructions(m0):
    assert m0.steps == 2001 and m0.u_bitexact_steps == m0.steps and m0.twin_bitexact_steps == m0.steps
    assert m0.cpu_arch == "v6S-M" and m0.real == "q31" and m0.float_helpers == () and m0.libm_calls == ()
    assert m0.insns_per_step["median"] <= 3000 and m0.insns_per_step["max"] <= 4000
    assert 0 < m0.flash_bytes_controller < 12000 and 0 < m0.ram_bytes < 1024


@pytest.fixture(scope="module")
def frama():
    if shutil.which("frama-c") is None:
        pytest.skip("needs frama-c (Debian: frama-c-base)")
    return aof.derive("cmg_rotor")


def test_prove_c_q31_has_no_alarm_and_finds_an_overflow_made_on_purpose(frama, tmp_path):
    d = frama
    fx = aof.fixed_step(d)
    proof = aof.prove_c(d, "q31", tmp_path / "ok", fixed=fx)
    assert proof.passed and proof.real == "q31" and "-warn-signed-downcast" in proof.command
    # a sum of the law made to read one operand eight times too large: Eva must see it overflow
    law = fx.law
    k, node = next(
        (i, n)
        for i, n in enumerate(law.nodes)
        if n.kind == "lin" and n.terms and n.terms[0].shift == 0 and max(-n.raw[0], n.raw[1]) > 2**29
    )
    bad = list(law.nodes)
    bad[k] = replace(node, terms=(replace(node.terms[0], shift=-3), *node.terms[1:]))
    broken = replace(fx, law=replace(law, nodes=tuple(bad)))
    failed = aof.prove_c(d, "q31", tmp_path / "bad", env=proof.envelope, fixed=broken)
    assert not failed.passed and {a.kind for a in failed.alarms} & {"overflow"}, failed.alarms


def test_a_design_whose_ranges_do_not_fit_32_bits_is_refused_naming_the_node(cli, tmp_path):
    spec = aof.designs_path("cmg_rotor").read_text().replace("gamma = [1e-7, 10.0, 1e-6]", "gamma = [1e12, 10.0, 1e-6]")
    spec = spec.replace('name = "cmg_rotor"', 'name = "cmg_big"') + (
        "\n[envelope]\nz = [-35.0, 9.0]\ntheta_hat_1 = [-0.03, 0.02]\ntheta_hat_2 = [1500.0, 2900.0]\n"
        "theta_hat_3 = [0.6, 1.7]\nr2_dev = [-39000.0, 9000.0]\nr3 = [-3400.0, 14400.0]\n"
        "position_counts = [-65, 18]\nspeed = 39000.0\n"
    )
    path = tmp_path / "cmg_big.toml"
    path.write_text(spec)
    rc, out, err = cli("codegen", str(path), "--real", "q31", "--out", str(tmp_path / "gen"))
    assert rc == 1 and not (tmp_path / "gen" / "cmg_big_q31").exists()
    assert "instruction 3 (mul: (1e+12*y))" in err and "[-1.06e+14, 5.8e+13]" in err and "32-bit word" in err
    assert err.count("\n") == 1  # one line, no traceback


def test_the_target_real_key_is_read_and_checked():
    text = aof.designs_path("pendulum").read_text()
    assert aof.parse_spec(text, "p.toml").target.real == "double"
    assert aof.parse_spec(text.replace("[target]\n", '[target]\nreal = "q31"\n'), "p.toml").target.real == "q31"
    with pytest.raises(aof.SpecError, match="target.real: expected one of double, float, q31, got 'q16'"):
        aof.parse_spec(text.replace("[target]\n", '[target]\nreal = "q16"\n'), "p.toml")


def test_the_q31_c_is_deterministic_and_marked(case):
    """Planned again from the same ranges (no cache), the same bytes; every file stamped with the spec."""
    from adaptive_of.codegen.fixed_step import plan
    from adaptive_of.codegen.step import build_step

    d, fx = case
    again = plan(build_step(d.design), fx.ranges, "q31")
    a, b = generate_fixed(fx, d.spec), generate_fixed(again, d.spec)
    assert a.files == b.files
    for name, text in a.files.items():
        head = text[:400]
        assert "generated; do not edit" in head and d.spec.sha256 in head and "(q31)" in head, name
