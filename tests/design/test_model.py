"""design: named definitions in dependency order; overrides that refer to each other are refused."""

import pytest

import adaptive_of as aof


def test_definitions_come_in_dependency_order():
    d = aof.derive("scalar_stabilization").design
    names = [x.name for x in d.definitions]
    for later, earlier in (("u", "beta_1"), ("s", "zdot"), ("theta_hat_1_dot", "beta_1")):
        assert names.index(earlier) < names.index(later)


def test_laws_that_refer_to_each_other_in_a_cycle_are_a_spec_error(make_spec):
    path = make_spec("scalar_stabilization", laws={"zdot": "s + x1", "s": "zdot - x2"})
    with pytest.raises(aof.SpecError, match="cycle"):
        aof.derive(path)


def test_an_override_of_an_unknown_law_names_the_laws(make_spec):
    with pytest.raises(aof.SpecError, match="no law named 'q'"):
        aof.derive(make_spec("scalar_stabilization", laws={"q": "x1"}))
