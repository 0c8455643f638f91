"""The error propagation bounds what an evaluation in float32 (or a fixed-point grid) really makes.

Each program is evaluated in NumPy float32 operation by operation, as its C is (the float libm
through NumPy's float32 ufuncs), at many random points of the boxes, against the same program in
float64 with exact float32 inputs (errors far below float32's); the bound must hold at every point,
and a model whose unit round-off is too small must be caught by the same comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest

from adaptive_of.proof.enclosure import Box, Instruction, Program
from adaptive_of.proof.roundoff import DOUBLE, FLOAT, FloatModel, propagate

F32 = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
    "neg": lambda a: -a,
    "twice": lambda a: a + a,
    "sq": lambda a: a * a,
    "fabs": np.abs,
    "sign": np.sign,
    "fmin": np.minimum,
    "fmax": np.maximum,
    "expm1": np.expm1,
    "log1p": np.log1p,
    "exp": np.exp,
    "tanh": np.tanh,
    "sin": np.sin,
    "cos": np.cos,
}


def evaluate(program: Program, inputs: list[np.ndarray], dtype: type, grid: float | None = None) -> list[np.ndarray]:
    """The program's instructions in ``dtype`` (each result rounded to ``grid`` when given: fixed point)."""
    work: list = [None] * program.n_work
    n = inputs[0].shape[1]
    outs = [np.zeros((k, n)) for k in program.output_sizes]
    for ins in program.instructions:
        if ins.name == "input":
            work[ins.out[0]] = inputs[ins.args[0]][ins.args[1]].astype(dtype)
        elif ins.name == "output":
            outs[ins.out[0]][ins.out[1]] = work[ins.args[0]]
        elif ins.name == "const":
            work[ins.out[0]] = np.full(n, ins.const, dtype=dtype)
        else:
            with np.errstate(all="ignore"):
                v = F32[ins.name](*[work[s] for s in ins.args]).astype(dtype)
            if grid is not None:
                v = np.round(v / grid) * grid
            work[ins.out[0]] = v
    return outs


def _programs():
    x, y, t = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("t")
    m = ca.expm1(-2.0 * ca.fabs(t))
    shared_tanh = ca.sign(t) * (-m / (2.0 + m))  # the shared-expm1 tanh of the generated step
    lncosh = ca.fabs(t) + ca.log1p(ca.expm1(-2.0 * ca.fabs(t)) + 1.0) - 0.6931471805599453
    return {
        "polynomial": ([x, y], [x * y + 0.25 * x, (x - y) * (x + y) - x * x], [(-100.0, 100.0), (-2.0, 2.0)]),
        "saturation": ([x, y], [ca.fmin(ca.fmax(3.0 * x * y - 7.0, -5.0), 5.0)], [(-2.0, 2.0), (-2.0, 2.0)]),
        "division": ([x, y], [x / (1.5 + y * y) - 0.3 * y], [(-10.0, 10.0), (-1.0, 1.0)]),
        "tanh": ([t, y], [shared_tanh * y, lncosh * y], [(-1.5, 1.5), (300.0, 3000.0)]),
        "trig": ([x, y], [ca.sin(x) * y + ca.cos(2.0 * x)], [(-1.0, 1.0), (-50.0, 50.0)]),
    }


def _boxes(ranges: list[tuple[float, float]], pieces: int) -> list[Box]:
    grids = [np.linspace(a, b, pieces + 1) for a, b in ranges]
    idx = np.array(np.meshgrid(*[np.arange(pieces)] * len(ranges), indexing="ij")).reshape(len(ranges), -1)
    lo = np.array([g[i] for g, i in zip(grids, idx, strict=True)])
    hi = np.array([g[i + 1] for g, i in zip(grids, idx, strict=True)])
    return [
        Box.of(np.nextafter(lo[i : i + 1], -np.inf), np.nextafter(hi[i : i + 1], np.inf)) for i in range(len(ranges))
    ]


def _measured(program: Program, ranges: list[tuple[float, float]], n: int = 200_000) -> list[np.ndarray]:
    rng = np.random.default_rng(11)
    pts = [rng.uniform(a, b, (1, n)).astype(np.float32).astype(np.float64) for a, b in ranges]
    lo = evaluate(program, pts, np.float32)
    hi = evaluate(program, pts, np.float64)
    return [np.max(np.abs(a.astype(np.float64) - b), axis=1) for a, b in zip(lo, hi, strict=True)]


@pytest.mark.parametrize("name", list(_programs()))
def test_the_float_bound_holds_and_is_close_to_the_measured_error(name):
    args, outs, ranges = _programs()[name]
    program = Program.of(ca.Function(name, args, outs))
    prop = propagate(program, _boxes(ranges, 16), FloatModel("float", 2.0**-24, 2.0**-150,
                                                               {"expm1": 1.0, "log1p": 1.0, "tanh": 2.0,
                                                                "sin": 1.0, "cos": 1.0}))  # fmt: skip
    measured = _measured(program, ranges)
    for o, m in enumerate(measured):
        b = float(np.max(prop.bounds[o]))
        assert m[0] <= b, (name, o, m[0], b)
        assert b <= 30.0 * m[0], (name, o, m[0], b)  # sharp enough to mean something


def test_a_model_that_rounds_too_finely_is_caught_by_the_same_measurement():
    args, outs, ranges = _programs()["polynomial"]
    program = Program.of(ca.Function("p", args, outs))
    prop = propagate(program, _boxes(ranges, 16), FloatModel("wrong", 2.0**-30, 2.0**-150))
    measured = _measured(program, ranges)
    assert any(m[0] > float(np.max(b)) for m, b in zip(measured, prop.bounds, strict=True))


def test_a_sign_that_is_not_a_factor_is_charged_its_whole_jump():
    t = ca.SX.sym("t")
    program = Program.of(ca.Function("s", [t], [ca.sign(t) + 0.0 * t + t]))
    prop = propagate(program, [Box.of([-1.0], [1.0])], FLOAT)
    assert float(np.max(prop.bounds[0])) >= 2.0  # sign(t~) may be -1 where sign(t) is 1
    far = propagate(program, [Box.of([0.5], [1.0])], FLOAT)
    assert float(np.max(far.bounds[0])) < 1e-6  # no switch away from 0


def test_input_and_constant_errors_are_carried_through_the_adjoints():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    program = Program.of(ca.Function("q", [x, y], [7.0 * x * y]))
    const = next(i.index for i in program.instructions if i.name == "const")
    box = [Box.of([2.0], [3.0]), Box.of([4.0], [5.0])]
    exact = propagate(program, box, DOUBLE)
    moved = propagate(program, box, DOUBLE, [np.array([1e-3]), np.array([0.0])], {const: 1e-2})
    # |d/dx| <= 7 * 5, |d/d const| <= 3 * 5: the input's and the literal's errors enter with those weights
    extra = float(np.max(moved.bounds[0]) - np.max(exact.bounds[0]))
    assert 7 * 4 * 1e-3 + 2 * 4 * 1e-2 <= extra <= 1.01 * (7 * 5 * 1e-3 + 3 * 5 * 1e-2) + 1e-9


@dataclass(frozen=True)
class FixedGrid:
    """A fixed-point arithmetic for the protocol: every product rounded to a grid of ``step`` (sums of grid
    values stay on it)."""

    name: str
    step: float

    def bound(self, ins: Instruction, args, value: Box) -> np.ndarray:
        exact = ins.name in ("add", "sub", "neg", "fabs", "fmin", "fmax", "sign")
        return np.zeros_like(value.lo) if exact else np.full_like(value.lo, self.step / 2.0)


def test_a_fixed_point_model_plugs_into_the_same_propagation():
    args, outs, ranges = _programs()["polynomial"]
    program = Program.of(ca.Function("p", args, outs))
    grid = 2.0**-12
    prop = propagate(program, _boxes(ranges, 8), FixedGrid("q12", grid))
    rng = np.random.default_rng(5)
    pts = [np.round(rng.uniform(a, b, (1, 100_000)) / grid) * grid for a, b in ranges]
    got = evaluate(program, pts, np.float64, grid)
    ref = evaluate(program, pts, np.float64)
    for o, (a, b) in enumerate(zip(got, ref, strict=True)):
        m = float(np.max(np.abs(a - b)))
        assert m <= float(np.max(prop.bounds[o])) <= 40.0 * m
