"""Operations on paths: an OS failure is a MachineError naming path, operation and reason; no write through a link."""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import MachineError


def temporary_name(path: Path, suffix: str = "") -> Path:
    """A hidden sibling of ``path`` owned by this process: ``.<name>.aof-<pid>-<8 hex digits><suffix>``.

    :func:`stale` recognises these names once their process is gone.
    """
    return path.with_name(f".{path.name}.aof-{os.getpid()}-{secrets.token_hex(4)}{suffix}")


def stale(path: Path, owner: str) -> bool:
    """Is ``path`` a temporary sibling of ``owner`` (a file name) whose process is gone?"""
    m = re.fullmatch(rf"\.{re.escape(owner)}\.aof-(\d+)-[0-9a-f]{{8}}(\.old)?", path.name)
    return m is not None and not alive(int(m.group(1)))


@contextmanager
def os_operation(operation: str, path: str | Path) -> Iterator[None]:
    """Turn an OSError of the block into an MachineError naming ``operation``, ``path`` and the OS's reason."""
    try:
        yield
    except OSError as exc:
        raise MachineError.from_os(operation, path if path is not None else exc.filename, exc) from None


def missing_folders(folder: Path) -> list[Path]:
    """The ancestors of ``folder`` (itself included) that do not exist yet, deepest first."""
    out = []
    while not folder.exists() and not folder.is_symlink() and folder != folder.parent:
        out.append(folder)
        folder = folder.parent
    return out


def remove_empty(folders: list[Path]) -> None:
    for f in folders:  # deepest first
        try:
            f.rmdir()
        except OSError:
            return


def ensure_folder(folder: Path, operation: str = "create folder") -> None:
    """Create ``folder`` and its parents; a file in the way is named as such, any other refusal by the OS's reason.

    Raises
    ------
    MachineError
        Naming the path and the operation.
    """
    probe = folder
    while not probe.exists() and not probe.is_symlink() and probe != probe.parent:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise MachineError(operation, folder if probe == folder else f"{folder} (under {probe})",
                           "a file is there, not a folder")  # fmt: skip
    with os_operation(operation, folder):
        folder.mkdir(parents=True, exist_ok=True)


@contextmanager
def made_folder(folder: str | Path) -> Iterator[Path]:
    """Create ``folder`` (and its parents) for the block; on an error, remove what was made if still empty."""
    folder = Path(os.path.abspath(folder))
    made = missing_folders(folder)
    ensure_folder(folder)
    try:
        yield folder
    except BaseException:
        remove_empty(made)
        raise


def alive(pid: int) -> bool:
    """Is process ``pid`` running (this one included)?"""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a live process of another user
        return True
    return True


def write_file_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write one file so that readers see the old file or the whole new one; a link there is replaced, not followed.

    The file is written beside its place under a hidden name and renamed over it (the rename
    replaces a symbolic link itself). A folder at ``path`` is refused.
    """
    path = Path(os.path.abspath(path))
    if path.is_dir() and not path.is_symlink():
        raise MachineError("write", path, "a folder is there, not a file")
    tmp = temporary_name(path)
    with os_operation("write", path):
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o666)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return path
