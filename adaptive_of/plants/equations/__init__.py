"""Plant class ``equations``: the plant written as equations, classified and designed by the matching procedure.

The modules, in the order the class uses them: ``syntax`` (the user's syntax trees), ``classify``
(reading the equations, the input gains, each term by how it meets the velocity), ``plan`` (the
procedure that fits, its parameters and their bounds), ``obstruction`` (what is said when none
fits) and ``procedure`` (the class's hooks: read, build, model, claims, and the rest of an
obstructed plant).
"""

from .obstruction import Obstruction
from .procedure import PLANT_CLASS, rest_of

__all__ = ["PLANT_CLASS", "Obstruction", "rest_of"]
