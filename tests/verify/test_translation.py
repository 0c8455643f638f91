"""WP's translation validation proves the law's goals of the generated C, and fails them on a mutated C.

The mutants are CasADi's own C with one edit: a coefficient of the law times 1.01, or the reads of
two controller states exchanged. The goal is the filter's increment dxc_0 = T (eta e1 - lambda z) of
the pendulum (one literal, 40 = lambda, and the states z = xc[0] and theta_hat_1 = xc[1]); the same
goal on the unmutated C is proven, so a failure is the mutant's.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

import adaptive_of as aof
from adaptive_of.codegen.sources import law_files
from adaptive_of.codegen.step import build_step
from adaptive_of.verify import translation

pytestmark = pytest.mark.skipif(shutil.which("frama-c") is None, reason="Frama-C is not installed (frama-c-base)")


@pytest.fixture(scope="module")
def pendulum():
    d = aof.derive("pendulum")
    step = build_step(d.design)
    return d, law_files(step.function, d.spec, "double").code


def _goal(d, folder, code=None):
    proof = translation.prove_law(d, "double", folder, law_c=code, goals=["dxc_0"], attempts=1, timeout=4)
    assert [g.name for g in proof.goals] == ["dxc_0"]
    return proof.goals[0]


def test_the_generated_c_proves_its_goal(pendulum, tmp_path):
    d, code = pendulum
    goal = _goal(d, tmp_path)
    assert goal.proved, goal
    assert "a09=40.;" in code and "a10=arg[1][0];" in code and "a01=arg[1][1];" in code  # the mutants' anchors


def test_a_coefficient_changed_by_one_percent_fails_its_goal(pendulum, tmp_path):
    d, code = pendulum
    goal = _goal(d, tmp_path, code.replace("a09=40.;", "a09=40.399999999999999;", 1))
    assert not goal.proved


def test_two_states_swapped_fail_the_goal(pendulum, tmp_path):
    d, code = pendulum
    swapped = code.replace("a10=arg[1][0];", "a10=arg[1][@];").replace("a01=arg[1][1];", "a01=arg[1][0];")
    goal = _goal(d, tmp_path, swapped.replace("a10=arg[1][@];", "a10=arg[1][1];"))
    assert not goal.proved


def test_an_attempt_stopped_at_its_wall_limit_leaves_the_goal_open_and_no_prover_running(pendulum, tmp_path,
                                                                                        monkeypatch):  # fmt: skip
    d, _ = pendulum
    monkeypatch.setattr(translation, "WALL_S", (0.05, 0.05, 0.05))
    goal = translation.prove_law(d, "double", tmp_path, goals=["dxc_0"], attempts=1, timeout=4).goals[0]
    assert not goal.proved and "limit" in goal.note, goal  # the same goal is proven without the limit (above)
    assert not _working_in(tmp_path)


def _working_in(folder):
    """The processes whose current folder is ``folder`` (frama-c and the provers run there)."""
    found = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if Path(os.readlink(proc / "cwd")).resolve() == folder.resolve():
                found.append((proc.name, (proc / "cmdline").read_bytes()[:80]))
        except OSError:
            continue
    return found


def test_the_process_check_sees_a_process_in_the_folder(tmp_path):
    child = subprocess.Popen(["sleep", "30"], cwd=tmp_path)
    try:
        assert _working_in(tmp_path)
    finally:
        child.kill()
        child.wait()


def test_the_literals_are_read_as_the_numbers_they_round(pendulum):
    d, code = pendulum
    step = build_step(d.design)
    wp_c, rows = translation.wp_copy(code, translation.literal_table(step, "double"))
    exact = {r["literal"]: r["exact"] for r in rows}
    assert exact["1.5339807878856412e-03"] == "pi/2048"  # 2 pi / 4096 counts per revolution
    assert exact["1.0000000000000000e-03"] == "1/1000"  # the period
    assert "res[0] != NULL" not in wp_c and "aof_wp_libm.h" in wp_c


def test_prove_c_roundoff_json_gives_each_outputs_bound_and_measurement_and_wp_proves_every_goal(cli, tmp_path):
    import json

    rc, out, err = cli("prove-c", "pendulum", "--roundoff", "--json", "--points", "3000", "--out", str(tmp_path))
    assert rc == 0, err
    data = json.loads(out)
    d = aof.derive("pendulum")
    step = build_step(d.design)
    ro = data["roundoff"]
    assert {"u", "u_dac", *step.state_names} <= set(ro)
    for key, o in ro.items():
        assert {"bound", "measured", "unit"} <= set(o) and 0.0 <= o["measured"] <= o["bound"], (key, o)
    assert ro["u"]["unit"] == "DAC codes"
    wp = data["wp"]
    assert {"goals", "proved", "prover", "seconds"} <= set(wp) and "Qed" in wp["prover"]
    f = step.function  # one goal per output nonzero of the law (the projection's limits only with a projection)
    names = [f.name_out(i) for i in range(f.n_out())]
    want = sum(f.nnz_out(i) for i, n in enumerate(names) if step.clamped or n not in ("xc_lo", "xc_hi"))
    assert wp["goals"] == want and wp["proved"] == want and wp["unproven"] == [], wp["unproven"]


def test_prove_c_roundoff_refuses_q31_and_a_bad_count_in_one_line(cli, tmp_path):
    rc, out, err = cli("prove-c", "pendulum", "--real", "q31", "--roundoff", "--out", str(tmp_path))
    assert rc == 2 and "roundoff" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    rc, out, err = cli("prove-c", "pendulum", "--roundoff", "--points", "0", "--out", str(tmp_path))
    assert rc == 2 and "at least 1" in err and "Traceback" not in err
