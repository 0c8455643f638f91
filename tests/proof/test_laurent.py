"""The exact Laurent expansion (the zero test's fast path) against SymPy's own expand and exact evaluation."""

from __future__ import annotations

import random
from fractions import Fraction

import pytest
import sympy as sp

from adaptive_of.core.sympy_bridge import lncosh
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design
from adaptive_of.proof.laurent import Expander, NotExpandableError
from adaptive_of.proof.prover import Prover, prove_zero

a, b, c, x = sp.symbols("a b c x", real=True)
SYMS = (a, b, c, x)


def is_zero(e: sp.Expr) -> bool:
    return not Expander().convert(e)


def _poly(rng: random.Random, depth: int) -> sp.Expr:
    """A random polynomial written unexpanded: nested sums, products and small powers."""
    if depth == 0:
        return rng.choice([*SYMS, sp.Rational(rng.randint(-5, 5), rng.randint(1, 4))])
    kind = rng.randrange(3)
    if kind == 0:
        return sp.Add(*(_poly(rng, depth - 1) for _ in range(rng.randint(2, 3))))
    if kind == 1:
        return sp.Mul(*(_poly(rng, depth - 1) for _ in range(2)))
    return _poly(rng, depth - 1) ** rng.randint(0, 3)


def _rational(rng: random.Random, depth: int) -> sp.Expr:
    """Like :func:`_poly`, with negative powers of sums and of monomials and exactly evaluable atoms."""
    if depth == 0:
        return _poly(rng, 1)
    kind = rng.randrange(6)
    if kind == 0:
        return sp.Add(*(_rational(rng, depth - 1) for _ in range(2)))
    if kind == 1:
        return sp.Mul(*(_rational(rng, depth - 1) for _ in range(2)))
    if kind == 2:
        return _rational(rng, depth - 1) ** rng.choice([-2, -1, 2])
    if kind == 3:
        return sp.Abs(_rational(rng, depth - 1))
    if kind == 4:
        return sp.Max(_rational(rng, depth - 1), _rational(rng, depth - 1))
    return sp.Piecewise((_rational(rng, depth - 1), a < b), (_poly(rng, 1), True))


def _finite_rational(rng: random.Random, depth: int) -> sp.Expr:
    """A :func:`_rational` that SymPy builds without a literal 1/0 in it (drawn again until so)."""
    while True:
        try:
            e = _rational(rng, depth)
        except ValueError:  # Max(zoo, ...): not comparable
            continue
        if not e.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
            return e


def _value(e: sp.Expr, point: dict) -> sp.Expr | None:
    """The exact value at a rational point, None where undefined."""
    try:
        v = e.subs(point)
    except ValueError:  # Max(zoo, ...) on the way: undefined there
        return None
    return v if v.is_Rational else None


@pytest.mark.parametrize("seed", range(40))
def test_polynomials_expand_to_what_sympy_expands_them_to(seed):
    rng = random.Random(seed)
    p = _poly(rng, 3)
    q = _poly(rng, 3)
    ex = Expander()
    lp = ex.convert(p)
    # the same monomials and coefficients as SymPy's expand (an independent expansion)
    assert sp.expand(ex.expr(lp) - sp.expand(p)) == 0
    assert len(lp) == len(sp.Add.make_args(sp.expand(p))) - (sp.expand(p) == 0)
    # zero exactly when SymPy says so, for the difference of two of them and of one rewritten
    assert is_zero(p - q) == (sp.expand(p - q) == 0)
    assert is_zero(p - sp.expand(p))
    assert is_zero(sp.factor(p) - p)


@pytest.mark.parametrize("seed", range(40))
def test_the_expansion_has_the_value_of_the_expression_where_it_is_defined(seed):
    rng = random.Random(1000 + seed)
    e = _finite_rational(rng, 3)
    ex = Expander()
    try:
        back = ex.expr(ex.convert(e))
    except NotExpandableError:
        return  # a negative power of something expanding to 0: refused, never guessed
    checked = 0
    for _ in range(6):
        point = {s: sp.Rational(rng.randint(-9, 9), rng.randint(1, 5)) for s in SYMS}
        v = _value(e, point)
        if v is None:
            continue
        assert _value(back, point) == v, (e, point)
        checked += 1
    assert checked or _value(e, {s: sp.Rational(k + 2, 3 * k + 7) for k, s in enumerate(SYMS)}) is None


@pytest.mark.parametrize("seed", range(20))
def test_a_zero_difference_is_a_true_identity_and_a_perturbed_one_is_not_zero(seed):
    rng = random.Random(2000 + seed)
    p = _poly(rng, 2)
    e = sp.sin(p) * p / (p + a**2 + 1) + lncosh(3 * p) ** 2
    rewritten = sp.sin(sp.expand(p)) * sp.expand(p) / sp.expand(p + a**2 + 1) + lncosh(sp.expand(3 * p)) ** 2
    assert is_zero(e - rewritten)
    assert not is_zero(e - rewritten + sp.Rational(1, 10**30) * x)
    assert not is_zero(e - rewritten.subs(a, a + sp.Rational(1, 10**20)))


def test_canonical_arguments_make_one_atom():
    assert is_zero(sp.sin(a * (b + c)) - sp.sin(a * b + a * c))
    assert is_zero(sp.Abs(a * (b + c)) - sp.Abs(a * b + a * c))
    assert is_zero(sp.exp((a + b) ** 2) - sp.exp(a**2 + 2 * a * b + b**2))
    assert is_zero(sp.sqrt(a * (b + c)) - sp.sqrt(a * b + a * c))
    assert is_zero(1 / (a * (b + c) + 1) - 1 / (a * b + a * c + 1))
    assert is_zero(a / b * b**3 - a * b**2)  # a negative power of a monomial cancels
    assert is_zero((2 * a / b) ** -2 - b**2 / (4 * a**2))


@pytest.mark.parametrize(
    "expr",
    [
        sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1,  # needs exponentials
        a / (a - b) - b / (a - b) - 1,  # needs a common denominator
        (a + b) ** 2 / (a**2 + 2 * a * b + b**2) - 1,  # the sum inverted is an atom of its own
        sp.tanh(a) * sp.cosh(a) - sp.sinh(a),
    ],
)
def test_identities_beyond_expansion_are_not_zero_here_but_the_prover_still_proves_them(expr):
    assert not is_zero(expr)
    assert prove_zero(expr)[0]


@pytest.mark.parametrize(
    "expr",
    [
        x * (a - b) - x * a,
        sp.sin(x) - x,
        sp.Abs(x) - x,
        sp.sqrt(x) ** 2 - sp.Abs(x),
        sp.sqrt(x**2) - x,
        sp.exp(a) * sp.exp(b) * sp.exp(-a - b) - 1 + x,
        sp.Max(a, b) - a,
        sp.Piecewise((a, a < b), (b, True)) - sp.Min(a, b) + sp.Rational(1, 10**40),
        sp.Add(sp.Float(0.1) * x, -x / 10, evaluate=False),  # the double 0.1 is not 1/10: a float is an atom
        sp.pi * x - sp.Rational(355, 113) * x,
    ],
)
def test_known_non_zero_expressions_are_never_called_zero(expr):
    assert not is_zero(expr)


@pytest.mark.parametrize(
    "expr",
    [
        sp.oo * x - sp.oo * x + x,
        sp.zoo * (a + b),
        sp.Add(x, sp.nan, evaluate=False),
        sp.Mul(sp.expand((a + b) ** 2) - (a + b) ** 2, 1 / (sp.expand((a + b) ** 2) - (a + b) ** 2), evaluate=False),
        sp.Derivative(sp.Function("f")(x), x) - sp.Derivative(sp.Function("f")(x), x) + sp.Subs(x, x, a),
        sp.Symbol("A", commutative=False) * sp.Symbol("B", commutative=False)
        - sp.Symbol("B", commutative=False) * sp.Symbol("A", commutative=False),
    ],
)
def test_what_the_ring_rules_do_not_cover_is_refused(expr):
    with pytest.raises(NotExpandableError):
        Expander().convert(expr)


def test_a_refused_expression_falls_back_to_sympy():
    d = sp.Derivative(sp.Function("f")(x), x)  # refused by the expansion, expanded by SymPy
    zero = sp.Add(d * (a + b), -d * a, -d * b, evaluate=False)
    with pytest.raises(NotExpandableError):
        Expander().convert(zero)
    assert sp.expand(zero) == 0 and prove_zero(zero)[0]
    assert not prove_zero(zero + d * c)[0]


def _identities(name: str) -> list[sp.Expr]:
    """lhs - rhs of a design's V-dot identity and of its estimates' derivatives (each 0)."""
    design = build_design(load_spec(name))
    prover = Prover(design)
    L = design.lyapunov
    (V,) = prover.sym(L.V)
    (rhs,) = prover.sym(L.claimed + L.perturbation)
    out = [prover.D(V) - rhs]
    for claim in design.estimates:
        for e, needed in zip(prover.sym(claim.estimate), prover.sym(claim.needed), strict=True):
            out.append(prover.D(e) - needed)
    return out


@pytest.mark.parametrize("name", ["cmg_rotor", "coupled3", "two_mass_springs"])
def test_a_design_s_identities_zero_here_are_zero_by_sympy_and_perturbed_ones_are_not(name):
    decided = 0
    for diff in _identities(name):
        if is_zero(diff):  # then SymPy's expansion agrees, independently
            assert sp.expand(diff) == 0
            decided += 1
        assert prove_zero(diff)[0]
        if diff == 0:
            continue
        (s, *_) = sorted(diff.free_symbols, key=str)
        wrong = diff + sp.Rational(1, 10**12) * s * sp.Add.make_args(diff)[0]  # off by a small term of its own
        assert sp.expand(wrong) != 0 and not is_zero(wrong)
    assert decided or name == "cmg_rotor"  # cmg_rotor's V-dot needs the common denominator


def test_coefficients_are_exact_fractions():
    p = Expander().convert((sp.Rational(1, 3) * a + sp.Rational(2, 7)) ** 3)
    assert p[()] == Fraction(8, 343) and all(isinstance(v, Fraction) for v in p.values())


# is_zero: sign(u) as |u|/u, |u|^2 = u^2 and denominators cleared, each step exact -----------------

u_ = x - a + 2 * b  # a sum: sign(u)*u only cancels once multiplied out


@pytest.mark.parametrize(
    "expr",
    [
        a / (a - b) - b / (a - b) - 1,  # a common denominator, here by clearing (a - b)
        sp.sign(u_) * u_**2 - sp.Abs(u_) * u_,  # the derivative of u^2 |u| / 3 against u |u|
        sp.diff(u_**2 * sp.Abs(u_), x) - 3 * u_ * sp.Abs(u_),
        sp.Abs(u_) ** 2 - sp.expand(u_**2),
        sp.sign(u_) * sp.Abs(u_) - u_,
        sp.sign(u_) ** 3 * u_ - sp.Abs(u_),
        sp.diff(u_ * sp.atan(u_) - sp.log(1 + u_**2) / 2, x) - sp.atan(u_),  # atan's antiderivative
    ],
)
def test_is_zero_proves_what_sympy_s_cancel_proves(expr):
    assert Expander().is_zero(expr)
    assert sp.cancel(sp.expand(expr).replace(sp.sign, lambda v: sp.Abs(v) / v)) == 0  # independently


@pytest.mark.parametrize(
    "expr",
    [
        sp.sign(u_) * u_ - u_,
        sp.Abs(u_) - u_,
        sp.sign(u_) - 1,
        sp.Abs(u_) ** 3 - u_**3,
        a / (a - b) - 1,
        sp.sign(u_) * u_**2 - sp.Abs(u_) * u_ + sp.Rational(1, 10**30) * a,
    ],
)
def test_is_zero_never_calls_a_non_zero_expression_zero(expr):
    assert not Expander().is_zero(expr)
    # and a rational point where u != 0 shows it non-zero
    point = {a: sp.Rational(1, 3), b: sp.Rational(-2, 7), x: sp.Rational(-5, 4)}
    assert expr.subs(point) != 0


@pytest.mark.parametrize("seed", range(20))
def test_is_zero_agrees_with_exact_values_on_random_sign_identities(seed):
    rng = random.Random(3000 + seed)
    p, q = _poly(rng, 2), _poly(rng, 2)
    v = p + x  # a sum that is not identically 0
    e = sp.diff(q * v**2 * sp.Abs(v), x)  # sign(v) in it
    written = sp.diff(q, x) * v**2 * sp.Abs(v) + q * 3 * v * sp.Abs(v) * sp.diff(v, x)
    assert Expander().is_zero(e - written)
    wrong = e - written + sp.Rational(1, 10**20) * sp.Abs(v)
    assert not Expander().is_zero(wrong)
    point = {s: sp.Rational(rng.randint(-9, 9), rng.randint(1, 5)) for s in SYMS}
    assert (e - written).subs(point) == 0 or v.subs(point) == 0
