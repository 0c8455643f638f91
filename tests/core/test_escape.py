"""The escaping layer, each context checked by the tool that reads it (gcc, an XML parser, json, csv)."""

import csv
import io
import json
import math
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from adaptive_of.core import escape

HOSTILE = [
    "plain",
    "a*/b/*c",
    "*/ int evil; /*",
    "x\n#include <stdlib.h>\n",
    "\x01\x02\x1b[31m",
    "\u202eevil\u202c",
    'quote " and \\ backslash',
    "??/ trigraph ??=",
    "<tag attr='1'>&amp;</tag>",
    "=cmd|' /C calc'!A0",
    "-1.5",
    "tab\there\rcr",
    "# heading *em* [link](x) `code` $x$ | pipe",
    "\ud800 lone surrogate",
    "emoji \U0001f600 and é",
]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_c_comment_and_string_hold_every_hostile_text_under_strict_gcc(tmp_path):
    lines = ["#include <string.h>", "int check(void);", "int check(void) {", "  int bad = 0;"]
    for i, text in enumerate(HOSTILE):
        lines.append(f"  /* {escape.c_comment(text)} */")
        want = ", ".join(str(b) for b in text.encode("utf-8", "surrogatepass")) if text != HOSTILE[13] else None
        if want is None:
            continue  # a lone surrogate has no UTF-8: c_string is given valid text only
        lines.append(f"  {{ static const unsigned char w{i}[] = {{{want}, 0}};")
        lines.append(f"    if (strcmp({escape.c_string(text)}, (const char *)w{i}) != 0) bad |= 1 << {i}; }}")
    lines += ["  return bad;", "}", "int main(void) { return check(); }"]
    src = tmp_path / "t.c"
    src.write_text("\n".join(lines) + "\n", encoding="ascii")  # ASCII only: nothing invisible reaches C
    exe = tmp_path / "t"
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wtrigraphs", "-trigraphs", "-Wcomment"]
    subprocess.run(["gcc", *flags, "-o", str(exe), str(src)], check=True, capture_output=True)
    assert subprocess.run([str(exe)]).returncode == 0  # every literal's value is the text's bytes


def test_c_comment_is_one_line_of_printable_ascii_that_cannot_close():
    for text in HOSTILE:
        out = escape.c_comment(text)
        assert "*/" not in out and "/*" not in out and "??" not in out
        assert all(0x20 <= ord(c) < 0x7F for c in out), out


def test_xml_text_and_attributes_parse_back_to_the_visible_text():
    for text in HOSTILE:
        doc = f"<a v={escape.xml_attr(text)}>{escape.xml_text(text)}</a>"
        root = ET.fromstring(doc)
        for got in (root.get("v"), root.text or ""):
            assert "\x01" not in got and "\u202e" not in got
            visible = "".join(c for c in text if c.isprintable() and c not in "\u202e\u202c" and c != "\ud800")
            assert all(ch in got for ch in visible)
    tab = escape.xml_attr("x\ty")
    assert ET.fromstring(f"<a v={tab}/>").get("v") == "x\ty"  # not normalised to a space


def test_markdown_escapes_every_markup_character():
    out = escape.markdown("# heading *em* [link](x) `code` $x$ | <b>")
    for ch in "#*[]()`$|<>":
        assert all(out[i - 1] == "\\" for i, c in enumerate(out) if c == ch)
    assert "\n" not in escape.markdown("a\nb") and "\\u202e" in escape.markdown("\u202e")


def test_json_holds_finite_numbers_only():
    value = {"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": np.float64("nan"), "d": np.int64(3),
             "e": np.array([1.0, np.nan]), "f": (True, None)}  # fmt: skip
    text = escape.json_text(value)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [None, None, 1.5], "c": None, "d": 3, "e": [1.0, None],
                                "f": [True, None]}  # fmt: skip


def test_csv_cells_round_trip_and_never_start_a_formula():
    cells = [escape.csv_cell(v) for v in [*HOSTILE[:13], None, True, 0.1, np.float64(2.5), 7]]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(cells)
    (row,) = list(csv.reader(io.StringIO(buf.getvalue())))
    assert row == cells and row[-5:] == ["", "1", "0.1", "2.5", "7"]
    assert row[9].startswith("'=") and row[10] == "-1.5"  # a formula is neutralised, a number is not
    assert "\t" not in row[11] and "\r" not in row[11]


def test_safe_name_keeps_no_folder_and_no_syntax():
    assert escape.safe_name("/a*/x\n#include/*evil\u202e.toml") == "_evil_.toml"
    assert escape.safe_name("cmg_rotor.toml") == "cmg_rotor.toml"
    long = escape.safe_name("x" * 300 + ".toml")
    assert len(long) == 64 and long != escape.safe_name("x" * 299 + ".toml")
    assert escape.terminal("a\x1b[2Jb\nc") == "a\\u001b[2Jb c"
