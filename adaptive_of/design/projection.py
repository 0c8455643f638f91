r"""A parameter projection of an update law onto a box (beyond the report), and its term in V-dot.

For an estimate :math:`\hat\theta` with update :math:`\tau` and the box :math:`[a, b]` of the spec's
``[design] projection``, the law is

.. math:: \dot{\hat\theta} = \operatorname{Proj}(\hat\theta, \tau) = \tau - h_+(\hat\theta)\max(\tau, 0)
   - h_-(\hat\theta)\min(\tau, 0),

:math:`h_+ = \operatorname{clip}((\hat\theta - b_\circ)/\delta, 0, 1)`, :math:`h_- =
\operatorname{clip}((a_\circ - \hat\theta)/\delta, 0, 1)`, the layer :math:`\delta` = :data:`LAYER` of the
box's width inside it (:math:`a_\circ = a + \delta`, :math:`b_\circ = b - \delta`). Lipschitz in both
arguments; outward updates fade to 0 across the layer, so :math:`\hat\theta` never leaves :math:`[a, b]`.
With :math:`V = \dots + w \tilde\theta^2/2`, V-dot gains :math:`w\tilde\theta(\operatorname{Proj} - \tau)`,
which is :math:`\le 0` whenever the true value lies in :math:`[a_\circ, b_\circ]`: :math:`h_+ > 0` only
where :math:`\hat\theta > b_\circ \ge \theta^*` (and then :math:`-\tilde\theta h_+ \max(\tau, 0) \le 0`),
:math:`h_- > 0` only where :math:`\hat\theta < a_\circ \le \theta^*`. The prover checks the law's form,
that lemma and the true value's place (:class:`Projected`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

#: The projection's transition layer, as a share of the box's width on each side inside it.
LAYER = 0.05


def layer(lo: float, hi: float) -> tuple[float, float, float]:
    """The inner box (a + delta, b - delta) and delta of the box [lo, hi]."""
    delta = LAYER * (hi - lo)
    return lo + delta, hi - delta, delta


def projected(theta: ca.SX, tau: ca.SX, lo: float, hi: float) -> ca.SX:
    """Proj(theta, tau) onto [lo, hi] (a parameter projection, beyond the report; the module docstring)."""
    a_in, b_in, delta = layer(lo, hi)
    h_up = ca.fmin(ca.fmax((theta - b_in) / delta, 0.0), 1.0)
    h_lo = ca.fmin(ca.fmax((a_in - theta) / delta, 0.0), 1.0)
    return tau - h_up * ca.fmax(tau, 0.0) - h_lo * ca.fmin(tau, 0.0)


@dataclass(frozen=True, eq=False)
class Projected:
    r"""The term :math:`\sum_k w_k \tilde\theta_k (\operatorname{Proj}_k - \tau_k)` of V-dot; nonpositive when each
    true value lies in its inner box and each weight is positive over the known bounds."""

    weights: tuple[ca.SX, ...]
    estimates: tuple[ca.SX, ...]
    truths: tuple[ca.SX, ...]
    taus: tuple[ca.SX, ...]
    laws: tuple[ca.SX, ...]  # Proj_k as the design wrote it (the checker rebuilds it from the box)
    box: tuple[tuple[float, float], ...]

    @property
    def part(self) -> ca.SX:
        """The term in V-dot."""
        return sum(
            (
                self.weights[k] * (self.estimates[k] - self.truths[k]) * (self.laws[k] - self.taus[k])
                for k in range(len(self.box))
            ),
            ca.SX(0),
        )


def projection_term(weights: Sequence[ca.SX], estimates: Sequence[ca.SX], truths: Sequence[ca.SX],
                    taus: Sequence[ca.SX], box: Sequence[tuple[float, float]]) -> Projected:  # fmt: skip
    """The laws Proj(estimate_k, tau_k) onto ``box`` and their term in V-dot."""
    laws = tuple(projected(e, t, lo, hi) for e, t, (lo, hi) in zip(estimates, taus, box, strict=True))
    return Projected(tuple(weights), tuple(estimates), tuple(truths), tuple(taus), laws,
                     tuple((float(a), float(b)) for a, b in box))  # fmt: skip
