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

    for m in _public_members(packages):
        klass(m) if inspect.isclass(m) else function(m) if callable(m) else None
    return out


def _public_members(packages: tuple[str, ...]) -> list[object]:
    """The names of each package's ``__all__``; for a module offered as a name, its own ``__all__`` (else its
    public names) defined in it."""
    out = []
    for package in packages:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            if isinstance(obj, types.ModuleType):
                names = getattr(obj, "__all__", [k for k in vars(obj) if not k.startswith("_")])
                out += [v for k in names if getattr(v := getattr(obj, k), "__module__", None) == obj.__name__]
            else:
                out.append(obj)
    return out


def test_no_public_function_takes_or_returns_a_string_keyed_dict_of_any():
    assert public_offences() == set(), "untyped public signatures: use a Result dataclass or a typed mapping"


def test_the_signature_check_fails_on_planted_offenders(plant):
    plant("planted", ["Box", "good", "takes", "gives", "nested", "bare", "quoted", "unannotated"], """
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
        """)  # fmt: skip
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


@pytest.fixture
def plant(tmp_path, monkeypatch):
    """``plant(root, names, source)``: a package ``root`` whose ``root.sub`` offers ``names`` of the module
    ``source``, importable during the test and gone from sys.modules after it."""
    roots = []

    def make(root: str, names: list[str], source: str) -> None:
        pkg = tmp_path / root
        (pkg / "sub").mkdir(parents=True)
        (pkg / "__init__.py").write_text("__all__ = []\n")
        (pkg / "sub" / "__init__.py").write_text(f"from .mod import {', '.join(names)}\n__all__ = {names!r}\n")
        (pkg / "sub" / "mod.py").write_text(textwrap.dedent(source))
        roots.append(root)

    monkeypatch.syspath_prepend(str(tmp_path))
    yield make
    for name in [m for m in sys.modules if m.split(".")[0] in roots]:
        del sys.modules[name]


def untyped_field(annotation: object) -> str | None:
    """What is untyped in a dataclass field's annotation: what :func:`untyped` finds, or ``Any`` as the whole type
    (or a member of its union); None when typed."""
    text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", repr(annotation))
    node = ast.parse(text, mode="eval").body
    if found := untyped(node):
        return found
    members = [node]
    while members and isinstance(members[-1], ast.BinOp):  # X | Y | Any
        last = members.pop()
        members += [last.left, last.right]
    if any(_name(m) == "Any" for m in members):
        return f"{text} (Any)"
    return None


def _names(annotation: str) -> set[str]:
    """The names an annotation's text mentions (``dict[str, CampaignRun]``: dict, str, CampaignRun)."""
    return {n.id for n in ast.walk(ast.parse(annotation, mode="eval").body) if isinstance(n, ast.Name)}


def public_field_offences(packages: tuple[str, ...] = PACKAGES) -> set[str]:
    """Every untyped field of every public dataclass: those offered in a package's ``__all__`` (or by a module so
    offered), those a public function's or method's signature names, and, transitively, those a field's type
    names (each name looked up in the module that defines the class or function)."""
    root = packages[0].split(".")[0]
    seen: set[int] = set()
    out: set[str] = set()

    def named(annotations: list[object], module: str | None) -> None:
        scope = vars(sys.modules[module]) if module in sys.modules else {}
        for a in annotations:
            if isinstance(a, str):
                for n in _names(a):
                    if n in scope:
                        visit(scope[n])
            elif inspect.isclass(a):
                visit(a)

    def signature(f: object) -> None:
        f = inspect.unwrap(f)  # type: ignore[arg-type]
        if inspect.isfunction(f) and _own(f, root):
            named(list(f.__annotations__.values()), f.__module__)

    def visit(c: object) -> None:
        if not inspect.isclass(c) or id(c) in seen or not _own(c, root):
            return
        seen.add(id(c))
        for name, member in vars(c).items():
            if not name.startswith("_") or name == "__init__":
                signature(getattr(member, "__func__", getattr(member, "fget", member)))
        if not dataclasses.is_dataclass(c):
            return
        for f in dataclasses.fields(c):
            if u := untyped_field(f.type):
                out.add(f"{c.__module__}.{c.__qualname__}.{f.name}: {u}")
        named([f.type for f in dataclasses.fields(c)], c.__module__)

    for m in _public_members(packages):
        visit(m) if inspect.isclass(m) else signature(m)
    return out


def test_no_public_dataclass_has_an_untyped_field():
    assert public_field_offences() == set(), "untyped fields of public dataclasses: name their types"


def test_the_field_check_fails_on_planted_offenders(plant):
    plant("plantedf", ["Run", "Good", "campaign"], """
        from __future__ import annotations
        from dataclasses import dataclass
        from typing import Any, Callable, Mapping
        @dataclass(frozen=True)
        class Inner:  # reached only through Run.inner
            table: Mapping[str, Any]
            fine: dict[str, float]
        @dataclass(frozen=True)
        class Summary:  # reached only through campaign's return type
            rows: list[dict[str, Any]]
            raw: dict
            anything: Any
            maybe: int | Any
            call: object = None
        class Campaign:  # not a dataclass: its method's types are followed
            def summary(self) -> Summary: ...
        @dataclass(frozen=True)
        class Run:
            inner: Inner
            summary: dict[str, Any]
            ok: tuple[float, ...] = ()
        @dataclass(frozen=True)
        class Good:
            n: int
            names: Mapping[str, float]
            f: Callable[[], Any] | None = None  # a callable returning anything is not an untyped field
        def campaign() -> Campaign: ...
        """)  # fmt: skip
    found = {line.replace("plantedf.sub.mod.", "") for line in public_field_offences(("plantedf", "plantedf.sub"))}
    assert found == {
        "Inner.table: Mapping[str, Any]",
        "Summary.rows: list[dict[str, Any]]",
        "Summary.raw: dict (a bare dict)",
        "Summary.anything: Any (Any)",
        "Summary.maybe: int | Any (Any)",
        "Run.summary: dict[str, Any]",
    }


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
    # the proof part measured in one case, in the other not (a Bench made by hand: its keys left out)
    proof = ({"proof_s": {"pendulum": 5.5}, "proof_work": {"pendulum": 125}, "proof_over_60s": {"pendulum": 0.092},
              "proof_load_average": 2.6} if mcu_ran else {})  # fmt: skip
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
        "mc_cpu_over_single_loop_cpu": 1.0, **mcu, **proof,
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
    assert ("pendulum 5.5 s (125; 0.09)" in table(b)) is mcu_ran
    with pytest.raises(TypeError):
        Bench(**{k: v for k, v in numbers.items() if k != "ratios"})
    with pytest.raises(TypeError):
        Bench(**numbers, extra=1.0)


def test_every_kind_of_result_is_a_result_dataclass():
    """Run summary, claim, requirement, certificate, campaign, tuning and bench: frozen dataclasses with as_dict,
    a notebook view and a table (the one mixin)."""
    from adaptive_of.experiments import Bench
    from adaptive_of.experiments.comparison import Comparison, ControllerMetrics
    from adaptive_of.experiments.montecarlo import Campaign, CampaignRun, CampaignSummary
    from adaptive_of.experiments.tuning import Tuning, TuningSummary
    from adaptive_of.sim import CertificateCheck, RequirementResult, RunSummary
    from adaptive_of.verify.certify import Certificate

    kinds = (
        RunSummary,
        aof.Claim,
        RequirementResult,
        Certificate,
        CertificateCheck,
        Campaign,
        CampaignRun,
        CampaignSummary,
        Tuning,
        TuningSummary,
        Comparison,
        ControllerMetrics,
        Bench,
    )
    for kind in kinds:
        assert issubclass(kind, Result) and dataclasses.is_dataclass(kind), kind
        assert kind.__dataclass_params__.frozen, kind


def test_a_run_summary_is_its_summary_json(tmp_path):
    """The typed summary writes summary.json: its fields in order (``diverged_signal`` only when a run diverged
    past the loop's own check), requirements and claims as their JSON; the file the CLI writes is that JSON."""
    from adaptive_of.core import escape
    from adaptive_of.output import run_files

    run = aof.simulate("scalar_stabilization", t_end=1.0)
    s = run.summary()
    d = s.as_dict()
    names = [f.name for f in dataclasses.fields(s)]
    assert list(d) == [n for n in names if n != "diverged_signal"] and not s.diverged
    assert d["claims"] == [c.as_dict() for c in s.claims] and d["requirements"] == [r.as_dict() for r in s.requirements]
    assert d["final_estimates"] == {k: {"estimate": v.estimate, "true": v.true, "rel_error": v.rel_error}
                                    for k, v in s.final_estimates.items()}  # fmt: skip
    files, summaries = run_files([run])
    assert files["summary.json"] == escape.json_text(d) + "\n" and escape.json_text(
        summaries[0].as_dict()
    ) == escape.json_text(d)
    assert "| claim | holds | value |" in s._repr_markdown_() == run._repr_markdown_()
    gone = dataclasses.replace(s, diverged=True, diverged_at=1.0, diverged_signal="x2")
    assert list(gone.as_dict())[names.index("diverged_signal")] == "diverged_signal"
    assert aof.verdict(gone).startswith("the run diverged at t = 1.0 s (x2 non-finite or beyond 1e12)")
