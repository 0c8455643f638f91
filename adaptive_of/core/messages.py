"""Solver and NumPy messages captured instead of printed, counted and summarised in one line of the verdict.

CVODES writes its complaints ("mxstep steps taken before reaching tout") to the process's standard
error from C, and NumPy raises RuntimeWarnings ("overflow encountered"); on a terminal they came
before the verdict as raw lines. The C-level ones are caught by redirecting file descriptor 2 around
the solver's call (:func:`solver_output`), the Python ones by :func:`recording`; both go into the
process's :data:`collected` list, which the command line resets, and summarises with :func:`summary`.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

#: The messages of the current command, in order (the command line clears it at its start).
collected: list[str] = []
_lock = threading.Lock()


def add(text: str) -> None:
    """Record one message (a line of text; blank lines are dropped)."""
    line = " ".join(str(text).split())
    if line:
        with _lock:
            collected.append(line)


@contextmanager
def solver_output() -> Iterator[None]:
    """Capture what the block writes to file descriptor 2 (a C library's messages) into :data:`collected`.

    Only in the main thread (the redirection is process-wide); elsewhere the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no file descriptor 2 (an embedded interpreter): nothing to capture
        yield
        return
    text = io.StringIO()  # CasADi's own messages go through Python's sys.stderr, a C library's to fd 2
    with tempfile.TemporaryFile() as tmp, contextlib.redirect_stderr(text):
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            for line in (text.getvalue() + tmp.read().decode("utf-8", "replace")).splitlines():
                add(line)


@contextmanager
def recording() -> Iterator[None]:
    """Record the block's Python warnings (NumPy's RuntimeWarnings among them) in :data:`collected`, not on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            yield
        finally:
            for w in caught:
                add(f"{w.category.__name__}: {w.message}")


def summary(messages: list[str] | None = None, limit: int = 160) -> str | None:
    """``N solver/NumPy message(s), first: ...`` for the verdict's line, or None when there were none."""
    messages = collected if messages is None else messages
    if not messages:
        return None
    first = messages[0] if len(messages[0]) <= limit else messages[0][: limit - 3] + "..."
    distinct = len(set(messages))
    return f"{len(messages)} solver/NumPy message(s) ({distinct} distinct) captured, first: {first}"


def clear() -> None:
    """Forget the messages recorded so far (a new command)."""
    with _lock:
        collected.clear()
