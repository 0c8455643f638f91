"""Fail when the built HTML would load anything from the network.

Scans every ``.html`` page under the build folder (default ``docs/_build/html``) for resources
that a browser loads by itself when it shows the page: ``<script src>``, ``<link href>`` (style
sheets, icons, preloads, fonts), ``<img src>``/``srcset``, ``<iframe>``, ``<source>``,
``<video>``/``<audio>``/``<embed>``/``<object>``, ``<meta http-equiv=refresh>``, and ``url(...)``
or ``@import`` in inline styles; then every ``.css`` file for ``url(...)`` and ``@import``.
A remote address there (``http:``, ``https:`` or protocol-relative ``//host``) is an error.
Links the reader follows (``<a href="https://...">``) are fine and are not reported.

Usage: ``python docs/check_offline.py [BUILD_DIR]``; exit 0 when nothing is remote, 1 otherwise
(each finding on a line: file, tag, address), 2 when there is no build to check.
"""

from __future__ import annotations

import re
import sys
from html.parser import HTMLParser
from pathlib import Path

REMOTE = re.compile(r"^\s*(https?:)?//", re.I)
CSS_URL = re.compile(r"""url\(\s*['"]?([^'")\s]+)|@import\s+(?:url\()?\s*['"]?([^'");\s]+)""", re.I)
# attributes whose value the browser fetches, per tag
LOADED = {
    "script": ("src",),
    "img": ("src", "srcset"),
    "iframe": ("src",),
    "frame": ("src",),
    "source": ("src", "srcset"),
    "video": ("src", "poster"),
    "audio": ("src",),
    "track": ("src",),
    "embed": ("src",),
    "object": ("data",),
    "input": ("src",),
    "image": ("href", "xlink:href"),  # SVG
    "use": ("href", "xlink:href"),
}
# <link rel=...> values that make the browser fetch href (not rel="canonical", "next", ...)
LINK_LOADS = {"stylesheet", "icon", "shortcut", "apple-touch-icon", "preload", "prefetch", "modulepreload",
              "manifest", "mask-icon", "dns-prefetch", "preconnect"}  # fmt: skip


def css_remote(text: str) -> list[str]:
    """Remote addresses in ``url(...)`` and ``@import`` of a piece of CSS."""
    found = []
    for m in CSS_URL.finditer(text):
        address = m.group(1) or m.group(2)
        if address and REMOTE.match(address):
            found.append(address)
    return found


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[tuple[str, str]] = []
        self._in_style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k.lower(): (v or "") for k, v in attrs}
        names = LOADED.get(tag, ())
        if tag == "link" and set(a.get("rel", "").lower().split()) & LINK_LOADS:
            names = ("href",)
        for name in names:
            for value in a.get(name, "").split(","):  # srcset: "url 2x, url 3x"
                address = value.strip().split(" ")[0] if value.strip() else ""
                if address and REMOTE.match(address):
                    self.found.append((f"<{tag} {name}>", address))
        if tag == "meta" and a.get("http-equiv", "").lower() == "refresh":
            m = re.search(r"url\s*=\s*(\S+)", a.get("content", ""), re.I)
            if m and REMOTE.match(m.group(1)):
                self.found.append(("<meta refresh>", m.group(1)))
        for address in css_remote(a.get("style", "")):
            self.found.append((f"<{tag} style>", address))
        self._in_style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        if tag == "style":
            self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            for address in css_remote(data):
                self.found.append(("<style>", address))


def check(build: Path) -> list[str]:
    """Every remote resource the pages under ``build`` would load, one line each."""
    problems = []
    for path in sorted(build.rglob("*.html")):
        page = _Page()
        page.feed(path.read_text(encoding="utf-8", errors="replace"))
        problems += [f"{path.relative_to(build)}: {where} {address}" for where, address in page.found]
    for path in sorted(build.rglob("*.css")):
        for address in css_remote(path.read_text(encoding="utf-8", errors="replace")):
            problems.append(f"{path.relative_to(build)}: css url() {address}")
    return problems


def main(argv: list[str]) -> int:
    build = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent / "_build" / "html"
    pages = list(build.rglob("*.html")) if build.is_dir() else []
    if not pages:
        print(f"check_offline: no HTML pages under {build}; build the docs first", file=sys.stderr)
        return 2
    problems = check(build)
    for line in problems:
        print(line)
    if problems:
        print(f"check_offline: {len(problems)} remote resource(s) in {build}", file=sys.stderr)
        return 1
    print(f"check_offline: {len(pages)} pages, no remote scripts, style sheets, fonts or images")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
