"""A CPU budget for symbolic work: a derive that would run for minutes stops at its limit with a clear error."""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from .errors import SpecError

#: The default limit of one derive, seconds; ``$ADAPTIVE_OF_MAX_SECONDS`` or ``--max-seconds`` change it.
DEFAULT_SECONDS = 30.0


class _Expired(BaseException):
    """Raised inside the budgeted block by the timer (a BaseException, so no ``except Exception`` eats it)."""


def limit(seconds: float | None = None) -> float | None:
    """The limit in force: the argument, else ``$ADAPTIVE_OF_MAX_SECONDS``, else 30 s; 0 or less: none.

    Raises
    ------
    SpecError
        When the environment variable is not a number.
    """
    if seconds is None:
        text = os.environ.get("ADAPTIVE_OF_MAX_SECONDS")
        if text is None:
            return DEFAULT_SECONDS
        try:
            seconds = float(text)
        except ValueError:
            raise SpecError(f"ADAPTIVE_OF_MAX_SECONDS must be a number of seconds, got {text!r}") from None
    return seconds if seconds > 0 else None


@contextmanager
def budget(seconds: float | None, what: str, started: float | None = None) -> Iterator[None]:
    """Run the block within ``seconds`` of wall time, else raise SpecError ("too expensive: ...").

    ``started``: the ``time.monotonic()`` the limit counts from (default: now), so that a command's own
    start (its imports, reading the spec) is inside the limit. The timer is SIGALRM, so the limit holds
    in the main thread of a Unix process; elsewhere (a
    worker thread) the block runs without one. SymPy's expansion is Python and stops at once; a
    long call inside CasADi's C++ stops when it returns.
    """
    if seconds is None or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGALRM"):
        yield
        return

    def expire(signum: int, frame: object) -> None:
        raise _Expired

    left = seconds if started is None else seconds - (time.monotonic() - started)
    previous = signal.signal(signal.SIGALRM, expire)
    try:  # armed inside: a limit already spent expires here, as a SpecError too
        signal.setitimer(signal.ITIMER_REAL, max(left, 1e-3))  # 0 would disarm the timer
        yield
    except _Expired:
        raise SpecError(
            f"too expensive: {what} did not finish within {seconds:g} s (the limit: --max-seconds or "
            "$ADAPTIVE_OF_MAX_SECONDS; 0 for none)"
        ) from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
