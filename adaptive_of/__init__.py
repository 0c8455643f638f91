"""adaptive-of: adaptive output-feedback controllers that need position only, derived, proved and generated.

The library is the way in; the ``adaptive-of`` command line prints what it returns::

    import adaptive_of as aof
    spec = aof.load_spec("cmg_rotor")        # a built-in name or a path; also parse_spec, spec_from_dict
    d = aof.derive(spec)                      # Derivation: .passed, .checks, .laws, .markdown()
    code = aof.generate_c(d, real="float")    # GeneratedCode: .files, .write(folder), .check(folder)
    t = aof.simulate(d, mode="discrete", t_end=20)   # Trajectory: t["x1"], .to_csv(), .summary(), .plot()
"""

__version__ = "0.2.0"

# The modules named like the API's functions are imported first, so that the functions below
# are what ``aof.simulate``, ``aof.compare`` and ``aof.bench`` name (a submodule imported
# later would otherwise replace the package attribute).
from . import bench as _bench_module  # noqa: E402, F401
from . import compare as _compare_module  # noqa: E402, F401
from . import plants  # noqa: E402
from . import simulate as _simulate_module  # noqa: E402, F401
from .errors import AdaptiveOfError, DesignError, ExprError, SpecError, VerificationError  # noqa: E402
from .pipeline import (  # noqa: E402
    Derivation,
    GeneratedCode,
    ProofError,
    RunResult,
    derive,
    generate_c,
    run_all,
    simulate,  # noqa: E402
    verdict,
)
from .plants import Claim, PlantClass, PlantModel, SimplePlantClass, register_plant_class  # noqa: E402
from .spec import Spec, builtin_names, load_spec, parse_spec, spec_from_dict  # noqa: E402
from .spec import resolve_path as designs_path  # noqa: E402


def compare(design, t_end: float = 300.0):  # noqa: ANN001, ANN201 - see adaptive_of.compare.compare
    """Run the design beside its plant class's baseline controllers (see :func:`adaptive_of.compare.compare`)."""
    return _compare_module.compare(design, t_end)


def bench(progress: bool = True) -> dict:
    """Every measurement of ``adaptive-of bench`` as a dict (see :mod:`adaptive_of.bench`)."""
    return _bench_module.run(progress)


_LAZY = {  # heavier parts (Dask, the cross toolchain) imported on first use
    "CampaignSpec": ("montecarlo", "CampaignSpec"),
    "run_campaign": ("montecarlo", "run_campaign"),
    "run_mcu": ("mcu", "run_mcu"),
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
    "VerificationError",
    "__version__",
    "bench",
    "builtin_names",
    "compare",
    "derive",
    "designs_path",
    "generate_c",
    "load_spec",
    "parse_spec",
    "plants",
    "register_plant_class",
    "run_all",
    "run_campaign",
    "run_mcu",
    "simulate",
    "spec_from_dict",
    "verdict",
]
