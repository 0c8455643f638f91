"""prove-c: the generated step proven free of run-time errors by Frama-C Eva over an envelope the C loop stays in."""

import ctypes
import ctypes.util
import json
import os
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.cli import main
from adaptive_of.codegen.sources import TEMPLATES, generate, render
from adaptive_of.codegen.step import NO_END, build_step
from adaptive_of.core.errors import SpecError
from adaptive_of.sim import runs
from adaptive_of.sim.schema import state_column
from adaptive_of.spec.model import Envelope as SpecEnvelope
from adaptive_of.verify.prove_c import CONTRACTS, envelope, harness, prove_c, sub_boxes

FRAMA_C = shutil.which("frama-c")
needs_frama_c = pytest.mark.skipif(FRAMA_C is None, reason="frama-c not installed (apt-get install -y frama-c-base)")
DESIGNS = ("cmg_rotor", "pendulum")
KEYS = {"analyzer", "version", "envelope", "alarms", "coverage", "seconds", "harness"}
EVERY = 7  # the containment run keeps every 7th sample: rows the envelope's own run (every 25th) never saw
CC = shutil.which("gcc") or shutil.which("cc")
#: Frama-C's builtins as plain C for a compiler: each interval gives its midpoint.
FC_BUILTIN_STUB = """#include <stdint.h>
static inline int Frama_C_interval(int lo, int hi) { return lo + (hi - lo) / 2; }
static inline double Frama_C_double_interval(double lo, double hi) { return lo + (hi - lo) / 2; }
static inline float Frama_C_float_interval(float lo, float hi) { return lo + (hi - lo) / 2; }
"""

EXP_SPEC = """
name = "exp_law"
title = "A law with exp of the position: it overflows for a large position"

[plant]
class = "equations"
x2_dot = "p*exp(x1) - d*x2 + u"

[unknowns]
p = { true = 1.0, lower = 0.5, upper = 2.0 }
d = { true = 0.2, lower = -0.5 }

[design]
alpha = 2.0
eta = 10.0
lambda = 40.0
gamma = [0.02, 0.5]

[initial]
x1 = 0.3
x2 = 0.0
z = 0.0
theta_hat = [1.0, 0.0]

[target]
rate_hz = 1000.0
position_unit = "m"
counts_per_unit = 100.0   # the 0.3 m task is 30 counts: one the encoder sees (under 16 is refused)
u_max = 200.0
dac_max = 2047

[envelope]
position_counts = [-1000.0, 100000.0]   # -10 m to 1000 m: exp overflows
horizon_s = 5.0
"""


#: u = v/(a + x1): a measured input gain divided by in the law, its domain x1 > -a (-1000 counts), the
#: declared position range on both sides of it.
GAIN_SPEC = """
name = "gain_law"
title = "A measured input gain (a + x1): the law divides by it, the C guards its domain"

[plant]
class = "equations"
x2_dot = "-c*x2 + q*(a + x1)*u"

[constants]
a = 1.0

[unknowns]
q = { true = 2.0, lower = 0.5, upper = 4.0, sign = "positive" }
c = { true = 0.5, lower = 0.0 }

[design]
alpha = 2.0
eta = 6.0
lambda = 20.0
gamma = [1.0, 1.0]

[initial]
x1 = 0.5
x2 = 0.0
z = 0.15
theta_hat = [0.0, 1.0]

[target]
rate_hz = 1000.0
position_unit = "m"
counts_per_unit = 1000.0
u_max = 50.0
dac_max = 2047

[envelope]
position_counts = [-3000.0, 3000.0]
horizon_s = 5.0
"""


@pytest.fixture(scope="module")
def derivations():
    return {name: aof.derive(name) for name in DESIGNS}


@pytest.fixture(scope="module")
def envelopes(derivations):
    return {name: envelope(d) for name, d in derivations.items()}


@pytest.fixture(scope="module")
def proofs(derivations, envelopes, tmp_path_factory):
    if FRAMA_C is None:
        pytest.skip("frama-c not installed (apt-get install -y frama-c-base)")
    out = tmp_path_factory.mktemp("prove_c")
    return {(name, real): prove_c(d, real, out / f"{name}_{real}", envelopes[name])
            for name, d in derivations.items() for real in ("double", "float")}  # fmt: skip


@needs_frama_c
@pytest.mark.parametrize("name", DESIGNS)
@pytest.mark.parametrize("real", ("double", "float"))
def test_no_alarm_over_the_envelope(proofs, name, real):
    r = proofs[(name, real)]
    d = r.as_dict()
    assert KEYS <= set(d)
    assert d["alarms"] == [], r.text()
    assert d["analyzer"] == "Frama-C Eva" and d["version"].startswith("25.")
    assert Path(d["harness"]).is_file() and Path(d["harness"]).parent.name == f"{name}_{real}"
    # Eva reached the step and the law (the coverage is of the files analysed, not vacuous)
    assert d["coverage"]["statements_reached"] > 0.8 * d["coverage"]["statements_total"]
    json.dumps(d)


def _eva(command: str, folder: Path) -> str:
    res = subprocess.run(command.split(), cwd=folder, env={**os.environ, "PWD": str(folder)},
                         capture_output=True, text=True, check=True)  # fmt: skip
    return res.stdout


@needs_frama_c
def test_the_readme_command_reproduces(proofs, tmp_path):
    """The README's plain frama-c command, run by hand in the harness's folder: Eva's own summary says 0 alarms."""
    r = proofs[("cmg_rotor", "float")]
    folder = Path(r.harness).parent
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    command = re.search(r"`(frama-c -eva [^`]*cmg_rotor_law\.c)`", readme).group(1)
    assert "prove-c/cmg_rotor_float/" in readme
    assert command == r.command  # the report prints the same command ...
    assert r.command in Path(r.harness).read_text()  # ... and so does the harness
    log = _eva(command, folder)
    assert "0 alarms generated by the analysis" in log and "[eva:alarm]" not in log
    # not vacuous: without the libm contracts the same harness raises alarms (tanh, expm1, log1p, fmax, fmin
    # would return anything, NaN included)
    bare = tmp_path / "bare"
    shutil.copytree(folder, bare)
    (bare / "aof_libm_acsl.h").write_text("/* no contracts */\n")
    log = _eva(command, bare)
    assert "[eva:alarm]" in log and "0 alarms generated" not in log


@needs_frama_c
def test_the_harness_covers_the_envelope_outwards_in_float(proofs):
    """The float harness's bounds, read back from its C literals, contain the envelope (rounded outwards)."""
    r = proofs[("pendulum", "float")]
    text = Path(r.harness).read_text()
    rows = {}
    for which in ("XC_LO", "XC_HI"):
        body = re.search(which + r"\[AOF_NBOX\]\[AOF_NX\] = \{\{(.*?)\}\};", text).group(1)
        rows[which] = [float.fromhex(v.strip().rstrip("f")) for v in body.split(",")]
    for k, (name, (lo, hi)) in enumerate(r.envelope.states.items()):
        assert rows["XC_LO"][k] <= lo and rows["XC_HI"][k] >= hi, name
        assert np.float32(rows["XC_LO"][k]) == rows["XC_LO"][k]  # a float the C can hold exactly


@pytest.mark.skipif(CC is None, reason="no C compiler")
@pytest.mark.parametrize("name", DESIGNS)
@pytest.mark.parametrize("real", ("double", "float"))
def test_the_harness_compiles_against_the_generated_header(derivations, envelopes, name, real, tmp_path):
    """Without Frama-C too: the harness, with its builtins stubbed, builds warning-free against the header and runs."""
    d = derivations[name]
    step = build_step(d.design)
    for file, text in generate(step, d.spec, real).files.items():
        (tmp_path / file).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / file).write_text(text)
    (tmp_path / CONTRACTS).write_text(render("libm_acsl.h.tmpl", banner=""))
    (tmp_path / "__fc_builtin.h").write_text(FC_BUILTIN_STUB)
    (tmp_path / "h.c").write_text(harness(step, d.spec, real, envelopes[name], 2, "frama-c -eva"))
    p = step.prefix
    exe = tmp_path / "h"
    res = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(tmp_path), "-o", str(exe),
                          str(tmp_path / "h.c"), str(tmp_path / f"{p}.c"), str(tmp_path / f"{p}_law.c"), "-lm"],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert subprocess.run([str(exe)], capture_output=True).returncode == 0


@pytest.mark.parametrize("name", DESIGNS)
def test_the_600s_c_loop_stays_inside_the_envelope(derivations, envelopes, name):
    d, env = derivations[name], envelopes[name]
    step = build_step(d.design)
    raw, stats = runs.run_c(runs.c_program(d.design), 600.0, EVERY)
    assert not stats.diverged and len(raw["t"]) > 600.0 * d.spec.target.rate_hz / EVERY
    for s in step.state_names:
        assert env.contains(s, raw[state_column(s)]), s
    pos = raw["counts"] - (raw["r1"] if step.r1_tracked else 0.0)
    lo, hi = env.position[0]
    assert lo <= pos.min() and pos.max() <= hi
    # the encoder's change over a sample, at most the largest speed times the period
    per_sample = np.max(np.abs(raw["x2"])) * step.counts_per_unit / d.spec.target.rate_hz
    assert per_sample <= env.max_change[0]


@needs_frama_c
def test_an_overflowing_law_reports_its_alarm_and_exits_1(tmp_path, capsys):
    spec = tmp_path / "exp_law.toml"
    spec.write_text(EXP_SPEC)
    code = main(["prove-c", str(spec), "--out", str(tmp_path / "out"), "--json"])
    out, err = capsys.readouterr()
    assert code == 1
    report = json.loads(out)
    assert report["alarms"] and "alarm" in err
    law = (tmp_path / "out" / "exp_law_double" / "exp_law_law.c").read_text().splitlines()
    kinds = {a["kind"] for a in report["alarms"]}
    assert "nan_or_infinite" in kinds
    # every precondition alarm is on a line of the law that calls exp (read from the file itself)
    exp_lines = [a for a in report["alarms"] if "exp" in a["text"] and a["kind"] == "precondition"]
    assert exp_lines and all("exp(" in law[a["line"] - 1] for a in exp_lines)
    # more precision was tried, never a smaller envelope: the declared position range is the one proven
    assert report["envelope"]["position_counts"] == [[-1000, 100000]]
    assert len(report["precision"]["attempts"]) > 1


def test_sub_boxes_cover_the_envelope(envelopes):
    """Every point of the envelope lies in some sub-box of a split (random points, checked one by one)."""
    env = envelopes["cmg_rotor"]
    rng = np.random.default_rng(1)
    for pieces in (2, 4):
        boxes = sub_boxes(env, pieces)
        assert len(boxes) == pieces**2
        for _ in range(300):
            x = {k: rng.uniform(lo, hi) for k, (lo, hi) in env.states.items()}
            y = int(rng.integers(env.position[0][0], env.position[0][1] + 1))
            assert any(all(b[k][0] <= x[k] <= b[k][1] for k in x) and pos[0][0] <= y <= pos[0][1]
                       for b, pos in boxes)  # fmt: skip
        for b, pos in boxes:  # and no sub-box reaches outside it
            assert all(env.states[k][0] <= lo and hi <= env.states[k][1] for k, (lo, hi) in b.items())
            assert env.position[0][0] <= pos[0][0] and pos[0][1] <= env.position[0][1]


def test_a_missing_analyser_is_one_line_and_exit_4(monkeypatch, capsys):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["prove-c", "pendulum"]) == 4  # the machine's: a tool to install
    err = capsys.readouterr().err
    assert "frama-c-base" in err and len(err.strip().splitlines()) == 1


@needs_frama_c
def test_a_precision_the_target_does_not_declare_is_refused_in_one_line_with_exit_1(capsys):
    # scalar_tracking declares precisions = ["double", "float"] (its sin of the time has no q31 table)
    assert main(["prove-c", "scalar_tracking", "--real", "q31"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "scalar_tracking: [target] precisions = [double, float] does not include 'q31'" in err
    assert main(["codegen", "scalar_tracking", "--real", "q31", "--out", "unused"]) == 1  # before any file
    assert "does not include 'q31'" in capsys.readouterr().err


def test_a_spec_without_target_exits_2(capsys):
    assert main(["prove-c", "scalar_stabilization"]) == 2
    assert "target" in capsys.readouterr().err


def test_an_envelope_naming_no_state_is_refused(derivations):
    d = derivations["pendulum"]
    bad = replace(d, spec=replace(d.spec, envelope=SpecEnvelope({"theta_hat_9": (0.0, 1.0)})))
    with pytest.raises(SpecError, match="theta_hat_9"):
        envelope(bad)


def _libm(name: str, real: str):
    lib = ctypes.CDLL(ctypes.util.find_library("m"))
    t = ctypes.c_float if real == "float" else ctypes.c_double
    f = getattr(lib, name + ("f" if real == "float" else ""))
    f.restype = t
    f.argtypes = [t] * (2 if name in ("fmax", "fmin") else 1)
    return f


def _grid(real: str) -> np.ndarray:
    ft = np.float32 if real == "float" else np.float64
    info = np.finfo(ft)
    mags = np.geomspace(float(info.smallest_subnormal), float(info.max) / 2, 3000).astype(ft)
    extra = np.array([0.0, info.max, info.tiny, 1.0, 0.5, 2.0, 20.0, 40.0, 700.0], dtype=ft)
    near = np.array([np.nextafter(ft(-1), ft(0)), ft(-0.999), ft(-0.5)], dtype=ft)
    return np.unique(np.concatenate([mags, -mags, extra, -extra, near, np.array([-0.0], dtype=ft)]))


@pytest.mark.parametrize("real", ("double", "float"))
def test_the_libm_contracts_hold_for_the_host_libm(real):
    """Each ensures clause of aof_libm_acsl.h, evaluated with the host's libm over finite inputs."""
    text = (TEMPLATES / "libm_acsl.h.tmpl").read_text()
    suffix = "f" if real == "float" else ""
    for fn in ("tanh", "expm1", "log1p", "fmax", "fmin"):
        assert re.search(rf"\*/\nextern \w+ {fn}{suffix}\(", text), fn  # a contract precedes each declaration
    # expm1's domain, read from the contract itself: the largest argument it admits
    bound = float(re.search(rf"no_overflow: x <= ([\d.]+)f?;[^/]*\*/\nextern \w+ expm1{suffix}\(", text).group(1))
    xs = _grid(real)
    tanh, expm1, log1p, fmax, fmin = (_libm(n, real) for n in ("tanh", "expm1", "log1p", "fmax", "fmin"))
    ft = np.float32 if real == "float" else np.float64
    assert np.isfinite(expm1(bound)) and not np.isfinite(expm1(float(np.nextafter(ft(bound), ft(np.inf)) * 2)))
    for x in np.concatenate([xs, np.array([bound, -bound], dtype=xs.dtype)]):
        x = float(x)
        t = tanh(x)
        assert np.isfinite(t) and -1.0 <= t <= 1.0, x
        if x <= bound:
            m = expm1(x)
            assert np.isfinite(m) and m >= -1.0, x
            assert (x > 0 or m <= 0.0) and (x < 0 or m >= 0.0), x
        if x > -1.0:
            lp = log1p(x)
            assert np.isfinite(lp) and lp <= x, x
            assert x < 0 or lp >= 0.0, x
    ys = xs[:: max(1, len(xs) // 300)]
    for x in ys:
        for y in ys:
            x, y = float(x), float(y)
            hi, lo = fmax(x, y), fmin(x, y)
            assert np.isfinite(hi) and hi in (x, y) and hi >= x and hi >= y
            assert np.isfinite(lo) and lo in (x, y) and lo <= x and lo <= y


@pytest.fixture(scope="module")
def gain_law(tmp_path_factory):
    path = tmp_path_factory.mktemp("gain_law") / "gain_law.toml"
    path.write_text(GAIN_SPEC)
    return aof.derive(str(path))


@needs_frama_c
@pytest.mark.parametrize("real", ("double", "float"))
def test_the_domain_guard_makes_the_division_by_a_measured_gain_safe(gain_law, real, tmp_path):
    """Eva proves u = v/(a + x1) finite from positions on both sides of x1 = -a; without the guard it cannot."""
    step = build_step(gain_law.design)
    assert step.domain == (-999, NO_END)  # x1 > -a: -999 counts and above
    r = prove_c(gain_law, real, tmp_path / "out")
    assert r.alarms == (), r.text()
    assert r.envelope.position[0][0] < step.domain[0]  # the guard's fault branch is in the analysis
    folder = Path(r.harness).parent
    law = (folder / "gain_law_law.c").read_text()
    assert re.search(r"a\d+=\(a\d+/a\d+\);", law)  # the law divides (by a + x1)
    source = folder / "gain_law.c"
    text = source.read_text()
    latch = "s->fault |= GAIN_LAW_FAULT_DOMAIN;"
    assert text.count(latch) == 1 and "GAIN_LAW_DOMAIN_LO" in text
    source.write_text(text.replace(latch, "/* no latch: the law runs outside the domain too */"))
    log = _eva(r.command, folder)
    assert "[eva:alarm] gain_law_law.c" in log and "\\is_finite(\\div_" in log
