"""The pipeline's three jobs (generate the C, simulate, run all) with the q31 step planned when it is asked for.

:mod:`adaptive_of.pipeline` takes a planned :class:`adaptive_of.codegen.FixedStep`; planning one needs
prove-c's envelope (this package), so the library's face joins the two here: the fixed-point step when
``real`` asks for it or the spec's ``[target] real`` runs it, else the floating-point one.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..codegen import WORDS, FixedStep
from ..pipeline import Derivation, GeneratedCode, RunResult
from ..sim import CertificateCheck, Trajectory
from ..spec import Spec
from .fixedpoint import fixed_step

if TYPE_CHECKING:  # annotations only: certify imports the package's jobs
    from .certify import Certificate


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
) -> GeneratedCode:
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
    if real is not None and d.spec.target is not None:
        d.spec.target.require(real, d.spec.name)
    return generate(d, real, unproven, plant, fixed=_fixed_for(d, real))


def simulate(
    d: Derivation | Spec | str | Path,
    mode: str = "continuous",
    t_end: float | None = None,
    unproven: bool = False,
    certificate: CertificateCheck | None = None,
) -> Trajectory:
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
        Simulated seconds; by default the design's own run length (:func:`adaptive_of.sim.horizon.run_length`:
        long enough for its nominal loop to settle).
    unproven : bool
        Simulate a design that fails a check (its outputs are labelled unproven).
    certificate : CertificateCheck, optional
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
    d: Derivation | Spec | str | Path,
    t_end: float | None = None,
    unproven: bool = False,
    certificate: Certificate | None = None,
) -> RunResult:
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
    >>> run = aof.run_all("pendulum", t_end=1.0)
    >>> [traj.mode for traj in run.runs]
    ['continuous', 'discrete', 'c']
    """
    from ..pipeline import run_all as run

    d = _derived(d)
    return run(d, t_end, unproven, certificate, _fixed_for(d, None))
