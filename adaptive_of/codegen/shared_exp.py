"""One exp(-2|x|) for tanh(x) and ln cosh(x) of the same argument in the generated law (one transcendental fewer).

ln cosh x is built as ``|x| + log1p(exp(-2|x|)) - ln 2`` (overflow-free). Where the law also
takes ``tanh`` of the same x, both are written with one ``m = expm1(-2|x|)``:
``exp(-2|x|) = m + 1`` and ``tanh x = sign(x) * (-m / (2 + m))`` (exact identities; the
rounding differs from libm's by a few ulp). So that equal values still give equal results (a
dead zone's ``beta(y) - beta(edge)`` is exactly 0 inside), a law with one such pair has every
tanh and every ln cosh written this way, paired or not. The rewritten Function is what the C is
generated from and what the Python twin evaluates, so the two stay bit-exact.
"""

from __future__ import annotations

import casadi as ca


def _producers(f: ca.Function) -> list[list[int]]:
    """For each instruction, the instructions that produced its inputs (-1 for a function input's slot)."""
    latest: dict[int, int] = {}
    out = []
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        out.append([] if op in (ca.OP_INPUT, ca.OP_CONST) else [latest.get(s, -1) for s in ins])
        if op != ca.OP_OUTPUT:
            latest[f.instruction_output(k)[0]] = k
    return out


def _exp_arg(f: ca.Function, prod: list[list[int]], k: int) -> int | None:
    """The instruction producing x when instruction k is ``exp(-2 * |x|)``, else None."""
    if f.instruction_id(k) != ca.OP_EXP or not prod[k] or prod[k][0] < 0:
        return None
    mul = prod[k][0]
    if f.instruction_id(mul) != ca.OP_MUL:
        return None
    a, b = prod[mul]
    for c, g in ((a, b), (b, a)):
        if (c >= 0 and g >= 0 and f.instruction_id(c) == ca.OP_CONST and f.instruction_constant(c) == -2.0
                and f.instruction_id(g) == ca.OP_FABS and prod[g][0] >= 0):  # fmt: skip
            return prod[g][0]
    return None


def shared_pairs(f: ca.Function) -> set[int]:
    """Instructions producing an x of which ``f`` takes both ``exp(-2|x|)`` (in ln cosh) and ``tanh(x)``."""
    prod = _producers(f)
    exp_of = {a for k in range(f.n_instructions()) if (a := _exp_arg(f, prod, k)) is not None}
    tanh_of = {prod[k][0] for k in range(f.n_instructions()) if f.instruction_id(k) == ca.OP_TANH}
    return exp_of & tanh_of


def share_exp(fun: ca.Function) -> ca.Function:
    """``fun`` (an SX Function) with tanh and ln cosh of the same argument sharing one expm1.

    The outputs' common subexpressions are merged first (:func:`casadi.cse`, the same values),
    so that equal arguments built twice are one node. With a pair, every tanh and every
    ``exp(-2|x|)`` is rewritten (see the module); a Function without a pair is returned as it was.
    """
    ins = [fun.sx_in(i) for i in range(fun.n_in())]
    f = ca.Function(fun.name(), ins, ca.cse(fun.call(ins)), fun.name_in(), fun.name_out())
    shared = shared_pairs(f)
    if not shared:
        return fun
    prod = _producers(f)
    w: dict[int, ca.SX] = {}
    node: dict[int, ca.SX] = {}  # by the instruction that produced it
    em: dict[int, ca.SX] = {}
    outs = [[ca.SX(0)] * f.nnz_out(i) for i in range(f.n_out())]

    def expm1_of(a: int) -> ca.SX:
        if a not in em:
            em[a] = ca.expm1(-2.0 * ca.fabs(node[a]))
        return em[a]

    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        i = f.instruction_input(k)
        o = f.instruction_output(k)
        if op == ca.OP_INPUT:
            val = ca.SX(ins[i[0]].nz[i[1]])
        elif op == ca.OP_CONST:
            val = ca.SX(f.instruction_constant(k))
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[i[0]]
            continue
        else:
            args = [w[s] for s in i]
            a = _exp_arg(f, prod, k)
            if op == ca.OP_TANH and prod[k][0] >= 0:
                m = expm1_of(prod[k][0])
                val = ca.sign(args[0]) * (-m / (2.0 + m))
            elif a is not None:
                val = expm1_of(a) + 1.0
            elif len(args) == 1:
                val = ca.SX.unary(op, args[0])
            else:
                val = ca.SX.binary(op, args[0], args[1])
        w[o[0]] = val
        node[k] = val
    res = [ca.SX(f.sparsity_out(j), ca.vertcat(*outs[j]) if outs[j] else ca.SX(0, 1)) for j in range(f.n_out())]
    return ca.Function(fun.name(), ins, ca.cse(res), fun.name_in(), fun.name_out())
