"""A package's interface loaded on demand: the ``__getattr__`` and ``__dir__`` of its ``_LAZY`` table (PEP 562)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_names(package: str, table: dict[str, str],
               namespace: Mapping[str, object]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:  # fmt: skip
    """The module ``__getattr__`` and ``__dir__`` that offer ``table``'s names of ``package``.

    ``table`` maps a name to the module defining it (``"module"``), to ``"=module"`` for a module of the
    package offered as a name, or to ``"module:attr"`` for a name two modules define, offered apart.
    Nothing is cached, so a test's monkeypatch of the defining module is seen.

    Examples
    --------
    >>> getattr_, dir_ = lazy_names("adaptive_of.core", {"dac": "quantize"}, {})
    >>> getattr_("dac").__name__, dir_()
    ('dac', ['dac'])
    """

    def attribute(name: str) -> Any:
        where = table.get(name)
        if where is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        if where.startswith("="):
            return importlib.import_module(f"{package}.{where[1:]}")
        module, _, attr = where.partition(":")
        return getattr(importlib.import_module(f"{package}.{module}"), attr or name)

    def names() -> list[str]:
        return sorted(set(namespace) | set(table))

    return attribute, names
