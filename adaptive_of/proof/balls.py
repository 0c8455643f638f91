"""High-precision evaluation in Arb balls (python-flint): SymPy expressions compiled once, a Program walked.

:func:`compile_sympy` turns expressions into one straight-line Python function over
``flint.arb`` (common subexpressions shared, exact rationals and pi as balls of the working
precision), for references many thousands of points long. :func:`walk` evaluates a
:class:`~adaptive_of.proof.program.Program` with chosen constants (the exact numbers its
literals stand for), to compare a generated step with its law far below any rounding.
Every result is a rigorous ball: its midpoint is the value to far more digits than a double has.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import sympy as sp

from ..core import lncosh

if TYPE_CHECKING:  # annotations only: flint is imported when a ball is made
    import flint
from .program import OPERATORS, Instruction, Program, run_program

#: Working precision in bits (a double has 53): errors of 1e-30 relative are resolved.
PRECISION = 160


def _flint():  # noqa: ANN202 - the module, imported when first needed
    import flint

    return flint


def _sgn(x):  # noqa: ANN001, ANN202 - an arb
    if x > 0:
        return x.__class__(1)
    if x < 0:
        return x.__class__(-1)
    return x * 0  # 0 (or a ball holding 0: the sign is then unknown, and so is this product)


def _lncosh(x):  # noqa: ANN001, ANN202
    a = abs(x)
    return a + (-2 * a).exp().log1p() - x.__class__(2).log()


def _min(a, b):  # noqa: ANN001, ANN202
    return a if a < b else b if b < a else (a + b) / 2 if a == b else a.union(b)


def _max(a, b):  # noqa: ANN001, ANN202
    return a if a > b else b if b > a else (a + b) / 2 if a == b else a.union(b)


_FUNCS = {
    "tanh": "tanh",
    "sinh": "sinh",
    "cosh": "cosh",
    "exp": "exp",
    "log": "log",
    "sin": "sin",
    "cos": "cos",
    "tan": "tan",
    "atan": "atan",
    "asinh": "asinh",
    "sqrt": "sqrt",
}


class _Printer(sp.printing.str.StrPrinter):
    """Python source over arb: every number an arb of the working precision."""

    def __init__(self, consts: dict[str, object]) -> None:
        super().__init__()
        self.consts = consts

    def _num(self, e: sp.Expr) -> str:
        key = f"c{len(self.consts)}"
        for k, v in self.consts.items():
            if v == e:
                return k
        self.consts[key] = e
        return key

    def _print_Integer(self, e: sp.Integer) -> str:
        return self._num(e)

    def _print_Rational(self, e: sp.Rational) -> str:
        return self._num(e)

    def _print_Pi(self, e: sp.Expr) -> str:
        return self._num(e)

    def _print_Float(self, e: sp.Float) -> str:
        raise ValueError(f"a float {e} in an exact expression")

    def _print_Symbol(self, e: sp.Symbol) -> str:
        return f"s_{abs(hash(e.name))}"

    def _print_Pow(self, e: sp.Pow) -> str:
        b, x = e.args
        if x.is_Integer:
            return f"({self._print(b)})**{int(x)}"
        if x == sp.Rational(1, 2):
            return f"({self._print(b)}).sqrt()"
        return f"(({self._print(x)}) * ({self._print(b)}).log()).exp()"

    def _print_Add(self, e: sp.Add) -> str:
        return "(" + " + ".join(self._print(a) for a in e.args) + ")"

    def _print_Mul(self, e: sp.Mul) -> str:
        return "(" + " * ".join(self._print(a) for a in e.args) + ")"

    def _print_Abs(self, e: sp.Abs) -> str:
        return f"abs({self._print(e.args[0])})"

    def _print_sign(self, e: sp.Expr) -> str:
        return f"_sgn({self._print(e.args[0])})"

    def _print_Min(self, e: sp.Expr) -> str:
        out = self._print(e.args[0])
        for a in e.args[1:]:
            out = f"_min({out}, {self._print(a)})"
        return out

    def _print_Max(self, e: sp.Expr) -> str:
        out = self._print(e.args[0])
        for a in e.args[1:]:
            out = f"_max({out}, {self._print(a)})"
        return out

    def _print_Function(self, e: sp.Expr) -> str:
        name = type(e).__name__
        if isinstance(e, lncosh):
            return f"_lncosh({self._print(e.args[0])})"
        if name not in _FUNCS:
            raise ValueError(f"no Arb evaluation of {name}")
        return f"({self._print(e.args[0])}).{_FUNCS[name]}()"


def compile_sympy(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]) -> Callable[..., list]:
    """A Python function ``f(*arbs) -> [arb, ...]`` evaluating ``exprs`` in Arb at :data:`PRECISION` bits.

    The caller passes ``flint.arb`` values (exact doubles, or exact sums such as ``x - c``); the
    working precision is set for the call and restored after it.
    """
    flint = _flint()
    reps, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols("t_"))
    consts: dict[str, object] = {}
    pr = _Printer(consts)
    lines = [f"def _f({', '.join(pr._print(a) for a in args)}):"]
    for s, e in reps:
        lines.append(f"    {pr._print(s)} = {pr._print(e)}")
    lines.append("    return [" + ", ".join(pr._print(e) for e in reduced) + "]")
    source = "\n".join(lines)
    namespace: dict[str, object] = {"_sgn": _sgn, "_lncosh": _lncosh, "_min": _min, "_max": _max}
    old = flint.ctx.prec
    flint.ctx.prec = PRECISION
    try:
        for k, v in consts.items():
            namespace[k] = to_arb(v)
    finally:
        flint.ctx.prec = old
    exec(compile(source, "<adaptive_of.proof.balls>", "exec"), namespace)  # our own generated source
    inner = namespace["_f"]

    def f(*values):  # noqa: ANN002, ANN202
        old = flint.ctx.prec
        flint.ctx.prec = PRECISION
        try:
            return inner(*values)
        finally:
            flint.ctx.prec = old

    return f


def to_arb(value: sp.Expr | float | int) -> flint.arb:
    """An exact SymPy number (rational, pi, log 2, products of them) or a double as an arb ball."""
    flint = _flint()
    if isinstance(value, (int, float)):
        return flint.arb(value)
    value = sp.sympify(value)
    if value.is_Rational:
        return flint.arb(int(value.p)) / int(value.q)
    if value == sp.pi:
        return flint.arb.pi()
    if isinstance(value, sp.log) and value.args[0].is_Rational:
        return to_arb(value.args[0]).log()
    if value.is_Mul:
        out = flint.arb(1)
        for a in value.args:
            out = out * to_arb(a)
        return out
    if value.is_Pow and value.args[1].is_Integer:
        return to_arb(value.args[0]) ** int(value.args[1])
    raise ValueError(f"no Arb ball for the number {value}")


_WALK = {
    **OPERATORS,
    "fmin": _min,
    "fmax": _max,
    "sq": lambda a: a * a,
    "fabs": abs,
    "sign": _sgn,
    "expm1": lambda a: a.expm1() if hasattr(a, "expm1") else a.exp() - 1,
    "log1p": lambda a: a.log1p(),
    "constpow": lambda a, b: a ** int(b.mid()),
}


def walk(program: Program, inputs: Sequence[Sequence], constants: Mapping[int, object] | None = None) -> list[list]:
    """The program's outputs in Arb at :data:`PRECISION` bits: inputs as arbs, ``constants`` by instruction index.

    A ``const`` instruction not in ``constants`` takes its double. Returns one list per output.
    """
    flint = _flint()
    constants = constants or {}

    def constant(ins: Instruction) -> flint.arb:
        c = constants.get(ins.index)
        return flint.arb(ins.const) if c is None else c

    def apply(ins: Instruction, args: list) -> flint.arb:
        fun = _WALK.get(ins.name)
        return fun(*args) if fun is not None else getattr(args[0], _FUNCS[ins.name])()

    old = flint.ctx.prec
    flint.ctx.prec = PRECISION
    try:
        return run_program(program, inputs, constant, apply, flint.arb(0))
    finally:
        flint.ctx.prec = old


def _truth(cond: sp.Basic) -> sp.Expr:
    return sp.Piecewise((sp.Integer(1), cond), (sp.Integer(0), True))


_SYMPY = {
    **OPERATORS,
    "fmin": sp.Min,
    "fmax": sp.Max,
    "sq": lambda a: a**2,
    "fabs": sp.Abs,
    "sign": sp.sign,
    "exp": sp.exp,
    "expm1": lambda a: sp.exp(a) - 1,
    "log": sp.log,
    "log1p": lambda a: sp.log(1 + a),
    "sqrt": sp.sqrt,
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "tanh": sp.tanh,
    "atan": sp.atan,
    "asinh": sp.asinh,
    "sinh": sp.sinh,
    "cosh": sp.cosh,
    "constpow": lambda a, b: a ** sp.Integer(int(b)),
    "le": lambda a, b: _truth(sp.Le(a, b)),
    "lt": lambda a, b: _truth(sp.Lt(a, b)),
    "eq": lambda a, b: _truth(sp.Eq(a, b)),
    "ne": lambda a, b: _truth(sp.Ne(a, b)),
    "not": lambda a: _truth(sp.Eq(a, 0)),
    "and": lambda a, b: _truth(sp.And(sp.Ne(a, 0), sp.Ne(b, 0))),
    "or": lambda a, b: _truth(sp.Or(sp.Ne(a, 0), sp.Ne(b, 0))),
    "if_else_zero": lambda c, x: sp.Piecewise((x, sp.Ne(c, 0)), (sp.Integer(0), True)),
}


def program_sympy(program: Program, inputs: Sequence[Sequence[sp.Expr]], constants: Mapping[int, sp.Expr]
                  ) -> list[list[sp.Expr]]:  # fmt: skip
    """The program's outputs as exact SymPy expressions: inputs as given, each ``const`` as ``constants[index]``.

    A ``const`` not in ``constants`` is its double read exactly (a binary rational). The expressions
    are the graph's own operations, unsimplified: what the C computes in real arithmetic with those
    literals. Returns one list per output.
    """

    def constant(ins: Instruction) -> sp.Expr:
        c = constants.get(ins.index)
        return sp.Rational(ins.const) if c is None else c

    return run_program(program, inputs, constant, lambda ins, args: _SYMPY[ins.name](*args), sp.Integer(0))


__all__ = ["PRECISION", "compile_sympy", "program_sympy", "to_arb", "walk"]
