"""adaptive-of: adaptive output-feedback controllers that need position only, derived, proved and generated.

The library is the way in; the ``adaptive-of`` command line prints what it returns::

    import adaptive_of as aof
    spec = aof.load_spec("pendulum")         # a built-in name or a path; also parse_spec, spec_from_dict
    d = aof.derive(spec)                      # Derivation: .passed, .checks, .laws, .markdown()
    code = aof.generate_c(d, real="float")    # GeneratedCode: .files, .write(folder), .check(folder)
    t = aof.simulate(d, mode="discrete", t_end=20)   # Trajectory: t["x1"], .to_csv(), .summary(), .plot()

The layers, bottom to top: ``core`` (errors, exact constants, expression language, roles, the
SymPy bridge), ``spec`` (the spec as data and its reader), ``design`` (the symbolic design and
the I&I construction), ``proof`` (the prover), ``plants`` (the plugin protocol, the registry and
the built-in classes), ``codegen`` (the controller step, C, the toolchain, FMUs), ``sim`` (runs
and their summaries and figures), ``interop`` (FMUs in FMPy, python-control systems), ``output``
(reports and files), ``pipeline`` (the library's steps) and ``studies`` (comparison, Monte Carlo,
benchmarks, the microcontroller). No module imports one of a layer above it.
"""

from .core.errors import AdaptiveOfError, DesignError, ExprError, MachineError, SpecError, VerificationError
from .core.version import __version__

# Every other public name is imported on first use (PEP 562): ``import adaptive_of`` and the
# commands that need neither CasADi nor SymPy (--version, --help, designs) stay fast.
_LAZY = {
    "load_spec": ("pipeline.loading", "load_spec"),
    "parse_spec": ("pipeline.loading", "parse_spec"),
    "spec_from_dict": ("pipeline.loading", "spec_from_dict"),
    "Derivation": ("pipeline.results", "Derivation"),
    "GeneratedCode": ("pipeline.results", "GeneratedCode"),
    "ProofError": ("pipeline.results", "ProofError"),
    "RunResult": ("pipeline.results", "RunResult"),
    "derive": ("pipeline.steps", "derive"),
    "generate_c": ("studies.fixedpoint", "generate_c"),  # pipeline.steps.generate_c, and q31 over the envelope
    "export_fmu": ("pipeline.steps", "export_fmu"),
    "to_control": ("pipeline.steps", "to_control"),
    "ControlSystems": ("interop.control", "ControlSystems"),
    "MissingExtraError": ("core.errors", "MissingExtraError"),
    "run_all": ("studies.fixedpoint", "run_all"),  # the loops running the spec's [target] real, q31 included
    "simulate": ("studies.fixedpoint", "simulate"),
    "fixed_step": ("studies.fixedpoint", "fixed_step"),
    "FixedPointError": ("codegen.fixed_law", "FixedPointError"),
    "verdict": ("pipeline.steps", "verdict"),
    "Claim": ("plants", "Claim"),
    "PlantClass": ("plants", "PlantClass"),
    "PlantModel": ("plants", "PlantModel"),
    "SimplePlantClass": ("plants", "SimplePlantClass"),
    "register_plant_class": ("plants", "register_plant_class"),
    "plant_class": ("plants", "get"),
    "Trajectory": ("sim.trajectory", "Trajectory"),
    "Spec": ("spec.model", "Spec"),
    "builtin_names": ("spec.reader", "builtin_names"),
    "designs_path": ("spec.reader", "resolve_path"),
    "bench": ("studies.benchmarks", "bench"),
    "compare": ("studies.comparison", "compare"),
    "CampaignSpec": ("studies.montecarlo", "CampaignSpec"),
    "certify": ("studies.certify", "certify"),
    "StepErrors": ("studies.step_errors", "StepErrors"),
    "prove_c": ("studies.prove_c", "prove_c"),
    "run_campaign": ("studies.montecarlo", "run_campaign"),
    "run_mcu": ("studies.mcu", "run_mcu"),
    "misra_report": ("studies.misra", "misra_report"),
    "TuneSpec": ("studies.tuning", "TuneSpec"),
    "tune": ("studies.tuning", "tune"),
}


def __getattr__(name: str):  # noqa: ANN202 - module attributes on demand (PEP 562)
    import importlib

    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value  # once imported, an ordinary attribute
        return value
    if name == "plants":  # the plugin package: protocol and registry
        return importlib.import_module(".plants", __name__)
    raise AttributeError(f"module 'adaptive_of' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | {"plants"})


__all__ = [
    "CampaignSpec",
    "AdaptiveOfError",
    "Claim",
    "ControlSystems",
    "Derivation",
    "DesignError",
    "ExprError",
    "FixedPointError",
    "MachineError",
    "MissingExtraError",
    "GeneratedCode",
    "PlantClass",
    "PlantModel",
    "ProofError",
    "RunResult",
    "SimplePlantClass",
    "Spec",
    "SpecError",
    "StepErrors",
    "Trajectory",
    "TuneSpec",
    "VerificationError",
    "__version__",
    "bench",
    "builtin_names",
    "certify",
    "compare",
    "derive",
    "designs_path",
    "export_fmu",
    "fixed_step",
    "generate_c",
    "load_spec",
    "misra_report",
    "parse_spec",
    "plant_class",
    "prove_c",
    "register_plant_class",
    "run_all",
    "run_campaign",
    "run_mcu",
    "simulate",
    "spec_from_dict",
    "to_control",
    "tune",
    "verdict",
]
