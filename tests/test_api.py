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
    from adaptive_of.experiments import benchmarks as bench_module

    assert aof.bench is bench_module.bench
    monkeypatch.setattr(bench_module, "bench", lambda progress=True: {"stub": 1})
    monkeypatch.setattr(bench_module, "table", lambda r: "table\n")
    rc, out, err = cli("bench")
    assert rc == 0 and out == "table\n", err


def _examples(obj: object) -> str:
    """The Examples section of a numpydoc docstring ('' when it has none)."""
    import inspect

    doc = inspect.getdoc(obj) or ""
    m = re.search(r"^Examples\n-{8,}\n(.*?)(?=^\S[^\n]*\n-{3,}\n|\Z)", doc, re.S | re.M)
    return m.group(1) if m else ""


def test_every_public_name_has_an_examples_section_that_runs_under_doctest():
    """Each exported function and class shows its use; the examples run (a costly call says ``+SKIP``)."""
    import doctest

    missing, failed = [], []
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    parser = doctest.DocTestParser()
    for name in aof.__all__:
        obj = getattr(aof, name)
        if not callable(obj):
            continue  # __version__
        text = _examples(obj)
        if ">>>" not in text:
            missing.append(name)
            continue
        test = parser.get_doctest(text, {"aof": aof}, f"aof.{name}", None, 0)
        runner.run(test, out=lambda s: failed.append(s))
    assert missing == [], f"no Examples section with >>> in: {missing}"
    assert failed == [], "\n".join(failed)


def test_the_examples_check_sees_a_failing_example():
    import doctest

    def f():
        """Do nothing.

        Examples
        --------
        >>> 1 + 1
        3
        """

    test = doctest.DocTestParser().get_doctest(_examples(f), {}, "f", None, 0)
    assert doctest.DocTestRunner().run(test, out=lambda s: None).failed == 1
