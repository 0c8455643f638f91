"""Build the C target loop (the package's harness around generated files) into a content-addressed, verified cache.

An entry is ``<cache>/<digest of the sources, flags, compiler and program>/``: the executable and
``ENTRY.sha256``, the executable's hash recorded when it was built. Before an entry is used its
executable is hashed again; a truncated, emptied, replaced or non-executable one is removed and
rebuilt. Entries are built in a hidden sibling and renamed into place, so a build killed at any
moment leaves no entry (its folder is removed by a later build); make runs in that folder on
relative paths, so a cache path with spaces, or a relative one, builds as any other.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
from pathlib import Path

from ..core import AdaptiveOfError, MachineError, MissingToolError, os_operation, stale, temporary_name
from .flags import HARNESS
from .sources import Generated

#: The harness files a build needs (copied into the build folder: make sees relative paths only).
HARNESS_FILES = ("loop.c", "batch.c", "points.c", "boxcheck.c", "loop_io.h", "aof_dac.h", "Makefile", "strict.flags")
#: The file of an entry that records its executable's hash: ``<sha256>  <name>``.
ENTRY_RECORD = "ENTRY.sha256"
#: Compiler messages that say the machine, not the code, stopped the build.
_MACHINE_MESSAGES = ("No space left on device", "Read-only file system", "Permission denied", "Disk quota exceeded",
                     "File too large")  # fmt: skip


class BuildError(AdaptiveOfError):
    """The C loop could not be built: the compiler refused the code (its first error line)."""


def cache_root() -> Path:
    """Where built loops are kept: ``$ADAPTIVE_OF_CACHE``, else ``$XDG_CACHE_HOME/adaptive-of``, else ~/.cache.

    Always an absolute path (a relative ``$ADAPTIVE_OF_CACHE`` is taken from the current folder).
    """
    env = os.environ.get("ADAPTIVE_OF_CACHE")
    if env:
        return Path(os.path.abspath(env))
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(os.path.abspath(base)) / "adaptive-of"


def _digest(generated: list[Generated], extra: str) -> str:
    h = hashlib.sha256(extra.encode())
    for name in HARNESS_FILES:
        h.update((HARNESS / name).read_bytes())
    for g in generated:
        for name, text in sorted(g.files.items()):
            h.update(f"{g.folder}/{name}\0".encode())
            h.update(text.encode())
    return h.hexdigest()[:20]


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def verified(exe: Path) -> bool:
    """Is ``exe`` a regular, executable file whose hash is the one its entry recorded at build?"""
    record = exe.parent / ENTRY_RECORD
    try:
        if exe.is_symlink() or not exe.is_file() or not os.access(exe, os.X_OK) or record.is_symlink():
            return False
        digest, _, name = record.read_text(encoding="utf-8").strip().partition("  ")
        return name == exe.name and _file_hash(exe) == digest
    except (OSError, UnicodeDecodeError):
        return False


def compiler(cc: str | None = None) -> str:
    """The C compiler: ``cc``, else ``$CC``, else gcc, else cc.

    Raises
    ------
    MissingToolError
        When it is not installed (a ``$CC`` that names no program included).
    """
    given = cc or os.environ.get("CC")
    if given:
        words = shlex.split(given) or [""]
        if shutil.which(words[0]) is None:
            where = "cc" if cc else "$CC"
            raise MissingToolError(f"the C compiler {where} = {given!r} is not an installed program")
        return given
    found = shutil.which("gcc") or shutil.which("cc")
    if found is None:
        raise MissingToolError("the C loop needs a C compiler: neither gcc nor cc is installed (Debian: gcc)")
    return found


def _remove(path: Path) -> None:
    """Take ``path`` out of the cache: renamed aside first (readers never see it half-removed), then deleted."""
    aside = temporary_name(path)
    try:
        os.rename(path, aside)
    except FileNotFoundError:
        return
    shutil.rmtree(aside, ignore_errors=True)


def _clean(root: Path, key: str) -> None:
    """Remove the build folders of this entry that killed builds left behind."""
    try:
        for p in root.iterdir():
            if p.name.startswith(f".{key}.") and stale(p, key):
                shutil.rmtree(p, ignore_errors=True)
    except OSError:
        pass


def _first_error(stderr: str) -> str:
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower() and not line.startswith("make")]
    return (errors or lines or ["(no output)"])[0]


def build_loop(generated: Generated, cc: str | None = None, program: str = "loop") -> Path:
    """The target-loop executable for one generated controller (built once, verified at each use).

    Parameters
    ----------
    generated : Generated
        The controller's files with their ``sim/`` part (``generate(..., model=...)``).
    cc : str, optional
        The C compiler (default: ``$CC``, else gcc, else cc).
    program : str
        ``loop`` (harness/loop.c, one run), ``batch`` (harness/batch.c, the runs of a Monte
        Carlo task with their metrics), ``points`` (harness/points.c, the step at given states) or
        ``boxcheck`` (harness/boxcheck.c, runs checked against a certificate's set; the generated files
        then hold ``sim/<prefix>_monitor.c``).

    Returns
    -------
    pathlib.Path
        The executable.

    Raises
    ------
    BuildError
        When the compiler refuses the code (its first error line).
    MissingToolError
        When make or the compiler is not installed.
    MachineError
        When the cache folder cannot be written (read-only, full, a file).
    """
    if not any(n.startswith("sim/") for n in generated.files):
        raise BuildError("the target loop needs the simulated plant (generate with the plant model)")
    if program not in ("loop", "batch", "points", "boxcheck"):
        raise ValueError(f"program must be loop, batch, points or boxcheck, got {program!r}")
    cc = compiler(cc)
    make = shutil.which("make")
    if make is None:
        raise MissingToolError("the C loop is built by make, which is not installed (Debian: make)")
    prefix, real = generated.folder.rsplit("_", 1)
    key = _digest([generated], f"{cc}\0{real}\0{program}")
    root = cache_root()
    entry = root / key
    name = f"{prefix}_{program}" + ("" if real == "double" else f"_{real}")
    exe = entry / name
    if verified(exe):
        return exe
    what = "create the build cache folder ($ADAPTIVE_OF_CACHE)"
    if root.exists() and not root.is_dir():
        raise MachineError(what, root, "a file is there, not a folder")
    with os_operation(what, root):
        root.mkdir(parents=True, exist_ok=True)
    _clean(root, key)
    tmp = temporary_name(entry)
    try:
        with os_operation("write the C loop's sources into the build cache", tmp):
            tmp.mkdir()
            (tmp / "harness").mkdir()
            for f in HARNESS_FILES:
                shutil.copyfile(HARNESS / f, tmp / "harness" / f)
            for n, text in generated.files.items():
                path = tmp / "generated" / generated.folder / n
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text, encoding="utf-8")
        # relative paths only, from the build folder: spaces and relative cache paths are no concern of make's
        res = subprocess.run(
            [make, "-s", "-f", "harness/Makefile", f"DESIGN={prefix}", "GEN=generated", "BUILD=build",
             "HARNESS=harness", f"CC={cc}", f"build/{name}"],
            cwd=tmp, capture_output=True, text=True,
        )  # fmt: skip
        if res.returncode != 0:
            line = _first_error(res.stderr + res.stdout)
            if any(m in res.stderr for m in _MACHINE_MESSAGES):
                raise MachineError("build the C loop in", tmp, line)
            raise BuildError(f"building the C loop of {prefix} ({real}) failed: {line}")
        with os_operation("write the build cache entry", entry):
            os.replace(tmp / "build" / name, tmp / name)
            (tmp / ENTRY_RECORD).write_text(f"{_file_hash(tmp / name)}  {name}\n", encoding="utf-8")
            if entry.exists() or entry.is_symlink():
                _remove(entry)  # an entry that failed its check (or of an older layout): rebuilt
            try:
                os.rename(tmp, entry)
            except OSError:  # built at the same time by another process: theirs is as good, once checked
                if not verified(exe):
                    raise
        return exe
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
