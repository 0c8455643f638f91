"""A design's fixed-point step over prove-c's envelope: planned once per spec, its error bound measured.

The integer step's formats come from the ranges prove-c proves the floating-point step over
(:func:`adaptive_of.verify.prove_c.envelope`: the nominal C loop, the certificate's box, the
projection box, widened), each bound rounded outward to three significant digits so that the
last bits of a simulation on another machine do not change the generated C. This module is the
one place that joins the two; the code generator, the loops and the MCU replay take the
resulting :class:`adaptive_of.codegen.fixed_step.FixedStep`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..codegen import WORDS, FixedStep, OutputBounds, Ranges, build_step, error_table, plan
from ..core import Result, SpecError
from ..pipeline import Derivation
from ..spec import Spec

if TYPE_CHECKING:  # annotations only
    from .step_errors import StepErrors

_PLANS: dict[tuple, FixedStep] = {}


def ranges(d: Derivation | Spec | str | Path) -> Ranges:
    """prove-c's envelope of a design as the ranges of its fixed-point step (rounded outward)."""
    from .prove_c import envelope, fixed_ranges

    return fixed_ranges(envelope(d))


def fixed_step(d: Derivation | Spec | str | Path, real: str = "q31") -> FixedStep:
    """The design's fixed-point step (``q31``: 32-bit words), planned over prove-c's envelope; cached per spec.

    Raises
    ------
    SpecError
        For an unknown word length, or a spec without [target].
    FixedPointError
        When a value of the law does not fit the word (naming it and its range).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> fx = aof.fixed_step("pendulum")
    >>> fx.real, max(fx.errors["u_sat"]) < 1e-4  # the command's proven error, in DAC codes
    ('q31', True)
    """
    from .prove_c import _derivation

    if real not in WORDS:
        raise SpecError(f"a fixed-point real is one of {', '.join(WORDS)}, got {real!r}")
    d = _derivation(d)
    spec = d.spec
    if spec.target is not None:
        spec.target.require(real, spec.name)
    key = (spec.sha256, spec.source, repr(spec), real)
    if key not in _PLANS:
        _PLANS[key] = plan(build_step(d.design), ranges(d), real)
    return _PLANS[key]


@dataclass(frozen=True)
class ErrorReport(Result):
    """The fixed-point step's proven error bound beside the largest error measured at random envelope points."""

    design: str
    real: str
    points: int
    outputs: Mapping[str, OutputBounds]


def error_report(fx: FixedStep, points: int = 100_000, seed: int = 0) -> ErrorReport:
    """Each output's bound, the measured maximum at ``points`` envelope points, and their ratio."""
    return ErrorReport(fx.step.prefix, fx.real, points, error_table(fx, points, seed))


def step_errors(fx: FixedStep) -> StepErrors:
    """The fixed-point step's proven bounds as the certificate's bounded errors of the command and the next states.

    The command's bound is that of the saturated command (DAC codes, before the DAC rounds it);
    a state's next value differs from the exact law's by its increment's error (the accumulator
    adds exactly).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> from adaptive_of.verify import fixed_step_errors
    >>> errors = fixed_step_errors(aof.fixed_step("pendulum"))  # aof.certify(..., step_errors=errors) takes them
    >>> sorted(errors.states)
    ['theta_hat_1', 'theta_hat_2', 'z']
    """
    from .certify import StepErrors

    states = dict(zip(fx.step.state_names, fx.errors["dxc"], strict=True))
    source = f"the {fx.real} fixed-point step: its proven error over prove-c's envelope ({fx.ranges.source})"
    return StepErrors(command=tuple(fx.errors["u_sat"]), states=states, source=source)
