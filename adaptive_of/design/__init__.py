r"""The symbolic design: named CasADi definitions, the closed-loop field, the claims, and the I&I construction.

The interface other packages import (``from adaptive_of.design import NAME``; the architecture test forbids reaching
into a module from outside):

- ``build_references``: Add the spec's reference to the design.
- ``claims_with``: The Lyapunov and estimate claims of a design, with what a robust modification adds to them.
- ``Constraint``: One of the report's parameter conditions, evaluated on the spec's numbers.
- ``Decay``: A vanishing signal: ``d/dt signal == -rate * signal`` along the closed loop.
- ``Design``: A complete symbolic design, ready for verification, printing and code generation.
- ``DesignBuilder``: Builds a Design step by step: symbols, definitions, the closed-loop field, claims.
- ``EstimateClaim``: ``d/dt estimate == needed`` along the closed loop: what the Lyapunov argument requires.
- ``integrability_obstacle``: Why no beta(x1) with :math:`\partial\beta/\partial x_1 = g` exists, or None if one
  does.
- ``Lyapunov``: V, the claimed closed form of V-dot, and the decaying perturbation terms, if any.
- ``NegSquare``: The term ``-coef * |vec|^2``; nonpositive when coef > 0 over the known bounds.
- ``Projected``: The term :math:`\sum_k w_k \tilde\theta_k (\operatorname{Proj}_k - \tau_k)` of V-dot; nonpositive
  when each true value lies in its inner box and each weight is positive over the known bounds.
- ``PROJECTION_LAYER``: The projection's transition layer, as a share of the box's width on each side inside it.
- ``projected``: Proj(theta, tau) onto [lo, hi] (a parameter projection, beyond the report).
- ``projection_layer``: The inner box (a + delta, b - delta) and delta of the box [lo, hi].
- ``projection_term``: The laws Proj(estimate_k, tau_k) onto ``box`` and their term in V-dot.
- ``QuadForm``: The term ``-xi^T (A kron I_n) xi`` with xi = blocks stacked; A must be positive definite.
- ``REALIZABLE_KINDS``: Kinds the realizable check requires to be free of unmeasured signals.
- ``References``: r1..r4 as SX (placeholders, states or zeros) and their chain rule for the split.
- ``robust_constraints``: The discretisation condition of a sigma-modification: sigma T < 0.5 at the target's rate.
- ``scalar_split``: Split :math:`N = \frac{d}{dt}(\hat\theta + \beta)` for a scalar position x1.
- ``Sector``: The term ``-gain * s * (g(A) + g(B))`` with ``A + B == slope * s``; g is tanh unless given.
- ``sign_as_abs``: Write :math:`\operatorname{sign} u` as :math:`|u|/u`, so that :math:`u \operatorname{sign} u`
  (from :math:`(u|u|/2)' = |u|`) cancels to :math:`|u|`.
- ``target_gains``: Solve for the gains of the passivity-based target loop.
- ``tidy``: Expand, then collect on the transcendental atoms, for printing.
- ``zero_by_exponentials``: Is ``expr`` (with trigonometric or hyperbolic atoms) identically 0 once they are written
  as exponentials?
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "Constraint": "model",
    "Decay": "model",
    "Design": "model",
    "DesignBuilder": "model",
    "EstimateClaim": "model",
    "Lyapunov": "model",
    "NegSquare": "model",
    "PROJECTION_LAYER": "projection:LAYER",
    "Projected": "projection",
    "QuadForm": "model",
    "REALIZABLE_KINDS": "model",
    "References": "reference",
    "Sector": "model",
    "build_references": "reference",
    "claims_with": "model",
    "integrability_obstacle": "split",
    "projected": "projection",
    "projection_layer": "projection:layer",
    "projection_term": "projection",
    "robust_constraints": "model",
    "scalar_split": "split",
    "sign_as_abs": "split",
    "target_gains": "gains",
    "tidy": "split",
    "zero_by_exponentials": "split",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "Constraint",
    "Decay",
    "Design",
    "DesignBuilder",
    "EstimateClaim",
    "Lyapunov",
    "NegSquare",
    "PROJECTION_LAYER",
    "Projected",
    "QuadForm",
    "REALIZABLE_KINDS",
    "References",
    "Sector",
    "build_references",
    "claims_with",
    "integrability_obstacle",
    "projected",
    "projection_layer",
    "projection_term",
    "robust_constraints",
    "scalar_split",
    "sign_as_abs",
    "target_gains",
    "tidy",
    "zero_by_exponentials",
]
