"""Read a design spec: the generic tables ([reference], [target], [laws], name, title) and the built-in spec files.

The tables of the plant class (``[plant]``, ``[unknowns]``, ``[design]``, ``[initial]``) are read
by the class itself (:meth:`adaptive_of.plants.PlantClass.read`), which :func:`read_spec` is given:
this module knows no class.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Callable, Mapping
from fractions import Fraction
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..core import SpecError
from .model import (
    ENVELOPE_KEYS,
    POSITION_UNITS,
    REALS,
    REFERENCE_KINDS,
    REQUIREMENT_KEYS,
    STEP_MAX_ORDER,
    STEP_MIN_ORDER,
    U_UNIT_UNNAMED,
    ClassTables,
    Envelope,
    Reference,
    Requirements,
    Spec,
    Target,
    TomlDocument,
)
from .tables import Table, vector

DESIGNS_DIR = Path(__file__).resolve().parents[1] / "designs"

#: What a plant class's ``read`` returns: (plant data, unknowns, design numbers, initial values).

_C_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,47}")
#: The prefix of the target loop's and the FMU glue's own C names (``aof_state``, ``AOF_STEP``): no design's.
HARNESS_PREFIX = "aof"
#: A position in encoder counts is a 64-bit integer in the generated step: |x1| * counts per unit below this.
MAX_POSITION_COUNTS = 2.0**62
# a unit's name: letters (any script: µ, Ω), digits, spaces and the signs units are written with
_UNIT = re.compile(r"[^\W_][\w ^/*.·()%°+-]{0,31}")


def _reference(t: Table | None) -> Reference:
    if t is None:
        return Reference()
    kind = t.string("kind")
    if kind == "expression":
        raw = t.data.get("r1")
        if isinstance(raw, list) and raw and all(isinstance(v, str) for v in raw):
            t.raw("r1")
            ref = Reference(kind, r1=tuple(raw) if len(raw) > 1 else raw[0])  # one r1(t) per axis
        else:
            ref = Reference(kind, r1=t.string("r1"))
    elif kind == "velocity_step":
        ref = Reference(kind, omega=t.number("omega"), omega_n=t.number("omega_n"), zeta=t.number("zeta"))
        if ref.omega_n <= 0 or ref.zeta <= 0:
            raise SpecError(
                f"omega_n and zeta must be positive, got {ref.omega_n!r} and {ref.zeta!r}", t.source, t.path
            )
    elif kind == "step":
        raw = t.data.get("value")
        value = vector(t.raw("value"), None, t, "value") if isinstance(raw, list) else t.number("value")  # per axis
        of = t.string("of", required=False) or "position"
        if of not in STEP_MIN_ORDER:
            raise t.err("of", f"expected 'position' or 'velocity', got {of!r}")
        order = t.integer("order")
        low = STEP_MIN_ORDER[of]
        if not low <= order <= STEP_MAX_ORDER:
            why = "r1..r4 must exist" if of == "position" else "r2..r4 must exist"
            raise t.err(
                "order",
                f"a {of} step's prefilter order must be a whole number from {low} to {STEP_MAX_ORDER} ({why}), "
                f"got {order!r}",
            )
        bandwidth = t.number("bandwidth")
        if bandwidth <= 0:
            raise t.err("bandwidth", f"must be positive (rad/s), got {bandwidth!r}")
        if isinstance(value, tuple) and not value:
            raise t.err("value", "expected one set-point per axis, got an empty array")
        if isinstance(value, tuple) and len(value) == 1:
            value = value[0]
        if isinstance(value, tuple) and of == "velocity":
            raise t.err("of", "a velocity step for several axes is not implemented: give position set-points")
        size = max(abs(v) for v in value) if isinstance(value, tuple) else abs(value)
        try:
            top = size * bandwidth**order  # the step's first push on the prefilter's last state
        except OverflowError:
            top = math.inf
        if not math.isfinite(top):
            what = f"{size:g} * {bandwidth:g}^{order}"
            raise t.err("bandwidth", f"|value| * bandwidth^order = {what} overflows a double")
        ref = Reference(kind, value=value, of=of, order=order, bandwidth=bandwidth)
    else:
        kinds = ", ".join(repr(k) for k in REFERENCE_KINDS)
        raise t.err("kind", f"expected one of {kinds}, got {kind!r}")
    t.done()
    return ref


def _check_reference_rate(ref: Reference, target: Target | None, source: str) -> None:
    """Refuse a reference generator that the loop's Euler step at ``rate_hz`` makes unstable.

    The C and its twin integrate the generator's states by Euler at T = 1 / rate_hz: a continuous
    pole s becomes 1 + T s. The step prefilter's poles are all -bandwidth (stable iff bandwidth T < 2);
    the velocity step's polynomial in z is z^2 + (2 zeta a - 2) z + (1 - 2 zeta a + a^2), a = omega_n T,
    checked by Jury's conditions. Exact: the floats as fractions.
    """
    if target is None or ref.kind not in ("step", "velocity_step"):
        return
    T = 1 / Fraction(target.rate_hz)
    if ref.kind == "step":
        a = Fraction(ref.bandwidth) * T
        if a >= 2:
            raise SpecError(
                f"bandwidth = {ref.bandwidth:g} rad/s at rate_hz = {target.rate_hz:g} makes the prefilter's Euler "
                f"step unstable (bandwidth / rate_hz = {float(a):.4g}, must be below 2): lower the bandwidth or raise "
                "the rate",
                source,
                "reference.bandwidth",
            )
        return
    a, zeta = Fraction(ref.omega_n) * T, Fraction(ref.zeta)
    a0, a1 = 1 - 2 * zeta * a + a * a, 2 * zeta * a - 2
    if not (abs(a0) < 1 and 1 + a1 + a0 > 0 and 1 - a1 + a0 > 0):
        raise SpecError(
            f"omega_n = {ref.omega_n:g} rad/s, zeta = {ref.zeta:g} at rate_hz = {target.rate_hz:g} make the reference "
            f"generator's Euler step unstable (omega_n / rate_hz = {float(a):.4g}; it must be below 2 zeta and below "
            "2 / (zeta + sqrt(zeta^2 - 1)) when zeta > 1): lower omega_n or raise the rate",
            source,
            "reference.omega_n",
        )


def _check_positions(initial: dict, reference: Reference, target: Target | None, source: str) -> None:
    """Refuse a position the generated step cannot count: beyond MAX_POSITION_COUNTS encoder counts.

    The step keeps positions as 64-bit counts (``initial.x1`` times the counts per unit, a step
    reference's ``value`` too): 1e300 would be a 300-digit integer constant in the C.
    """
    if target is None:
        return
    cpu = target.counts_per_position_unit
    x1 = initial.get("x1") if isinstance(initial, dict) else None
    values = [("initial.x1", v) for v in (x1 if isinstance(x1, tuple) else (x1,)) if isinstance(v, (int, float))]
    if reference.kind == "step" and reference.of == "position" and reference.value is not None:
        per_axis = reference.value if isinstance(reference.value, tuple) else (reference.value,)  # one per axis
        values += [("reference.value", v) for v in per_axis]
    for key, v in values:
        if not abs(v * cpu) < MAX_POSITION_COUNTS:
            raise SpecError(
                f"{v!r} is {abs(v * cpu):.3g} encoder counts, beyond the 64-bit position the generated "
                f"step counts in (|value| * {cpu:g} counts per unit must stay below 2^62)",
                source,
                key,
            )


def _target(t: Table | None) -> Target | None:
    if t is None:
        return None
    rate = t.number("rate_hz")
    unit = t.string("position_unit", required=False) or "counts"
    if unit not in POSITION_UNITS:
        raise t.err("position_unit", f"expected one of {', '.join(POSITION_UNITS)}, got {unit!r}")
    cpr = t.integer("counts_per_rev", required=unit == "rad")
    cpu = t.number("counts_per_unit", required=unit in ("m", "1"))
    if unit not in ("m", "1") and cpu is not None:
        raise t.err("counts_per_unit", f"goes with position_unit = 'm', not {unit!r}")
    u_min, u_max = _u_range(t)
    dac = t.integer("dac_max", required=False)
    for key, value in (("rate_hz", rate), ("counts_per_rev", cpr), ("counts_per_unit", cpu), ("u_max", u_max)):
        if value is not None and value <= 0:
            raise t.err(key, f"must be positive, got {value!r}")
    if dac is None:
        if unit != "counts" or u_max != int(u_max) or u_max > 2**31 - 1:
            raise t.err(
                "dac_max",
                "missing key (the DAC full scale in counts; it may be left out only "
                "when u is in counts with a whole u_max)",
            )
        dac = int(u_max)
    if not 1 <= dac <= 2**31 - 1:
        raise t.err("dac_max", f"must be a whole number from 1 to 2^31 - 1, got {dac!r}")
    u_unit = _u_unit(t, u_max, dac)
    real = t.string("real", required=False) or "double"
    if real not in REALS:
        raise t.err("real", f"expected one of {', '.join(REALS)}, got {real!r}")
    precisions = _precisions(t, real)
    t.done()
    target = Target(rate, cpr, u_max, unit, cpu, dac, u_unit, u_min, real, precisions)
    if not target.symmetric and target.dac_min * target.u_per_dac_count > u_max:
        raise t.err("u_min", f"{u_min!r} leaves no DAC code below u_max = {u_max!r}")
    return target


def _precisions(t: Table, real: str) -> tuple[str, ...]:
    """``precisions = ["double", "float"]``: the steps the design supports (default all), its ``real`` among them."""
    value = t.raw("precisions", required=False)
    if value is None:
        return REALS
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise t.err("precisions", f"expected a non-empty list of strings from {', '.join(REALS)}, got {value!r}")
    for v in value:
        if v not in REALS:
            raise t.err("precisions", f"expected each of {', '.join(REALS)}, got {v!r}")
    if len(set(value)) != len(value):
        raise t.err("precisions", f"lists a precision twice: {value!r}")
    if real not in value:
        raise t.err("precisions", f"{value!r} leaves out the target's own real = {real!r}")
    return tuple(r for r in REALS if r in value)


def _u_range(t: Table) -> tuple[float | None, float]:
    """(u_min, u_max) from ``u_max`` and ``u_min`` or from ``u_range = [lo, hi]``; u_min None: symmetric."""
    if t.has("u_range"):
        for key in ("u_max", "u_min"):
            if t.has(key):
                raise t.err(key, "give u_range = [lo, hi] or u_max (with u_min), not both")
        lo, hi = vector(t.raw("u_range"), 2, t, "u_range")
        key = "u_range"
    else:
        lo, hi = t.number("u_min", required=False), t.number("u_max")
        key = "u_min"
    if lo is not None and not (math.isfinite(lo) and lo < hi):
        raise t.err(key, f"the actuator's lower end must be a number below u_max = {hi!r}, got {lo!r}")
    if not hi > 0:
        raise t.err("u_range" if key == "u_range" else "u_max", f"u_max must be positive, got {hi!r}")
    return (None if lo == -hi else lo), hi


def _u_unit(t: Table, u_max: float, dac: int) -> str:
    """``u_unit``: the unit of u and u_max; by default ``counts`` when u is the DAC code (u_max = dac_max)."""
    u_unit = t.string("u_unit", required=False)
    if u_unit is None:
        return "counts" if u_max == dac else U_UNIT_UNNAMED
    if not _UNIT.fullmatch(u_unit) or "/*" in u_unit or "*/" in u_unit:
        raise t.err(
            "u_unit",
            "expected a unit's name of at most 32 characters (letters, digits, spaces and ^ / * . · ( ) % ° + -, "
            f"a letter or digit first), got {u_unit!r}",
        )
    return u_unit


#: The fewest encoder counts a task may span (the reference's range or the initial error): below, the loop
#: cannot see what it is asked to do.
MIN_TASK_COUNTS = 16


def _reference_range(ref: Reference, horizon: float) -> list[tuple[float, float]] | None:
    """Per axis (one entry for every axis alike), r1 at t = 0 and the range of r1 over [0, horizon] in x1's unit;
    None where r1 has no bounded range (a velocity reference) or cannot be evaluated here (the design reports a
    bad r1)."""
    if ref.kind == "none":
        return [(0.0, 0.0)]
    if ref.kind == "step":
        values = ref.value if isinstance(ref.value, tuple) else (ref.value,)
        return [(0.0, abs(v)) for v in values] if not ref.velocity else None
    if ref.kind != "expression":
        return None
    import casadi as ca

    from ..core import ExprError, numeric, parse_casadi

    t = ca.SX.sym("t")
    out = []
    for text in ref.r1 if isinstance(ref.r1, tuple) else (ref.r1,):
        try:
            r1 = numeric(ca.SX(parse_casadi(text, {"t": t}, "reference.r1")))  # exact constants rounded, here, once
            f = ca.Function("r1", [t], [r1])
            values = [float(f(v)) for v in (horizon * k / 400 for k in range(401))]
        except (ExprError, RuntimeError, ValueError, TypeError, OverflowError):
            return None
        if not all(math.isfinite(v) for v in values):
            return None
        out.append((values[0], max(values) - min(values)))
    return out


def _check_resolution(target: Target, ref: Reference, initial: Mapping[str, Any], req: Requirements | None,
                      source: str) -> None:  # fmt: skip
    """Refuse a target whose encoder cannot see the task: fewer than MIN_TASK_COUNTS counts over the reference's
    range (over the run's first 20 s, or twice the settling time) and over the initial error alike, on the axis
    with the most to do (an axis that starts at its set-point has nothing to see)."""
    cpu = target.counts_per_position_unit
    horizon = max(20.0, 2.0 * (req.settling_time or 0.0) if req is not None else 20.0)
    ranges = _reference_range(ref, horizon)
    if ranges is None:
        return
    x1 = initial.get("x1")
    x1 = x1 if isinstance(x1, tuple) else (x1,)
    if not all(isinstance(v, (int, float)) for v in x1):
        return
    if len(ranges) == 1:
        ranges = ranges * len(x1)
    if len(ranges) != len(x1):
        return  # a reference per axis of another length: the design says so
    spans = [(max(span, abs(float(v) - r0)) * cpu, span, abs(float(v) - r0))
             for v, (r0, span) in zip(x1, ranges, strict=True)]  # fmt: skip
    task, span, error = max(spans)  # the axis with the most to do
    if task == 0.0 or task >= MIN_TASK_COUNTS:  # nothing asked at all (a loop that only holds), or enough counts
        return
    unit = target.position_unit
    per = "counts_per_rev" if unit == "rad" else "counts_per_unit"
    raise SpecError(
        f"the task spans {task:.3g} counts of the encoder (the reference's range {span:g} {unit}, the initial error "
        f"{error:g} {unit}, at {cpu:.4g} counts per {unit}): fewer than {MIN_TASK_COUNTS}, so the loop cannot "
        f"see what it is asked to do; raise {per} or the task",
        source,
        f"target.{per}" if unit != "counts" else "target",
    )


def _laws(t: Table | None) -> dict[str, str | tuple[str, ...]]:
    if t is None:
        return {}
    laws: dict[str, str | tuple[str, ...]] = {}
    for name in list(t.data):
        value = t.raw(name)
        if isinstance(value, str):
            laws[name] = value
        elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
            laws[name] = tuple(value)
        else:
            raise t.err(name, f"expected an expression string or an array of them, got {value!r}")
    return laws


def is_builtin(spec: Spec, name: str) -> bool:
    """Is this spec the built-in design ``name`` as shipped (so that it reproduces the report)?"""
    path = DESIGNS_DIR / f"{name}.toml"
    return spec.name == name and path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == spec.sha256


def builtin_names() -> list[str]:
    """Names of the designs shipped inside the package.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> "cmg_rotor" in aof.builtin_names()
    True
    """
    return sorted(p.stem for p in DESIGNS_DIR.glob("*.toml"))


def resolve_path(name_or_path: str) -> Path:
    """The spec file for a built-in design name or a path to a TOML file.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> aof.designs_path("pendulum").name   # copy it to start a spec of your own
    'pendulum.toml'
    """
    if name_or_path in builtin_names():
        return DESIGNS_DIR / f"{name_or_path}.toml"
    path = Path(name_or_path)
    if path.is_dir():
        raise SpecError("is a folder, not a spec file", str(path))
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise SpecError("no such spec file", str(path))
        return path
    raise SpecError(f"unknown design {name_or_path!r}; built-in designs: {', '.join(builtin_names())}")


def _requirements(t: Table | None, target: Target | None) -> Requirements | None:
    """``[requirements]``: every key a positive number in the spec's units (overshoot may be 0)."""
    if t is None:
        return None
    values = {}
    for key in REQUIREMENT_KEYS:
        value = t.number(key, required=False)
        if value is None:
            continue
        if value < 0 or (value == 0 and key != "overshoot"):
            raise t.err(key, f"must be positive, got {value!r}")
        values[key] = value
    t.done()
    if "position_band" in values and "position_band_counts" in values:
        raise t.err("position_band_counts", "give one of position_band and position_band_counts, not both")
    if "position_band_counts" in values and target is None:
        raise t.err("position_band_counts", "counts need the encoder of a [target] table")
    peak = values.get("peak_command")
    if peak is not None and target is not None and peak > max(target.u_max, -target.u_low):
        raise t.err("peak_command", f"{peak!r} is above the actuator's limit u_max = {target.u_max!r}")
    return Requirements(**values)


def _envelope(t: Table | None) -> Envelope | None:
    """``[envelope]``: ``name = [lo, hi]`` per controller state, ``position_counts``, ``speed``, ``horizon_s``.

    The state names are checked against the design by ``prove-c`` (the reader knows no design).
    """
    if t is None:
        return None
    speed = t.number("speed", required=False)
    horizon = t.number("horizon_s", required=False)
    for key, value in (("speed", speed), ("horizon_s", horizon)):
        if value is not None and value <= 0:
            raise t.err(key, f"must be positive, got {value!r}")
    ranges = {}
    for name in list(t.data):
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name):
            raise t.err(str(name), "expected a controller state name, position_counts, speed or horizon_s")
        lo, hi = vector(t.raw(name), 2, t, name)
        if not lo < hi:
            raise t.err(name, f"needs lower < upper, got [{lo!r}, {hi!r}]")
        ranges[name] = (lo, hi)
    t.done()
    position = ranges.pop(ENVELOPE_KEYS[0], None)
    return Envelope(MappingProxyType(ranges), position, speed, horizon)


def read_spec(
    data: TomlDocument,
    source: str,
    sha256: str,
    read_class: Callable[[str], Callable[[Table, Table], ClassTables]],
) -> Spec:
    """Validate the tables of a spec into a Spec; the class's own tables are read by ``read_class(name)``.

    Raises
    ------
    SpecError
        Naming the key, on any problem.
    """
    root = Table(data, source, "")
    name = root.string("name")
    if (
        not _C_IDENTIFIER.fullmatch(name)
        or name.lower() == HARNESS_PREFIX
        or name.lower().startswith(HARNESS_PREFIX + "_")
    ):
        raise root.err(
            "name",
            f"must be a C identifier of at most 48 characters (letters, digits, _; a letter first; "
            f"not {HARNESS_PREFIX} nor {HARNESS_PREFIX}_..., the target loop's own prefix), since it prefixes the "
            f"generated C; got {name!r}",
        )
    title = root.string("title", required=False) or name
    plant = root.table("plant")
    plant_class = plant.string("class")
    try:
        read = read_class(plant_class)
    except SpecError as exc:
        raise exc.located(source) from None
    plant_data, unknowns, design, initial = read(root, plant)
    plant.done()
    reference = _reference(root.table("reference", required=False))
    target = _target(root.table("target", required=False))
    _check_reference_rate(reference, target, source)
    _check_positions(initial, reference, target, source)
    laws = _laws(root.table("laws", required=False))
    requirements = _requirements(root.table("requirements", required=False), target)
    envelope = _envelope(root.table("envelope", required=False))
    root.done()
    if target is not None:
        _check_resolution(target, reference, initial, requirements, source)
    return Spec(
        name=name,
        title=title,
        source=source,
        sha256=sha256,
        plant_class=plant_class,
        plant=plant_data,
        unknowns=unknowns,
        design=design,
        initial=initial,
        reference=reference,
        target=target,
        laws=laws,
        requirements=requirements,
        envelope=envelope,
    )


def shown_name(path: Path) -> str:
    """How messages name a spec file: a built-in by its file name, any other by its path."""
    return path.name if path.parent == DESIGNS_DIR else str(path)
