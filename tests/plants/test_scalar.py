"""The scalar class (report Ch. 2): its reader, its plant model and its claims, against independent numbers."""

import math

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.plants import claims as claim_helpers

from ..conftest import spec_text

SCALAR = aof.plant_class("scalar")


def test_the_model_is_the_spec_s_equation():
    text = spec_text("scalar_stabilization", {'f = "x1"': 'f = ["sin(x1)", "x1**3"]'})
    text = text.replace("gamma = [1.0, 1.0]", "gamma = [1.0, 1.0, 1.0]").replace(
        "theta_hat = [0.0, 0.0]", "theta_hat = [0.0, 0.0, 0.0]"
    )
    text = text.replace("[unknowns]\n", "[unknowns]\ntheta_3 = { true = 0.5, upper = 3.0 }\n")
    text = text.replace("theta_2 = { true = 2.0, upper = 3.0 }", "theta_2 = { true = -1.5 }")
    spec = aof.parse_spec(text, "three.toml")
    m = SCALAR.model(spec)
    th = [u.true for u in (spec.unknowns["theta_1"], spec.unknowns["theta_2"], spec.unknowns["theta_3"])]
    rng = np.random.default_rng(1)
    import casadi as ca

    f = ca.Function("a", [m.x1, m.x2, m.u, m.p], [m.accel])
    for x1, x2, u in rng.uniform(-2, 2, size=(20, 3)):
        want = th[0] * math.sin(x1) + th[1] * x1**3 + th[2] * x2 + u  # the spec's plant, by hand
        assert float(f(x1, x2, u, m.p_values)) == pytest.approx(want, rel=1e-14, abs=1e-14)
    # every unknown of the design is a parameter of the model, by the model's own mapping
    assert set(m.unknowns) == {"theta_1", "theta_2", "theta_3"}


@pytest.mark.parametrize(
    ("f", "message"),
    [("42", "expected a string"), ("[]", "non-empty array"), ("[1, 2]", "expression strings")],
)
def test_a_malformed_regressor_names_plant_f(f, message):
    text = spec_text("scalar_stabilization", {'f = "x1"': f"f = {f}"})
    with pytest.raises(aof.SpecError, match=message) as exc:
        aof.parse_spec(text, "bad.toml")
    assert "plant.f" in str(exc.value)


def test_only_the_shipped_spec_names_its_report_figure():
    spec = aof.load_spec("scalar_stabilization")
    assert SCALAR.figure_ref(spec, "run") == "Fig. 2.3" and SCALAR.figure_ref(spec, "modes") is None
    copy = aof.parse_spec(spec_text("scalar_stabilization", {"eta = 5.0": "eta = 5.5"}), "mine.toml")
    assert SCALAR.figure_ref(copy, "run") is None


class _Run:
    """A run as the claims read it: columns and the encoder's scale."""

    def __init__(self, counts: np.ndarray, r1: np.ndarray | None = None):
        t = np.linspace(0.0, 2.0, len(counts))
        self.columns = {"t": t, "counts": counts.astype(float)}
        if r1 is not None:
            self.columns["r1"] = r1
        self.counts_per_unit = 100.0


def test_the_position_claim_measures_the_last_second_in_counts():
    counts = np.zeros(201)
    counts[150] = 3.0  # one excursion of 3 counts at 1.5 s, inside the last second
    held = claim_helpers.claim_position_settles(_Run(counts), "here", 2.0)
    assert not held.holds and "3 counts" in held.value
    counts[150] = 2.0
    assert claim_helpers.claim_position_settles(_Run(counts), "here", 2.0).holds
    counts[50] = 50.0  # before the last second: not counted
    assert claim_helpers.claim_position_settles(_Run(counts), "here", 2.0).holds
    # tracking: against floor(r1 * counts per unit)
    r1 = np.full(201, 0.5)  # 50 counts
    assert claim_helpers.claim_position_settles(_Run(np.full(201, 52.0), r1), "here", 2.0).holds
    assert not claim_helpers.claim_position_settles(_Run(np.full(201, 53.0), r1), "here", 2.0).holds
