"""The two patches codegen applies to CasADi's C, and the template renderer, each on its own input."""

import re

import numpy as np
import pytest

from adaptive_of.codegen.sources import c_literal, mark_unused_parameters, render, to_float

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
