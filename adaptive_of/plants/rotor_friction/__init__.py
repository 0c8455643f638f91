"""Plant class ``rotor_friction`` (report Ch. 4): the design procedure and the baseline controllers."""

from .procedure import PLANT_CLASS

__all__ = ["PLANT_CLASS"]
