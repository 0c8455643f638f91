"""The optional [envelope] table of prove-c: read strictly, every bad key named."""

import pytest

import adaptive_of as aof
from adaptive_of.core.errors import SpecError

from ..conftest import spec_text


def with_envelope(body: str) -> aof.Spec:
    return aof.parse_spec(spec_text("pendulum") + "\n[envelope]\n" + body + "\n", "pendulum_envelope.toml")


def test_the_table_is_optional_and_read_as_declared():
    assert aof.load_spec("pendulum").envelope is None
    env = with_envelope("z = [-1.0, 2.0]\ntheta_hat_2 = [-3, 4]\nposition_counts = [-10, 500]\nspeed = 3.0\n"
                        "horizon_s = 60.0")  # fmt: skip
    assert dict(env.envelope.states) == {"z": (-1.0, 2.0), "theta_hat_2": (-3.0, 4.0)}
    assert env.envelope.position_counts == (-10.0, 500.0)
    assert (env.envelope.speed, env.envelope.horizon_s) == (3.0, 60.0)


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ("z = [2.0, 1.0]", "envelope.z"),
        ("z = [1.0]", "envelope.z"),
        ("z = [1.0, nan]", "envelope.z"),
        ("z = 'wide'", "envelope.z"),
        ("speed = -1.0", "envelope.speed"),
        ("horizon_s = 0.0", "envelope.horizon_s"),
        ("position_counts = [5, 5]", "envelope.position_counts"),
    ],
)
def test_a_bad_entry_is_named(body, key):
    with pytest.raises(SpecError, match=key.replace(".", r"\.")):
        with_envelope(body)
