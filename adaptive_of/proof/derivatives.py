"""Jacobians of SX Functions whose interval walk is sound where a min, max or |x| switches inside a box.

CasADi differentiates ``fmin(a, b)`` as ``(a <= b) / ((a <= b) + (b <= a))``: on a box where the
comparison is undecided, the interval walk divides by [0, 2] and the Jacobian has no bound.
:func:`clarke_form` writes the same function with ``fmin(a, b) = b + (a - b) (a <= b)`` and
``fmax(a, b) = b + (a - b) (b <= a)`` (equal for every real a, b, equal included), whose
derivative ``db + (da - db) (a <= b)`` walks to the hull of ``da`` and ``db`` where the switch is
undecided: an enclosure of Clarke's generalised derivative, which is what the mean-value
theorem of a Lipschitz function needs. ``|x|`` (derivative ``sign(x) dx``, [-1, 1] over 0) is
already so.

The mean-value form also needs the function continuous on the box. :func:`switches` names the
instructions of a Function whose value jumps (a comparison, ``sign``, an ``if_else``): a caller
treats a box on which one of them is undecided as not proven, unless the jump is multiplied
away (``sign(x) f(|x|)`` with ``f(0) = 0``, the shared tanh of :mod:`adaptive_of.codegen.shared_exp`,
is listed by :func:`continuous_signs`).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from .program import OP_NAMES, Instruction, Program, run_program

_SWITCHED = {
    "fmin": lambda a, b: b + (a - b) * (a <= b),
    "fmax": lambda a, b: b + (a - b) * (b <= a),
}
#: Operations whose value jumps where their argument crosses a point (a comparison's 0/1, sign's -1/1).
JUMPS = frozenset({"sign", "le", "lt", "eq", "ne", "not", "and", "or", "if_else_zero"})


def clarke_form(f: ca.Function) -> ca.Function:
    """``f`` (an SX Function) with every fmin and fmax written as a switch (see the module): the same values."""
    if not f.is_a("SXFunction"):
        f = f.expand()
    ins = [f.sx_in(i) for i in range(f.n_in())]

    def apply(op: Instruction, args: list[ca.SX]) -> ca.SX:
        if op.name in _SWITCHED:
            return _SWITCHED[op.name](*args)
        return ca.SX.unary(op.op, args[0]) if len(args) == 1 else ca.SX.binary(op.op, *args)

    inputs = [[ca.vec(x)[j] for j in range(x.nnz())] for x in ins]
    outs = run_program(Program.of(f), inputs, lambda op: ca.SX(op.const), apply, ca.SX(0))
    res = []
    for j in range(f.n_out()):
        sp = f.sparsity_out(j)
        res.append(ca.SX(sp, ca.vertcat(*outs[j])) if outs[j] else ca.SX(sp))
    return ca.Function(f.name() + "_clarke", ins, res, f.name_in(), f.name_out())


def jacobian_function(f: ca.Function, wrt: Sequence[int], out: int = 0) -> ca.Function:
    """``(inputs of f) -> d out / d [inputs wrt]``, dense, column-major, from :func:`clarke_form`."""
    g = clarke_form(f)
    ins = [g.sx_in(i) for i in range(g.n_in())]
    y = g.call(ins)[out]
    x = ca.vertcat(*[ca.vec(ins[i]) for i in wrt])
    return ca.Function(f"{f.name()}_jac", ins, [ca.densify(ca.jacobian(y, x))], g.name_in(), ["jac"])


def switches(f: ca.Function) -> list[int]:
    """Indices of the instructions of ``f`` whose value jumps (:data:`JUMPS`)."""
    if not f.is_a("SXFunction"):
        f = f.expand()
    return [k for k in range(f.n_instructions()) if OP_NAMES.get(f.instruction_id(k), "?") in JUMPS]


def continuous_signs(f: ca.Function) -> set[int]:
    """The ``sign(x)`` instructions of ``f`` whose only use is a product with ``g`` where ``g`` is ``-m / (2 + m)``,
    ``m = expm1(-2 |x|)``: the shared tanh, 0 at x = 0, so the product is continuous across the jump."""
    if not f.is_a("SXFunction"):
        f = f.expand()
    n = f.n_instructions()
    ops = [OP_NAMES.get(f.instruction_id(k), "?") for k in range(n)]
    ins = [f.instruction_input(k) for k in range(n)]
    outs = [f.instruction_output(k) for k in range(n)]
    latest: dict[int, int] = {}
    prod: list[list[int]] = []
    for k in range(n):
        prod.append([] if ops[k] in ("input", "const") else [latest.get(s, -1) for s in ins[k]])
        if ops[k] != "output":
            latest[outs[k][0]] = k
    users: dict[int, list[int]] = {}
    for k in range(n):
        for p in prod[k]:
            users.setdefault(p, []).append(k)

    def src(k: int, j: int = 0) -> int:
        return prod[k][j] if len(prod[k]) > j else -1

    def is_fabs_of(k: int, x: int) -> bool:
        return k >= 0 and ops[k] == "fabs" and src(k) == x

    def is_m_of(k: int, x: int) -> bool:  # expm1(-2 |x|): expm1(c * fabs(x)) with c == -2 (either order)
        if k < 0 or ops[k] != "expm1" or src(k) < 0 or ops[src(k)] != "mul":
            return False
        a, b = src(src(k), 0), src(src(k), 1)
        for c, g in ((a, b), (b, a)):
            if c >= 0 and ops[c] == "const" and float(f.instruction_constant(c)) == -2.0 and is_fabs_of(g, x):
                return True
        return False

    def vanishes_at_zero(k: int, x: int) -> bool:  # (+-m) / (2 + m), m = expm1(-2|x|): 0 where x is
        if k < 0 or ops[k] != "div":
            return False
        num, den = src(k, 0), src(k, 1)
        m = src(num) if num >= 0 and ops[num] == "neg" else num
        if not is_m_of(m, x) or den < 0 or ops[den] != "add":
            return False
        return m in (src(den, 0), src(den, 1))

    good = set()
    for k in range(n):
        if ops[k] != "sign":
            continue
        x = src(k)
        uses = users.get(k, [])
        if uses and all(ops[u] == "mul" and any(vanishes_at_zero(o, x) for o in prod[u] if o != k) for u in uses):
            good.add(k)
    return good
