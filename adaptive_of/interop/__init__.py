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


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "ControlSystems",
    "to_control",
]
