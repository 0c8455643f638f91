"""Code generation: the controller step as one CasADi Function, its C from templates, the C toolchain.

The interface other packages import (``from adaptive_of.codegen import NAME``; the architecture test forbids
reaching into a module from outside):

- ``banner``: The provenance comment of every generated file (no timestamp: output is deterministic).
- ``build_fmu``: A co-simulation FMU of the generated controller (``kind="controller"``) or of the simulated plant.
- ``build_loop``: The target-loop executable for one generated controller (built once, verified at each use).
- ``build_step``: The named CasADi Function ``<prefix>_law: (y, xc) -> (u, u_sat, dxc, est, beta, dr1, xc_lo,
  xc_hi)``.
- ``c_literal``: A C floating literal of ``value`` in the build's precision (float: rounded, f-suffixed).
- ``cache_root``: Where built loops are kept: ``$ADAPTIVE_OF_CACHE``, else ``$XDG_CACHE_HOME/adaptive-of``, else
  ~/.cache.
- ``casadi_as_written``: CasADi's C for one Function and its header, as CasADi writes them (the options the law is
  made with).
- ``casadi_code``: CasADi's C for one Function and its header, post-processed (unused parameters; float).
- ``check_files``: Run cppcheck's misra addon (C99) on the ``.c`` files of ``files`` (path -> text; headers
  alongside).
- ``Controller``: The embedded step in Python, integer arithmetic included: the C wrapper's twin.
- ``controller_files``: function of sources
- ``OutputBounds``: One output of the fixed-point step: its proven bound per element beside the measured maximum.
- ``error_table``: Per output, the proven ``bound`` of |fixed - exact law| over the envelope beside the ``measured``
  maximum.
- ``exact_step``: The outputs of ``step`` (built from ``design``) as exact SymPy expressions of its inputs.
- ``ExactStep``: The step Function's outputs, exact.
- ``FixedController``: The fixed-point step in Python, integer for integer: the generated q31 C's twin.
- ``FixedPointError``: The law cannot be carried out in the fixed-point words asked (a range too wide, an operation
  without a kernel).
- ``FixedStep``: A design's fixed-point step: the integer law, the formats around it and the proven errors.
- ``flags``: The strict C flags, defined once (``harness/strict.flags``) for the Makefile, the builds and the tests.
- ``FLUSH``: smaller states are set to 0; above float's smallest normal number, 1.2e-38
- ``FMI_VERSIONS``: tuple of fmu
- ``generate``: Every file of the controller in one precision, in memory; the target loop's files under ``sim/``.
- ``generate_fixed``: Every file of the fixed-point controller, in memory; the target loop's files under ``sim/``.
- ``Generated``: The files of one generated controller, by file name.
- ``HARNESS``: The harness folder: the target loop, its Makefile and the flags file ship here as package data.
- ``initial_value``: The spec's initial value of a controller state element (``theta_hat_2`` -> theta_hat[2]).
- ``law_files``: ``<design>_law.c`` and ``<design>_law.h``: CasADi's evaluation of the step Function, cut and
  patched.
- ``LITERAL_ULPS``: How far (in units in the last place) a literal of the C may be from the exact number it is read
  as: CasADi folds constants in double, a few roundings each (a product of two rounded numbers, rounded again).
- ``law_numbers``: The rationals the exact law holds (their magnitudes): the numbers a literal CasADi folded may stand
  for.
- ``literal_value``: The exact number a literal of the step's C stands for: the shortest within :data:`LITERAL_ULPS`
  ulps.
- ``MisraReport``: The addon's findings on a set of files, counted per rule, each rule with its deviation or none.
- ``nu_macro``: The C name of the number of commands: ``<P>_NY``, or ``<P>_NU`` when the commands are not one per
  position.
- ``OUTPUTS``: tuple of step
- ``outward_ranges``: Ranges with each state's bounds rounded outward to DIGITS significant digits.
- ``plan``: The fixed-point step of ``step`` over ``ranges``.
- ``plant_function``: ``substeps`` classic RK4 steps of the plant over one sample, ``(x, u, p, dt) -> x_next``, ``x
  = (x1, x2)``.
- ``plant_substeps``: The fewest RK4 substeps (of SUBSTEP_CHOICES) whose position error bound stays within
  RK4_TOL_COUNTS.
- ``Ranges``: The inputs a fixed-point step is built for (prove-c's envelope).
- ``render``: Fill a template file of ``adaptive_of/templates`` (string.Template: ``${name}``, no logic).
- ``Step``: The discrete controller of a design at its target rate.
- ``SUBSTEPS``: RK4 substeps of the plant per sample without a spec to choose them by (see :func:`plant_substeps`).
- ``target_header``: Constants of the simulated target: rate, encoder, DAC and the spec's true plant.
- ``WORDS``: dict of fixed_step
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "Controller": "step",
    "ExactStep": "exact_step",
    "FLUSH": "step",
    "FMI_VERSIONS": "fmu",
    "FixedController": "fixed_step",
    "FixedPointError": "fixed_law",
    "FixedStep": "fixed_step",
    "Generated": "sources",
    "HARNESS": "flags",
    "LITERAL_ULPS": "exact_step",
    "MisraReport": "misra",
    "OUTPUTS": "step",
    "Ranges": "fixed_step",
    "SUBSTEPS": "sources",
    "Step": "step",
    "WORDS": "fixed_step",
    "banner": "sources",
    "build_fmu": "fmu",
    "build_loop": "toolchain",
    "build_step": "step",
    "c_literal": "sources",
    "cache_root": "toolchain",
    "casadi_as_written": "sources",
    "casadi_code": "sources",
    "check_files": "misra",
    "controller_files": "sources",
    "error_table": "fixed_step",
    "OutputBounds": "fixed_step",
    "flags": "=flags",
    "generate": "sources",
    "generate_fixed": "fixed_sources",
    "initial_value": "step",
    "law_files": "sources",
    "law_numbers": "exact_step",
    "literal_value": "exact_step",
    "nu_macro": "sources",
    "outward_ranges": "fixed_step",
    "plan": "fixed_step",
    "plant_function": "sources",
    "plant_substeps": "sources",
    "render": "sources",
    "target_header": "sources",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


# names that are also a sub-module's name: bound now, since a loaded sub-module would shadow a lazy
# name (the module itself stays importable by its full path)
from .exact_step import exact_step  # noqa: E402

__all__ = [
    "Controller",
    "ExactStep",
    "FLUSH",
    "FMI_VERSIONS",
    "FixedController",
    "FixedPointError",
    "FixedStep",
    "Generated",
    "HARNESS",
    "LITERAL_ULPS",
    "MisraReport",
    "OUTPUTS",
    "Ranges",
    "SUBSTEPS",
    "Step",
    "WORDS",
    "banner",
    "build_fmu",
    "build_loop",
    "build_step",
    "c_literal",
    "cache_root",
    "casadi_as_written",
    "casadi_code",
    "check_files",
    "controller_files",
    "error_table",
    "OutputBounds",
    "exact_step",
    "flags",
    "generate",
    "generate_fixed",
    "initial_value",
    "law_files",
    "law_numbers",
    "literal_value",
    "nu_macro",
    "outward_ranges",
    "plan",
    "plant_function",
    "plant_substeps",
    "render",
    "target_header",
]
