"""numba in this process: whether it can start here, and a kernel call that SIGINT and SIGTERM interrupt.

:func:`unusable` says why numba cannot run the kernels in this process (it
is not importable with this environment, an environment variable it reads
cannot be parsed, or ``NUMBA_DISABLE_JIT`` is set); ``simulate_batch``
then refuses ``backend="numba"`` with one line and runs ``backend="auto"``
on numpy. :func:`call` runs a kernel so that a signal is acted on while it
runs: the kernel is compiled (or loaded) in the calling thread, then run in
a helper thread while the calling thread waits; on an exception there
(:class:`KeyboardInterrupt`, the command line's ``Interrupted``) the
kernel's stop flag (:mod:`formation.engine._stop`) is set, the helper
returns at its next step and the exception goes on. Nothing here imports
numba until it is called.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
import sys
import threading
import warnings
from typing import Any

import numpy as np

__all__ = ["UnavailableError", "call", "unusable"]

#: How numba says that it could not parse one of its environment variables (it then uses the default).
_ENV_WARNING = re.compile(
    r"Environment variable '(\w+)' is defined but its associated value '(.*?)' could not be parsed", re.S
)


class UnavailableError(RuntimeError):
    """numba cannot run a kernel here (its threads do not start); ``str(err)`` is one line, as :func:`unusable`'s."""


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def _environment() -> str:
    """numba's environment variables that are set, as ``NAME='VALUE'`` (empty if none)."""
    names = sorted(k for k in os.environ if k.startswith("NUMBA_") and k != "NUMBA_CACHE_DIR")
    return ", ".join(f"{k}={os.environ[k]!r}" for k in names)


def _cannot_start(what: str) -> str:
    env = _environment()
    return f"numba cannot start{f' with {env}' if env else ''} ({what})"


def _import() -> str | None:
    """Import numba; why it cannot run (its import fails, or it could not parse one of its variables)."""
    if "numba" in sys.modules:
        return None  # imported before (its warnings, if any, were shown then)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            import numba  # noqa: F401
        except Exception as err:  # numba reads its environment when imported (NUMBA_NUM_THREADS=0 raises)
            return _cannot_start(_first_line(err))
    why = None
    for w in caught:
        m = _ENV_WARNING.match(str(w.message))
        if m is None:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        elif why is None:
            why = f"numba cannot start: its environment variable {m[1]}={m[2]!r} could not be parsed"
    return why


@functools.cache
def unusable() -> str | None:
    """Why numba cannot run the kernels in this process (one line), or ``None``; imports numba once.

    numba must be installed (:func:`formation.engine.available`).
    """
    why = _import()
    if why is not None:
        return why
    from numba.core import config

    if getattr(config, "DISABLE_JIT", False):
        return "NUMBA_DISABLE_JIT is set (the engine runs only compiled code); unset it"
    return None


def _threads() -> None:
    """Start numba's thread pool here (once), or raise :class:`UnavailableError` (an unknown threading layer)."""
    import numba

    try:
        numba.get_num_threads()  # starts the threading layer the first time
    except Exception as err:
        raise UnavailableError(_cannot_start(f"its threads: {_first_line(err)}")) from None


def _compile(kernel: Any, args: tuple[Any, ...]) -> None:
    """Compile ``kernel`` for ``args``, or load it from the cache, in this thread (an interrupt stops it at once).

    The types are numba's own for a call (``typeof_pyval``), so the call
    that follows finds the compiled version. A stand-in without ``compile``
    (a test's wrapper) is left to compile itself.
    """
    compile_ = getattr(kernel, "compile", None)
    typeof = getattr(kernel, "typeof_pyval", None)
    if compile_ is not None and typeof is not None:
        compile_(tuple(typeof(a) for a in args))


def _finish(worker: threading.Thread) -> None:
    """Wait for ``worker``, which stops at its next step; a second signal does not cut the wait short."""
    while worker.is_alive():
        with contextlib.suppress(BaseException):
            worker.join()


def call(kernel: Any, *args: Any, parallel: bool = False, short: bool = False) -> None:
    """``kernel(*args, stop)`` to the end, or until the calling thread is interrupted.

    In the main thread (where Python runs signal handlers) the kernel runs
    in a helper thread: the main thread waits, and a signal handler's
    exception (KeyboardInterrupt, ``Interrupted``) sets ``stop``, waits for
    the helper to leave the time loop and is raised. Elsewhere (a Dask
    thread), and for a ``short`` run (one that ends sooner than a signal
    needs an answer; a thread's start and join cost milliseconds on a busy
    machine), the kernel runs in the calling thread. ``parallel``: the
    kernel shares its scenarios out over numba's threads (started here first).

    Raises
    ------
    UnavailableError
        numba's threads cannot start (``parallel``).
    """
    stop = np.zeros(1, dtype=np.int64)
    full = (*args, stop)
    if parallel:
        _threads()  # before compiling or loading a parallel kernel, which starts them too
    if short or threading.current_thread() is not threading.main_thread():
        kernel(*full)
        return
    _compile(kernel, full)
    failed: list[BaseException] = []

    def work() -> None:
        try:
            kernel(*full)
        except BaseException as err:  # handed to the caller
            failed.append(err)

    worker = threading.Thread(target=work, name="formation-kernel", daemon=True)
    worker.start()
    try:
        worker.join()
    except BaseException:
        stop[0] = 1
        _finish(worker)
        raise
    if failed:
        raise failed[0]
