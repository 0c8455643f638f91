"""Fail when the built HTML would load anything from the network.

Scans every ``.html`` page under the build folder (default ``docs/_build/html``) for resources
that a browser loads by itself when it shows the page: ``<script src>``, ``<link href>`` (style
sheets, icons, preloads, fonts), ``<img src>``/``srcset``, ``<iframe>``, ``<source>``,
``<video>``/``<audio>``/``<embed>``/``<object>``, ``<meta http-equiv=refresh>``, and ``url(...)``
or ``@import`` in inline styles; then every ``.css`` file for ``url(...)`` and ``@import``.
A remote address there (``http:``, ``https:`` or protocol-relative ``//host``) is an error.
Links the reader follows (``<a href="https://...">``) are fine and are not reported.

Then, with ``--render PAGE ...`` (paths relative to the build folder), each page is opened in headless
Chromium (Debian's ``chromium``, driven over its DevTools pipe: no network, no extra package) and must
load with every ``<img>`` decoded (``complete`` with a natural width above 0); a screenshot of each is
written beside the build (``_render/<page>.png``) for a reader to look at. Rendering ``index.html`` also
checks the home page holds what a newcomer reads first: the install line (``pip install``), the example
(``import adaptive_of``), its printed verdicts (``passed`` or ``FAILED``) and its figure (an image the build made).

Usage: ``python docs/check_offline.py [BUILD_DIR] [--render PAGE ...]``; exit 0 when nothing is
remote and every rendered page shows its images, 1 otherwise (each finding on a line), 2 when there
is no build to check or no Chromium to render with.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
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


class _Blocks(HTMLParser):
    """The text of every ``<pre>`` block and the source of every ``<img>`` of a page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.pres: list[str] = []
        self.images: list[str] = []
        self._depth = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "pre":
            self._depth += 1
            if self._depth == 1:
                self.pres.append("")
        elif tag == "img":
            self.images.append(dict(attrs).get("src") or "")

    def handle_endtag(self, tag: str) -> None:
        if tag == "pre" and self._depth:
            self._depth -= 1

    def handle_data(self, data: str) -> None:
        if self._depth:
            self.pres[-1] += data


#: What the home page must show, each as (what, test on the page's <pre> texts and <img> sources).
HOME = (
    ("the install line (pip install)", lambda pres, imgs: any("pip install" in t for t in pres)),
    ("the example (import adaptive_of)", lambda pres, imgs: any("import adaptive_of" in t for t in pres)),
    (
        "the example's verdicts (passed or FAILED)",
        lambda pres, imgs: any(("passed" in t or "FAILED" in t) and "import adaptive_of" not in t for t in pres),
    ),  # fmt: skip
    (
        "the example's figure (an image made by the build, _images/)",
        lambda pres, imgs: any(src.startswith("_images/") for src in imgs),
    ),  # fmt: skip
)


def home(build: Path, page: str = "index.html") -> list[str]:
    """What the home page lacks of the install line, the example, its verdicts and its figure."""
    blocks = _Blocks()
    blocks.feed((build / page).read_text(encoding="utf-8", errors="replace"))
    return [f"{page}: the home page has no {what}" for what, ok in HOME if not ok(blocks.pres, blocks.images)]


CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
#: What the page reports once loaded: its state and each image's source, whether it decoded, its size.
IMAGES_JS = ("JSON.stringify({href: location.href, state: document.readyState, images: Array.from(document.images).map("
             "i => [i.getAttribute('src'), i.complete, i.naturalWidth, i.naturalHeight])})")  # fmt: skip


def _onto(read_end: int, write_end: int) -> None:
    """In the child: the command pipe on fd 3, the answer pipe on fd 4 (copied first: either may be 3 or 4)."""
    r, w = os.dup(read_end), os.dup(write_end)
    os.dup2(r, 3)
    os.dup2(w, 4)


class _DevTools:
    """Chromium's DevTools protocol over ``--remote-debugging-pipe`` (fds 3 and 4): JSON messages ended by NUL."""

    def __init__(self, exe: str, profile: str):
        r_in, self._to_browser = os.pipe()
        self._from_browser, w_out = os.pipe()
        os.set_inheritable(r_in, True)
        os.set_inheritable(w_out, True)
        # the browser reads commands from its fd 3 and writes answers to its fd 4
        args = [exe, "--headless=new", "--remote-debugging-pipe", "--no-sandbox", "--disable-gpu",
                "--no-first-run", "--no-default-browser-check", f"--user-data-dir={profile}",
                "--allow-file-access-from-files", "--window-size=1280,1600", "about:blank"]  # fmt: skip
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, pass_fds=(3, 4),
                                     preexec_fn=lambda: _onto(r_in, w_out))  # fmt: skip
        os.close(r_in)
        os.close(w_out)
        self._next, self._buf = 0, b""

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float = 30.0) -> dict:  # fmt: skip
        self._next += 1
        msg = {"id": self._next, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            while b"\0" in self._buf:
                raw, self._buf = self._buf.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self._next:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error'].get('message')}")
                    return reply.get("result", {})
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError(f"{method}: the browser closed its pipe")
            self._buf += chunk
        raise RuntimeError(f"{method}: no answer in {timeout:g} s")

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5.0)
        except (RuntimeError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        for fd in (self._to_browser, self._from_browser):
            os.close(fd)


def render(build: Path, pages: list[str], exe: str) -> list[str]:
    """Open each page in headless Chromium; every image must decode. Screenshots go to ``build/_render``."""
    problems = []
    shots = build / "_render"
    shots.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="aof-chromium-") as profile:
        tools = _DevTools(exe, profile)
        try:
            for page in pages:
                path = (build / page).resolve()
                if not path.is_file():
                    problems.append(f"{page}: no such page in the build")
                    continue
                target = tools.call("Target.createTarget", {"url": path.as_uri()})["targetId"]
                session = tools.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
                state: dict = {}
                end = time.monotonic() + 30.0
                while time.monotonic() < end:  # until the page and its images have loaded
                    value = tools.call("Runtime.evaluate", {"expression": IMAGES_JS, "returnByValue": True},
                                       session)["result"].get("value", "{}")  # fmt: skip
                    state = json.loads(value)
                    loaded = state.get("href") == path.as_uri() and state.get("state") == "complete"
                    if loaded and all(done for _, done, _, _ in state.get("images", [])):  # loaded or failed
                        break
                    time.sleep(0.2)
                images = state.get("images", [])
                shot = tools.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True}, session)
                (shots / (page.replace("/", "_") + ".png")).write_bytes(base64.b64decode(shot["data"]))
                if state.get("href") != path.as_uri() or state.get("state") != "complete":
                    problems.append(f"{page}: did not finish loading in 30 s")
                bad = [src for src, done, width, _ in images if not (done and width > 0)]  # a broken image: width 0
                problems += [f"{page}: <img> {src} did not load" for src in bad]
                if not images:
                    problems.append(f"{page}: no image on the page")
                print(f"check_offline: rendered {page}: {len(images) - len(bad)} of {len(images)} images shown")
                tools.call("Target.closeTarget", {"targetId": target})
        finally:
            tools.close()
    return problems


def main(argv: list[str]) -> int:
    args = argv[1:]
    pages: list[str] = []
    if "--render" in args:
        at = args.index("--render")
        args, pages = args[:at], args[at + 1 :]
    build = Path(args[0]) if args else Path(__file__).resolve().parent / "_build" / "html"
    html = list(build.rglob("*.html")) if build.is_dir() else []
    if not html:
        print(f"check_offline: no HTML pages under {build}; build the docs first", file=sys.stderr)
        return 2
    problems = check(build)
    for line in problems:
        print(line)
    if problems:
        print(f"check_offline: {len(problems)} remote resource(s) in {build}", file=sys.stderr)
        return 1
    print(f"check_offline: {len(html)} pages, no remote scripts, style sheets, fonts or images")
    if not pages:
        return 0
    exe = next((shutil.which(n) for n in CHROMIUM_NAMES if shutil.which(n)), None)
    if exe is None:
        print("check_offline: --render needs Chromium (apt-get install -y chromium)", file=sys.stderr)
        return 2
    problems = render(build, pages, exe)
    if "index.html" in pages and (build / "index.html").is_file():
        problems += home(build)
    for line in problems:
        print(line)
    if problems:
        print(f"check_offline: {len(problems)} rendering problem(s)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
