"""The library's steps: load a spec, derive and prove, generate C, simulate, the main job.

The interface other packages import (``from adaptive_of.pipeline import NAME``; the architecture test forbids
reaching into a module from outside):

- ``as_derivation``: A design given in any form the library's functions accept, derived and proved (a Derivation as
  it is).
- ``as_spec``: The Spec of a design given in any form the library's functions accept.
- ``build_design``: The symbolic design of a spec, by its plant class, with the actuator's authority constraint of a
  one-sided actuator (:func:`adaptive_of.plants.authority.authority_constraint`).
- ``Derivation``: Everything derive reports: the design, its laws as text, the verdicts and the time taken.
- ``derive``: Build a design's laws symbolically and prove them.
- ``export_fmu``: Build the controller's co-simulation FMU (and with ``plant`` the simulated plant's) into ``out``.
- ``generate_c``: Generate the controller's C (verified first) in one precision or both.
- ``GeneratedCode``: The generated C of one design in one or more precisions, in memory.
- ``load_spec``: Read and validate a spec by built-in name or path.
- ``parse_spec``: Validate spec text (TOML) into a Spec; every problem raises SpecError naming the key.
- ``ProofError``: A design that fails a check was asked to be generated or simulated (exit 1).
- ``require_proof``: Raise ProofError unless every check passed (and a SpecError for violated conditions).
- ``run_all``: The main job: derive and prove, generate the C, simulate every mode the spec allows, plot.
- ``RunResult``: The main job's outputs: the derivation, the files to write, the runs and their summaries.
- ``simulate``: Simulate the closed loop: ``continuous`` (CVODES), ``discrete`` (Python twin) or ``c`` (the C loop).
- ``spec_from_dict``: Validate a spec given as a dict (the parsed TOML tables) into a Spec.
- ``to_control``: The design's loop as python-control systems: plant, continuous controller, closed loop, sampled
  controller.
- ``verdict``: One line saying why a run failed, or None if it did not.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "Derivation": "results",
    "GeneratedCode": "results",
    "ProofError": "results",
    "RunResult": "results",
    "as_derivation": "steps",
    "as_spec": "loading",
    "build_design": "steps",
    "derive": "steps",
    "export_fmu": "steps",
    "generate_c": "steps",
    "load_spec": "loading",
    "parse_spec": "loading",
    "require_proof": "steps",
    "run_all": "steps",
    "simulate": "steps",
    "spec_from_dict": "loading",
    "to_control": "steps",
    "verdict": "steps",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "Derivation",
    "GeneratedCode",
    "ProofError",
    "RunResult",
    "as_derivation",
    "as_spec",
    "build_design",
    "derive",
    "export_fmu",
    "generate_c",
    "load_spec",
    "parse_spec",
    "require_proof",
    "run_all",
    "simulate",
    "spec_from_dict",
    "to_control",
    "verdict",
]
