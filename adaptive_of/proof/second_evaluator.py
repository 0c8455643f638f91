"""A second evaluator of an invariance proof: the same boxes re-walked with every operation done in Arb (python-flint).

:mod:`adaptive_of.proof.invariance` bounds a map over boxes with NumPy float intervals rounded
outward and its own Taylor series of the elementary functions. This module re-does the work
of a box with nothing of that: each instruction of the map and of its Jacobian is evaluated on
endpoint intervals whose every operation Arb computes (its rigorous arithmetic and elementary
functions, 106 bits) before the ends are rounded outward, the mean-value bound of a real
coordinate and the second-order bound of a disc are formed again, and the result is compared
with the threshold the proof used. A proof is checked when every box re-checked is inside again.

It shares with the prover only the instruction dispatch, :func:`~adaptive_of.proof.program.run_program`
(which slot an input, a constant or a result goes to, which an operation reads): no arithmetic, so an
error of the prover's intervals or series cannot pass through it, and the dispatch itself is tested on
its own against CasADi's numeric evaluation of random programs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..core import JSONObject, Result
from .invariance import InvariantMap
from .program import Instruction, Program, run_program


def _arb():  # noqa: ANN202 - the flint module
    import flint

    return flint


_ARB_TYPE: list = []  # flint.arb, once loaded: _a runs millions of times in a second-order re-check


# An interval here is a pair of floats (lo, hi). Every operation is done in Arb on the exact endpoints at 106 bits
# (a ball around the exact result), and the ball's ends are rounded outward to floats: endpoint intervals as tight
# as NumPy's, with Arb's arithmetic and elementary functions as the authority.
_PREC = 106
_INF = float("inf")


def _lo(b) -> float:  # noqa: ANN001 - a flint.arb
    if not b.is_finite():
        return -_INF
    return math.nextafter(float(b.lower()), -_INF)


def _hi(b) -> float:  # noqa: ANN001
    if not b.is_finite():
        return _INF
    return math.nextafter(float(b.upper()), _INF)


def _a(x: float):  # noqa: ANN202
    if not _ARB_TYPE:
        _ARB_TYPE.append(_arb().arb)
    return _ARB_TYPE[0](x)


def _pt(x: float) -> tuple[float, float]:
    return (float(x), float(x))


def _ok(*xs: tuple[float, float]) -> bool:
    return all(math.isfinite(v[0]) and math.isfinite(v[1]) for v in xs)


_WHOLE = (-_INF, _INF)


def _add(a, b):  # noqa: ANN001, ANN202
    if not _ok(a, b):
        return _WHOLE
    return _lo(_a(a[0]) + _a(b[0])), _hi(_a(a[1]) + _a(b[1]))


def _sub(a, b):  # noqa: ANN001, ANN202
    if not _ok(a, b):
        return _WHOLE
    return _lo(_a(a[0]) - _a(b[1])), _hi(_a(a[1]) - _a(b[0]))


def _mul(a, b):  # noqa: ANN001, ANN202
    if not _ok(a, b):
        return _WHOLE
    # a point's two ends are one number: its products with the other's ends are formed once (the same hull)
    ps = [_a(x) * _a(y) for x in (a[:1] if a[0] == a[1] else a) for y in (b[:1] if b[0] == b[1] else b)]
    return min(_lo(p) for p in ps), max(_hi(p) for p in ps)


def _div(a, b):  # noqa: ANN001, ANN202
    if not _ok(a, b) or b[0] <= 0.0 <= b[1]:
        return _WHOLE
    qs = [_a(x) / _a(y) for x in a for y in b]
    return min(_lo(q) for q in qs), max(_hi(q) for q in qs)


def _sq(a):  # noqa: ANN001, ANN202
    if not _ok(a):
        return _WHOLE
    lo2, hi2 = _a(a[0]) ** 2, _a(a[1]) ** 2
    low = 0.0 if a[0] <= 0.0 <= a[1] else min(_lo(lo2), _lo(hi2))
    return max(low, 0.0), max(_hi(lo2), _hi(hi2))


def _fabs(a):  # noqa: ANN001, ANN202
    if a[0] >= 0:
        return a
    if a[1] <= 0:
        return (-a[1], -a[0])
    return (0.0, max(-a[0], a[1]))


def _monotone(name: str, domain: float = -_INF, strict: bool = False):  # noqa: ANN202
    def f(a):  # noqa: ANN001, ANN202
        if not _ok(a) or a[0] < domain or (strict and a[0] == domain):
            return _WHOLE
        return _lo(getattr(_a(a[0]), name)()), _hi(getattr(_a(a[1]), name)())

    return f


def _periodic(name: str):  # noqa: ANN202
    def f(a):  # noqa: ANN001, ANN202
        if not _ok(a) or a[1] - a[0] >= 7.0:
            return (-1.0, 1.0)
        b = getattr(_a(a[0]).union(_a(a[1])), name)()  # Arb finds the extrema inside the interval
        return max(-1.0, _lo(b)), min(1.0, _hi(b))

    return f


def _indicator(true: bool, false: bool) -> tuple[float, float]:
    return (1.0, 1.0) if true else (0.0, 0.0) if false else (0.0, 1.0)


_UNARY: dict[str, Callable] = {
    "neg": lambda a: (-a[1], -a[0]),
    "twice": lambda a: (2.0 * a[0], 2.0 * a[1]),
    "assign": lambda a: a,
    "sq": _sq,
    "fabs": _fabs,
    "sign": lambda a: (float(np.sign(a[0])), float(np.sign(a[1]))),
    "inv": lambda a: _div((1.0, 1.0), a),
    "exp": _monotone("exp"),
    "expm1": _monotone("expm1"),
    "log": _monotone("log", 0.0, True),
    "log1p": _monotone("log1p", -1.0, True),
    "sqrt": _monotone("sqrt", 0.0),
    "tanh": _monotone("tanh"),
    "atan": _monotone("atan"),
    "asinh": _monotone("asinh"),
    "sinh": _monotone("sinh"),
    "sin": _periodic("sin"),
    "cos": _periodic("cos"),
}
_BINARY: dict[str, Callable] = {
    "add": _add,
    "sub": _sub,
    "mul": _mul,
    "div": _div,
    "fmin": lambda a, b: (min(a[0], b[0]), min(a[1], b[1])),
    "fmax": lambda a, b: (max(a[0], b[0]), max(a[1], b[1])),
    "le": lambda a, b: _indicator(a[1] <= b[0], a[0] > b[1]),
    "lt": lambda a, b: _indicator(a[1] < b[0], a[0] >= b[1]),
    "if_else_zero": lambda c, x: (
        (0.0, 0.0) if c == (0.0, 0.0) else x if (c[0] > 0 or c[1] < 0) else (min(x[0], 0.0), max(x[1], 0.0))
    ),  # fmt: skip
}


class _Decided(Exception):  # noqa: N818 - the walk's early answer, not an error
    """A walk decided before its end: ``result`` is what :func:`walk` returns."""

    def __init__(self, result: list[list] | None) -> None:
        super().__init__()
        self.result = result


def walk(program: Program, inputs: Sequence[Sequence], jumps: frozenset[int] = frozenset(),
         kinks: dict[int, str] | None = None) -> list[list] | None:  # fmt: skip
    """The outputs of ``program`` (lists of (lo, hi) intervals, dense) for inputs given as such lists; a jump
    instruction (an index of ``jumps``) whose value is not exact makes every output the whole line; a kink (an
    index of ``kinks``: a switch, or an ``fabs`` whose value's low end is 0 and high end not) undecided: None.

    Shared with the prover: only the instruction dispatch,
    :func:`~adaptive_of.proof.program.run_program` (which slot an input, a constant or an operation's
    result goes to, which slots an operation reads, which slot an output is). Every value it moves is
    made here: the operations are this module's own intervals, each end from Arb, with nothing of the
    prover's interval arithmetic or Taylor series. The dispatch is checked on its own against CasADi's
    numeric evaluation of random programs (``tests/proof/test_program.py``), so an error in it cannot
    hide behind the two evaluators agreeing.
    """
    flint = _arb()
    kinks = kinks or {}

    def apply(ins: Instruction, args: list) -> tuple[float, float]:
        name = ins.name
        if name in _BINARY:
            v = _BINARY[name](args[0], args[1])
        elif name in _UNARY:
            v = _UNARY[name](args[0])
        else:
            raise NotImplementedError(f"operation {name} has no Arb evaluation here")
        if ins.index in jumps and v[0] != v[1]:
            raise _Decided([[_WHOLE] * n for n in program.output_sizes])
        if ins.index in kinks and ((v[0] <= 0.0 < v[1]) if kinks[ins.index] == "fabs" else v[0] != v[1]):
            raise _Decided(None)
        return v

    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        return run_program(program, inputs, lambda ins: (ins.const, ins.const), apply, (0.0, 0.0))
    except _Decided as stop:
        return stop.result
    finally:
        flint.ctx.prec = old


@dataclass(frozen=True)
class RemainderCheck(Result):
    """The outcome of :func:`recheck_remainder`: the sub-boxes re-checked, whether every one's Arb bound is within
    the remainder the k-step proof used, the largest ratio of the two, and the sentence the certificate shows."""

    sub_boxes: int
    inside: bool
    worst_ratio: float  # the largest Arb bound / the bound the proof used, over the sub-boxes and coordinates
    summary: str = ""
    evaluator: str = "Arb (python-flint): every operation on the exact endpoints at 106 bits, rounded outward"

    def as_dict(self) -> JSONObject:
        """JSON-ready: the sentence, the sub-boxes, inside or not, the worst ratio."""
        return {"summary": self.summary, "evaluator": self.evaluator, "sub_boxes": self.sub_boxes,
                "inside": self.inside, "worst_ratio": float(self.worst_ratio)}  # fmt: skip


@dataclass(frozen=True)
class BallCheck(Result):
    """The outcome of :func:`recheck`: how many boxes were re-checked, whether all are inside, the largest bound."""

    boxes: int
    inside: bool
    worst: np.ndarray  # per set coordinate: the largest bound found (|image| / r, or its square for a disc)
    evaluator: str = "Arb (python-flint): every operation on the exact endpoints at 106 bits, rounded outward"
    remainder: RemainderCheck | None = None  # the k-step set's remainder re-checked (None: no k-step set was made)

    def as_dict(self) -> JSONObject:
        """JSON-ready: the evaluator, the boxes re-checked, inside or not, the worst bound per coordinate (and the
        k-step remainder's re-check, ``k_step_remainder``, where a k-step set was made)."""
        out: JSONObject = {"evaluator": self.evaluator, "boxes": self.boxes, "inside": self.inside,
                           "worst": [float(w) for w in self.worst]}  # fmt: skip
        if self.remainder is not None:
            out["k_step_remainder"] = self.remainder.as_dict()
        return out


def recheck(m: InvariantMap, r: np.ndarray, lo: np.ndarray, hi: np.ndarray, inside: float,
            columns: Sequence[int] | None = None) -> BallCheck:  # fmt: skip
    """Re-evaluate boxes ``[lo, hi]`` (rows: s then u, the inputs as the proof had them, remainders included) of
    the proof of ``m`` with radii ``r``, every operation in Arb; ``columns``: which boxes (default all)."""
    flint = _arb()
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        ns, nr, nd = m.ns, m.n_real, m.n_disc
        n = lo.shape[0]
        nout = m.G.nnz_out(0)
        cols = range(lo.shape[1]) if columns is None else columns
        worst = np.zeros(nr + nd)
        ok = True
        rb = [_pt(float(x)) for x in r]
        jumps = frozenset(m.jumps)
        for j in cols:
            box = [(float(lo[k, j]), float(hi[k, j])) for k in range(n)]
            mid_f = [0.5 * (a + b) for a, b in box]
            mid = [_pt(x) for x in mid_f]
            rad = [_hi(_a(max(mid_f[k] - box[k][0], box[k][1] - mid_f[k]))) for k in range(n)]
            c_mid = walk(m.value, [mid[:ns], rb, mid[ns:]])[0]
            c_nat = walk(m.value, [box[:ns], rb, box[ns:]], jumps)[0]
            J = walk(m.jac, [box[:ns], rb, box[ns:]])[0]  # column-major: entry (i, k) at k * nout + i

            def mag(v: tuple[float, float]) -> float:
                return max(abs(v[0]), abs(v[1]))

            def spread(i: int) -> float:  # sum_k |J_ik| rad_k, rounded up
                acc = _a(0)
                for k in range(n):
                    acc = acc + _a(mag(J[k * nout + i])) * _a(rad[k])  # noqa: B023 - used at once
                return _hi(acc)

            bounds = []
            for i in range(nr):
                sp = spread(i)
                form = max(abs(_lo(_a(c_mid[i][0]) - _a(sp))), abs(_hi(_a(c_mid[i][1]) + _a(sp))))
                bounds.append(min(form, mag(c_nat[i])))
            for b_ in range(nd):
                ia, ib = nr + 2 * b_, nr + 2 * b_ + 1
                cross = _a(0)
                for k in range(n):
                    t = _add(_mul(c_mid[ia], J[k * nout + ia]), _mul(c_mid[ib], J[k * nout + ib]))
                    cross = cross + _a(mag(t)) * _a(rad[k])
                sa, sb = _a(spread(ia)), _a(spread(ib))
                form = _hi(_a(mag(c_mid[ia])) ** 2 + _a(mag(c_mid[ib])) ** 2 + 2 * cross + sa**2 + sb**2)
                rect = _hi(_a(mag(c_nat[ia])) ** 2 + _a(mag(c_nat[ib])) ** 2)
                bounds.append(min(form, rect))
            bounds = np.array([x if x == x else np.inf for x in bounds])
            limits = np.concatenate([np.full(nr, inside), np.full(nd, inside**2)])
            if m.second is not None and not np.all(bounds < limits):
                bounds = np.minimum(bounds, _second_order(m, rb, box, mid_f, rad, J))
            worst = np.maximum(worst, bounds)
            limits = np.concatenate([np.full(nr, inside), np.full(nd, inside**2)])
            ok = ok and bool(np.all(bounds < limits))
        return BallCheck(len(cols), ok, worst)
    finally:
        flint.ctx.prec = old


def _second_order(m: InvariantMap, rb: list, box: list, mid_f: list, rad: list, J: list) -> np.ndarray:
    """The second-order bound of one box (see :class:`~adaptive_of.proof.invariance.SecondOrder`), every operation
    in Arb: the box in the turned coordinates, the walks of the outputs (kinks undecided: no bound), their gradient
    at the middle and their Hessian over the box, the real coordinates' and the discs' two forms."""
    so = m.second
    ns, nr, nd = m.ns, m.n_real, m.n_disc
    nout, nz, n = nr + 2 * nd, so.wide.size, len(box)
    a = _a
    t_box = list(box)
    rot = []
    for b in range(nd):
        i_r, i_p = nr + 2 * b, nr + 2 * b + 1
        rho0, rho1 = max(box[i_r][0], 0.0), box[i_r][1]
        phi = mid_f[i_p]
        h = a(max(phi - box[i_p][0], box[i_p][1] - phi)) + a(1e-14)  # the turn's rounded cosine and sine: 1e-14
        c, s_ = float(a(phi).cos().mid()), float(a(phi).sin().mid())
        k2 = a(c) ** 2 + a(s_) ** 2  # (c, s) = k (cos phi*, sin phi*), |phi* - phi| < 1e-15
        if _hi(h) < 1.5:
            ur = (_lo(a(rho0) * h.cos() / k2.sqrt()), _hi(a(rho1) / k2.sqrt()))
            th = _hi(a(rho1) * h.sin() / k2.sqrt())
        else:
            ur, th = (-_hi(a(rho1) / k2.sqrt()), _hi(a(rho1) / k2.sqrt())), _hi(a(rho1) / k2.sqrt())
        t_box[i_r], t_box[i_p] = (min(ur), max(ur)), (-th, th)
        rot += [_pt(c), _pt(s_)]
    t_mid = [0.5 * (lo + hi) if np.isfinite(lo) and np.isfinite(hi) else mid_f[k] for k, (lo, hi) in enumerate(t_box)]
    t_rad = [_hi(a(max(t_mid[k] - t_box[k][0], t_box[k][1] - t_mid[k]))) for k in range(n)]
    wide = [int(k) for k in so.wide]
    narrow = [k for k in range(n) if k not in set(wide)]
    h_box = [(_pt(mid_f[k]) if k in narrow else t_box[k]) for k in range(n)]
    if walk(so.smooth, [t_box[:ns], rb, t_box[ns:], rot], kinks=dict(so.kinks)) is None:
        return np.full(nr + nd, np.inf)
    pts = [_pt(x) for x in t_mid]
    y_m, g_m = walk(so.point, [pts[:ns], rb, pts[ns:], rot])
    H = walk(so.hessian, [h_box[:ns], rb, h_box[ns:], rot])[0]

    def mag(v: tuple[float, float]) -> float:
        return max(abs(v[0]), abs(v[1]))

    rz = [a(t_rad[k]) for k in wide]
    e, lin, rest = [], [], []
    for o in range(nout):
        acc = a(0)
        for ki in range(nz):
            for ji in range(nz):
                acc = acc + a(mag(H[ji * nout * nz + ki * nout + o])) * rz[ki] * rz[ji]
        e.append(acc / 2)
        lin.append(sum((a(mag(g_m[ki * nout + o])) * rz[ki] for ki in range(nz)), a(0)))
        rest.append(sum((a(mag(J[k * (nr + 2 * nd) + o])) * a(rad[k]) for k in narrow), a(0)))
    out = [a(mag(y_m[o])) + lin[o] + e[o] + rest[o] for o in range(nr)]
    for b in range(nd):
        ia, ib = nr + 2 * b, nr + 2 * b + 1
        cross = a(0)
        for ki in range(nz):
            t_ = _add(_mul(y_m[ia], g_m[ki * nout + ia]), _mul(y_m[ib], g_m[ki * nout + ib]))
            cross = cross + a(mag(t_)) * rz[ki]
        lsq = a(mag(y_m[ia])) ** 2 + a(mag(y_m[ib])) ** 2 + 2 * cross + lin[ia] ** 2 + lin[ib] ** 2
        err = ((e[ia] + rest[ia]) ** 2 + (e[ib] + rest[ib]) ** 2).sqrt()
        q = (lsq.sqrt() + err) ** 2
        # the norm form
        i_r, i_p = nr + 2 * b, nr + 2 * b + 1
        k_r, k_t = wide.index(i_r), wide.index(i_p)
        own = [g_m[k * nout + o] for o in (ia, ib) for k in (k_r, k_t)]
        ab = [a(v[0]).union(a(v[1])) for v in own]
        frob = sum((x**2 for x in ab), a(0))
        det = ab[0] * ab[3] - ab[1] * ab[2]
        det_min = 0.0 if _lo(det) <= 0.0 <= _hi(det) else min(abs(_lo(det)), abs(_hi(det)))
        disc_hi = max(_hi(frob**2 - 4 * a(det_min) ** 2), 0.0)
        sigma = a(_hi(((a(_hi(frob)) + a(disc_hi).sqrt()) / 2).sqrt()))
        rho1 = a(max(abs(box[i_r][0]), abs(box[i_r][1]))) * a(1 + 1e-13)
        drive = []
        for o in (ia, ib):
            c0 = a(y_m[o][0]).union(a(y_m[o][1])) - (a(g_m[k_r * nout + o][0]).union(a(g_m[k_r * nout + o][1]))
                                                    * a(t_mid[i_r])) - (a(g_m[k_t * nout + o][0]).union(
                                                        a(g_m[k_t * nout + o][1])) * a(t_mid[i_p]))  # fmt: skip
            r_o = sum((a(mag(g_m[ki * nout + o])) * rz[ki] for ki in range(nz) if ki not in (k_r, k_t)), a(0))
            drive.append(a(max(abs(_lo(c0)), abs(_hi(c0)))) + r_o + e[o] + rest[o])
        norm_form = (sigma * rho1 + (drive[0] ** 2 + drive[1] ** 2).sqrt()) ** 2
        out.append(a(min(_hi(q), _hi(norm_form))) if so.discs else a(_INF))
    return np.array([_hi(x) if x.is_finite() else _INF for x in out])


def remainder_bound(value: Program, jac: Program, lo: Sequence[float], hi: Sequence[float], r: Sequence[float],
                    v_lo: Sequence[float], v_hi: Sequence[float], f0: np.ndarray,
                    J0: np.ndarray) -> np.ndarray:  # fmt: skip
    """Per output, an Arb bound of ``|f(s, v) - f0 - A s - B (v - v_c)|`` over the sub-box ``s in [lo, hi]``, ``v in
    [v_lo, v_hi]`` (``J0 = [A B]``, ``v_c`` the inputs' float middle): the mean-value form about ``(m, v_c)``, ``m``
    the sub-box's float middle, ``|f(m, v_c) - f0 - A m| + |J(sub-box) - J0| w`` (``w`` the half-widths about that
    point), with ``f`` and ``J`` walked on endpoint intervals and every sum and product done in Arb."""
    flint = _arb()
    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        a = _a
        ns, nv = len(lo), len(v_lo)
        mid = [0.5 * (x + y) for x, y in zip(lo, hi, strict=True)]
        v_c = [0.5 * (x + y) for x, y in zip(v_lo, v_hi, strict=True)]
        w = [max(_hi(a(mid[k]) - a(lo[k])), _hi(a(hi[k]) - a(mid[k]))) for k in range(ns)]
        w += [max(_hi(a(v_c[q]) - a(v_lo[q])), _hi(a(v_hi[q]) - a(v_c[q]))) for q in range(nv)]
        rb = [_pt(float(x)) for x in r]
        fm = walk(value, [[_pt(x) for x in mid], rb, [_pt(x) for x in v_c]])[0]
        Jb = walk(jac, [list(zip(lo, hi, strict=True)), rb, list(zip(v_lo, v_hi, strict=True))])[0]
        nout = len(fm)
        out = np.empty(nout)
        for i in range(nout):
            lin = a(float(f0[i])) + sum((a(float(J0[i, k])) * a(mid[k]) for k in range(ns)), a(0))
            if not _ok(fm[i]):
                out[i] = _INF
                continue
            acc = a(max(_hi(abs(a(fm[i][0]) - lin)), _hi(abs(a(fm[i][1]) - lin))))
            for k in range(ns + nv):
                e = Jb[k * nout + i]  # column-major: entry (i, k) at k * nout + i
                if not _ok(e):
                    acc = None
                    break
                dev = max(_hi(abs(a(e[0]) - a(float(J0[i, k])))), _hi(abs(a(e[1]) - a(float(J0[i, k])))))
                acc = acc + a(dev) * a(w[k])
            out[i] = _INF if acc is None else _hi(acc)
        return out
    finally:
        flint.ctx.prec = old
