"""Strict readers of TOML tables: each key consumed once, leftovers are unknown keys, every value checked.

Plant classes read their own tables with these (``[plant]``, ``[unknowns]``, ``[design]``,
``[initial]``); the generic reader reads the rest.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from ..core import SpecError
from .model import Unknown


class Table:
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

    def table(self, name: str, required: bool = True) -> Table | None:
        value = self.raw(name, required)
        if value is None:
            return None
        return Table(value, self.source, self.key(name))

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
        return number(value, self, name)

    def integer(self, name: str, required: bool = True) -> int | None:
        value = self.raw(name, required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.err(name, f"expected a whole number, got {type(value).__name__} {value!r}")
        if abs(value) > MAX_INTEGER:
            raise self.err(name, f"{_shown(value)} is beyond what a double holds exactly (2^53)")
        return value

    def numbers(self, name: str, length: int | None, required: bool = True) -> tuple[float, ...] | None:
        value = self.raw(name, required)
        if value is None:
            return None
        return vector(value, length, self, name)

    def done(self) -> None:
        if self.data:
            extra = sorted(self.data)
            raise SpecError(f"unknown key {extra[0]!r}", self.source, self.key(extra[0]))


#: The largest whole number a spec may give: every integer up to it is a double exactly.
MAX_INTEGER = 2**53


def _shown(value: int) -> str:
    text = str(value) if abs(value) < 10**30 else f"an integer of {len(str(abs(value)))} digits"
    return text


def number(value: Any, table: Table, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise table.err(name, f"expected a number, got {type(value).__name__} {value!r}")
    try:
        value = float(value)
    except OverflowError:  # a TOML integer beyond the doubles (tomllib reads any length)
        raise table.err(name, f"{_shown(value)} is beyond the range of a double") from None
    if not math.isfinite(value):
        raise table.err(name, f"non-finite number {value!r}")
    return value


def vector(value: Any, length: int | None, table: Table, name: str) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise table.err(name, f"expected an array of numbers, got {type(value).__name__} {value!r}")
    if length is not None and len(value) != length:
        raise table.err(name, f"expected {length} values, got {len(value)}")
    return tuple(number(v, table, f"{name}[{i + 1}]") for i, v in enumerate(value))


def matrix(value: Any, rows: int, cols: int, table: Table, name: str) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list) or len(value) != rows:
        got = len(value) if isinstance(value, list) else type(value).__name__
        raise table.err(name, f"expected {rows} arrays of {cols} numbers, got {got}")
    return tuple(vector(row, cols, table, f"{name}[{i + 1}]") for i, row in enumerate(value))


def unknown(name: str, data: Any, source: str, path: str) -> Unknown:
    t = Table(data, source, path)
    true = t.number("true", required=False)
    lower = t.number("lower", required=False)
    upper = t.number("upper", required=False)
    abs_bound = t.number("abs_bound", required=False)
    sign_text = t.string("sign", required=False)
    nominal = t.number("nominal", required=False)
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
    for what, v in (("true", true), ("nominal", nominal)):
        if v is not None and ((lower is not None and v < lower) or (upper is not None and v > upper)):
            raise SpecError(f"{what} value {v!r} violates its own known bounds [{lower}, {upper}]", source, path)
    return Unknown(name, true, lower, upper, sign, nominal)


def unknown_list(t: Table, name: str, length: int | None) -> tuple[Unknown, ...]:
    value = t.raw(name)
    if not isinstance(value, list) or not value:
        raise t.err(name, f"expected a non-empty array of tables, got {value!r}")
    if length is not None and len(value) != length:
        raise t.err(name, f"expected {length} entries, got {len(value)}")
    return tuple(unknown(f"{name}_{i + 1}", v, t.source, f"{t.key(name)}[{i + 1}]") for i, v in enumerate(value))


def expressions(value: Any, t: Table, name: str) -> tuple[tuple[str, ...], ...]:
    if not isinstance(value, list) or not value:
        raise t.err(name, f"expected an array of columns (arrays of expression strings), got {value!r}")
    cols = []
    for j, col in enumerate(value):
        if not isinstance(col, list) or not all(isinstance(e, str) for e in col):
            raise t.err(f"{name}[{j + 1}]", f"expected an array of expression strings, got {col!r}")
        cols.append(tuple(col))
    return tuple(cols)


def positive(t: Table, key: str, value: float | str | tuple[float | str, ...]) -> None:
    for v in value if isinstance(value, tuple) else (value,):
        if not isinstance(v, str) and v <= 0:  # "auto": the tool's, checked when it is chosen
            raise t.err(key, f"must be positive, got {v!r}")


#: ``gamma = "auto"``: the tool sizes each learning rate (or one entry of an array).
AUTO = "auto"
#: ``theta_hat = "nominal"``: each initial estimate from the unknowns' nominal values.
NOMINAL = "nominal"


def _numbers_or(t: Table, name: str, length: int | None, word: str, required: bool = True) -> tuple | None:
    """An array of numbers of which any entry (or the whole, as one string) may be ``word``."""
    value = t.raw(name, required)
    if value is None:
        return None
    if value == word:
        if length is None:
            raise t.err(name, f"{word!r} needs the array's length, which this key does not fix")
        return (word,) * length
    if isinstance(value, list) and any(v == word for v in value):
        if length is not None and len(value) != length:
            raise t.err(name, f"expected {length} values, got {len(value)}")
        return tuple(v if v == word else number(v, t, f"{name}[{i + 1}]") for i, v in enumerate(value))
    if isinstance(value, str):
        raise t.err(name, f"expected an array of numbers or {word!r}, got {value!r}")
    return vector(value, length, t, name)


def learning_rates(t: Table, name: str, length: int | None, required: bool = True) -> tuple | None:
    """Learning rates: numbers, ``"auto"`` (every one) or an array mixing numbers and ``"auto"``."""
    return _numbers_or(t, name, length, AUTO, required)


def initial_estimates(t: Table, name: str, length: int | None, required: bool = True) -> tuple | None:
    """Initial estimates: numbers, ``"nominal"`` (every one) or an array mixing numbers and ``"nominal"``."""
    return _numbers_or(t, name, length, NOMINAL, required)


def projection(t: Table, design: dict[str, object], n: int) -> None:
    """Optional ``projection = [[lo, hi], ...]``: a box per estimate, beyond the report."""
    value = t.raw("projection", required=False)
    if value is None:
        return
    box = matrix(value, n, 2, t, "projection")
    for i, (lo, hi) in enumerate(box):
        if not lo < hi:
            raise t.err(f"projection[{i + 1}]", f"needs lower < upper, got [{lo!r}, {hi!r}]")
    design["projection"] = box


ROBUST_KINDS = ("sigma", "dead_zone")


def robust(t: Table, n: int) -> Mapping[str, Any]:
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
        positive(t, "sigma", out["sigma"])
        out["theta_0"] = t.numbers("theta_0", n)
    else:
        width = t.number("width", required=False)
        counts = t.number("width_counts", required=False)
        if (width is None) == (counts is None):
            raise t.err("width", "give exactly one of width (in the position's unit) and width_counts")
        key = "width" if counts is None else "width_counts"
        positive(t, key, width if counts is None else counts)
        out[key] = width if counts is None else counts
    t.done()
    return MappingProxyType(out)


def one_position(
    root: Table, names: tuple[str, ...]
) -> tuple[Mapping[str, Unknown], Mapping[str, object], Mapping[str, object]]:
    """[unknowns], [design] and [initial] of a plant with one position and len(names) estimates."""
    unknowns_t = root.table("unknowns")
    unknowns = {n: unknown(n, unknowns_t.raw(n), root.source, f"unknowns.{n}") for n in names}
    unknowns_t.done()
    design_t = root.table("design")
    design: dict[str, Any] = {k: design_t.number(k) for k in ("alpha", "eta", "lambda")}
    design["gamma"] = learning_rates(design_t, "gamma", len(names))
    for k, v in design.items():
        positive(design_t, k, v)
    projection(design_t, design, len(names))
    robust_t = design_t.table("robust", required=False)
    if robust_t is not None:
        design["robust"] = robust(robust_t, len(names))
    design_t.done()
    init_t = root.table("initial")
    initial: dict[str, Any] = {k: init_t.number(k) for k in ("x1", "x2", "z")}
    initial["theta_hat"] = initial_estimates(init_t, "theta_hat", len(names))
    init_t.done()
    return unknowns, design, initial
