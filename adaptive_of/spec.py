"""Read a design spec (TOML) into a frozen, validated Spec; the only reader of spec files."""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from . import plants
from .errors import SpecError

DESIGNS_DIR = Path(__file__).parent / "designs"


@dataclass(frozen=True)
class Unknown:
    """What is known of one unknown plant parameter.

    ``lower``/``upper`` are bounds (``abs_bound = B`` gives ``-B..B``; ``sign`` gives a
    bound at 0). ``true`` is used by simulation only, never by the design or its proof.
    """

    name: str
    true: float | None = None
    lower: float | None = None
    upper: float | None = None
    sign: int | None = None


@dataclass(frozen=True)
class Reference:
    """The reference: none (stabilization), r1 as an expression of t, or a velocity step."""

    kind: str = "none"
    r1: str | None = None
    omega: float | None = None
    omega_n: float | None = None
    zeta: float | None = None


POSITION_UNITS = ("counts", "rad", "m")


@dataclass(frozen=True)
class Target:
    """The embedded target: loop rate, encoder, actuator limit and DAC, in the plant's own units.

    ``position_unit`` is what x1 is measured in: ``counts`` (the encoder count is the unit),
    ``rad`` (``counts_per_rev`` counts make 2 pi) or ``m`` (``counts_per_unit`` counts make one
    metre). ``u_max`` is the actuator limit in the plant's unit of u, reached at DAC code
    ``dac_max``. ``counter_bits`` is the width of the hardware counter the step unwraps.
    """

    rate_hz: float
    counts_per_rev: int | None
    u_max: float
    position_unit: str = "counts"
    counts_per_unit: float | None = None
    dac_max: int = 32767

    @property
    def counts_per_position_unit(self) -> float:
        """Encoder counts per unit of x1 (1 for counts; counts_per_rev / 2 pi for rad)."""
        if self.position_unit == "counts":
            return 1.0
        if self.position_unit == "rad":
            return self.counts_per_rev / (2.0 * math.pi)
        return float(self.counts_per_unit)

    @property
    def u_per_dac_count(self) -> float:
        """The plant's u per DAC count (1 when u is in DAC counts, as for cmg_rotor)."""
        return self.u_max / self.dac_max


@dataclass(frozen=True)
class Spec:
    """A validated design spec. Vectors are tuples; matrices are tuples of tuples."""

    name: str
    title: str
    source: str
    sha256: str
    plant_class: str
    plant: Mapping[str, Any]
    unknowns: Mapping[str, Unknown | tuple[Unknown, ...]]
    design: Mapping[str, float | tuple[float, ...]]
    initial: Mapping[str, float | tuple[float, ...] | tuple[tuple[float, ...], ...]]
    reference: Reference
    target: Target | None
    laws: Mapping[str, str | tuple[str, ...]]


class _Table:
    """A TOML table being consumed key by key; leftovers are unknown keys."""

    def __init__(self, data: Any, source: str, path: str):
        if not isinstance(data, dict):
            raise SpecError(f"expected a table, got {type(data).__name__}", source, path or None)
        self.data = dict(data)
        self.source = source
        self.path = path

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def err(self, name: str, message: str) -> SpecError:
        return SpecError(message, self.source, self.key(name))

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, required: bool = True) -> Any:
        if name not in self.data:
            if required:
                # a misspelt key is the likelier mistake than a forgotten one: name it
                close = difflib.get_close_matches(name, [k for k in self.data if isinstance(k, str)], 1, 0.6)
                if close:
                    raise self.err(close[0], f"unknown key {close[0]!r} (did you mean {name!r}?)")
                raise self.err(name, "missing key")
            return None
        return self.data.pop(name)

    def table(self, name: str, required: bool = True) -> _Table | None:
        value = self.raw(name, required)
        if value is None:
            return None
        return _Table(value, self.source, self.key(name))

    def string(self, name: str, required: bool = True) -> str | None:
        value = self.raw(name, required)
        if value is None:
            return None
        if not isinstance(value, str):
            raise self.err(name, f"expected a string, got {type(value).__name__} {value!r}")
        return value

    def number(self, name: str, required: bool = True) -> float | None:
        value = self.raw(name, required)
        if value is None:
            return None
        return _number(value, self, name)

    def integer(self, name: str, required: bool = True) -> int | None:
        value = self.raw(name, required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.err(name, f"expected a whole number, got {type(value).__name__} {value!r}")
        return value

    def numbers(self, name: str, length: int | None, required: bool = True) -> tuple[float, ...] | None:
        value = self.raw(name, required)
        if value is None:
            return None
        return _vector(value, length, self, name)

    def done(self) -> None:
        if self.data:
            extra = sorted(self.data)
            raise SpecError(f"unknown key {extra[0]!r}", self.source, self.key(extra[0]))


def _number(value: Any, table: _Table, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise table.err(name, f"expected a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise table.err(name, f"non-finite number {value!r}")
    return value


def _vector(value: Any, length: int | None, table: _Table, name: str) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise table.err(name, f"expected an array of numbers, got {type(value).__name__} {value!r}")
    if length is not None and len(value) != length:
        raise table.err(name, f"expected {length} values, got {len(value)}")
    return tuple(_number(v, table, f"{name}[{i + 1}]") for i, v in enumerate(value))


def _matrix(value: Any, rows: int, cols: int, table: _Table, name: str) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list) or len(value) != rows:
        got = len(value) if isinstance(value, list) else type(value).__name__
        raise table.err(name, f"expected {rows} arrays of {cols} numbers, got {got}")
    return tuple(_vector(row, cols, table, f"{name}[{i + 1}]") for i, row in enumerate(value))


def _unknown(name: str, data: Any, source: str, path: str) -> Unknown:
    t = _Table(data, source, path)
    true = t.number("true", required=False)
    lower = t.number("lower", required=False)
    upper = t.number("upper", required=False)
    abs_bound = t.number("abs_bound", required=False)
    sign_text = t.string("sign", required=False)
    t.done()
    sign = None
    if sign_text is not None:
        if sign_text not in ("positive", "negative"):
            raise SpecError(f"sign must be 'positive' or 'negative', got {sign_text!r}", source, f"{path}.sign")
        sign = 1 if sign_text == "positive" else -1
        if sign > 0:
            lower = 0.0 if lower is None else max(lower, 0.0)
        else:
            upper = 0.0 if upper is None else min(upper, 0.0)
    if abs_bound is not None:
        if abs_bound <= 0:
            raise SpecError(f"abs_bound must be positive, got {abs_bound!r}", source, f"{path}.abs_bound")
        lower = -abs_bound if lower is None else max(lower, -abs_bound)
        upper = abs_bound if upper is None else min(upper, abs_bound)
    if lower is not None and upper is not None and lower > upper:
        raise SpecError(f"empty bounds: lower {lower!r} > upper {upper!r}", source, path)
    if true is not None:
        if (lower is not None and true < lower) or (upper is not None and true > upper):
            raise SpecError(f"true value {true!r} violates its own known bounds [{lower}, {upper}]", source, path)
    return Unknown(name, true, lower, upper, sign)


def _unknown_list(t: _Table, name: str, length: int | None) -> tuple[Unknown, ...]:
    value = t.raw(name)
    if not isinstance(value, list) or not value:
        raise t.err(name, f"expected a non-empty array of tables, got {value!r}")
    if length is not None and len(value) != length:
        raise t.err(name, f"expected {length} entries, got {len(value)}")
    return tuple(_unknown(f"{name}_{i + 1}", v, t.source, f"{t.key(name)}[{i + 1}]") for i, v in enumerate(value))


def _expressions(value: Any, t: _Table, name: str) -> tuple[tuple[str, ...], ...]:
    if not isinstance(value, list) or not value:
        raise t.err(name, f"expected an array of columns (arrays of expression strings), got {value!r}")
    cols = []
    for j, col in enumerate(value):
        if not isinstance(col, list) or not all(isinstance(e, str) for e in col):
            raise t.err(f"{name}[{j + 1}]", f"expected an array of expression strings, got {col!r}")
        cols.append(tuple(col))
    return tuple(cols)


def _reference(t: _Table | None) -> Reference:
    if t is None:
        return Reference()
    kind = t.string("kind")
    if kind == "expression":
        ref = Reference(kind, r1=t.string("r1"))
    elif kind == "velocity_step":
        ref = Reference(kind, omega=t.number("omega"), omega_n=t.number("omega_n"), zeta=t.number("zeta"))
        if ref.omega_n <= 0 or ref.zeta <= 0:
            raise SpecError(
                f"omega_n and zeta must be positive, got {ref.omega_n!r} and {ref.zeta!r}", t.source, t.path
            )
    else:
        raise t.err("kind", f"expected 'expression' or 'velocity_step', got {kind!r}")
    t.done()
    return ref


def _target(t: _Table | None) -> Target | None:
    if t is None:
        return None
    rate = t.number("rate_hz")
    unit = t.string("position_unit", required=False) or "counts"
    if unit not in POSITION_UNITS:
        raise t.err("position_unit", f"expected one of {', '.join(POSITION_UNITS)}, got {unit!r}")
    cpr = t.integer("counts_per_rev", required=unit == "rad")
    cpu = t.number("counts_per_unit", required=unit == "m")
    if unit != "m" and cpu is not None:
        raise t.err("counts_per_unit", f"goes with position_unit = 'm', not {unit!r}")
    u_max = t.number("u_max")
    dac = t.integer("dac_max", required=False)
    for key, value in (("rate_hz", rate), ("counts_per_rev", cpr), ("counts_per_unit", cpu), ("u_max", u_max)):
        if value is not None and value <= 0:
            raise t.err(key, f"must be positive, got {value!r}")
    if dac is None:
        if unit != "counts" or u_max != int(u_max) or u_max > 2**31 - 1:
            raise t.err(
                "dac_max",
                "missing key (the DAC full scale in counts; it may be left out only "
                "when u is in counts with a whole u_max)",
            )
        dac = int(u_max)
    if not 1 <= dac <= 2**31 - 1:
        raise t.err("dac_max", f"must be a whole number from 1 to 2^31 - 1, got {dac!r}")
    t.done()
    return Target(rate, cpr, u_max, unit, cpu, dac)


def _positive(t: _Table, key: str, value: float | tuple[float, ...]) -> None:
    for v in value if isinstance(value, tuple) else (value,):
        if v <= 0:
            raise t.err(key, f"must be positive, got {v!r}")


def _projection(t: _Table, design: dict, n: int) -> None:
    """Optional ``projection = [[lo, hi], ...]``: a box per estimate, beyond the report."""
    value = t.raw("projection", required=False)
    if value is None:
        return
    box = _matrix(value, n, 2, t, "projection")
    for i, (lo, hi) in enumerate(box):
        if not lo < hi:
            raise t.err(f"projection[{i + 1}]", f"needs lower < upper, got [{lo!r}, {hi!r}]")
    design["projection"] = box


def _laws(t: _Table | None) -> dict[str, str | tuple[str, ...]]:
    if t is None:
        return {}
    laws: dict[str, str | tuple[str, ...]] = {}
    for name in list(t.data):
        value = t.raw(name)
        if isinstance(value, str):
            laws[name] = value
        elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
            laws[name] = tuple(value)
        else:
            raise t.err(name, f"expected an expression string or an array of them, got {value!r}")
    return laws


ROBUST_KINDS = ("sigma", "dead_zone")


def _robust(t: _Table, n: int) -> Mapping[str, Any]:
    """Optional ``robust = {kind = "sigma", sigma, theta_0}`` or ``{kind = "dead_zone", width | width_counts}``.

    Beyond the report: a modification of the update laws against parameter drift. The
    counts of ``width_counts`` are converted with [target] by the design, which sees it.
    """
    kind = t.string("kind")
    if kind not in ROBUST_KINDS:
        raise t.err("kind", f"expected one of {', '.join(repr(k) for k in ROBUST_KINDS)}, got {kind!r}")
    out: dict[str, Any] = {"kind": kind}
    if kind == "sigma":
        out["sigma"] = t.number("sigma")
        _positive(t, "sigma", out["sigma"])
        out["theta_0"] = t.numbers("theta_0", n)
    else:
        width = t.number("width", required=False)
        counts = t.number("width_counts", required=False)
        if (width is None) == (counts is None):
            raise t.err("width", "give exactly one of width (in the position's unit) and width_counts")
        key = "width" if counts is None else "width_counts"
        _positive(t, key, width if counts is None else counts)
        out[key] = width if counts is None else counts
    t.done()
    return MappingProxyType(out)


def _one_position(root: _Table, names: tuple[str, ...]) -> tuple[dict, dict, dict]:
    """[unknowns], [design] and [initial] of a plant with one position and len(names) estimates."""
    unknowns_t = root.table("unknowns")
    unknowns = {n: _unknown(n, unknowns_t.raw(n), root.source, f"unknowns.{n}") for n in names}
    unknowns_t.done()
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("alpha", "eta", "lambda")}
    design["gamma"] = design_t.numbers("gamma", len(names))
    for k, v in design.items():
        _positive(design_t, k, v)
    _projection(design_t, design, len(names))
    robust_t = design_t.table("robust", required=False)
    if robust_t is not None:
        design["robust"] = _robust(robust_t, len(names))
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.number(k) for k in ("x1", "x2", "z")}
    initial["theta_hat"] = init_t.numbers("theta_hat", len(names))
    init_t.done()
    return unknowns, design, initial


def _scalar(root: _Table, plant: _Table) -> tuple[dict, dict, dict, dict]:
    """``f`` is one regressor (a string) or several (an array): theta_1..theta_m, theta_(m+1) of x2."""
    value = plant.raw("f")
    if isinstance(value, str):
        f: str | tuple[str, ...] = value
        m = 1
    elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        f = tuple(value)
        m = len(f)
    else:
        got = f"{type(value).__name__} {str(value)[:200]}"
        raise plant.err("f", f"expected a string (an expression) or a non-empty array of expression strings, got {got}")
    unknowns, design, initial = _one_position(root, tuple(f"theta_{i}" for i in range(1, m + 2)))
    return {"f": f}, unknowns, design, initial


def _coupled(root: _Table, plant: _Table) -> tuple[dict, dict, dict, dict]:
    n = plant.integer("n")
    if n < 1:
        raise plant.err("n", f"must be at least 1, got {n}")
    U = _expressions(plant.raw("U"), plant, "U")
    W = _expressions(plant.raw("W"), plant, "W")
    for name, cols in (("U", U), ("W", W)):
        for j, col in enumerate(cols):
            if len(col) != n:
                raise plant.err(f"{name}[{j + 1}]", f"expected {n} expressions (n = {n}), got {len(col)}")
    p, q = len(U), len(W)
    unknowns_t = root.table("unknowns")
    unknowns = {"theta": _unknown_list(unknowns_t, "theta", p), "phi": _unknown_list(unknowns_t, "phi", q)}
    unknowns_t.done()
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("alpha", "eta", "lambda", "nu")}
    design["k"] = design_t.numbers("k", q)
    design["gamma_theta"] = design_t.numbers("gamma_theta", p)
    design["gamma_phi"] = design_t.numbers("gamma_phi", q)
    for k, v in design.items():
        _positive(design_t, k, v)
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.numbers(k, n) for k in ("x1", "x2", "y", "z")}
    uf = init_t.raw("Uf", required=False)
    initial["Uf"] = _matrix(uf, p, n, init_t, "Uf") if uf is not None else tuple((0.0,) * n for _ in range(p))
    initial["W_hat"] = _matrix(init_t.raw("W_hat"), q, n, init_t, "W_hat")
    initial["theta_hat"] = init_t.numbers("theta_hat", p)
    initial["phi_hat"] = init_t.numbers("phi_hat", q)
    init_t.done()
    return {"n": n, "U": U, "W": W}, unknowns, design, initial


def _rotor(root: _Table, plant: _Table) -> tuple[dict, dict, dict, dict]:
    a = plant.number("a")
    if a <= 0:
        raise plant.err("a", f"the tanh slope must be positive, got {a!r}")
    unknowns, design, initial = _one_position(root, ("b", "c", "f"))
    if unknowns["b"].sign is None:
        raise SpecError("the sign of b must be known (sign = 'positive' or 'negative')", root.source, "unknowns.b")
    return {"a": a}, unknowns, design, initial


def true_value(spec: Spec, name: str) -> float:
    """The true value of an unknown (``theta_1``, ``b``, ``phi_2``), which simulation needs.

    Raises
    ------
    SpecError
        Naming the key when the spec does not give it.
    """
    for key, value in spec.unknowns.items():
        for u in value if isinstance(value, tuple) else (value,):
            if u.name == name:
                if u.true is None:
                    where = key if not isinstance(value, tuple) else f"{key}[{value.index(u) + 1}]"
                    raise SpecError(f"simulation needs the true value of {name}", spec.source, f"unknowns.{where}.true")
                return u.true
    raise KeyError(name)


def is_builtin(spec: Spec, name: str) -> bool:
    """Is this spec the built-in design ``name`` as shipped (so that it reproduces the report)?"""
    path = DESIGNS_DIR / f"{name}.toml"
    return spec.name == name and path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == spec.sha256


def builtin_names() -> list[str]:
    """Names of the designs shipped inside the package."""
    return sorted(p.stem for p in DESIGNS_DIR.glob("*.toml"))


def resolve_path(name_or_path: str) -> Path:
    """The spec file for a built-in design name or a path to a TOML file."""
    if name_or_path in builtin_names():
        return DESIGNS_DIR / f"{name_or_path}.toml"
    path = Path(name_or_path)
    if path.is_dir():
        raise SpecError("is a folder, not a spec file", str(path))
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise SpecError("no such spec file", str(path))
        return path
    raise SpecError(f"unknown design {name_or_path!r}; built-in designs: {', '.join(builtin_names())}")


def parse_spec(text: str, source: str = "<string>") -> Spec:
    """Validate spec text (TOML) into a Spec; every problem raises SpecError naming the key.

    Parameters
    ----------
    text : str
        The TOML text of a spec.
    source : str
        Where it came from, for messages (a file name).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> text = open(aof.designs_path("scalar_stabilization")).read()
    >>> aof.parse_spec(text).plant_class
    'scalar'
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"TOML syntax error: {exc}", source) from None
    return spec_from_dict(data, source, hashlib.sha256(text.encode()).hexdigest())


_C_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,47}")


def spec_from_dict(data: Mapping[str, Any], source: str = "<dict>", sha256: str | None = None) -> Spec:
    """Validate a spec given as a dict (the parsed TOML tables) into a Spec.

    Parameters
    ----------
    data : mapping
        The tables and keys of a spec file, e.g. ``tomllib.loads(text)``.
    source : str
        Where it came from, for messages.
    sha256 : str, optional
        The digest of the source text; by default that of the dict's canonical JSON.

    Raises
    ------
    SpecError
        Naming the key, on any problem.
    """
    if sha256 is None:
        try:
            canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise SpecError(f"not a spec: {exc}", source) from None
        sha256 = hashlib.sha256(canonical.encode()).hexdigest()
    root = _Table(data, source, "")
    name = root.string("name")
    if not _C_IDENTIFIER.fullmatch(name) or name.lower().startswith("aof_"):
        raise root.err(
            "name",
            f"must be a C identifier of at most 48 characters (letters, digits, _; a letter first; "
            f"not aof_...), since it prefixes the generated C; got {name!r}",
        )
    title = root.string("title", required=False) or name
    plant = root.table("plant")
    plant_class = plant.string("class")
    try:
        cls = plants.get(plant_class)
    except SpecError as exc:
        raise exc.located(source) from None
    plant_data, unknowns, design, initial = cls.read(root, plant)
    plant.done()
    reference = _reference(root.table("reference", required=False))
    target = _target(root.table("target", required=False))
    laws = _laws(root.table("laws", required=False))
    root.done()
    return Spec(
        name=name,
        title=title,
        source=source,
        sha256=sha256,
        plant_class=plant_class,
        plant=plant_data,
        unknowns=unknowns,
        design=design,
        initial=initial,
        reference=reference,
        target=target,
        laws=laws,
    )


def load_spec(name_or_path: str) -> Spec:
    """Read and validate a spec by built-in name or path."""
    path = resolve_path(name_or_path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SpecError(f"cannot read: {exc.strerror}", str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError("not UTF-8 text", str(path)) from None
    shown = path.name if path.parent == DESIGNS_DIR else str(path)
    return parse_spec(text, shown)
