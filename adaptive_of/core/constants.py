"""Exact constants in CasADi graphs: symbols standing for exact SymPy numbers, rounded once where numbers are written.

CasADi holds numbers as doubles, so 1/3, 0.3 or sqrt(pi) would be rounded the moment they
entered an SX graph, and a proof over the graph would then be a proof about the rounded
number. A number a double does not hold exactly is therefore kept as an SX *symbol*, named
deterministically from its exact value and registered here with that value: the SymPy bridge
maps it back to the exact number, and :func:`numeric` replaces it by its nearest double
where C or a numeric function is written (the one rounding).
"""

from __future__ import annotations

import hashlib
import math
from fractions import Fraction

import casadi as ca
import sympy as sp

#: Every exact-constant symbol's name starts with this; the expression syntax cannot spell it.
PREFIX = "#"

# name -> (exact SymPy value, its SX symbol); one symbol per value, so symvar lists it once.
_REGISTRY: dict[str, tuple[sp.Expr, ca.SX]] = {}


def nearest_double(value: sp.Expr) -> float:
    """The nearest double of a finite real SymPy number (the one rounding of an exact constant)."""
    if value.is_Rational:
        try:
            return float(Fraction(int(value.p), int(value.q)))  # correctly rounded
        except OverflowError:
            return math.inf if value.p > 0 else -math.inf
    return float(sp.N(value, 40))


def _is_exact_double(value: sp.Expr) -> bool:
    if not value.is_Rational:
        return False
    q = int(value.q)
    if q & (q - 1):  # a denominator other than a power of two is never exact in binary
        return False
    try:
        return Fraction(float(Fraction(int(value.p), q))) == Fraction(int(value.p), q)
    except OverflowError:
        return False


def _name(value: sp.Expr) -> str:
    text = sp.sstr(value)
    if len(text) > 60:  # keep names short; the hash is still a function of the exact value
        text = "h" + hashlib.sha256(sp.srepr(value).encode()).hexdigest()[:16]
    return PREFIX + text


def exact(value: sp.Expr) -> ca.SX:
    """A CasADi expression for an exact number: a plain constant where a double holds it exactly.

    Parameters
    ----------
    value : sympy.Expr or int or Fraction or float
        A finite real number (rational or a closed form such as ``sqrt(pi)/2``); a float
        is taken as the double it is.

    Returns
    -------
    casadi.SX
        ``SX(double)`` when the double is exact (integers, dyadic rationals), else the
        registered symbol standing for ``value``.

    Raises
    ------
    ValueError
        If ``value`` is not a finite real number.
    """
    if isinstance(value, float) or isinstance(value, sp.Float):
        return ca.SX(float(value))  # a double already: exact as it stands
    if isinstance(value, Fraction):
        value = sp.Rational(value.numerator, value.denominator)
    value = sp.sympify(value)  # internal objects only (numbers, SymPy), never user text
    if not value.is_number or value.is_finite is False or value.is_real is not True:
        raise ValueError(f"not a finite real number: {value}")
    if _is_exact_double(value):
        return ca.SX(float(value))
    name = _name(value)
    entry = _REGISTRY.get(name)
    if entry is None:
        if not math.isfinite(nearest_double(value)):  # e.g. exp(1000): no double to write
            raise ValueError(f"not a finite real number: {value}")
        entry = (value, ca.SX.sym(name))
        _REGISTRY[name] = entry
    return entry[1]


def value_of(name: str) -> sp.Expr | None:
    """The exact value a constant symbol of this name stands for, or None if it is not one."""
    entry = _REGISTRY.get(name)
    return None if entry is None else entry[0]


def is_constant(sx: ca.SX) -> bool:
    """Is this scalar SX symbol a registered exact constant?"""
    return sx.is_symbolic() and sx.name() in _REGISTRY


def numeric(expr: ca.SX) -> ca.SX:
    """``expr`` with every exact-constant symbol replaced by its nearest double (the one rounding).

    Works on SX of any shape; an expression without such symbols is returned as it is.
    """
    expr = ca.SX(expr)
    syms = [v for v in ca.symvar(expr) if v.name() in _REGISTRY]
    if not syms:
        return expr
    values = [ca.SX(nearest_double(_REGISTRY[v.name()][0])) for v in syms]
    return ca.substitute([expr], [ca.vertcat(*syms)], [ca.vertcat(*values)])[0]
