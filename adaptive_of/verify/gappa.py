"""Gappa's round-off bound of the step's polynomial outputs: a second, independent bound beside proof/roundoff's.

Where an output of the law's program is computed by ``+ - *`` (and exact negations, doublings,
copies) from its inputs and literals alone, Gappa (Debian ``gappa``) bounds |C - real| of that
very sequence of operations, each rounded to nearest in the C's format, over the whole envelope
(one box). The same quantity from :func:`adaptive_of.proof.roundoff.propagate` (the same box,
the literals as the C's numbers, the inputs exact) stands beside it: two tools, two methods
(Gappa's rewriting and interval theorems against first-order interval propagation), one number.
The libm parts and the inputs' errors are out of Gappa's reach here; the round-off bound covers them.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from dataclasses import dataclass
from decimal import Decimal
from fractions import Fraction
from typing import Any

import numpy as np

from ..codegen import Step
from ..core import JSONObject, Result
from ..proof import Box, FloatModel, Program, producers, propagate

#: The operations Gappa is given: rounded ones, and those that are exact in binary floating point.
ROUNDED = {"add": "+", "sub": "-", "mul": "*"}
EXACT = ("neg", "twice", "assign", "sq")  # sq is rounded too: written as a product
FORMAT = {"double": "ieee_64", "float": "ieee_32"}
TIMEOUT_S = 60.0


@dataclass(frozen=True)
class GappaBound(Result):
    """One polynomial output: Gappa's bound and proof/roundoff's of the same operations over the same box."""

    output: str
    operations: int
    gappa: float
    ours: float
    seconds: float

    @property
    def ratio(self) -> float:
        """ours / gappa."""
        return self.ours / self.gappa if self.gappa > 0 else float("inf")

    def as_dict(self) -> JSONObject:
        """JSON-ready (the ratio included)."""
        return {"output": self.output, "operations": self.operations, "gappa": self.gappa, "ours": self.ours,
                "ratio": self.ratio, "seconds": self.seconds}  # fmt: skip


def _number(x: float) -> str:
    return str(Decimal(x))  # the double's exact decimal expansion: Gappa reads decimals exactly


def script(program: Program, root: int, ranges: list[tuple[float, float]], real: str) -> str:
    """The Gappa script of the operations ``root`` depends on: ``c`` rounded, ``e`` exact, ``|c - e| in ?``."""
    made = producers(program)
    by = {i.index: i for i in program.instructions}
    order: list[int] = []

    def visit(k: int) -> None:
        if k not in order:
            for p in made.get(k, []):
                visit(p)
            order.append(k)

    visit(root)
    n0 = program.input_sizes[0]
    lines, hyps = [f"@rnd = float<{FORMAT[real]}, ne>;"], {}
    for k in order:
        ins = by[k]
        a = made.get(k, [])
        if ins.name == "input":
            v = ins.args[1] + (n0 if ins.args[0] else 0)
            c = e = f"x{v}"
            hyps[v] = f"x{v} in [{_number(ranges[v][0])}, {_number(ranges[v][1])}]"
        elif ins.name == "const":
            c = e = _number(float(np.float32(ins.const)) if real == "float" else float(ins.const))
        elif ins.name in ROUNDED:
            c, e = f"rnd(c{a[0]} {ROUNDED[ins.name]} c{a[1]})", f"e{a[0]} {ROUNDED[ins.name]} e{a[1]}"
        elif ins.name == "sq":
            c, e = f"rnd(c{a[0]} * c{a[0]})", f"e{a[0]} * e{a[0]}"
        elif ins.name == "neg":
            c, e = f"-c{a[0]}", f"-e{a[0]}"
        elif ins.name == "twice":
            c, e = f"2 * c{a[0]}", f"2 * e{a[0]}"
        else:  # assign
            c, e = f"c{a[0]}", f"e{a[0]}"
        lines += [f"c{k} = {c};", f"e{k} = {e};"]
    hyp = " /\\ ".join(hyps[v] for v in sorted(hyps))
    return "\n".join(lines) + f"\n{{ {hyp} -> |c{root} - e{root}| in ? }}\n"


def parse(text: str) -> float:
    """The upper end of Gappa's answer ``[0, 1715871458028159b-110 {...}]``, rounded up to a double."""
    for line in text.splitlines():
        if " in [" in line:
            hi = line.split(" in [", 1)[1].split(",", 1)[1].split("{", 1)[0].strip().rstrip("]").strip()
            if "b" in hi:
                m, p = hi.split("b")
                q = Fraction(int(m)) * Fraction(2) ** int(p)
            else:
                q = Fraction(hi)
            f = float(q)
            return f if Fraction(f) >= q else float(np.nextafter(f, np.inf))
    raise ValueError(f"no bound in Gappa's answer: {text.strip()[-200:]!r}")


def polynomial_outputs(program: Program, step: Step) -> list[tuple[str, int]]:
    """(output name, the instruction computing it) for each output whose operations are all ``+ - *`` and exact."""
    made = producers(program)
    by = {i.index: i for i in program.instructions}
    names = step.function.name_out()
    memo: dict[int, bool] = {}

    def poly(k: int) -> bool:
        if k not in memo:
            ins = by[k]
            memo[k] = ins.name in ("input", "const") or (
                (ins.name in ROUNDED or ins.name in EXACT) and all(poly(p) for p in made[k])
            )
        return memo[k]

    out = []
    for ins in program.instructions:
        if ins.name != "output":
            continue
        k = made[ins.index][0]
        if by[k].name not in ("input", "const") and poly(k) and any(by[p].name in ROUNDED or by[p].name == "sq"
                                                                     for p in _cone(k, made, by)):  # fmt: skip
            o, j = ins.out
            out.append((f"{names[o]}[{j}]", k))
    return out


def _cone(k: int, made: dict[int, list[int]], by: dict[int, Any]) -> set[int]:
    seen, todo = set(), [k]
    while todo:
        q = todo.pop()
        if q not in seen:
            seen.add(q)
            todo += made.get(q, [])
    return seen


def cross_check(program: Program, step: Step, ranges: list[tuple[float, float]], model: FloatModel,
                real: str) -> tuple[GappaBound, ...] | str:  # fmt: skip
    """Gappa's bound beside ours for every polynomial output, or why there is none (no gappa, no such output)."""
    exe = shutil.which("gappa")
    if exe is None:
        return "gappa not installed (Debian: apt-get install -y gappa)"
    found = polynomial_outputs(program, step)
    if not found:
        return "no output of the law is computed by + - * alone"
    n0 = program.input_sizes[0]
    lo = np.array([[a] for a, _ in ranges])
    hi = np.array([[b] for _, b in ranges])
    lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
    zero = [np.zeros((n0, 1)), np.zeros((len(ranges) - n0, 1))]
    prop = propagate(program, [Box(lo[:n0], hi[:n0]), Box(lo[n0:], hi[n0:])], model, zero, {})
    made = producers(program)
    by = {i.index: i for i in program.instructions}
    rows = []
    for label, k in found:
        t0 = time.perf_counter()
        widened = [(float(a[0]), float(b[0])) for a, b in zip(lo, hi, strict=True)]
        res = subprocess.run([exe], input=script(program, k, widened, real), capture_output=True, text=True,
                             timeout=TIMEOUT_S)  # fmt: skip
        g = parse(res.stdout + res.stderr)
        o = step.function.name_out().index(label.split("[")[0])
        j = int(label.split("[")[1].rstrip("]"))
        ops = sum(1 for q in _cone(k, made, by) if by[q].name not in ("input", "const"))
        rows.append(GappaBound(label, ops, g, float(prop.bounds[o][j][0]), time.perf_counter() - t0))
    return tuple(rows)


__all__ = ["GappaBound", "cross_check", "parse", "polynomial_outputs", "script"]
