"""Plant classes as plugins: the protocol each class module implements, and the registry the generic layers use.

The generic layers (spec reading, codegen, simulation, summaries, plots, reports) know a plant
class only through :class:`PlantClass`. The built-in classes are modules named in
:data:`BUILTIN_MODULES`, imported by name on first use, so that no generic module imports a
class module; a user registers a class of their own with :func:`register_plant_class`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import casadi as ca

from .errors import SpecError

if TYPE_CHECKING:  # the types only; importing them here at run time would be circular
    from matplotlib.figure import Figure

    from .design import Design
    from .spec import Spec, _Table


@dataclass(frozen=True, eq=False)
class PlantModel:
    r"""The plant's own equations for simulation: :math:`\dot x_1 = x_2,\ \dot x_2 = a(x_1, x_2, u, p)`.

    Parameters
    ----------
    x1, x2, u : casadi.SX
        Column symbols of the position, velocity and input (``n`` each).
    p : casadi.SX
        Column of the plant parameters (possibly empty); their values are ``p_values``.
    accel : casadi.SX
        The acceleration, ``n`` entries, in ``x1, x2, u, p``.
    p_names, p_values : tuple
        Name and the spec's true value of each entry of ``p``.
    """

    x1: ca.SX
    x2: ca.SX
    u: ca.SX
    p: ca.SX
    accel: ca.SX
    p_names: tuple[str, ...] = ()
    p_values: tuple[float, ...] = ()

    @property
    def n(self) -> int:
        return int(self.x1.numel())


@dataclass(frozen=True)
class Claim:
    """One claim of a run (the report's, or the user's), whether it holds and the number behind it."""

    claim: str
    holds: bool
    value: str

    def as_dict(self) -> dict[str, Any]:
        return {"claim": self.claim, "holds": bool(self.holds), "value": self.value}


@runtime_checkable
class PlantClass(Protocol):
    """What a plant class provides: its spec tables, its design, its equations, its claims.

    Attributes
    ----------
    name : str
        The ``[plant] class`` value.
    description : str
        One line for listings.
    """

    name: str
    description: str

    def read(self, root: _Table, plant: _Table) -> tuple[dict, dict, dict, dict]:
        """Consume the class's keys: returns (plant data, unknowns, design numbers, initial values)."""

    def build(self, spec: Spec) -> Design:
        """The symbolic design (laws, field, Lyapunov claims, constraints)."""

    def model(self, spec: Spec) -> PlantModel:
        """The plant's equations with its parameters, for the simulated target."""

    def claims(self, run: Any, summary: dict[str, Any]) -> list[Claim]:
        """The claims a run is measured against (may be empty)."""


@dataclass(frozen=True)
class SimplePlantClass:
    """A plant class made of plain functions (the built-in classes are instances).

    Parameters
    ----------
    name, description : str
        The class name used in specs, and one line for listings.
    read, build, model : callable
        See :class:`PlantClass`.
    claims : callable, optional
        ``(run, summary) -> list[Claim]``; none by default.
    figure : callable, optional
        ``run -> (Figure, title)`` of the class's own summary figure (the report's counterpart).
    figure_ref : callable, optional
        ``spec -> str | None``: the report figure a spec reproduces, for titles.
    baselines : callable, optional
        ``design -> {name: runner}`` of comparison controllers, where the class has them.
    estimate_names : callable, optional
        ``spec -> list[str]``: what each estimate stands for (``c/b``), for legends.
    """

    name: str
    description: str
    read: Callable[..., tuple[dict, dict, dict, dict]]
    build: Callable[..., Any]
    model: Callable[..., PlantModel]
    claims: Callable[..., list[Claim]] = field(default=lambda run, summary: [])
    figure: Callable[..., Figure] | None = None
    figure_ref: Callable[..., str | None] = field(default=lambda spec: None)
    baselines: Callable[..., dict[str, Any]] | None = None
    estimate_names: Callable[..., list[str]] | None = None


#: The modules of the built-in classes, imported by name on first use.
BUILTIN_MODULES = {
    "scalar": "adaptive_of.scalar",
    "coupled": "adaptive_of.coupled",
    "rotor_friction": "adaptive_of.friction",
    "equations": "adaptive_of.equations",
}

_REGISTRY: dict[str, Any] = {}


def register_plant_class(plant_class: Any) -> Any:
    """Make a plant class available to specs by its ``name``; returns it (usable as a decorator).

    Parameters
    ----------
    plant_class : PlantClass
        An object with ``name``, ``read``, ``build`` and ``model`` (see :class:`SimplePlantClass`).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> cls = aof.plants.get("scalar")
    >>> cls.name
    'scalar'
    """
    for attr in ("name", "read", "build", "model"):
        if not hasattr(plant_class, attr):
            raise TypeError(f"a plant class needs {attr!r}; got {plant_class!r}")
    _REGISTRY[plant_class.name] = plant_class
    return plant_class


def names() -> list[str]:
    """Every known class name: the built-ins and the registered ones."""
    return sorted(set(BUILTIN_MODULES) | set(_REGISTRY))


def get(name: str) -> Any:
    """The plant class of this name.

    Raises
    ------
    SpecError
        If no such class exists.
    """
    if name not in _REGISTRY and name in BUILTIN_MODULES:
        module = importlib.import_module(BUILTIN_MODULES[name])
        register_plant_class(module.PLANT_CLASS)
    if name not in _REGISTRY:
        raise SpecError(f"expected one of {', '.join(names())}, got {name!r}", key="plant.class")
    return _REGISTRY[name]


def claims_of(spec: Spec, run: Any, summary: dict[str, Any]) -> list[Claim]:
    """The claims of a run, from its plant class."""
    return list(get(spec.plant_class).claims(run, summary))
