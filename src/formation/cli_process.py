"""The process around a command of :mod:`formation.cli`: signals, warnings, a closed stdout, matplotlib's folder.

Nothing here is a command; :func:`formation.cli.main` uses these so that every
command ends in one line and a documented exit code (docs/errors.md).
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import typer

from formation.scenario import one_line

__all__ = ["EXIT_CLOSED_STDOUT", "EXIT_WORKER_DIED", "BadInputError", "Interrupted", "StdoutClosedError", "StdoutError",
           "closed_stdout", "matplotlib_config_dir", "obstacle_text", "quiet", "say", "signals", "standard_streams",
           "warnings_if_ok"]


class BadInputError(Exception):
    """A user error: one line, exit code 2 (raised by the command modules; :func:`formation.cli.main` prints it)."""


@contextlib.contextmanager
def warnings_if_ok() -> Iterator[None]:
    """Hold the warnings of a block back; show them only if it succeeds (an error stays one line)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for text, w in {str(w.message): w for w in caught}.items():  # each once
        warnings.showwarning(text, w.category, w.filename, w.lineno)


class Interrupted(BaseException):
    """SIGINT or SIGTERM, raised where the program is (typer would swallow KeyboardInterrupt)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signum)


@contextlib.contextmanager
def signals() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into :class:`Interrupted` (unless they are ignored, as under nohup)."""
    installed: dict[int, object] = {}
    if threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            installed[signal.SIGINT] = signal.signal(signal.SIGINT, _raise_interrupted)
        if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
            installed[signal.SIGTERM] = signal.signal(signal.SIGTERM, _raise_interrupted)
    try:
        yield
    finally:
        for sig, handler in installed.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]


def shown(text: object) -> str:
    """``text`` as any terminal takes it: bytes of a file name that are not UTF-8 (surrogate escapes) as ``\\xNN``."""
    s = str(text)
    try:
        return s.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a surrogate that no file name gave
        return s.encode("utf-8", "backslashreplace").decode("utf-8")


def say(line: str) -> None:
    """Write ``line`` on stderr; if stderr cannot be written (closed, a full device), nothing, and never raise.

    A message nobody can read must not change how the command ends: the exit
    code stays the one of the error (docs/errors.md).
    """
    try:
        typer.echo(line, err=True)
    except (OSError, ValueError):  # ValueError: a closed file object
        _lose(sys.stderr)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    say(f"formation: warning: {one_line(str(message))}")


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Library warnings as one line each; no floating-point warnings (non-finite values are errors)."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.showwarning = _show_warning
        yield


#: Exit code when the reader of stdout went away (``formation check paper | head -c0``): 128 + SIGPIPE, as a shell.
EXIT_CLOSED_STDOUT = 141


#: Exit code when a worker process of a sweep was killed from outside while it ran a chunk (out of memory,
#: ``kill -9``): not a bug. A worker that ended otherwise (an exit code of its own, SIGSEGV) is exit 1.
EXIT_WORKER_DIED = 3


def _lose(stream: object) -> None:
    """Point the file descriptor of ``stream`` at the null device: what is still buffered goes nowhere, quietly.

    Python flushes sys.stdout and sys.stderr at exit; a flush that fails there
    prints 'Exception ignored' and changes the exit code to 120.
    """
    try:
        fd = stream.fileno()  # type: ignore[attr-defined]
        devnull = os.open(os.devnull, os.O_WRONLY)
    except (AttributeError, OSError, ValueError):  # None, or no descriptor (a captured stream)
        return
    with contextlib.suppress(OSError):
        os.dup2(devnull, fd)
    os.close(devnull)


def closed_stdout() -> None:
    """stdout was closed early: no message (nobody reads it), no 'Exception ignored' at exit; exit 141."""
    _lose(sys.stdout)
    sys.exit(EXIT_CLOSED_STDOUT)


class StdoutError(Exception):
    """stdout cannot be written (a full device, an I/O error), but it is open: one line on stderr, exit 2.

    Not an ``OSError``, so that no command takes it for an error of its output
    folder; a closed pipe is :class:`StdoutClosedError` (exit 141, no message).
    """

    def __init__(self, err: OSError) -> None:
        super().__init__(f"stdout: cannot write ({err.strerror or err})")


class StdoutClosedError(BrokenPipeError):
    """The reader of stdout went away (a closed pipe): exit 141, no message.

    Raised by the guarded stdout only, so that a broken pipe elsewhere (to a
    worker process, a socket of a cluster) is never taken for a closed stdout.
    """


class _GuardedStdout:
    """sys.stdout whose write errors are :class:`StdoutError` or, a closed pipe, :class:`StdoutClosedError`.

    The first error sticks: every later write raises it again (the output is
    incomplete already), even if a caller swallowed it (click probes a stream
    with an empty write). Its ``buffer`` (where click writes bytes, as for an
    ASCII stdout) is guarded alike and shares the first error.
    """

    def __init__(self, stream: Any, text: _GuardedStdout | None = None) -> None:
        self._stream = stream
        self._text = text or self  # holds the first error, for the text stream and its buffer
        self._failed: StdoutError | None = None

    def _guard(self, call: Any, *args: Any) -> Any:
        if self._text._failed is not None:
            raise self._text._failed
        try:
            return call(*args)
        except BrokenPipeError as err:
            if isinstance(err, StdoutClosedError):
                raise
            raise StdoutClosedError(err.errno, err.strerror) from None
        except OSError as err:
            self._text._failed = StdoutError(err)
            raise self._text._failed from None

    def write(self, data: Any) -> int:
        return self._guard(self._stream.write, data)

    def flush(self) -> None:
        self._guard(self._stream.flush)

    @property
    def buffer(self) -> _GuardedStdout:
        """The binary stream below, guarded (AttributeError if there is none, as for the stream)."""
        return _GuardedStdout(self._stream.buffer, self._text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def _fill_closed_descriptors() -> bool:
    """Open the null device on a closed stdin, stdout or stderr (``>&-``); whether stdout was closed.

    Else the first file the command opens would get descriptor 1 or 2, and
    whatever a library (or a worker process inheriting it) writes on stdout
    or stderr would land in that file.
    """
    closed = []
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
            continue
        except OSError:
            pass
        closed.append(fd)
        with contextlib.suppress(OSError):
            new = os.open(os.devnull, os.O_RDONLY if fd == 0 else os.O_WRONLY)
            if new != fd:
                os.dup2(new, fd)
                os.close(new)
    return 1 in closed


@contextlib.contextmanager
def standard_streams() -> Iterator[bool]:
    """The standard streams of a command: closed ones opened on the null device, stdout guarded.

    Yields whether stdout was closed (``formation check paper >&-``): the
    command then runs, its output goes nowhere and it ends as for a closed pipe
    (exit 141, :func:`closed_stdout`). Writing to a stdout that is open but
    cannot be written (``> /dev/full``) raises :class:`StdoutError`.
    """
    closed = _fill_closed_descriptors()  # descriptor 1 only: a program embedding main() may set sys.stdout = None
    saved, saved_err = sys.stdout, sys.stderr  # click may swap both (its PacifyFlushWrapper on EPIPE)
    if saved is not None:
        sys.stdout = _GuardedStdout(saved)
    try:
        yield closed
    except StdoutError:
        _lose(saved)  # what is still buffered would fail again at exit
        raise
    finally:
        sys.stdout, sys.stderr = saved, saved_err


def _usable_dir(path: Path) -> bool:
    """Matplotlib's own test of its config and cache folders: creatable and writable."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK) and path.is_dir()


def matplotlib_config_dir() -> None:
    """Point matplotlib at a private temporary folder when its own is unusable (issue 12, M1).

    Matplotlib then falls back to a temporary folder itself but logs two
    unprefixed warning lines on stderr, on an otherwise successful run. The
    folders checked are the ones matplotlib uses: ``MPLCONFIGDIR`` when set,
    else the XDG config and cache folders. The temporary folder is removed at
    exit. The library (``import formation``) never does this.
    """
    import atexit
    import shutil
    import tempfile

    configured = os.environ.get("MPLCONFIGDIR")
    try:
        if configured:
            candidates = [Path(configured)]
        elif sys.platform.startswith(("linux", "freebsd")):
            home = Path.home()
            candidates = [
                Path(os.environ.get("XDG_CONFIG_HOME") or home / ".config") / "matplotlib",
                Path(os.environ.get("XDG_CACHE_HOME") or home / ".cache") / "matplotlib",
            ]
        else:
            candidates = [Path.home() / ".matplotlib"]
        if all(_usable_dir(c) for c in candidates):
            return
        tmp = tempfile.mkdtemp(prefix="formation-matplotlib-")
    except (OSError, RuntimeError):  # no home, no usable temporary folder: leave it to matplotlib
        return
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    os.environ["MPLCONFIGDIR"] = tmp


def obstacle_text(s: dict[str, Any]) -> str:
    """``"obstacle contact=true closest -4.131 m (F4-building), "`` of a summary with obstacles, else ``""``."""
    if "obstacle_contact" not in s:
        return ""
    near = s["obstacle_clearance"]
    robot = min(near, key=lambda n: near[n] if near[n] is not None else math.inf)
    return (f"obstacle contact={str(s['obstacle_contact']).lower()} closest {s['obstacle_clearance_overall']:.3f} m "
            f"({robot}-{s['obstacle_clearance_obstacle'][robot]}), ")
