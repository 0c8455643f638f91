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
LAYERS = ("core", "spec", "design", "proof", "plants", "codegen", "sim", "interop", "output", "pipeline", "studies")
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
            for alias in node.names:
                target = f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base
                out.append((target, [alias.name], node.lineno))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.startswith("adaptive_of")]
    return out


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


def test_every_module_is_in_a_layer_and_imports_no_layer_above_it():
    known = _modules()
    assert {m.split(".")[1] for m in known if m.count(".") >= 1} <= set(LAYERS) | set(TOP) | {"designs"}
    upward = []
    for m, path in known.items():
        for target, _, line in _imports(m, path, known):
            if target != "adaptive_of" and _layer(target) > _layer(m):
                upward.append(f"{path.relative_to(PACKAGE)}:{line} imports {target}")
    assert upward == []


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
        docstrings = _docstrings(tree)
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
