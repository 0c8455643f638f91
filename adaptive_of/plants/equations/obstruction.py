"""What the equations class says when no procedure applies: the offending term, its equation, the assumption."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ...core import DesignError

LINEAR_VELOCITY = "the method needs velocity to enter linearly (report Ch. 3 assumption W(x2) = M x2, conclusion)"
SCALAR_VELOCITY = (
    "the method needs velocity to enter linearly, or as an odd non-decreasing function of it alone, weighted by an "
    "unknown >= 0 (the sector step of Ch. 4's friction tanh(a x2); report eqs 2.1, 4.6 and 4.30, conclusion)"
)
AXIS_SECTOR = (
    "the sector step of Ch. 4 takes, on several axes, an odd non-decreasing function of each axis's own velocity "
    "alone, on axes whose terms are of their own position (report eqs 4.6, 4.30, per axis)"
)
LINEAR_PARAMETERS = "the method needs the unknowns to enter linearly, as theta* times a regressor (report eqs 2.1, 3.1)"
NO_DRIFT = (
    "the report's plants have no known drift: every term of F carries an unknown (report eqs 2.1, 3.1, 4.6); "
    "the tool treats a known drift for n = 1 (cancelled through a known gain, else one more regressor) and for "
    "several axes through unknown gains (one more regressor): give it an unknown"
)
INPUT = (
    "the method needs one input per velocity, x2' = F + G u with G constant and diagonal (report eq 3.1, conclusion)"
)
UNACTUATED = (
    "the method needs one input per velocity, x2' = F + G u with G constant and diagonal (report eq 3.1, "
    "conclusion): an underactuated plant is outside it"
)
GAIN_CH4 = (
    "report Ch. 4 divides by an unknown input gain b only for the friction form -c x2 - f tanh(a x2) + b u (eq 4.6)"
)


class Obstruction(DesignError):  # noqa: N818 - the issue names it so; it is a DesignError
    """The equations are outside the method: one term breaks one of the report's assumptions (exit 1).

    Parameters
    ----------
    equation : str
        The spec key of the equation, e.g. ``x2_dot[1]``.
    term : str
        The offending term in the spec syntax, e.g. ``p_1*x2[2]*x2[3]``.
    reason : str
        What is wrong with the term, e.g. ``is quadratic in the unmeasured velocity``.
    assumption : str
        The report's assumption it breaks, with its reference.
    rest : dict, optional
        What the rest of the equations (without the offending terms) gives: see :func:`rest_of`.
    others : tuple of str, optional
        The other offending terms, each ``equation: term reason`` (all are named, the first in full).
    """

    def __init__(
        self,
        equation: str,
        term: str,
        reason: str,
        assumption: str,
        rest: dict | None = None,
        others: tuple[str, ...] = (),
    ):
        self.equation = equation
        self.term = term
        self.reason = reason
        self.assumption = assumption
        self.rest = rest
        self.others = others
        self.design: str | None = None  # the spec's name, set by build
        message = f"{equation}: {term} {reason}; {assumption}"
        if others:
            message += f"; also {'; '.join(others)}"
        if rest is not None:
            message += f"; {rest['message']}"
        self.message = message
        super().__init__(message)

    def as_dict(self) -> dict[str, Any]:
        """The ``obstruction`` object of ``derive --json``: equation, term, reason, assumption, message, rest."""
        return {
            "equation": self.equation,
            "term": self.term,
            "reason": self.reason,
            "assumption": self.assumption,
            "message": self.message,
            "others": list(self.others),
            "rest": self.rest,
        }


@dataclass(frozen=True)
class Problem:
    """An offending term (or input gain) and why."""

    eq: int
    term: str
    reason: str
    assumption: str
    removable: bool  # dropping it leaves a plant that may still be designed
