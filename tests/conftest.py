"""Shared helpers: specs with [laws] overrides or edited values, and running the CLI in-process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adaptive_of.cli import main
from adaptive_of.spec.reader import DESIGNS_DIR

BUILTINS = ("scalar_stabilization", "scalar_tracking", "coupled3", "cmg_rotor")  # the report's four designs
#: the built-ins of the scope extensions of the equations class (issue 20)
SCOPE_BUILTINS = ("ship_heading", "underwater_drag", "pendulum_gravity_known", "maglev", "two_mass_springs")
# and the user plants: the pendulum in radians, the equations-class examples that design
# and the rotor with the sigma-modification (six checks: lyapunov_bound besides the five)
ALL_BUILTINS = (
    *BUILTINS,
    "pendulum",
    "pendulum_eq",
    "mass_spring_damper",
    "cmg_rotor_robust",
    "attitude_ratefree",
    "coupled2",
    *SCOPE_BUILTINS,
)
EXIT_1_BUILTINS = ("attitude", "two_link_arm")  # equations the method does not cover: the term is named
SPECS = Path(__file__).parent / "specs"
#: The work (boxes enclosed by all of a certificate's proofs, ``proof.work``: a count, the same on any machine) that
#: issue 32's "the proof for each built-in under 60 s on this machine" stands for in the tests, which assert no
#: seconds (the machine is shared): cmg_rotor, the heaviest per box of the one-axis built-ins, enclosed 6759 in
#: 18.9 s of proof at load 2.6 (``bench --only proof`` prints every built-in's seconds), so 60 s is about 21,000
#: boxes there; this count leaves 1.8 x for a machine twice as loaded.
PROOF_WORK_60S = 12_000
#: ... and per built-in whose boxes are heavier: coupled2's (two axes, 26 dimensions with the inputs) cost about three
#: times cmg_rotor's, 8112 boxes in 48-60 s of proof at load 1-1.3 (``bench --only proof``).
PROOF_WORK_60S_OF = {"coupled2": 9_000}


def spec_text(name: str, replace: dict[str, str] | None = None, laws: dict | None = None) -> str:
    """A built-in spec's text with exact line replacements and an appended [laws] table."""
    text = (DESIGNS_DIR / f"{name}.toml").read_text()
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    if laws:
        text += "\n[laws]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in laws.items())
    return text


@pytest.fixture
def make_spec(tmp_path):
    def make(name: str, replace: dict[str, str] | None = None, laws: dict | None = None) -> str:
        path = tmp_path / f"{name}_variant.toml"
        path.write_text(spec_text(name, replace, laws))
        return str(path)

    return make


@pytest.fixture
def cli(capsys):
    """Run ``adaptive-of ARGS`` in-process: (exit code, stdout, stderr)."""

    def run(*args: str) -> tuple[int, str, str]:
        try:
            rc = main(list(args))
        except SystemExit as exc:  # argparse usage errors
            rc = exc.code
        out = capsys.readouterr()
        return rc, out.out, out.err

    return run
