"""Load a spec by name, path, text or dict: the generic reader with the registered plant classes."""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import plants
from ..core import SpecError
from ..spec import Spec, TomlDocument, read_spec, resolve_path, shown_name


def _read_class(name: str):  # noqa: ANN202 - the class's read hook
    return plants.get(name).read


def _read_tables(data: Mapping[str, Any], source: str, sha256: str) -> Spec:
    return read_spec(data, source, sha256, _read_class)


#: Specs whose numbers the tool chose (gamma = "auto", theta_hat = "nominal"), by their tables: choosing them runs
#: the nominal loop, once per process.
_RESOLVED: dict[str, Spec] = {}


def _leaves_numbers(data: Mapping[str, Any]) -> bool:
    """Does the spec leave a learning rate or an initial estimate to the tool?"""
    from ..spec import AUTO, NOMINAL

    words = {AUTO, NOMINAL}
    for table in ("design", "initial"):
        for v in (data.get(table) or {}).values() if isinstance(data.get(table), dict) else ():
            if (isinstance(v, str) and v in words) or (
                isinstance(v, list) and any(x in words for x in v if isinstance(x, str))
            ):
                return True
    return False


def _read(data: Mapping[str, Any], source: str, sha256: str) -> Spec:
    if _leaves_numbers(data):
        from .autogains import resolve

        key = json.dumps([data, source, sha256], sort_keys=True, default=str)
        if key not in _RESOLVED:
            _RESOLVED[key] = resolve(data, source, sha256, _read_tables)
        spec = _RESOLVED[key]
    else:
        spec = _read_tables(data, source, sha256)
    check_holding(spec)
    return spec


def holding_command(spec: Spec) -> list[float] | None:
    """The command that holds the plant at its set-point (the spec's true plant, at rest there, or at the set
    speed of a velocity reference), in u's unit; None where there is no set-point to hold (a moving r1) or the
    plant cannot say (no true values, a command that does not enter one per position)."""
    import casadi as ca

    from ..core import AdaptiveOfError

    ref = spec.reference
    try:
        model = plants.get(spec.plant_class).model(spec)
    except (AdaptiveOfError, KeyError, ValueError):
        return None
    n = model.n
    if model.nu != n or model.n2 != n or model.rate is not None:
        return None
    if ref.kind == "none":
        x1, x2 = [0.0] * n, [0.0] * n
    elif ref.kind == "step" and not ref.velocity:
        values = ref.value if isinstance(ref.value, tuple) else (ref.value,) * n  # a set-point per axis, or one
        if len(values) != n:
            return None
        x1, x2 = [float(v) for v in values], [0.0] * n
    elif ref.velocity and n == 1 and not ca.depends_on(model.accel, model.x1):
        x1, x2 = [0.0], [float(ref.setpoint)]
    else:
        return None
    f = ca.Function("a", [model.x1, model.x2, model.u, model.p], [model.accel, ca.jacobian(model.accel, model.u)])
    p = list(model.p_values)
    a0, B = (np.array(v, dtype=float) for v in f(x1, x2, [0.0] * n, p))
    try:
        u = np.linalg.solve(B, -a0.ravel())
    except np.linalg.LinAlgError:
        return None
    return [float(v) for v in u] if np.all(np.isfinite(u)) else None


def check_holding(spec: Spec) -> None:
    """Refuse a target whose actuator cannot hold the set-point: a holding command beyond u_max, or one the DAC
    rounds to nothing (below half a code: no code holds the plant, the loop can only dither)."""
    t = spec.target
    if t is None:
        return
    hold = holding_command(spec)
    if hold is None:
        return
    code = t.u_per_dac_count
    for i, u in enumerate(hold):
        which = f" (command {i + 1})" if len(hold) > 1 else ""
        if not t.u_low <= u <= t.u_max:
            end, key = (t.u_max, "target.u_max") if u > t.u_max else (t.u_low, "target.u_min")
            raise SpecError(
                f"holding the set-point takes a command of {u:.4g} {t.u_unit}{which}, beyond the actuator's "
                f"{'u_max' if u > t.u_max else 'lower end'} {end:g} {t.u_unit}: it cannot hold it",
                spec.source,
                key if u > t.u_max or not t.symmetric else "target.u_max",
            )
        if 0.0 < abs(u) < 0.5 * code:
            raise SpecError(
                f"holding the set-point takes a command of {abs(u):.4g} {t.u_unit}{which}, {abs(u) / code:.3g} of one "
                f"DAC code ({code:.4g} {t.u_unit} at dac_max = {t.dac_max}): the DAC rounds it to 0, no code holds "
                "the plant; raise dac_max or lower u_max",
                spec.source,
                "target.dac_max",
            )


def parse_spec(text: str, source: str = "<string>") -> Spec:
    """Validate spec text (TOML) into a Spec; every problem raises SpecError naming the key.

    Parameters
    ----------
    text : str
        The TOML text of a spec.
    source : str
        Where it came from, for messages (a file name).

    Examples
    --------
    >>> import adaptive_of as aof
    >>> text = open(aof.designs_path("scalar_stabilization")).read()
    >>> aof.parse_spec(text).plant_class
    'scalar'
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"TOML syntax error: {exc}", source) from None
    return _read(data, source, hashlib.sha256(text.encode()).hexdigest())


def spec_from_dict(data: TomlDocument, source: str = "<dict>", sha256: str | None = None) -> Spec:
    """Validate a spec given as a dict (the parsed TOML tables) into a Spec.

    Parameters
    ----------
    data : mapping
        The tables and keys of a spec file, e.g. ``tomllib.loads(text)``.
    source : str
        Where it came from, for messages.
    sha256 : str, optional
        The digest of the source text; by default that of the dict's canonical JSON.

    Raises
    ------
    SpecError
        Naming the key, on any problem.

    Examples
    --------
    >>> import tomllib
    >>> import adaptive_of as aof
    >>> data = tomllib.loads(aof.designs_path("scalar_stabilization").read_text(encoding="utf-8"))
    >>> aof.spec_from_dict(data, source="mine").name
    'scalar_stabilization'
    """
    if sha256 is None:
        try:
            canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise SpecError(f"not a spec: {exc}", source) from None
        sha256 = hashlib.sha256(canonical.encode()).hexdigest()
    return _read(data, source, sha256)


def load_spec(name_or_path: str) -> Spec:
    """Read and validate a spec by built-in name or path.

    Raises
    ------
    SpecError
        For a missing, unreadable or invalid file, naming it.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> spec = aof.load_spec("pendulum")   # a built-in name, or a path to a TOML file
    >>> spec.name, spec.plant_class
    ('pendulum', 'scalar')
    """
    path = resolve_path(name_or_path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SpecError(f"cannot read: {exc.strerror}", str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError("not UTF-8 text", str(path)) from None
    return parse_spec(text, shown_name(path))


def as_spec(design: Any) -> Spec:
    """The Spec of a design given in any form the library's functions accept.

    Parameters
    ----------
    design : Derivation, Spec, str or os.PathLike
        A derivation (its spec), a Spec as it is, or a built-in name or a spec path (read here).

    Raises
    ------
    SpecError
        For a missing or invalid spec, or an object that is none of these (named by its type).
    """
    if isinstance(design, Spec):
        return design
    if isinstance(design, str | os.PathLike):
        return load_spec(os.fspath(design))
    from .results import Derivation  # here: reading a spec by name needs none of what a Derivation holds

    if isinstance(design, Derivation):
        return design.spec
    raise SpecError(
        f"a design is a built-in name, a spec path, a Spec or a Derivation, got {type(design).__name__} {design!r:.60}"
    )
