"""Symbols of a design and their signal roles (measured, unmeasured, controller state, ...)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum

import casadi as ca


class Role(Enum):
    """What the controller may know of a symbol."""

    MEASURED = "measured"
    UNMEASURED = "unmeasured"
    CONTROLLER_STATE = "controller state"
    KNOWN_PARAMETER = "known parameter"
    UNKNOWN_PARAMETER = "unknown parameter"

    @property
    def available(self) -> bool:
        """May a realizable law depend on a symbol of this role?"""
        return self not in (Role.UNMEASURED, Role.UNKNOWN_PARAMETER)


@dataclass(frozen=True, eq=False)
class Symbol:
    """One scalar symbol: its display name (``x1`` or ``x1[2]``), role and CasADi SX."""

    name: str
    role: Role
    sx: ca.SX
    group: str


def element_names(name: str, n: int | None) -> list[str]:
    """Display names of a scalar (``n is None``) or of the 1-based elements of a vector."""
    return [name] if n is None else [f"{name}[{i + 1}]" for i in range(n)]


class SymbolTable:
    """All base symbols of a design, scalar or vector, each element with a role."""

    def __init__(self) -> None:
        self._elements: dict[str, Symbol] = {}
        self._groups: dict[str, ca.SX] = {}
        self._vectors: set[str] = set()

    def add(self, name: str, role: Role, n: int | None = None) -> ca.SX:
        """Create a scalar (``n is None``) or an n-vector symbol with one role."""
        if name in self._groups:
            raise ValueError(f"symbol {name!r} defined twice")
        sxs = []
        for el in element_names(name, n):
            sx = ca.SX.sym(el)
            self._elements[el] = Symbol(el, role, sx, name)
            sxs.append(sx)
        value = ca.vertcat(*sxs)
        self._groups[name] = value
        if n is not None:
            self._vectors.add(name)
        return value

    def __getitem__(self, name: str) -> ca.SX:
        return self._groups[name]

    def __contains__(self, name: str) -> bool:
        return name in self._groups

    def element(self, name: str) -> Symbol:
        return self._elements[name]

    def has_element(self, name: str) -> bool:
        return name in self._elements

    def elements(self) -> Iterator[Symbol]:
        return iter(self._elements.values())

    def groups(self) -> dict[str, ca.SX]:
        return dict(self._groups)

    @property
    def vectors(self) -> frozenset[str]:
        return frozenset(self._vectors)

    def of_role(self, role: Role) -> list[Symbol]:
        return [s for s in self._elements.values() if s.role is role]
