"""Output written only inside its folder: built beside it, swapped in whole with a manifest, never through a link.

A command's output folder (``--out``) is staged in a hidden sibling, ``.<name>.aof-<pid>-<token>``,
given a ``MANIFEST.sha256`` (``sha256sum -c`` format) and swapped with the old folder in one
``renameat2(RENAME_EXCHANGE)`` (a rename where the kernel has none): a reader, or a run killed at
any moment, sees the old folder or the new one, whole. An old folder is replaced when it is the
tool's (it has a manifest) or when everything in it is named like a file of the new output;
otherwise it is refused, nothing lost. A symbolic link anywhere in it is refused, never followed.
Staging folders of killed runs are removed by the next run into the same place.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import re
import shutil
import stat
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO

from ..core import (
    MachineError,
    SpecError,
    ensure_folder,
    made_folder,
    missing_folders,
    os_operation,
    remove_empty,
    stale,
    temporary_name,
    write_file_atomic,
)

__all__ = ["MANIFEST", "OutputFolder", "made_folder", "manifest_text", "os_operation", "read_manifest",
           "replace_dir_atomic", "verify", "write_file_atomic", "write_files", "write_text_atomic"]  # fmt: skip

#: The manifest of a folder the tool wrote: one ``<sha256>  <path>`` line per file, sorted.
MANIFEST = "MANIFEST.sha256"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _as_user_made(path: Path, is_dir: bool) -> None:
    """Give a temporary file or folder the mode an ordinary one would get (mkstemp: 0600, mkdtemp: 0700)."""
    os.chmod(path, (0o777 if is_dir else 0o666) & ~_umask())


def manifest_text(files: Mapping[str, str | bytes]) -> str:
    """The manifest of ``files`` (relative path -> content): ``<sha256>  <path>`` lines, sorted by path."""
    lines = []
    for name in sorted(files):
        content = files[name]
        data = content.encode("utf-8") if isinstance(content, str) else content
        lines.append(f"{hashlib.sha256(data).hexdigest()}  {name}\n")
    return "".join(lines)


def _hash_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(folder: str | Path) -> dict[str, str] | None:
    """The manifest of ``folder`` as path -> sha256, or None when it has none (or an unreadable one)."""
    path = Path(folder) / MANIFEST
    try:
        if path.is_symlink() or not path.is_file():
            return None
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    out = {}
    for line in text.splitlines():
        digest, sep, name = line.partition("  ")
        if not sep or not re.fullmatch(r"[0-9a-f]{64}", digest):
            return None
        out[name] = digest
    return out


def _entries(folder: Path) -> Iterator[tuple[str, os.stat_result]]:
    """Every entry under ``folder`` (relative posix path, lstat), links not followed."""
    for root, dirs, files in os.walk(folder, followlinks=False):
        for name in (*dirs, *files):
            full = Path(root) / name
            yield full.relative_to(folder).as_posix(), os.lstat(full)


def verify(folder: str | Path) -> list[str]:
    """What in ``folder`` disagrees with its manifest (missing, changed or unlisted files; links): [] when whole."""
    folder = Path(folder)
    listed = read_manifest(folder)
    if listed is None:
        return [f"{MANIFEST}: missing or unreadable"]
    problems = []
    seen = set()
    for rel, st in _entries(folder):
        if stat.S_ISLNK(st.st_mode):
            problems.append(f"{rel}: a symbolic link")
        elif stat.S_ISREG(st.st_mode) and rel != MANIFEST:
            seen.add(rel)
            if rel not in listed:
                problems.append(f"{rel}: not in the manifest")
            elif _hash_file(folder / rel) != listed[rel]:
                problems.append(f"{rel}: changed")
    problems += [f"{rel}: missing" for rel in sorted(set(listed) - seen)]
    return problems


def _parents(names: set[str]) -> set[str]:
    """Every folder the files ``names`` lie in (relative posix paths, the top excluded)."""
    return {p.as_posix() for n in names for p in Path(n).parents if p.as_posix() != "."}


def _replaceable(target: Path, names: set[str] | None) -> None:
    """Refuse to replace ``target`` unless everything in it is the tool's (see the module's docstring).

    ``names``: the files of the new output; None when not yet known (then a folder without a
    manifest is only checked for links, and fully at the commit). A folder with a manifest is the
    tool's, replaced whole whatever else it holds.

    Raises
    ------
    SpecError
        For a symbolic link at or under ``target``, or a file the tool did not write.
    """
    if target.is_symlink():
        raise SpecError(f"{target} is a symbolic link (to {os.readlink(target)}); adaptive-of writes only into a "
                        "real folder: give the link's target, or another folder")  # fmt: skip
    listed = read_manifest(target)
    own = None if listed is not None else names  # the tool's manifest: the whole folder is the tool's
    with os_operation("read folder", target):
        for rel, st in _entries(target):
            if stat.S_ISLNK(st.st_mode):
                raise SpecError(f"{target / rel} is a symbolic link; adaptive-of never writes through one: "
                                "remove it, or give another folder")  # fmt: skip
            if own is None or (stat.S_ISDIR(st.st_mode) and rel in _parents(own)):
                continue
            if stat.S_ISREG(st.st_mode) and rel in own:
                continue
            raise SpecError(f"{target / rel} is not adaptive-of's (the folder has no {MANIFEST}); the folder is "
                            "replaced whole, so it would be lost: move it, or give another folder")  # fmt: skip


def clean_stale(target: Path) -> None:
    """Remove the staging folders a killed run left beside ``target`` (their process is gone).

    Restores the old folder first if a run was killed between the two renames of the fallback swap.
    """
    try:
        siblings = list(target.parent.iterdir())
    except OSError:
        return
    for p in sorted(siblings, key=lambda p: not p.name.endswith(".old")):  # an old folder first: it may go back
        if not stale(p, target.name):
            continue
        if p.name.endswith(".old") and not target.exists() and not target.is_symlink() and not verify(p):
            os.rename(p, target)  # the killed run had moved the old folder aside: put it back
        elif p.is_symlink() or not p.is_dir():
            p.unlink(missing_ok=True)
        else:
            shutil.rmtree(p, ignore_errors=True)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 with RENAME_EXCHANGE); False where that is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False  # a file system (or kernel) without the exchange: the two-rename fallback
    raise OSError(code, os.strerror(code), str(b))


class OutputFolder:
    """A command's output folder, staged beside its place and swapped in whole by :meth:`commit`.

    Use as a context manager: entering checks the place (a real folder, the tool's own or new)
    and creates the staging folder at once, so that a read-only or full disk, a path under a file
    or a foreign folder is reported before any work; leaving without a commit removes it.

    Parameters
    ----------
    target : str or Path
        The folder to produce.
    names : iterable of str, optional
        The files the output will hold, when known at the start: an old folder without a manifest
        is replaced only if it holds nothing else.
    """

    def __init__(self, target: str | Path, names: set[str] | None = None):
        self.target = Path(os.path.abspath(target))
        self.names = set(names or ())
        self.path: Path | None = None

    def __enter__(self) -> OutputFolder:
        target, parent = self.target, self.target.parent
        self._made = missing_folders(parent)
        ensure_folder(parent)
        if not target.is_symlink() and target.exists() and not target.is_dir():
            raise MachineError("create folder", target, "a file is there, not a folder")
        if target.is_symlink() or target.exists():
            _replaceable(target, self.names or None)
        clean_stale(target)
        stage = temporary_name(target)
        with os_operation("create folder", stage):
            stage.mkdir()
            _as_user_made(stage, True)
        self.path = stage
        return self

    def __exit__(self, kind: object, exc: object, tb: object) -> None:
        if self.path is not None and self.path.exists():
            shutil.rmtree(self.path, ignore_errors=True)
        if self.path is not None:  # not committed: the folders made for it go too (when still empty)
            remove_empty(self._made)
        self.path = None

    def _where(self, name: str) -> Path:
        rel = Path(name)
        if rel.is_absolute() or ".." in rel.parts or not rel.parts or name == MANIFEST:
            raise ValueError(f"not a relative file name inside the output folder: {name!r}")
        assert self.path is not None, "write inside the with block"
        return self.path / rel

    def write(self, files: Mapping[str, str | bytes]) -> None:
        """Write ``files`` (relative path -> text or bytes; ``"sub/name"`` for subfolders) into the staging folder."""
        for name, content in files.items():
            path = self._where(name)
            with os_operation("write", self.target / name):
                path.parent.mkdir(parents=True, exist_ok=True)
                with open(path, "wb") as fh:
                    fh.write(content.encode("utf-8") if isinstance(content, str) else content)

    def open(self, name: str, mode: str = "w") -> IO:
        """A file of the output, open for streaming into the staging folder (text mode: UTF-8, ``\\n``)."""
        path = self._where(name)
        with os_operation("write", self.target / name):
            path.parent.mkdir(parents=True, exist_ok=True)
            if "b" in mode:
                return open(path, mode)
            return open(path, mode, encoding="utf-8", newline="")

    def commit(self) -> Path:
        """Write the manifest and swap the staging folder in place of the old one (then removed); the target."""
        assert self.path is not None, "commit inside the with block"
        stage, target = self.path, self.target
        with os_operation("write", target / MANIFEST):
            files = {}
            for rel, st in _entries(stage):
                if stat.S_ISREG(st.st_mode):
                    files[rel] = _hash_file(stage / rel)
            text = "".join(f"{files[n]}  {n}\n" for n in sorted(files))
            (stage / MANIFEST).write_text(text, encoding="utf-8")
        old_exists = target.exists() or target.is_symlink()
        if old_exists:
            _replaceable(target, set(files))
        with os_operation("replace folder", target):
            if not old_exists:
                os.rename(stage, target)  # fails if the target appeared meanwhile: never merged
            elif _exchange(stage, target):
                shutil.rmtree(stage, ignore_errors=True)  # the old folder, now at the staging name
            else:
                old = stage.with_name(stage.name + ".old")
                os.rename(target, old)
                os.rename(stage, target)
                shutil.rmtree(old, ignore_errors=True)
        self.path = None
        return target


def write_files(folder: str | Path, files: Mapping[str, str | bytes]) -> Path:
    """Make ``folder`` hold exactly ``files`` and their manifest, swapped in whole (see :class:`OutputFolder`)."""
    with OutputFolder(folder, set(files)) as out:
        out.write(files)
        return out.commit()


def replace_dir_atomic(target: str | Path, files: Mapping[str, str | bytes]) -> Path:
    """Make folder ``target`` hold exactly ``files`` (and the manifest): :func:`write_files`."""
    return write_files(target, files)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """:func:`write_file_atomic` of a text (UTF-8)."""
    return write_file_atomic(path, text)
