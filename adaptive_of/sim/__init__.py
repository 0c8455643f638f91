"""Simulation: runs of the continuous, discrete and C loops as trajectories, their summaries and figures.

The interface other packages import (``from adaptive_of.sim import NAME``; the architecture test forbids reaching
into a module from outside):

- ``asked``: The requirements that apply to a spec's runs, and where they come from.
- ``c_program``: The built C target loop (or ``program="batch"``: the Monte Carlo batch) of a design, compiled once
  and cached.
- ``CertificateCheck``: What a quantised run is checked against: a certificate's bounds and operating point.
- ``check_t_end``: A run length the tool can carry out: positive, finite, below MAX_T_END, at least one sample.
- ``continuous``: Integrate the closed loop (plant with the true parameters, filters, laws, reference).
- ``counted``: (held, failed, neither) of a run's requirement dicts: not applicable and not measured count as
  neither.
- ``decimation``: Every how many samples a row is kept so that a run has at most about ``max_rows`` rows.
- ``DEFAULT_BAND_COUNTS``: Without a [requirements] table and without a class default: the position within 2 counts,
  no saturation.
- ``DIVERGED``: a state beyond this magnitude (or non-finite) ends the run as diverged
- ``encoder``: The floor encoder: whole counts of the true position, as read_encoder() in harness/loop.c.
- ``estimates``: The scalar parameter estimates of a design (those with a true value), in the order of ``est_1 ..``.
- ``exit_status``: A process's exit status in words: ``exit 2``, or the signal that killed it (``killed by
  SIGSEGV``).
- ``FinalEstimate``: An estimate at the run's end, its true value and their relative error.
- ``figures``: Figures of simulated runs (PNG): states, errors, control, estimates, V(t), the report's figures, the
  modes.
- ``initial_states``: The closed loop's state at t = 0 by state name (``x1``, ``x2[2]``, ``z``, ``theta_hat_1``,
  ``t``): the spec's initial values, the reference generator and the clock at rest.
- ``loop_trajectory``: A run of the quantised loop (the C one or its twin) from its raw columns and its statistics.
- ``LoopStats``: Full-rate figures of a run, whatever the decimation of its rows.
- ``MODES``: tuple of runs
- ``PlantSim``: The plant integrated by the generated RK4 Function (``substeps`` steps a sample, u held), as the C
  loop's.
- ``plotkit``: The conventions every figure of the tool is drawn with: units on the axes, thresholds, legends off
  the data.
- ``png_bytes``: The figure as PNG bytes (no creation time or software in the metadata: the same figure, the same
  bytes).
- ``RequirementResult``: One requirement on one run: its limit and unit, the measured value, the verdict, one line
  of text.
- ``requirements``: The user's requirements measured on every sample of a run, in the spec's own units: held, failed
  or not applicable.
- ``RunSummary``: The numbers of one run: peaks, saturation, settling, final errors and estimates, requirements
  and claims.
- ``run_c``: Run a built C loop; its CSV columns (read from a file, not held as text) and its stats.
- ``run_length``: The design's own run length (see the module's docstring).
- ``runs``: Closed-loop simulation: continuous (CVODES on the proven field), discrete (the Python twin), c
  (codegen/).
- ``SETTLING_BAND``: settled: stays within 2 % of the signal's peak from then on
- ``settling_time``: Last time |e| leaves the band ``band * max|e|`` (None if it never settles before the end).
- ``simulate``: Run one mode (``continuous``, ``discrete`` or ``c``) of a design.
- ``state_column``: The loop's column of a controller state (``xc_z``, ``xc_theta_hat_1``).
- ``summarize``: summary.json of a run.
- ``symbol_columns``: The column each scalar symbol of a design is sampled in: a plant column, a controller state of
  the loop (``xc_<name>``), the velocity reference held as a deviation, or the clock.
- ``to_csv``: trajectory.csv: a header row, then one row per sample.
- ``tracking_of``: Does the design track a reference (its runs' errors are x - r), rather than regulate?
- ``Trajectory``: One simulated run: named columns (numpy arrays) sampled on ``t``, and what they are measured
  against.
- ``trajectory``: A run of a design: its columns ordered, with the truth, units, labels and excitation of the
  design.
- ``truth``: The true value of each estimate column (``est_1`` ..), for the spec's unknowns or the given ones.
- ``twin``: The quantised fixed-step target loop, once for every plant and controller: encoder, controller, DAC, RK4
  plant.
- ``units_of``: The units of a design's runs: position, velocity, control.
- ``wrap32``: The hardware counter's raw value: the low bits of the count, as a signed 32-bit integer.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "DEFAULT_BAND_COUNTS": "requirements",
    "DIVERGED": "twin",
    "CertificateCheck": "schema",
    "FinalEstimate": "summary",
    "LoopStats": "schema",
    "MODES": "runs",
    "PlantSim": "twin",
    "RequirementResult": "requirements",
    "RunSummary": "summary",
    "SETTLING_BAND": "summary",
    "Trajectory": "trajectory",
    "asked": "requirements",
    "c_program": "runs",
    "check_t_end": "runs",
    "continuous": "runs",
    "counted": "requirements",
    "decimation": "twin",
    "encoder": "twin",
    "estimates": "runs",
    "exit_status": "runs",
    "figures": "=figures",
    "initial_states": "runs",
    "loop_trajectory": "runs",
    "plotkit": "=plotkit",
    "png_bytes": "figures",
    "requirements": "=requirements",
    "run_c": "runs",
    "run_length": "horizon",
    "runs": "=runs",
    "settling_time": "summary",
    "simulate": "runs",
    "state_column": "schema",
    "summarize": "summary",
    "symbol_columns": "runs",
    "to_csv": "trajectory",
    "tracking_of": "runs",
    "truth": "runs",
    "twin": "=twin",
    "units_of": "runs",
    "wrap32": "twin",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


# names that are also a sub-module's name: bound now, since a loaded sub-module would shadow a lazy
# name (the module itself stays importable by its full path)
from .runs import trajectory  # noqa: E402

__all__ = [
    "CertificateCheck",
    "DEFAULT_BAND_COUNTS",
    "DIVERGED",
    "FinalEstimate",
    "LoopStats",
    "MODES",
    "PlantSim",
    "RequirementResult",
    "RunSummary",
    "SETTLING_BAND",
    "Trajectory",
    "asked",
    "c_program",
    "check_t_end",
    "continuous",
    "counted",
    "decimation",
    "encoder",
    "estimates",
    "exit_status",
    "figures",
    "initial_states",
    "loop_trajectory",
    "plotkit",
    "png_bytes",
    "requirements",
    "run_c",
    "run_length",
    "runs",
    "settling_time",
    "simulate",
    "state_column",
    "summarize",
    "symbol_columns",
    "to_csv",
    "tracking_of",
    "trajectory",
    "truth",
    "twin",
    "units_of",
    "wrap32",
]
