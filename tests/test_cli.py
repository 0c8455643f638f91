"""The command line: designs listing, exit codes, one-line errors, atomic report output."""

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from adaptive_of.spec.reader import DESIGNS_DIR, builtin_names

from .conftest import BUILTINS


def test_designs_lists_the_builtins(cli):
    rc, out, _ = cli("designs")
    assert rc == 0
    # every spec shipped in the package's designs folder (conftest's BUILTINS predates pendulum)
    shipped = sorted(path.stem for path in DESIGNS_DIR.glob("*.toml"))
    assert set(BUILTINS) <= set(shipped)
    assert [line.split()[0] for line in out.splitlines()] == shipped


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


# --- defects a new user meets (issue #10 item 6): exit 2, one line, nothing written ------------------


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize(
    "args",
    [
        ("simulate", "scalar_stabilization", "--t-end", "1"),
        ("codegen", "pendulum"),
        ("run", "scalar_stabilization", "--t-end", "1"),
    ],
)
def test_out_naming_a_file_is_refused(cli, tmp_path, args):
    existing = tmp_path / "results"
    existing.write_text("keep me\n")
    rc, out, err = cli(*args, "--out", str(existing))
    assert rc == 4 and out == ""  # the machine's: a file where a folder is asked (issue 28's exit codes)
    line = _one_line(err)
    assert str(existing) in line and "file" in line
    assert existing.read_text() == "keep me\n" and _tree(tmp_path) == ["results"]


def test_report_naming_a_folder_is_refused(cli, tmp_path):
    folder = tmp_path / "reports"
    folder.mkdir()
    rc, out, err = cli("derive", "scalar_stabilization", "--report", str(folder))
    assert rc == 2 and out == ""
    assert "folder" in _one_line(err)
    assert _tree(tmp_path) == ["reports"]


def test_t_end_shorter_than_a_step_is_refused(cli, tmp_path):
    out_dir = tmp_path / "sim"
    rc, out, err = cli("simulate", "scalar_stabilization", "--out", str(out_dir), "--t-end", "1e-9")
    assert rc == 2 and out == ""
    assert "t-end" in _one_line(err)
    assert not out_dir.exists()


def test_spec_name_must_be_an_identifier(cli, make_spec, tmp_path):
    # the name becomes C identifiers and folder names: "my-rotor" cannot be either
    path = make_spec("cmg_rotor", replace={'name = "cmg_rotor"': 'name = "my-rotor"'})
    rc, out, err = cli("derive", path, "--report", str(tmp_path / "r.md"))
    assert rc == 2 and out == ""
    line = _one_line(err)
    assert "name" in line and "my-rotor" in line
    assert not (tmp_path / "r.md").exists()


def test_misspelled_key_names_the_likely_one(cli, make_spec):
    path = make_spec("cmg_rotor", replace={"alpha = 1.0": "alfa = 1.0"})
    rc, out, err = cli("derive", path)
    assert rc == 2 and out == ""
    line = _one_line(err)
    assert "design.alfa: unknown key" in line and "did you mean 'alpha'" in line


def test_folder_given_as_spec_says_so(cli, tmp_path):
    rc, out, err = cli("derive", str(tmp_path))
    assert rc == 2 and out == ""
    line = _one_line(err)
    assert str(tmp_path) in line and "folder" in line


def test_report_of_an_invalid_spec_writes_nothing(cli, make_spec, tmp_path):
    # eta < alpha violates the report's condition eta > alpha > 0 (eq 4.24)
    path = make_spec("cmg_rotor", replace={"eta = 9.0": "eta = 0.5"})
    report = tmp_path / "derivation.md"
    rc, _, err = cli("derive", path, "--report", str(report))
    assert rc == 2
    _one_line(err)
    assert not report.exists() and not [p for p in tmp_path.iterdir() if p.suffix != ".toml"]


def test_codegen_check_names_missing_and_stale_files(cli, tmp_path):
    out_dir = tmp_path / "gen"
    rc, _, _ = cli("codegen", "pendulum", "--out", str(out_dir))
    assert rc == 0
    files = sorted(p for p in out_dir.rglob("*") if p.is_file())
    assert len(files) >= 2
    missing, stale = files[0], files[-1]
    missing.unlink()
    stale.write_text(stale.read_text() + "/* edited */\n")
    rc, out, err = cli("codegen", "pendulum", "--out", str(out_dir), "--check")
    assert rc == 1 and out == ""
    line = _one_line(err)
    assert f"{missing} (missing)" in line and f"{stale} (stale)" in line
    untouched = [p for p in files if p not in (missing, stale)]
    assert all(str(p) not in line for p in untouched)


def test_designs_into_a_closed_pipe_ends_quietly():
    exe = Path(sys.executable).parent / "adaptive-of"
    res = subprocess.run(["sh", "-c", f"'{exe}' designs | head -1"], capture_output=True, text=True, check=False)
    assert res.returncode == 0
    assert res.stderr == ""
    assert len(res.stdout.splitlines()) == 1 and res.stdout.split()[0] == builtin_names()[0]


def test_run_without_target_has_one_layout(cli, tmp_path):
    out_dir = tmp_path / "out"
    rc, out, err = cli("run", "scalar_stabilization", "--out", str(out_dir))  # 20 s: the claims need it
    assert rc == 0, err
    assert "generated/" not in out and "wrote" in out
    assert not (out_dir / "generated").exists()
    assert (out_dir / "derivation.md").is_file() and (out_dir / "derivation.json").is_file()
    sim = out_dir / "simulation" / "continuous"
    assert sim.is_dir() and (sim / "trajectory.csv").is_file()


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _modes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): stat.S_IMODE(p.stat().st_mode) for p in [root, *root.rglob("*")]}


def test_outputs_follow_the_umask(cli, tmp_path, umask_022):
    out_dir = tmp_path / "sim"
    rc, _, err = cli("simulate", "scalar_stabilization", "--out", str(out_dir))
    assert rc == 0, err
    modes = _modes(out_dir)
    assert len(modes) > 2
    for name, mode in modes.items():
        expected = 0o755 if (out_dir / name).is_dir() else 0o644
        assert mode == expected, (name, oct(mode))
    report = tmp_path / "derivation.md"
    rc, _, err = cli("derive", "scalar_stabilization", "--report", str(report))
    assert rc == 0, err
    assert stat.S_IMODE(report.stat().st_mode) == 0o644


def test_version_prints_the_version(cli):
    from adaptive_of import __version__

    rc, out, _ = cli("--version")
    assert rc == 0 and out.strip() == f"adaptive-of {__version__}"


@pytest.mark.parametrize("argv", [["--version"], ["designs"], ["designs", "--path", "pendulum"], ["--help"]])
def test_commands_that_need_no_math_import_neither_casadi_nor_sympy(argv):
    code = (
        "import sys\nfrom adaptive_of.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        "print('casadi' in sys.modules, 'sympy' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip().splitlines()[-1] == "False False", res.stdout


# --- the command table: the parser, the dispatch, the docs' CLI page and the README agree with it

ROOT = Path(__file__).resolve().parents[1]


def _aof_cli_ext():
    import importlib.util

    spec = importlib.util.spec_from_file_location("aof_cli", ROOT / "docs" / "_ext" / "aof_cli.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _options(text: str) -> set[str]:
    import re

    return set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", text)) - {"--help"}


def test_the_docs_cli_page_is_generated_from_the_command_table():
    ext = _aof_cli_ext()
    text = ext.PAGE.read_text()
    assert ext.with_reference(text) == text, "docs/guide/cli.md is stale: python docs/_ext/aof_cli.py"
    stale = text.replace("[--subsystem]", "")  # a synopsis edited by hand no longer agrees
    assert ext.with_reference(stale) != stale


def test_help_and_the_docs_synopsis_agree_for_every_command():
    import re

    from adaptive_of import cli

    subparsers = next(a for a in cli.parser()._actions if a.dest == "command").choices
    assert list(subparsers) == [c.name for c in cli.COMMANDS]
    page = (ROOT / "docs" / "guide" / "cli.md").read_text()
    for command in cli.COMMANDS:
        line = cli.synopsis(command)
        assert line in page, line
        helptext = subparsers[command.name].format_help()
        listed = set(re.findall(r"^  (?:-\w, )?(--[a-z][a-z0-9-]*)", helptext, re.M)) - {"--help"}
        assert listed == _options(line), command.name
        assert command.help in helptext


def test_the_readme_names_every_command_and_only_options_they_have():
    import re

    from adaptive_of import cli

    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("### Command line") :].split("\n#", 1)[0]
    assert re.findall(r"`([a-z-]+)`", section.split(":", 1)[0]) == [c.name for c in cli.COMMANDS]
    table = {c.name: _options(cli.synopsis(c)) for c in cli.COMMANDS}
    for source in [readme, *(p.read_text() for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)]:
        for name, rest in re.findall(r"`adaptive-of ([a-z][a-z-]*)([^`]*)`", source):
            assert name in table, name
            assert _options(rest) <= table[name], (name, _options(rest) - table[name])


def test_a_command_is_one_entry_in_the_table(monkeypatch, capsys):
    from adaptive_of import cli

    def args(p):
        p.add_argument("design", metavar="NAME|PATH")
        p.add_argument("--twice", action="store_true", help="say it twice")

    def run(a):
        print(a.design * (2 if a.twice else 1))
        return cli.EXIT_OK

    extra = cli.Command("echo", "say the design's name", args, run, "print", (cli.EXIT_OK,), "guide/cli")
    monkeypatch.setattr(cli, "COMMANDS", (*cli.COMMANDS, extra))
    assert cli.main(["echo", "ab", "--twice"]) == 0 and capsys.readouterr().out == "abab\n"
    assert "adaptive-of echo NAME|PATH [--twice]" in cli.reference()
    assert "| `echo` | say the design's name |" in cli.reference()
