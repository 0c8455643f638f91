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
(reports and files), ``pipeline`` (the library's steps), ``verify`` (the sampled-data certificate,
prove-c, round-off and fixed-point bounds, MISRA, the microcontroller) and ``experiments`` (comparison,
Monte Carlo, tuning, benchmarks). No module imports one of a layer above it.
"""

from .core import AdaptiveOfError, DesignError, ExprError, MachineError, SpecError, VerificationError, __version__

# Every other public name is imported on first use (PEP 562): ``import adaptive_of`` and the
# commands that need neither CasADi nor SymPy (--version, --help, designs) stay fast.
_LAZY = {
    "load_spec": ("pipeline", "load_spec"),
    "parse_spec": ("pipeline", "parse_spec"),
    "spec_from_dict": ("pipeline", "spec_from_dict"),
    "Derivation": ("pipeline", "Derivation"),
    "GeneratedCode": ("pipeline", "GeneratedCode"),
    "ProofError": ("pipeline", "ProofError"),
    "RunResult": ("pipeline", "RunResult"),
    "derive": ("pipeline", "derive"),
    "generate_c": ("verify", "generate_c"),  # pipeline.steps.generate_c, and q31 over the envelope
    "export_fmu": ("pipeline", "export_fmu"),
    "to_control": ("pipeline", "to_control"),
    "ControlSystems": ("interop", "ControlSystems"),
    "MissingExtraError": ("core", "MissingExtraError"),
    "run_all": ("verify", "run_all"),  # the loops running the spec's [target] real, q31 included
    "simulate": ("verify", "simulate"),
    "fixed_step": ("verify", "fixed_step"),
    "FixedPointError": ("codegen", "FixedPointError"),
    "verdict": ("pipeline", "verdict"),
    "Claim": ("plants", "Claim"),
    "PlantClass": ("plants", "PlantClass"),
    "PlantModel": ("plants", "PlantModel"),
    "SimplePlantClass": ("plants", "SimplePlantClass"),
    "register_plant_class": ("plants", "register_plant_class"),
    "plant_class": ("plants", "get"),
    "Trajectory": ("sim", "Trajectory"),
    "Spec": ("spec", "Spec"),
    "builtin_names": ("spec", "builtin_names"),
    "designs_path": ("spec", "resolve_path"),
    "bench": ("experiments", "bench"),
    "compare": ("experiments", "compare"),
    "CampaignSpec": ("experiments", "CampaignSpec"),
    "certify": ("verify", "certify.certify"),
    "StepErrors": ("verify", "StepErrors"),
    "prove_c": ("verify", "prove_c.prove_c"),
    "run_campaign": ("experiments", "run_campaign"),
    "run_mcu": ("verify", "run_mcu"),
    "misra_report": ("verify", "misra_report"),
    "TuneSpec": ("experiments", "TuneSpec"),
    "tune": ("experiments", "tune"),
}


def __getattr__(name: str):  # noqa: ANN202 - module attributes on demand (PEP 562)
    import importlib

    if name in _LAZY:
        module, attr = _LAZY[name]
        value = importlib.import_module(f".{module}", __name__)
        for part in attr.split("."):  # a sub-package's name, or a name of a module it offers
            value = getattr(value, part)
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
