"""The safe expression language of spec files: tokenizer, parser and CasADi builder.

Grammar (precedence from low to high)::

    expr    := term (('+' | '-') term)*
    term    := unary (('*' | '/') unary)*
    unary   := ('-' | '+') unary | power
    power   := postfix ('**' unary)?          # right associative, -x**2 == -(x**2)
    postfix := primary ('[' INTEGER ']')?     # 1-based indexing of vector signals
    primary := NUMBER | 'pi' | NAME | NAME '(' expr ')' | '(' expr ')'

Strings are tokenized and parsed here; nothing ever reaches ``eval``, ``exec`` or
``sympify``. Numbers are exact: the literal ``0.3`` is the rational 3/10, and a constant
subexpression such as ``1/3`` or ``sqrt(pi)`` is folded exactly and enters CasADi through
:func:`adaptive_of.constants.exact` (rounded to a double only where numbers are written).

An expression is bounded before anything is built from it: at most :data:`MAX_TOKENS`
tokens, nesting depth :data:`MAX_DEPTH`, integer exponents up to :data:`MAX_EXPONENT` and
an estimated :data:`MAX_TERMS` terms after expansion.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import casadi as ca
import sympy as sp

from .constants import exact, numeric, value_of
from .errors import ExprError

FUNCTIONS = (
    "sin",
    "cos",
    "tan",
    "exp",
    "log",
    "sqrt",
    "tanh",
    "sinh",
    "cosh",
    "abs",
    "lncosh",
    "erf",
    "atan",
    "asinh",
)
#: Named constants of the syntax (exact).
CONSTANTS = {"pi": sp.pi}

#: At most this many tokens in one expression.
MAX_TOKENS = 2000
#: At most this deep a nesting of parentheses, function calls, signs and powers.
MAX_DEPTH = 100
#: Integer exponents (written or folded) are at most this in absolute value.
MAX_EXPONENT = 1000
#: At most this many terms after expansion, estimated on the syntax tree before anything expands.
MAX_TERMS = 5000
#: A numeric literal has at most this many characters and a decimal exponent of at most this size.
MAX_LITERAL_CHARS = 100
MAX_LITERAL_EXPONENT = 400
#: A folded exact constant has at most this many bits in its numerator and denominator.
MAX_CONSTANT_BITS = 20000

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/()\[\]]))"
)


@dataclass(frozen=True, eq=False)
class Num:
    """A numeric literal: its exact value (``0.3`` is 3/10) and its text."""

    value: Fraction
    text: str = ""


@dataclass(frozen=True, eq=False)
class Const:
    """A named constant of the syntax, such as ``pi``."""

    name: str


@dataclass(frozen=True, eq=False)
class Name:
    name: str
    index: int | None = None  # 1-based, as written


@dataclass(frozen=True, eq=False)
class Call:
    func: str
    arg: Node


@dataclass(frozen=True, eq=False)
class BinOp:
    op: str
    left: Node
    right: Node


@dataclass(frozen=True, eq=False)
class Neg:
    operand: Node


# eq=False everywhere: the default __eq__/__repr__ would recurse as deep as the tree.
Node = Num | Const | Name | Call | BinOp | Neg


def _children(node: Node) -> tuple[Node, ...]:
    if isinstance(node, BinOp):
        return (node.left, node.right)
    if isinstance(node, Call):
        return (node.arg,)
    if isinstance(node, Neg):
        return (node.operand,)
    return ()


def postorder(root: Node) -> list[Node]:
    """Every node, children before parents, without Python recursion (sums are deep left chains)."""
    out: list[Node] = []
    stack: list[tuple[Node, bool]] = [(root, False)]
    while stack:
        node, seen = stack.pop()
        if seen:
            out.append(node)
            continue
        stack.append((node, True))
        stack.extend((c, False) for c in reversed(_children(node)))
    return out


def _literal(text: str, expr_text: str) -> Fraction:
    if len(text) > MAX_LITERAL_CHARS:
        raise ExprError(f"number {text[:20]}... is longer than {MAX_LITERAL_CHARS} characters in {expr_text[:80]!r}")
    if not math.isfinite(float(text)):
        raise ExprError(f"non-finite number {text!r} in {expr_text!r}")
    m = re.search(r"[eE]([+-]?\d+)$", text)
    if m and abs(int(m.group(1))) > MAX_LITERAL_EXPONENT:
        raise ExprError(f"exponent of {text!r} is beyond +-{MAX_LITERAL_EXPONENT} (MAX_LITERAL_EXPONENT)")
    return Fraction(text)  # exact: "0.3" is 3/10, "1e-3" is 1/1000


def _tokenize(text: str) -> list[tuple[str, str, int]]:
    tokens = []
    pos = 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            bad = text[pos:].lstrip()[:1]
            col = len(text) - len(text[pos:].lstrip())
            hint = " (use ** for powers)" if bad == "^" else ""
            raise ExprError(f"unexpected character {bad!r} at column {col + 1} in {text[:200]!r}{hint}")
        kind = m.lastgroup
        tokens.append((kind, m.group(kind), m.start(kind)))
        if len(tokens) > MAX_TOKENS:
            raise ExprError(f"expression has more than {MAX_TOKENS} tokens (limit MAX_TOKENS): {text[:60]!r}...")
        pos = m.end()
    tokens.append(("end", "", len(text)))
    return tokens


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0
        self.depth = 0

    def peek(self) -> tuple[str, str, int]:
        return self.tokens[self.i]

    def take(self) -> tuple[str, str, int]:
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def fail(self, what: str) -> ExprError:
        kind, val, pos = self.peek()
        found = "end of expression" if kind == "end" else repr(val)
        return ExprError(f"{what}, found {found} at column {pos + 1} in {self.text[:200]!r}")

    def deeper(self) -> None:
        # Bounds the recursion of the descent (a few Python frames per level) and of every later walk.
        self.depth += 1
        if self.depth > MAX_DEPTH:
            pos = self.peek()[2]
            raise ExprError(f"expression nests deeper than {MAX_DEPTH} levels (limit MAX_DEPTH) at column {pos + 1}")

    def expect(self, op: str) -> None:
        kind, val, _ = self.peek()
        if kind != "op" or val != op:
            raise self.fail(f"expected {op!r}")
        self.take()

    def parse(self) -> Node:
        if self.peek()[0] == "end":
            raise ExprError("empty expression")
        node = self.expr()
        if self.peek()[0] != "end":
            raise self.fail("expected an operator")
        return node

    def expr(self) -> Node:
        node = self.term()
        while self.peek()[0] == "op" and self.peek()[1] in "+-":
            op = self.take()[1]
            node = BinOp(op, node, self.term())
        return node

    def term(self) -> Node:
        node = self.unary()
        while self.peek()[0] == "op" and self.peek()[1] in ("*", "/"):
            op = self.take()[1]
            node = BinOp(op, node, self.unary())
        return node

    def unary(self) -> Node:
        kind, val, _ = self.peek()
        if kind == "op" and val in "+-":
            self.take()
            self.deeper()
            operand = self.unary()
            self.depth -= 1
            return Neg(operand) if val == "-" else operand
        return self.power()

    def power(self) -> Node:
        base = self.postfix()
        if self.peek()[0] == "op" and self.peek()[1] == "**":
            self.take()
            self.deeper()
            node = BinOp("**", base, self.unary())
            self.depth -= 1
            return node
        return base

    def postfix(self) -> Node:
        node = self.primary()
        if self.peek()[0] == "op" and self.peek()[1] == "[":
            if not isinstance(node, Name) or node.index is not None:
                raise self.fail("only a signal name can be indexed")
            self.take()
            kind, val, _ = self.peek()
            if kind != "num" or not re.fullmatch(r"\d{1,9}", val) or int(val) < 1:
                raise self.fail("expected a whole index from 1")
            self.take()
            self.expect("]")
            node = Name(node.name, int(val))
        return node

    def primary(self) -> Node:
        kind, val, _ = self.peek()
        if kind == "num":
            self.take()
            return Num(_literal(val, self.text), val)
        if kind == "name":
            self.take()
            if self.peek()[0] == "op" and self.peek()[1] == "(":
                if val not in FUNCTIONS:
                    raise ExprError(f"unknown function {val!r} in {self.text[:200]!r}; allowed: {', '.join(FUNCTIONS)}")
                self.take()
                self.deeper()
                arg = self.expr()
                self.depth -= 1
                self.expect(")")
                return Call(val, arg)
            if val in CONSTANTS:
                return Const(val)
            return Name(val)
        if kind == "op" and val == "(":
            self.take()
            self.deeper()
            node = self.expr()
            self.depth -= 1
            self.expect(")")
            return node
        raise self.fail("expected a number, a name or '('")


def _big(q: Fraction) -> bool:
    return max(abs(q.numerator).bit_length(), q.denominator.bit_length()) > MAX_CONSTANT_BITS


def check_limits(root: Node, text: str = "") -> None:
    """Refuse an expression whose expansion or constants would be too large, before building anything.

    Integer exponents (as written or as folded from a rational constant) are at most
    :data:`MAX_EXPONENT`; the number of terms after full expansion, estimated bottom-up (a
    sum adds, a product multiplies, a power n of a k-term sum gives the multinomial count
    C(n + k - 1, k - 1)), is at most :data:`MAX_TERMS` at every node.

    Raises
    ------
    ExprError
        Naming the limit.
    """
    terms: dict[int, int] = {}
    const: dict[int, Fraction | None] = {}
    where = f" in {text[:80]!r}" if text else ""
    for node in postorder(root):
        k = id(node)
        c: Fraction | None = None
        t = 1
        if isinstance(node, Num):
            c = node.value
        elif isinstance(node, Neg):
            t = terms[id(node.operand)]
            inner = const[id(node.operand)]
            c = None if inner is None else -inner
        elif isinstance(node, BinOp):
            tl, tr = terms[id(node.left)], terms[id(node.right)]
            cl, cr = const[id(node.left)], const[id(node.right)]
            if node.op in "+-":
                t = tl + tr
                if cl is not None and cr is not None:
                    c = cl + cr if node.op == "+" else cl - cr
            elif node.op == "*":
                t = tl * tr
                if cl is not None and cr is not None:
                    c = cl * cr
            elif node.op == "/":
                t = tl  # the denominator expands on its own (checked as its own node)
                if cl is not None and cr is not None and cr != 0:
                    c = cl / cr
            else:  # '**'
                if cr is not None and cr.denominator == 1:
                    n = abs(cr.numerator)
                    if n > MAX_EXPONENT:
                        raise ExprError(
                            f"exponent {cr.numerator} is beyond +-{MAX_EXPONENT} (limit MAX_EXPONENT){where}"
                        )
                    expanded = math.comb(n + tl - 1, tl - 1) if n and tl > 1 else 1
                    if expanded > MAX_TERMS:
                        raise ExprError(
                            f"expression expands to about {expanded} terms, "
                            f"more than {MAX_TERMS} (limit MAX_TERMS){where}"
                        )
                    t = expanded if cr >= 0 else 1
                    if cl is not None and not (cl == 0 and cr < 0):
                        bits = max(abs(cl.numerator).bit_length(), cl.denominator.bit_length()) * n
                        if bits > MAX_CONSTANT_BITS:
                            raise ExprError(f"constant power too large (over {MAX_CONSTANT_BITS} bits){where}")
                        c = cl**cr
        if t > MAX_TERMS:
            raise ExprError(f"expression expands to about {t} terms, more than {MAX_TERMS} (limit MAX_TERMS){where}")
        if c is not None and _big(c):
            raise ExprError(f"constant too large (over {MAX_CONSTANT_BITS} bits){where}")
        terms[k], const[k] = t, c


def parse(text: str) -> Node:
    """Parse an expression string into an AST and check its size limits.

    Raises
    ------
    ExprError
        On any syntax error, unknown function, non-finite literal, or an expression beyond
        :data:`MAX_TOKENS`, :data:`MAX_DEPTH`, :data:`MAX_EXPONENT` or :data:`MAX_TERMS`.
    """
    if not isinstance(text, str):
        raise ExprError(f"expected an expression string, got {type(text).__name__} {str(text)[:80]!r}")
    node = _Parser(text).parse()
    check_limits(node, text)
    return node


def names_in(node: Node) -> set[tuple[str, int | None]]:
    """All (name, index) pairs an AST refers to."""
    return {(n.name, n.index) for n in postorder(node) if isinstance(n, Name)}


def lncosh(x: ca.SX) -> ca.SX:
    r"""Overflow-free :math:`\ln\cosh x = |x| + \ln(1 + e^{-2|x|}) - \ln 2` (report eq 4.41).

    The bridge to SymPy recognises exactly this graph and maps it to ``lncosh``.
    """
    ax = ca.fabs(x)
    return ax + ca.log1p(ca.exp(-2 * ax)) - math.log(2.0)


_CASADI_FUNCS: dict[str, Callable[[ca.SX], ca.SX]] = {
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "exp": ca.exp,
    "log": ca.log,
    "sqrt": ca.sqrt,
    "tanh": ca.tanh,
    "sinh": ca.sinh,
    "cosh": ca.cosh,
    "abs": ca.fabs,
    "lncosh": lncosh,
    "erf": ca.erf,
    "atan": ca.atan,
    "asinh": ca.asinh,
}

#: The binary operators of the language, on any operands (CasADi SX, SymPy, numbers).
BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
    "**": operator.pow,
}

#: The same functions in SymPy: exact constants are folded with them (from the tree, never from text).
SYMPY_FUNCTIONS: dict[str, Callable[[sp.Expr], sp.Expr]] = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "exp": sp.exp,
    "log": sp.log,
    "sqrt": sp.sqrt,
    "tanh": sp.tanh,
    "sinh": sp.sinh,
    "cosh": sp.cosh,
    "abs": sp.Abs,
    "lncosh": lambda u: sp.log(sp.cosh(u)),
    "erf": sp.erf,
    "atan": sp.atan,
    "asinh": sp.asinh,
}


Resolver = Callable[[str, int | None], ca.SX]


def _fold(node: Node, vals: list[sp.Expr]) -> sp.Expr:
    """The exact value of a constant node from its children's exact values."""
    if isinstance(node, Num):
        return sp.Rational(node.value.numerator, node.value.denominator)
    if isinstance(node, Const):
        return CONSTANTS[node.name]
    if isinstance(node, Neg):
        return -vals[0]
    if isinstance(node, Call):
        return SYMPY_FUNCTIONS[node.func](vals[0])
    a, b = vals
    if node.op == "+":
        return a + b
    if node.op == "-":
        return a - b
    if node.op == "*":
        return a * b
    if node.op == "/":
        return a / b  # 1/0 is zoo, refused by _exact_sx
    return a**b


def _exact_sx(value: sp.Expr, text: str) -> ca.SX:
    shown = str(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    if value.has(sp.zoo, sp.oo, -sp.oo, sp.nan) or value.is_real is False:
        raise ExprError(f"{text[:200]!r} has a non-finite constant subexpression ({shown})")
    try:
        return exact(value)
    except (ValueError, TypeError):
        raise ExprError(f"{text[:200]!r} has a non-finite constant subexpression ({shown}, beyond a double)") from None


def to_casadi(root: Node, resolve: Resolver, text: str = "") -> ca.SX:
    """Build the CasADi SX of an AST, resolving names through ``resolve(name, index)``.

    Constant subtrees are folded exactly in SymPy and enter as :func:`adaptive_of.constants.exact`.
    """
    # Each node becomes ("c", exact SymPy value) or ("x", SX); built bottom-up without recursion.
    built: dict[int, tuple[str, object]] = {}

    def sx(n: Node) -> ca.SX:
        kind, v = built[id(n)]
        return _exact_sx(v, text) if kind == "c" else v

    for node in postorder(root):
        kids = _children(node)
        if isinstance(node, Name):
            built[id(node)] = ("x", resolve(node.name, node.index))
            continue
        if all(built[id(k)][0] == "c" for k in kids):
            built[id(node)] = ("c", _fold(node, [built[id(k)][1] for k in kids]))
            continue
        if isinstance(node, Neg):
            r = -sx(node.operand)
        elif isinstance(node, Call):
            r = _CASADI_FUNCS[node.func](sx(node.arg))
        elif node.op == "/" and built[id(node.right)][0] == "c" and built[id(node.right)][1] == 0:
            raise ExprError(f"{text[:200]!r} divides by a constant 0: a non-finite constant subexpression")
        elif node.op == "**" and built[id(node.right)][0] == "c" and built[id(node.right)][1].is_Integer:
            r = sx(node.left) ** int(built[id(node.right)][1])
        else:
            r = BINARY[node.op](sx(node.left), sx(node.right))
        built[id(node)] = ("x", r)
    return sx(root)


def table_resolver(table: Mapping[str, ca.SX], context: str, vectors: frozenset[str] = frozenset()) -> Resolver:
    """A resolver over a name -> SX table; names in ``vectors`` must be indexed from 1.

    Parameters
    ----------
    table : mapping
        Scalar or column-vector SX per name.
    context : str
        Says where the expression stands, for the error message.
    vectors : frozenset of str
        The names that are vector signals (even of length 1).
    """

    def resolve(name: str, index: int | None) -> ca.SX:
        if name not in table:
            allowed = ", ".join(sorted(table)) or "none"
            raise ExprError(f"unknown symbol {name!r} in {context}; allowed: {allowed}")
        value = table[name]
        n = value.numel()
        if name not in vectors:
            if index is not None:
                raise ExprError(f"{name!r} is a scalar and cannot be indexed in {context}")
            return value
        if index is None:
            raise ExprError(f"{name!r} is a vector of {n}; index it as {name}[1]..{name}[{n}] in {context}")
        if index > n:
            raise ExprError(f"index {name}[{index}] is out of range 1..{n} in {context}")
        return value[index - 1]

    return resolve


def parse_casadi(text: str, table: Mapping[str, ca.SX], context: str, vectors: frozenset[str] = frozenset()) -> ca.SX:
    """Parse ``text`` and build it in CasADi against ``table``.

    Raises
    ------
    ExprError
        Also when the expression folds to a non-finite constant, such as ``1/0``.
    """
    expr = to_casadi(parse(text), table_resolver(table, context, vectors), text)
    if all(value_of(v.name()) is not None for v in ca.symvar(expr)):
        if not math.isfinite(float(ca.evalf(numeric(expr)))):
            raise ExprError(f"{text[:200]!r} in {context} evaluates to a non-finite constant")
    return expr
