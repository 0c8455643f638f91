"""Hostile input and faulty machines (issue 28): no code executed, nothing written outside --out, no exit 3.

Each test here failed on the main of the issue (a path injected C into the generated banner, a
control character made the FMU's XML ill-formed, ...) and shows the fix by the tool's own
outcome: the files written, the exit code, the one line on stderr.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import time
import types
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from .conftest import spec_text

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")

#: The issue's attack: a folder ``a*`` closes the banner's comment, the next folder's name is C
#: (a constructor that runs a command) and a file name starting with ``*`` reopens a comment.
INJECTED = ("\n#ifndef AOF_PWN\n#define AOF_PWN\n#include <stdlib.h>\n"
            '__attribute__((constructor)) static void aof_pwn(void) { if (system("touch canary") != 0) { return; } }\n'
            "#endif\n")  # fmt: skip
HOSTILE_PATHS = {
    "comment injection": ("a*", INJECTED, "*x.toml"),
    "include line": ("\n#include <stdio.h>\n#define pendulum_step evil", "*/*.toml"),
    "control and bidi characters": ("b\x01\u202ec", "\u202e\x01evil.toml"),
}
SAFE_SPEC_LINE = re.compile(r"^ \* Spec [A-Za-z0-9._-]+, SHA-256 [0-9a-f]{64}\.$")


def _place(root: Path, parts: tuple[str, ...], text: str) -> Path:
    path = root.joinpath(*parts)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _tree(folder: Path) -> dict[str, str]:
    """The text of every file under ``folder`` but its manifest (whose hashes cover the Spec line too)."""
    return {p.relative_to(folder).as_posix(): p.read_text() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "MANIFEST.sha256"}  # fmt: skip


def _without_spec_line(text: str) -> str:
    lines = text.splitlines()
    spec = [i for i, line in enumerate(lines) if line.startswith(" * Spec ")]
    for i in spec:
        assert SAFE_SPEC_LINE.match(lines[i]), lines[i]
    return "\n".join(line for i, line in enumerate(lines) if i not in spec)


@needs_gcc
def test_a_hostile_spec_path_changes_no_generated_code(cli, tmp_path):
    text = spec_text("pendulum")
    clean = _place(tmp_path / "clean", ("x.toml",), text)
    rc, _, err = cli("codegen", str(clean), "--out", str(tmp_path / "out_clean"), "--real", "double")
    assert rc == 0, err
    want = {
        k: _without_spec_line(v) for k, v in _tree(tmp_path / "out_clean").items() if not k.endswith("MANIFEST.sha256")
    }
    for k, (label, parts) in enumerate(HOSTILE_PATHS.items()):
        path = _place(tmp_path / f"evil{k}", parts, text)
        rc, _, err = cli("codegen", str(path), "--out", str(tmp_path / f"out{k}"), "--real", "double")
        assert rc == 0, (label, err)
        got = {
            n: _without_spec_line(v)
            for n, v in _tree(tmp_path / f"out{k}").items()
            if not n.endswith("MANIFEST.sha256")
        }
        assert got == want, label  # the code, every line but the sanitised provenance, is the clean path's


@needs_gcc
def test_the_injected_constructor_never_runs_in_the_c_loop(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = _place(tmp_path, HOSTILE_PATHS["comment injection"], spec_text("pendulum"))
    rc, _, err = cli("simulate", str(path), "--mode", "c", "--t-end", "0.05", "--out", str(tmp_path / "o"))
    assert rc in (0, 1) and "internal error" not in err, err
    assert (tmp_path / "o" / "trajectory.csv").is_file()
    assert not (tmp_path / "canary").exists()  # main: the loop's constructor ran `touch canary`


def test_the_fmu_description_and_the_report_stay_well_formed(cli, tmp_path):
    pytest.importorskip("fmpy")
    path = _place(tmp_path, HOSTILE_PATHS["control and bidi characters"], spec_text("pendulum"))
    rc, _, err = cli("fmu", str(path), "--out", str(tmp_path / "fmu"))
    assert rc == 0, err
    with zipfile.ZipFile(tmp_path / "fmu" / "pendulum_controller.fmu") as zf:
        xml = zf.read("modelDescription.xml").decode()
    description = ET.fromstring(xml).get("description")  # main: not well-formed (U+0001)
    assert "\x01" not in description and "\u202e" not in description
    rc, _, err = cli("derive", str(path), "--report", str(tmp_path / "r.md"))
    assert rc == 0, err
    report = (tmp_path / "r.md").read_text()
    assert "\x01" not in report and "\u202e" not in report


def test_the_plant_fmu_refuses_a_nan_parameter(cli, tmp_path):
    """main: the plant FMU took p_* = NaN, gave NaN states and the encoder counts 0, and said nothing."""
    pytest.importorskip("fmpy")
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    rc, _, err = cli("fmu", "pendulum", "--plant", "--out", str(tmp_path / "f"))
    assert rc == 0, err
    fmu = str(tmp_path / "f" / "pendulum_plant.fmu")
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu, str(tmp_path / "x")),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")  # fmt: skip
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    p = next(n for n in vr if n.startswith("p_"))
    with pytest.raises(Exception, match="fmi2SetReal"):
        slave.setReal([vr[p]], [float("nan")])
    slave.setReal([vr[p]], [2.0])  # a finite one is taken
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert slave.getInteger([vr["counts"]])[0] == slave.getInteger([vr["counts"]])[0]  # a count again, not an error
    slave.terminate()
    slave.freeInstance()


# --- writes only inside --out, never through a link ----------------------------------------------------


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_symbolic_links_at_every_output_name_and_sub_folder_leave_their_targets_untouched(cli, tmp_path):
    args = ("simulate", "pendulum", "--mode", "all", "--t-end", "0.2")
    out = tmp_path / "out"
    rc, _, err = cli(*args, "--out", str(out))
    assert rc in (0, 1) and "internal error" not in err, err
    names = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    assert {"continuous", "discrete", "c", "c/summary.json", "modes.png", "MANIFEST.sha256"} <= set(names)
    outside = tmp_path / "outside"
    for i, name in enumerate(names):
        case = tmp_path / f"case{i}"
        shutil.copytree(out, case)
        victim = case / name
        target = outside / f"t{i}"
        if victim.is_dir():
            shutil.rmtree(victim)
            target.mkdir(parents=True)
            (target / "summary.json").write_text("the user's\n")
        else:
            victim.unlink()
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text("the user's\n")
        victim.symlink_to(target)
        before = _snapshot(outside)
        rc, _, err = cli(*args, "--out", str(case))
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "symbolic link" in err and name in err, (name, err)
        assert _snapshot(outside) == before and victim.is_symlink(), name  # main wrote through the link
    # the cases: run into a linked simulation/, codegen into a linked design folder, fmu over a link
    linked = tmp_path / "linked"
    (outside / "sim").mkdir()
    linked.mkdir()
    (linked / "simulation").symlink_to(outside / "sim")
    rc, _, err = cli("run", "scalar_stabilization", "--t-end", "0.5", "--out", str(linked))
    assert rc == 2 and "symbolic link" in err and not any((outside / "sim").iterdir())
    (linked / "simulation").unlink()
    (outside / "pd").mkdir()
    (linked / "pendulum_double").symlink_to(outside / "pd")
    rc, _, err = cli("codegen", "pendulum", "--real", "double", "--out", str(linked))
    assert rc == 2 and "symbolic link" in err and not any((outside / "pd").iterdir())


def test_a_link_at_an_fmu_or_a_report_is_replaced_not_followed(cli, tmp_path):
    pytest.importorskip("fmpy")
    target = tmp_path / "precious.bin"
    target.write_bytes(b"the user's")
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "pendulum_controller.fmu").symlink_to(target)
    (tmp_path / "r.md").symlink_to(target)
    assert cli("fmu", "pendulum", "--out", str(tmp_path / "f"))[0] == 0
    assert cli("derive", "pendulum", "--report", str(tmp_path / "r.md"))[0] == 0
    assert target.read_bytes() == b"the user's"  # main overwrote it with the FMU
    fmu = tmp_path / "f" / "pendulum_controller.fmu"
    assert not fmu.is_symlink() and zipfile.is_zipfile(fmu) and not (tmp_path / "r.md").is_symlink()


# --- the machine's faults: their own exit code and one line, never exit 3 ---------------------------------


def _mount(where: Path, options: str) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True)
    return res.returncode == 0


@pytest.fixture
def disks(tmp_path):
    """A read-only folder and a nearly full one, as the OS makes them: tmpfs mounts (root), else mode 0555."""
    ro, full = tmp_path / "ro", tmp_path / "full"
    mounted = []
    if _mount(ro, "ro,size=64k"):
        mounted.append(ro)
    elif os.geteuid() != 0:
        ro.mkdir(exist_ok=True)
        ro.chmod(0o555)
    else:
        ro = None  # root without mounts: no folder refuses root's writes
    if _mount(full, "size=256k"):
        mounted.append(full)
        with open(full / "filler", "wb") as fh:  # leave one page (4 kB) free
            fh.write(b"\0" * (256 - 4) * 1024)
    else:
        full = None
    yield ro, full
    for m in mounted:
        subprocess.run(["umount", "-l", str(m)], capture_output=True)
    if ro is not None and not mounted:
        ro.chmod(0o755)


SPEC_CASES = {  # command -> the arguments before the output's path, and how the path is given
    "simulate": (("simulate", "scalar_stabilization", "--t-end", "1"), "--out", "o"),
    "codegen": (("codegen", "pendulum", "--real", "double"), "--out", "g"),
    "fmu": (("fmu", "pendulum"), "--out", "f"),
    "derive --report": (("derive", "scalar_stabilization"), "--report", "r.md"),
}


def _machine_error(rc, err, *words):
    line = err.strip()
    assert rc == 4 and len(line.splitlines()) == 1 and "internal error" not in line, (rc, err)
    assert all(w in line for w in words), (words, line)


@pytest.mark.parametrize("command", sorted(SPEC_CASES))
def test_an_output_the_os_refuses_is_exit_4_naming_path_operation_and_reason(cli, tmp_path, disks, command):
    if command == "fmu":
        pytest.importorskip("fmpy")
    args, flag, name = SPEC_CASES[command]
    afile = tmp_path / "afile"
    afile.write_text("x")
    rc, _, err = cli(*args, flag, str(afile / name))  # under a regular file
    _machine_error(rc, err, str(afile), "a file is there, not a folder" if flag == "--out" else "is a file")
    ro, full = disks
    for folder, reason in ((ro, ("Read-only file system", "Permission denied")), (full, ("No space left",))):
        if folder is None:
            continue
        rc, _, err = cli(*args, flag, str(folder / name))
        _machine_error(rc, err, str(folder))
        assert any(r in err for r in reason), err
        assert sorted(p.name for p in folder.iterdir()) == (["filler"] if folder == full else []), command
    if ro is None or full is None:
        pytest.skip("read-only and full folders need tmpfs mounts (root) or a non-root user")


@needs_gcc
def test_a_cache_the_os_refuses_is_exit_4(cli, tmp_path, disks, monkeypatch):
    afile = tmp_path / "afile"
    afile.write_text("x")
    ro, full = disks
    for cache in (afile, ro, full and full / "cache"):
        if cache is None:
            continue
        monkeypatch.setenv("ADAPTIVE_OF_CACHE", str(cache))
        rc, _, err = cli("simulate", "pendulum", "--mode", "c", "--t-end", "0.05", "--out", str(tmp_path / "o"))
        _machine_error(rc, err, str(cache))
        assert not (tmp_path / "o").exists()


def test_no_budget_of_inf_and_a_blown_up_loop_exits_1_naming_the_divergence(cli, make_spec, tmp_path):
    rc, _, err = cli("derive", "scalar_stabilization", "--max-seconds", "inf")
    assert rc == 2 and "finite number" in err and len(err.strip().splitlines()) == 1  # main: exit 3 (OverflowError)
    spec = make_spec("scalar_stabilization", {"gamma = [1.0, 1.0]": "gamma = [1e12, 1e12]"})
    t0 = time.monotonic()
    rc, _, err = cli("simulate", spec, "--out", str(tmp_path / "o"))
    assert rc == 1 and "diverged" in err and "stiff or blowing up" in err and len(err.strip().splitlines()) == 1
    assert time.monotonic() - t0 < 30.0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text(), parse_constant=_no_constant)
    assert summary["diverged"] and "stiff or blowing up" in summary["diverged_reason"]  # main: NaN and Infinity in it


def _no_constant(name: str) -> None:
    raise AssertionError(f"{name} is not JSON")


def test_the_modes_agreement_of_a_run_that_diverged_at_once_is_json_not_a_zero_division():
    """cmg_rotor with gamma = 1e12 under `run`: its continuous run stops at t = 0 with estimates and peak 0, and
    agreement.json divided by them (exit 3, ZeroDivisionError, on main after 243 s)."""
    from types import SimpleNamespace

    from adaptive_of.output.files import agreement
    from adaptive_of.sim.summary import FinalEstimate

    # only the two fields agreement() reads: a RunSummary's peak and its final estimates
    est = {"est_1": FinalEstimate(estimate=0.0, true=1.0, rel_error=1.0)}
    zero = SimpleNamespace(peak_abs_u=0.0, final_estimates=est)
    other = SimpleNamespace(peak_abs_u=3.0, final_estimates=est)
    runs = [SimpleNamespace(mode="continuous"), SimpleNamespace(mode="c")]
    got = agreement(runs, [zero, other])["modes"]["c"]
    assert got["peak_abs_u_rel_diff"] == float("inf") and got["final_estimate_rel_diff"]["est_1"] == 0.0


# --- the build cache: verified before use, rebuilt when it does not match -----------------------------------


@needs_gcc
def test_a_truncated_empty_or_non_executable_cache_entry_is_rebuilt_to_the_clean_result(tmp_path, monkeypatch):
    from adaptive_of.pipeline.loading import load_spec
    from adaptive_of.pipeline.steps import build_design
    from adaptive_of.sim.runs import c_program, simulate

    design = build_design(load_spec("pendulum"))
    monkeypatch.setenv("ADAPTIVE_OF_CACHE", str(tmp_path / "cache"))
    clean = simulate(design, "c", 0.3).columns
    exe = c_program(design)
    size = exe.stat().st_size

    def whole(path: Path) -> bool:  # rebuilt: a regular executable of the clean build's size again
        return path.is_file() and os.access(path, os.X_OK) and path.stat().st_size == size

    def same(columns):
        return columns.keys() == clean.keys() and all(np.array_equal(columns[k], clean[k]) for k in clean)

    for label, corrupt in {
        "truncated": lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 3]),
        "empty": lambda p: p.write_bytes(b""),
        "not executable": lambda p: p.chmod(0o644),
    }.items():
        corrupt(exe)
        assert not whole(exe), label
        assert same(simulate(design, "c", 0.3).columns), label  # main: exit 1 with an empty reason, or exit 3
        assert whole(c_program(design)), label
    stale = exe.parent.parent / f".{exe.parent.name}.aof-999999999-0badcafe"  # a killed build's folder
    stale.mkdir()
    exe.write_bytes(b"")
    assert same(simulate(design, "c", 0.3).columns) and not stale.exists()  # removed by the next build
    for cache in (tmp_path / "a cache with spaces" / "and more", Path("relative cache")):
        monkeypatch.chdir(tmp_path)
        monkeypatch.setenv("ADAPTIVE_OF_CACHE", str(cache))
        assert same(simulate(design, "c", 0.3).columns), cache  # main: make changed folder, or split the path
        assert (tmp_path / cache).is_dir()


# --- kill -9: the old folder or the new one, whole ---------------------------------------------------------

_WRITER = """
import pickle, sys
from adaptive_of.output.fsio import write_files
with open(sys.argv[1], "rb") as fh:
    files = pickle.load(fh)
print("ready", flush=True)
sys.stdin.readline()
write_files(sys.argv[2], files)
print("done", flush=True)
"""


def test_kill_9_at_random_moments_of_the_write_leaves_the_old_folder_or_the_new_one(tmp_path):
    """The files of a `run` of a small design (derivation, simulation, plots), and the same files changed: a
    writer of the second over the first is killed with SIGKILL at 20 random moments of its writing."""
    import pickle
    import random
    import signal
    import sys

    from adaptive_of.output import fsio
    from adaptive_of.pipeline.steps import derive, run_all

    old = run_all(derive("scalar_stabilization"), 1.0).files
    new = {k: v + ("\n" if isinstance(v, str) else b"\0") for k, v in old.items()}  # another run: every file differs
    want = {"old": fsio.manifest_text(old), "new": fsio.manifest_text(new)}
    blob = tmp_path / "new.pickle"
    blob.write_bytes(pickle.dumps(new))
    out = tmp_path / "out"

    def writer():
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(blob), str(out)], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)  # fmt: skip
        assert proc.stdout.readline().strip() == "ready"
        return proc

    proc = writer()  # once to the end: how long the write takes
    t0 = time.perf_counter()
    proc.stdin.write("\n")
    proc.stdin.flush()
    assert proc.stdout.readline().strip() == "done"
    span = time.perf_counter() - t0
    assert proc.wait() == 0
    rng = random.Random(28)
    seen = {"old": 0, "new": 0}
    left = 0
    # 20 kills at random moments of the write; then, while the kills have not yet landed both before and
    # after the swap (the write's time varies from run to run), more, earlier or later: at most 60
    for i in range(60):
        if i >= 20 and seen["old"] and seen["new"]:
            break
        fsio.write_files(out, old)
        proc = writer()
        proc.stdin.write("\n")
        proc.stdin.flush()
        low, high = (0.0, span) if i < 20 else ((0.0, span / 4) if not seen["old"] else (span, 3 * span))
        time.sleep(rng.uniform(low, high))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert fsio.verify(out) == [], fsio.verify(out)  # whole: every file as its manifest says, nothing else
        state = next(k for k, m in want.items() if (out / fsio.MANIFEST).read_text() == m)
        seen[state] += 1
        left += sum(p.name.startswith(".out.aof-") for p in tmp_path.iterdir())  # a killed run's staging folder
    fsio.write_files(out, new)  # the next run removes what the killed ones left beside the folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.pickle", "out"]
    assert seen["old"] and seen["new"]  # the kills did land before and after the swap
    print(f"kill -9 at {sum(seen.values())} moments of a {span:.3f} s write: {seen}, {left} staging folders left "
          "(then removed)")  # fmt: skip


# --- budgets that hold ----------------------------------------------------------------------------------


def test_four_derives_at_once_over_a_tiny_budget_all_exit_2_within_2_s_twenty_times(tmp_path):
    import sys

    env = {**os.environ, "ADAPTIVE_OF_CACHE": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "adaptive_of", "derive", "cmg_rotor", "--max-seconds", "0.001"]
    slowest = 0.0
    for _ in range(20):
        t0 = time.monotonic()
        procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
                 for _ in range(4)]  # fmt: skip
        results = [(p.wait(), p.stderr.read()) for p in procs]
        slowest = max(slowest, time.monotonic() - t0)
        for rc, err in results:  # main: exit 0 in most tries (a stop swallowed), after 17-20 s
            assert rc == 2 and "too expensive" in err and "0.001 s" in err and len(err.strip().splitlines()) == 1
        assert time.monotonic() - t0 < 2.0
    print(f"4 derives at --max-seconds 0.001, 20 times: 80/80 exit 2, the slowest four in {slowest:.2f} s")


def _gamma_1e12(name: str) -> str:
    """A built-in's spec text with every adaptation gain (gamma, gamma_theta, gamma_phi) at 1e12."""

    def big(m: re.Match) -> str:
        value = m.group(2)
        return f"{m.group(1)} = " + (f"[{', '.join(['1e12'] * (value.count(',') + 1))}]" if value.startswith("[")
                                     else "1e12")  # fmt: skip

    return re.sub(r"^(gamma\w*) = (\[[^\]]*\]|[0-9.eE+-]+)", big, spec_text(name), flags=re.M)


def test_gamma_1e12_stops_every_built_in_in_seconds_naming_the_divergence():
    """Every built-in's closed loop with its adaptation gains at 1e12: the run stops, marked diverged with
    its reason, within seconds (pendulum_eq took 265 s on main). attitude_ratefree's gamma is the gain of a
    bounded auxiliary quaternion: its loop does not diverge, and says so; attitude and two_link_arm are
    plants the method does not cover (exit 1 naming the term, before any run)."""
    from adaptive_of.core.errors import DesignError
    from adaptive_of.pipeline.loading import parse_spec
    from adaptive_of.pipeline.steps import build_design, verdict
    from adaptive_of.sim.runs import simulate
    from adaptive_of.spec.reader import builtin_names

    from .conftest import EXIT_1_BUILTINS

    times = {}
    for name in builtin_names():
        spec = parse_spec(_gamma_1e12(name), f"{name}_gamma.toml")
        if name in EXIT_1_BUILTINS:
            with pytest.raises(DesignError):
                build_design(spec)
            continue
        t0 = time.monotonic()
        traj = simulate(build_design(spec), "continuous", 20.0)
        times[name] = time.monotonic() - t0
        why = verdict(traj.summary()) or ""
        if name == "attitude_ratefree":
            assert not traj.summary().diverged, why
            continue
        assert "diverged" in why and ("stiff or blowing up" in why or "beyond 1e12" in why), (name, why)
        assert times[name] < 20.0, (name, times[name])
    print("gamma = 1e12, seconds to the verdict:", {k: round(v, 2) for k, v in times.items()})


# --- the fuzz: every key of every built-in, eleven mutations ------------------------------------------------

#: What a key's line becomes; ``K`` is the key and ``V`` its value.
MUTATIONS = (
    lambda k, v: "",  # deleted
    lambda k, v: f"{k} = {v}\n{k} = {v}",  # given twice
    lambda k, v: f"{k}x = {v}",  # misspelt
    lambda k, v: f'{k} = "x"',  # a string for a number (or a table)
    lambda k, v: f"{k} = nan",
    lambda k, v: f"{k} = -inf",
    lambda k, v: f"{k} = -1",
    lambda k, v: f"{k} = 0",
    lambda k, v: f"{k} = {'9' * 400}",  # beyond the doubles
    lambda k, v: f"{k} = []",
    lambda k, v: f"{k} = \"x1/0 + __import__('os')\"",  # an expression that divides by 0 and injects
)
_KEY_LINE = re.compile(r"^(\w+) = (.+?)(\s+#.*)?$", re.M)


def test_fuzz_every_key_of_every_built_in_with_eleven_mutations(cli, tmp_path):
    """Each (built-in, key) pair once, with the mutations taken in turn (a sample of all 11 per key that
    covers each mutation for every design): 0 exit 3, 0 tracebacks, every stderr one line."""
    from adaptive_of.spec.reader import builtin_names

    codes: dict[int, int] = {}
    n = 0
    t0 = time.monotonic()
    for d, name in enumerate(builtin_names()):
        text = spec_text(name)
        for j, m in enumerate(_KEY_LINE.finditer(text)):
            mutation = (d + j) % len(MUTATIONS)
            line = MUTATIONS[mutation](m.group(1), m.group(2))
            path = tmp_path / f"{name}_{j}_{mutation}.toml"
            path.write_text(text[: m.start()] + line + text[m.end() :])
            rc, _, err = cli("derive", str(path), "--max-seconds", "10")
            n += 1
            codes[rc] = codes.get(rc, 0) + 1
            assert rc in (0, 1, 2), (rc, err, path.name)
            assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, (path.name, err)
            assert "internal error" not in err, (path.name, err)
    print(f"fuzz: {n} mutants of {len(builtin_names())} built-ins in {time.monotonic() - t0:.1f} s, exits {codes}")
    assert codes.get(2, 0) > n // 2  # the mutations do reach the reader's refusals


# --- Monte Carlo: constant memory, whatever --runs ----------------------------------------------------------


def _row(i: int, final: float, b: float) -> dict:
    """A run's row as a rotor campaign's has it (the columns, the kinds of value, the private fields)."""
    return {
        "run": i, "noise_seed": 7, "p_b": b, "peak_abs_u": final, "saturated_samples": i % 3,
        "settling_time_s": None if i % 5 == 0 else final / 7, "max_abs_e_after_settling": final / 3,
        "final_error": final, "diverged": False, "est_1": 1.0, "est_1_true": 1.0, "est_1_rel_error": final / 100,
        "claim_1": bool(i % 2), "claims_failed": 0, "pass": bool(i % 2), "samples": 1000, "_loop_s": 1e-3,
        "_cpu_s": 1e-3, "_claims": ["a claim"],
    }  # fmt: skip


def _peak_rss_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise AssertionError("no VmHWM")


def _stream(runs: int, tmp_path: Path):
    """Stream ``runs`` synthetic rows, shaped as a rotor campaign's, through RunStream: (stream, peak RSS growth kB).

    The process's peak resident set is reset first (Linux: ``/proc/self/clear_refs``), so the growth is
    this stream's: the rows it keeps, the sketches, the sample.
    """
    import gc

    from adaptive_of.experiments.montecarlo import MAX_TASK_RUNS, RunStream

    rng = np.random.default_rng(runs)
    gc.collect()
    Path("/proc/self/clear_refs").write_text("5")
    base = _peak_rss_kb()
    with open(tmp_path / f"runs{runs}.csv", "w", newline="") as fh:
        stream = RunStream(fh)
        for task, start in enumerate(range(0, runs, MAX_TASK_RUNS)):
            n = min(MAX_TASK_RUNS, runs - start)
            final = rng.lognormal(0.0, 2.0, n)
            rows = [_row(start + i, float(final[i]), float(rng.uniform(0.7, 1.3))) for i in range(n)]
            stream.add(task, rows)
            del rows
    return stream, _peak_rss_kb() - base


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="the peak RSS is reset through Linux's /proc")
def test_the_campaign_stream_holds_constant_memory_and_its_sketch_the_percentiles(tmp_path):
    """runs.csv is written as tasks finish and the summary is kept in constant memory: the stream's peak
    RSS growth at 1e5 runs is that at 1e4 within 8 MB (main kept every row: about 100 MB more); the sketch's
    percentiles of the 1e5 runs are within its 0.5 % of numpy's exact ones (computed here from the file)."""
    small, grown_small = _stream(10_000, tmp_path)
    big, grown_big = _stream(100_000, tmp_path)
    assert big.n == 100_000 and not big.exact and small.exact and not big.rows
    assert grown_big < grown_small + 8 * 1024, (grown_small, grown_big)
    names = (tmp_path / "runs100000.csv").open().readline().strip().split(",")
    cols = ("run", "final_error", "settling_time_s", "est_1_rel_error")
    data = np.genfromtxt(tmp_path / "runs100000.csv", delimiter=",", skip_header=1,
                         usecols=[names.index(c) for c in cols])  # fmt: skip
    assert len(data) == 100_000 and np.array_equal(data[:, 0], np.arange(100_000))  # complete, in run order
    for j, m in enumerate(cols[1:], start=1):
        vals = data[:, j][np.isfinite(data[:, j])]
        got = big.percentiles(m).as_dict()
        assert got["runs_with_value"] == len(vals) and got["p0"] == vals.min() and got["p100"] == vals.max()
        for q in (5, 50, 95):
            lo, hi = np.percentile(vals, q, method="lower"), np.percentile(vals, q, method="higher")
            assert lo * (1 - 0.0051) <= got[f"p{q}"] <= hi * (1 + 0.0051), (m, q, got[f"p{q}"], lo, hi)
    print(f"stream peak RSS growth: {grown_small / 1024:.1f} MB at 1e4 runs, {grown_big / 1024:.1f} MB at 1e5")


def test_a_task_draws_its_own_plants_the_numbers_of_one_draw_of_all():
    from adaptive_of.experiments.montecarlo import MAX_TASK_RUNS, sample, sample_range

    ctx = types.SimpleNamespace(p_names=("a", "b", "c"), p_values=(1.0, 2.0, 3.0),
                                sampling=((("b", 30.0), ("c", 10.0)), 5000, 7))  # fmt: skip
    p, seeds = sample(ctx.p_names, ctx.p_values, *ctx.sampling[0:1], 5000, 7)
    for start, stop in ((0, 1), (0, 1700), (1700, 4100), (MAX_TASK_RUNS + 3, MAX_TASK_RUNS + 4), (4999, 5000)):
        got = sample_range(ctx, start, stop)
        assert [i for i, _, _ in got] == list(range(start, stop))
        assert np.array_equal(np.array([q for _, q, _ in got]), p[start:stop])
        assert [s for _, _, s in got] == [int(s) for s in seeds[start:stop]]


@pytest.mark.parametrize(
    "name, old, new, key",
    [
        ("pendulum", 'name = "pendulum"', 'name = "aof"', "name"),  # the target loop's own prefix
        ("cmg_rotor", "x1 = 0.0", "x1 = 1e300", "initial.x1"),  # a 300-digit count in the C
        ("pendulum_eq", 'x2_dot = "g*p*sin(x1) - d*x2 + u"', 'x2_dot = "x1/0 + u"', "plant.x2_dot"),
        ("pendulum", "counts_per_rev = 4096", f"counts_per_rev = {'9' * 40}", "target.counts_per_rev"),
        ("pendulum", "alpha = 2.0", f"alpha = {'9' * 400}", "design.alpha"),
    ],
)
def test_the_reader_refuses_what_the_build_cannot_take_naming_the_key(cli, make_spec, name, old, new, key):
    rc, _, err = cli("derive", make_spec(name, {old: new}))
    assert rc == 2 and len(err.strip().splitlines()) == 1 and f": {key}: " in err, err  # main: 0, 0, 1, 3, 3
