"""Wait for a condition a test can see (a file written, a process gone), never for a guessed delay."""

from __future__ import annotations

import time
from collections.abc import Callable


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
