"""Studies over designs: baselines compared, Monte Carlo campaigns, benchmarks, the microcontroller replay.

The interface other packages import (``from adaptive_of.studies import NAME``; the architecture test forbids
reaching into a module from outside):

- ``accuracy``: The generated step's round-off against the exact law: a sound bound per output and precision, and
  measured maxima.
- ``bench``: Every measurement of ``adaptive-of bench`` (about a minute on 2 cores).
- ``campaign_text``: The campaign's few lines for a terminal.
- ``CampaignSpec``: What a campaign runs.
- ``certify``: The sampled-data certificate of a design's target loop: largest safe period, quantisation bounds,
  marginal estimates.
- ``compare``: Run the design and its class's baselines (same plant, encoder, DAC, reference) for ``t_end`` s.
- ``envelope``: The envelope of a design's step (see the module's description).
- ``fixed_step``: The design's fixed-point step (``q31``: 32-bit words), planned over prove-c's envelope; cached per
  spec.
- ``fixed_step_errors``: The fixed-point step's proven bounds as the certificate's bounded errors of the command and
  the next states.
- ``generate_c``: Generate the controller's C (verified first): :func:`adaptive_of.pipeline.steps.generate_c`, q31
  included.
- ``misra_report``: Generate a design's controller C and report its MISRA C:2012 findings (cppcheck's misra addon).
- ``parse_vary``: ``KEY=P%`` (or ``KEY=P``, percent too) -> ``(KEY, P)``.
- ``prove_c``: The generated step proven free of run-time errors over its operating envelope (Frama-C Eva; NaN,
  infinity).
- ``run_all``: The main job: derive and prove, generate the C, simulate every mode the spec allows, plot.
- ``run_campaign``: Run a Monte Carlo campaign on Dask and compute its summary and files.
- ``run_mcu``: Replay the host loop's encoder counts into the controller on an emulated Cortex-M.
- ``simulate``: Simulate the closed loop: ``continuous`` (CVODES), ``discrete`` (Python twin) or ``c`` (the C loop).
- ``StepErrors``: Bounded additive errors of the controller step's outputs: how a round-off or fixed-point bound
  enters.
- ``table``: The README table.
- ``tune``: Search the design numbers of a spec to meet its requirements on the quantised C loop.
- ``TuneSpec``: What a tuning searches.
- ``tuning_text``: The tuning's few lines for a terminal: the numbers and each requirement before and after.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "CampaignSpec": "montecarlo",
    "StepErrors": "step_errors",
    "TuneSpec": "tuning",
    "accuracy": "=accuracy",
    "bench": "benchmarks",
    "campaign_text": "montecarlo:text",
    "certify": "=certify",
    "compare": "comparison",
    "envelope": "prove_c",
    "fixed_step": "fixedpoint",
    "fixed_step_errors": "fixedpoint:step_errors",
    "generate_c": "fixedpoint",
    "misra_report": "misra",
    "parse_vary": "montecarlo",
    "prove_c": "=prove_c",
    "run_all": "fixedpoint",
    "run_campaign": "montecarlo",
    "run_mcu": "mcu",
    "simulate": "fixedpoint",
    "table": "benchmarks",
    "tune": "tuning",
    "tuning_text": "tuning:text",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "CampaignSpec",
    "StepErrors",
    "TuneSpec",
    "accuracy",
    "bench",
    "campaign_text",
    "certify",
    "compare",
    "envelope",
    "fixed_step",
    "fixed_step_errors",
    "generate_c",
    "misra_report",
    "parse_vary",
    "prove_c",
    "run_all",
    "run_campaign",
    "run_mcu",
    "simulate",
    "table",
    "tune",
    "tuning_text",
]
