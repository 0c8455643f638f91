"""The package's layout as a contract: layers, no cycles, no private or upward imports, plugins known by name only."""

from __future__ import annotations

import ast
import pkgutil
import re
from pathlib import Path

import pytest

import adaptive_of as aof

PACKAGE = Path(aof.__file__).parent
#: Sub-packages, bottom to top: a module may import its own layer or a lower one.
LAYERS = ("core", "spec", "design", "proof", "plants", "codegen", "sim", "interop", "output", "pipeline", "verify",
          "experiments")  # fmt: skip
TOP = ("__init__", "__main__", "cli")  # the library's face and the command line, above every layer


def _modules(root: Path = PACKAGE) -> dict[str, Path]:
    out = {}
    for f in root.rglob("*.py"):
        rel = f.relative_to(root.parent).with_suffix("").parts
        out[".".join(rel[:-1] if rel[-1] == "__init__" else rel)] = f
    return out


def _imports(module: str, path: Path, known: dict[str, Path]) -> list[tuple[str, list[str], int]]:
    """(imported module, names, line) of every import statement in the file, function-level ones too."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if not base.startswith("adaptive_of"):
                continue
            offered = _interface(base, known)
            for alias in node.names:
                if f"{base}.{alias.name}" in known:
                    target = f"{base}.{alias.name}"
                elif alias.name in offered:  # a name of a package's interface: the module that defines it
                    target = offered[alias.name]
                else:
                    target = base
                out.append((target, [alias.name], node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.startswith("adaptive_of")]
    return out


def _interface(package: str, known: dict[str, Path]) -> dict[str, str]:
    """A sub-package's interface: each name of its ``__all__`` and the module that defines it (read, not imported).

    From ``__init__.py``: its ``_LAZY`` table (``name: "module"``, ``"=module"`` for a module offered as a name,
    ``"module:attr"`` for a name offered apart) and its own ``from .module import name`` lines; a name defined in
    ``__init__.py`` itself maps to the package."""
    path = known.get(package)
    if path is None or path.name != "__init__.py" or _package(package) != package:
        return {}
    tree = ast.parse(path.read_text())
    out: dict[str, str] = {}
    declared: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            for a in node.names:
                out[a.asname or a.name] = f"{package}.{node.module}" if node.module else package
        elif isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            if node.targets[0].id == "_LAZY":
                for name, where in ast.literal_eval(node.value).items():
                    out[name] = f"{package}.{where.lstrip('=').partition(':')[0]}"
            elif node.targets[0].id == "__all__":
                declared = list(ast.literal_eval(node.value))
    return {name: out.get(name, package) for name in declared}


def _graph(known: dict[str, Path]) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in known}
    for m, path in known.items():
        for target, _, _ in _imports(m, path, known):
            while target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            own_child = path.name == "__init__.py" and target.startswith(m + ".")
            if target in known and target != m and not own_child:
                graph[m].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected set of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in TOP:
        return len(LAYERS)
    return LAYERS.index(parts[1])


def test_no_import_cycle_counting_function_level_imports():
    assert _cycles(_graph(_modules())) == []


def test_the_cycle_check_can_fail(tmp_path):
    pkg = tmp_path / "adaptive_of"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("")
    (pkg / "a" / "x.py").write_text("def f():\n    from .y import g\n")
    (pkg / "a" / "y.py").write_text("from . import x\n")
    assert _cycles(_graph(_modules(pkg))) == [["adaptive_of.a.x", "adaptive_of.a.y"]]


def _upward(known: dict[str, Path]) -> list[str]:
    """Every import of a module of a later layer (``LAYERS``) than the importer's."""
    upward = []
    for m, path in known.items():
        for target, _, line in _imports(m, path, known):
            if target != "adaptive_of" and _layer(target) > _layer(m):
                upward.append(f"{m}:{line} imports {target}")
    return upward


def test_every_module_is_in_a_layer_and_imports_no_layer_above_it():
    known = _modules()
    assert {m.split(".")[1] for m in known if m.count(".") >= 1} <= set(LAYERS) | set(TOP) | {"designs"}
    assert _upward(known) == []


def test_the_layer_check_fails_on_a_planted_upward_import(tmp_path):
    """verify sits below experiments: a campaign may replay on the MCU, a certificate may not run a campaign."""
    pkg = tmp_path / "adaptive_of"
    for sub in ("verify", "experiments"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "experiments" / "runs.py").write_text("def f():\n    from ..verify import proof\n")
    (pkg / "verify" / "proof.py").write_text("def g():\n    from ..experiments import runs\n")
    assert _upward(_modules(pkg)) == ["adaptive_of.verify.proof:2 imports adaptive_of.experiments.runs"]


def test_no_module_imports_a_private_name_of_another_package():
    known = _modules()
    private = []
    for m, path in known.items():
        for target, names, line in _imports(m, path, known):
            other = target.split(".")[:2] != m.split(".")[:2]
            hidden = [n for n in names if n.startswith("_") and n != "__version__"]
            if other and (hidden or any(p.startswith("_") and p != "__init__" for p in target.split(".")[1:])):
                private.append(f"{path.relative_to(PACKAGE)}:{line} {target} {hidden}")
    assert private == []


def _class_words() -> set[str]:
    """What names a plant class: class names, shipped designs, baseline identifiers, class-specific symbols."""
    words = set(aof.plants.names())
    words |= {p.stem for p in (PACKAGE / "designs").glob("*.toml")}
    for name in aof.plants.names():
        cls = aof.plants.get(name)
        for design in ("cmg_rotor",):  # the class with baselines: their identifiers and titles
            spec = aof.load_spec(design)
            if spec.plant_class == name:
                words |= set(cls.baselines(aof.derive(spec).design))
    return words | {"theta_tilde", "phi_tilde", "W_tilde", "phi_hat"}


def test_no_module_outside_plants_names_a_plant_class_or_its_symbols():
    words = _class_words()
    found = []
    for m, path in _modules().items():
        if m.startswith("adaptive_of.plants"):
            continue
        tree = ast.parse(path.read_text())
        docstrings = _docstrings(tree) | _interface_strings(tree)
        for node in ast.walk(tree):
            texts = []
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                texts = [node.value]
            elif isinstance(node, ast.Name):
                texts = [node.id]
            elif isinstance(node, ast.Attribute):
                texts = [node.attr]
            for text in texts:
                if isinstance(node, ast.Constant) and id(node) in docstrings:
                    continue
                hits = sorted(w for w in words if _names(text, w))
                if hits:
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {hits}")
    assert found == []


def _names(text: str, word: str) -> bool:
    """Does ``text`` name ``word``: as a whole identifier, or (for a compound name with ``_``) anywhere in it."""
    if "_" in word:
        return word in text
    return re.search(rf"(?<![A-Za-z0-9]){re.escape(word)}(?![A-Za-z0-9])", text) is not None and (
        text == word or not re.search(r"\s", text)
    )


def _interface_strings(tree: ast.Module) -> set[int]:
    """The ids of the strings of a package's ``__all__`` and ``_LAZY``: names its modules define, re-exported."""
    out = set()
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") in {"__all__", "_LAZY"}:
            out |= {id(c) for c in ast.walk(node.value) if isinstance(c, ast.Constant)}
    return out


def _docstrings(tree: ast.AST) -> set[int]:
    """The ids of the docstring constants of a module, its classes and functions (one walk, not one a constant)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def test_no_public_name_shadows_a_submodule():
    submodules = {m.name for m in pkgutil.iter_modules(aof.__path__)}
    assert sorted(set(aof.__all__) & submodules) == []
    for name in aof.__all__:
        getattr(aof, name)  # every exported name resolves


@pytest.mark.parametrize("module", sorted(_modules()))
def test_every_module_says_its_job_in_one_line(module):
    doc = ast.get_docstring(ast.parse(_modules()[module].read_text()))
    assert doc and doc.strip() and doc.strip() != ".", module
    assert len(doc.strip().splitlines()[0]) <= 120, module


def test_the_tests_mirror_the_layers():
    tests = Path(__file__).parent
    for layer in LAYERS:
        assert sorted((tests / layer).glob("test_*.py")), f"tests/{layer}/ has no test module"
    loose = {p.name for p in tests.glob("test_*.py")}
    allowed = {"test_api.py", "test_architecture.py", "test_cli.py", "test_docs.py", "test_hostile.py",
               "test_robustness.py"}  # fmt: skip
    assert loose <= allowed, loose


def _package(module: str) -> str | None:
    """The sub-package a module belongs to (``adaptive_of.sim`` for ``adaptive_of.sim.runs``), None at the top."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and parts[1] in LAYERS else None


def _deep_imports(known: dict[str, Path]) -> list[str]:
    """Every import from outside a sub-package that reaches into one of its modules or names what it does not offer."""
    found = []
    for m, path in known.items():
        mine = _package(m)
        package = m if path.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found += [f"{m}:{node.lineno} import {a.name}" for a in node.names
                          if _package(a.name) not in (None, mine) and a.name != _package(a.name)]  # fmt: skip
                continue
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            other = _package(base)
            if other is None or other == mine:
                continue
            where = f"{m}:{node.lineno}"
            if base != other:
                found.append(f"{where} from {base} import ...: reaches into {other}")
                continue
            offered = _interface(other, known)
            found += [f"{where} from {other} import {a.name}: not in its __all__" for a in node.names
                      if a.name not in offered]  # fmt: skip
    return sorted(found)


def test_every_cross_package_import_goes_through_the_package_interface():
    """``from adaptive_of.sim.runs import x`` from outside ``sim`` fails; ``from adaptive_of.sim import x`` with x
    in ``sim.__all__`` passes (tests aside: they may test a module's insides)."""
    assert _deep_imports(_modules()) == []


def test_the_top_level_names_come_through_the_package_interfaces():
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    lazy = next(n.value for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "_LAZY")
    deep = {name: module for name, (module, _) in ast.literal_eval(lazy).items() if "." in module}
    assert deep == {}


def test_the_interface_check_fails_on_a_planted_deep_import(tmp_path):
    pkg = tmp_path / "adaptive_of"
    for sub in ("core", "sim"):
        (pkg / sub).mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "__init__.py").write_text('_LAZY = {"f": "tools"}\n__all__ = ["f"]\n')
    (pkg / "core" / "tools.py").write_text("def f():\n    pass\n\n\ndef g():\n    pass\n")
    (pkg / "sim" / "__init__.py").write_text("")
    (pkg / "sim" / "ok.py").write_text("from ..core import f\n")
    (pkg / "sim" / "deep.py").write_text("def h():\n    from ..core.tools import f\n")
    (pkg / "sim" / "hidden.py").write_text("from adaptive_of.core import g\n")
    (pkg / "sim" / "plain.py").write_text("import adaptive_of.core.tools\n")
    known = _modules(pkg)
    found = _deep_imports(known)
    assert [line.split(" ", 1)[0] for line in found] == [
        "adaptive_of.sim.deep:2", "adaptive_of.sim.hidden:1", "adaptive_of.sim.plain:1"], found  # fmt: skip
    assert "reaches into adaptive_of.core" in found[0] and "not in its __all__" in found[1]
    # the graph follows an interface's name to the module that defines it
    assert "adaptive_of.core.tools" in _graph(known)["adaptive_of.sim.ok"]


@pytest.mark.parametrize("layer", LAYERS)
def test_every_package_declares_its_interface_one_line_per_name(layer):
    import importlib

    package = importlib.import_module(f"adaptive_of.{layer}")
    doc = package.__doc__ or ""
    for name in getattr(package, "__all__", []):
        getattr(package, name)  # resolves (imported on first use)
        assert f"``{name}``:" in doc, f"adaptive_of.{layer}: no line for {name} in its docstring"


MAX_FUNCTION_LINES = 120  # issue 30: a longer function is parts without names


def _long_functions(root: Path = PACKAGE, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """Every function or method of the package longer than ``limit`` lines (its signature, docstring and body)."""
    found = []
    for f in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                lines = node.end_lineno - first + 1
                if lines > limit:
                    found.append(f"{f.relative_to(root.parent)}:{node.lineno} {node.name} ({lines} lines)")
    return found


def test_no_function_is_over_120_lines():
    assert _long_functions() == []


def test_the_length_check_fails_on_a_planted_long_function(tmp_path):
    pkg = tmp_path / "adaptive_of"
    pkg.mkdir()
    (pkg / "ok.py").write_text("def fits():\n" + "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES - 1)))
    long_method = "".join(f"        x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))  # with its def: one too many
    (pkg / "long.py").write_text("class C:\n    def method(self):\n" + long_method)
    assert _long_functions(pkg) == [f"adaptive_of/long.py:2 method ({MAX_FUNCTION_LINES + 1} lines)"]


_DIRECTIVE = re.compile(r"^\s*(#\s*(include|define|undef|ifn?def|if|elif|else|endif)\b|typedef\s+struct\b|\}\s*\w+;)")


def _c_headers_in_strings(root: Path = PACKAGE) -> list[str]:
    """Every string of the package (an f-string's literal parts joined) holding two or more lines of C preprocessor
    directives or of a struct's frame: a header written in Python rather than in a template file."""
    found = []
    for f in sorted(root.rglob("*.py")):
        tree = ast.parse(f.read_text())
        parts = {id(v) for n in ast.walk(tree) if isinstance(n, ast.JoinedStr) for v in n.values}
        for node in ast.walk(tree):
            if isinstance(node, ast.JoinedStr):
                text = "".join(v.value if isinstance(v, ast.Constant) else "X" for v in node.values)
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in parts:
                text = node.value
            else:
                continue
            if sum(1 for line in text.splitlines() if _DIRECTIVE.match(line)) >= 2:
                found.append(f"{f.relative_to(root.parent)}:{node.lineno}")
    return found


def test_no_c_header_is_written_in_a_python_string():
    """C belongs in template files (codegen/templates, codegen/harness); a one-line ``#define`` built per item aside."""
    assert _c_headers_in_strings() == []


def test_the_c_header_check_fails_on_a_planted_header(tmp_path):
    pkg = tmp_path / "adaptive_of"
    pkg.mkdir()
    (pkg / "ok.py").write_text('LINE = "#define A 1"\nRE = r"^#define (\\w+)$"\n')
    (pkg / "bad.py").write_text('p = "x"\nH = f"#ifndef H\\n#define H\\n#include \\"{p}.h\\"\\n#endif\\n"\n')
    assert _c_headers_in_strings(pkg) == ["adaptive_of/bad.py:2"]
