"""Plant class ``equations``: the plant written as equations, classified and designed by the matching procedure."""

from .procedure import PLANT_CLASS, Obstruction, rest_of

__all__ = ["PLANT_CLASS", "Obstruction", "rest_of"]
