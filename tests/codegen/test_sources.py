"""Generated C: fresh, deterministic, strict-clean, freestanding, and equal to the Python step and loop."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from adaptive_of import plants
from adaptive_of.codegen import flags
from adaptive_of.codegen.sources import generate
from adaptive_of.codegen.step import Controller, build_step
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design
from adaptive_of.sim import twin as loop

REPO = Path(__file__).resolve().parents[2]
HARNESS = flags.HARNESS
GEN = REPO / "generated"
STRICT = list(flags.STRICT)
HAVE_GCC = shutil.which("gcc") is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC, reason="gcc is not installed")


@pytest.fixture(scope="module")
def step():
    return build_step(build_design(load_spec("cmg_rotor")))


@pytest.fixture(scope="module")
def loops(tmp_path_factory):
    """codegen/ (the package's harness) built by its Makefile from the committed generated/."""
    build = tmp_path_factory.mktemp("build")
    res = subprocess.run(["make", "-C", str(REPO / "codegen"), f"BUILD={build}"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return {"double": build / "cmg_rotor_loop", "float": build / "cmg_rotor_loop_float"}


def run_loop(binary, *args):
    res = subprocess.run([str(binary), *args], capture_output=True, text=True, check=True)
    return res


def csv(text):
    lines = text.strip().splitlines()
    names = lines[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return {n: data[:, i] for i, n in enumerate(names)}


def test_committed_generated_code_is_fresh(cli):
    rc, out, err = cli("codegen", "cmg_rotor", "--check", "--out", str(GEN))
    assert rc == 0, err


def test_check_names_the_stale_file(cli, tmp_path):
    shutil.copytree(GEN, tmp_path / "gen")
    law = tmp_path / "gen" / "cmg_rotor_float" / "cmg_rotor_law.c"
    law.write_text(law.read_text().replace("expm1f(", "expm1(", 1))  # a double call in the float law
    (tmp_path / "gen" / "cmg_rotor_double" / "cmg_rotor.h").unlink()
    rc, _, err = cli("codegen", "cmg_rotor", "--check", "--out", str(tmp_path / "gen"))
    assert rc == 1
    assert str(law) in err and "cmg_rotor_double/cmg_rotor.h" in err


def test_generation_is_deterministic_and_marked(step):
    spec = load_spec("cmg_rotor")
    for real in ("double", "float"):
        a, b = generate(step, spec, real), generate(build_step(build_design(spec)), spec, real)
        assert a.files == b.files
        for name, text in a.files.items():
            head = text[:400]
            assert "generated; do not edit" in head and spec.sha256 in head and "casadi 3.8.2" in head, name
            assert not re.search(r"20\d\d-\d\d-\d\d|\d\d:\d\d:\d\d", text), name


def test_writes_into_a_fresh_folder_and_replaces_it(cli, tmp_path):
    out = tmp_path / "out"
    assert cli("codegen", "cmg_rotor", "--out", str(out), "--real", "float")[0] == 0
    (out / "cmg_rotor_float" / "junk.c").write_text("")
    assert cli("codegen", "cmg_rotor", "--out", str(out), "--real", "float")[0] == 0
    assert sorted(p.name for p in out.iterdir()) == ["cmg_rotor_float"]
    assert not (out / "cmg_rotor_float" / "junk.c").exists()


def test_codegen_refuses_a_law_that_fails_its_proof(cli, make_spec, tmp_path):
    spec = make_spec("cmg_rotor", laws={"beta_1": "gamma_1*e1**2"})
    rc, _, err = cli("codegen", spec, "--out", str(tmp_path / "o"))
    assert rc == 1 and "refusing" in err and not (tmp_path / "o").exists()


def test_designs_without_target_are_refused(cli, tmp_path):
    rc, _, err = cli("codegen", "scalar_stabilization", "--out", str(tmp_path / "o"))
    assert rc == 2 and "[target]" in err


@needs_gcc
@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_strict_flags_compile_clean(tmp_path, real, cc):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed")
    folder = GEN / f"cmg_rotor_{real}"
    extra = ["-Wdouble-promotion"] if real == "float" else []
    for src in ("cmg_rotor.c", "cmg_rotor_law.c"):
        res = subprocess.run(
            [cc, *STRICT, *extra, "-O2", "-c", str(folder / src), "-o", str(tmp_path / f"{src}.o")],
            capture_output=True,
            text=True,
        )
        assert res.returncode == 0 and res.stderr == "", res.stderr


def _objects(tmp_path, real):
    folder = GEN / f"cmg_rotor_{real}"
    objs = []
    for src in ("cmg_rotor.c", "cmg_rotor_law.c"):
        obj = tmp_path / f"{real}_{src}.o"
        subprocess.run(["gcc", *STRICT, "-O2", "-c", str(folder / src), "-o", str(obj)], check=True)
        objs.append(obj)
    return objs


@needs_gcc
@pytest.mark.parametrize("real", ["double", "float"])
def test_freestanding_no_heap_no_stdio_no_globals(tmp_path, real):
    undefined, kinds = set(), set()
    for obj in _objects(tmp_path, real):
        out = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            parts = line.split()
            kinds.add(parts[-2])
            if parts[-2] == "U":
                undefined.add(parts[-1])
    forbidden = {"malloc", "calloc", "realloc", "free", "printf", "fprintf", "puts", "putchar", "fopen", "fwrite"}
    assert not undefined & forbidden
    math = {"tanh", "exp", "expm1", "log1p", "fmax", "fmin", "floor", "fabs"}  # expm1: tanh and ln cosh share it
    allowed = {f + "f" for f in math} if real == "float" else math
    assert undefined - {"cmg_rotor_law"} <= allowed, undefined
    assert not kinds & set("DdBbCG"), f"writable data in the objects: {kinds}"


def test_float_code_is_float_throughout():
    code = (GEN / "cmg_rotor_float" / "cmg_rotor_law.c").read_text()
    body = code[code.index("_law_f0(const") :]
    literals = re.findall(r"(?<![\w.])(\d+\.\d*(?:e[-+]?\d+)?|\d+e[-+]?\d+)(f?)(?![\w.])", body)
    assert literals and all(suffix == "f" for _, suffix in literals)
    assert not re.search(r"\b(tanh|exp|log1p|fabs|log)\(", body)


def _random_states(step, n, rng):
    """Random controller states, positions and counter values across the operating range."""
    x = np.empty((n, step.nx))
    scale = {"z": 50.0, "theta_hat_1": 0.05, "theta_hat_2": 3e3, "theta_hat_3": 2.0, "r2_dev": 3e4, "r3": 1.2e4}
    for i, name in enumerate(step.state_names):
        x[:, i] = rng.uniform(-1, 1, n) * scale[name]
    position = rng.integers(-(2**40), 2**40, n)
    r1_int = position - rng.integers(-500, 500, n)
    last = rng.integers(-(2**31), 2**31, n)
    delta = rng.integers(-200, 200, n)
    counts = ((last + delta + 2**31) % 2**32) - 2**31
    frac = rng.uniform(0, 1, n)
    started = rng.integers(0, 2, n)
    return counts, last, started, position, r1_int, frac, x


@needs_gcc
def test_generated_step_matches_the_python_step(tmp_path, step):
    folder = GEN / "cmg_rotor_double"
    exe = tmp_path / "harness"
    subprocess.run(
        ["gcc", *STRICT, "-O2", f"-I{folder}", f"-I{folder / 'sim'}", "-o", str(exe),
         str(REPO / "tests" / "c" / "step_harness.c"),
         str(folder / "cmg_rotor.c"), str(folder / "cmg_rotor_law.c"), "-lm"],
        check=True,
    )  # fmt: skip
    n = 100_000
    counts, last, started, position, r1_int, frac, x = _random_states(step, n, np.random.default_rng(7))
    lines = [
        f"{counts[k]} {last[k]} {started[k]} {position[k]} {r1_int[k]} {float(frac[k])!r} "
        + " ".join(repr(float(v)) for v in x[k])
        for k in range(n)
    ]
    res = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    got = np.array([[float(v) for v in line.split()] for line in res.stdout.splitlines()])
    assert got.shape[0] == n
    want = np.empty_like(got)
    for k in range(n):
        c = Controller(step, list(x[k]), position=int(position[k]), last_counts=int(last[k]),
                       started=bool(started[k]), r1_int=int(r1_int[k]), r1_frac=float(frac[k]))  # fmt: skip
        out = c.step(int(counts[k]))
        want[k] = [out, c.u[0], c.position[0], c.r1_int, c.r1_frac, float(c.fault), *c.xc, *c.est, *c.beta]
    rel = np.abs(got - want) / np.maximum(np.abs(want), 1e-300)
    rel[(got == 0) & (want == 0)] = 0
    assert np.max(rel) <= 1e-12, np.unravel_index(np.argmax(rel), rel.shape)


@needs_gcc
def test_c_loop_matches_the_python_loop(loops, step):
    spec = load_spec("cmg_rotor")
    c = csv(run_loop(loops["double"], "--t-end", "20").stdout)
    py, _ = loop.run(loop.DesignController(step), plants.get("rotor_friction").model(spec), spec, 20.0)
    assert len(c["t"]) == len(py["t"]) == 20001
    assert set(c) == set(py)
    for name in c:
        a, b = c[name], py[name]
        assert np.all(np.abs(a - b) <= 1e-9 * np.maximum(np.abs(b), 1.0)), name


@needs_gcc
def test_the_loop_tracks_without_saturating(loops, step):
    res = run_loop(loops["double"], "--t-end", "20", "--stats-after", "15")
    d = csv(res.stdout)
    t = d["t"]
    assert np.max(np.abs(d["x2"][t >= 15] - 3e4)) <= 3.0
    assert np.max(np.abs(d["u_unsat"])) < 32767 and "saturated 0" in res.stderr
    assert np.all(d["fault"] == 0)
    # Without the encoder and the DAC the same discrete controller keeps |x2 - r2| far under
    # 3 counts/s from 10 s on; the quantised loop does not (see test_one_count_step_response).
    spec = load_spec("cmg_rotor")
    model = plants.get("rotor_friction").model(spec)
    ideal, _ = loop.run(loop.DesignController(step, quantize=False), model, spec, 20.0)
    assert np.max(np.abs(ideal["x2"] - ideal["r2"])[ideal["t"] >= 10]) <= 0.1


def test_one_count_step_response_of_the_target_loop():
    """Why |x2 - r2| <= 3 counts/s after 10 s is out of reach with a floor encoder.

    Near 30 counts per sample the quantisation error drifts slowly and jumps by one count
    now and then. The nominal closed loop of report 2.17 with the §4.4 gains answers a
    one-count step of the measured position with a velocity peak of 4.0 counts/s (exact
    zero-order-hold discretisation, computed here independently of the generated code).
    """
    from scipy.linalg import expm

    alpha, eta, lam = 1.0, 9.0, 16.0
    kp, kz = alpha * (eta - alpha), lam - (eta - alpha)
    A = np.array([[0, 1, 0], [-kp - kz * eta, 0, kz * lam], [eta, 0, -lam]])
    B = np.array([0, -kp - kz * eta, eta])
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A * 1e-3, B * 1e-3
    E = expm(M)
    x, peak = np.zeros(3), 0.0
    for _ in range(5000):
        x = E[:3, :3] @ x + E[:3, 3]
        peak = max(peak, abs(x[1]))
    assert 3.9 < peak < 4.1


@needs_gcc
def test_float_build_holds_for_an_hour(loops):
    res = run_loop(loops["float"], "--t-end", "3600", "--every", "100000", "--stats-after", "20")
    m = re.search(r"max \|x2 - r2\| after 20 s ([0-9.e+-]+), fault (\d+)", res.stderr)
    assert m and float(m.group(1)) < 5.0 and m.group(2) == "0", res.stderr
    last = csv(res.stdout)
    assert last["counts"][-1] > 1.07e8  # one hour at 270 rpm


@pytest.fixture(scope="module")
def pendulum_gen(tmp_path_factory):
    out = tmp_path_factory.mktemp("pendulum")
    import adaptive_of as aof

    aof.generate_c("pendulum").write(out)
    return out


@needs_gcc
@pytest.mark.parametrize(
    "design, real, seconds", [("cmg_rotor", "double", 60), ("cmg_rotor", "float", 20), ("pendulum", "double", 20),
                              ("pendulum", "float", 20)]
)  # fmt: skip
def test_sanitizers_report_nothing(tmp_path, request, design, real, seconds):
    """ASan and UBSan (no recovery) on the C loop: the loop, the generated step and the plant, run cleanly."""
    folder = (GEN if design == "cmg_rotor" else request.getfixturevalue("pendulum_gen")) / f"{design}_{real}"
    exe = tmp_path / "loop_asan"
    cmd = ["gcc", *flags.strict(real), "-O1", "-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
           "-fno-sanitize-recover=all", f"-I{folder}", f"-I{folder / 'sim'}", "-o", str(exe),
           str(HARNESS / "loop.c"), str(folder / "sim" / f"{design}_plant.c"), str(folder / f"{design}.c"),
           str(folder / f"{design}_law.c"), "-lm"]  # fmt: skip
    build = subprocess.run(cmd, capture_output=True, text=True)
    if build.returncode != 0 and ("asan" in build.stderr or "ubsan" in build.stderr):
        pytest.skip(f"sanitizer runtime missing: {build.stderr.strip()[:200]}")
    assert build.returncode == 0, build.stderr
    res = subprocess.run([str(exe), "--t-end", str(seconds), "--every", "1000", "--stats"], capture_output=True,
                         text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stderr.startswith("stats: ") and res.stderr.count("\n") == 1, res.stderr  # nothing but the stats
    assert "diverged 0" in res.stderr and "fault 0" in res.stderr
    assert res.stdout.count("\n") == seconds + 2  # header, t = 0 .. seconds


@needs_gcc
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_valgrind_reports_nothing_over_60_s(loops):
    res = subprocess.run(
        ["valgrind", "--error-exitcode=3", "--leak-check=full", "--errors-for-leak-kinds=all", "-q",
         str(loops["double"]), "--t-end", "60", "--every", "1000"],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""


def test_op_counts_match_the_generated_c():
    """bench's transcendental count (from CasADi's instructions) against the calls in the C text."""
    from adaptive_of.experiments.benchmarks import op_counts

    counts = op_counts(build_step(build_design(load_spec("cmg_rotor"))).function)["transcendental_calls"]
    code = (GEN / "cmg_rotor_double" / "cmg_rotor_law.c").read_text()
    body = code[code.index("_law_f0(const") :]
    for name, n in counts.items():
        assert len(re.findall(rf"\b(?:\w+_law_)?{name}\(", body)) == n, name


@pytest.mark.skipif(shutil.which("g++") is None, reason="no C++ compiler")
@pytest.mark.parametrize("real", ["double", "float"])
def test_the_header_compiles_as_cpp_and_links_the_c_controller(tmp_path, real):
    """A C++ loop includes the header (extern "C") and links the C step: one call, the command back."""
    folder = REPO / "generated" / f"cmg_rotor_{real}"
    main = tmp_path / "main.cpp"
    main.write_text(
        '#include "cmg_rotor.h"\n#include <cstdio>\n'
        "int main() { cmg_rotor_state s; cmg_rotor_init(&s);\n"
        "  const int32_t counts[CMG_ROTOR_NY] = {0}; cmg_rotor_real u[CMG_ROTOR_NY]; cmg_rotor_step(&s, counts, u);\n"
        '  std::printf("%g %u\\n", (double)u[0], (unsigned)s.fault); return 0; }\n'
    )
    objs = []
    for c in ("cmg_rotor.c", "cmg_rotor_law.c"):
        obj = tmp_path / (c + ".o")
        subprocess.run(["gcc", *flags.strict(real), "-O2", "-c", str(folder / c), "-o", str(obj)], check=True)
        objs.append(str(obj))
    exe = tmp_path / "cpp_loop"
    res = subprocess.run(["g++", "-std=c++17", "-Wall", "-Werror", "-Wextra", "-pedantic", f"-I{folder}", str(main),
                          *objs, "-lm", "-o", str(exe)], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out[1] == "0" and float(out[0]) == float(out[0])  # a finite command, no fault
