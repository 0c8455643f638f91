"""Syntax trees of the user's equations: printing, constants, sums and products of terms."""

from __future__ import annotations

from fractions import Fraction

from ...core import BinOp, Call, Const, Name, Neg, Node, Num, postorder

# Syntax trees ----------------------------------------------------------------------------------


def ast_text(node: Node) -> str:
    """Spec-syntax text of a syntax tree, parenthesised so that it parses back to the same tree."""
    out: dict[int, str] = {}
    for n in postorder(node):  # children first, without Python recursion
        if isinstance(n, Num):
            out[id(n)] = n.text or str(n.value)
        elif isinstance(n, Const):
            out[id(n)] = n.name
        elif isinstance(n, Name):
            out[id(n)] = n.name if n.index is None else f"{n.name}[{n.index}]"
        elif isinstance(n, Call):
            out[id(n)] = f"{n.func}({out[id(n.arg)]})"
        elif isinstance(n, Neg):
            out[id(n)] = f"-({out[id(n.operand)]})"
        else:
            out[id(n)] = f"({out[id(n.left)]}){n.op}({out[id(n.right)]})"
    return out[id(node)]


_PRECEDENCE = {"+": 1, "-": 1, "*": 2, "/": 2, "**": 4}


def written(node: Node) -> str:
    """Spec-syntax text of a syntax tree with only the parentheses it needs: the term as the user wrote it."""
    out: dict[int, tuple[str, int]] = {}  # id -> (text, precedence)
    for n in postorder(node):
        if isinstance(n, BinOp):
            (lt, lp), (rt, rp) = out[id(n.left)], out[id(n.right)]
            q = _PRECEDENCE[n.op]
            if lp < q or (n.op == "**" and lp == q):
                lt = f"({lt})"
            if rp < q or (rp == q and n.op in ("-", "/")):
                rt = f"({rt})"
            out[id(n)] = (f"{lt}{n.op}{rt}" if n.op in ("*", "/", "**") else f"{lt} {n.op} {rt}", q)
        elif isinstance(n, Neg):
            t, q = out[id(n.operand)]
            out[id(n)] = (f"-({t})" if q < 3 else f"-{t}", 3)
        elif isinstance(n, Call):
            out[id(n)] = (f"{n.func}({out[id(n.arg)][0]})", 5)
        else:
            out[id(n)] = (ast_text(n), 5)
    return out[id(node)][0]


def substitute_constants(node: Node, constants: dict[str, Fraction]) -> Node:
    """The tree with every named constant replaced by its number (a fresh tree; the input is kept)."""
    memo: dict[int, Node] = {}
    for n in postorder(node):  # children first, without Python recursion
        if isinstance(n, Name) and n.name in constants and n.index is None:
            v = constants[n.name]
            memo[id(n)] = Num(v, _fraction_text(v))
        elif isinstance(n, BinOp):
            memo[id(n)] = BinOp(n.op, memo[id(n.left)], memo[id(n.right)])
        elif isinstance(n, Call):
            memo[id(n)] = Call(n.func, memo[id(n.arg)])
        elif isinstance(n, Neg):
            memo[id(n)] = Neg(memo[id(n.operand)])
        else:
            memo[id(n)] = n
    return memo[id(node)]


def _fraction_text(v: Fraction) -> str:
    text = repr(float(v))
    return text if Fraction(text) == v else f"{v.numerator}/{v.denominator}"


def sum_terms(node: Node) -> list[tuple[int, Node]]:
    """The top-level additive terms of a tree with their signs (+1/-1)."""
    out: list[tuple[int, Node]] = []
    stack = [(1, node)]
    while stack:
        sign, n = stack.pop()
        if isinstance(n, BinOp) and n.op in "+-":
            stack.append((sign if n.op == "+" else -sign, n.right))
            stack.append((sign, n.left))
        elif isinstance(n, Neg):
            stack.append((-sign, n.operand))
        else:
            out.append((sign, n))
    return out


def factors(node: Node) -> list[tuple[str, Node]]:
    """The factors of a product/quotient chain, each with the operator that joins it ('*' first)."""
    out: list[tuple[str, Node]] = []
    n = node
    while isinstance(n, BinOp) and n.op in ("*", "/"):
        out.append((n.op, n.right))
        n = n.left
    out.append(("*", n))
    return out[::-1]


def product(factors: list[tuple[str, Node]]) -> Node:
    if not factors:
        return Num(Fraction(1), "1")
    op0, node = factors[0]
    if op0 == "/":
        node = BinOp("/", Num(Fraction(1), "1"), node)
    for op, f in factors[1:]:
        node = BinOp(op, node, f)
    return node


def sum_nodes(nodes: list[Node]) -> Node:
    node = nodes[0]
    for nd in nodes[1:]:
        if isinstance(nd, Neg):
            node = BinOp("-", node, nd.operand)
        else:
            node = BinOp("+", node, nd)
    return node
