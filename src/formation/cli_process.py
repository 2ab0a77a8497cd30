"""The process around a command of :mod:`formation.cli`: signals, warnings, a closed stdout, matplotlib's folder.

Nothing here is a command; :func:`formation.cli.main` uses these so that every
command ends in one line and a documented exit code (docs/errors.md).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import typer

from formation.scenario import one_line

__all__ = ["EXIT_CLOSED_STDOUT", "Interrupted", "closed_stdout", "matplotlib_config_dir", "quiet", "signals"]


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


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    typer.echo(f"formation: warning: {one_line(str(message))}", err=True)


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Library warnings as one line each; no floating-point warnings (non-finite values are errors)."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.showwarning = _show_warning
        yield


#: Exit code when the reader of stdout went away (``formation check paper | head -c0``): 128 + SIGPIPE, as a shell.
EXIT_CLOSED_STDOUT = 141


def closed_stdout() -> None:
    """stdout was closed early: no message (nobody reads it), no 'Exception ignored' at exit; exit 141."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    sys.exit(EXIT_CLOSED_STDOUT)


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
