"""The fixed-point law evaluated in Python, integer for integer: the twin of the generated C's operations.

:func:`evaluate` runs a :class:`adaptive_of.codegen.fixed_law.FixedLaw` on raw integer inputs: on
NumPy int64 arrays (1e5 envelope points at once, for the error measurement) with the kernels of
:mod:`fixed_ops`, or on Python ints through one closure a node (the loop's twin, a sample at a
time). Both are the C's operations in the C's order; a test holds them to the C bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from . import elementary, fixed_ops
from .fixed_law import FixedLaw, Node, Output, Term


def _table_eval(t: elementary.Table, x: Any) -> Any:
    """The table's integer evaluation (as the C): clamp, segment, local variable, Horner."""
    xc = fixed_ops.clamp(x, t.lo, t.hi)
    d = xc - t.lo
    idx = d >> t.K
    off = d & ((1 << t.K) - 1)
    if t.K <= t.word - 1:
        u = (off * (1 << (t.word - 1 - t.K)) - (1 << (t.word - 2))) * 2
    else:
        u = fixed_ops.rshift(off, t.K - t.word + 1) * 2 - (1 << (t.word - 1))
    coeffs = np.asarray(t.coeffs, dtype=np.int64)
    acc = coeffs[idx, t.degree] if isinstance(idx, np.ndarray) else int(coeffs[idx, t.degree])
    for j in range(t.degree - 1, -1, -1):
        p = fixed_ops.mulhi32(acc, u)  # Q(f_(j+1) + 32 - 32)
        s = t.coeff_frac[j + 1] - t.coeff_frac[j]
        c = coeffs[idx, j] if isinstance(idx, np.ndarray) else int(coeffs[idx, j])
        acc = fixed_ops.rshift(p, s) + c
    return acc


_ON_INTS: dict[int, Any] = {}


def evaluate(law: FixedLaw, inputs: Sequence[Sequence[Any]]) -> list[list[Any]]:
    """Every output's raw value, running the law's nodes in order on the inputs' raw values."""
    if not any(isinstance(v, np.ndarray) for row in inputs for v in row):
        run = _ON_INTS.get(id(law))
        if run is None or run[0] is not law:
            run = (law, _on_ints(law))
            _ON_INTS[id(law)] = run
        return run[1](inputs)
    return _evaluate(law, inputs)


def _on_ints(law: FixedLaw) -> Any:
    """The law on Python ints, one closure a node (the loop's twin runs it a sample at a time: 20001 in a few s)."""
    steps = []
    for n in law.nodes:
        steps.append((n.slot, _closure(law, n)))
    reads: dict[int, list[tuple[int, int, Output]]] = {}
    for k, row in enumerate(law.outputs):
        for j, o in enumerate(row):
            if o is not None:
                reads.setdefault(o.after, []).append((k, j, o))
    shape = [len(o) for o in law.outputs]
    nslots = max(law.n_slots, 1)
    plan = []
    for i, (slot, f) in enumerate(steps):
        plan.append((reads.get(i, ()), slot, f))
    tail = reads.get(len(steps), ())

    def run(inputs: Sequence[Sequence[int]]) -> list[list[int]]:
        w = [0] * nslots
        outs = [[0] * m for m in shape]
        for rd, slot, f in plan:
            for k, j, o in rd:
                outs[k][j] = o.const if o.slot is None else w[o.slot]
            w[slot] = f(w, inputs)
        for k, j, o in tail:
            outs[k][j] = o.const if o.slot is None else w[o.slot]
        return outs

    return run


def _term_fn(t: Term) -> Any:
    a, s = t.slot, t.shift
    if s == 0:
        f = (lambda w: w[a]) if t.sign > 0 else (lambda w: -w[a])
    elif s < 0:
        m = 1 << -s
        f = (lambda w: w[a] * m) if t.sign > 0 else (lambda w: -(w[a] * m))
    elif t.floor:
        f = (lambda w: w[a] >> s) if t.sign > 0 else (lambda w: -(w[a] >> s))
    else:
        h = 1 << (s - 1)
        f = (lambda w: (w[a] + h) >> s) if t.sign > 0 else (lambda w: -((w[a] + h) >> s))
    return f


def _closure(law: FixedLaw, n: Node) -> Any:  # noqa: C901 - one branch per kind of node
    k = n.kind
    if k == "input":
        i, j = n.arg
        return lambda w, inp: inp[i][j]
    if k == "lin":
        fs = [_term_fn(t) for t in n.terms]
        c = n.const
        if len(fs) == 1:
            f0 = fs[0]
            return (lambda w, inp: f0(w)) if c == 0 else (lambda w, inp: f0(w) + c)
        f0, f1 = fs[0], fs[1]
        return lambda w, inp: f0(w) + f1(w) + c
    s = n.shift
    h = (1 << (s - 1)) if s > 0 else 0
    if k in ("mulhi", "sqhi", "mulc"):
        a = n.args[0]
        b = n.args[1] if len(n.args) > 1 else None
        C = n.const
        if k == "mulhi":
            hi32 = fixed_ops.mulhi32
            if b is None:
                prod = lambda w: hi32(w[a], C)  # noqa: E731
            else:
                prod = lambda w: hi32(w[a], w[b])  # noqa: E731
        elif k == "sqhi":
            sq32 = fixed_ops.sqhi32
            prod = lambda w: sq32(w[a])  # noqa: E731
        else:
            prod = (lambda w: w[a] * C) if b is None else (lambda w: w[a] * w[b])  # noqa: E731
        if s == 0:
            return lambda w, inp: prod(w)
        if s < 0:
            m = 1 << -s
            return lambda w, inp: prod(w) * m
        if n.floor and k != "mulc":
            return lambda w, inp: prod(w) >> s
        return lambda w, inp: (prod(w) + h) >> s
    if k == "abs":
        a = n.args[0]
        return lambda w, inp: abs(w[a])
    if k in ("min", "max"):
        fa = _term_fn(n.terms[0])
        if len(n.terms) > 1:
            fb = _term_fn(n.terms[1])
            return (lambda w, inp: min(fa(w), fb(w))) if k == "min" else (lambda w, inp: max(fa(w), fb(w)))
        c = n.const
        return (lambda w, inp: min(fa(w), c)) if k == "min" else (lambda w, inp: max(fa(w), c))
    if k == "func":
        t = law.tables[n.table]
        lo, hi = n.clamp
        table = _table_fn(t)
        arg = _term_fn(n.terms[0])
        return lambda w, inp: min(max(table(arg(w)), lo), hi)
    raise ValueError(f"unknown node kind {k}")


def _table_fn(t: elementary.Table) -> Any:
    """The table's evaluation on a Python int (the operations of :func:`_table_eval`)."""
    lo, hi, K, d = t.lo, t.hi, t.K, t.degree
    mask = (1 << K) - 1
    coeffs = [tuple(int(c) for c in row) for row in t.coeffs]
    hi32 = fixed_ops.mulhi32
    steps = []
    for j in range(d - 1, -1, -1):
        s = t.coeff_frac[j + 1] - t.coeff_frac[j]
        steps.append((j, s, (1 << (s - 1)) if s > 0 else 0))
    if K > t.word - 1:
        return lambda x: int(_table_eval(t, x))
    ushift = t.word - 1 - K

    def f(x: int) -> int:
        xc = lo if x < lo else hi if x > hi else x
        dd = xc - lo
        row = coeffs[dd >> K]
        u = ((dd & mask) * (1 << ushift) - 0x40000000) * 2
        acc = row[d]
        for j, s, h in steps:
            p = hi32(acc, u)
            acc = (((p + h) >> s) if s > 0 else p * (1 << -s)) + row[j]
        return acc

    return f


def _evaluate(law: FixedLaw, inputs: Sequence[Sequence[Any]]) -> list[list[Any]]:
    """Every output's raw value, running the law's nodes in order on the inputs' raw values (arrays)."""
    work: list[Any] = [0] * max(law.n_slots, 1)
    outs: list[list[Any]] = [[0] * len(o) for o in law.outputs]
    pending = sorted(
        ((o.after, k, j, o) for k, row in enumerate(law.outputs) for j, o in enumerate(row) if o is not None),
        key=lambda t: t[0],
    )
    p = 0
    for i, n in enumerate(law.nodes):
        while p < len(pending) and pending[p][0] == i:
            _, k, j, o = pending[p]
            outs[k][j] = o.const if o.slot is None else work[o.slot]
            p += 1
        work[n.slot] = _node(law, n, work, inputs)
    while p < len(pending):
        _, k, j, o = pending[p]
        outs[k][j] = o.const if o.slot is None else work[o.slot]
        p += 1
    return outs


def _term(t: Term, work: list[Any]) -> Any:
    v = fixed_ops.rshift_floor(work[t.slot], t.shift) if t.floor else fixed_ops.rshift(work[t.slot], t.shift)
    return v if t.sign > 0 else -v


def _node(law: FixedLaw, n: Node, work: list[Any], inputs: Sequence[Sequence[Any]]) -> Any:
    k = n.kind
    if k == "input":
        return inputs[n.arg[0]][n.arg[1]]
    if k == "lin":
        acc = n.const
        for t in n.terms:
            acc = acc + _term(t, work)
        return acc
    shift = fixed_ops.rshift_floor if n.floor else fixed_ops.rshift
    if k == "mulhi":
        a = work[n.args[0]]
        b = work[n.args[1]] if len(n.args) > 1 else n.const
        return shift(fixed_ops.mulhi32(a, b), n.shift)
    if k == "sqhi":
        return shift(fixed_ops.sqhi32(work[n.args[0]]), n.shift)
    if k == "mulc":
        a = work[n.args[0]]
        b = work[n.args[1]] if len(n.args) > 1 else n.const
        return fixed_ops.rshift(a * b, n.shift)
    if k == "abs":
        return fixed_ops.absolute(work[n.args[0]])
    if k in ("min", "max"):
        pick = fixed_ops.select_min if k == "min" else fixed_ops.select_max
        a = _term(n.terms[0], work)
        b = _term(n.terms[1], work) if len(n.terms) > 1 else n.const
        return pick(a, b)
    if k == "func":
        t = law.tables[n.table]
        x = _term(n.terms[0], work)
        return fixed_ops.clamp(_table_eval(t, x), n.clamp[0], n.clamp[1])
    raise ValueError(f"unknown node kind {k}")
