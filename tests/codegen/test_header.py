"""The firmware header: struct sizes as its comment states them, work arrays sized by CasADi, one step signature."""

import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import adaptive_of as aof
from adaptive_of.codegen.step import build_step
from adaptive_of.pipeline.loading import load_spec
from adaptive_of.pipeline.steps import build_design

from ..conftest import spec_text
from ..sim.test_twin import COUPLED3_TARGET

REPO = Path(__file__).resolve().parents[2]
GEN = REPO / "generated"
GAMMA = "gamma = [1e-7, 10.0, 1e-6]"
PROJECTION = {
    GAMMA: GAMMA + "\nprojection = [[0.0, 0.1], [0.0, 1.0e4], [0.1, 10.0]]",
    'name = "cmg_rotor"': 'name = "cmg_rotor_box"',
}
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


@pytest.fixture(scope="module")
def variants(tmp_path_factory):
    """Generated folders: the committed rotor, a projection box, coupled3 (3 positions), maglev (a domain)."""
    out = tmp_path_factory.mktemp("gen")
    coupled = aof.derive(aof.parse_spec(spec_text("coupled3") + COUPLED3_TARGET, "coupled3_target.toml"))
    boxed = aof.derive(aof.parse_spec(spec_text("cmg_rotor", PROJECTION), "cmg_rotor_box.toml"))
    aof.generate_c(coupled).write(out)
    aof.generate_c(boxed).write(out)
    aof.generate_c(aof.derive("maglev"), real="float", plant=False).write(out)
    folders = {f"cmg_rotor_{r}": GEN / f"cmg_rotor_{r}" for r in ("double", "float")}
    folders.update({p.name: p for p in sorted(out.iterdir())})
    return {"folders": folders, "derived": {"coupled3": coupled, "cmg_rotor_box": boxed}}


def _prefix(folder: Path) -> str:
    return folder.name.rsplit("_", 1)[0]


def _stated_sizes(header: str, prefix: str) -> dict[tuple[str, str], int]:
    """{(struct, abi): bytes} from the header's comment lines ``sizeof(NAME) = N B on LP64 ..., M B on ILP32``."""
    out = {}
    for struct in ("state", "work"):
        m = re.search(rf"sizeof\({prefix}_{struct}\)\s+= (\d+) B on LP64.*?, (\d+) B on ILP32", header)
        assert m, struct
        out[(struct, "LP64")], out[(struct, "ILP32")] = int(m.group(1)), int(m.group(2))
    return out


def _asserts(prefix: str, sizes: dict[tuple[str, str], int], abi: str, pointer: int) -> str:
    lines = [f'#include "{prefix}.h"', f'_Static_assert(sizeof(void *) == {pointer}, "not {abi}");']
    for struct in ("state", "work"):
        n = sizes[(struct, abi)]
        lines.append(f'_Static_assert(sizeof({prefix}_{struct}) == {n}, "{struct} is not {n} B on {abi}");')
    return "\n".join(lines) + "\n"


@needs_gcc
@pytest.mark.parametrize(
    "name", ["cmg_rotor_double", "cmg_rotor_float", "cmg_rotor_box_double", "coupled3_float", "maglev_float"]
)
def test_the_struct_sizes_in_the_comment_are_the_compilers(variants, name, tmp_path):
    """The host compiler (LP64) and, where installed, arm-none-eabi-gcc (ILP32) agree with the comment."""
    folder = variants["folders"][name]
    prefix = _prefix(folder)
    sizes = _stated_sizes((folder / f"{prefix}.h").read_text(), prefix)
    compilers = [("LP64", 8, ["gcc"])]
    if shutil.which("arm-none-eabi-gcc"):
        compilers.append(("ILP32", 4, ["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                                       "-mfpu=fpv4-sp-d16"]))  # fmt: skip
    for abi, pointer, cc in compilers:
        src = tmp_path / f"sizes_{abi}.c"
        src.write_text(_asserts(prefix, sizes, abi, pointer))
        res = subprocess.run([*cc, "-std=c11", "-Wall", "-Werror", f"-I{folder}", "-c", str(src), "-o",
                              str(tmp_path / f"{abi}.o")], capture_output=True, text=True)  # fmt: skip
        assert res.returncode == 0, res.stderr
    # the asserts do fail on a wrong number
    wrong = dict(sizes)
    wrong[("state", "LP64")] += 8
    (tmp_path / "wrong.c").write_text(_asserts(prefix, wrong, "LP64", 8))
    cmd = ["gcc", "-std=c11", f"-I{folder}", "-c", str(tmp_path / "wrong.c"), "-o", str(tmp_path / "w.o")]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode != 0 and "state is not" in res.stderr


def test_a_measured_gains_domain_fault_is_one_of_the_headers_fault_flags(variants):
    """maglev's FAULT_DOMAIN and its domain in counts sit with FAULT_NONFINITE; the rotor has neither."""
    header = (variants["folders"]["maglev_float"] / "maglev.h").read_text()
    flags = header.split("/* Fault flags (latched until maglev_init). */\n", 1)[1].split("\n\n", 1)[0]
    assert "#define MAGLEV_FAULT_NONFINITE 1u" in flags and "#define MAGLEV_FAULT_DOMAIN 2u" in flags
    # x1 > -a, a = 0.01 m at 1e6 counts/m: from -9999 counts, no upper end
    assert "#define MAGLEV_DOMAIN_LO INT64_C(-9999)" in flags and "MAGLEV_DOMAIN_HI INT64_C(" in flags
    source = (variants["folders"]["maglev_float"] / "maglev.c").read_text()
    assert source.count("s->fault |= MAGLEV_FAULT_DOMAIN;") == 1
    rotor = (variants["folders"]["cmg_rotor_double"] / "cmg_rotor.h").read_text()
    assert "FAULT_DOMAIN" not in rotor and "DOMAIN_LO" not in rotor


def _struct_body(header: str, name: str) -> str:
    m = re.search(r"typedef struct \{\n(.*?)\n\} " + name + ";", header, re.S)
    assert m, name
    return m.group(1)


@pytest.mark.parametrize("name", ["cmg_rotor_double", "cmg_rotor_box_double", "coupled3_float"])
def test_the_work_arrays_are_those_casadi_s_c_needs_and_apart_from_the_state(variants, name, tmp_path):
    """Sized from the _SZ_* macros of CasADi's own code generator, run here on the step Function."""
    folder = variants["folders"][name]
    prefix = _prefix(folder)
    design = build_design(load_spec(prefix)) if prefix == "cmg_rotor" else variants["derived"][prefix].design
    fun = build_step(design).function
    cg = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": True})
    cg.add(fun)
    cg.generate(str(tmp_path) + "/")
    casadi_h = (tmp_path / f"{fun.name()}.h").read_text()
    sz = {k: int(v) for k, v in re.findall(rf"#define {fun.name()}_SZ_(\w+) (\d+)", casadi_h)}
    header = (folder / f"{prefix}.h").read_text()
    work, state = _struct_body(header, f"{prefix}_work"), _struct_body(header, f"{prefix}_state")
    assert re.search(rf"\*arg\[{sz['ARG']}\];", work) and re.search(rf"\*res\[{sz['RES']}\];", work)
    for member, key in (("iw", "IW"), ("w", "W")):
        declared = re.search(rf"\b{member}\[(\d+)\];", work)
        assert (int(declared.group(1)) if declared else 0) == sz[key], member
    assert sz["W"] == 0 and fun.sz_w() > 0  # the virtual machine's work is not the C's
    members = set(re.findall(r"(\w+)(?:\[[^\]]*\])?;", state))
    assert {"xc", "est", "beta", "u", "fault", "position", "last_counts", "started"} <= members
    assert not members & {"arg", "res", "iw", "w", "xc_next", "comp_next", "dr1", "xc_lo", "xc_hi"}
    assert bool(re.search(r"\bxc_lo\[", work)) == (prefix == "cmg_rotor_box")


@pytest.mark.parametrize("name", ["cmg_rotor_float", "coupled3_double"])
def test_one_step_signature_for_one_position_or_several(variants, name):
    folder = variants["folders"][name]
    p = _prefix(folder)
    header = (folder / f"{p}.h").read_text()
    ny = int(re.search(rf"#define {p.upper()}_NY (\d+)", header).group(1))
    assert ny == (1 if p == "cmg_rotor" else 3)
    decl = f"void {p}_step({p}_state *s, const int32_t counts[{p.upper()}_NY], {p}_real u[{p.upper()}_NY]);"
    assert decl in header


def test_the_law_file_has_no_unused_casadi_interface(variants):
    for name, folder in variants["folders"].items():
        law = (folder / f"{_prefix(folder)}_law.c").read_text()
        for query in ("_sparsity_in", "_name_out", "_work_bytes", "_incref", "_checkout", "casadi_s0", "CASADI_PREFIX"):
            assert query not in law, (name, query)
        statics = re.findall(r"^static \w+ (\w+)\(", law, re.M)
        assert statics, name
        for fn in statics:  # every helper kept is called
            assert len(re.findall(rf"\b{fn}\(", law)) >= 2, (name, fn)


@needs_gcc
def test_the_projection_box_c_loop_equals_its_twin(variants):
    """The clamp block of the template, run: C loop and Python twin agree with the box active."""
    d = variants["derived"]["cmg_rotor_box"]
    c = aof.simulate(d, "c", 2.0)
    py = aof.simulate(d, "discrete", 2.0)
    assert list(c.columns) == list(py.columns)
    for col in c.columns:
        a, b = c[col], py[col]
        assert np.all(np.abs(a - b) <= 1e-9 * np.maximum(np.abs(b), 1.0)), col
    assert np.max(c["est_1"]) <= 0.1 and np.min(c["est_3"]) >= 0.1  # inside the box
