"""Plant class ``rigid_body``: rate-free attitude control of a rigid body of unknown inertia (Tayebi 2008)."""

from .procedure import PLANT_CLASS

__all__ = ["PLANT_CLASS"]
