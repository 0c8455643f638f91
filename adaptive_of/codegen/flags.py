"""The strict C flags, defined once (``harness/strict.flags``) for the Makefile, the builds and the tests."""

from __future__ import annotations

from pathlib import Path

#: The harness folder: the target loop, its Makefile and the flags file ship here as package data.
HARNESS = Path(__file__).parent / "harness"

#: Every C build of generated code: C99, pedantic, all warnings as errors, no fused multiply-add.
STRICT: tuple[str, ...] = tuple((HARNESS / "strict.flags").read_text().split())

#: Added for a float build: no silent promotion to double.
FLOAT_ONLY: tuple[str, ...] = ("-Wdouble-promotion",)


def strict(real: str = "double") -> list[str]:
    """The strict flags of a build in ``real`` (``double`` or ``float``)."""
    return [*STRICT, *(FLOAT_ONLY if real == "float" else ())]
