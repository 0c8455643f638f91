"""The DAC's rule is written once in C (harness/aof_dac.h) and its Python twin (core.quantize.dac) agrees with it."""

import math
import shutil
import struct
import subprocess

import pytest

from adaptive_of.codegen import flags
from adaptive_of.core import quantize

CODEGEN = flags.HARNESS.parent
#: Where a tie is, where the float rounding of u + 0.5 bites, both limits, beyond them, the non-finite.
VALUES = [0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, 0.49999999999999994, -0.49999999999999994, 4503599627370495.5,
          99.5, 100.0, 100.49, 100.5, -99.5, -100.5, -101.0, 1e300, -1e300, math.inf, -math.inf, math.nan]  # fmt: skip


def test_the_rounding_rule_stands_once_in_the_c_sources():
    places = [
        str(p.relative_to(CODEGEN))
        for p in sorted(CODEGEN.rglob("*"))
        if p.is_file() and p.suffix in {".c", ".h", ".tmpl", ".cpp"}
        for line in p.read_text().splitlines()
        if "floor(u + 0.5)" in line
    ]
    assert places == ["harness/aof_dac.h"], places


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_the_python_twin_gives_the_c_rule_s_codes_bit_for_bit(tmp_path):
    (tmp_path / "aof_dac.h").write_text((flags.HARNESS / "aof_dac.h").read_text())
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include <string.h>\n#include <stdint.h>\n#include "aof_dac.h"\n'
        "int main(void) {\n  double u, lo, hi, code;\n  uint64_t bits;\n"
        "  while (fread(&u, sizeof u, 1, stdin) == 1 && fread(&lo, sizeof lo, 1, stdin) == 1 &&\n"
        "         fread(&hi, sizeof hi, 1, stdin) == 1) {\n"
        "    code = aof_dac(u, lo, hi);\n    memcpy(&bits, &code, sizeof bits);\n"
        '    printf("%016llx\\n", (unsigned long long)bits);\n  }\n  return 0;\n}\n'
    )
    exe = tmp_path / "dac"
    subprocess.run(["gcc", *flags.strict(), "-O2", "-o", str(exe), str(tmp_path / "main.c"), "-lm"], check=True)
    cases = [(u, lo, hi) for u in VALUES for lo, hi in ((-100.0, 100.0), (0.0, 4095.0), (-2048.0, 2047.0))]
    out = subprocess.run([str(exe)], input=b"".join(struct.pack("<3d", *c) for c in cases), capture_output=True,
                         check=True).stdout.decode().split()  # fmt: skip
    python = [struct.pack(">d", quantize.dac(u, hi, lo)).hex() for u, lo, hi in cases]
    assert out == python
