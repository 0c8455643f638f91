"""The generated step proven free of run-time errors over its operating envelope (Frama-C Eva; NaN, infinity).

Method. A harness (``codegen/templates/prove_c.c.tmpl``) calls the generated step once from
every state of the **envelope**: each controller state in ``[lo, hi]``, its Kahan compensation
within a few units in the last place, the position (or the position error of a velocity
reference, formed in integer counts) in ``[lo, hi]`` counts before the sample, and every encoder
change of the sample up to the bound the speed and the rate give (one analysis per sign of the
change, so that the counter's unsigned difference stays an interval). Frama-C's Eva, a sound
abstract interpreter, then reports every operation that may fail for some input in that set:
an overflow, a division by zero, an invalid conversion, and a NaN or infinite floating-point
value (``-warn-special-float non-finite``, Eva's default).

The envelope is the hull of the spec's initial state, the nominal C loop over ``horizon_s``
seconds, the certificate's estimate box and operating point with its bounds
(:func:`adaptive_of.verify.certify.certify`, when it applies) and the projection box, widened
on each side by :data:`MARGIN_RANGE` of its range plus :data:`MARGIN_MAGNITUDE` of its magnitude;
any range the spec declares in ``[envelope]`` replaces the derived one. When Eva raises alarms
the analysis is repeated with more precision (``-eva-precision``,
``-eva-subdivide-non-linear``) and with the envelope split into sub-boxes whose union is the
whole envelope, never a smaller one.

Five libm functions have no specification in Frama-C 25's libc (``tanh``, ``expm1``, ``log1p``,
``fmax``, ``fmin``): the harness gives them ACSL contracts (``aof_libm_acsl.h``), which are assumptions
about the libm, listed in the report as :data:`LIBM_ASSUMPTIONS` and checked numerically
against the host libm by the tests.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .. import plants
from ..codegen import (
    FixedStep,
    OutputBounds,
    Ranges,
    Step,
    banner,
    build_step,
    error_table,
    generate,
    generate_fixed,
    nu_macro,
    outward_ranges,
    plan,
    render,
)
from ..core import AdaptiveOfError, DesignError, JSONObject, MissingToolError, Result, SpecError, plain
from ..pipeline import Derivation, as_spec, derive, require_proof
from ..sim import simulate as run_mode
from ..sim import state_column
from ..spec import Spec
from . import accuracy
from .translation import LawProof, prove_law

ANALYZER = "Frama-C Eva"
DEBIAN_PACKAGE = "frama-c-base"
HORIZON_S = 600.0  # seconds of the nominal C loop whose states the envelope holds
MARGIN_RANGE = 0.25  # each side of a derived range: a quarter of its width ...
MARGIN_MAGNITUDE = 0.05  # ... plus 5 % of its magnitude
#: Analyses tried in turn until one raises no alarm: (-eva-precision, -eva-subdivide-non-linear, pieces per split axis).
ATTEMPTS = ((1, 0, 1), (3, 20, 1), (3, 20, 2), (5, 40, 4))
#: What the ACSL contracts of aof_libm_acsl.h assume of the libm (double and float forms alike).
LIBM_ASSUMPTIONS = (
    "tanh(x), tanhf(x): for finite x the result is finite and in [-1, 1]",
    "expm1(x), expm1f(x): for finite x <= 709 (float: 88) the result is finite, at least -1, and of the sign of x",
    "log1p(x), log1pf(x): for finite x > -1 the result is finite and at most x, and at least 0 when x >= 0",
    "fmax(x, y), fmaxf(x, y): for finite x, y the result is x or y and at least both",
    "fmin(x, y), fminf(x, y): for finite x, y the result is x or y and at most both",
)
HARNESS = "prove_c.c.tmpl"
CONTRACTS = "aof_libm_acsl.h"


class AnalyzerError(AdaptiveOfError):
    """Frama-C is not installed, or it stopped on an error of its own."""


class AnalyzerMissingError(AnalyzerError, MissingToolError):
    """Frama-C is not installed (exit 4)."""


@dataclass(frozen=True)
class Envelope(Result):
    """The set of step inputs the proof covers.

    Parameters
    ----------
    states : dict
        Controller state name -> ``(lo, hi)``.
    position : tuple of (int, int)
        Per position: the position (the position error of a velocity reference) in counts before the sample.
    max_change : tuple of int
        Per position: the largest encoder change in one sample, counts.
    r1_int : int
        The integer part of the position reference in the harness (used in exact int64 differences only).
    sources : dict
        Quantity -> where its range comes from.
    horizon_s : float
        Seconds of the nominal C run the derived ranges hold.
    """

    states: dict[str, tuple[float, float]]
    position: tuple[tuple[int, int], ...]
    max_change: tuple[int, ...]
    r1_int: int
    sources: dict[str, str]
    horizon_s: float

    def as_dict(self) -> JSONObject:
        """JSON-ready."""
        return {
            "states": {k: [lo, hi] for k, (lo, hi) in self.states.items()},
            "position_counts": [list(p) for p in self.position],
            "max_change_counts_per_sample": list(self.max_change),
            "r1_int": self.r1_int,
            "last_counts": "0 (the raw counter before the sample; a negative change wraps it below 0)",
            "kahan_compensation": "each state's within 2 eps |state| (eps of the precision)",
            "r1_frac": [0.0, 1.0],
            "horizon_s": self.horizon_s,
            "sources": dict(self.sources),
        }

    def contains(self, name: str, values: np.ndarray) -> bool:
        """Do all ``values`` of controller state ``name`` lie in its range?"""
        lo, hi = self.states[name]
        return bool(np.all((values >= lo) & (values <= hi)))


@dataclass(frozen=True)
class Alarm(Result):
    """One alarm of Eva: where, what kind (``nan_or_infinite``, ``precondition``, ...), and its text."""

    file: str
    line: int
    kind: str
    text: str

    def as_dict(self) -> JSONObject:
        """JSON-ready."""
        return {"file": self.file, "line": self.line, "kind": self.kind, "text": self.text}


@dataclass(frozen=True)
class Coverage(Result):
    """Eva's coverage line: functions analysed and statements reached, of the totals, and the share reached."""

    functions_analyzed: int
    functions_total: int
    statements_reached: int
    statements_total: int
    statements_percent: float


@dataclass(frozen=True)
class EvaAttempt(Result):
    """One analysis of the step: Eva's precision, its non-linear subdivision, the sub-boxes, the alarms left."""

    eva_precision: int
    subdivide_non_linear: int
    boxes: int
    alarms: int


@dataclass(frozen=True)
class EvaPrecision(Result):
    """The settings of the last analysis (those of ``attempts[-1]``) and every attempt made, in order."""

    eva_precision: int
    subdivide_non_linear: int
    boxes: int
    attempts: tuple[EvaAttempt, ...]


@dataclass(frozen=True)
class FixedPointCheck(Result):
    """The q31 step's formats and proven error bounds (``step.summary()``) and, per output, its proven bound
    against the exact law beside the error measured at ``points`` envelope points."""

    step: FixedStep = field(repr=False, compare=False)
    points: int
    errors: dict[str, OutputBounds]

    def as_dict(self) -> JSONObject:
        """JSON-ready: the step's summary, then ``points`` and ``errors``."""
        return {**self.step.summary(), "points": self.points, "errors": plain(self.errors)}


@dataclass(frozen=True)
class CProof(Result):
    """The outcome of ``prove-c``; :meth:`as_dict` is ``prove-c --json``.

    Parameters
    ----------
    design, real : str
        The spec's name and the precision of the generated C.
    analyzer, version : str
        ``Frama-C Eva`` and ``frama-c -version``.
    envelope : Envelope
        The inputs the proof covers.
    alarms : tuple of Alarm
        Every alarm of the last analysis (none: the step is free of run-time errors there).
    coverage : Coverage or None
        Eva's functions and statements reached, out of those in the files (None: no coverage line).
    seconds : float
        Wall-clock time of the analyses.
    harness : str
        The harness's path (in the output folder, beside the generated files).
    command : str
        The ``frama-c -eva`` command that reproduces the last analysis, run in the harness's folder.
    precision : EvaPrecision
        ``eva_precision``, ``subdivide_non_linear`` and ``boxes`` of the last analysis, and the attempts made.
    """

    design: str
    real: str
    analyzer: str
    version: str
    envelope: Envelope
    alarms: tuple[Alarm, ...]
    coverage: Coverage | None
    seconds: float
    harness: str
    command: str
    precision: EvaPrecision
    libm_assumptions: tuple[str, ...] = LIBM_ASSUMPTIONS
    notes: tuple[str, ...] = field(default=())
    #: q31: the fixed-point step's formats and its error bounds against the exact law beside the measured ones
    fixed_point: FixedPointCheck | None = None
    #: ``--roundoff``: the round-off bound and its measurement (:class:`adaptive_of.verify.accuracy.Roundoff`) ...
    roundoff: accuracy.Roundoff | None = None
    #: ... and WP's translation validation (:class:`adaptive_of.verify.translation.LawProof`)
    wp: LawProof | None = None

    @property
    def passed(self) -> bool:
        """No alarm, and (with the round-off) no measured error above its bound."""
        return not self.alarms and (self.roundoff is None or self.roundoff.sound)

    def as_dict(self) -> JSONObject:
        """JSON-ready."""
        return {
            "design": self.design,
            "real": self.real,
            "analyzer": self.analyzer,
            "version": self.version,
            "envelope": self.envelope.as_dict(),
            "alarms": [a.as_dict() for a in self.alarms],
            "coverage": {} if self.coverage is None else self.coverage.as_dict(),
            "seconds": self.seconds,
            "harness": self.harness,
            "command": self.command,
            "precision": self.precision.as_dict(),
            "libm_assumptions": list(self.libm_assumptions),
            "notes": list(self.notes),
            **({"fixed_point": self.fixed_point.as_dict()} if self.fixed_point is not None else {}),
            "passed": self.passed,
            **({} if self.roundoff is None else {"roundoff": self.roundoff.as_dict(),
                                                 "roundoff_model": self.roundoff.model()}),
            **({} if self.wp is None else {"wp": self.wp.as_dict()}),
        }  # fmt: skip

    def text(self) -> str:
        """A few lines for the terminal; one line per alarm."""
        env = self.envelope
        cov = self.coverage
        lines = [
            f"{self.design} ({self.real}): {self.analyzer} {self.version}, {len(self.alarms)} alarm(s), "
            f"{self.precision.boxes} sub-box(es) at -eva-precision {self.precision.eva_precision}, "
            f"{self.seconds:.2f} s",
            "  envelope: " + ", ".join(f"{k} [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in env.states.items()),
            "  position (counts): " + ", ".join(f"[{a}, {b}]" for a, b in env.position)
            + "; change per sample <= " + ", ".join(str(m) for m in env.max_change),
            f"  coverage: {cov and cov.statements_reached} of {cov and cov.statements_total} statements reached",
            *(f"  libm assumption: {a}" for a in self.libm_assumptions),
            *(f"  note: {n}" for n in self.notes),
            *_fixed_lines(self.fixed_point),
            f"  harness: {self.harness}",
            f"  reproduce (in {Path(self.harness).parent}): {self.command}",
            *(f"ALARM {a.file}:{a.line}: {a.kind}: {a.text}" for a in self.alarms),
            *([] if self.roundoff is None else [self.roundoff.text()]),
            *([] if self.wp is None else [self.wp.text()]),
        ]  # fmt: skip
        return "\n".join(lines)


def _fixed_lines(fp: FixedPointCheck | None) -> list[str]:
    """The fixed-point step's command bound against the exact law, as prove-c prints it."""
    if fp is None:
        return []
    e = fp.errors["u_sat"]
    return [f"  fixed point: |command - exact law| <= {max(e.bound):.3g} {e.unit} proven over the envelope; "
            f"measured {max(e.measured):.3g} at {fp.points} envelope points"]  # fmt: skip


def api_names(step: Step) -> dict[str, str]:
    """Every name of the generated C API the harness uses, in one place (the template's only source of names)."""
    p = step.prefix
    return {
        "p": p,
        "P": p.upper(),
        "NU": nu_macro(step),  # NAME_NY, or NAME_NU where the commands are not one per position
        "header": f"{p}.h",
        "state_t": f"{p}_state",
        "real_t": f"{p}_real",
        "work_t": f"{p}_work",  # the step's scratch, on its own stack: not in the state, not set by the harness
        "init": f"{p}_init",
        "step": f"{p}_step",  # void NAME_step(NAME_state *s, const int32_t counts[NAME_NY], NAME_real u[NU])
        "xc": "xc",
        "comp": "comp",
        "started": "started",
        "position": "position",  # int64_t position[NAME_NY], for one position as for several
        "last_counts": "last_counts",  # int32_t last_counts[NAME_NY]
        "r1_int": "r1_int",
        "r1_frac": "r1_frac",
    }


def frama_c() -> str:
    """The frama-c executable.

    Raises
    ------
    AnalyzerError
        When it is not installed (with how to install it).
    """
    exe = shutil.which("frama-c")
    if exe is None:
        raise AnalyzerMissingError(
            f"prove-c needs Frama-C: frama-c not found (Debian: apt-get install -y {DEBIAN_PACKAGE})"
        )
    return exe


def analyzer_version() -> str:
    res = subprocess.run([frama_c(), "-version"], capture_output=True, text=True)
    return res.stdout.strip() or res.stderr.strip()


def _widen(lo: float, hi: float) -> tuple[float, float]:
    pad = MARGIN_RANGE * (hi - lo) + MARGIN_MAGNITUDE * max(abs(lo), abs(hi))
    return lo - pad, hi + pad


def _col(cols: dict[str, np.ndarray], name: str, i: int, n: int) -> np.ndarray:
    return cols[name if n == 1 else f"{name}_{i + 1}"]


def _x1_rates(spec: Spec, cols: dict[str, np.ndarray], n: int) -> tuple[list[np.ndarray], str]:
    """Per position, x1' on the run's rows, and what it is: x2, or the plant's ``rate`` (attitude kinematics)."""
    model = plants.get(spec.plant_class).model(spec)
    if model.rate is None:
        return [_col(cols, "x2", i, n) for i in range(n)], "x2"
    rate = ca.substitute(model.rate, model.p, ca.DM(model.p_values)) if model.p.numel() else model.rate
    f = ca.Function("x1_rate", [model.x1, model.x2], [rate])
    x1 = np.vstack([_col(cols, "x1", i, n) for i in range(n)])
    x2 = np.vstack([_col(cols, "x2", j, model.n2) for j in range(model.n2)])
    return list(np.asarray(f.map(x1.shape[1])(x1, x2))), "x1' (the plant's kinematics, on the run's x1 and x2)"


def envelope(d: Derivation | Spec | str | Path, horizon_s: float | None = None) -> Envelope:
    """The envelope of a design's step (see the module's description).

    Parameters
    ----------
    d : Derivation, Spec, str or Path
        A derivation, or what :func:`adaptive_of.derive` accepts; the spec needs a [target].
    horizon_s : float, optional
        Seconds of the nominal C run (default: ``[envelope] horizon_s``, else :data:`HORIZON_S`).

    Raises
    ------
    SpecError
        Without [target], or when [envelope] names a state the step does not have.
    DesignError
        When the nominal C loop diverges (the envelope it would give is no operating one).
    """
    from .certify import certify

    d = _derivation(d)
    spec = d.spec
    step = build_step(d.design)
    declared = spec.envelope
    if horizon_s is None:
        horizon_s = declared.horizon_s if declared is not None and declared.horizon_s else HORIZON_S
    if declared is not None:
        for name in declared.states:
            if name not in step.state_names:
                raise SpecError(f"the step has no state {name!r}; its states: {', '.join(step.state_names)}",
                                spec.source, f"envelope.{name}")  # fmt: skip
    n, cpu, rate = step.ny, step.counts_per_unit, spec.target.rate_hz
    if declared is not None and _declares_all(declared, step):
        return _declared(declared, step, cpu, rate, float(horizon_s))
    traj = run_mode(d.design, "c", horizon_s)
    if traj.stats is not None and traj.stats.diverged:
        raise DesignError(f"prove-c: the nominal C loop diverges within {horizon_s:g} s; it has no envelope")
    cols = traj.columns
    run = f"the nominal C loop over {horizon_s:g} s"
    hull: dict[str, list[float]] = {}
    sources: dict[str, list[str]] = {}

    def take(name: str, values: Any, why: str) -> None:
        v = np.asarray(values, dtype=float).ravel()
        lo, hi = float(np.min(v)), float(np.max(v))
        if name in hull:
            lo, hi = min(lo, hull[name][0]), max(hi, hull[name][1])
        hull[name] = [lo, hi]
        sources.setdefault(name, []).append(why)

    for name, x0 in zip(step.state_names, step.x0, strict=True):
        take(name, [x0], "the initial state")
        take(name, cols[state_column(name)], run)
    positions, speeds = [], []
    rates, rate_doc = _x1_rates(spec, cols, n)
    for i in range(n):
        counts = _col(cols, "counts", i, n)
        pos = counts - _col(cols, "r1", i, n) * cpu if step.r1_tracked else counts
        take(f"pos_{i + 1}", pos, run)
        take(f"x2_{i + 1}", rates[i], run)
        positions.append(f"pos_{i + 1}")
        speeds.append(f"x2_{i + 1}")
    notes = []
    try:
        cert = certify(d, run_check=False, prove=False)  # the box and the state bounds (the linearised part)
    except DesignError as exc:
        notes.append(f"no certificate ({exc})")
    else:
        for name, (lo, hi) in cert.estimate_box.bounds.items():
            take(name, [lo, hi], "the certificate's estimate box")
        op = cert.region.operating_point
        bound = {} if cert.details is None else cert.details.state_bounds  # type: ignore[union-attr]
        for name, x in op.items():
            b = bound.get(name, math.inf)
            if name in hull and math.isfinite(b):
                take(name, [x - b, x + b], "the certificate's operating point and bounds")
    box = spec.design.get("projection")
    if box is not None:
        for i, (lo, hi) in enumerate(box):
            if f"theta_hat_{i + 1}" in hull:
                take(f"theta_hat_{i + 1}", [lo, hi], "the projection box")
    widened = {k: _widen(*v) for k, v in hull.items()}
    src = {k: ", ".join(dict.fromkeys(v)) + f"; widened by {MARGIN_RANGE:.0%} of the range plus "
           f"{MARGIN_MAGNITUDE:.0%} of the magnitude" for k, v in sources.items()}  # fmt: skip
    states = {k: widened[k] for k in step.state_names}
    if declared is not None:
        for k, v in declared.states.items():
            states[k] = v
            src[k] = "declared in [envelope]"
    position = []
    for i, k in enumerate(positions):
        lo, hi = widened[k]
        where = src[k]
        if declared is not None and declared.position_counts is not None:
            lo, hi = declared.position_counts
            where = "declared in [envelope] position_counts"
        position.append((math.floor(lo), math.ceil(hi)))
        src[f"position_{i + 1}"] = where
    change = []
    for i, k in enumerate(speeds):
        speed = max(abs(widened[k][0]), abs(widened[k][1]))
        where = src[k]
        if declared is not None and declared.speed is not None:
            speed, where = declared.speed, "declared in [envelope] speed"
        change.append(int(math.ceil(speed * cpu / rate)) + 1)
        src[f"change_{i + 1}"] = (
            f"|{rate_doc}| <= {speed:.6g} (from {where}) times {cpu:g} counts per unit over {rate:g} Hz"
        )
    r1_int = 0
    if step.r1_tracked:
        r1_int = int(math.ceil(float(np.max(np.abs(_col(cols, "r1", 0, n)))) * cpu))
        src["r1_int"] = f"the largest position reference of {run} (the step uses it only in int64 differences)"
    for k in positions + speeds:
        src.pop(k, None)
    if notes:
        src["certificate"] = notes[0]
    return Envelope(states, tuple(position), tuple(change), r1_int, src, float(horizon_s))


def _declares_all(declared: Any, step: Step) -> bool:
    """Does [envelope] give every range (each state, the position, the speed): then nothing is derived."""
    return (
        set(step.state_names) <= set(declared.states)
        and declared.position_counts is not None
        and (declared.speed is not None)
    )


def _declared(declared: Any, step: Step, cpu: float, rate: float, horizon_s: float) -> Envelope:
    """The envelope exactly as [envelope] declares it (no run of the loop, no certificate)."""
    lo, hi = declared.position_counts
    change = int(math.ceil(declared.speed * cpu / rate)) + 1
    src = {k: "declared in [envelope]" for k in step.state_names}
    for i in range(step.ny):
        src[f"position_{i + 1}"] = "declared in [envelope] position_counts"
        speed = f"|x1'| <= {declared.speed:.6g} (declared in [envelope] speed)"
        src[f"change_{i + 1}"] = f"{speed} times {cpu:g} counts per unit over {rate:g} Hz"
    return Envelope({k: tuple(declared.states[k]) for k in step.state_names},
                    tuple((math.floor(lo), math.ceil(hi)) for _ in range(step.ny)),
                    tuple(change for _ in range(step.ny)), 0, src, horizon_s)  # fmt: skip


def _derivation(d: Derivation | Spec | str | Path) -> Derivation:
    if isinstance(d, Derivation):
        spec = d.spec
    else:
        spec = as_spec(d)
    if spec.target is None:
        raise SpecError("prove-c needs a [target] table (rate_hz, u_max, ...)", spec.source, "target")
    return d if isinstance(d, Derivation) else derive(spec)


def _outward(lo: float, hi: float, real: str) -> tuple[float, float]:
    """The bounds in the C type, rounded outwards (a float envelope is never smaller than the double one)."""
    if real == "double":
        return float(lo), float(hi)
    flo, fhi = np.float32(lo), np.float32(hi)
    if float(flo) > lo:
        flo = np.nextafter(flo, np.float32(-np.inf))
    if float(fhi) < hi:
        fhi = np.nextafter(fhi, np.float32(np.inf))
    return float(flo), float(fhi)


def _literal(x: float, real: str) -> str:
    if real == "float":
        return float(np.float32(x)).hex() + "f"  # exact: the hex form of the float itself
    return float(x).hex()


def _split(lo: float, hi: float, pieces: int) -> list[tuple[float, float]]:
    edges = [lo + (hi - lo) * k / pieces for k in range(pieces)] + [hi]
    return list(itertools.pairwise(edges))


Box = tuple[dict[str, tuple[float, float]], list[tuple[int, int]]]


def sub_boxes(env: Envelope, pieces: int) -> list[Box]:
    """The envelope as ``pieces``-way splits of the first position and of its relatively widest state (a cover)."""
    if pieces == 1:
        return [(dict(env.states), list(env.position))]
    widest = max(env.states, key=lambda k: (env.states[k][1] - env.states[k][0])
                 / (abs(env.states[k][0]) + abs(env.states[k][1]) + 1e-300))  # fmt: skip
    lo, hi = env.position[0]
    cut = [lo + (hi - lo) * k // pieces for k in range(pieces)] + [hi]
    ys = [(a, b) for a, b in itertools.pairwise(cut)]  # integer pieces that share their ends: still a cover
    boxes = []
    for (ylo, yhi), (slo, shi) in itertools.product(ys, _split(*env.states[widest], pieces)):
        states = dict(env.states)
        states[widest] = (slo, shi)
        boxes.append((states, [(ylo, yhi), *env.position[1:]]))
    return boxes


def harness(step: Step, spec: Spec, real: str, env: Envelope, pieces: int, command: str) -> str:
    """The harness C file (``codegen/templates/prove_c.c.tmpl``) over the envelope split ``pieces`` ways."""
    boxes = sub_boxes(env, pieces)
    eps = float(np.finfo(np.float32 if real == "float" else np.float64).eps)

    def rows(which: int) -> str:
        out = []
        for states, _ in boxes:
            vals = [_outward(*states[name], real)[which] for name in step.state_names]
            out.append("{" + ", ".join(_literal(v, real) for v in vals) + "}")
        return ", ".join(out)

    comp = []
    for name in step.state_names:
        lo, hi = env.states[name]
        comp.append(_literal(_outward(0.0, 2.0 * eps * max(abs(lo), abs(hi)), real)[1], real))
    return render(
        HARNESS,
        banner=banner(spec, real),
        command=command,
        interval="Frama_C_float_interval" if real == "float" else "Frama_C_double_interval",
        nbox=len(boxes),
        state_doc=", ".join(step.state_names),
        xc_lo=rows(0),
        xc_hi=rows(1),
        comp_max=", ".join(comp),
        y_doc="position error (position - r1)" if step.r1_tracked else "position",
        y_lo=", ".join("{" + ", ".join(str(a) for a, _ in pos) + "}" for _, pos in boxes),
        y_hi=", ".join("{" + ", ".join(str(b) for _, b in pos) + "}" for _, pos in boxes),
        dmax=", ".join(str(m) for m in env.max_change),
        r1_int0=f"{env.r1_int}LL",
        **api_names(step),
    )


def fixed_ranges(env: Envelope) -> Ranges:
    """The envelope as the ranges a fixed-point step is planned over (its bounds rounded outward)."""
    declared = all("declared" in str(env.sources.get(k, "")) for k in env.states)
    where = (
        "the spec's [envelope]" if declared else "the nominal C loop, the certificate and the projection box, widened"
    )
    return outward_ranges(env.states, env.position, env.max_change, where)


def harness_fixed(fx: Any, spec: Spec, env: Envelope, pieces: int, command: str) -> str:
    """The harness of a fixed-point step (``templates/fixed/prove_c.c.tmpl``): its accumulators over the envelope."""
    step = fx.step
    boxes = sub_boxes(env, pieces)

    def raw(states: dict[str, tuple[float, float]], which: int) -> list[str]:
        out = []
        for name, st in zip(step.state_names, fx.states, strict=True):
            lo, hi = states[name]
            v = math.floor(lo * 2.0**st.frac) if which == 0 else math.ceil(hi * 2.0**st.frac)
            out.append(f"{min(max(v, st.box[0]), st.box[1])}LL")  # the step saturates there: inside its box
        return out

    rows = lambda which: ", ".join("{" + ", ".join(raw(states, which)) + "}" for states, _ in boxes)  # noqa: E731
    names = api_names(step)
    return render(
        "fixed/prove_c.c.tmpl",
        banner=banner(spec, fx.real),
        real=fx.real,
        command=command,
        nbox=len(boxes),
        state_doc=", ".join(step.state_names),
        xc_lo=rows(0),
        xc_hi=rows(1),
        y_doc="position error (position - r1)" if step.r1_tracked else "position",
        y_lo=", ".join("{" + ", ".join(str(a) for a, _ in pos) + "}" for _, pos in boxes),
        y_hi=", ".join("{" + ", ".join(str(b) for _, b in pos) + "}" for _, pos in boxes),
        dmax=", ".join(str(m) for m in env.max_change),
        r1_int0=f"{env.r1_int}LL",
        **names,
    )


_ALARM = re.compile(r"^\[eva:alarm\] (?P<file>[^:\s]+):(?P<line>\d+): Warning:\s*\n(?P<text>(?:[ \t]+.*\n?)+)", re.M)
_KINDS = (
    ("non-finite", "nan_or_infinite"),
    ("precondition", "precondition"),
    ("division by zero", "division_by_zero"),
    ("overflow", "overflow"),
    ("out of bounds", "out_of_bounds"),
    ("uninitialized", "uninitialized"),
    ("shift", "shift"),
    ("pointer", "pointer"),
)
_COVERAGE = re.compile(r"(\d+) functions? analyzed \(out of (\d+)\).*?\n.*?(\d+) statements? reached \(out of (\d+)\)")


def parse_alarms(log: str) -> list[Alarm]:
    """Eva's ``[eva:alarm]`` messages as Alarm records (file, line, kind, text)."""
    out = {}
    for m in _ALARM.finditer(log):
        text = " ".join(m.group("text").split())
        kind = next((k for key, k in _KINDS if key in text), "other")
        alarm = Alarm(m.group("file"), int(m.group("line")), kind, text)
        out[(alarm.file, alarm.line, alarm.text)] = alarm  # once each, however many sub-boxes raise it
    return [out[k] for k in sorted(out)]


def parse_coverage(log: str) -> Coverage | None:
    """Eva's coverage line as numbers (functions and statements reached, of the total); None without one."""
    m = _COVERAGE.search(log)
    if m is None:
        return None
    fa, ft, sr, st = (int(g) for g in m.groups())
    return Coverage(fa, ft, sr, st, round(100.0 * sr / st, 1) if st else 0.0)


#: Envelope points at which prove-c measures the fixed-point step against the exact law.
FIXED_POINTS = 100_000
#: Eva's integer alarms for a fixed-point step, beyond its defaults (signed overflow, invalid shifts, left
#: shifts of negative values, division by zero): every narrowing conversion of a signed value out of range.
FIXED_WARNINGS = ("-warn-signed-downcast",)


def _command(files: list[str], precision: int, subdivide: int, fixed: bool = False) -> list[str]:
    cmd = ["frama-c", "-eva", "-main", "main", "-eva-precision", str(precision)]
    if subdivide:
        cmd += ["-eva-subdivide-non-linear", str(subdivide)]
    if fixed:
        cmd += list(FIXED_WARNINGS)
    return [*cmd, "-eva-no-show-progress", *files]


def prove_c(
    d: Derivation | Spec | str | Path,
    real: str = "double",
    out: str | Path | None = None,
    env: Envelope | None = None,
    fixed: FixedStep | None = None,
    roundoff: bool = False,
    points: int | None = None,
    loop_points: int | None = None,
    boxes: int | None = None,
) -> CProof:
    """Prove the generated step free of run-time errors (NaN and infinity included) over its envelope.

    Parameters
    ----------
    d : Derivation, Spec, str or Path
        A derivation, or what :func:`adaptive_of.derive` accepts; the spec needs a [target].
    real : {"double", "float", "q31"}
        The precision of the generated C (``q31``: the fixed-point step, integers only, with Eva's
        signed overflow, shift and narrowing-conversion alarms).
    out : str or Path, optional
        Folder for the harness, the generated files and Frama-C's log (default: a new temporary folder).
    env : Envelope, optional
        The envelope (default: :func:`envelope` of the design).
    fixed : FixedStep, optional
        For q31, the fixed-point step (default: planned over the design's own envelope, as
        ``aof.fixed_step`` does; ``env`` is what Eva draws from either way).
    roundoff : bool
        Also bound the step's round-off against the exact law over the envelope and measure it
        (:mod:`adaptive_of.verify.accuracy`), and prove with WP that the C computes the law
        (:mod:`adaptive_of.verify.translation`, in ``out/wp``).
    points, loop_points, boxes : int, optional
        The round-off's measurement (envelope points, C-loop steps) and its sub-boxes (defaults of
        :mod:`adaptive_of.verify.accuracy`).

    Returns
    -------
    CProof
        ``alarms`` (empty: proven), ``envelope``, ``coverage``, ``harness``, ``command``; with
        ``roundoff``, also ``roundoff`` and ``wp``.

    Raises
    ------
    SpecError
        Without [target], or with a bad [envelope] or precision.
    AnalyzerError
        When frama-c is missing or stops on an error.

    Examples
    --------
    >>> import adaptive_of as aof
    >>> proof = aof.prove_c("pendulum", real="float")
    >>> proof.alarms
    ()
    """
    if real not in ("double", "float", "q31"):
        raise SpecError(f"real must be 'double', 'float' or 'q31', got {real!r}")
    if roundoff and real == "q31":  # q31 carries its own error bounds (fixed_point), from proof.roundoff too
        raise SpecError("roundoff is for the float and double step; q31 reports its error bounds already")
    exe = frama_c()  # before any derive: a missing analyser is said at once
    d = _derivation(d)
    d.spec.target.require(real, d.spec.name)  # _derivation refuses a spec without [target]
    require_proof(d, "prove the C of")
    version = analyzer_version()
    step = build_step(d.design)
    own = envelope(d) if env is None else None
    env = env if env is not None else own
    if real == "q31":  # planned over the design's own envelope (Eva draws from env, which may be another)
        fixed = fixed if fixed is not None else plan(step, fixed_ranges(own or envelope(d)), real)
        gen = generate_fixed(fixed, d.spec)
    else:
        fixed = None
        gen = generate(step, d.spec, real)
    folder = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="aof-prove-c-"))
    folder.mkdir(parents=True, exist_ok=True)
    p = step.prefix
    for name, text in gen.files.items():
        (folder / name).write_text(text, encoding="utf-8")
    if fixed is None:
        (folder / CONTRACTS).write_text(render("libm_acsl.h.tmpl", banner=banner(d.spec, real)), encoding="utf-8")
    harness_name = f"{p}_prove_c.c"
    files = [harness_name, f"{p}.c", f"{p}_law.c"]
    t0 = time.perf_counter()
    tried = []
    for precision, subdivide, pieces in ATTEMPTS:
        cmd = _command(files, precision, subdivide, fixed is not None)
        text = (harness(step, d.spec, real, env, pieces, " ".join(cmd)) if fixed is None
                else harness_fixed(fixed, d.spec, env, pieces, " ".join(cmd)))  # fmt: skip
        (folder / harness_name).write_text(text, encoding="utf-8")
        # frama-c resolves relative file names against $PWD, not the process's working folder
        res = subprocess.run([exe, *cmd[1:]], cwd=folder, env={**os.environ, "PWD": str(folder.resolve())},
                             capture_output=True, text=True)  # fmt: skip
        log = res.stdout + res.stderr
        (folder / "frama-c.log").write_text(log, encoding="utf-8")
        if res.returncode != 0 or "[kernel] User Error" in log or "[kernel] Plug-in" in log:
            last = next((ln for ln in reversed(log.splitlines()) if ln.strip()), "no output")
            raise AnalyzerError(f"frama-c failed on {folder / harness_name}: {last.strip()}")
        alarms = parse_alarms(log)
        tried.append(EvaAttempt(precision, subdivide, len(sub_boxes(env, pieces)), len(alarms)))
        if not alarms:
            break
    seconds = time.perf_counter() - t0
    last = tried[-1]
    bound, wp = None, None
    if roundoff:
        sizes = {k: v for k, v in (("points", points), ("loop_points", loop_points), ("boxes", boxes)) if v is not None}
        bound, wp = accuracy.roundoff(d, real, env, **sizes), prove_law(d, real, folder / "wp")
    return CProof(
        d.spec.name, real, ANALYZER, version, env, tuple(alarms), parse_coverage(log), seconds,
        str(folder / harness_name),
        " ".join(_command(files, last.eva_precision, last.subdivide_non_linear, fixed is not None)),
        EvaPrecision(last.eva_precision, last.subdivide_non_linear, last.boxes, tuple(tried)),
        LIBM_ASSUMPTIONS if fixed is None else (),
        () if fixed is None else (f"integers only: Eva's default integer alarms and {', '.join(FIXED_WARNINGS)}",),
        None if fixed is None else FixedPointCheck(fixed, FIXED_POINTS, error_table(fixed, FIXED_POINTS)),
        bound,
        wp,
    )  # fmt: skip


__all__ = ["Alarm", "AnalyzerError", "CProof", "Envelope", "api_names", "envelope", "harness", "prove_c"]
