"""Bounded additive errors of the step's outputs (round-off, fixed point), as the certificate takes them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..core import JSONObject, Result


@dataclass(frozen=True)
class StepErrors(Result):
    """Bounded additive errors of the controller step's outputs: how a round-off or fixed-point bound enters.

    The certificate's map is the step in exact arithmetic (the CasADi Function the C is generated
    from). What a target computes differs from it: the double or float C by its round-off, a q31
    fixed-point step by its format. A bound of that difference, per output, given here, enters the
    map as one more bounded input, so that every claim of the certificate holds for every error
    within it (the proof's box is proven for all of them; the linearised ``bounds`` add their
    response to it):

    * ``command[i]``: the error of command ``i`` in DAC codes before the DAC rounds it, ``|e| <=
      command[i]``; the plant receives ``(u_sat + e + q_dac) * u_per_dac`` with the DAC's own
      ``q_dac`` in [-1/2, 1/2]. Empty: no error beyond the DAC's half code.
    * ``states[name]``: the error of the next value of controller state ``name`` (a name of
      ``Step.state_names``: ``"z"``, ``"theta_hat_1"``, ...), in the state's own unit, ``|e| <=
      states[name]``. A state not named: none.
    * ``source``: what the bounds come from (printed with the certificate).

    Use: ``aof.certify(d, step_errors=StepErrors(command=(0.02,), states={"z": 1e-12}, source="round-off of
    the double step"))``. The bounds are validated against the design's step (one per command, names
    it has, finite and non-negative); a bad one raises ``ValueError`` naming it.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> aof.StepErrors(command=(0.5,), source="the DAC's rounding").command
    (0.5,)
    """

    command: tuple[float, ...] = ()
    states: Mapping[str, float] = field(default_factory=dict)
    source: str = ""

    def command_bounds(self, nu: int) -> np.ndarray:
        """The command bound of each of ``nu`` commands (zeros when none was given)."""
        if not self.command:
            return np.zeros(nu)
        if len(self.command) != nu:
            raise ValueError(f"step_errors.command has {len(self.command)} bounds; the step has {nu} commands")
        return np.array([_bound("command", i, v) for i, v in enumerate(self.command)])

    def state_bounds(self, names: Sequence[str]) -> np.ndarray:
        """The bound of each named state's next value, in the order of ``names`` (0 for a state not given)."""
        unknown = sorted(set(self.states) - set(names))
        if unknown:
            raise ValueError(f"step_errors.states names {unknown}; the step's states are {', '.join(names)}")
        return np.array([_bound("states", n, self.states.get(n, 0.0)) for n in names])

    def as_dict(self) -> JSONObject:
        """JSON-ready: the command bounds, the states' bounds, the source."""
        return {"command": list(self.command), "states": dict(self.states), "source": self.source}


def _bound(what: str, key: object, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"step_errors.{what}[{key!r}] must be a finite bound >= 0, got {value!r}")
    return v


__all__ = ["StepErrors"]
