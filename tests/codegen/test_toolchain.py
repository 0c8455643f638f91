"""Building the C target loop: once per content into the cache, reused, and a clear error when it cannot."""

import pytest

import adaptive_of as aof
from adaptive_of import plants
from adaptive_of.codegen.sources import generate
from adaptive_of.codegen.step import build_step
from adaptive_of.codegen.toolchain import BuildError, build_loop
from adaptive_of.core.errors import MissingToolError


@pytest.fixture
def generated():
    d = aof.derive("pendulum")
    return generate(build_step(d.design), d.spec, "double", plants.get("scalar").model(d.spec))


def test_the_loop_is_built_once_per_content_and_reused(generated, tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTIVE_OF_CACHE", str(tmp_path / "cache"))
    exe = build_loop(generated)
    stamp = exe.stat().st_mtime_ns
    assert build_loop(generated) == exe and exe.stat().st_mtime_ns == stamp
    changed = type(generated)(generated.folder, {**generated.files, "sim/extra.h": "/* other content */\n"})
    assert build_loop(changed) != exe  # different files, a different build
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.startswith(".")]  # no leftovers


def test_a_missing_compiler_is_one_clear_error(generated, tmp_path, monkeypatch):
    monkeypatch.setenv("ADAPTIVE_OF_CACHE", str(tmp_path / "cache"))
    with pytest.raises(MissingToolError, match="C compiler.*no-cc.*not an installed program"):
        build_loop(generated, cc=str(tmp_path / "no-cc"))
    assert not (tmp_path / "cache").exists()  # said before anything is written


def test_the_plant_is_needed(generated):
    controller_only = type(generated)(generated.folder, {k: v for k, v in generated.files.items() if "sim/" not in k})
    with pytest.raises(BuildError, match="simulated plant"):
        build_loop(controller_only)
