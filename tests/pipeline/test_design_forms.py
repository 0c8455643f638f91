"""Every library function that takes a design takes it in every form: a name, a path, a Spec or a Derivation.

Each call is made with the four forms of one design and must end the same way: the same value, or
the same error at the same point after the design was read (an option checked once the spec is
known). On main before this test, ``run_mcu``, ``run_campaign`` and ``tune`` raised TypeError or
AttributeError for a Derivation.
"""

from pathlib import Path

import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.core.errors import SpecError
from adaptive_of.experiments.montecarlo import CampaignSpec
from adaptive_of.experiments.tuning import TuneSpec

NO_TARGET = "scalar_stabilization"
TARGET = "pendulum"


def _forms(name: str) -> dict[str, object]:
    return {
        "name": name,
        "path": Path(aof.designs_path(name)),
        "spec": aof.load_spec(name),
        "derivation": aof.derive(name),
    }


@pytest.fixture(scope="module")
def forms():
    return {NO_TARGET: _forms(NO_TARGET), TARGET: _forms(TARGET)}


def _outcome(call, design) -> str:
    try:
        value = call(design)
    except (SpecError, aof.AdaptiveOfError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return repr(value)


#: (function, design, call): each ends after the design is read, cheaply; the outcome is compared across forms
CALLS = [
    ("derive", NO_TARGET, lambda d: aof.derive(d).passed),
    ("generate_c", TARGET, lambda d: aof.generate_c(d, real="quad")),
    ("export_fmu", NO_TARGET, lambda d: aof.export_fmu(d, "/nonexistent/aof-never-written")),
    ("to_control", TARGET, lambda d: [float(v) for v in aof.to_control(d).x0]),
    ("simulate", NO_TARGET, lambda d: float(np.round(aof.simulate(d, t_end=0.05)["x1"][-1], 12))),
    ("run_all", TARGET, lambda d: aof.run_all(d, t_end=-1.0)),
    ("compare", TARGET, lambda d: aof.compare(d)),
    ("certify", NO_TARGET, lambda d: aof.certify(d)),
    ("prove_c", NO_TARGET, lambda d: aof.prove_c(d)),
    ("run_mcu", TARGET, lambda d: aof.run_mcu(d, "cortex-m4f", 1000.0)),
    ("misra_report", TARGET, lambda d: aof.misra_report(d, real="quad")),
    ("run_campaign", TARGET, lambda d: aof.run_campaign(CampaignSpec(d, 1, vary=(("nope", 5.0),)), progress=False)),
    ("tune", TARGET, lambda d: aof.tune(TuneSpec(d, runs=1, vary=(("nope", 5.0),)), progress=False)),
]


@pytest.mark.parametrize("function, design, call", CALLS, ids=[c[0] for c in CALLS])
def test_every_form_of_a_design_gives_the_same_outcome(forms, function, design, call):
    outcomes = {kind: _outcome(call, d) for kind, d in forms[design].items()}
    assert len(set(outcomes.values())) == 1, outcomes
    assert "TypeError" not in outcomes["derivation"] and "AttributeError" not in outcomes["derivation"]


@pytest.mark.parametrize("function, design, call", CALLS, ids=[c[0] for c in CALLS])
def test_an_object_that_is_no_design_is_a_one_line_spec_error(function, design, call):
    with pytest.raises(SpecError, match="a design is a built-in name, a spec path, a Spec or a Derivation, got int"):
        call(42)


def test_tune_of_a_spec_without_a_file_says_to_give_its_path():
    spec = aof.parse_spec(Path(aof.designs_path(TARGET)).read_text())  # the same text, from a string
    with pytest.raises(SpecError, match="give the file's path"):
        aof.tune(TuneSpec(spec, runs=1), progress=False)
