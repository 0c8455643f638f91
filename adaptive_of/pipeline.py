"""The derive pipeline as its steps: read spec -> build design -> verify -> results."""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import sympy as sp

from . import coupled, friction, scalar
from .design import Design
from .spec import Spec, load_spec
from .sympy_bridge import to_sympy, to_text
from .verify import CheckResult, verify

_BUILDERS = {"scalar": scalar.build, "coupled": coupled.build, "rotor_friction": friction.build}


@dataclass(frozen=True)
class Derivation:
    """Everything derive reports: the design, its laws as text, the verdicts and the time taken."""

    spec: Spec
    design: Design
    laws: dict[str, str | list[str]]
    checks: tuple[CheckResult, ...]
    seconds: float

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


def build_design(spec: Spec) -> Design:
    """The symbolic design of a spec, by its plant class."""
    return _BUILDERS[spec.plant_class](spec)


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


def derive(name_or_path: str) -> Derivation:
    """Read, build and verify one design."""
    t0 = time.perf_counter()
    spec = load_spec(name_or_path)
    design = build_design(spec)
    checks = verify(design)
    laws = law_texts(design)
    return Derivation(spec, design, laws, checks, time.perf_counter() - t0)
