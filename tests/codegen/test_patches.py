"""The patches codegen applies to CasADi's C, and the template renderer, each on its own input."""

import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from adaptive_of.codegen.sources import c_literal, casadi_code, law_code, mark_unused_parameters, render, to_float

CASADI_LIKE = (
    "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, "
    + """int m) {
  casadi_real a0;
  a0=arg[0] ? arg[0][0] : 0;
  if (res[0]!=0) res[0][0]=tanh(a0)*0.1;
  return 0;
}
"""
)


def test_patch_1_marks_exactly_the_unused_parameters():
    out = mark_unused_parameters(CASADI_LIKE)
    assert re.findall(r"\(void\)(\w+);", out) == ["iw", "w", "m"]  # arg and res are used
    assert out.replace("\n  (void)iw;\n  (void)w;\n  (void)m;", "") == CASADI_LIKE


def test_patch_2_float_rounds_each_literal_once_and_calls_float_libm():
    out = to_float(CASADI_LIKE)
    assert "tanhf(a0)*0.100000001f" in out and "tanh(" not in out
    assert "arg[0][0]" in out and "res[0][0]" in out  # indices are not literals
    for value in (0.1, 1 / 3, 2.0, 1e-30, 3.0e38, 6667.0):
        text = c_literal(value, "float")
        assert text.endswith("f") and np.float32(float(text[:-1])) == np.float32(value), value
    assert c_literal(0.1, "double") == "0.1" and c_literal(2.0, "double") == "2.0"


def test_render_drops_empty_optional_lines_and_refuses_a_missing_value(tmp_path, monkeypatch):
    from adaptive_of.codegen import sources as codegen

    (tmp_path / "t.tmpl").write_text("a ${x}\n${opt}\nb\n")
    monkeypatch.setattr(codegen, "TEMPLATES", tmp_path)
    assert render("t.tmpl", x=1, opt="") == "a 1\nb\n"
    assert render("t.tmpl", x=1, opt="  mid") == "a 1\n  mid\nb\n"
    with pytest.raises(KeyError):
        render("t.tmpl", x=1)


DRIVER = """#include <stdio.h>
#include <stdlib.h>
int toy_law(const double **arg, double **res, int *iw, double *w, int mem);
int main(int argc, char **argv) {
  double x[2], u[2] = {0, 0}, v = 0;
  const double *arg[1];
  double *res[2];
  int i;
  (void)argc;
  for (i = 0; i < 2; ++i) x[i] = strtod(argv[1 + i], NULL);
  arg[0] = x;
  res[0] = u;
  res[1] = &v;
  toy_law(arg, res, NULL, NULL, 0);
  printf("%a %a %a\\n", u[0], u[1], v);
  return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_patch_3_the_cut_law_file_computes_what_casadi_s_whole_file_computes(tmp_path):
    """CasADi's file and the cut one, compiled apart: the same bits on the same inputs; the queries gone."""
    x = ca.SX.sym("x", 2)
    fun = ca.Function("toy_law", [x], [ca.vertcat(ca.fabs(x[0]) * x[1], x[0] ** 2), ca.fmax(ca.tanh(x[1]), 0.25)])
    code, _ = casadi_code(fun, "double")
    cut = law_code(code, "toy_law")
    assert "toy_law_sparsity_in" in code and "toy_law_sparsity_in" not in cut and "CASADI_PREFIX" not in cut
    assert re.search(r"^static casadi_real toy_law_fabs\(", cut, re.M) and "#if __STDC_VERSION__" not in cut
    (tmp_path / "whole.c").write_text(code)
    (tmp_path / "cut.c").write_text("#include <math.h>\n#include <stddef.h>\n#define casadi_real double\n"
                                    "#define casadi_int int\n" + cut)  # fmt: skip
    (tmp_path / "main.c").write_text(DRIVER)
    outs = {}
    for name in ("whole", "cut"):
        exe = tmp_path / name
        subprocess.run(["gcc", "-std=c99", "-O2", "-o", str(exe), str(tmp_path / f"{name}.c"), str(tmp_path / "main.c"),
                        "-lm"], check=True)  # fmt: skip
        outs[name] = [subprocess.run([str(exe), a, b], capture_output=True, text=True, check=True).stdout
                      for a, b in (("-1.5", "0.3"), ("2.0", "-4.0"), ("0.1", "1e-3"))]  # fmt: skip
    assert outs["whole"] == outs["cut"]
    assert float.fromhex(outs["cut"][0].split()[0]) == 1.5 * 0.3
