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
the built-in classes), ``codegen`` (the controller step, C, the toolchain), ``sim`` (runs and
their summaries and figures), ``output`` (reports and files), ``pipeline`` (the library's steps)
and ``studies`` (comparison, Monte Carlo, benchmarks, the microcontroller). No module imports
one of a layer above it.
"""

from . import plants  # noqa: F401 - aof.plants: the protocol and the registry
from .core.errors import AdaptiveOfError, DesignError, ExprError, SpecError, VerificationError
from .core.version import __version__
from .pipeline.loading import load_spec, parse_spec, spec_from_dict
from .pipeline.steps import (
    Derivation,
    GeneratedCode,
    ProofError,
    RunResult,
    derive,
    generate_c,
    run_all,
    simulate,
    verdict,
)
from .plants import Claim, PlantClass, PlantModel, SimplePlantClass, register_plant_class
from .plants import get as plant_class
from .sim.trajectory import Trajectory
from .spec.model import Spec
from .spec.reader import builtin_names
from .spec.reader import resolve_path as designs_path
from .studies.benchmarks import bench
from .studies.comparison import compare

_LAZY = {  # heavier parts (Dask, the cross toolchain) imported on first use
    "CampaignSpec": ("studies.montecarlo", "CampaignSpec"),
    "certify": ("studies.certify", "certify"),
    "run_campaign": ("studies.montecarlo", "run_campaign"),
    "run_mcu": ("studies.mcu", "run_mcu"),
    "TuneSpec": ("studies.tuning", "TuneSpec"),
    "tune": ("studies.tuning", "tune"),
}


def __getattr__(name: str):  # noqa: ANN202 - module attributes on demand (PEP 562)
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(f".{module}", __name__), attr)
    raise AttributeError(f"module 'adaptive_of' has no attribute {name!r}")


__all__ = [
    "CampaignSpec",
    "AdaptiveOfError",
    "Claim",
    "Derivation",
    "DesignError",
    "ExprError",
    "GeneratedCode",
    "PlantClass",
    "PlantModel",
    "ProofError",
    "RunResult",
    "SimplePlantClass",
    "Spec",
    "SpecError",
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
    "generate_c",
    "load_spec",
    "parse_spec",
    "plant_class",
    "register_plant_class",
    "run_all",
    "run_campaign",
    "run_mcu",
    "simulate",
    "spec_from_dict",
    "tune",
    "verdict",
]
