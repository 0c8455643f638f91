"""CPU budgets that hold: a derive that would run for minutes stops at its limit with a clear error, whatever else runs.

Three layers, each catching what the one before may miss:

- a profiling timer (``ITIMER_PROF``, process CPU time) in the main thread raises inside the
  budgeted block at the limit, and again every :data:`POLL_S` of CPU after it (a stop swallowed
  by a ``__del__`` or a library's ``except`` is repeated);
- :func:`check`, called by the prover's and the builders' loops, raises when the thread's budget
  is spent (the only stop in a worker thread, where no signal arrives); and a block that ends
  past its limit raises too: a budget is never silently exceeded;
- :func:`watchdog`, for the command line only, ends the process with the one-line error and exit 2
  when a stop still has not come (the main thread inside a long C++ call).

The clock is CPU time: the process's in the main thread (all its threads), the thread's own in
any other; so a derive's outcome does not depend on what else runs on the machine.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from .errors import SpecError

#: The default limit of one derive, CPU seconds; ``$ADAPTIVE_OF_MAX_SECONDS`` or ``--max-seconds`` change it.
DEFAULT_SECONDS = 30.0
#: After the limit, the timer fires again every this many CPU seconds until the block has stopped.
POLL_S = 0.05


class _Expired(BaseException):
    """Raised inside the budgeted block by the timer (a BaseException, so no ``except Exception`` eats it)."""


def limit(seconds: float | None = None) -> float | None:
    """The limit in force: the argument, else ``$ADAPTIVE_OF_MAX_SECONDS``, else 30 s; 0: none.

    Raises
    ------
    SpecError
        When the value (or the environment variable) is not a finite number of seconds >= 0
        (``nan``, ``inf``, a negative number, a word).
    """
    where = "--max-seconds"
    if seconds is None:
        text = os.environ.get("ADAPTIVE_OF_MAX_SECONDS")
        if text is None:
            return DEFAULT_SECONDS
        where = "ADAPTIVE_OF_MAX_SECONDS"
        try:
            seconds = float(text)
        except ValueError:
            raise SpecError(f"ADAPTIVE_OF_MAX_SECONDS must be a number of seconds, got {text!r}") from None
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not math.isfinite(seconds) or seconds < 0:
        raise SpecError(f"{where} must be a finite number of CPU seconds >= 0 (0: no limit), got {seconds!r}")
    return float(seconds) if seconds > 0 else None


def cpu_clock() -> Callable[[], float]:
    """The budget's clock in this thread: the process's CPU time in the main thread, the thread's elsewhere."""
    return time.process_time if threading.current_thread() is threading.main_thread() else time.thread_time


@dataclass
class _Budget:
    deadline: float
    clock: Callable[[], float]
    error: SpecError
    stopping: bool = False


_active = threading.local()


def spent_error(what: str, seconds: float) -> SpecError:
    """The one error of a spent budget (the same from every layer)."""
    return SpecError(
        f"too expensive: {what} did not finish within {seconds:g} s of CPU (the limit: --max-seconds or "
        "$ADAPTIVE_OF_MAX_SECONDS; 0 for none)"
    )


def check() -> None:
    """Raise the SpecError of this thread's innermost budget if it is spent; nothing without one.

    Called from long loops (the prover's identities, the builders' expansions): cheap (a clock read).
    """
    b = getattr(_active, "budget", None)
    if b is not None and not b.stopping and b.clock() > b.deadline:
        b.stopping = True
        raise b.error


@contextmanager
def budget(seconds: float | None, what: str, started: float | None = None) -> Iterator[None]:
    """Run the block within ``seconds`` of CPU time, else raise SpecError ("too expensive: ...").

    ``started``: the reading of :func:`cpu_clock` the limit counts from (default: now), so that a
    command's own start (its imports, reading the spec) is inside the limit. A block that is
    already over its limit when entered, or that ends over it, raises too.
    """
    if seconds is None:
        yield
        return
    clock = cpu_clock()
    origin = clock() if started is None else started
    b = _Budget(origin + seconds, clock, spent_error(what, seconds))
    outer = getattr(_active, "budget", None)
    _active.budget = b
    armed, previous = False, None

    def expire(signum: int, frame: object) -> None:
        if not b.stopping and b.clock() > b.deadline:
            raise _Expired

    try:
        if clock() > b.deadline:
            raise b.error
        if threading.current_thread() is threading.main_thread() and hasattr(signal, "ITIMER_PROF"):
            previous = signal.signal(signal.SIGPROF, expire)
            armed = True
            signal.setitimer(signal.ITIMER_PROF, max(b.deadline - clock(), 1e-3), POLL_S)
        yield
        b.stopping = True
        if clock() > b.deadline:  # finished, but past the limit: the budget was not kept
            raise b.error
    except _Expired:
        raise b.error from None
    finally:
        b.stopping = True  # no stop from here on: the timer may still fire once while it is disarmed
        if armed:
            signal.setitimer(signal.ITIMER_PROF, 0)
            signal.signal(signal.SIGPROF, previous)
        _active.budget = outer


@contextmanager
def watchdog(seconds: float | None, what: str, started: float | None = None, grace: float = 0.25) -> Iterator[None]:
    """End the process (one line on stderr, exit 2) if the block is still running ``grace`` s of CPU past the limit.

    For a command line that owns its process: the last layer, for a main thread held inside a C++
    call. ``started``: a ``time.process_time()`` the limit counts from (default: now).
    """
    if seconds is None:
        yield
        return
    origin = time.process_time() if started is None else started
    done = threading.Event()
    line = ("adaptive-of: error: " + spent_error(what, seconds).one_line() + "\n").encode("utf-8", "replace")

    def watch() -> None:
        while not done.wait(0.02):
            if time.process_time() - origin > seconds + grace:
                os.write(2, line)
                os._exit(2)

    thread = threading.Thread(target=watch, name="adaptive-of budget watchdog", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
