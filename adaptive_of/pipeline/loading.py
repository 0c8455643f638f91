"""Load a spec by name, path, text or dict: the generic reader with the registered plant classes."""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from collections.abc import Mapping
from typing import Any

from .. import plants
from ..core.errors import SpecError
from ..spec.model import Spec
from ..spec.reader import read_spec, resolve_path, shown_name


def _read_class(name: str):  # noqa: ANN202 - the class's read hook
    return plants.get(name).read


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
    return read_spec(data, source, hashlib.sha256(text.encode()).hexdigest(), _read_class)


def spec_from_dict(data: Mapping[str, Any], source: str = "<dict>", sha256: str | None = None) -> Spec:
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
    """
    if sha256 is None:
        try:
            canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise SpecError(f"not a spec: {exc}", source) from None
        sha256 = hashlib.sha256(canonical.encode()).hexdigest()
    return read_spec(data, source, sha256, _read_class)


def load_spec(name_or_path: str) -> Spec:
    """Read and validate a spec by built-in name or path.

    Raises
    ------
    SpecError
        For a missing, unreadable or invalid file, naming it.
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
