"""The one escaping layer: every text that leaves the tool (C, XML, Markdown, JSON, CSV, a terminal) passes here.

User-controlled text (a spec's path, title or name, an output folder) reaches generated code,
a model description, a report or a message only through one of these functions, one per
context. Each returns text that cannot leave its context (close a comment, end a string,
open a tag, start a formula) and shows every character it could not keep as ``\\uXXXX``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import unicodedata
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

#: The characters a C comment, a C string and a provenance name keep as they are: printable ASCII.
_PRINTABLE_ASCII = frozenset(chr(c) for c in range(0x20, 0x7F))


def _shown(ch: str) -> str:
    """A character written as its code point, visibly: ``\\u202e``, ``\\U0001f600``."""
    code = ord(ch)
    return f"\\u{code:04x}" if code <= 0xFFFF else f"\\U{code:08x}"


def _invisible(ch: str) -> bool:
    """Control, format (the bidirectional overrides U+202A..U+202E, U+2066..U+2069), separator or unassigned."""
    return unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp")


def c_comment(text: str) -> str:
    """``text`` for the inside of a ``/* ... */`` comment: one line of printable ASCII that cannot close it.

    Backslashes are doubled (a ``\\uXXXX`` shown is then unambiguous), ``*/`` and ``/*`` are split
    by a space and ``??`` (a trigraph's start) by a backslash; everything else not printable ASCII
    (newlines, control characters, U+202E, any non-ASCII letter) is shown as ``\\uXXXX``.
    """
    out = []
    for ch in text:
        if ch == "\\":
            out.append("\\\\")
        elif ch in _PRINTABLE_ASCII:
            out.append(ch)
        else:
            out.append(_shown(ch))
    s = "".join(out)
    while "*/" in s or "/*" in s:
        s = s.replace("*/", "* /").replace("/*", "/ *")
    return s.replace("??", "?\\?")


def c_string(text: str) -> str:
    """A C string literal (quotes included) whose value is ``text``'s UTF-8 bytes.

    Printable ASCII is kept except ``"`` and ``\\`` (escaped); every other byte is a three-digit
    octal escape (never hexadecimal: a following digit would join it); ``??`` is written
    ``?\\?`` so that no trigraph forms.
    """
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ch in _PRINTABLE_ASCII:
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out).replace("??", "?\\?") + '"'


def _xml_allowed(ch: str) -> bool:
    """A character XML 1.0 allows in a document (``Char``), and not invisible (bidi controls are shown)."""
    code = ord(ch)
    if ch in "\t\n\r":
        return True
    if not (0x20 <= code <= 0xD7FF or 0xE000 <= code <= 0xFFFD or 0x10000 <= code <= 0x10FFFF):
        return False
    return not _invisible(ch)


def xml_text(text: str) -> str:
    """``text`` as XML character data: ``& < >`` as entities, characters XML 1.0 forbids shown as ``\\uXXXX``."""
    out = []
    for ch in text:
        if ch == "&":
            out.append("&amp;")
        elif ch == "<":
            out.append("&lt;")
        elif ch == ">":
            out.append("&gt;")
        elif ch in "\t\n\r" or _xml_allowed(ch):
            out.append(ch)
        else:
            out.append(_shown(ch))
    return "".join(out)


def xml_attr(text: str) -> str:
    """``text`` as a double-quoted XML attribute value (quotes included).

    As :func:`xml_text`, with ``"`` as ``&quot;`` and tab, newline and carriage return as character
    references (an attribute's value would otherwise be normalised to spaces).
    """
    body = xml_text(text).replace('"', "&quot;")
    return '"' + body.replace("\t", "&#9;").replace("\n", "&#10;").replace("\r", "&#13;") + '"'


_MARKDOWN_SPECIAL = frozenset("\\`*_{}[]()<>#+-.!|~$&")


def markdown(text: str) -> str:
    """``text`` as inline Markdown that renders as the text itself: one line, no markup, no HTML, no math.

    Every character with a meaning in Markdown (``* _ [ ] ( ) # | ` $ <`` ...) is backslash-escaped,
    line breaks become spaces and invisible characters are shown as ``\\uXXXX``.
    """
    out = []
    for ch in text:
        if ch in "\n\r\t":
            out.append(" ")
        elif ch in _MARKDOWN_SPECIAL:
            out.append("\\" + ch)
        elif _invisible(ch):
            out.append(_shown(ch))
        else:
            out.append(ch)
    return "".join(out)


def terminal(text: str) -> str:
    """``text`` for one line of a terminal: whitespace runs as one space, other control characters shown."""
    out = []
    for ch in " ".join(text.split()):
        out.append(_shown(ch) if _invisible(ch) else ch)
    return "".join(out)


def finite(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, +-inf) replaced by None, recursively; numpy scalars as Python's.

    Mappings become dicts, tuples and lists lists; other values are returned as they are.
    """
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    item = getattr(value, "item", None)  # a numpy scalar (or a 0-d array)
    if callable(item) and getattr(value, "shape", None) == ():
        return finite(item())
    tolist = getattr(value, "tolist", None)  # a numpy array
    if callable(tolist):
        return finite(tolist())
    return value


def json_text(value: Any, indent: int | None = 2, default: Any = None) -> str:
    """JSON of ``value`` that every parser reads: finite numbers only, ``null`` where a number is not finite.

    ``default``: as :func:`json.dumps` (for values JSON has no type for, e.g. ``str``).
    """
    return json.dumps(finite(value), indent=indent, allow_nan=False, default=default)


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan)", re.I)


def csv_cell(value: Any) -> str:
    """The text of one CSV cell (the csv module quotes it): numbers as ``repr``, None empty, booleans 1 / 0.

    A text cell that a spreadsheet would run as a formula (starting with ``= + - @``) and is not a
    number is prefixed with ``'``; invisible characters (tab, line breaks included) are shown.
    """
    kind = type(value)
    if kind is float:  # the common cells first: a campaign writes millions
        return repr(value)
    if kind is bool:
        return "1" if value else "0"
    if kind is int:
        return str(value)
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(float(value))  # numpy's own repr is np.float64(...)
    if isinstance(value, int):
        return str(int(value))
    text = "".join(_shown(ch) if _invisible(ch) else ch for ch in str(value))
    if text[:1] in ("=", "+", "-", "@") and not _NUMBER.fullmatch(text):
        text = "'" + text
    return text


def safe_name(path_or_name: str | PurePath, limit: int = 64) -> str:
    """A file's name reduced to ``[A-Za-z0-9._-]`` (others as ``_``) and at most ``limit`` characters.

    Provenance names a spec by this and its hash: no folder, nothing a context could read as syntax.
    """
    name = PurePath(str(path_or_name)).name or str(path_or_name)
    name = re.sub(r"[^A-Za-z0-9._-]", "_", name)
    if len(name) > limit:
        digest = hashlib.sha256(name.encode()).hexdigest()[:8]
        name = name[: limit - 9] + "-" + digest
    return name or "_"
