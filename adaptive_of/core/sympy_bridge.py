"""Convert CasADi SX to SymPy and back, and print SymPy in the spec's expression syntax."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from fractions import Fraction

import casadi as ca
import sympy as sp
from sympy.printing.str import StrPrinter

from .constants import exact, value_of
from .errors import VerificationError
from .expr import lncosh as lncosh_sx

_LN2 = math.log(2.0)


class lncosh(sp.Function):  # noqa: N801 - a SymPy function is named as it prints
    r"""SymPy's view of the stable :math:`\ln\cosh x` (report eq 4.41): even, derivative tanh.

    That the CasADi graph ``|x| + log1p(exp(-2|x|)) - ln 2`` equals :math:`\ln\cosh x`
    is proved once, on a plain symbol, by ``verify.lemma_lncosh``.
    """

    nargs = 1

    @classmethod
    def eval(cls, arg: sp.Expr) -> sp.Expr | None:  # SymPy protocol: None leaves lncosh(arg) as it is
        if arg.is_zero:
            return sp.S.Zero
        if arg.could_extract_minus_sign():
            return cls(-arg)
        return None

    def fdiff(self, argindex: int = 1) -> sp.Expr:
        return sp.tanh(self.args[0])

    def _latex(self, printer) -> str:  # noqa: ANN001 - SymPy protocol
        return rf"\ln\cosh\left({printer._print(self.args[0])}\right)"


_SYMBOLS: dict[str, sp.Symbol] = {}


def symbol(name: str) -> sp.Symbol:
    """The real SymPy symbol standing for a CasADi symbol of this name."""
    if name not in _SYMBOLS:
        _SYMBOLS[name] = sp.Symbol(name, real=True)
    return _SYMBOLS[name]


def constant(value: float) -> sp.Expr:
    """An exact rational for a double: the decimal CasADi would print (shortest round trip)."""
    if not math.isfinite(value):
        raise VerificationError(f"non-finite constant {value!r} in an expression")
    if float(value).is_integer():
        return sp.Integer(int(value))
    return sp.Rational(repr(float(value)))


_UNARY = {
    ca.OP_EXP: sp.exp,
    ca.OP_LOG: sp.log,
    ca.OP_SQRT: sp.sqrt,
    ca.OP_SIN: sp.sin,
    ca.OP_COS: sp.cos,
    ca.OP_TAN: sp.tan,
    ca.OP_SINH: sp.sinh,
    ca.OP_COSH: sp.cosh,
    ca.OP_TANH: sp.tanh,
    ca.OP_ERF: sp.erf,
    ca.OP_ATAN: sp.atan,
    ca.OP_ASINH: sp.asinh,
    ca.OP_FABS: sp.Abs,
    ca.OP_SIGN: sp.sign,
    ca.OP_NEG: lambda x: -x,
    ca.OP_SQ: lambda x: x**2,
    ca.OP_TWICE: lambda x: 2 * x,
    ca.OP_INV: lambda x: 1 / x,
    ca.OP_LOG1P: lambda x: sp.log(1 + x),
    ca.OP_EXPM1: lambda x: sp.exp(x) - 1,
    ca.OP_ASSIGN: lambda x: x,
    ca.OP_NOT: lambda x: sp.Piecewise((1, sp.Eq(x, 0)), (0, True)),
}
_BINARY = {
    ca.OP_ADD: lambda x, y: x + y,
    ca.OP_SUB: lambda x, y: x - y,
    ca.OP_MUL: lambda x, y: x * y,
    ca.OP_DIV: lambda x, y: x / y,
    ca.OP_POW: lambda x, y: x**y,
    ca.OP_CONSTPOW: lambda x, y: x**y,
    # saturation and the flush of tiny states (the discrete step only; never in a proof)
    ca.OP_FMIN: sp.Min,
    ca.OP_FMAX: sp.Max,
    ca.OP_LT: lambda x, y: sp.Piecewise((1, x < y), (0, True)),
    ca.OP_LE: lambda x, y: sp.Piecewise((1, x <= y), (0, True)),
    ca.OP_IF_ELSE_ZERO: lambda c, x: sp.Piecewise((x, sp.Ne(c, 0)), (0, True)),
}


def to_sympy(exprs: Sequence[ca.SX] | ca.SX) -> list[sp.Expr]:
    """Convert SX expressions to SymPy, element by element (column-major), sharing work.

    The overflow-free ln cosh graph built by :func:`adaptive_of.expr.lncosh` is
    recognised instruction by instruction and becomes :class:`lncosh`. An exact-constant
    symbol (:mod:`adaptive_of.constants`) becomes its exact value.
    """
    if isinstance(exprs, ca.SX):
        exprs = [exprs]
    flat = [e[i] for e in exprs for i in range(e.numel())]
    if not flat:
        return []
    inputs = ca.symvar(ca.vertcat(*flat))
    fun = ca.Function("bridge", inputs, flat)
    work: dict[int, sp.Expr] = {}
    tags: dict[int, tuple[str, sp.Expr] | None] = {}
    consts: dict[int, float] = {}
    out: list[sp.Expr | None] = [None] * len(flat)
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        ins = fun.instruction_input(k)
        outs = fun.instruction_output(k)
        if op == ca.OP_INPUT:
            slot = outs[0]
            name = inputs[ins[0]].name()
            known = value_of(name)
            work[slot] = symbol(name) if known is None else known
            tags[slot] = None
            consts.pop(slot, None)
            continue
        if op == ca.OP_OUTPUT:
            out[outs[0]] = work[ins[0]]
            continue
        slot = outs[0]
        tag = None
        if op == ca.OP_CONST:
            value = float(fun.instruction_constant(k))
            work[slot] = constant(value)
            tags[slot] = None
            consts[slot] = value
            continue
        if op in _UNARY:
            a = ins[0]
            value = _UNARY[op](work[a])
            ta = tags.get(a)
            if op == ca.OP_FABS:
                tag = ("abs", work[a])
            elif op == ca.OP_EXP and ta and ta[0] == "m2abs":
                tag = ("exp", ta[1])
            elif op == ca.OP_LOG1P and ta and ta[0] == "exp":
                tag = ("log1p", ta[1])
        elif op in _BINARY:
            a, b = ins[0], ins[1]
            value = _BINARY[op](work[a], work[b])
            ta, tb = tags.get(a), tags.get(b)
            if op == ca.OP_MUL:
                if consts.get(a) == -2.0 and tb and tb[0] == "abs":
                    tag = ("m2abs", tb[1])
                elif consts.get(b) == -2.0 and ta and ta[0] == "abs":
                    tag = ("m2abs", ta[1])
            elif op == ca.OP_ADD and ta and tb:
                kinds = {ta[0], tb[0]}
                if kinds == {"abs", "log1p"} and ta[1] == tb[1]:
                    tag = ("sum", ta[1])
            elif op == ca.OP_SUB and ta and ta[0] == "sum" and consts.get(b) == _LN2:
                value = lncosh(ta[1])
        else:
            raise VerificationError(f"the verifier does not handle CasADi operation {op} in an expression")
        work[slot] = value
        tags[slot] = tag
        consts.pop(slot, None)
    # an entry CasADi knows to be structurally zero has no instruction: it is 0
    return [sp.S.Zero if v is None else sp.sympify(v) for v in out]


def to_sympy1(expr: ca.SX) -> sp.Expr:
    """Convert a scalar SX expression."""
    return to_sympy([expr])[0]


_SP_FUNCS = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.tanh: ca.tanh,
    sp.erf: ca.erf,
    sp.atan: ca.atan,
    sp.asinh: ca.asinh,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
    lncosh: lncosh_sx,
}


def _number(e: sp.Expr) -> ca.SX:
    """An exact number as SX: a plain constant where a double holds it, else an exact-constant symbol."""
    if e.is_Float:
        return ca.SX(float(e))
    try:
        return exact(e)
    except ValueError as exc:
        raise VerificationError(f"cannot write the constant {e} in CasADi: {exc}") from None


def to_casadi(expr: sp.Expr, table: Mapping[str, ca.SX]) -> ca.SX:
    """Convert a SymPy expression back to SX, looking symbols up by name in ``table``.

    Numbers stay exact (:func:`adaptive_of.constants.exact`): the constant factor of a
    product and the constant term of a sum, such as ``sqrt(pi)/2``, each become one constant.
    """
    cache: dict[sp.Expr, ca.SX] = {}

    def conv(e: sp.Expr) -> ca.SX:
        if e in cache:
            return cache[e]
        if e.is_Symbol:
            if e.name not in table:
                raise VerificationError(f"symbol {e.name!r} has no CasADi counterpart")
            r = table[e.name]
        elif e.is_number:
            r = _number(e)
        elif e.is_Add or e.is_Mul:
            nums = [a for a in e.args if a.is_number]
            rest = [a for a in e.args if not a.is_number]
            if e.is_Add:
                r = _number(sp.Add(*nums)) if nums else ca.SX(0)
                for a in rest:
                    r = r + conv(a)
            else:
                r = _number(sp.Mul(*nums)) if nums else ca.SX(1)
                for a in rest:
                    r = r * conv(a)
        elif e.is_Pow:
            base, ex = e.args
            if ex.is_Integer:
                r = conv(base) ** int(ex)
            elif ex == sp.Rational(1, 2):
                r = ca.sqrt(conv(base))
            else:
                r = conv(base) ** conv(ex)
        elif e.func in _SP_FUNCS:
            r = _SP_FUNCS[e.func](conv(e.args[0]))
        else:
            raise VerificationError(f"cannot convert {e.func.__name__} back to CasADi in {e}")
        cache[e] = r
        return r

    return conv(sp.sympify(expr))


# SymPy function names that the expression syntax spells the same way.
_SPELLED = ("sin", "cos", "tan", "exp", "log", "tanh", "sinh", "cosh", "lncosh", "sqrt", "erf", "atan", "asinh")


class _SpecPrinter(StrPrinter):
    """Print SymPy in the spec's expression syntax so that the text parses back."""

    def _print_Abs(self, expr: sp.Abs) -> str:
        return f"abs({self._print(expr.args[0])})"

    def _print_Rational(self, expr: sp.Rational) -> str:
        q = int(expr.q)
        k = 0
        while q % 10 == 0 or q % 2 == 0 or q % 5 == 0:
            if q % 10 == 0:
                q //= 10
            elif q % 2 == 0:
                q //= 2
            else:
                q //= 5
            k += 1
        if q == 1 and k <= 20:
            text = str(float(Fraction(int(expr.p), int(expr.q))))
            if Fraction(text) == Fraction(int(expr.p), int(expr.q)):
                return text
        return f"{expr.p}/{expr.q}"

    def _print_Exp1(self, expr: sp.Expr) -> str:
        return "exp(1)"

    def _print_NumberSymbol(self, expr: sp.Expr) -> str:
        if expr == sp.pi:
            return "pi"
        raise VerificationError(f"constant {expr} has no spelling in the spec syntax")

    def _print_Float(self, expr: sp.Float) -> str:
        return repr(float(expr))

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return expr.name

    def _print_Function(self, expr: sp.Function) -> str:
        name = expr.func.__name__
        if name not in _SPELLED:
            raise VerificationError(f"function {name!r} has no spelling in the spec syntax")
        return f"{name}({self._print(expr.args[0])})"


def to_text(expr: sp.Expr) -> str:
    """The spec-syntax text of a SymPy expression (parses back to the same value)."""
    return _SpecPrinter({"order": "none"}).doprint(expr)


_LATEX_BASES = {
    "alpha": r"\alpha",
    "eta": r"\eta",
    "lambda": r"\lambda",
    "nu": r"\nu",
    "gamma": r"\gamma",
    "beta": r"\beta",
    "theta": r"\theta",
    "phi": r"\phi",
}


def latex_name(name: str) -> str:
    """LaTeX for one symbol name such as ``theta_hat_1``, ``x1[2]``, ``zdot`` or ``Uf_1[3]``."""
    m = re.fullmatch(r"(.+)\[(\d+)\]", name)
    index = None
    if m:
        name, index = m.group(1), m.group(2)
    special = {
        "zdot": r"\dot z",
        "ydot": r"\dot y",
        "sbar": r"\bar s",
        "xhat2": r"\hat x_2",
        "kp": "k_p",
        "kz": "k_z",
        "uf": "u_f",
        "Omega": r"\Omega",
        "omega_n": r"\omega_n",
        "zeta": r"\zeta",
    }
    subs: list[str] = []
    if name in special:
        body = special[name]
    else:
        parts = name.split("_")
        dot = parts[-1] == "dot"
        if dot:
            parts = parts[:-1]
        hat = "hat" in parts
        tilde = "tilde" in parts
        parts = [p for p in parts if p not in ("hat", "tilde")]
        base, subs = parts[0], parts[1:]
        mm = re.fullmatch(r"([A-Za-z]+?)(\d+)", base)
        if mm and base not in _LATEX_BASES:
            base, subs = mm.group(1), [mm.group(2), *subs]
        if base == "Uf":
            body = "U_f"
        elif base == "W" and hat:
            body, hat = r"\hat W_f", False
        elif base == "W" and tilde:
            body, tilde = r"\tilde W_f", False
        else:
            body = _LATEX_BASES.get(base, base)
        if hat:
            body = rf"\hat{{{body}}}"
        if tilde:
            body = rf"\tilde{{{body}}}"
        if dot:
            body = rf"\dot{{{body}}}"
    subs = [_LATEX_BASES.get(x, x) for x in subs]
    if index is not None:
        subs.append(index)
    if subs:
        body = rf"{{{body}}}_{{{','.join(subs)}}}"
    return body


def to_latex(expr: sp.Expr) -> str:
    """LaTeX of a SymPy expression with the design's symbol names typeset."""
    names = {s: latex_name(s.name) for s in expr.free_symbols if isinstance(s, sp.Symbol)}
    return sp.latex(expr, symbol_names=names)
