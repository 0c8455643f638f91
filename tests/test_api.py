"""The public API: the README's example runs as written, exports are documented, the backend is untouched."""

import re
from pathlib import Path

import adaptive_of as aof

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_python_api_example_runs():
    text = README.read_text()
    section = text[text.index("## Python API") :]
    block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(block, "README.md (Python API)", "exec"), namespace)  # the documentation's own code
    assert namespace["d"].passed and namespace["t"]["t"][-1] == 5.0
    assert set(namespace["figures"]) >= {"states.png", "estimates.png"}


def test_every_public_name_is_exported_and_documented():
    assert len(aof.__all__) >= 20
    for name in aof.__all__:
        obj = getattr(aof, name)
        if callable(obj) and not isinstance(obj, type(aof)):
            assert obj.__doc__ and obj.__doc__.strip(), name


def test_the_api_functions_are_functions_not_modules():
    for name in ("simulate", "compare", "bench", "derive", "generate_c"):
        assert callable(getattr(aof, name)), name


def test_derivation_shows_itself():
    d = aof.derive("scalar_stabilization")
    assert d.passed and "5 checks passed" in repr(d)
    assert "$$" in d._repr_markdown_()


def test_the_cli_runs_the_library_function_behind_bench(cli, monkeypatch):
    """aof.bench is a function of the benchmarks module, which the CLI calls (no module shares its name)."""
    from adaptive_of.studies import benchmarks as bench_module

    assert aof.bench is bench_module.bench
    monkeypatch.setattr(bench_module, "bench", lambda progress=True: {"stub": 1})
    monkeypatch.setattr(bench_module, "table", lambda r: "table\n")
    rc, out, err = cli("bench")
    assert rc == 0 and out == "table\n", err
