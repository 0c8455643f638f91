"""Procedure ``axes`` with a projection box: the projected update laws, their term in V-dot proved, the C inside it.

The remedy certify names for estimates that cross their declared bounds (a projection box) is real for the filtered
states' design too: the laws are Proj(theta_hat, tau) (design/projection.py), V-dot's extra term is proved <= 0 by
the prover, and the C loop's estimates stay in the box. Each check can fail: a box whose inner part misses the true
value fails the sign check, the lemma is checked in numbers independently of SymPy, the C run is measured.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.design import projected, projection_layer
from adaptive_of.sim import runs, state_column

from ..conftest import spec_text

GAMMA = "gamma = [50.0, 2000.0, 2000.0, 50.0, 50.0, 2000.0, 50.0]"
#: per estimate (c1, -k1, k2, m1, c2, -k2, m2): within the declared bounds and signs, each true value inside
BOX = "[[0.0, 1.0], [-25.0, 0.0], [0.0, 12.0], [0.5, 1.5], [0.0, 1.0], [-12.0, 0.0], [0.5, 3.0]]"


def _projected(box: str = BOX) -> aof.Spec:
    text = spec_text("two_mass_springs")
    text = "\n".join(line + (f"\nprojection = {box}" if line.startswith(GAMMA) else "") for line in text.splitlines())
    return aof.parse_spec(text, "two_mass_springs_projected.toml")


@pytest.fixture(scope="module")
def derived():
    return aof.derive(_projected())


def test_the_projected_laws_are_proved_and_the_term_signed(derived):
    assert derived.passed and len(derived.checks) == 5, derived.failed
    sign = next(c for c in derived.checks if c.name == "lyapunov_sign")
    assert "sum_k w_k (theta_hat_k - theta*_k)(Proj_k - tau_k) <= 0: lemma" in sign.detail and "proved" in sign.detail
    assert sign.detail.count("law = Proj(tau)") == 7 and "NOT" not in sign.detail
    law = derived.design.expanded("theta_hat_1_dot")
    assert ca.depends_on(law, derived.design.symbols.element("theta_hat_1").sx)  # the law sees its own estimate


def test_a_box_whose_inner_part_misses_the_true_value_is_not_signed():
    bad = BOX.replace("[0.0, 1.0], [-25.0, 0.0]", "[0.6, 1.0], [-25.0, 0.0]", 1)  # c1 = 0.5 below [0.62, 0.98]
    d = aof.derive(_projected(bad))
    sign = next(c for c in d.checks if c.name == "lyapunov_sign")
    assert not sign.passed and "its true value 0.5 is NOT inside" in sign.detail


def test_the_projection_lemma_in_numbers():
    """w theta_tilde (Proj - tau) <= 0 at random estimates, updates and true values in the inner box (CasADi's own
    evaluation, not the prover's SymPy), and Proj keeps outward updates out at the box's ends."""
    th, tau, star = ca.SX.sym("th"), ca.SX.sym("tau"), ca.SX.sym("star")
    lo, hi = -2.0, 3.0
    law = projected(th, tau, lo, hi)
    f = ca.Function("f", [th, tau, star], [(th - star) * (law - tau), law])
    rng = np.random.default_rng(0)
    a_in, b_in, _ = projection_layer(lo, hi)
    n = 20000
    T = rng.uniform(lo - 1.0, hi + 1.0, n)
    U = rng.normal(0.0, 10.0, n)
    S = rng.uniform(a_in, b_in, n)
    term, law = (np.asarray(v).ravel() for v in f.map(n)(T, U, S))
    assert np.max(term) <= 0.0 and np.min(term) < -1.0  # signed, and not trivially 0
    assert np.all(law[(T >= hi) & (U > 0)] <= 1e-12) and np.all(law[(T <= lo) & (U < 0)] >= -1e-12)
    inner = (T > a_in) & (T < b_in)
    assert np.array_equal(law[inner], U[inner])  # inside the inner box the law is the proved one, unchanged


def test_the_c_loop_keeps_the_estimates_in_the_box(derived):
    traj = runs.simulate(derived.design, "c", 60.0)
    box = _projected().design["projection"]
    for k, (lo, hi) in enumerate(box):
        col = np.asarray(traj[state_column(f"theta_hat_{k + 1}")])
        assert np.all(col >= lo) and np.all(col <= hi), (k, col.min(), col.max())
    assert np.max(np.abs(traj["x1_1"][-1000:])) < 1e-3  # and the loop settles


def _estimates_in_use(design, t_end: float = 60.0) -> dict[str, tuple[float, float]]:
    """The C loop's estimates in use (its est_k columns) over the second half of a run: what certify checks."""
    traj = runs.simulate(design, "c", t_end)
    keep = traj["t"] >= 0.5 * t_end
    return {f"theta_{k + 1}": (float(np.min(traj[f"est_{k + 1}"][keep])), float(np.max(traj[f"est_{k + 1}"][keep])))
            for k in range(7)}  # fmt: skip


def test_the_crossing_estimates_are_refused_naming_the_remedy_and_the_remedy_clears_them(derived):
    """two_mass_springs' unexcited estimates cross their declared signs (c1 >= 0, -k1 <= 0, -k2 <= 0): certify's
    refusal names the estimate, the bound and the projection box; with that box (above) none crosses. (The proof that
    follows does not succeed for this plant: docs/guide/certify.md, "What is not proven here".)"""
    from adaptive_of.verify.certificate_proof import crossings  # noqa: PLC0415 - certify's refusal, on its own

    plain = aof.derive("two_mass_springs")
    refusals = crossings(plain, _estimates_in_use(plain.design), "in the run")
    named = r"the estimate theta_1 \(c1 = .*\) reaches -[0-9.e-]+ in the run, beyond its declared lower bound 0: add a "
    assert any(re.search(named + r"projection box \(\[design\] projection", r) for r in refusals), refusals
    assert crossings(derived, _estimates_in_use(derived.design), "in the run") == []
