"""Hostile input and faulty machines (issue 28): no code executed, nothing written outside --out, no exit 3.

Each test here failed on the main of the issue (a path injected C into the generated banner, a
control character made the FMU's XML ill-formed, ...) and shows the fix by the tool's own
outcome: the files written, the exit code, the one line on stderr.
"""

from __future__ import annotations

import re
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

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
