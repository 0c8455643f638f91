"""The registry of plant classes: the built-in ones, and those a user registers by name."""

from __future__ import annotations

from typing import Any

from ..core import SpecError
from .coupled import PLANT_CLASS as _COUPLED
from .equations import PLANT_CLASS as _EQUATIONS
from .protocol import HOOKS, Claim, PlantClass, RunNumbers
from .rigid_body import PLANT_CLASS as _RIGID_BODY
from .rotor_friction import PLANT_CLASS as _ROTOR_FRICTION
from .scalar import PLANT_CLASS as _SCALAR

_REGISTRY: dict[str, PlantClass] = {c.name: c for c in (_SCALAR, _COUPLED, _ROTOR_FRICTION, _EQUATIONS, _RIGID_BODY)}

#: The shipped design that bench and the documentation measure (a velocity-tracking rotor at 1 kHz).
HEADLINE_DESIGN = "cmg_rotor"


def register_plant_class(plant_class: Any) -> Any:
    """Make a plant class available to specs by its ``name``; returns it (usable as a decorator).

    Parameters
    ----------
    plant_class : PlantClass
        An object with every hook of :class:`~adaptive_of.plants.PlantClass` (a
        :class:`~adaptive_of.plants.SimplePlantClass` gives the optional ones defaults).

    Raises
    ------
    TypeError
        Naming the first missing hook.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> cls = aof.plants.get("scalar")
    >>> cls.name
    'scalar'
    """
    for attr in ("name", "description", *HOOKS):
        if not hasattr(plant_class, attr):
            raise TypeError(f"a plant class needs {attr!r}; got {plant_class!r}")
    for attr in HOOKS:
        if not callable(getattr(plant_class, attr)):
            raise TypeError(f"a plant class's {attr!r} must be callable; got {plant_class!r}")
    _REGISTRY[plant_class.name] = plant_class
    return plant_class


def names() -> list[str]:
    """Every known class name: the built-ins and the registered ones."""
    return sorted(_REGISTRY)


def get(name: str) -> PlantClass:
    """The plant class of this name.

    Raises
    ------
    SpecError
        If no such class exists.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> scalar = aof.plant_class("scalar")
    >>> scalar.name, isinstance(scalar, aof.PlantClass)
    ('scalar', True)
    """
    if name not in _REGISTRY:
        raise SpecError(f"expected one of {', '.join(names())}, got {name!r}", key="plant.class")
    return _REGISTRY[name]


def claims_of(spec: Any, run: Any, summary: RunNumbers) -> list[Claim]:
    """The claims of a run, from its plant class; a run that ended at its first sample has one, failed."""
    t = run.columns["t"]
    if len(t) < 2:  # the integrator failed at once: no trend, no tail to measure a class's claims on
        at = float(t[0]) if len(t) else summary.diverged_at
        why = "the integrator failed at the first step: a finite-time escape or a non-finite field"
        return [Claim("the run gets past its first sample", False, f"it ended at t = {at} ({why})")]
    return list(get(spec.plant_class).claims(run, summary))
