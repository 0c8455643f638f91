"""The safe expression language of spec files: tokenizer, parser and CasADi builder.

Grammar (precedence from low to high)::

    expr    := term (('+' | '-') term)*
    term    := unary (('*' | '/') unary)*
    unary   := ('-' | '+') unary | power
    power   := postfix ('**' unary)?          # right associative, -x**2 == -(x**2)
    postfix := primary ('[' INTEGER ']')?     # 1-based indexing of vector signals
    primary := NUMBER | NAME | NAME '(' expr ')' | '(' expr ')'

Strings are tokenized and parsed here; nothing ever reaches ``eval``, ``exec`` or
``sympify``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca

from .errors import ExprError

FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "sinh", "cosh", "abs", "lncosh")

_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/()\[\]]))"
)


@dataclass(frozen=True)
class Num:
    value: float


@dataclass(frozen=True)
class Name:
    name: str
    index: int | None = None  # 1-based, as written


@dataclass(frozen=True)
class Call:
    func: str
    arg: Node


@dataclass(frozen=True)
class BinOp:
    op: str
    left: Node
    right: Node


@dataclass(frozen=True)
class Neg:
    operand: Node


Node = Num | Name | Call | BinOp | Neg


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
            raise ExprError(f"unexpected character {bad!r} at column {col + 1} in {text!r}{hint}")
        kind = m.lastgroup
        tokens.append((kind, m.group(kind), m.start(kind)))
        pos = m.end()
    tokens.append(("end", "", len(text)))
    return tokens


class _Parser:
    def __init__(self, text: str):
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0

    def peek(self) -> tuple[str, str, int]:
        return self.tokens[self.i]

    def take(self) -> tuple[str, str, int]:
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def fail(self, what: str) -> ExprError:
        kind, val, pos = self.peek()
        found = "end of expression" if kind == "end" else repr(val)
        return ExprError(f"{what}, found {found} at column {pos + 1} in {self.text!r}")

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
            operand = self.unary()
            return Neg(operand) if val == "-" else operand
        return self.power()

    def power(self) -> Node:
        base = self.postfix()
        if self.peek()[0] == "op" and self.peek()[1] == "**":
            self.take()
            return BinOp("**", base, self.unary())
        return base

    def postfix(self) -> Node:
        node = self.primary()
        if self.peek()[0] == "op" and self.peek()[1] == "[":
            if not isinstance(node, Name) or node.index is not None:
                raise self.fail("only a signal name can be indexed")
            self.take()
            kind, val, _ = self.peek()
            if kind != "num" or not re.fullmatch(r"\d+", val) or int(val) < 1:
                raise self.fail("expected a whole index from 1")
            self.take()
            self.expect("]")
            node = Name(node.name, int(val))
        return node

    def primary(self) -> Node:
        kind, val, _ = self.peek()
        if kind == "num":
            self.take()
            value = float(val)
            if not math.isfinite(value):
                raise ExprError(f"non-finite number {val!r} in {self.text!r}")
            return Num(value)
        if kind == "name":
            self.take()
            if self.peek()[0] == "op" and self.peek()[1] == "(":
                if val not in FUNCTIONS:
                    raise ExprError(f"unknown function {val!r} in {self.text!r}; allowed: {', '.join(FUNCTIONS)}")
                self.take()
                arg = self.expr()
                self.expect(")")
                return Call(val, arg)
            return Name(val)
        if kind == "op" and val == "(":
            self.take()
            node = self.expr()
            self.expect(")")
            return node
        raise self.fail("expected a number, a name or '('")


def parse(text: str) -> Node:
    """Parse an expression string into an AST.

    Raises
    ------
    ExprError
        On any syntax error, unknown function or non-finite literal.
    """
    if not isinstance(text, str):
        raise ExprError(f"expected an expression string, got {type(text).__name__} {text!r}")
    return _Parser(text).parse()


def names_in(node: Node) -> set[tuple[str, int | None]]:
    """All (name, index) pairs an AST refers to."""
    if isinstance(node, Name):
        return {(node.name, node.index)}
    if isinstance(node, Call):
        return names_in(node.arg)
    if isinstance(node, BinOp):
        return names_in(node.left) | names_in(node.right)
    if isinstance(node, Neg):
        return names_in(node.operand)
    return set()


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
}


Resolver = Callable[[str, int | None], ca.SX]


def to_casadi(node: Node, resolve: Resolver) -> ca.SX:
    """Build the CasADi SX of an AST, resolving names through ``resolve(name, index)``."""
    if isinstance(node, Num):
        return ca.SX(node.value)
    if isinstance(node, Name):
        return resolve(node.name, node.index)
    if isinstance(node, Neg):
        return -to_casadi(node.operand, resolve)
    if isinstance(node, Call):
        return _CASADI_FUNCS[node.func](to_casadi(node.arg, resolve))
    left = to_casadi(node.left, resolve)
    right = to_casadi(node.right, resolve)
    if node.op == "+":
        return left + right
    if node.op == "-":
        return left - right
    if node.op == "*":
        return left * right
    if node.op == "/":
        return left / right
    if isinstance(node.right, Num) and float(node.right.value).is_integer():
        return left ** int(node.right.value)
    return left**right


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
    expr = to_casadi(parse(text), table_resolver(table, context, vectors))
    if not ca.symvar(expr) and not math.isfinite(float(ca.evalf(expr))):
        raise ExprError(f"{text!r} in {context} evaluates to a non-finite constant")
    return expr
