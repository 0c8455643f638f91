"""Reference signals r1..r4 (position, velocity, acceleration, jerk) of a tracking design."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import sympy as sp

from ..core import (
    BINARY,
    CONSTANTS,
    SYMPY_FUNCTIONS,
    BinOp,
    Call,
    Const,
    Name,
    Neg,
    Num,
    Role,
    SpecError,
    numeric,
    parse,
    parse_casadi,
    postorder,
    symbol,
)
from .model import DesignBuilder

NAMES = ("r1", "r2", "r3", "r4")


@dataclass(frozen=True, eq=False)
class References:
    """r1..r4 as SX (placeholders, states or zeros) and their chain rule for the split."""

    r: tuple[ca.SX, ca.SX, ca.SX, ca.SX]
    tracking: bool
    keep: tuple[str, ...]
    n: int | None = None  # several axes: r1..r4 are vectors of n

    def derivs(self, axis: int | None = None) -> dict[sp.Symbol, sp.Expr]:
        r"""The chain :math:`\dot r_k = r_{k+1}` (k = 1..3) on SymPy symbols (of one axis, 0-based, for several);
        empty if no reference."""
        if not self.tracking:
            return {}
        if self.n is None:
            return {symbol(NAMES[k]): symbol(NAMES[k + 1]) for k in range(3)}
        i = 0 if axis is None else axis
        return {symbol(f"{NAMES[k]}[{i + 1}]"): symbol(f"{NAMES[k + 1]}[{i + 1}]") for k in range(3)}

    def axis(self, i: int) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """r1..r4 of axis i (0-based); the scalars themselves for one axis."""
        return self.r if self.n is None else tuple(r[i] for r in self.r)


# Smoothness of r1(t) on t >= 0 ---------------------------------------------------------------

#: Functions of the expression language that are smooth (analytic) on the whole real line, and
#: whose CasADi derivatives are too.
ENTIRE = frozenset({"sin", "cos", "exp", "tanh", "sinh", "cosh", "erf", "atan", "asinh"})

_T = sp.Symbol("t", nonnegative=True)

_SYMPY = SYMPY_FUNCTIONS


def _sign(e: sp.Expr) -> int:
    """+1 (-1) if ``e`` is proved > 0 (< 0) for every t >= 0, else 0 (not proved either way).

    SymPy's assumptions on a nonnegative t first, then exact interval arithmetic with t in
    [0, oo) (SymPy's AccumBounds); anything else is "not proved".
    """
    if e.is_positive:
        return 1
    if e.is_negative:
        return -1
    try:
        iv = e.subs(_T, sp.AccumBounds(0, sp.oo)) if _T in e.free_symbols else e
        lo, hi = (iv.min, iv.max) if isinstance(iv, sp.AccumBounds) else (iv, iv)
        if bool(lo.is_extended_real and lo > 0):
            return 1
        if bool(hi.is_extended_real and hi < 0):
            return -1
    except (TypeError, ValueError, AttributeError, NotImplementedError):
        pass
    return 0


def _text(e: sp.Expr) -> str:
    s = str(e)
    return s if len(s) <= 60 else s[:57] + "..."


def smoothness_violation(text: str) -> str | None:
    """Why r1(t) = ``text`` may not be smooth on t >= 0 (its derivatives up to the 4th), or None.

    The rule, on the expression's syntax tree, for every subexpression that contains t:
    sin, cos, exp, tanh, sinh, cosh, erf, atan and asinh are smooth everywhere; ``sqrt(a)``,
    ``log(a)`` and a power ``a**b`` with a non-integer or t-dependent exponent need ``a > 0``;
    ``a / b`` and ``a**k`` with a negative integer k need ``b != 0`` (``a != 0``); ``abs(a)``
    and ``lncosh(a)`` need ``a != 0`` (CasADi's derivatives of their graphs are wrong at 0) and
    ``tan(a)`` needs ``cos(a) != 0``; each "needs" is proved for all t >= 0 (SymPy's assumptions
    on a nonnegative t, then interval arithmetic over [0, oo)) or the reference is refused.
    Sound, and so conservative: ``1/(1 + t - t**2/100)`` is refused though its denominator
    has no root before t = 100.99.
    """
    values: dict[int, sp.Expr] = {}
    has_t: dict[int, bool] = {}
    for node in postorder(parse(text)):
        if isinstance(node, Num):
            v, dep = sp.Rational(node.value.numerator, node.value.denominator), False
        elif isinstance(node, Const):
            v, dep = CONSTANTS[node.name], False
        elif isinstance(node, Name):
            v, dep = _T, True  # parse_casadi has checked that t is the only name
        elif isinstance(node, Neg):
            v, dep = -values[id(node.operand)], has_t[id(node.operand)]
        elif isinstance(node, Call):
            a = values[id(node.arg)]
            dep = has_t[id(node.arg)]
            if dep and node.func not in ENTIRE:
                need, cond = {
                    "sqrt": ("> 0", a),
                    "log": ("> 0", a),
                    "abs": ("!= 0", a),
                    "lncosh": ("!= 0", a),
                    "tan": ("!= 0", sp.cos(a)),
                }[node.func]
                sign = _sign(cond)
                if (need == "> 0" and sign != 1) or sign == 0:
                    return f"{node.func}({_text(a)}) needs {_text(cond)} {need} for every t >= 0, which is not proved"
            v = _SYMPY[node.func](a)
        elif isinstance(node, BinOp):
            a, b = values[id(node.left)], values[id(node.right)]
            dep = has_t[id(node.left)] or has_t[id(node.right)]
            if dep and node.op == "/" and _sign(b) == 0:
                return f"the denominator {_text(b)} is not proved nonzero for every t >= 0"
            if dep and node.op == "**":
                if b.is_Integer and not has_t[id(node.right)]:
                    if b < 0 and _sign(a) == 0:
                        return f"the base {_text(a)} of a negative power is not proved nonzero for every t >= 0"
                elif _sign(a) != 1:
                    return f"the base {_text(a)} of the power {_text(a**b)} is not proved positive for every t >= 0"
            v = BINARY[node.op](a, b)
        else:  # pragma: no cover - the parser builds no other node
            raise TypeError(type(node).__name__)
        values[id(node)], has_t[id(node)] = v, dep
    return None


def _expression(b: DesignBuilder, texts: tuple[str, ...], n: int | None) -> References:
    """r1(t) parsed (one per axis for several), checked smooth on t >= 0, and r2..r4 its derivatives by CasADi
    differentiation."""
    source = b.spec.source
    t = b.signal("t", Role.MEASURED)
    parts = []
    for i, text in enumerate(texts):
        key = "reference.r1" if n is None else f"reference.r1[{i + 1}]"
        try:
            parts.append(parse_casadi(text, {"t": t}, key))
        except SpecError as exc:
            raise exc.located(source, key) from None
        why = smoothness_violation(text)
        if why is not None:
            raise SpecError(f"r1 = {text[:200]!r} is not a smooth reference on t >= 0: {why}", source, key)
    r1 = ca.vertcat(*parts)
    key = "reference.r1"
    exprs = [r1]
    for _ in range(3):
        exprs.append(ca.densify(ca.jacobian(exprs[-1], t)))  # a constant's derivative: an explicit 0
    at0 = ca.Function("r_at_0", [t], [numeric(ca.vertcat(*exprs))])(0.0)
    for k, v in enumerate(at0.full().ravel()):
        if not math.isfinite(v):
            text = texts[k % len(texts)]
            raise SpecError(f"r1 = {text[:200]!r}: {NAMES[k // len(texts)]} is not finite at t = 0 ({v!r})",
                            source, key)  # fmt: skip
    docs = ("position reference r1(t)", "d/dt r1", "d/dt r2", "d/dt r3")
    rs = [b.define(NAMES[k], "reference", exprs[k], docs[k], vector=n is not None) for k in range(4)]
    b.dynamics("t", ca.SX(1))
    b.derivative_of.update({NAMES[k]: NAMES[k + 1] for k in range(3)})
    return References(tuple(rs), True, NAMES, n)


# Steps through a prefilter -------------------------------------------------------------------


def prefilter_rate(ys: list[ca.SX], setpoint: ca.SX, bandwidth: ca.SX) -> ca.SX:
    r"""The n-th derivative of the output of :math:`\lambda^n / (s + \lambda)^n` driven by a step.

    ``ys`` are the output and its first n - 1 derivatives:
    :math:`y^{(n)} = -\sum_{j=0}^{n-1} \binom{n}{j} \lambda^{n-j} (y^{(j)} - [j = 0]\, v)`, from
    the highest derivative down (for n = 2: ``-2 lambda y' - lambda^2 (y - v)``, report eq 4.42
    with zeta = 1). The coefficients are whole numbers: exact.
    """
    n = len(ys)
    acc = ca.SX(0)
    for j in reversed(range(n)):
        c, p = math.comb(n, j), n - j
        gain = bandwidth if p == 1 else bandwidth**p
        gain = gain if c == 1 else c * gain
        acc = acc - gain * (ys[j] - setpoint if j == 0 else ys[j])
    return acc


def _step(b: DesignBuilder) -> References:
    """A set-point through a critically damped prefilter of its order, as controller states at rest.

    A position step of order n: states r1..r_n, the filter's output r1 and its derivatives. A
    velocity step of order n: r2..r_(n+1) the filter's, r1 their integral. r4 is a state when
    the chain is long enough, else the definition ``r3'``.
    """
    ref = b.spec.reference
    velocity = ref.of == "velocity"
    n = ref.order
    axes = ref.axes  # several axes: every generator state a vector, one set-point per axis
    setpoint = b.known("r_set", ref.value)
    bandwidth = b.known("omega_r", ref.bandwidth)
    count = n + 1 if velocity else n
    rs = [b.state(f"r{k}", axes) for k in range(1, count + 1)]
    top = prefilter_rate(rs[1:] if velocity else rs, setpoint, bandwidth)
    what = "velocity" if velocity else "position"
    for k in range(count - 1):
        b.dynamics(f"r{k + 1}", rs[k + 1])
    if count == 3:
        r4 = b.define("r4", "reference", top, f"reference jerk r3' ({what} step prefilter, order {n})",
                      vector=axes is not None)  # fmt: skip
        b.dynamics("r3", r4)
        return References((rs[0], rs[1], rs[2], r4), True, ("r4",), axes)
    b.dynamics(f"r{count}", top)
    return References((rs[0], rs[1], rs[2], rs[3]), True, (), axes)


def build_references(b: DesignBuilder, n: int | None = None) -> References:
    """Add the spec's reference to the design.

    - ``expression``: r1(t) parsed and checked smooth on t >= 0 (:func:`smoothness_violation`),
      r2..r4 its time derivatives by CasADi differentiation (explicit zeros where they vanish).
    - ``velocity_step``: the critically damped generator of report eq 4.42 as controller
      states r1 (integral of r2), r2, r3 = r2', with r4 = r3' = -2 zeta wn r3 - wn^2 (r2 - Omega).
    - ``step``: a set-point through ``bandwidth^order / (s + bandwidth)^order`` (:func:`_step`).

    For a design of ``n`` axes (n > 1) the reference gives one entry per axis (``value = [v1, v2]``,
    ``r1 = ["...", "..."]``) and r1..r4 are vectors of n.

    Raises
    ------
    SpecError
        Naming ``reference.r1`` for an expression that does not parse or is not smooth on t >= 0, and
        ``reference.value`` or ``reference.r1`` for an entry count other than the axes' (one per axis).
    """
    ref = b.spec.reference
    n = n if n is not None and n > 1 else None
    if ref.kind == "none":
        zero = ca.SX(0) if n is None else ca.SX.zeros(n)
        return References((zero, zero, zero, zero), False, (), n)
    key = "reference.r1" if ref.kind == "expression" else "reference.value"
    if ref.kind == "velocity_step" and n is not None:
        raise SpecError("a velocity step for several axes is not implemented: give position set-points",
                        b.spec.source, "reference.kind")  # fmt: skip
    if ref.axes != n:
        want = "one value (this design has one axis)" if n is None else f"{n} values, one per axis"
        got = "one" if ref.axes is None else str(ref.axes)
        raise SpecError(f"expected {want}, got {got}", b.spec.source, key)
    if ref.kind == "expression":
        return _expression(b, ref.r1 if isinstance(ref.r1, tuple) else (ref.r1,), n)
    if ref.kind == "step":
        return _step(b)
    omega = b.known("Omega", ref.omega)
    wn = b.known("omega_n", ref.omega_n)
    zeta = b.known("zeta", ref.zeta)
    r1, r2, r3 = (b.state(n) for n in NAMES[:3])
    r4 = b.define("r4", "reference", -2 * zeta * wn * r3 - wn**2 * (r2 - omega), "reference jerk r3' (eq 4.42)")
    b.dynamics("r1", r2)
    b.dynamics("r2", r3)
    b.dynamics("r3", r4)
    return References((r1, r2, r3, r4), True, ("r4",))
