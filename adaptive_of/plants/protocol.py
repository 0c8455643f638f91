"""The plant-class protocol: what a plugin provides, and the typed data it hands to the generic layers.

The generic layers (spec reading, codegen, simulation, summaries, plots, reports, studies) know
a plant class only through :class:`PlantClass`; :mod:`adaptive_of.plants.registry` finds a class
by its name. Every hook is declared here; :class:`SimplePlantClass` gives the optional ones
their defaults.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import casadi as ca

from ..core import JSONObject, Result

if TYPE_CHECKING:  # annotations only: the protocol module stays a leaf
    from ..design import Design
    from ..spec import ClassTables, Spec, Table, TomlDocument

#: The figures a class may name a report figure for: one run's overview, and the modes compared.
FIGURES = ("run", "modes")


@dataclass(frozen=True, eq=False)
class PlantModel:
    r"""The plant's own equations for simulation: :math:`\dot x_1 = x_2,\ \dot x_2 = a(x_1, x_2, u, p)`.

    Parameters
    ----------
    x1, x2, u : casadi.SX
        Column symbols of the position, velocity and input (``n`` each; with ``rate`` given they
        may differ in length: a quaternion x1 of 4, a body rate x2 and a torque u of 3).
    p : casadi.SX
        Column of the plant parameters (possibly empty); their values are ``p_values``.
    accel : casadi.SX
        The acceleration, ``n`` entries, in ``x1, x2, u, p``.
    p_names, p_values : tuple
        Name and the spec's true value of each entry of ``p``.
    unknowns : mapping
        Each unknown parameter of the design, by name, as an expression of ``p``: what an
        estimate's true value is for a sampled plant (``c/b`` of the rotor's p, or ``theta_1 =
        k/m`` of a user's m and k).
    rate : casadi.SX, optional
        :math:`\dot x_1` in ``x1, x2`` when it is not ``x2`` (attitude kinematics); None: ``x2``.
    unit_norm : bool
        The loops normalise x1 to unit length after every sample (a quaternion integrated by RK4).
    domain : tuple, optional
        The open interval ``(lo, hi)`` of x1 (one position) where the equations hold, None for no
        end (a measured input gain's, singular at its ends); None: everywhere.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> model = aof.plant_class("scalar").model(aof.load_spec("pendulum"))
    >>> isinstance(model, aof.PlantModel)
    True
    """

    x1: ca.SX
    x2: ca.SX
    u: ca.SX
    p: ca.SX
    accel: ca.SX
    p_names: tuple[str, ...] = ()
    p_values: tuple[float, ...] = ()
    unknowns: Mapping[str, ca.SX] = field(default_factory=dict)
    rate: ca.SX | None = None
    unit_norm: bool = False
    domain: tuple[float | None, float | None] | None = None

    @property
    def n(self) -> int:
        """Number of positions (measured channels)."""
        return int(self.x1.numel())

    @property
    def n2(self) -> int:
        """Number of velocities (x2)."""
        return int(self.x2.numel())

    @property
    def nu(self) -> int:
        """Number of inputs (commands)."""
        return int(self.u.numel())


@dataclass(frozen=True)
class Claim(Result):
    """One claim of a run (the report's, or the user's), its verdict and the number behind it.

    ``status`` is one of :data:`STATUSES`: ``holds``; ``fails`` (the run contradicts the claim: the
    only verdict that fails a run); ``not applicable`` (its premise is absent, e.g. convergence of
    the estimates without persistent excitation); ``not yet met`` (an asymptotic claim whose trend
    is right in a finite run). Given only ``holds``, the status is ``holds`` or ``fails``.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> aof.Claim("the states are regulated to zero", True, "max 2 counts").status
    'holds'
    """

    claim: str
    holds: bool
    value: str
    status: str = ""

    def __post_init__(self) -> None:
        status = self.status or ("holds" if self.holds else "fails")
        if status not in STATUSES:
            raise ValueError(f"a claim's status is one of {', '.join(STATUSES)}, got {status!r}")
        object.__setattr__(self, "status", status)
        object.__setattr__(self, "holds", status == "holds")

    @property
    def failed(self) -> bool:
        """Does the run contradict the claim?"""
        return self.status == "fails"

    def as_dict(self) -> JSONObject:
        return {"claim": self.claim, "holds": bool(self.holds), "status": self.status, "value": self.value}


#: The learning-rate and initial-estimate keys of most classes (see :attr:`SimplePlantClass.learning`).
LEARNING = (("gamma",), ("theta_hat",))

#: The verdicts of a claim, see :class:`Claim`.
STATUSES = ("holds", "fails", "not applicable", "not yet met")


@dataclass(frozen=True)
class Baseline:
    """A comparison controller of a plant class: its title for tables, and a maker of its loop controller.

    ``controller()`` returns a fresh controller of the generic quantised loop (the interface of
    :class:`adaptive_of.sim.twin.DesignController`: ``before``, ``command``, ``after``, ``quantize``).
    """

    title: str
    controller: Callable[[], Any]


class RunRequirement(Protocol):
    """A requirement measured on a run, as a claim reads it (:class:`adaptive_of.sim.RequirementResult` is one)."""

    @property
    def requirement(self) -> str: ...

    @property
    def limit(self) -> float: ...


class RunEstimate(Protocol):
    """An estimate at a run's end, as a claim reads it (:class:`adaptive_of.sim.FinalEstimate` is one)."""

    @property
    def rel_error(self) -> float: ...


class RunNumbers(Protocol):
    """What a plant class's claims read of a run's summary (:class:`adaptive_of.sim.RunSummary` is one).

    ``requirements`` as measured on the run, ``excitation`` its measure of persistent excitation (``measure``,
    ``threshold``, ``window_s``), ``final_estimates`` by estimate column, the full-rate ``saturated_samples`` and
    ``peak_abs_u``, and when the run diverged (``diverged_at``, None if it did not or no time is known).
    """

    @property
    def requirements(self) -> Sequence[RunRequirement]: ...

    @property
    def excitation(self) -> Mapping[str, float | str | None]: ...

    @property
    def final_estimates(self) -> Mapping[str, RunEstimate]: ...

    @property
    def saturated_samples(self) -> int: ...

    @property
    def peak_abs_u(self) -> float: ...

    @property
    def diverged_at(self) -> float | None: ...


@runtime_checkable
class PlantClass(Protocol):
    """What a plant class provides: its spec tables, its design, its equations, its claims, its extras.

    Attributes
    ----------
    name : str
        The ``[plant] class`` value.
    description : str
        One line for listings.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> isinstance(aof.plant_class("scalar"), aof.PlantClass)
    True
    """

    name: str
    description: str

    def read(self, root: Table, plant: Table) -> ClassTables:
        """Consume the class's keys: returns (plant data, unknowns, design numbers, initial values)."""

    def build(self, spec: Spec) -> Design:
        """The symbolic design (laws, field, Lyapunov claims, constraints, estimates with their truths)."""

    def model(self, spec: Spec) -> PlantModel:
        """The plant's equations with its parameters, for the simulated target."""

    def claims(self, run: Any, summary: RunNumbers) -> list[Claim]:
        """The claims a run is measured against (may be empty)."""

    def figure_ref(self, spec: Spec, figure: str) -> str | None:
        """The report figure a shipped spec reproduces in ``figure`` (one of :data:`FIGURES`), else None."""

    def baselines(self, design: Design) -> Mapping[str, Baseline]:
        """Comparison controllers by identifier (``observer``, ...); empty when the class has none."""

    def classification(self, spec: Spec) -> JSONObject | None:
        """A JSON-ready classification of the spec's plant for reports (written as it is), or None."""

    def requirements(self, spec: Spec) -> Mapping[str, float]:
        """The class's default requirements of a spec without ``[requirements]`` (keys of that table)."""


def _no_claims(run: Any, summary: RunNumbers) -> list[Claim]:
    return []


def _no_figure(spec: Any, figure: str) -> str | None:
    return None


def _no_baselines(design: Any) -> Mapping[str, Baseline]:
    return {}


def _no_classification(spec: Any) -> JSONObject | None:
    return None


def _no_requirements(spec: Any) -> dict[str, float]:
    return {}


@dataclass(frozen=True)
class SimplePlantClass:
    """A plant class made of plain functions (the built-in classes are instances).

    Parameters
    ----------
    name, description : str
        The class name used in specs, and one line for listings.
    read, build, model : callable
        See :class:`PlantClass`.
    claims : callable, optional
        ``(run, summary) -> list[Claim]``; none by default.
    figure_ref : callable, optional
        ``(spec, figure) -> str | None``; None by default.
    baselines : callable, optional
        ``design -> {identifier: Baseline}``; none by default.
    classification : callable, optional
        ``spec -> dict | None``; None by default.
    requirements : callable, optional
        ``spec -> {key: value}`` of default requirements; none by default (the target's apply).
    campaign_claims : callable, optional
        ``(spec, numbers) -> list[Claim]``: :attr:`claims` from the numbers a Monte Carlo batch
        measures in C (peaks, saturation, the velocity step's overshoot, sign changes and final
        error), so that a campaign needs no trajectory per run; None (the default): a campaign
        reads every run's rows and calls :attr:`claims`.
    learning : callable, optional
        ``spec -> (rate keys, estimate keys)``: the ``[design]`` keys of the learning rates and the
        ``[initial]`` keys of the initial estimates, in the order of the design's estimates (what
        ``gamma = "auto"`` and ``theta_hat = "nominal"`` fill in); by default ``gamma`` and ``theta_hat``.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> isinstance(aof.plant_class("scalar"), aof.SimplePlantClass)   # a built-in class, made with it
    True
    """

    name: str
    description: str
    read: Callable[..., ClassTables]
    build: Callable[..., Design]
    model: Callable[..., PlantModel]
    claims: Callable[..., list[Claim]] = field(default=_no_claims)
    figure_ref: Callable[..., str | None] = field(default=_no_figure)
    baselines: Callable[..., Mapping[str, Baseline]] = field(default=_no_baselines)
    classification: Callable[..., JSONObject | None] = field(default=_no_classification)
    requirements: Callable[..., Mapping[str, float]] = field(default=_no_requirements)
    campaign_claims: Callable[..., list[Claim]] | None = None
    #: ``spec -> (tables, notes) | None``: an underactuated plant's actuated subsystem as the tables of a spec
    #: of its own and the notes saying what it leaves out (``derive --subsystem``); None: the class has none
    subsystem: Callable[..., tuple[TomlDocument, tuple[str, ...]] | None] | None = None
    learning: Callable[..., tuple[tuple[str, ...], tuple[str, ...]]] = field(default=lambda spec: LEARNING)


#: The hooks every plant class has (checked when a class is registered).
HOOKS = ("read", "build", "model", "claims", "figure_ref", "baselines", "classification", "requirements")
