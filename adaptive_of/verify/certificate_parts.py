"""The typed parts of a certificate: its region, estimate box, details, run checks and interval-proof section.

Each is a frozen :class:`~adaptive_of.core.Result` whose ``as_dict`` writes the keys, in the order, of the
certificate's JSON (``certify --json``, ``certificate.json``; docs/guide/certify.md). A field that one kind of
certificate leaves out of its JSON (the refused one, the tracked r1(t) one) is None here and absent there.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..core import JSONObject, Result, plain

if TYPE_CHECKING:
    from ..proof import BallCheck
    from .horizon_witness import HorizonWitness
    from .step_errors import StepErrors


def _entries(r: Result, rename: dict[str, str] | None = None, optional: frozenset[str] = frozenset()) -> JSONObject:
    """``r``'s fields as JSON in their order: ``rename`` gives a field its JSON key, a field of ``optional``
    that is None is left out."""
    rename = rename or {}
    return {rename.get(f.name, f.name): plain(getattr(r, f.name)) for f in dataclasses.fields(r)  # type: ignore[arg-type]
            if not (f.name in optional and getattr(r, f.name) is None)}  # fmt: skip


@dataclass(frozen=True)
class Region(Result):
    """Where a certificate's bounds hold: the kind of argument, the operating point, the units, the actuator.

    The refused certificate has the kind and an empty operating point only; the tracked one no actuator range.
    """

    kind: str
    operating_point: dict[str, float]  # state name -> value (positions in counts)
    velocity_unit: str | None = None
    command_unit: str | None = None
    actuator_range: tuple[float, float] | None = None  # the saturation of the map and of the step

    def as_dict(self) -> JSONObject:
        """JSON-ready (the fields left out of this kind of certificate absent)."""
        return _entries(self, optional=frozenset({"velocity_unit", "command_unit", "actuator_range"}))


@dataclass(frozen=True)
class EstimateBox(Result):
    """The estimates' box: name -> ``(lo, hi)`` of each theta_hat, the nominal run's rate and how it was made
    (``made_from``, the JSON's ``from``); the refused certificate has the bounds only."""

    bounds: dict[str, tuple[float, float]]
    rate_hz: float | None = None
    made_from: str | None = None

    def as_dict(self) -> JSONObject:
        """JSON-ready (``made_from`` as ``from``)."""
        return _entries(self, {"made_from": "from"}, frozenset({"rate_hz", "made_from"}))


@dataclass(frozen=True)
class RunFailure(Result):
    """The first period of the run grid whose C loop does not settle, and why."""

    period_s: float
    why: str


@dataclass(frozen=True)
class RunCheck(Result):
    """The run check of the linearised certificate: the periods run (the grid), the first failure, each run's
    length."""

    periods_run: tuple[float, ...]
    first_failure: RunFailure | None
    run_s: float


@dataclass(frozen=True)
class ProofRun(Result):
    """The check of the proof by a run at the proven period: whether the C loop settles, with why not
    (``why``, a divergence) or its late position error."""

    period_s: float
    run_s: float
    settles: bool
    why: str | None = None
    late_position_error_counts: float | None = None

    def as_dict(self) -> JSONObject:
        """JSON-ready (``why`` or ``late_position_error_counts``)."""
        return _entries(self, optional=frozenset({"why", "late_position_error_counts"}))


@dataclass(frozen=True)
class MarginalMode(Result):
    """A marginal mode of the full loop: its eigenvalue ``(re, im)``, decay rate and direction in the estimates."""

    eigenvalue: tuple[float, float]
    rate_per_s: float
    direction: dict[str, float]  # estimate name -> component (a unit vector)


@dataclass(frozen=True)
class LinearisedDetails(Result):
    """The details of the linearised certificate: spectral radii, limits, drifts, runs, the operating point.

    ``linearised_max_period_s`` is set (and written) when the interval proof replaced the period.
    """

    spectral_radius_frozen_at_period: tuple[float, float]
    max_period_per_box_point_s: tuple[float, float]
    linear_max_period_s: float
    drift_marginal_per_hour: dict[str, float]  # the marginal modes' part of drift_per_hour alone
    run_check: RunCheck | ProofRun | None  # None: not run
    box_points: int
    marginal_modes: tuple[MarginalMode, ...]
    state_bounds: dict[str, float]
    x2_operating: tuple[float, ...]
    u_operating: tuple[float, ...]
    step_errors: StepErrors
    pos_relative_to_r1: bool  # the operating point's positions: less r1's counts where the step tracks r1
    linearised_max_period_s: float | None = None

    def as_dict(self) -> JSONObject:
        """JSON-ready."""
        return _entries(self, optional=frozenset({"linearised_max_period_s"}))


@dataclass(frozen=True)
class TrackedDetails(Result):
    """The details of a certificate of a tracked r1(t) (no linearisation): the proof's run check, zero operating
    command and velocity; the step's errors enter the proof's inputs (``proof.inputs.step_errors``)."""

    run_check: ProofRun | None
    u_operating: tuple[float, ...]
    x2_operating: tuple[float, ...]

    @property
    def pos_relative_to_r1(self) -> bool:
        """False, as the certificate check has always read this kind."""
        return False

    def as_dict(self) -> JSONObject:
        """JSON-ready (``step_errors`` an empty object)."""
        return {**super().as_dict(), "step_errors": {}}


@dataclass(frozen=True)
class ProofEstimate(Result):
    """One estimate in the proof: its settled start range, its proven bound, its increment and what holds it."""

    start: tuple[float, float]
    bound: tuple[float, float]
    increment_per_sample: float
    kept_by: str


@dataclass(frozen=True)
class ProvenPeriod(Result):
    """One period the proof ran at: proven or not, its time, its boxes, why not."""

    period_s: float
    proven: bool
    seconds: float
    boxes: int
    why: str


@dataclass(frozen=True)
class ProvenSet(Result):
    """The invariant set: its centre, its coordinates (real and discs), radii, spectral radius, the least position
    extent any invariant set has (the linearised loop's), boxes, rounds."""

    centre: dict[str, float]
    real_coordinates: int
    discs: int
    radii: tuple[float, ...]
    spectral_radius: float
    least_position_extent_counts: tuple[float, ...]  # per axis: the linearised loop's minimal invariant set's
    boxes: int
    rounds: int


@dataclass(frozen=True)
class ProofInputs(Result):
    """The proof's bounded inputs: the quantisers, the step's errors, the plant parameters, the reference."""

    q_enc_counts: tuple[float, float]
    q_dac_codes: tuple[float, float]
    step_errors: dict[str, tuple[float, float]]
    plant_parameters: dict[str, tuple[float, float]]
    parameters_from: dict[str, str]
    reference: dict[str, tuple[float, ...]]


@dataclass(frozen=True)
class CertificateProof(Result):
    """The ``proof`` section of a certificate (see docs/guide/certify.md); the refused certificate's has no
    ``estimate_in_use``, ``command``, ``set`` (``proven_set`` here) or ``inputs``. ``checked_by``: the second
    evaluator's re-check, or the text saying why none ran."""

    method: str
    proven: bool
    why: str
    period_s: float
    box: dict[str, tuple[float, float]]
    box_counts: dict[str, tuple[float, float]]
    estimates: dict[str, ProofEstimate]
    horizon_s: float
    horizon_requested_s: float
    horizon_met: bool
    periods_proven: tuple[ProvenPeriod, ...]
    max_period_s: float
    linear_limit_s: float
    checked_by: BallCheck | str
    seconds: float
    estimate_in_use: dict[str, tuple[float, float]] | None = None
    command: tuple[float, ...] | None = None  # () when not proven
    proven_set: ProvenSet | None = None
    inputs: ProofInputs | None = None
    work: int = 0  # boxes the proofs enclosed (the work budget's measure: the same on any machine)
    #: the outer wall-clock cap's reason when it stopped a proof ("": it did not; else the result depends on the load)
    wall_clock_cap: str = ""
    #: the horizon's measured upper bracket (verify/horizon_witness.py; None: not sought, ``certify(witness=True)``)
    horizon_witness: HorizonWitness | None = None

    def as_dict(self) -> JSONObject:
        """JSON-ready, in the section's order."""
        out: JSONObject = {}
        for k, v in _entries(self, {"proven_set": "set"}, frozenset({"estimate_in_use", "command", "proven_set",
                                                                     "inputs"})).items():  # fmt: skip
            if k == "checked_by" and isinstance(v, str):
                v = {"evaluator": v}
            out[k] = v
        order = ("method", "proven", "why", "period_s", "box", "box_counts", "estimates", "estimate_in_use",
                 "command", "horizon_s", "horizon_requested_s", "horizon_met", "periods_proven", "max_period_s",
                 "linear_limit_s", "horizon_witness", "set", "inputs", "checked_by", "work", "wall_clock_cap",
                 "seconds")  # fmt: skip
        return {k: out[k] for k in order if k in out}
