"""The round-off bound of the generated step holds against the exact law, measured on the compiled C.

The measurement is independent of the bound: the step compiled with the strict flags
(codegen/harness/points.c) at random points of prove-c's envelope and along the 600 s C loop,
against the proof's SymPy law evaluated in Arb at 160 bits (verify/accuracy.errors_at); the
bound is the interval propagation over CasADi's instructions (proof/roundoff). Each must hold the
other: measured <= bound for every output, and the command's bound within 100x of what it bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy

import adaptive_of as aof
from adaptive_of.codegen.step import build_step
from adaptive_of.verify import accuracy, prove_c

CASES = [("cmg_rotor", "double", 100_000), ("cmg_rotor", "float", 100_000), ("pendulum", "double", 30_000),
         ("pendulum", "float", 30_000)]  # fmt: skip


@pytest.fixture(scope="module")
def designs():
    out = {}
    for name in sorted({c[0] for c in CASES}):
        d = aof.derive(name)
        out[name] = (d, prove_c.envelope(d))
    return out


@pytest.fixture(scope="module")
def results(designs):
    return {(n, r): accuracy.roundoff(designs[n][0], r, designs[n][1], points=p, loop_points=10_000)
            for n, r, p in CASES}  # fmt: skip


@pytest.mark.parametrize(("name", "real", "points"), CASES)
def test_the_measured_error_of_every_output_is_within_its_bound(results, name, real, points):
    r = results[(name, real)]
    assert r.points["envelope"] == points and r.points["loop"] >= 9_000
    states = build_step(aof.derive(name).design).state_names
    assert {"u", "u_dac", *states} <= set(r.outputs)
    for key, o in r.outputs.items():
        assert o.measured is not None and math.isfinite(o.bound), key
        assert o.measured <= o.bound, (key, o.measured, o.bound)


@pytest.mark.parametrize(("name", "real", "points"), CASES)
def test_the_command_bound_is_within_100x_of_the_measured_error(results, name, real, points):
    u = results[(name, real)].outputs["u"]
    assert 0.0 < u.measured <= u.bound <= 100.0 * u.measured, (u.measured, u.bound)


def test_the_float_command_of_the_rotor_is_within_one_dac_code(results):
    assert results[("cmg_rotor", "float")].outputs["u"].bound < 1.0


def test_the_loop_keeps_the_compensations_the_bound_assumes(designs):
    # the envelope's (and the bound's) Kahan compensation: |comp| <= 2 eps |x|, checked on the loop's own steps
    d, env = designs["cmg_rotor"]
    step = build_step(d.design)
    for real in ("double", "float"):
        rec, _ = accuracy.loop_records(d, step, real, 600.0, 5_000)
        x, comp = rec[:, : step.nx], rec[:, step.nx : 2 * step.nx]
        eps = 2.0 * accuracy.UNIT[real]
        assert np.all(np.abs(comp) <= 2.0 * eps * np.abs(x)), real
        assert np.any(comp != 0.0)  # the compensation is in use (the check is not vacuous)


def test_a_literal_read_as_the_wrong_number_is_charged_to_the_representation_not_refused(designs, monkeypatch):
    d, env = designs["pendulum"]
    true = accuracy.literal_value

    def off(value, numbers=()):  # 40 (the filter's lambda) read as 40.4: the graph so read is no longer the law
        return true(value, numbers) * (sympy.Rational(101, 100) if value == 40.0 else 1)

    monkeypatch.setattr(accuracy, "literal_value", off)
    outputs, info = accuracy.bound(d, "double", env, boxes=16)
    assert info.identity.differ and info.representation.residual
    monkeypatch.undo()
    right, _ = accuracy.bound(d, "double", env, boxes=16)
    for key, o in outputs.items():  # the wrong reading costs (both ways: 0.4 out, then back), never unsound
        assert o.bound >= right[key].bound, key
    worst, _, _ = accuracy.measure(d, "double", env, points=2_000, loop_points=0)
    assert all(worst[k] <= o.bound for k, o in outputs.items())


# ------------------------------------------------------------------------------------------- the representation
# attitude_ratefree's law holds float-derived numbers (q_d's cosines over the counts per unit) that CasADi folds
# into literals with no short spelling: the bound is against the graph with the C's literals exact, plus the
# representation term (the literals' distances to the law's numbers, read from the law itself)


def _attitude(kp_factor: float = 1.0):
    import dataclasses

    s = aof.load_spec("attitude_ratefree")
    return aof.derive(dataclasses.replace(s, design={**s.design, "kp": s.design["kp"] * kp_factor}))


@pytest.fixture(scope="module")
def attitude():
    d = _attitude()
    return d, prove_c.envelope(d)


def _graph_against_law(program, law, ranges, n: int, seed: int = 11) -> np.ndarray:
    """|graph with its literals' doubles exact - law| of each command (Arb, 160 bits) at random points of the box."""
    import flint

    from adaptive_of.proof import compile_sympy, walk

    f = compile_sympy(law.inputs, list(law.outputs["u_sat"]))
    rng = np.random.default_rng(seed)
    ny = program.input_sizes[0]
    out = np.zeros(len(law.outputs["u_sat"]))
    for _ in range(n):
        args = [flint.arb(float(rng.uniform(a, b))) for a, b in ranges]
        got = walk(program, [args[:ny], args[ny:]], {})  # every literal its double, exactly
        for i, (g, w) in enumerate(zip(got[1], f(*args), strict=True)):
            out[i] = max(out[i], float(abs(g - w).upper()))
    return out


@pytest.mark.parametrize("real", ["double", "float"])
def test_attitude_ratefree_gets_a_sound_tight_bound_with_its_representation_term(attitude, real):
    from adaptive_of.proof import Program

    d, env = attitude
    r = accuracy.roundoff(d, real, env, boxes=256, points=10_000, loop_points=2_000)
    assert not r.identity.differ  # read as the law's own numbers (law_numbers), the literals give the law
    for key, o in r.outputs.items():
        assert o.measured <= o.bound, (key, o)
        assert o.representation > 0.0, key
        if not key.startswith("u_dac"):  # the DAC's code difference is the sum rounded up to whole codes
            assert o.bound <= o.roundoff + o.representation, (key, o)
    for i in range(3):
        u = r.outputs[f"u[{i + 1}]"]
        assert 0.0 < u.measured and u.bound <= 100.0 * u.measured, (u.measured, u.bound)
    if real == "double":  # the term against an independent computation: the graph walked in Arb against the law
        step = build_step(d.design)
        program = Program.of(step.function)
        ranges, _ = accuracy._ranges(step, env, real)
        seen = _graph_against_law(program, accuracy.exact_step(d.design, step), ranges, 300)
        for i in range(3):
            p = r.outputs[f"u[{i + 1}]"].representation
            assert 0.0 < seen[i] <= p <= 100.0 * seen[i], (i, seen[i], p)


def test_a_c_with_a_perturbed_coefficient_is_bounded_and_its_representation_is_the_perturbation(attitude):
    # the C built with kp 1e-6 larger than the law's: |C - law| is then mostly the perturbation, and the
    # bound must still hold it; the term is checked against the two laws' difference, from SymPy (exact_step
    # of both designs, not the C's literals), at the vertices of the position box (it is linear in y)
    import itertools

    import flint

    from adaptive_of.proof import compile_sympy

    d, env = attitude
    d2 = _attitude(1.0 + 1e-6)
    step, step2 = build_step(d.design), build_step(d2.design)
    r = accuracy.roundoff(d, "double", env, boxes=128, points=10_000, step=step2)
    assert r.points["loop"] == 0  # the loop is the design's own: only the perturbed step is measured
    assert r.identity.differ == ("u[0]", "u[1]", "u[2]", "u_sat[0]", "u_sat[1]", "u_sat[2]")  # kp is in u alone
    for key, o in r.outputs.items():
        assert o.measured <= o.bound, (key, o.measured, o.bound)
    law, law2 = accuracy.exact_step(d.design, step), accuracy.exact_step(d2.design, step2)
    f = compile_sympy(law.inputs, [a - b for a, b in zip(law2.outputs["u"], law.outputs["u"], strict=True)])
    ranges, _ = accuracy._ranges(step, env, "double")
    mid = [flint.arb(0.5 * (a + b)) for a, b in ranges[step.ny :]]
    exact = np.zeros(3)
    for corner in itertools.product(*ranges[: step.ny]):
        vals = f(*[flint.arb(float(c)) for c in corner], *mid)
        exact = np.maximum(exact, [float(abs(v).mid()) for v in vals])
    for i in range(3):
        o = r.outputs[f"u[{i + 1}]"]
        assert exact[i] > 1e3 * r.outputs["u[1]"].roundoff  # the perturbation dominates the round-off
        assert exact[i] <= o.representation <= 1.01 * exact[i], (i, exact[i], o.representation)
        assert 0.5 * exact[i] <= o.measured <= o.bound, (i, exact[i], o.measured)


def test_the_certificate_with_the_float_round_off_keeps_its_period_and_box_and_its_bounds_hold_the_float_loop(
    results, designs
):
    # the float step's round-off enters the certificate as bounded errors of the command and the next states
    from adaptive_of.sim import runs
    from adaptive_of.verify.certify import certify

    d, env = designs["cmg_rotor"]
    errors = results[("cmg_rotor", "float")].step_errors()
    assert errors.command == (results[("cmg_rotor", "float")].outputs["u"].bound,) and 0.0 < errors.command[0] < 1.0
    exact = certify(d, run_check=False, prove=False)  # the linearised part: its bounds are the claim of a run
    cert = certify(d, run_check=False, prove=False, step_errors=errors)
    assert cert.details.step_errors.source.startswith("the round-off of the float C step")
    assert cert.max_period_s <= exact.max_period_s and cert.max_period_s >= 0.9 * exact.max_period_s
    assert cert.estimate_box.bounds == exact.estimate_box.bounds
    for key, b in cert.bounds.items():  # wider by the round-off's response, and by little: it is under one code
        assert exact.bounds[key] < b <= 1.25 * exact.bounds[key], (key, exact.bounds[key], b)
    # the round-off was bounded over prove-c's envelope: the wider certificate still lies inside it
    op, sb = cert.region.operating_point, cert.details.state_bounds
    for name, (lo, hi) in env.states.items():
        if name in op and name in sb:
            assert lo <= op[name] - sb[name] and op[name] + sb[name] <= hi, name
    # the float C loop itself, every sample of 600 s after settling, within the bounds (the loop checks the claim)
    step = build_step(d.design)
    raw, stats = runs.run_c(runs.c_program(d.design, "float"), 600.0, 1)
    t = runs.loop_trajectory(d.design, step, "c", raw, stats)
    m = t["t"] >= 60.0  # the transient is over (the bounds are ultimate bounds)
    pos = t["x1"] * t.counts_per_unit - t["r1"] * t.counts_per_unit
    assert np.max(np.abs(pos[m] - op["pos_1"])) <= cert.bounds["position_counts"]
    assert np.max(np.abs(t["x2"][m] - t["r2"][m])) <= cert.bounds["velocity"]


# ------------------------------------------------------------------------------------------- the libm contract
LIBM_SAMPLES = 20_000  # arguments per function and precision (half uniform over the range, half log-uniform)


def _libm_arguments(results, real: str, n: int = LIBM_SAMPLES, seed: int = 5) -> dict[str, np.ndarray]:
    """Arguments of each libm function the steps call, drawn from the ranges the bound needs its contract on."""
    ranges: dict[str, tuple[float, float]] = {}
    for (_, r), res in results.items():
        if r == real:
            for f, (lo, hi) in res.libm_arguments.items():
                ranges[f] = (min(lo, ranges.get(f, (lo, hi))[0]), max(hi, ranges.get(f, (lo, hi))[1]))
    rng = np.random.default_rng(seed)
    out = {}
    for f, (lo, hi) in sorted(ranges.items()):
        top = max(abs(lo), abs(hi))
        mags = 10.0 ** rng.uniform(math.log10(top) - 12.0, math.log10(top), n // 2)
        signs = np.where(rng.random(n // 2) < 0.5, -1.0, 1.0)
        x = np.concatenate([rng.uniform(lo, hi, n - n // 2), np.clip(signs * mags, lo, hi), [lo, hi]])
        out[f] = np.unique(x.astype(np.float32).astype(np.float64) if real == "float" else x)
    return out


def _libm_program(real: str, args: dict[str, np.ndarray]) -> str:
    """A C program that prints the bits of f(x) for every argument (the same source for the host and the board)."""
    t, sfx, fmt = ("float", "f", "%08lx") if real == "float" else ("double", "", "%08lx%08lx")
    word = "uint32_t" if real == "float" else "uint64_t"
    out = ["#include <math.h>", "#include <stdint.h>", "#include <stdio.h>", "#include <string.h>"]
    for k, x in enumerate(args.values()):
        out.append(f"static const {t} x{k}[{len(x)}] = {{" + ",".join(float.hex(float(v)) + sfx for v in x) + "};")
    out += ["static char buf[4096];", "int main(void) {", "  setvbuf(stdout, buf, _IOFBF, sizeof buf);"]
    for k, (f, x) in enumerate(args.items()):
        show = "(unsigned long)w" if real == "float" else "(unsigned long)(w >> 32), (unsigned long)(w & 0xffffffffu)"
        out += [f"  for (int i = 0; i < {len(x)}; i++) {{", f"    volatile {t} a = x{k}[i];",
                f"    {t} r = {f}{sfx}(a);", f"    {word} w; memcpy(&w, &r, sizeof w);",
                f'    printf("{fmt}\\n", {show});', "  }"]  # fmt: skip
    out += ["  fflush(stdout);", "  return 0;", "}", ""]
    return "\n".join(out)


def _libm_ulps(real: str, args: dict[str, np.ndarray], text: str) -> dict[str, float]:
    """The largest |f~(x) - f(x)| / ulp(f(x)) of each function (f in Arb at 200 bits; ulp taken below the value)."""
    import flint

    words = [int(w, 16) for w in text.split()]
    dtype, itype = (np.float32, np.uint32) if real == "float" else (np.float64, np.uint64)
    old, flint.ctx.prec = flint.ctx.prec, 200
    worst, k = {}, 0
    try:
        for f, xs in args.items():
            got = np.array(words[k : k + len(xs)], dtype=itype).view(dtype).astype(np.float64)
            k += len(xs)
            w = 0.0
            for x, y in zip(xs, got, strict=True):
                ref = getattr(flint.arb(float(x)), f)()
                mid = abs(float(ref.mid()))
                ulp = float(np.spacing(np.nextafter(dtype(mid), dtype(0)))) if mid > 0 else float(np.spacing(dtype(0)))
                w = max(w, float(abs(flint.arb(float(y)) - ref).upper()) / ulp)
            worst[f] = w
    finally:
        flint.ctx.prec = old
    assert k == len(words), "the program printed more results than it was given arguments"
    return worst


def _run_libm(real: str, args: dict[str, np.ndarray], folder, board: bool) -> str:
    import shutil
    import subprocess
    from pathlib import Path

    from adaptive_of.verify import mcu

    src = Path(folder) / "libm_ulp.c"
    src.write_text(_libm_program(real, args))
    if not board:
        exe = Path(folder) / "host_ulp"
        subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-o", str(exe), str(src), "-lm"], check=True)
        return subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    cpu = mcu.CPUS["cortex-m4f" if real == "float" else "cortex-m7d"]
    harness = Path(mcu.__file__).parent.parent / "codegen" / "harness" / "mcu"
    for name in ("startup.c", "mcu.h", "mcu.ld"):
        shutil.copy(harness / name, folder)
    (Path(folder) / "replay_controller.h").write_text(  # what startup.c's mcu.h needs of a controller
        "typedef float aof_real;\ntypedef struct { int unused; } aof_state;\n#define AOF_NY 1\n#define AOF_NU 1\n"
    )
    elf = Path(folder) / "ulp.elf"
    subprocess.run(["arm-none-eabi-gcc", *cpu.flags, "-std=c99", "-O2", "-ffp-contract=off", "-I", str(folder),
                    "-o", str(elf), str(Path(folder) / "startup.c"), str(src), "-nostartfiles", "-T",
                    str(Path(folder) / "mcu.ld"), "--specs=nano.specs", "--specs=rdimon.specs", "-Wl,--gc-sections",
                    "-lm"], check=True, capture_output=True)  # fmt: skip
    res = subprocess.run(["qemu-system-arm", "-M", cpu.machine, "-nographic", "-monitor", "none",
                          "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-300:]
    return res.stdout


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("libc", ["glibc", "newlib"])
def test_the_libm_is_within_its_ulp_contract_where_the_steps_call_it(results, real, libc, tmp_path):
    # the bound assumes |f~(x) - f(x)| <= LIBM_ULPS[f] ulp(f(x)) on the arguments the C passes; measured here on
    # the host's glibc and on newlib (Cortex-M4F for float, M7 with its double FPU for double, under QEMU)
    import shutil

    if libc == "newlib" and not (shutil.which("arm-none-eabi-gcc") and shutil.which("qemu-system-arm")):
        pytest.skip("newlib needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm")
    args = _libm_arguments(results, real)
    assert {"expm1", "log1p", "sin", "cos"} <= set(args)  # the rotor's shared exp and the pendulum's gravity
    worst = _libm_ulps(real, args, _run_libm(real, args, tmp_path, libc == "newlib"))
    print(libc, real, {f: round(w, 3) for f, w in worst.items()})
    for f, w in worst.items():
        assert 0.0 < w <= accuracy.LIBM_ULPS[f], (libc, real, f, w)


def test_the_ulp_measurement_sees_a_libm_three_ulps_off(results):
    # the same measurement on results moved by three ulps: it must report them above the 2-ulp contract
    args = {"expm1": _libm_arguments(results, "double", n=200)["expm1"]}
    off = [np.nextafter(np.nextafter(np.nextafter(np.expm1(x), np.inf), np.inf), np.inf) for x in args["expm1"]]
    text = "\n".join(f"{int(np.float64(y).view(np.uint64)):016x}" for y in off)
    assert _libm_ulps("double", args, text)["expm1"] > 2.5


@pytest.mark.parametrize(("name", "real", "points"), CASES)
def test_gappa_and_the_propagation_bound_the_same_polynomial_outputs_alike(results, name, real, points):
    # two tools, two methods, the same operations over the same box: Gappa's bound and proof/roundoff's agree
    import shutil

    if shutil.which("gappa") is None:
        pytest.skip("Gappa is not installed (Debian: gappa)")
    rows = results[(name, real)].gappa
    assert isinstance(rows, tuple) and len(rows) >= 3, rows
    for g in rows:
        assert g.gappa > 0.0 and 0.5 <= g.ratio <= 4.0, g
