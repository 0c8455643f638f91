"""A validated enclosure of an ODE's flow over one step: its Taylor polynomial plus a rigorous remainder.

For :math:`\\dot x = f(x, p)` with the parameters ``p`` held over the step (a zero-order-held
command among them), the solution from ``x0`` at time ``T`` is

.. math:: x(T) = \\sum_{k=0}^{K} \\frac{T^k}{k!} f^{[k]}(x_0, p) + R, \\qquad
          R_i = \\frac{T^{K+1}}{(K+1)!} f_i^{[K+1]}(x(\\xi_i), p),\\ \\xi_i \\in [0, T],

with the Lie derivatives :math:`f^{[0]} = x`, :math:`f^{[k+1]} = (\\partial f^{[k]} / \\partial x) f`
(built symbolically by CasADi) and the Lagrange remainder of each component. The trajectory
over ``[0, T]`` lies in an a-priori box ``E`` found by Picard iteration: when ``X + [0, T]
f(E, P)`` lies inside ``E``, every solution from ``X`` stays in ``E`` over the step. The
remainder is then bounded by the interval walk of :math:`f^{[K+1]}` over ``E``. The polynomial
is returned symbolically (to be part of a map that is differentiated and walked); the
remainder is an interval per box, an additive input of that map.

A right-hand side with a kink (``x2*abs(x2)``, a min or max) is not smooth: the Lagrange
remainder needs ``x`` to be ``K + 1`` times differentiable over the step, and CasADi's
derivative of ``|x|`` (``sign``) drops the jump's Dirac term. So the order is capped
(:func:`smooth_order`) at the last ``K`` whose Lie derivatives up to ``f^{[K]}`` have no jump
(only kinks: Lipschitz, so ``x^{(K)}`` is Lipschitz along the trajectory and the remainder in
integral form is bounded by the walk of ``f^{[K+1]}``, whose ``sign`` is ``[-1, 1]`` on a box
that straddles it). Measured: the order-4 flow of ``x2' = -(2/3) x2 |x2| - 5`` from ``x2 = 5e-4``
over 10 ms (a zero crossing inside) misses the true velocity by 1.1e-5 with a remainder of
7.4e-10; at order 1 it is inside.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .derivatives import JUMPS, continuous_signs
from .elementary import down, up
from .enclosure import Box, Program, enclose

#: operations whose value is continuous but whose derivative is not (kinks), besides the jumps
KINKS = frozenset({"fabs", "fmin", "fmax"})
PICARD_ITERATIONS = 40
PICARD_INFLATE = 0.1  # each failed Picard step widens E by this share of its width (and 1e-12 of its size)


@dataclass(frozen=True, eq=False)
class TaylorFlow:
    """The order-K Taylor flow of ``dx/dt = rhs(x, p)``; see the module.

    Parameters
    ----------
    x : casadi.SX
        The state's symbols (a column).
    p : casadi.SX
        The held parameters' symbols (a column: commands and plant parameters).
    rhs : casadi.SX
        ``dx/dt``, in ``x`` and ``p``.
    order : int
        K, the degree of the polynomial.
    """

    x: ca.SX
    p: ca.SX
    rhs: ca.SX
    order: int = 4

    @classmethod
    def of(cls, x: ca.SX, p: ca.SX, rhs: ca.SX, order: int = 4) -> TaylorFlow:
        """The flow of order ``order``, or less where the right-hand side is not smooth (:func:`smooth_order`)."""
        flow = cls(x, p, rhs, smooth_order(x, p, rhs, order))
        order = flow.order
        object.__setattr__(flow, "_lie", flow._lie_derivatives(order + 1))
        f = ca.Function("rhs", [x, p], [rhs])
        object.__setattr__(flow, "_rhs", Program.of(f))
        top = ca.Function("lie_top", [x, p], [flow._lie[order + 1]])
        object.__setattr__(flow, "_top", Program.of(top))
        return flow

    def _lie_derivatives(self, n: int) -> list[ca.SX]:
        lie = [self.x]
        for _ in range(n):
            lie.append(ca.mtimes(ca.jacobian(lie[-1], self.x), self.rhs))
        return lie

    def polynomial(self, x0: ca.SX, p: ca.SX, T: float) -> ca.SX:
        """The Taylor polynomial of x(T) in the expressions ``x0`` and ``p`` (T a number)."""
        terms = [self._lie[k] * (T**k / float(np.prod(range(1, k + 1)))) for k in range(self.order + 1)]
        poly = sum(terms[1:], terms[0])
        return ca.substitute([poly], [self.x, self.p], [x0, p])[0]

    def a_priori(self, X: Box, P: Sequence[Box], T: float) -> tuple[Box, np.ndarray]:
        """An enclosure E of every trajectory from ``X`` over [0, T] (per box), and where it was found.

        ``X`` and each of ``P`` have the state's (the parameters') entries as first axis, boxes after.
        Returns (E, ok): where ``ok`` is False the iteration found none (E is then the whole line).
        """
        span = Box.of(np.zeros_like(X.lo[:1]), np.full_like(X.hi[:1], T))  # [0, T]
        E = Box(X.lo.copy(), X.hi.copy())
        ok = np.zeros(X.lo.shape[1:], dtype=bool)
        pbox = _stack(P, X.lo.shape[1:])
        for _ in range(PICARD_ITERATIONS):
            f = enclose(self._rhs, [E, pbox])[0]
            step = _mul(span, f)
            new = Box(down(X.lo + step.lo), up(X.hi + step.hi))
            inside = np.all((new.lo > E.lo) & (new.hi < E.hi), axis=0)
            ok |= inside
            if np.all(ok):
                break
            w = E.hi - E.lo
            grow = PICARD_INFLATE * np.maximum(w, new.hi - new.lo) + 1e-12 * np.maximum(np.abs(E.lo), np.abs(E.hi))
            lo = np.where(ok, E.lo, np.minimum(E.lo, new.lo) - grow - 1e-300)
            hi = np.where(ok, E.hi, np.maximum(E.hi, new.hi) + grow + 1e-300)
            E = Box(lo, hi)
            if not np.all(np.isfinite(E.lo[:, ~ok]) & np.isfinite(E.hi[:, ~ok])):
                break
        return Box(np.where(ok, E.lo, -np.inf), np.where(ok, E.hi, np.inf)), ok

    def remainder(self, X: Box, P: Sequence[Box], T: float) -> Box:
        """The Lagrange remainder of the order-K polynomial over [0, T] from every state of ``X`` (per box)."""
        E, ok = self.a_priori(X, P, T)
        top = enclose(self._top, [E, _stack(P, X.lo.shape[1:])])[0]
        c_lo, c_hi = 1.0, 1.0
        for j in range(1, self.order + 2):  # [T^k / k!], k = K + 1, rounded outward (T, j > 0)
            c_lo = float(down(np.array(down(np.array(c_lo * T)) / j)))
            c_hi = float(up(np.array(up(np.array(c_hi * T)) / j)))
        r = _mul(Box.of(np.full_like(top.lo, c_lo), np.full_like(top.hi, c_hi)), top)
        lo, hi = r.lo, r.hi
        bad = ~ok | ~np.isfinite(lo) | ~np.isfinite(hi)
        return Box(np.where(bad, -np.inf, lo), np.where(bad, np.inf, hi))


def _rough(f: ca.Function, ops: frozenset[str]) -> bool:
    """Has ``f`` an operation of ``ops`` other than the shared tanh's sign and |x| (continuous_signs: analytic)?"""
    from .program import OP_NAMES  # noqa: PLC0415

    good = continuous_signs(f)
    tanh_args = {f.instruction_input(k)[0] for k in good}
    for k in range(f.n_instructions()):
        op = OP_NAMES.get(f.instruction_id(k), "?")
        if op not in ops or k in good:
            continue
        if op == "fabs" and f.instruction_input(k)[0] in tanh_args:
            continue  # the |x| of a tanh's expm1(-2 |x|)
        return True
    return False


def smooth_order(x: ca.SX, p: ca.SX, rhs: ca.SX, order: int) -> int:
    """``order``, for a right-hand side without kinks or jumps; else the largest ``K <= order`` whose Lie
    derivatives ``f^{[1]} .. f^{[K]}`` have no jump (0 when ``f`` itself jumps): see the module."""
    if not _rough(ca.Function("rhs", [x, p], [rhs]), KINKS | JUMPS):
        return order
    lie = x
    for k in range(1, order + 1):
        lie = ca.mtimes(ca.jacobian(lie, x), rhs)
        if _rough(ca.Function("lie", [x, p], [lie]), JUMPS):
            return k - 1
    return order


def _stack(P: Sequence[Box], shape: tuple[int, ...]) -> Box:
    if not P:
        return Box.of(np.zeros((0, *shape)))
    lo = np.concatenate([np.broadcast_to(b.lo, (b.lo.shape[0], *shape)) for b in P])
    hi = np.concatenate([np.broadcast_to(b.hi, (b.hi.shape[0], *shape)) for b in P])
    return Box(lo, hi)


def _mul(a: Box, b: Box) -> Box:
    with np.errstate(invalid="ignore"):  # 0 * inf: 0, below (an exact zero times an unbounded interval)
        p = np.stack([a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi])
    p = np.where(np.isnan(p), 0.0, p)
    return Box(down(p.min(axis=0)), up(p.max(axis=0)))
