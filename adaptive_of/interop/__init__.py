"""Into the engineer's other tools: FMUs run in FMPy, the loop as python-control systems.

The interface other packages import (``from adaptive_of.interop import NAME``; the architecture test forbids
reaching into a module from outside):

- ``ControlSystems``: A design's loop in python-control.
- ``to_control``: The design's loop as python-control systems (see :class:`ControlSystems`).
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "ControlSystems": "control",
    "to_control": "control",
}


def __getattr__(name: str):  # noqa: ANN202 - the interface's names on demand
    import importlib

    where = _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if where.startswith("="):  # a module of the package offered as a name
        return importlib.import_module(f"{__name__}.{where[1:]}")
    module, _, attr = where.partition(":")  # "module:attr": a name two modules define, offered apart
    return getattr(importlib.import_module(f"{__name__}.{module}"), attr or name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ControlSystems",
    "to_control",
]
