"""Typed data between layers: no public function takes or returns a string-keyed ``dict[str, Any]``; results are
frozen dataclasses with ``as_dict()`` (their JSON), ``_repr_markdown_()`` and ``to_pandas()``."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import sys
import textwrap
import types

import pytest

import adaptive_of as aof
from adaptive_of.core import MissingExtraError, Result, plain

from ..test_architecture import LAYERS

PACKAGES = ("adaptive_of", *(f"adaptive_of.{p}" for p in LAYERS))
#: the JSON boundary: a result's own JSON object (typed core.JSONObject) and the reader of one
EXEMPT_METHODS = frozenset({"as_dict", "from_dict"})
MAPPINGS = frozenset({"dict", "Dict", "Mapping", "MutableMapping"})

#: Offenders not converted yet, each ``module.qualname: where``; the test fails on any other, and on an entry that
#: is no longer an offender (the list only shrinks).
KNOWN: frozenset[str] = frozenset({
    "adaptive_of.codegen.fixed_step.FixedStep.summary: return dict[str, Any]",
    "adaptive_of.codegen.fixed_step.error_table: return dict[str, dict[str, Any]]",
    "adaptive_of.output.files.run_files: return tuple[dict[str, str | bytes], list[dict[str, Any]]]",
    "adaptive_of.output.report.as_json: return dict[str, Any]",
    "adaptive_of.pipeline.steps.verdict: param summary: dict[str, Any]",
    "adaptive_of.plants.protocol.PlantClass.claims: param summary: dict[str, Any]",
    "adaptive_of.plants.protocol.PlantClass.classification: return dict[str, Any] | None",
    "adaptive_of.plants.protocol._no_baselines: return dict[str, Any]",
    "adaptive_of.plants.protocol._no_claims: param summary: dict[str, Any]",
    "adaptive_of.plants.protocol._no_classification: return dict[str, Any] | None",
    "adaptive_of.plants.registry.claims_of: param summary: dict[str, Any]",
    "adaptive_of.sim.figures.control_figure: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.errors_figure: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.estimates_figure: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.figures: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.lyapunov_figure: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.modes_figure: param summaries: list[dict[str, Any]] | None",
    "adaptive_of.sim.figures.pngs: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.report_figure: param summary: dict[str, Any] | None",
    "adaptive_of.sim.figures.states_figure: param summary: dict[str, Any] | None",
    "adaptive_of.sim.requirements.counted: param results: list[dict[str, Any]]",
    "adaptive_of.sim.requirements.evaluate: param summary: dict[str, Any]",
    "adaptive_of.sim.requirements.evaluate: return list[dict[str, Any]]",
    "adaptive_of.sim.summary.summarize: return dict[str, Any]",
    "adaptive_of.sim.trajectory.Trajectory.plot: return dict[str, Any]",
    "adaptive_of.sim.trajectory.Trajectory.summary: return dict[str, Any]",
    "adaptive_of.verify.accuracy.Roundoff.model: return dict[str, Any]",
    "adaptive_of.verify.accuracy.bound: return tuple[dict[str, OutputError], dict[str, Any]]",
    "adaptive_of.verify.accuracy.constants: return tuple[dict[int, float], list[dict[str, Any]], dict[int, Any]]",
    "adaptive_of.verify.accuracy.identity: param exact_constants: dict[int, Any]",
    "adaptive_of.verify.accuracy.identity: return dict[str, Any]",
    "adaptive_of.verify.prove_c.parse_coverage: return dict[str, Any]",
})  # fmt: skip


def _name(node: ast.AST) -> str | None:
    return node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else None


def untyped(annotation: ast.expr | None) -> str | None:
    """The annotation's text when it holds ``dict[str, Any]`` (or ``Dict``/``Mapping`` of ``Any``) or a bare
    ``dict`` anywhere, a string annotation read too; else None."""
    if annotation is None:
        return None
    if isinstance(annotation, ast.Constant) and isinstance(annotation.value, str):
        return untyped(ast.parse(annotation.value, mode="eval").body)
    subscripted = set()
    for node in ast.walk(annotation):
        if isinstance(node, ast.Subscript):
            subscripted.add(id(node.value))
            args = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
            if _name(node.value) in MAPPINGS and len(args) == 2 and _name(args[1]) == "Any":
                return ast.unparse(annotation)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            inner = untyped(ast.parse(node.value, mode="eval").body)
            if inner:
                return inner
    for node in ast.walk(annotation):
        if _name(node) in ("dict", "Dict") and id(node) not in subscripted:
            return ast.unparse(annotation) + " (a bare dict)"
    return None


def _definition(function: types.FunctionType) -> ast.FunctionDef | ast.AsyncFunctionDef | None:
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
    except (OSError, TypeError, SyntaxError):
        return None
    node = tree.body[0]
    return node if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) else None


def offences(function: object, label: str) -> list[str]:
    """What is untyped in one function's signature: ``label: param NAME: ANNOTATION``, ``return ...`` and a missing
    return annotation."""
    function = inspect.unwrap(function)  # type: ignore[arg-type]
    node = _definition(function) if inspect.isfunction(function) else None
    if node is None:
        return []
    a = node.args
    params = [*a.posonlyargs, *a.args, *a.kwonlyargs, *filter(None, (a.vararg, a.kwarg))]
    out = [f"{label}: param {p.arg}: {u}" for p in params if (u := untyped(p.annotation))]
    if u := untyped(node.returns):
        out.append(f"{label}: return {u}")
    if node.returns is None and node.name != "__init__":
        out.append(f"{label}: no return annotation")
    return out


def _own(obj: object, root: str) -> bool:
    return (getattr(obj, "__module__", None) or "").split(".")[0] == root


def public_offences(packages: tuple[str, ...] = PACKAGES) -> set[str]:
    """Every offence of every public callable: the names of each package's ``__all__``, the public functions and
    classes of a module offered as a name, and the public methods (properties too) of every such class."""
    root = packages[0].split(".")[0]
    seen: set[int] = set()
    out: set[str] = set()

    def function(f: object) -> None:
        f = inspect.unwrap(f)  # type: ignore[arg-type]
        if id(f) in seen or not _own(f, root):
            return
        seen.add(id(f))
        out.update(offences(f, f"{f.__module__}.{f.__qualname__}"))

    def klass(c: type) -> None:
        if id(c) in seen or not _own(c, root):
            return
        seen.add(id(c))
        for name, member in vars(c).items():
            if (name.startswith("_") and name not in ("__init__", "__call__")) or name in EXEMPT_METHODS:
                continue
            member = getattr(member, "__func__", getattr(member, "fget", member))
            if inspect.isfunction(member):
                function(member)

    for package in packages:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            if isinstance(obj, types.ModuleType):
                members = [v for k, v in vars(obj).items() if not k.startswith("_")
                           and getattr(v, "__module__", None) == obj.__name__]  # fmt: skip
            else:
                members = [obj]
            for m in members:
                klass(m) if inspect.isclass(m) else function(m) if callable(m) else None
    return out


def test_no_public_function_takes_or_returns_a_string_keyed_dict_of_any():
    found = public_offences()
    assert found - KNOWN == set(), "untyped public signatures (use a Result dataclass or a typed mapping)"
    assert KNOWN - found == set(), "converted: remove them from KNOWN"


def test_the_signature_check_fails_on_planted_offenders(tmp_path, monkeypatch):
    pkg = tmp_path / "planted"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("__all__ = []\n")
    (pkg / "sub" / "__init__.py").write_text(
        "from .mod import Box, good, takes, gives, nested, bare, quoted, unannotated\n"
        "__all__ = ['Box', 'good', 'takes', 'gives', 'nested', 'bare', 'quoted', 'unannotated']\n")  # fmt: skip
    (pkg / "sub" / "mod.py").write_text(textwrap.dedent("""
        from __future__ import annotations
        from typing import Any, Dict, Mapping
        def good(x: dict[str, float], y: Mapping[str, int]) -> list[str]: ...
        def takes(summary: dict[str, Any]) -> None: ...
        def gives() -> Dict[str, Any]: ...
        def nested(x: int) -> tuple[list[Mapping[str, Any]], int]: ...
        def bare(raw: dict) -> None: ...
        def quoted(x: "dict[str, Any] | None") -> None: ...
        def unannotated(x: int):
            return {"a": x}
        class Box:
            def as_dict(self) -> dict[str, Any]: ...
            def read(self, d: dict[str, Any]) -> int: ...
            @property
            def table(self) -> dict[str, Any]: ...
            def _private(self) -> dict[str, Any]: ...
        """))  # fmt: skip
    monkeypatch.syspath_prepend(str(tmp_path))
    found = {line.replace("planted.sub.mod.", "") for line in public_offences(("planted", "planted.sub"))}
    assert found == {
        "takes: param summary: dict[str, Any]",
        "gives: return Dict[str, Any]",
        "nested: return tuple[list[Mapping[str, Any]], int]",
        "bare: param raw: dict (a bare dict)",
        "quoted: param x: dict[str, Any] | None",
        "unannotated: no return annotation",
        "Box.read: param d: dict[str, Any]",
        "Box.table: return dict[str, Any]",
    }
    for name in [m for m in sys.modules if m.split(".")[0] == "planted"]:
        monkeypatch.delitem(sys.modules, name)


@dataclasses.dataclass(frozen=True)
class _Peak(Result):
    signal: str
    values: tuple[float, ...]
    hidden: object = dataclasses.field(default=None, metadata={"json": False})


def test_a_result_is_its_json_its_markdown_table_and_its_frame(monkeypatch):
    peak = _Peak("u|*", (1.0, 2.5))
    assert peak.as_dict() == {"signal": "u|*", "values": [1.0, 2.5]}
    md = peak._repr_markdown_()
    assert "| signal | u\\|\\* |" in md  # user text through the Markdown escaping layer: the table holds
    assert "hidden" not in md
    with pytest.raises(TypeError, match="no JSON form"):
        plain(object())
    frames = []
    monkeypatch.setitem(sys.modules, "pandas", types.SimpleNamespace(DataFrame=lambda rows: frames.append(rows)))
    peak.to_pandas()
    assert frames == [[{"signal": "u|*", "values": [1.0, 2.5]}]]
    monkeypatch.setitem(sys.modules, "pandas", None)  # not installed: the extra is named
    with pytest.raises(MissingExtraError, match=r"adaptive-of\[pandas\]"):
        peak.to_pandas()
    assert aof.__version__


def _bench_numbers(mcu_ran: bool) -> dict[str, object]:
    mcu = ({"insns_per_step": {"min": 900.0, "median": 910.0, "max": 950.0}, "flash_bytes_controller": 4000,
            "mcu_ram_bytes": 300, "mcu_u_bitexact": True} if mcu_ran else
           {"insns_per_step": None, "flash_bytes_controller": None, "mcu_skipped": "no qemu-system-arm"})  # fmt: skip
    return {
        "machine": {"cpu": "x", "cores": 2, "python": "3.11", "casadi": "3.6", "gcc": "gcc 12"},
        "derive_s": {"cmg_rotor": 1.0, "total": 1.0}, "derive_scaling": {"4": 1.0, "32": "SpecError after 30 s",
        "headline_s": 1.0, "n32_over_headline": None}, "derive_tracking_cpu_s": {"atan(3*x2)": 2.0},
        "step_ops": {"operations": 50, "transcendentals": 2, "transcendental_calls": {"tanh": 2}},
        "codegen_compile_s": 0.5, "stack_bytes": {r: {"call_chain": 64} for r in ("double", "float")},
        "step_ns_double": 20.0, "static_ram_bytes_double": 40, "step_ns_float": 21.0, "static_ram_bytes_float": 20,
        "casadi_function_ns": 9000.0, "casadi_vm_ns": None, "sympy_lambdify_ns": 3000.0, "realtime_factor": 900.0,
        "realtime_factor_cpu": 1000.0, "plant_substeps": {"n": 1, "bound_counts_20s": 0.1, "local_counts": 0.01},
        "accuracy_vs_fine_20s": {"max_abs_x1_counts": 0.0}, "realtime_factor_4_substeps": 400.0,
        "machine_scaling_2_processes": 1.9, "mc_steps_per_s_per_core": 1e6, "mc_over_single_loop": 1.1,
        "mc_runs_per_s_1_worker": 5.0, "mc_runs_per_s_2_workers": 9.0, "mc_scaling_2_workers": 1.8,
        "mc_steps_per_batch_cpu_s": 1e6, "mc_load_average": 2.0, "mc_campaign": "2400 runs",
        "mc_cpu_over_single_loop_cpu": 1.0, **mcu,
        "ratios": {"casadi_function_over_generated": 450.0, "casadi_vm_over_generated": None,
                   "sympy_lambdify_over_generated": 150.0, "float_over_double": 1.05},
    }  # fmt: skip


@pytest.mark.parametrize("mcu_ran", [True, False])
def test_bench_is_typed_and_writes_the_keys_of_its_json_in_order(mcu_ran):
    """bench's result takes exactly its measurements (a missing or unknown one is refused) and writes them back as
    ``--json`` had them, the Cortex-M keys of the case measured; its notebook view is the README table."""
    from adaptive_of.experiments import Bench, table

    numbers = _bench_numbers(mcu_ran)
    b = Bench(**numbers)
    assert list(b.as_dict()) == list(numbers) and b.as_dict() == numbers
    assert b._repr_markdown_() == table(b) and "| generated C step, double" in table(b)
    assert ("4000 bytes" in table(b)) is mcu_ran
    with pytest.raises(TypeError):
        Bench(**{k: v for k, v in numbers.items() if k != "ratios"})
    with pytest.raises(TypeError):
        Bench(**numbers, extra=1.0)
