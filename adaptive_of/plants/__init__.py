r"""Plant classes as plugins: the protocol, the registry, and the built-in classes (one module or package each).

The interface other packages import (``from adaptive_of.plants import NAME``; the architecture test forbids reaching
into a module from outside):

- ``authority_constraint``: The constraint ``u_min < u_hold < u_max`` of a one-sided (asymmetric) actuator; None for
  a symmetric one.
- ``Claim``: One claim of a run (the report's, or the user's), its verdict and the number behind it.
- ``claims_of``: The claims of a run, from its plant class; a run that ended at its first sample has one, failed.
- ``FIGURES``: The figures a class may name a report figure for: one run's overview, and the modes compared.
- ``get``: The plant class of this name.
- ``HEADLINE_DESIGN``: The shipped design that bench and the documentation measure (a velocity-tracking rotor at 1
  kHz).
- ``HOOKS``: The hooks every plant class has (checked when a class is registered).
- ``names``: Every known class name: the built-ins and the registered ones.
- ``not_yet``: What an asymptotic claim not yet met in this run says: the rate its error shrinks at, the rate that
  would have met it by the run's end, and when it would be met at the measured rate.
- ``PlantClass``: What a plant class provides: its spec tables, its design, its equations, its claims, its extras.
- ``PlantModel``: The plant's own equations for simulation: :math:`\dot x_1 = x_2,\ \dot x_2 = a(x_1, x_2, u, p)`.
- ``register_plant_class``: Make a plant class available to specs by its ``name``; returns it (usable as a
  decorator).
- ``RunNumbers``: What a plant class's claims read of a run's summary (:class:`adaptive_of.sim.RunSummary` is one).
- ``scaling_spec_text``: A generated spec of ``n`` coupled axes (the Ch.
- ``shrinking``: Is the error's envelope shrinking: its largest value over the last quarter of the run at least 2 %
  below that over the quarter before?
- ``SimplePlantClass``: A plant class made of plain functions (the built-in classes are instances).
"""

from .protocol import FIGURES, HOOKS, Claim, PlantClass, PlantModel, RunNumbers, SimplePlantClass
from .registry import HEADLINE_DESIGN, claims_of, get, names, register_plant_class


def scaling_spec_text(n: int) -> str:
    """A generated spec of ``n`` coupled axes (the Ch. 3 class), for measuring derive against the number of axes."""
    from .coupled import scaling_spec_text as text

    return text(n)


# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "authority_constraint": "authority",
    "not_yet": "claims",
    "shrinking": "claims",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "Claim",
    "FIGURES",
    "HEADLINE_DESIGN",
    "HOOKS",
    "PlantClass",
    "PlantModel",
    "RunNumbers",
    "SimplePlantClass",
    "authority_constraint",
    "claims_of",
    "get",
    "names",
    "not_yet",
    "register_plant_class",
    "scaling_spec_text",
    "shrinking",
]
