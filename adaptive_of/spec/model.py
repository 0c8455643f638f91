"""The validated spec as frozen data: Spec, Unknown, Reference, Target."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import date, datetime, time
from typing import TypeAlias, Union

from ..core import AdaptiveOfError, SpecError

#: A value of a parsed TOML file (``tomllib``): what the spec reader takes, the one boundary where tables come in
#: as mappings.
TomlValue: TypeAlias = Union[str, int, float, bool, datetime, date, time, list["TomlValue"], "TomlDocument"]
#: A parsed TOML document (``tomllib.loads(text)``) or a table of one.
TomlDocument: TypeAlias = Mapping[str, TomlValue]
#: A spec's [plant] table as its plant class read it: the class's own keys and values (numbers, vectors,
#: expressions, what the class derived from them), read by that class alone; other layers never index it.
PlantTable: TypeAlias = Mapping[str, object]


@dataclass(frozen=True)
class Unknown:
    """What is known of one unknown plant parameter.

    ``lower``/``upper`` are bounds (``abs_bound = B`` gives ``-B..B``; ``sign`` gives a
    bound at 0). ``true`` is used by simulation only, never by the design or its proof.
    ``nominal`` is the engineer's a-priori value (what ``theta_hat = "nominal"`` and
    ``gamma = "auto"`` start from; by default the middle of finite bounds).
    """

    name: str
    true: float | None = None
    lower: float | None = None
    upper: float | None = None
    sign: int | None = None
    nominal: float | None = None

    @property
    def prior(self) -> float | None:
        """The nominal value, else the middle of finite bounds, else None."""
        if self.nominal is not None:
            return self.nominal
        if self.lower is not None and self.upper is not None:
            return 0.5 * (self.lower + self.upper)
        return None


@dataclass(frozen=True)
class AutoValue:
    """A number the tool chose where the spec left it to it (``gamma = "auto"``, ``theta_hat = "nominal"``).

    ``key`` names it as the spec would (``design.gamma[2]``), ``why`` says how it was chosen.
    """

    key: str
    value: float
    why: str


#: Kinds of [reference]: none (stabilization), r1(t), report eq 4.42's velocity step, a prefiltered step.
REFERENCE_KINDS = ("expression", "velocity_step", "step")
#: The least prefilter order of a step of the position and of the velocity (so that r1..r4 exist), and the most.
STEP_MIN_ORDER = {"position": 3, "velocity": 2}
STEP_MAX_ORDER = 6


@dataclass(frozen=True)
class Reference:
    """The reference: none (stabilization), r1 as an expression of t, a velocity step, or a step.

    ``velocity_step`` is report eq 4.42 (``omega``, ``omega_n``, ``zeta``). ``step`` is a set-point
    ``value`` of the position or of the velocity (``of``) through the critically damped prefilter
    ``bandwidth^order / (s + bandwidth)^order``, whose states start at rest. For several axes
    ``r1`` and ``value`` may be tuples, one entry per axis (:attr:`axes`).
    """

    kind: str = "none"
    r1: str | tuple[str, ...] | None = None  # a tuple: one r1(t) per axis
    omega: float | None = None
    omega_n: float | None = None
    zeta: float | None = None
    value: float | tuple[float, ...] | None = None  # a tuple: one set-point per axis
    of: str = "position"
    order: int | None = None
    bandwidth: float | None = None

    @property
    def velocity(self) -> bool:
        """A velocity set-point: r2 tends to a constant and r1, its integral, grows without bound."""
        return self.kind == "velocity_step" or (self.kind == "step" and self.of == "velocity")

    @property
    def axes(self) -> int | None:
        """How many axes the reference is written for: None for one written as a scalar (or no reference)."""
        for v in (self.value, self.r1):
            if isinstance(v, tuple):
                return len(v)
        return None

    @property
    def setpoint(self) -> float | tuple[float, ...] | None:
        """The constant r2 (velocity) or r1 (position) a generated reference tends to; None for r1(t)."""
        if self.kind == "velocity_step":
            return self.omega
        return self.value if self.kind == "step" else None


POSITION_UNITS = ("counts", "rad", "m", "1")  # "1": dimensionless (quaternion components)
#: What ``u_unit`` defaults to when u is not the DAC code and the spec does not name its unit.
U_UNIT_UNNAMED = "unit of u"
#: The controller the simulated target runs ([target] real): floating point, or the fixed-point step.
REALS = ("double", "float", "q31")


class PrecisionError(AdaptiveOfError):
    """A step asked in a precision the design's [target] does not declare (exit 1: the design refuses it)."""

    def __init__(self, real: str, precisions: tuple[str, ...], name: str):
        self.real, self.precisions, self.name = real, precisions, name
        super().__init__(f"{name}: [target] precisions = [{', '.join(precisions)}] does not include {real!r}: "
                         f"the design does not support the {real} step")  # fmt: skip


@dataclass(frozen=True)
class Target:
    """The embedded target: loop rate, encoder, actuator limit and DAC, in the plant's own units.

    ``position_unit`` is what x1 is measured in: ``counts`` (the encoder count is the unit),
    ``rad`` (``counts_per_rev`` counts make 2 pi), ``m`` (``counts_per_unit`` counts make one
    metre) or ``1`` (dimensionless, ``counts_per_unit`` counts make 1: a star tracker's
    quaternion). ``u_max`` is the actuator limit in the plant's unit of u, reached at DAC code
    ``dac_max``. ``u_unit`` names that unit (``"N"``, ``"N m"``, ``"A^2"``; ``"counts"`` when u is the
    DAC code itself): every command figure and bound carries it. ``u_min`` is the lower end of the
    actuator's range (None: ``-u_max``, a symmetric actuator; ``0`` for a thrust or a V^2 that cannot be
    negative), reached at DAC code :attr:`dac_min`; the DAC keeps the rule code * u_per_dac_count = u.
    ``real`` is the controller the target runs, in the loops and on the microcontroller: ``double``
    (default), ``float``, or ``q31`` (the fixed-point step: integers only). ``precisions`` are the
    steps the design supports (default all of :data:`REALS`); one it leaves out (``q31`` for a law
    whose function arguments grow without bound, which no fixed-point table covers) is refused by
    name wherever it is asked for (:meth:`require`).
    """

    rate_hz: float
    counts_per_rev: int | None
    u_max: float
    position_unit: str = "counts"
    counts_per_unit: float | None = None
    dac_max: int = 32767
    u_unit: str = "counts"
    u_min: float | None = None
    real: str = "double"
    precisions: tuple[str, ...] = REALS

    def require(self, real: str, name: str) -> None:
        """Refuse a precision the spec's [target] does not declare (:class:`PrecisionError`, one line)."""
        if real not in self.precisions:
            raise PrecisionError(real, self.precisions, name)

    @property
    def u_low(self) -> float:
        """The lower end of the actuator's range, in u's unit (-u_max for a symmetric actuator)."""
        return -self.u_max if self.u_min is None else self.u_min

    @property
    def symmetric(self) -> bool:
        """Is the range [-u_max, u_max]?"""
        return self.u_min is None or self.u_min == -self.u_max

    @property
    def dac_min(self) -> int:
        """The lowest DAC code: the first code at or above u_min (-dac_max for a symmetric actuator)."""
        if self.symmetric:
            return -self.dac_max
        code = self.u_min * self.dac_max / self.u_max
        near = round(code)
        return int(near) if abs(code - near) <= 1e-9 * max(1.0, abs(code)) else math.ceil(code)

    @property
    def counts_per_position_unit(self) -> float:
        """Encoder counts per unit of x1 (1 for counts; counts_per_rev / 2 pi for rad)."""
        if self.position_unit == "counts":
            return 1.0
        if self.position_unit == "rad":
            return self.counts_per_rev / (2.0 * math.pi)
        return float(self.counts_per_unit)

    @property
    def u_per_dac_count(self) -> float:
        """The plant's u per DAC count (1 when u is in DAC counts, as for the report's rotor)."""
        return self.u_max / self.dac_max


#: The keys of [requirements], each in the spec's own units.
REQUIREMENT_KEYS = (
    "settling_time",  # s: the error enters its band by then and stays
    "position_band",  # x1's unit: the position error from then on (or over the last second)
    "position_band_counts",  # encoder counts: the same band, counted by the encoder
    "velocity_band",  # x1's unit per second: the velocity error
    "peak_command",  # u's unit: the largest command (at most u_max)
    "overshoot",  # percent of the step (set-points and stabilization)
)


@dataclass(frozen=True)
class Requirements:
    """What the user asks of the loop, in the spec's own units (None: not asked)."""

    settling_time: float | None = None
    position_band: float | None = None
    position_band_counts: float | None = None
    velocity_band: float | None = None
    peak_command: float | None = None
    overshoot: float | None = None

    def given(self) -> dict[str, float]:
        """The requirements that are set, by key."""
        return {k: getattr(self, k) for k in REQUIREMENT_KEYS if getattr(self, k) is not None}


#: The keys of [envelope] besides controller state names (each state: ``name = [lo, hi]``).
ENVELOPE_KEYS = ("position_counts", "speed", "horizon_s")


@dataclass(frozen=True)
class Envelope:
    """``[envelope]``: ranges the user declares for ``prove-c`` (beyond the report).

    ``states`` maps a controller state of the step (``theta_hat_2``, ``z``, ``r2_dev``) to
    ``(lo, hi)``; ``position_counts`` is the position, or the position error of a velocity
    reference, in encoder counts; ``speed`` bounds ``|x2|`` in x1's unit per second (it sets the
    encoder's per-sample change); ``horizon_s`` is how long the derived part of the envelope's
    nominal C run lasts. What is not declared is derived (:func:`adaptive_of.verify.prove_c.envelope`).
    """

    states: Mapping[str, tuple[float, float]]
    position_counts: tuple[float, float] | None = None
    speed: float | None = None
    horizon_s: float | None = None


@dataclass(frozen=True)
class Spec:
    """A validated design spec. Vectors are tuples; matrices are tuples of tuples.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> spec = aof.load_spec("cmg_rotor")
    >>> spec.target.rate_hz
    1000.0
    """

    name: str
    title: str
    source: str
    sha256: str
    plant_class: str
    plant: PlantTable
    unknowns: Mapping[str, Unknown | tuple[Unknown, ...]]
    design: Mapping[str, float | tuple[float, ...]]
    initial: Mapping[str, float | tuple[float, ...] | tuple[tuple[float, ...], ...]]
    reference: Reference
    target: Target | None
    laws: Mapping[str, str | tuple[str, ...]]
    requirements: Requirements | None = None  # None: the class's and the target's defaults
    envelope: Envelope | None = None  # None: prove-c derives the whole envelope
    auto: tuple[AutoValue, ...] = ()  # the numbers the tool chose (gamma = "auto", theta_hat = "nominal")


def true_value(spec: Spec, name: str) -> float:
    """The true value of an unknown (``theta_1``, ``b``, ``phi_2``), which simulation needs.

    Raises
    ------
    SpecError
        Naming the key when the spec does not give it.
    """
    for key, value in spec.unknowns.items():
        for u in value if isinstance(value, tuple) else (value,):
            if u.name == name:
                if u.true is None:
                    where = key if not isinstance(value, tuple) else f"{key}[{value.index(u) + 1}]"
                    raise SpecError(f"simulation needs the true value of {name}", spec.source, f"unknowns.{where}.true")
                return u.true
    raise KeyError(name)


#: What a plant class's reader returns, each table keyed by the spec's own key: (the class's plant numbers, its
#: unknowns, the design numbers, the initial values); the plant numbers are the class's own (read by it alone).
ClassTables: TypeAlias = tuple[
    PlantTable,
    Mapping[str, "Unknown | tuple[Unknown, ...]"],
    Mapping[str, object],
    Mapping[str, object],
]
