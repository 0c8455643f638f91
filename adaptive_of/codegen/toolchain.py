"""Build the C target loop (the package's harness around generated files) into a content-addressed cache."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..core.errors import AdaptiveOfError
from .flags import HARNESS
from .sources import Generated


class BuildError(AdaptiveOfError):
    """The C loop could not be built (no compiler, or the compiler refused the code)."""


def cache_root() -> Path:
    """Where built loops are kept: ``$ADAPTIVE_OF_CACHE``, else ``$XDG_CACHE_HOME/adaptive-of``, else ~/.cache."""
    env = os.environ.get("ADAPTIVE_OF_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "adaptive-of"


def _digest(generated: list[Generated], extra: str) -> str:
    h = hashlib.sha256(extra.encode())
    for name in ("loop.c", "batch.c", "loop_io.h", "Makefile", "strict.flags"):
        h.update((HARNESS / name).read_bytes())
    for g in generated:
        for name, text in sorted(g.files.items()):
            h.update(f"{g.folder}/{name}\0".encode())
            h.update(text.encode())
    return h.hexdigest()[:20]


def build_loop(generated: Generated, cc: str | None = None, program: str = "loop") -> Path:
    """The target-loop executable for one generated controller (built once, then reused).

    Parameters
    ----------
    generated : Generated
        The controller's files with their ``sim/`` part (``generate(..., model=...)``).
    cc : str, optional
        The C compiler (default: ``$CC``, else gcc, else cc).
    program : str
        ``loop`` (harness/loop.c, one run) or ``batch`` (harness/batch.c, the runs of a Monte
        Carlo task with their metrics).

    Returns
    -------
    pathlib.Path
        The executable.

    Raises
    ------
    BuildError
        When make or a compiler is missing, or the build fails (with the compiler's last line).
    """
    if not any(n.startswith("sim/") for n in generated.files):
        raise BuildError("the target loop needs the simulated plant (generate with the plant model)")
    cc = cc or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if shutil.which("make") is None or cc is None:
        raise BuildError("the C loop needs make and a C compiler (gcc or cc)")
    prefix, real = generated.folder.rsplit("_", 1)
    if program not in ("loop", "batch"):
        raise ValueError(f"program must be loop or batch, got {program!r}")
    key = _digest([generated], f"{cc}\0{real}\0{program}")
    root = cache_root()
    final = root / key
    exe = final / (f"{prefix}_{program}" + ("_float" if real == "float" else ""))
    if exe.is_file():
        return exe
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=root))
    try:
        gen = tmp / "generated" / generated.folder
        for name, text in generated.files.items():
            path = gen / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        target = f"{tmp}/{exe.name}"
        res = subprocess.run(
            ["make", "-s", "-C", str(HARNESS), f"DESIGN={prefix}", f"GEN={tmp / 'generated'}", f"BUILD={tmp}",
             f"HARNESS={HARNESS}", f"CC={cc}", target],
            capture_output=True,
            text=True,
        )  # fmt: skip
        if res.returncode != 0:
            last = (res.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise BuildError(f"building the C loop of {prefix} ({real}) failed: {last}")
        try:
            os.replace(tmp, final)
        except OSError:  # built at the same time by another process: theirs is as good
            shutil.rmtree(tmp, ignore_errors=True)
        return exe
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
