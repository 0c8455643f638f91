"""The public API: the README's example runs as written, exports are documented, the backend is untouched."""

import re
import types
from pathlib import Path

import pytest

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
    asked = []
    stub = types.SimpleNamespace(as_dict=lambda: {"s": 1}, _repr_markdown_=lambda: "| s | 1 |")
    parts = bench_module.parts_of  # the real check of --only's parts, before the (stubbed) measurements
    monkeypatch.setattr(bench_module, "bench", lambda progress=True, only=None: asked.append(parts(only)) or stub)
    monkeypatch.setattr(bench_module, "table", lambda r: "table\n")
    rc, out, err = cli("bench")
    assert rc == 0 and out == "table\n" and asked == [tuple(bench_module.PARTS)], err
    monkeypatch.setattr(bench_module, "table", lambda r: pytest.fail("a part's result is no README table"))
    rc, out, err = cli("bench", "--only", "mcu", "--only", "alternatives", "--json")  # the step too: measured first
    assert rc == 0 and asked[-1] == ("step", "alternatives", "mcu"), err
    rc, out, err = cli("bench", "--help")
    assert all(part in " ".join(out.split()) for part in bench_module.PARTS), out  # the help names every part
    rc, out, err = cli("bench", "--only", "nope")
    assert rc == 2 and "nope" in err and "step" in err and len(err.strip().splitlines()) == 1


def _examples(obj: object) -> str:
    """The Examples section of a numpydoc docstring ('' when it has none)."""
    import inspect

    doc = inspect.getdoc(obj) or ""
    m = re.search(r"^Examples\n-{8,}\n(.*?)(?=^\S[^\n]*\n-{3,}\n|\Z)", doc, re.S | re.M)
    return m.group(1) if m else ""


#: what a name's example needs beyond the package's own dependencies: programs on PATH, modules importable
_NEEDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "prove_c": (("frama-c",), ()),
    "misra_report": (("cppcheck",), ()),
    "run_mcu": (("arm-none-eabi-gcc", "qemu-system-arm"), ()),
    "export_fmu": ((), ("fmpy",)),
    "to_control": ((), ("control",)),
    "ControlSystems": ((), ("control",)),
}
_CALLABLE = [name for name in aof.__all__ if name != "__version__"]  # by name: collecting imports nothing
#: an example that does not run here, and why (none now: bench's measures one part, ``only=("step",)``)
_NOT_RUN: dict[str, str] = {}


def test_every_public_name_has_an_examples_section_and_none_is_skipped():
    """Each exported function and class shows its use, and no example opts out of the doctest run."""
    missing = [name for name in _CALLABLE if ">>>" not in _examples(getattr(aof, name))]
    skipped = [name for name in _CALLABLE if "+SKIP" in _examples(getattr(aof, name))]
    assert missing == [], f"no Examples section with >>> in: {missing}"
    assert skipped == sorted(_NOT_RUN, key=_CALLABLE.index), f"examples that do not run: {skipped}"


@pytest.mark.parametrize("name", _CALLABLE)
def test_the_examples_run_under_doctest(name, tmp_path, monkeypatch):
    """Each public name's example runs and prints what it shows (a missing tool skips it, naming the tool)."""
    import doctest
    import importlib.util
    import shutil

    if name in _NOT_RUN:
        pytest.skip(f"aof.{name}'s example: {_NOT_RUN[name]}")
    programs, modules = _NEEDS.get(name, ((), ()))
    absent = [p for p in programs if shutil.which(p) is None]
    absent += [m for m in modules if importlib.util.find_spec(m) is None]
    if absent:
        pytest.skip(f"aof.{name}'s example needs {', '.join(absent)}")
    monkeypatch.chdir(tmp_path)  # an example that writes a file writes it here
    failed: list[str] = []
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    test = doctest.DocTestParser().get_doctest(_examples(getattr(aof, name)), {"aof": aof}, f"aof.{name}", None, 0)
    runner.run(test, out=failed.append)
    assert failed == [], "\n".join(failed)


#: an interface example that does not run here, and why (the same as :data:`_NOT_RUN`'s)
_NOT_RUN_INTERFACE: dict[str, str] = {}


def test_the_interface_examples_run_under_doctest(tmp_path, monkeypatch):
    """The examples on the sub-packages' interface names (``adaptive_of.X.__all__``, aof's own aside) run too."""
    import doctest
    import importlib

    from .test_architecture import LAYERS

    monkeypatch.chdir(tmp_path)
    public = {id(getattr(aof, name)) for name in _CALLABLE}
    ran, skipped, failed = [], [], []
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for layer in LAYERS:
        package = importlib.import_module(f"adaptive_of.{layer}")
        for name in package.__all__:
            obj = getattr(package, name)
            text = _examples(obj) if callable(obj) and id(obj) not in public else ""
            if ">>>" not in text:
                continue
            key = f"{layer}.{name}"
            if "+SKIP" in text:
                skipped.append(key)
                continue
            globs = {**vars(importlib.import_module(obj.__module__)), "aof": aof}  # as a module's doctest sees it
            test = doctest.DocTestParser().get_doctest(text, globs, f"adaptive_of.{key}", None, 0)
            runner.run(test, out=failed.append)
            ran.append(key)
    assert skipped == sorted(_NOT_RUN_INTERFACE), f"examples that do not run: {skipped}"
    assert len(ran) >= 5 and failed == [], "\n".join(failed)
