"""The command line: designs listing, exit codes, one-line errors, atomic report output."""

import subprocess
import sys
from pathlib import Path

from adaptive_of.spec import DESIGNS_DIR

from .conftest import BUILTINS


def test_designs_lists_the_builtins(cli):
    rc, out, _ = cli("designs")
    assert rc == 0
    assert [line.split()[0] for line in out.splitlines()] == sorted(BUILTINS)


def test_designs_path_prints_the_spec_file(cli):
    rc, out, _ = cli("designs", "--path", "cmg_rotor")
    assert rc == 0
    path = Path(out.strip())
    assert path.is_file() and path.read_bytes() == (DESIGNS_DIR / "cmg_rotor.toml").read_bytes()


def test_python_dash_m_runs_the_cli():
    res = subprocess.run([sys.executable, "-m", "adaptive_of", "designs"], capture_output=True, text=True, check=False)
    assert res.returncode == 0 and "cmg_rotor" in res.stdout


def test_invalid_spec_is_one_line_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[plant]\nclass = "scalar"\nf = "x1 ^ 2"\n')
    res = subprocess.run(
        [sys.executable, "-m", "adaptive_of", "derive", str(bad)], capture_output=True, text=True, check=False
    )
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert str(bad) in lines[0] and "unknowns: missing key" in lines[0]


def test_unknown_design_exit_2(cli):
    rc, out, err = cli("derive", "no_such_design")
    assert rc == 2 and out == "" and "unknown design 'no_such_design'" in err


def test_report_into_missing_folder_writes_nothing(cli, tmp_path):
    target = tmp_path / "nofolder" / "r.md"
    rc, out, err = cli("derive", "scalar_stabilization", "--report", str(target))
    assert rc == 2 and "no folder" in err and out == ""
    assert not target.parent.exists()


def test_report_is_written_only_when_complete(cli, tmp_path):
    target = tmp_path / "r.md"
    rc, _, _ = cli("derive", "scalar_stabilization", "--report", str(target))
    assert rc == 0 and target.read_text().endswith("\n")
    assert [p.name for p in tmp_path.iterdir()] == ["r.md"]  # no temporary left behind
