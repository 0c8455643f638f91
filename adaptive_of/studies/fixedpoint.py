"""A design's fixed-point step over prove-c's envelope: planned once per spec, its error bound measured.

The integer step's formats come from the ranges prove-c proves the floating-point step over
(:func:`adaptive_of.studies.prove_c.envelope`: the nominal C loop, the certificate's box, the
projection box, widened), each bound rounded outward to three significant digits so that the
last bits of a simulation on another machine do not change the generated C. This module is the
one place that joins the two; the code generator, the loops and the MCU replay take the
resulting :class:`adaptive_of.codegen.fixed_step.FixedStep`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..codegen.fixed_step import WORDS, FixedStep, Ranges, measure, plan
from ..codegen.step import build_step
from ..core.errors import SpecError
from ..pipeline.results import Derivation
from ..spec.model import Spec

#: Significant decimal digits the envelope's bounds are rounded outward to.
DIGITS = 3
_PLANS: dict[tuple, FixedStep] = {}


def _outward(lo: float, hi: float) -> tuple[float, float]:
    """[lo, hi] widened to DIGITS significant digits at its larger end's scale (a nicer, reproducible box)."""
    m = max(abs(lo), abs(hi))
    if m == 0.0:
        return lo, hi
    q = 10.0 ** (math.floor(math.log10(m)) - DIGITS + 1)
    return math.floor(lo / q) * q, math.ceil(hi / q) * q


def ranges(d: Derivation | Spec | str | Path) -> Ranges:
    """prove-c's envelope of a design as the ranges of its fixed-point step (rounded outward)."""
    from .prove_c import envelope

    env = envelope(d)
    states = {k: _outward(*v) for k, v in env.states.items()}
    where = "the nominal C loop, the certificate and the projection box, widened"
    if env.sources and all("declared" in str(v) for k, v in env.sources.items() if k in env.states):
        where = "the spec's [envelope]"
    return Ranges(states, tuple(env.position), tuple(env.max_change), where)


def fixed_step(d: Derivation | Spec | str | Path, real: str = "q31") -> FixedStep:
    """The design's fixed-point step (``q31``: 32-bit words), planned over prove-c's envelope; cached per spec.

    Raises
    ------
    SpecError
        For an unknown word length, or a spec without [target].
    FixedPointError
        When a value of the law does not fit the word (naming it and its range).
    """
    from .prove_c import _derivation

    if real not in WORDS:
        raise SpecError(f"a fixed-point real is one of {', '.join(WORDS)}, got {real!r}")
    d = _derivation(d)
    spec = d.spec
    key = (spec.sha256, spec.source, repr(spec), real)
    if key not in _PLANS:
        _PLANS[key] = plan(build_step(d.design), ranges(d), real)
    return _PLANS[key]


@dataclass(frozen=True)
class ErrorReport:
    """The fixed-point step's proven error bound beside the largest error measured at random envelope points."""

    design: str
    real: str
    points: int
    outputs: dict[str, dict[str, Any]]

    def as_dict(self) -> dict[str, Any]:
        return {"design": self.design, "real": self.real, "points": self.points, "outputs": self.outputs}


def error_report(fx: FixedStep, points: int = 100_000, seed: int = 0) -> ErrorReport:
    """Each output's bound, the measured maximum at ``points`` envelope points, and their ratio."""
    measured = measure(fx, points, seed)
    unit = fx.step.prefix and "DAC counts"
    out = {}
    for name, bounds in fx.errors.items():
        out[name] = {
            "bound": list(bounds),
            "measured": list(measured[name]),
            "unit": unit if name in ("u", "u_sat") else "the state's unit per sample" if name == "dxc" else "",
        }
    return ErrorReport(fx.step.prefix, fx.real, points, out)
