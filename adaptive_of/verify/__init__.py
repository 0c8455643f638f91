"""Verification of a design and its C: the sampled-data certificate, prove-c, round-off, fixed point, MISRA, Cortex-M.

The interface other packages import (``from adaptive_of.verify import NAME``; the architecture test forbids
reaching into a module from outside):

- ``accuracy``: The generated step's round-off against the exact law: a sound bound per output and precision, and
  measured maxima.
- ``certify``: The sampled-data certificate of a design's target loop: largest safe period, quantisation bounds,
  marginal estimates.
- ``envelope``: The envelope of a design's step (see the module's description).
- ``fixed_step``: The design's fixed-point step (``q31``: 32-bit words), planned over prove-c's envelope; cached per
  spec.
- ``fixed_step_errors``: The fixed-point step's proven bounds as the certificate's bounded errors of the command and
  the next states.
- ``generate_c``: Generate the controller's C (verified first): :func:`adaptive_of.pipeline.steps.generate_c`, q31
  included.
- ``misra_report``: Generate a design's controller C and report its MISRA C:2012 findings (cppcheck's misra addon).
- ``prove_c``: The generated step proven free of run-time errors over its operating envelope (Frama-C Eva; NaN,
  infinity).
- ``run_all``: The main job: derive and prove, generate the C, simulate every mode the spec allows, plot.
- ``run_mcu``: Replay the host loop's encoder counts into the controller on an emulated Cortex-M.
- ``simulate``: Simulate the closed loop: ``continuous`` (CVODES), ``discrete`` (Python twin) or ``c`` (the C loop).
- ``StepErrors``: Bounded additive errors of the controller step's outputs: how a round-off or fixed-point bound
  enters.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "StepErrors": "step_errors",
    "accuracy": "=accuracy",
    "certify": "=certify",
    "envelope": "prove_c",
    "fixed_step": "fixedpoint",
    "fixed_step_errors": "fixedpoint:step_errors",
    "generate_c": "jobs",
    "misra_report": "misra",
    "prove_c": "=prove_c",
    "run_all": "jobs",
    "run_mcu": "mcu",
    "simulate": "jobs",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "StepErrors",
    "accuracy",
    "certify",
    "envelope",
    "fixed_step",
    "fixed_step_errors",
    "generate_c",
    "misra_report",
    "prove_c",
    "run_all",
    "run_mcu",
    "simulate",
]
