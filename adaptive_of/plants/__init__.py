"""Plant classes as plugins: the protocol, the registry, and the built-in classes (one module or package each)."""

from .protocol import FIGURES, HOOKS, Claim, PlantClass, PlantModel, SimplePlantClass
from .registry import HEADLINE_DESIGN, claims_of, get, names, register_plant_class

__all__ = [
    "FIGURES",
    "HEADLINE_DESIGN",
    "HOOKS",
    "Claim",
    "PlantClass",
    "PlantModel",
    "SimplePlantClass",
    "claims_of",
    "get",
    "names",
    "register_plant_class",
    "scaling_spec_text",
]


def scaling_spec_text(n: int) -> str:
    """A generated spec of ``n`` coupled axes (the Ch. 3 class), for measuring derive against the number of axes."""
    from .coupled import scaling_spec_text as text

    return text(n)
