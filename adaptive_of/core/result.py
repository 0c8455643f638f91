"""Typed results: the one mixin that gives a frozen dataclass its JSON (``as_dict``), notebook view and table."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from typing import TypeAlias, Union

from . import escape
from .errors import require

#: A value JSON can write: what :meth:`Result.as_dict` returns is an object of these.
JSONValue: TypeAlias = Union[str, int, float, bool, None, list["JSONValue"], "JSONObject"]
#: A JSON object (``--json``, ``summary.json``): the only string-keyed mapping a result hands out, at the I/O end.
JSONObject: TypeAlias = dict[str, JSONValue]


def plain(value: object) -> JSONValue:
    """``value`` as JSON data: results by their ``as_dict``, mappings with string keys, tuples as lists.

    Numpy scalars become Python's; non-finite floats stay (the writer, :func:`escape.json_text`, decides).

    Examples
    --------
    >>> from adaptive_of.core import plain
    >>> plain({"a": (1, 2.5), 3: None})
    {'a': [1, 2.5], '3': None}
    """
    if value is None or isinstance(value, (bool, str, int, float)):
        return value
    if isinstance(value, Result):
        return value.as_dict()
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    item = getattr(value, "item", None)  # a numpy scalar or 0-d array
    if callable(item) and getattr(value, "shape", None) == ():
        return plain(item())
    tolist = getattr(value, "tolist", None)  # a numpy array
    if callable(tolist):
        return plain(tolist())
    raise TypeError(f"{type(value).__name__} has no JSON form: {value!r}")


def _cell(value: JSONValue) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (dict, list)):
        return escape.markdown(json.dumps(value, default=str))
    return escape.markdown(str(value))


class Result:
    """What every typed result of the tool offers, for a frozen dataclass that inherits it.

    ``as_dict()`` is its JSON object (the CLI's ``--json`` and the files a command writes); by default each
    field by its name (fields declared with ``metadata={"json": False}`` left out), a result that writes
    another layout overrides it. ``_repr_markdown_()`` shows it in a notebook as a table of the JSON's
    top-level entries, every text through the Markdown escaping layer. ``to_pandas()`` is a
    ``pandas.DataFrame`` of :meth:`rows` (pandas optional: ``pip install 'adaptive-of[pandas]'``).

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> from adaptive_of.core import Result
    >>> @dataclass(frozen=True)
    ... class Peak(Result):
    ...     signal: str
    ...     value: float
    >>> Peak("u", 2.5).as_dict()
    {'signal': 'u', 'value': 2.5}
    >>> print(Peak("u", 2.5)._repr_markdown_())
    **Peak**
    <BLANKLINE>
    | | |
    |---|---|
    | signal | u |
    | value | 2\\.5 |
    """

    def as_dict(self) -> JSONObject:
        """The result as a JSON object (see the class)."""
        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)  # type: ignore[arg-type]
                if f.metadata.get("json", True)}  # fmt: skip

    def rows(self) -> list[JSONObject]:
        """The rows of :meth:`to_pandas`: by default one, the JSON's top-level entries."""
        return [self.as_dict()]

    def to_pandas(self) -> object:
        """A ``pandas.DataFrame`` of :meth:`rows` (raises MissingExtraError without pandas)."""
        pandas = require("pandas", "pandas")
        return pandas.DataFrame(self.rows())  # type: ignore[attr-defined]

    def _repr_markdown_(self) -> str:
        lines = [f"**{escape.markdown(type(self).__name__)}**", "", "| | |", "|---|---|"]
        lines += [f"| {escape.markdown(k)} | {_cell(v)} |" for k, v in self.as_dict().items()]
        return "\n".join(lines)
