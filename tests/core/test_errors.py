"""errors: one line naming the file and the key, filled in where it was unknown."""

from adaptive_of.core.errors import AdaptiveOfError, ExprError, SpecError


def test_one_line_names_file_and_key():
    assert SpecError("missing key", "a.toml", "design.alpha").one_line() == "a.toml: design.alpha: missing key"
    assert SpecError("bad").one_line() == "bad"


def test_located_fills_only_what_is_unknown():
    e = ExprError("unknown symbol 'y'").located("b.toml", "plant.f")
    assert e.one_line() == "b.toml: plant.f: unknown symbol 'y'" and isinstance(e, SpecError)
    kept = SpecError("x", "first.toml", "k").located("other.toml", "other")
    assert kept.one_line() == "first.toml: k: x" and issubclass(SpecError, AdaptiveOfError)
