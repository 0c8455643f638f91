"""The step's outputs as exact SymPy expressions from the design's proven ones: the law the C must compute.

:func:`adaptive_of.codegen.step.build_step` turns the design into one CasADi Function and
rounds every number once (its period ``1 / rate``, the counts per unit, the DAC scale, the
parameters), and CasADi then folds and rearranges the constants. :func:`exact_step` makes the
same outputs a second way, in SymPy with exact numbers: the design's expressions as the proof
sees them (:func:`adaptive_of.core.sympy_bridge.to_sympy`, ln cosh as :class:`lncosh`), every
known parameter and set-point as the decimal the spec wrote (the shortest decimal of its
double), the period ``1 / rate_hz``, the counts per unit (``counts_per_rev / (2 pi)`` for rad)
and the DAC scale exact. It is the reference the round-off bound is measured against and the
law the translation validation (``prove-c --roundoff``'s WP goals) states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from ..core import Role, constant, to_sympy
from ..design import Design
from .step import BIG, INPUTS, OUTPUTS, Step, _realizable_estimates


@dataclass(frozen=True, eq=False)
class ExactStep:
    """The step Function's outputs, exact.

    ``y`` are the symbols of the input ``y`` (counts), ``xc`` those of the controller states (named
    as :attr:`Step.state_names`); ``outputs`` maps each output of the step Function
    (:data:`adaptive_of.codegen.step.OUTPUTS`) to its elements; ``numbers`` the exact numbers the step
    rounds (``T``, ``counts_per_unit``, ``dac_per_u``, ``r2_offset``, ``u_max``).
    """

    y: tuple[sp.Symbol, ...]
    xc: tuple[sp.Symbol, ...]
    outputs: dict[str, tuple[sp.Expr, ...]]
    numbers: dict[str, sp.Expr]

    @property
    def inputs(self) -> tuple[sp.Symbol, ...]:
        """``y`` then ``xc``: the order of the Function's inputs, flattened."""
        return (*self.y, *self.xc)


#: How far (in units in the last place) a literal of the C may be from the exact number it is read as: CasADi
#: folds constants in double, a few roundings each (a product of two rounded numbers, rounded again).
LITERAL_ULPS = 4
#: The irrational numbers the step's literals are tried against (the counts per radian bring pi; the
#: overflow-free ln cosh, ln 2), as factors of a short rational.
_IRRATIONAL = ((sp.pi, 1), (sp.pi, -1), (sp.pi, 2), (sp.pi, -2))


def _simplest(lo: Fraction, hi: Fraction) -> Fraction:
    """The rational of smallest denominator in [lo, hi] (Stern-Brocot), ties to the smallest magnitude."""
    if lo <= 0 <= hi:
        return Fraction(0)
    if hi < 0:
        return -_simplest(-hi, -lo)
    n = math.floor(lo)
    if n == lo or n + 1 <= hi:
        return Fraction(n if n == lo else n + 1)
    return n + 1 / _simplest(1 / (hi - n), 1 / (lo - n))


def _shortest_decimal(lo: Fraction, hi: Fraction, value: float) -> Fraction | None:
    """The decimal of fewest significant digits in [lo, hi] (None if 17 digits are not enough)."""
    for digits in range(1, 18):
        d = Fraction(sp.Rational(f"{value:.{digits - 1}e}"))
        if lo <= d <= hi:
            return d
    return None


def _length(q: Fraction) -> int:
    """Digits needed to write a rational: p/q, or its decimal mantissa when that is shorter."""
    num, den = abs(q.numerator), q.denominator
    twos = fives = 0
    while den % 2 == 0:
        den //= 2
        twos += 1
    while den % 5 == 0:
        den //= 5
        fives += 1
    fraction = len(str(num)) + (len(str(q.denominator)) if q.denominator != 1 else 0)
    if den == 1:  # a decimal: its significant digits
        mant = num * 10 ** max(twos, fives) // q.denominator
        return min(fraction, len(str(mant).strip("0") or "0"))
    return fraction


def law_numbers(law: ExactStep) -> frozenset[sp.Rational]:
    """The rationals the exact law holds (their magnitudes): the numbers a literal CasADi folded may stand for."""
    return frozenset(abs(a) for es in law.outputs.values() for e in es for a in sp.sympify(e).atoms(sp.Rational)
                     if a != 0)  # fmt: skip


def literal_value(value: float, numbers: frozenset[sp.Rational] | tuple = ()) -> sp.Expr:
    """The exact number a literal of the step's C stands for: the shortest within :data:`LITERAL_ULPS` ulps.

    First a number of the law itself (``numbers``, :func:`law_numbers`) within those ulps, the nearest:
    a float-derived number of the law (a set-point quaternion's cosine over the counts per unit) that
    CasADi folded into one double has no short spelling. Then tried: the simplest rational and the
    shortest decimal near ``value``, ``ln 2`` (the ln cosh form's constant) and short rationals times
    pi, 1/pi, pi^2 or 1/pi^2 (the counts per radian); the shortest wins. A literal matching nothing
    shorter than its own 17 digits is read as its own value (the numerical identity check of
    :mod:`adaptive_of.verify.accuracy` then tells whether that is right).
    """
    if value == 0.0 or not math.isfinite(value):
        return sp.Integer(0) if value == 0.0 else sp.nan
    k = Fraction(value)
    w = Fraction(LITERAL_ULPS) * Fraction(math.ulp(value))
    near = [(abs(Fraction(int(n.p), int(n.q)) - abs(k)), n) for n in numbers]
    near = [(dist, n) for dist, n in near if dist <= w]
    if near:
        n = min(near, key=lambda t: (t[0], _length(Fraction(int(t[1].p), int(t[1].q)))))[1]
        return n if value > 0 else -n
    if abs(value - math.log(2.0)) <= float(w):
        return sp.log(2)
    best, size = sp.Rational(k.numerator, k.denominator), 10**9
    for cand in (_simplest(k - w, k + w), _shortest_decimal(k - w, k + w, value)):
        if cand is not None and _length(cand) < size:
            best, size = sp.Rational(cand.numerator, cand.denominator), _length(cand)
    for num, power in _IRRATIONAL:
        scale = Fraction(sp.Rational(sp.N(num**power, 40)))
        q = _simplest((k - w) / scale, (k + w) / scale) if scale > 0 else None
        # an irrational factor must buy a clearly shorter number (a chance match of 8 digits: ~1e-8)
        if q is not None and q != 0 and _length(q) + 3 < size and _length(q) <= 8:
            exact = sp.Rational(q.numerator, q.denominator) * num**power
            if abs(Fraction(sp.Rational(sp.N(exact, 40))) - k) <= w:
                best, size = exact, _length(q) + 3
    return best


def exact_number(value: float) -> sp.Expr:
    """The exact number a spec's float stands for: the shortest decimal of its double (as the proof reads it)."""
    return constant(float(value))


def counts_per_unit(design: Design) -> sp.Expr:
    """Encoder counts per unit of x1, exact (``counts_per_rev / (2 pi)`` for rad)."""
    t = design.spec.target
    if t.position_unit == "counts":
        return sp.Integer(1)
    if t.position_unit == "rad":
        return sp.Integer(int(t.counts_per_rev)) / (2 * sp.pi)
    return exact_number(t.counts_per_unit)


def _symbol(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def exact_step(design: Design, step: Step) -> ExactStep:
    """The outputs of ``step`` (built from ``design``) as exact SymPy expressions of its inputs.

    The construction is build_step's, in exact arithmetic: x1 is ``y / counts_per_unit`` (plus r1
    when the step holds r1 in counts), a velocity reference's r2 is ``r2_offset + r2_dev``, the
    increments are ``T`` times the rates, the command is in DAC counts and saturated, a
    projection clips the estimates. Equal to the C's outputs in real arithmetic when every
    literal of the C is read as the exact number it rounds (what WP proves).
    """
    spec = design.spec
    target = spec.target
    field = dict(design.field)
    rate = exact_number(target.rate_hz)
    T = 1 / rate
    cpu = counts_per_unit(design)
    y = tuple(_symbol(f"y_{i + 1}") for i in range(step.ny))
    xc = tuple(_symbol(n) for n in step.state_names)
    # the design's symbols by their CasADi names (the bridge's symbols are real SymPy symbols of those names)
    known = {
        s.sx.name(): exact_number(design.values[s.name])
        for s in design.symbols.elements()
        if s.role is Role.KNOWN_PARAMETER
    }
    x1 = design.symbols["x1"]
    x1_names = [x1[i].name() for i in range(x1.numel())]
    states = list(step.state_names)
    subs: dict[sp.Symbol, sp.Expr] = {_symbol(k): v for k, v in known.items()}
    r2_offset = sp.Integer(0)
    if step.r1_tracked:
        r1 = _symbol(design.symbols.element("r1").sx.name())
        subs[_symbol(x1_names[0])] = y[0] / cpu + r1
    else:
        for i, n in enumerate(x1_names):
            subs[_symbol(n)] = y[i] / cpu
    if "r2_dev" in states:
        r2_offset = exact_number(step.r2_offset)
        subs[_symbol(design.symbols.element("r2").sx.name())] = r2_offset + _symbol("r2_dev")
    # controller-state elements are named as the step names them (theta_hat_1, b[1]); r2 -> r2_dev above
    for n in states:
        if n == "r2_dev":
            continue
        sx_name = design.symbols.element(n).sx.name()
        if sx_name != n:
            subs[_symbol(sx_name)] = _symbol(n)
    base = [n.replace("_dev", "") if n == "r2_dev" else n for n in states]
    exprs = [design.expand(design.definition("u").placeholder)]
    exprs += [design.expand(field[n]) for n in base]
    estimates = _realizable_estimates(design)
    exprs += [e for _, e in estimates]
    betas = [d for d in design.definitions if d.kind == "beta"]
    beta_exprs = []
    for d in betas:
        b = design.expand(d.placeholder)
        beta_exprs += [b[i] for i in range(b.numel())]
    exprs += beta_exprs
    if step.r1_tracked:
        exprs.append(design.expand(field["r1"]))
    flat = []
    for e in exprs:
        flat += [e[i] for i in range(e.numel())]
    sym = [sp.sympify(v).xreplace(subs) for v in to_sympy(flat)]
    nu = step.nu
    u, sym = sym[:nu], sym[nu:]
    rates, sym = sym[: len(states)], sym[len(states) :]
    est, sym = sym[: len(estimates)], sym[len(estimates) :]
    beta, sym = sym[: len(beta_exprs)], sym[len(beta_exprs) :]
    dr1 = sp.Integer(0)
    if step.r1_tracked:
        dr1 = sym[0] * cpu * T
    lo = [None] * len(states)
    hi = [None] * len(states)
    box = spec.design.get("projection")
    if box is not None:
        idx = [states.index(f"theta_hat_{i + 1}") for i in range(len(box))]
        th = [xc[j] for j in idx]
        beta = beta or [sp.Integer(0)] * len(box)  # no I&I terms (procedure axes): theta_hat itself is clipped
        clipped = [
            sp.Min(sp.Max(xc[j] + beta[i], exact_number(b_lo)), exact_number(b_hi))
            for i, (j, (b_lo, b_hi)) in enumerate(zip(idx, box, strict=True))
        ]
        back = {t: c - beta[i] for i, (t, c) in enumerate(zip(th, clipped, strict=True))}
        u = [e.xreplace(back) for e in u]
        est = clipped
        for i, (j, (b_lo, b_hi)) in enumerate(zip(idx, box, strict=True)):
            lo[j], hi[j] = exact_number(b_lo) - beta[i], exact_number(b_hi) - beta[i]
    dac_per_u = exact_number(target.dac_max) / exact_number(target.u_max)
    u = [e * dac_per_u for e in u]
    u_max = sp.Integer(int(target.dac_max))
    u_sat = [sp.Min(sp.Max(e, -u_max), u_max) for e in u]
    big = exact_number(BIG)
    outputs = {
        "u": tuple(u),
        "u_sat": tuple(u_sat),
        "dxc": tuple(T * r for r in rates),
        "est": tuple(est),
        "beta": tuple(beta),
        "dr1": (dr1,),
        "xc_lo": tuple(-big if v is None else v for v in lo),
        "xc_hi": tuple(big if v is None else v for v in hi),
    }
    assert tuple(outputs) == OUTPUTS and INPUTS == ("y", "xc")
    numbers = {"T": T, "counts_per_unit": cpu, "dac_per_u": dac_per_u, "r2_offset": r2_offset, "u_max": u_max}
    return ExactStep(y, xc, outputs, numbers)


__all__ = ["LITERAL_ULPS", "ExactStep", "counts_per_unit", "exact_number", "exact_step", "law_numbers", "literal_value"]
