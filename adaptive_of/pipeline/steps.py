"""The library's steps: read a spec -> derive and prove -> generate C -> simulate; the CLI only prints them."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import sympy as sp

from .. import plants
from ..codegen import FixedStep, build_step, generate, generate_fixed
from ..core import SpecError, budget, escape, limit, to_sympy, to_text
from ..design import Design
from ..plants import authority_constraint
from ..proof import verify
from ..spec import Spec
from .loading import as_spec
from .results import Derivation, GeneratedCode, ProofError, RunResult

if TYPE_CHECKING:  # annotations only: python-control and the runs are imported when used
    from ..interop import ControlSystems
    from ..sim import CertificateCheck, RunSummary, Trajectory


def build_design(spec: Spec) -> Design:
    """The symbolic design of a spec, by its plant class, with the actuator's authority constraint of a
    one-sided actuator (:func:`adaptive_of.plants.authority.authority_constraint`)."""
    cls = plants.get(spec.plant_class)
    design = cls.build(spec)
    one_sided = spec.target is not None and not spec.target.symmetric
    extra = authority_constraint(spec, cls.model) if one_sided else None
    return design if extra is None else replace(design, constraints=(*design.constraints, extra))


def law_texts(design: Design) -> dict[str, str | list[str]]:
    """Each law in the spec's expression syntax (a list for vector laws)."""
    out: dict[str, str | list[str]] = {}
    for d in design.laws():
        texts = [to_text(e) for e in to_sympy([d.expr])]
        out[d.name] = texts if d.is_vector else texts[0]
    return out


def sympy_of(expr: ca.SX) -> list[sp.Expr]:
    """SymPy of an SX expression as written (placeholders kept), for display."""
    return to_sympy([expr])


def subsystem_of(spec: Spec | str | Path) -> tuple[Spec, tuple[str, ...]]:
    """The spec of an underactuated plant's actuated subsystem (its plant class's), and the notes that say what
    it leaves out: the couplings to the unactuated axes, taken as a bounded input d(t), so that the subsystem's
    V-dot is its claimed one plus s'd (errors ultimately within a bound of |d| while the unactuated axes stay
    bounded, which the subsystem's design does not ensure).

    Raises
    ------
    SpecError
        When the plant is not underactuated (every equation has an input), or its class has no subsystems.
    DesignError
        When no subsystem can be designed either (the reason named).
    """
    from .loading import spec_from_dict

    spec = as_spec(spec)
    hook = getattr(plants.get(spec.plant_class), "subsystem", None)  # an optional hook of the class
    found = hook(spec) if hook is not None else None
    if found is None:
        raise SpecError("--subsystem: the plant is not underactuated (every equation has an input): derive it as "
                        "it is", spec.source)  # fmt: skip
    data, notes = found
    return spec_from_dict(data, f"{spec.source} (its actuated subsystem)"), notes


def derive(
    spec: Spec | str | Path, max_seconds: float | None = None, started: float | None = None, subsystem: bool = False
) -> Derivation:
    """Build a design's laws symbolically and prove them.

    Parameters
    ----------
    spec : Spec or str
        A Spec, a built-in design name or a path to a TOML spec.
    max_seconds : float, optional
        The CPU budget of build and proof (default ``$ADAPTIVE_OF_MAX_SECONDS``, else 30 s; 0 for
        none): a spec within the expression limits that would take longer is a SpecError.
    started : float, optional
        The ``time.monotonic()`` the budget counts from (default: this call); the command line passes
        its own start, so that ``adaptive-of derive`` ends, imports included, within the limit.
    subsystem : bool
        Design the actuated subsystem of an underactuated plant (:func:`subsystem_of`) instead.

    Returns
    -------
    Derivation
        ``.passed``, ``.checks``, ``.laws``, ``.markdown()``.

    Raises
    ------
    SpecError
        For an invalid spec; DesignError when the procedure cannot be carried out.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> aof.derive("scalar_stabilization").passed
    True
    """
    t0 = time.perf_counter()
    spec = as_spec(spec)
    notes: tuple[str, ...] = ()
    if subsystem:
        spec, notes = subsystem_of(spec)
    with budget(limit(max_seconds), f"derive of {spec.source}", started):
        design = build_design(spec)
        if notes:
            design = replace(design, notes=(*notes, *design.notes))
        checks = verify(design)
        laws = law_texts(design)
    return Derivation(spec, design, laws, checks, time.perf_counter() - t0)


def as_derivation(d: Derivation | Spec | str | Path) -> Derivation:
    """A design given in any form the library's functions accept, derived and proved (a Derivation as it is).

    Parameters
    ----------
    d : Derivation, Spec, str or Path
        A derivation, a spec, a built-in name or a spec path.

    Raises
    ------
    SpecError
        For a missing or invalid spec, or an object that is none of these.
    """
    return d if isinstance(d, Derivation) else derive(as_spec(d))


def require_proof(d: Derivation, what: str) -> None:
    """Raise ProofError unless every check passed (and a SpecError for violated conditions)."""
    d.design.require_constraints()
    if not d.passed:
        broken = [f"{c.label}: {c.text} [{c.values}]" for c in d.design.constraints if not c.holds]
        raise ProofError(
            f"{d.spec.source}: refusing to {what} a design that fails {', '.join(d.failed)}"
            + (f" (constraint {'; '.join(broken)} VIOLATED)" if broken else "")
            + " (--unproven to do it anyway, labelled unproven)",
            d.failed,
        )


def generate_c(
    d: Derivation | Spec | str | Path,
    real: str | None = None,
    unproven: bool = False,
    plant: bool = True,
    fixed: FixedStep | None = None,
) -> GeneratedCode:
    """Generate the controller's C (verified first) in one precision or both.

    Parameters
    ----------
    d : Derivation, Spec or str
        A derivation (proved), or what :func:`derive` accepts.
    real : {"double", "float", "q31"}, optional
        One precision; by default double and float (and q31 when the spec's ``[target] real`` is q31).
    unproven : bool
        Generate even if a check fails (the result is marked unproven).
    plant : bool
        Also generate the simulated target's files (``sim/``).
    fixed : FixedStep, optional
        The fixed-point step, for q31 (``aof.generate_c`` plans it over prove-c's envelope).

    Raises
    ------
    ProofError
        If a check fails and ``unproven`` is False.
    SpecError
        If the spec has no [target], or for q31 without its fixed-point step.
    """
    d = as_derivation(d)
    if not unproven:
        require_proof(d, "generate code for")
    else:
        d.design.require_constraints()
    if real not in (None, "double", "float", "q31"):
        raise SpecError(f"real must be 'double', 'float' or 'q31', got {real!r}")
    step = build_step(d.design)
    model = plants.get(d.spec.plant_class).model(d.spec) if plant else None
    reals = [real] if real else ["double", "float"] + (["q31"] if _target_real(d.spec) == "q31" else [])
    folders = []
    for r in reals:
        if r == "q31":
            if fixed is None:
                raise SpecError("the q31 step is planned over prove-c's envelope: use aof.generate_c, or pass fixed="
                                "aof.fixed_step(d)")  # fmt: skip
            folders.append(generate_fixed(fixed, d.spec, model))
        else:
            folders.append(generate(step, d.spec, r, model))
    return GeneratedCode(d.spec.name, tuple(folders), unproven and not d.passed)


def _target_real(spec: Spec) -> str:
    return spec.target.real if spec.target is not None else "double"


def export_fmu(
    d: Derivation | Spec | str | Path,
    out: str | Path,
    real: str = "double",
    fmi: int = 2,
    plant: bool = False,
    unproven: bool = False,
) -> list[Path]:
    """Build the controller's co-simulation FMU (and with ``plant`` the simulated plant's) into ``out``.

    Parameters
    ----------
    d : Derivation, Spec or str
        A derivation (proved), or what :func:`derive` accepts.
    out : str or Path
        The folder the ``.fmu`` files are written to (created).
    real : {"double", "float"}
        The controller's precision.
    fmi : {2, 3}
        The FMI version (co-simulation).
    plant : bool
        Also the plant FMU: the spec's equations with its true parameters, the DAC and the encoder.
    unproven : bool
        Build even if a check fails (the description says so).

    Returns
    -------
    list of Path
        The FMU files written: ``<name>_controller.fmu`` (``_float`` in float), ``<name>_plant.fmu``.

    Raises
    ------
    ProofError
        If a check fails and ``unproven`` is False.
    SpecError
        For a bad precision or version, or a spec without [target].
    MissingExtraError
        Without FMPy (``pip install 'adaptive-of[fmu]'``).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     [path.name for path in aof.export_fmu("pendulum", folder, plant=True)]
    ['pendulum_controller.fmu', 'pendulum_plant.fmu']
    """
    from ..codegen import FMI_VERSIONS, build_fmu
    from ..core import require

    if real not in ("double", "float"):
        raise SpecError(f"real must be 'double' or 'float', got {real!r}")
    if fmi not in FMI_VERSIONS:
        raise SpecError(f"fmi must be 2 or 3, got {fmi!r}")
    require("fmpy", "fmu")
    d = as_derivation(d)
    if not unproven:
        require_proof(d, "build an FMU of")
    else:
        d.design.require_constraints()
    step = build_step(d.design)
    model = plants.get(d.spec.plant_class).model(d.spec)
    verdict_ = "proved: every check passed" if d.passed else f"UNPROVEN: fails {', '.join(d.failed)}"
    kinds = ("controller", "plant") if plant else ("controller",)
    return [build_fmu(step, d.spec, model, k, real, fmi, verdict_).write(out) for k in kinds]


def to_control(d: Derivation | Design | Spec | str | Path) -> ControlSystems:
    """The design's loop as python-control systems: plant, continuous controller, closed loop, sampled controller.

    Parameters
    ----------
    d : Derivation, Design, Spec or str
        A derivation or a design, or a spec, a built-in name or a path (built, not proved).

    Returns
    -------
    ControlSystems
        ``.plant`` and ``.controller`` (continuous ``NonlinearIOSystem``, signals ``u`` and ``y``),
        ``.closed_loop`` (their ``control.interconnect``) and its initial state ``.x0``; with a
        [target], ``.sampled_controller`` (discrete time, ``dt = 1 / rate_hz``: raw counters in,
        the saturated command in DAC counts out), ``.sampled_plant``, ``.sampled_loop`` and
        ``.sampled_x0``.

    Raises
    ------
    MissingExtraError
        Without python-control (``pip install 'adaptive-of[control]'``).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> systems = aof.to_control("pendulum")
    >>> systems.closed_loop
    <InterconnectedSystem closed_loop: [] -> ['y', 'u']>
    """
    from ..interop import to_control as systems

    if isinstance(d, Derivation):
        design = d.design
    elif isinstance(d, Design):
        design = d
    else:
        design = build_design(as_spec(d))
    return systems(design)


def simulate(
    d: Derivation | Spec | str | Path,
    mode: str = "continuous",
    t_end: float | None = None,
    unproven: bool = False,
    certificate: CertificateCheck | None = None,
    fixed: FixedStep | None = None,
    measure: bool = True,
) -> Trajectory:
    """Simulate the closed loop with the step it is given: :func:`adaptive_of.simulate` without the q31 planning.

    ``d``, ``mode``, ``t_end``, ``unproven`` and ``certificate`` are :func:`adaptive_of.simulate`'s
    (documented there once; that function plans the fixed-point step and calls this one), and so is
    the returned :class:`~adaptive_of.sim.Trajectory`.

    Parameters
    ----------
    fixed : FixedStep, optional
        The fixed-point step the loop modes run when the spec's ``[target] real`` is q31
        (``aof.simulate`` plans it over prove-c's envelope).
    measure : bool
        Measure the requirements on every sample as the run goes (``.every_sample``), whatever rows it
        keeps (the default); False: on the kept rows only.
    """
    from ..sim import simulate as run_mode

    d = as_derivation(d)
    if not unproven:
        require_proof(d, "simulate")
    else:
        d.design.require_constraints()
    if mode != "continuous" and _target_real(d.spec) == "q31" and fixed is None:
        raise SpecError("the spec's [target] real is q31: its step is planned over prove-c's envelope: use "
                        "aof.simulate, or pass fixed=aof.fixed_step(d)", d.spec.source, "target.real")  # fmt: skip
    if t_end is None:
        from ..sim import run_length

        t_end = run_length(d.design).seconds
    traj = run_mode(d.design, mode, t_end, fixed=fixed if mode != "continuous" else None, measure=measure)
    return replace(traj, unproven=not d.passed, certificate=certificate if mode != "continuous" else None)


def verdict(summary: RunSummary, strict: bool = False) -> str | None:
    """One line saying why a run failed, or None if it did not.

    A run fails when it diverged (a plant or controller state, or the command, non-finite or
    beyond 1e12), when a requirement fails (named with its limit and the measured value, in the
    spec's units), or when the run contradicts a claim (status ``fails``). A requirement or a claim
    that is not applicable (or not measured) counts neither way; a claim not yet met in a finite run
    does not fail it, unless ``strict`` (then a claim not yet met and a requirement not measured fail
    too: every asymptotic claim must already be met within the run).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> run = aof.simulate("pendulum", t_end=10.0)
    >>> print(aof.verdict(run.summary()))   # None: no divergence, requirement or claim failed
    None
    """
    reasons = []
    if summary.diverged:
        what, why = summary.diverged_signal, summary.diverged_reason
        reasons.append(
            f"the run diverged at t = {summary.diverged_at} s"
            + (
                f" ({why})"
                if why
                else f" ({what} non-finite or beyond 1e12)"
                if what
                else " (a state non-finite or beyond 1e12)"
            )  # fmt: skip
        )
    bad = ("fails", "not measured") if strict else ("fails",)
    failed = [r for r in summary.requirements if r.status in bad]
    if failed:
        reasons.append(
            f"{len(failed)} requirement(s) not met: "
            + "; ".join(
                f"{r.requirement} {r.limit:g} {r.unit}, measured {r.measured:.4g} {r.unit}"
                if r.measured is not None
                else f"{r.requirement} {r.limit:g} {r.unit}, "
                + ("never met" if r.status == "fails" else "not measured")
                for r in failed
            )  # fmt: skip
        )
    claims = summary.claims
    contradicted = [c.claim for c in claims if c.status == "fails"]
    if contradicted:
        reasons.append(f"{len(contradicted)} claim(s) contradicted by the run: " + "; ".join(contradicted))
    if strict:
        pending = [c.claim for c in claims if c.status == "not yet met"]
        if pending:
            reasons.append(f"{len(pending)} claim(s) not yet met (--strict): " + "; ".join(pending))
    return "; ".join(reasons) if reasons else None


def run_all(
    d: Derivation | Spec | str | Path,
    t_end: float | None = None,
    unproven: bool = False,
    certificate: Any = None,
    fixed: FixedStep | None = None,
) -> RunResult:
    """The main job: derive and prove, generate the C, simulate every mode the spec allows, plot.

    One layout for every design: ``derivation.md``, ``derivation.json``, ``generated/`` (when
    the spec has a [target]) and ``simulation/<mode>/`` (continuous always; discrete and c
    with a [target]) plus ``simulation/modes.png`` and ``agreement.json`` for several modes.
    With a ``certificate`` (``aof.certify(d)``): ``certificate.json``, a section of
    ``derivation.md``, and the quantised runs checked against it.
    """
    from ..output import report, run_files
    from ..sim import MODES, check_t_end

    d = as_derivation(d)
    if t_end is not None:
        check_t_end(t_end, d.spec.target.rate_hz if d.spec.target else None)
    if not unproven:
        require_proof(d, "run")
    if t_end is None:
        from ..sim import run_length

        t_end = run_length(d.design).seconds
    files: dict[str, str | bytes] = {"derivation.json": report.json_text(d) + "\n"}
    if certificate is not None:
        files["certificate.json"] = escape.json_text(certificate.as_dict()) + "\n"
    check = certificate.check() if certificate is not None else None
    modes = ["continuous"]
    if d.spec.target is not None:
        code = generate_c(d, unproven=unproven, fixed=fixed)
        files.update({f"generated/{k}": v for k, v in code.files.items()})
        modes = list(MODES)
    runs = [simulate(d, mode, t_end, unproven, check, fixed) for mode in modes]
    sim_files, summaries = run_files(runs, "simulation/", always_folders=True)
    files.update(sim_files)
    markdown = report.markdown(d, sorted(k for k in sim_files if k.endswith(".png")))
    if certificate is not None:
        markdown += certificate.markdown()
    files["derivation.md"] = markdown
    return RunResult(d, files, runs, summaries)
