"""The interval walk of a CasADi Function holds the exact values: checked against SymPy in 50 digits."""

from __future__ import annotations

import casadi as ca
import mpmath
import numpy as np
import pytest
import sympy as sp

import adaptive_of as aof
from adaptive_of.codegen.step import build_step
from adaptive_of.core.sympy_bridge import to_sympy
from adaptive_of.proof.enclosure import Box, Program, enclose, ranges

DESIGNS = ["cmg_rotor", "pendulum", "maglev", "underwater_drag", "two_mass_springs"]


def _exact(step_fun: ca.Function):
    """The step's outputs as SymPy expressions of its inputs, evaluated in 50-digit mpmath (a second path)."""
    y = ca.SX.sym("y", step_fun.nnz_in(0))
    xc = ca.SX.sym("xc", step_fun.nnz_in(1))
    outs = step_fun(y, xc)
    flat = ca.vertcat(*[ca.vec(o) for o in outs])
    syms = [sp.Symbol(y[i].name(), real=True) for i in range(y.numel())]
    syms += [sp.Symbol(xc[i].name(), real=True) for i in range(xc.numel())]
    exprs = to_sympy([flat[i] for i in range(flat.numel())])
    modules = [{"lncosh": lambda v: mpmath.log(mpmath.cosh(v)), "Min": min, "Max": max}, "mpmath"]
    return sp.lambdify(syms, exprs, modules=modules)


@pytest.mark.parametrize("name", DESIGNS)
def test_the_enclosure_of_every_step_output_holds_the_exact_value_at_points_of_the_box(name):
    step = build_step(aof.derive(name).design)
    f = step.function
    program = Program.of(f)
    exact = _exact(f)
    rng = np.random.default_rng(7)
    ny, nx = f.nnz_in(0), f.nnz_in(1)
    y0 = np.array(step.position0, float) + 3.0
    x0 = np.array(step.x0, float) + 0.1
    for width in (1e-6, 1e-2, 0.5):
        ylo, yhi = y0 - width * (1 + np.abs(y0)), y0 + width * (1 + np.abs(y0))
        xlo, xhi = x0 - width * (1 + np.abs(x0)), x0 + width * (1 + np.abs(x0))
        outs = enclose(program, [Box.of(ylo, yhi), Box.of(xlo, xhi)])
        lo = np.concatenate([o.lo for o in outs])
        hi = np.concatenate([o.hi for o in outs])
        assert np.all(lo <= hi)
        for k in range(25):
            t = rng.uniform(size=ny + nx) if k else np.ones(ny + nx)  # a corner, then inside
            point = np.concatenate([ylo + t[:ny] * (yhi - ylo), xlo + t[ny:] * (xhi - xlo)])
            with mpmath.workdps(50):
                vals = [float(v) for v in exact(*[mpmath.mpf(float(p)) for p in point])]
            for i, v in enumerate(vals):
                assert lo[i] <= v <= hi[i], (name, width, i, lo[i], v, hi[i])


def test_a_tight_box_gives_a_tight_enclosure_and_a_division_by_zero_gives_no_bound():
    x = ca.SX.sym("x")
    p = Program.of(ca.Function("f", [x], [ca.tanh(x) * x + 1 / x, x * x]))
    a, b = enclose(p, [Box.of([2.0], [2.0])])
    v = np.tanh(2.0) * 2.0 + 0.5
    assert a.lo[0] <= v <= a.hi[0] and a.hi[0] - a.lo[0] < 1e-14
    whole = enclose(p, [Box.of([-1.0], [1.0])])[0]
    assert whole.lo[0] == -np.inf and whole.hi[0] == np.inf
    assert b.hi[0] - b.lo[0] < 1e-14
    sq = enclose(p, [Box.of([-1.0], [2.0])])[1]
    assert sq.lo[0] == 0.0 and 4.0 <= sq.hi[0] < 4.0 + 1e-14  # the square of a span of 0 starts at 0


def test_many_boxes_at_once_equal_one_at_a_time_and_ranges_cover_every_operation():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * ca.exp(x[1]), ca.log1p(ca.fabs(x[0])) - ca.sign(x[1]))])
    p = Program.of(f)
    lo = np.array([[-1.0, 0.0, 2.0], [0.0, -3.0, 1.0]])
    hi = lo + np.array([[0.5, 0.1, 1.0], [0.2, 0.0, 3.0]])
    many = enclose(p, [Box.of(lo, hi)])[0]
    for k in range(3):
        one = enclose(p, [Box.of(lo[:, k], hi[:, k])])[0]
        assert np.array_equal(one.lo, many.lo[:, k]) and np.array_equal(one.hi, many.hi[:, k])
    r = ranges(p, [Box.of(lo[:, 0], hi[:, 0])])
    assert set(r) == {i.index for i in p.operations()}


def test_an_unknown_operation_is_refused_naming_it():
    x = ca.SX.sym("x")
    with pytest.raises(NotImplementedError, match="erf"):
        Program.of(ca.Function("f", [x], [ca.erf(x)]))


def _bits(b: Box) -> tuple:
    return b.lo.shape, b.lo.view(np.int64).tobytes(), b.hi.view(np.int64).tobytes()


def _every_operation() -> ca.Function:
    """A function using each operation the walk knows, an output nonzero no instruction writes, and outputs that are an
    input and a constant."""
    x = ca.SX.sym("x", 3)
    a, b, c = x[0], x[1], x[2]
    chain = a
    for k in range(12):  # a long chain next to short ones: many levels, groups of several sizes
        chain = chain * b + ca.sin(chain) / (1 + k) - c
    y = [
        chain,
        ca.exp(a) * ca.expm1(b) - ca.log(ca.fabs(c) + 1) + ca.log1p(ca.fabs(a)) + ca.sqrt(ca.fabs(b)),
        ca.tanh(a * c) + ca.atan(b) + ca.asinh(c) + ca.sinh(a) * ca.cosh(b) + ca.cos(c) * ca.tan(0.3 * a),
        a / b + 1 / c + ca.sign(a) * ca.fmin(a, b) - ca.fmax(b, c) + ca.constpow(a, 3) + ca.constpow(b, 2) + a**2,
        ca.if_else(a <= b, a, c) + ca.if_else(ca.logic_and(a < c, b != c), b, 2 * a) - ca.if_else(a == b, 1, -a),
        ca.if_else(ca.logic_or(ca.logic_not(a < 0), c > 1), -b, c) + (a - b) * (b - c) * (c - a),
    ]
    out = ca.SX(8, 1)
    for i, v in enumerate(y):
        out[i] = v
    return ca.Function("every", [x], [out, x[1], ca.SX(2.5)])


@pytest.mark.parametrize("name", ["cmg_rotor", None])
def test_the_walk_by_levels_gives_the_walk_in_order_bit_for_bit(name, monkeypatch):
    """The batched walk (one NumPy evaluation per level and operation) against the reference walk one instruction at
    a time: every output and every recorded range identical to the bit, over boxes wide and narrow, some through 0
    (divisions with no bound), some unbounded, in one piece and cut in chunks."""
    from adaptive_of.proof import enclosure

    if name is None:
        f = _every_operation()
        centre = np.array([0.3, -0.2, 0.9])
    else:
        step = build_step(aof.derive(name).design)
        f = step.function
        centre = np.concatenate([np.array(step.position0, float) + 3.0, np.array(step.x0, float) + 0.1])
    p = Program.of(f)
    sizes = [f.nnz_in(i) for i in range(f.n_in())]
    rng = np.random.default_rng(3)
    n, shape = int(sum(sizes)), (6, 7)
    mid = centre[:, None, None] * (1 + rng.normal(size=(n, *shape)))
    rad = np.abs(centre)[:, None, None] * 10.0 ** rng.uniform(-12, 0.3, size=(n, *shape))
    lo, hi = mid - rad, mid + rad
    lo[0, 0, 0], hi[-1, 1, 1] = -np.inf, np.inf
    cuts = np.cumsum([0, *sizes])
    boxes = [Box.of(lo[a:b], hi[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    with np.errstate(all="ignore"):
        want = enclosure._enclose_in_order(p, boxes, None, shape)
        want_ranges: dict[int, Box] = {}
        enclosure._enclose_in_order(p, boxes, lambda ins, v: want_ranges.__setitem__(ins.index, v), shape)
    got = enclose(p, boxes)
    assert [_bits(b) for b in got] == [_bits(b) for b in want]
    got_ranges = ranges(p, boxes)
    assert set(got_ranges) == set(want_ranges)
    assert all(_bits(got_ranges[k]) == _bits(Box.of(want_ranges[k].lo, want_ranges[k].hi)) for k in want_ranges)
    assert any(not np.all(np.isfinite(b.lo)) for b in got)  # the unbounded cases were reached
    monkeypatch.setattr(enclosure, "_BATCH_FLOATS", 5 * enclosure._schedule(p).n_slots)  # chunks of 5 boxes
    assert [_bits(b) for b in enclose(p, boxes)] == [_bits(b) for b in want]


def test_the_walks_sum_difference_and_product_are_the_outward_rounding_of_elementary_to_the_bit():
    """_add, _sub and _mul (written in place, over the walk's large arrays) against elementary's outward rounding of
    the same float operations, NaN ends made the whole line: the same bits, ends infinite and zero included."""
    from adaptive_of.proof import elementary as el
    from adaptive_of.proof.enclosure import _add, _mul, _sub

    rng = np.random.default_rng(11)
    ends = np.concatenate([rng.normal(0, 10, 400) * 10.0 ** rng.integers(-300, 300, 400),
                           [0.0, -0.0, np.inf, -np.inf, 1e308, -1e308, 5e-324, -5e-324]])  # fmt: skip
    a_lo, a_hi, b_lo, b_hi = (rng.choice(ends, size=(3, 500)) for _ in range(4))
    a_lo, a_hi = np.minimum(a_lo, a_hi), np.maximum(a_lo, a_hi)
    b_lo, b_hi = np.minimum(b_lo, b_hi), np.maximum(b_lo, b_hi)

    def whole(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.where(lo != lo, -np.inf, lo), np.where(hi != hi, np.inf, hi)

    with np.errstate(all="ignore"):
        p = [a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi]
        want = {
            "add": whole(el.down(a_lo + b_lo), el.up(a_hi + b_hi)),
            "sub": whole(el.down(a_lo - b_hi), el.up(a_hi - b_lo)),
            "mul": whole(el.down(np.fmin(np.fmin(p[0], p[1]), np.fmin(p[2], p[3]))),
                         el.up(np.fmax(np.fmax(p[0], p[1]), np.fmax(p[2], p[3])))),
        }  # fmt: skip
        a, b = Box(a_lo, a_hi), Box(b_lo, b_hi)
        for name, fun in (("add", _add), ("sub", _sub), ("mul", _mul)):
            got = fun(a, b)
            assert _bits(got) == _bits(Box(*want[name])), name
            one = fun(Box(a_lo[0, 0], a_hi[0, 0]), Box(b_lo[0, 0], b_hi[0, 0]))  # NumPy scalars
            assert one.lo.view(np.int64) == want[name][0][0, 0].view(np.int64), name
    assert np.array_equal(a.lo, a_lo) and np.array_equal(b.hi, b_hi)  # the operands untouched
