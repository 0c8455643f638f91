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
]
