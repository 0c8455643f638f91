"""A design's fixed-point step over prove-c's envelope: planned once per spec, its error bound measured.

The integer step's formats come from the ranges prove-c proves the floating-point step over
(:func:`adaptive_of.verify.prove_c.envelope`: the nominal C loop, the certificate's box, the
projection box, widened), each bound rounded outward to three significant digits so that the
last bits of a simulation on another machine do not change the generated C. This module is the
one place that joins the two; the code generator, the loops and the MCU replay take the
resulting :class:`adaptive_of.codegen.fixed_step.FixedStep`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..codegen import WORDS, FixedStep, Ranges, build_step, error_table, plan
from ..core import SpecError
from ..pipeline import Derivation
from ..spec import Spec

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
    >>> fx = aof.fixed_step("cmg_rotor")  # doctest: +SKIP
    >>> max(fx.errors["u_sat"])  # doctest: +SKIP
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
    return ErrorReport(fx.step.prefix, fx.real, points, error_table(fx, points, seed))


# ----------------------------------------------------------------------------------- the library's face
def _derived(d: Derivation | Spec | str | Path) -> Derivation:
    from ..pipeline import derive

    return d if isinstance(d, Derivation) else derive(d)


def _fixed_for(d: Derivation, real: str | None) -> FixedStep | None:
    """The fixed-point step when one is asked for (``real``), or when the spec's target runs it."""
    target = d.spec.target
    wanted = real in WORDS or (real is None and target is not None and target.real in WORDS)
    if not wanted:
        return None
    return fixed_step(d, real if real in WORDS else target.real)


def generate_c(
    d: Derivation | Spec | str | Path, real: str | None = None, unproven: bool = False, plant: bool = True
) -> Any:  # a GeneratedCode
    """Generate the controller's C (verified first): :func:`adaptive_of.pipeline.steps.generate_c`, q31 included.

    Parameters
    ----------
    d : Derivation, Spec or str
        A derivation (proved), or what :func:`adaptive_of.derive` accepts.
    real : {"double", "float", "q31"}, optional
        One precision; by default double and float, and q31 when the spec's ``[target] real`` is q31.
        ``q31``: the fixed-point step (integers only), its formats proven over prove-c's envelope.
    unproven : bool
        Generate even if a check fails (the result is marked unproven).
    plant : bool
        Also generate the simulated target's files (``sim/``).

    Returns
    -------
    GeneratedCode
        ``.files``, ``.write(folder)``, ``.check(folder)``.

    Raises
    ------
    ProofError
        If a check fails and ``unproven`` is False.
    FixedPointError
        In q31, when a value of the law does not fit 32 bits (naming it and its range).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> code = aof.generate_c(aof.derive("pendulum"), real="float")   # in memory; .write(folder) writes it
    >>> "pendulum_float/pendulum.c" in code.files
    True
    """
    from ..pipeline import generate_c as generate

    d = _derived(d)
    return generate(d, real, unproven, plant, fixed=_fixed_for(d, real))


def simulate(
    d: Derivation | Spec | str | Path,
    mode: str = "continuous",
    t_end: float | None = None,
    unproven: bool = False,
    certificate: dict[str, Any] | None = None,
) -> Any:  # a Trajectory
    """Simulate the closed loop: ``continuous`` (CVODES), ``discrete`` (Python twin) or ``c`` (the C loop).

    The loop modes run the controller of the spec's ``[target] real``: the fixed-point step for
    ``q31`` (planned over prove-c's envelope, :func:`fixed_step`), else the floating-point one.

    Parameters
    ----------
    d : Derivation, Spec or str
        A derivation, or what :func:`adaptive_of.derive` accepts.
    mode : str
        ``continuous``, ``discrete`` or ``c``.
    t_end : float, optional
        Simulated seconds; by default the design's own run length (long enough for its nominal loop to settle).
    unproven : bool
        Simulate a design that fails a check (its outputs are labelled unproven).
    certificate : dict, optional
        ``aof.certify(d).check()``: a quantised run (``discrete``, ``c``) is then also checked
        against the certified bounds (a claim of its summary).

    Returns
    -------
    Trajectory
        Columns as numpy arrays (``t["x1"]``), ``.to_csv()``, ``.summary()``, ``.plot()``.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> t = aof.simulate("scalar_stabilization", t_end=1.0)
    >>> float(t["t"][-1])
    1.0
    """
    from ..pipeline import simulate as run

    d = _derived(d)
    fixed = _fixed_for(d, None) if mode != "continuous" else None
    return run(d, mode, t_end, unproven, certificate, fixed)


def run_all(
    d: Derivation | Spec | str | Path, t_end: float | None = None, unproven: bool = False, certificate: Any = None
) -> Any:  # a RunResult
    """The main job: derive and prove, generate the C, simulate every mode the spec allows, plot.

    :func:`adaptive_of.pipeline.steps.run_all`, with the q31 step planned (and generated and run in
    the loops) when the spec's ``[target] real`` is q31.

    Parameters
    ----------
    d : Derivation, Spec or str
        A derivation, or what :func:`adaptive_of.derive` accepts.
    t_end : float, optional
        Simulated seconds of every mode; by default the design's own run length.
    unproven : bool
        Run a design that fails a check (its outputs are labelled unproven).
    certificate : Certificate, optional
        ``aof.certify(d)``: written beside the runs, which are checked against it.

    Returns
    -------
    RunResult
        ``.files`` (path -> text or bytes), ``.runs``, ``.summaries``.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> run = aof.run_all("pendulum", t_end=10.0)  # doctest: +SKIP
    >>> [traj.mode for traj in run.runs]  # doctest: +SKIP
    ['continuous', 'discrete', 'c']
    """
    from ..pipeline import run_all as run

    d = _derived(d)
    return run(d, t_end, unproven, certificate, _fixed_for(d, None))


def step_errors(fx: FixedStep) -> Any:  # a certify.StepErrors
    """The fixed-point step's proven bounds as the certificate's bounded errors of the command and the next states.

    The command's bound is that of the saturated command (DAC codes, before the DAC rounds it);
    a state's next value differs from the exact law's by its increment's error (the accumulator
    adds exactly).

    Examples
    --------
    >>> import adaptive_of as aof  # doctest: +SKIP
    >>> d = aof.derive("cmg_rotor")  # doctest: +SKIP
    >>> aof.certify(d, step_errors=step_errors(aof.fixed_step(d)))  # doctest: +SKIP
    """
    from .certify import StepErrors

    states = dict(zip(fx.step.state_names, fx.errors["dxc"], strict=True))
    source = f"the {fx.real} fixed-point step: its proven error over prove-c's envelope ({fx.ranges.source})"
    return StepErrors(command=tuple(fx.errors["u_sat"]), states=states, source=source)
