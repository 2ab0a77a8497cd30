"""Wait for a condition a test can see (a file written, a process gone, a ready line), never for a guessed delay;
start a child whose signals arrive (:func:`default_signals`)."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from typing import IO


def wait_until(ready: Callable[[], bool], what: str, timeout: float = 120.0, poll: float = 0.05) -> None:
    """Return once ``ready()`` is true; fail the test naming ``what`` if it is not within ``timeout`` seconds.

    The timeout is generous (a loaded machine is slow, not wrong); the poll only
    bounds how late the test notices.
    """
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout:g} s: {what}")
        time.sleep(poll)


def read_line(stream: IO[str], what: str, timeout: float = 120.0) -> str:
    """The next line of a child's ``stream`` (its ready line); fail the test naming ``what`` if none within ``timeout``.

    A thread reads, so a child that hangs before saying it is ready fails the test
    instead of hanging it; the caller ends the child (then the thread's read ends too).
    """
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(stream.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    if not got:
        raise AssertionError(f"not within {timeout:g} s: {what}")
    return got[0]


def default_signals() -> None:
    """``preexec_fn`` of a child that a test signals: SIGINT at its default, SIGINT and SIGTERM not blocked.

    Whatever the test process has: a shell without job control starts it with
    SIGINT ignored, and a runner may block signals (the mask is inherited across exec).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
