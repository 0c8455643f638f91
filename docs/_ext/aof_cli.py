"""The command reference of docs/guide/cli.md, generated from adaptive_of.cli.COMMANDS.

As a Sphinx extension, the page is built with the block generated afresh (so the site and ``--help``
agree by construction); as a script, ``python docs/_ext/aof_cli.py`` rewrites the block in the file
for readers of the Markdown (tests/test_cli.py fails when it is stale).
"""

from __future__ import annotations

import sys
from pathlib import Path

PAGE = Path(__file__).resolve().parents[1] / "guide" / "cli.md"


def with_reference(text: str) -> str:
    """``text`` with its generated block (between the markers) replaced by the table's."""
    from adaptive_of import cli

    begin, end = text.find(cli.REFERENCE_BEGIN), text.find(cli.REFERENCE_END)
    if begin < 0 or end < begin:
        raise ValueError(f"{PAGE}: no generated block (the lines {cli.REFERENCE_BEGIN!r} ... {cli.REFERENCE_END!r})")
    return text[:begin] + cli.reference() + text[end + len(cli.REFERENCE_END) :]


def _source_read(app, docname: str, source: list[str]) -> None:  # noqa: ANN001 - Sphinx's application
    if docname == "guide/cli":
        source[0] = with_reference(source[0])


def setup(app):  # noqa: ANN001, ANN201 - Sphinx's extension hook
    app.connect("source-read", _source_read)
    return {"parallel_read_safe": True}


if __name__ == "__main__":
    PAGE.write_text(with_reference(PAGE.read_text(encoding="utf-8")), encoding="utf-8")
    sys.exit(0)
