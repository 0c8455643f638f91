"""Bad input, numerical faults and long runs: one-line errors, nothing half-written, a safe controller."""

import json
import random
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from adaptive_of.codegen import flags
from adaptive_of.core.errors import MachineError, SpecError
from adaptive_of.output import fsio
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design
from adaptive_of.sim.runs import simulate
from adaptive_of.spec.reader import DESIGNS_DIR

from .conftest import spec_text

REPO = Path(__file__).resolve().parents[1]
GEN = REPO / "generated"
STRICT = [*flags.STRICT, "-O2"]
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


def one_line_error(rc, out, err, code=2):
    assert rc == code, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


@pytest.mark.parametrize(
    "name, old, new, fragments",
    [
        ("scalar_stabilization", "alpha = 1.0", "alpha = 1.0 2", ["TOML syntax error"]),
        ("scalar_stabilization", "alpha = 1.0", "alpha = 1.0\nalfa = 1.0", ["design.alfa", "unknown key"]),
        ("scalar_stabilization", "alpha = 1.0\n", "", ["design.alpha", "missing key"]),
        ("scalar_stabilization", "alpha = 1.0", 'alpha = "1"', ["design.alpha", "expected a number"]),
        ("scalar_stabilization", 'f = "x1"', 'f = "x1 +"', ["plant.f", "expected a number"]),
        ("scalar_stabilization", 'f = "x1"', 'f = "y1"', ["plant.f", "unknown symbol 'y1'"]),
        ("scalar_stabilization", 'f = "x1"', 'f = "erfc(x1)"', ["plant.f", "unknown function 'erfc'"]),
        ("scalar_stabilization", 'f = "x1"', 'f = "1/0"', ["plant.f", "non-finite constant"]),
        ("scalar_stabilization", "lambda = 20.0", "lambda = 3.0", ["design.lambda", "constraint 2.25", "lambda = 3"]),
        ("cmg_rotor", "lambda = 16.0", "lambda = 6.0", ["constraint 4.29", "lambda > eta - alpha", "eta - alpha = 8"]),
        ("coupled3", "k = [3.0]", "k = [0.9]", ["constraint 3.54", "sum = 1.11111"]),
        ("coupled3", "y = [0.2, 0.4, -0.2]", "y = [0.2, 0.4]", ["initial.y", "expected 3 values, got 2"]),
        ("coupled3", '"0.5*x2[3]"]', '"0.5*x2[4]"]', ["out of range 1..3"]),
        ("cmg_rotor", "a = 0.003", "a = inf", ["plant.a", "non-finite"]),
        ("cmg_rotor", "omega = 3.0e4", "omega = nan", ["reference.omega", "non-finite"]),
    ],
)
def test_every_kind_of_bad_spec_is_one_line_exit_2(cli, tmp_path, name, old, new, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(spec_text(name, {old: new}))
    message = one_line_error(*cli("derive", str(path)))
    assert "bad.toml" in message
    for f in fragments:
        assert f in message, message


def test_violated_constraint_is_also_reported_as_a_failed_check(cli, make_spec):
    rc, out, err = cli("derive", make_spec("scalar_stabilization", {"lambda = 20.0": "lambda = 3.0"}), "--json")
    checks = {c["name"]: c for c in json.loads(out)["checks"]}
    assert rc == 2 and not checks["constraints"]["passed"] and "constraint 2.25" in err


@pytest.mark.parametrize("command", [["codegen", "--out", "o"], ["simulate", "--out", "o"], ["run", "--out", "o"]])
def test_other_commands_refuse_a_violated_constraint(cli, make_spec, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    spec = make_spec("cmg_rotor", {"lambda = 16.0": "lambda = 6.0"})
    rc, out, err = cli(command[0], spec, *command[1:])
    one_line_error(rc, "", err)
    assert not (tmp_path / "o").exists()


def test_expression_injection_is_rejected_without_side_effect(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "evil.toml"
    path.write_text(spec_text("scalar_stabilization", {'f = "x1"': "f = \"__import__('os').system('touch pwned')\""}))
    message = one_line_error(*cli("derive", str(path)))
    assert "plant.f" in message
    assert not (tmp_path / "pwned").exists()


def test_writes_are_all_or_nothing(tmp_path, monkeypatch):
    out = tmp_path / "out"
    calls = {"n": 0}
    real = open

    def failing(path, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(28, "No space left on device", str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(fsio, "open", failing, raising=False)
    with pytest.raises(MachineError, match="write .*b.png.*No space left on device"):
        fsio.write_files(out, {"a.png": b"1", "b.png": b"2", "c.txt": "3"})
    assert not out.exists() and list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    fsio.write_files(out, {"a.png": b"old", "keep.txt": "old"})
    monkeypatch.setattr(fsio, "open", failing, raising=False)
    calls["n"] = 0
    with pytest.raises(MachineError):
        fsio.write_files(out, {"a.png": b"1", "b.png": b"2"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and fsio.verify(out) == []  # the old one, whole
    assert (out / "keep.txt").read_text() == "old"
    monkeypatch.undo()
    mine = tmp_path / "mine"  # a folder the tool did not write (no manifest): never replaced, the note kept
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's")
    with pytest.raises(SpecError, match="notes.txt is not adaptive-of's"):
        fsio.write_files(mine, {"a.png": b"1"})
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]


def test_mode_c_failure_leaves_no_output(cli, tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTIVE_OF_CACHE", str(tmp_path / "cache"))  # nothing built yet
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    rc, _, err = cli("simulate", "cmg_rotor", "--out", str(tmp_path / "o"), "--mode", "c", "--t-end", "1")
    assert rc == 4 and "C compiler $CC" in err and not (tmp_path / "o").exists()


JUNK = ["x1 +", "sin(", "__import__('os')", "x1[9]", "q*x1", "1/0", "x1 ^ 2", "()", "x2", "lncosh(x1)", "exp(x1**2)",
        "tanh(x1)*x1", "x1**0.5", "abs(x1)", "''", "1e999", "x1[1]", "-x1"]  # fmt: skip
VALUES = ["-1.0", "0", "0.0", "1e308", "nan", "inf", "true", '"x"', "[]", "1e-300", "-0.0", "[1.0]", "{}", "3"]


def mutate(text: str, rng: random.Random) -> str:
    for _ in range(rng.randint(1, 3)):
        lines = text.splitlines()
        kind = rng.randrange(8)
        i = rng.randrange(len(lines)) if lines else 0
        if kind == 0 and lines:
            del lines[i]
        elif kind == 1 and lines:
            lines.insert(i, lines[i])
        elif kind == 2:
            numbers = [m for m in re.finditer(r"(?<![\w.\[])-?\d+\.?\d*(?:e[-+]?\d+)?", text)]
            if numbers:
                m = rng.choice(numbers)
                text = text[: m.start()] + rng.choice(VALUES) + text[m.end() :]
                continue
        elif kind == 3:
            strings = list(re.finditer(r'"[^"\n]*"', text))
            if strings:
                m = rng.choice(strings)
                text = text[: m.start()] + '"' + rng.choice(JUNK).replace('"', "'") + '"' + text[m.end() :]
                continue
        elif kind == 4:
            lines.insert(i, rng.choice(["bogus = 1", "[bogus]", "alpha = 2.0", "[laws]", 'u = "x1"', "[reference]"]))
        elif kind == 5:
            text = text[: rng.randrange(len(text) + 1)]
            continue
        elif kind == 6:
            keys = re.findall(r"^(\w+) =", text, re.M)
            if keys:
                k = rng.choice(keys)
                text = text.replace(f"{k} =", f"{k}x =", 1)
                continue
        elif kind == 7:
            text = text.replace(rng.choice(["[", "]", "{", "}", "=", '"']), rng.choice(["", "[", "}", "=="]), 1)
            continue
        text = "\n".join(lines) + "\n"
    return text


def test_fuzz_1000_mutated_specs_never_crash(cli, tmp_path):
    rng = random.Random(20261215)
    names = ["scalar_stabilization"] * 5 + ["scalar_tracking"] * 3 + ["coupled3"] * 2 + ["cmg_rotor"]
    texts = {n: (DESIGNS_DIR / f"{n}.toml").read_text() for n in set(names)}
    codes = {}
    for k in range(1000):
        path = tmp_path / f"m{k}.toml"
        path.write_text(mutate(texts[rng.choice(names)], rng))
        rc, out, err = cli("derive", str(path))
        codes[rc] = codes.get(rc, 0) + 1
        assert rc in (0, 1, 2), (rc, err, path.read_text())
        assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
    print(f"fuzz: 1000 mutated specs, exit codes {dict(sorted(codes.items()))}")
    assert codes.get(2, 0) > 300 and codes.get(0, 0) > 20  # the mutator reaches both ends


def _fuzz_binary(tmp_path, real):
    folder = GEN / f"cmg_rotor_{real}"
    exe = tmp_path / f"fpe_{real}"
    subprocess.run(["gcc", *STRICT, f"-I{folder}", f"-I{folder / 'sim'}", "-o", str(exe),
                    str(REPO / "tests" / "c" / "fpe_fuzz.c"),
                    str(folder / "cmg_rotor.c"), str(folder / "cmg_rotor_law.c"), "-lm"], check=True)  # fmt: skip
    return exe


@needs_gcc
@pytest.mark.parametrize("real", ["double", "float"])
def test_non_finite_state_gives_zero_and_latches_the_fault(tmp_path, real):
    res = subprocess.run([str(_fuzz_binary(tmp_path, real)), "fault"], capture_output=True, text=True)
    assert res.returncode == 0 and "fault handling ok" in res.stdout, res.stdout


@needs_gcc
@pytest.mark.parametrize("real", ["double", "float"])
def test_a_million_inputs_raise_no_floating_point_exception(tmp_path, real):
    exe = _fuzz_binary(tmp_path, real)
    probe = subprocess.run([str(exe), "probe", "1e300" if real == "double" else "1e30"], capture_output=True, text=True)
    assert "raised 1" in probe.stdout  # the harness does see an overflow when one happens
    res = subprocess.run([str(exe), "fuzz", "1000000", "7"], capture_output=True, text=True)
    assert res.returncode == 0 and "inputs 1000000 exceptions 0" in res.stdout, res.stdout + res.stderr


def test_the_stable_ln_cosh_survives_codegen():
    for real in ("double", "float"):
        code = (GEN / f"cmg_rotor_{real}" / "cmg_rotor_law.c").read_text()
        body = code[code.index("_law_f0(const") :]
        assert "log1p" in body and "exp" in body
        assert not re.search(r"\bcosh[f]?\(|\blog[f]?\(", body)


@needs_gcc
def test_counter_wrap_16_and_32_bit_equals_the_unwrapped_run(tmp_path):
    build = tmp_path / "build"
    subprocess.run(["make", "-C", str(REPO / "codegen"), "-s", f"BUILD={build}"], check=True)
    runs = {}
    for label, args in {
        "plain": [],
        "16-bit": ["--counter-bits", "16"],
        "32-bit wrapping": ["--counter-offset", str(2**31 - 5000)],
        "16-bit offset": ["--counter-bits", "16", "--counter-offset", "65000"],
    }.items():
        res = subprocess.run([str(build / "cmg_rotor_loop"), "--t-end", "60", "--every", "10", *args],
                             capture_output=True, text=True, check=True)  # fmt: skip
        runs[label] = res.stdout
    assert all(text == runs["plain"] for text in runs.values())
    last = runs["plain"].strip().splitlines()[-1].split(",")
    assert int(float(last[1])) > 25 * 65536  # the 16-bit counter wrapped 25 times and more


def _saturating(make_spec, projection):
    replace = {"omega = 3.0e4": "omega = 2.0e5"}
    if projection:
        replace["gamma = [1e-7, 10.0, 1e-6]"] = (
            "gamma = [1e-7, 10.0, 1e-6]\nprojection = [[0.0, 0.1], [0.0, 1.0e4], [0.1, 10.0]]"
        )
    return build_design(load_spec(make_spec("cmg_rotor", replace)))


def test_saturation_with_projection_keeps_loop_and_estimates_bounded(make_spec):
    c = simulate(_saturating(make_spec, True), "discrete", 60.0).columns
    t = c["t"]
    assert np.sum(np.abs(c["u_unsat"]) > 32767) > 10000  # the reference does ask for too much
    for k, (lo, hi) in zip(("est_1", "est_2", "est_3"), ((0.0, 0.1), (0.0, 1e4), (0.1, 10.0)), strict=True):
        assert np.all(c[k] >= lo) and np.all(c[k] <= hi), k
    assert np.all(np.isfinite(c["x2"])) and np.max(np.abs(c["x2"])) < 3e6  # below the top speed b u_max / c
    assert np.sum(np.abs(c["u_unsat"][t >= 45]) > 32767) == 0  # out of saturation once it has caught up
    assert np.max(np.abs(c["x2"] - c["r2"])[t >= 50]) < 200


def test_without_projection_the_estimates_wind_up(make_spec):
    c = simulate(_saturating(make_spec, False), "discrete", 30.0).columns
    assert max(np.max(np.abs(c[k])) for k in ("est_1", "est_2", "est_3")) > 1e6


@needs_gcc
@pytest.mark.parametrize("binary", ["cmg_rotor_loop", "cmg_rotor_loop_float"])
def test_a_24_hour_run_has_no_drift_of_the_velocity_error(tmp_path, binary):
    build = tmp_path / "build"
    subprocess.run(["make", "-C", str(REPO / "codegen"), "-s", f"BUILD={build}"], check=True)
    res = subprocess.run([str(build / binary), "--t-end", "86400", "--every", "1000", "--stats-after", "20"],
                         capture_output=True, text=True, check=True)  # fmt: skip
    m = re.search(r"max \|x2 - r2\| after 20 s ([0-9.e+-]+), fault (\d+)", res.stderr)
    assert m and float(m.group(1)) < 5.0 and m.group(2) == "0", res.stderr
    lines = res.stdout.strip().splitlines()
    names = lines[0].split(",")
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    t, e = data[:, names.index("t")], data[:, names.index("x2")] - data[:, names.index("r2")]
    hourly = [np.sqrt(np.mean(e[(t >= max(h * 3600, 20)) & (t < (h + 1) * 3600)] ** 2)) for h in range(24)]
    assert max(hourly[-4:]) <= 1.5 * min(hourly[:4]), hourly  # the last hours are no worse than the first
    assert data[-1, names.index("counts")] > 2**31  # past the 32-bit counter's range
