"""The documentation's sources: a short README, an API page with every public name, clean notebooks.

The docs themselves are built (notebooks executed, warnings as errors) by ``.ci/run``, not here.
"""

import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest

import adaptive_of as aof
from adaptive_of.sim.plotkit import png_bytes

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NOTEBOOKS = sorted(p for p in DOCS.rglob("*.ipynb") if not {"_build", ".ipynb_checkpoints"} & set(p.parts))


def api_names() -> list[str]:
    """The names the API page documents: the arguments of its ``aof-api`` directives."""
    text = (DOCS / "api.rst").read_text()
    return [name for line in re.findall(r"^\.\. aof-api::(.*)$", text, re.M) for name in line.split()]


def test_the_readme_is_at_most_300_lines():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300


def test_the_api_page_documents_every_public_name_once():
    names = api_names()
    assert sorted(set(names)) == sorted(aof.__all__), set(aof.__all__) ^ set(names)
    assert len(names) == len(set(names)), [n for n in names if names.count(n) > 1]


def test_the_api_page_refers_to_public_names_only():
    text = (DOCS / "api.rst").read_text()
    assert not re.search(r"adaptive_of\.[a-z_]+\.", text)  # no adaptive_of.<module>.<name>


def test_there_are_notebooks():
    assert {p.name for p in NOTEBOOKS} >= {"pendulum.ipynb", "equations.ipynb", "montecarlo.ipynb", "mcu.ipynb"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebooks_are_valid_and_have_no_stored_outputs(path):
    nb = json.loads(path.read_text())
    assert nb["nbformat"] == 4 and isinstance(nb["cells"], list) and nb["cells"]
    assert nb["metadata"]["kernelspec"]["language"] == "python"
    for cell in nb["cells"]:
        assert cell["cell_type"] in {"code", "markdown", "raw"}
        assert isinstance(cell["source"], str | list)
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None, (path.name, cell["source"][:80])


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebooks_use_the_public_api(path):
    """``from adaptive_of.<module> import`` only with a ``# internal:`` note, for the package move."""
    for cell in json.loads(path.read_text())["cells"]:
        source = "".join(cell["source"])
        for line in source.splitlines():
            if re.search(r"(from|import)\s+adaptive_of\.\w+", line):
                assert "# internal:" in line, (path.name, line)


# docs/check_offline.py --render: pages opened in headless Chromium, every image shown, or the check fails
CHECK = Path(__file__).resolve().parents[1] / "docs" / "check_offline.py"


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed (.ci/run does)")
def test_a_page_renders_with_its_images_and_a_broken_one_fails(tmp_path, capsys):
    from matplotlib.figure import Figure

    spec = importlib.util.spec_from_file_location("check_offline", CHECK)
    check = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(check)
    fig = Figure(figsize=(2, 1))
    fig.subplots().plot([0, 1], [0, 1])
    (tmp_path / "figure.png").write_bytes(png_bytes(fig, dpi=50))
    (tmp_path / "good.html").write_text('<html><body><img src="figure.png"></body></html>')
    (tmp_path / "bad.html").write_text('<html><body><img src="figure.png"><img src="missing.png"></body></html>')
    assert check.main(["check_offline", str(tmp_path), "--render", "good.html"]) == 0
    out = capsys.readouterr().out
    assert "rendered good.html: 1 of 1 images shown" in out
    assert (tmp_path / "_render" / "good.html.png").read_bytes().startswith(b"\x89PNG")
    assert check.main(["check_offline", str(tmp_path), "--render", "bad.html"]) == 1
    assert "bad.html: <img> missing.png did not load" in capsys.readouterr().out


def _check_offline():
    spec = importlib.util.spec_from_file_location("check_offline", CHECK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_home_check_wants_the_install_line_the_example_its_verdicts_and_its_figure(tmp_path):
    check = _check_offline()
    whole = ("<pre>python3 -m venv .venv &amp;&amp; .venv/bin/pip install .</pre>"
             "<pre><span>import</span> <span>adaptive_of</span> <span>as</span> aof</pre>"
             "<pre>realizable: passed, constraints: passed</pre><img src='_images/modes.png'>")  # fmt: skip
    (tmp_path / "index.html").write_text(f"<html><body>{whole}</body></html>")
    assert check.home(tmp_path) == []
    for part, what in [("pip install", "install line"), ("import</span>", "example"), ("passed", "verdicts"),
                       ("_images/", "figure")]:  # fmt: skip
        (tmp_path / "index.html").write_text(f"<html><body>{whole.replace(part, 'x')}</body></html>")
        assert [what in line for line in check.home(tmp_path)] == [True], part


def test_the_changelog_and_the_citation_are_pages_and_the_citation_file_is_valid():
    # the CFF is YAML: its keys are checked line by line (no YAML parser in the dependencies)
    index = (DOCS / "index.md").read_text()
    for page in ("changelog", "citation"):
        assert re.search(rf"^{page}$", index, re.M), page
        assert (DOCS / f"{page}.md").is_file()
    cff = (ROOT / "CITATION.cff").read_text()
    for key in ("cff-version:", "message:", "title:", "authors:", "preferred-citation:"):
        assert re.search(rf"^{key}", cff, re.M), key
    assert f'version: "{aof.__version__}"' in cff
    assert (ROOT / "CHANGELOG.md").read_text().startswith("# Changelog")
