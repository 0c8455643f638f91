"""MISRA C:2012 (cppcheck's misra addon) on the generated files: every remaining rule has a written deviation."""

import json
import shutil
from pathlib import Path

import pytest

from adaptive_of.codegen import misra
from adaptive_of.codegen.misra import MisraToolError, check_files, load_deviations
from adaptive_of.verify.misra import misra_report

REPO = Path(__file__).resolve().parents[2]
GEN = REPO / "generated"
needs_cppcheck = pytest.mark.skipif(
    shutil.which("cppcheck") is None, reason="cppcheck is not installed (.ci/run installs it)"
)


def _controller(real: str) -> dict[str, str]:
    folder = GEN / f"cmg_rotor_{real}"
    return {f"{folder.name}/{n}": (folder / n).read_text() for n in ("cmg_rotor.c", "cmg_rotor.h", "cmg_rotor_law.c",
                                                                     "cmg_rotor_law.h")}  # fmt: skip


@pytest.fixture(scope="module")
def committed():
    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck is not installed (.ci/run installs it)")
    return check_files({**_controller("double"), **_controller("float")})


def test_every_rule_the_committed_files_keep_has_a_written_deviation(committed):
    assert committed.files == ("cmg_rotor_double/cmg_rotor.c", "cmg_rotor_double/cmg_rotor_law.c",
                               "cmg_rotor_float/cmg_rotor.c", "cmg_rotor_float/cmg_rotor_law.c")  # fmt: skip
    assert committed.passed and committed.undeviated == (), committed.text()
    assert set(committed.counts) == set(committed.deviations)
    assert sum(committed.counts.values()) == len(committed.findings)
    # each finding points at a line of the file it names
    for f in committed.findings:
        lines = (GEN / f.file).read_text().splitlines()
        assert 1 <= f.line <= len(lines), f
    table = load_deviations()
    for rule in committed.counts:
        assert table[rule].reason and table[rule].category in ("Mandatory", "Required", "Advisory")


@needs_cppcheck
def test_a_new_rule_without_a_deviation_fails_the_report():
    """Standard I/O in the controller (rule 21.6): the report names the rule and does not pass."""
    files = _controller("float")
    name = "cmg_rotor_float/cmg_rotor.c"
    files[name] = files[name].replace("#include <math.h>\n", "#include <math.h>\n#include <stdio.h>\n", 1)
    report = check_files(files)
    assert not report.passed and "21.6" in report.undeviated and "21.6" in report.counts
    assert any(f.rule == "21.6" and f.file == name for f in report.findings)
    assert "NO DEVIATION" in report.text() and "21.6" in report.text()


def test_the_deviations_table_refuses_an_entry_without_a_reason(tmp_path):
    bad = tmp_path / "d.toml"
    bad.write_text('[rules."2.5"]\ncategory = "Advisory"\nsummary = "s"\nwhere = "w"\n')
    with pytest.raises(ValueError, match="2.5"):
        load_deviations(bad)
    bad.write_text('[rules."2.5"]\ncategory = "Sometimes"\nsummary = "s"\nwhere = "w"\nreason = "r"\n')
    with pytest.raises(ValueError, match="2.5"):
        load_deviations(bad)


def test_without_cppcheck_the_report_says_how_to_install_it(monkeypatch):
    monkeypatch.setattr(misra.shutil, "which", lambda _: None)
    with pytest.raises(MisraToolError, match="apt-get install -y cppcheck"):
        check_files(_controller("float"))


@needs_cppcheck
def test_the_cli_reports_json_and_exits_1_for_a_rule_without_deviation(cli, tmp_path, monkeypatch):
    rc, out, err = cli("misra", "cmg_rotor", "--real", "float", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["standard"] == "MISRA C:2012" and d["undeviated"] == [] and d["files"] == [
        "cmg_rotor_float/cmg_rotor.c", "cmg_rotor_float/cmg_rotor_law.c"]  # fmt: skip
    assert all(r["deviation"] for r in d["rules"].values()) and d["total"] == len(d["findings"])
    empty = tmp_path / "none.toml"
    empty.write_text("# no deviation at all\n")
    monkeypatch.setattr(misra, "DEVIATIONS", empty)
    rc, out, err = cli("misra", "cmg_rotor", "--real", "float")
    assert rc == 1 and "without a written deviation" in err and "NO DEVIATION" in out
    assert all(f"rule {r}" in out for r in d["rules"])


@needs_cppcheck
def test_the_report_counts_each_precision_before_and_after_codegen_s_fixes():
    # both precisions, each its own count, and the count before codegen's MISRA fixes (the law file as
    # CasADi writes it, beside the same step): on main before this test, one total for both and no before
    report = misra_report("cmg_rotor")
    d = report.as_dict()
    per = d["precisions"]
    assert set(per) == {"cmg_rotor_double", "cmg_rotor_float"}
    assert sum(p["total"] for p in per.values()) == d["total"] == len(d["findings"])
    removed = ("11.9", "15.5", "8.4")  # the rules codegen's rewrites remove (docs/guide/misra.md)
    for folder, p in per.items():
        assert p["total"] == sum(p["rules"].values()) and p["files"] == [
            f"{folder}/cmg_rotor.c",
            f"{folder}/cmg_rotor_law.c",
        ]
        assert p["before_total"] == sum(p["before_rules"].values()) > 10 * p["total"], p
        assert all(p["before_rules"].get(r, 0) > 0 and r not in p["rules"] for r in removed), p
    assert d["before"]["total"] == sum(p["before_total"] for p in per.values())
    # the step file is the same before and after: its findings are too
    step = sorted((f.file, f.line, f.rule) for f in report.findings if f.file.endswith("/cmg_rotor.c"))
    assert step == sorted((f.file, f.line, f.rule) for f in report.before.findings if f.file.endswith("/cmg_rotor.c"))
    text = report.text()  # what `adaptive-of misra` prints: one line per precision, before -> after
    for folder, p in per.items():
        assert f"{folder} (cmg_rotor.c, cmg_rotor_law.c): {p['before_total']} -> {p['total']} findings" in text, text
