"""Every data file in the source tree ships in the package (a non-editable install has only those)."""

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "adaptive_of"


def _patterns() -> dict[str, list[str]]:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return data["tool"]["setuptools"]["package-data"]


def _matches(relative: str, pattern: str) -> bool:
    """Glob as setuptools does: '*' and '?' stay within a folder, '**/' is zero or more folders."""
    regex = ""
    i = 0
    while i < len(pattern):
        if pattern.startswith("**/", i):
            regex, i = regex + "(?:[^/]+/)*", i + 3
        elif pattern[i] == "*":
            regex, i = regex + "[^/]*", i + 1
        elif pattern[i] == "?":
            regex, i = regex + "[^/]", i + 1
        else:
            regex, i = regex + re.escape(pattern[i]), i + 1
    return re.fullmatch(regex, relative) is not None


def test_every_data_file_matches_a_package_data_pattern():
    patterns = _patterns()
    missing = []
    for path in sorted(PACKAGE.rglob("*")):
        if not path.is_file() or path.suffix in {".py", ".pyc"} or "__pycache__" in path.parts:
            continue
        rel_pkg = path.relative_to(ROOT)
        owners = [
            (pkg, globs)
            for pkg, globs in patterns.items()
            if rel_pkg.parts[: len(pkg.split("."))] == tuple(pkg.split("."))
        ]
        shipped = False
        for pkg, globs in owners:
            inner = "/".join(rel_pkg.parts[len(pkg.split(".")) :])
            if any(_matches(inner, g) for g in globs):
                shipped = True
        if not shipped:
            missing.append(str(rel_pkg))
    assert not missing, f"not in [tool.setuptools.package-data]: {missing}"


def test_the_check_sees_a_file_outside_every_pattern():
    patterns = _patterns()
    inner = "templates_elsewhere/new.tmpl"
    assert not any(_matches(inner, g) for g in patterns["adaptive_of.codegen"])
    # the glob of the release that failed CI: a template folder one level down was left out
    assert not _matches("templates/fixed/law.c.tmpl", "templates/*.tmpl")
    assert _matches("templates/law.c.tmpl", "templates/**/*")
    assert _matches("templates/fixed/law.c.tmpl", "templates/**/*")
