"""Atomic output: folders and files that appear complete or not at all.

:func:`atomic_folder` fills a hidden temporary folder beside the target and
swaps it into place only when complete (atomically with ``renameat2`` on
Linux, SIGINT and SIGTERM held back during the swap); :func:`check_output`
checks a target before any work is done; :func:`remove_stale` removes the
leftovers of killed runs; :func:`write_file_atomic` does the same for one
file. Nothing here knows what a run is.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "RUN_MARKERS",
    "OutputError",
    "atomic_folder",
    "check_output",
    "file_mode",
    "remove_stale",
    "write_file_atomic",
]


class OutputError(OSError):
    """The output folder cannot be written (one line for the user)."""


#: Output folders replaced by :func:`write_run` must hold one of these files
#: (or be empty): an unrelated folder given as ``--out`` is never replaced.
RUN_MARKERS = ("run.json", "summary.json")

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_renameat2: Any = None


def _staging_prefix(name: str, kind: str) -> str:
    """Prefix of the hidden siblings of ``out``: ``.NAME.tmp-PID-`` or ``.NAME.old-PID-``."""
    return f".{name}.{kind}-{os.getpid()}-"


def _staging_pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"\.{re.escape(name)}\.(?:tmp|old)-(\d+)-[A-Za-z0-9_]+")


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    global _renameat2
    if _renameat2 is None:
        try:
            fn = ctypes.CDLL(None, use_errno=True).renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (AttributeError, OSError, TypeError):
            _renameat2 = False
    if _renameat2 is False:
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EPERM):
        return False  # not on this system or file system: fall back to two renames
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back while a swap runs; deliver them (original handlers) right after.

    Python runs signal handlers in the main thread whichever thread the OS
    picked, so swapping the handlers (not the signal mask) is what holds them.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    saved = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler not in (signal.SIG_IGN, None):
            saved[sig] = signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        for signum in pending:
            signal.raise_signal(signum)


def _remove(path: Path) -> None:
    """Remove a folder tree, a file or a symlink (never what a symlink points to); quiet."""
    try:
        if path.is_symlink() or not path.is_dir():
            path.unlink(missing_ok=True)
        else:
            shutil.rmtree(path, ignore_errors=True)
    except OSError:
        pass


def _pid_alive(pid: int) -> bool:
    if os.name != "posix":
        return True  # cannot tell: keep it
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def remove_stale(out: str | Path, before: float) -> list[Path]:
    """Remove hidden ``.NAME.tmp-PID-*`` / ``.NAME.old-PID-*`` siblings of ``out`` left by killed runs.

    Only those whose process ``PID`` is gone and that were last modified
    before ``before`` (a ``time.time()``) are removed, so a run still writing
    beside ``out`` is never touched. Returns the removed paths.
    """
    target = Path(os.path.abspath(out))
    pattern = _staging_pattern(target.name)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if not m or int(m.group(1)) == os.getpid() or _pid_alive(int(m.group(1))):
            continue
        try:
            if entry.stat(follow_symlinks=False).st_mtime >= before:
                continue
        except OSError:
            continue
        _remove(Path(entry.path))
        removed.append(Path(entry.path))
    return removed


def _check_target(out: Path, target: Path, markers: tuple[str, ...]) -> None:
    if target == Path(target.anchor):
        raise OutputError(f"{out}: is the root folder; choose another output folder")
    try:
        cwd = Path.cwd()
    except OSError:
        cwd = None
    if cwd is not None and (target == cwd or target in cwd.parents):
        raise OutputError(f"{out}: is the current folder or one of its parents; choose another output folder")
    if os.path.lexists(target) and not target.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    if markers and target.is_dir():
        try:
            empty = not any(True for _ in target.iterdir())
        except OSError as err:
            raise OutputError(f"{out}: cannot read the existing folder ({err.strerror or err})") from None
        if not empty and not any((target / m).is_file() for m in markers):
            raise OutputError(
                f"{out}: exists and is not the output folder of a run (no {' or '.join(markers)}); "
                f"remove it or choose another output folder"
            )


def check_output(out: str | Path, *, markers: tuple[str, ...] = RUN_MARKERS) -> None:
    """Raise :class:`OutputError` now if :func:`atomic_folder` could not write ``out``.

    The CLI calls this before simulating, so a bad ``--out`` is reported at
    once rather than after the run.
    """
    out = Path(out)
    target = Path(os.path.abspath(out))
    _check_target(out, target, markers)
    anc = target.parent
    while not os.path.lexists(anc) and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{out}: cannot create output folder ({os.strerror(errno.ENOTDIR)}: {anc})")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: cannot create output folder ({os.strerror(errno.EACCES)}: {anc})")


def _swap_into_place(tmp: Path, target: Path) -> None:
    """Put the finished ``tmp`` at ``target``; a previous ``target`` goes only once ``tmp`` is there."""
    if not os.path.lexists(target):
        os.rename(tmp, target)
        return
    if _exchange(tmp, target):
        _remove(tmp)  # now holds the previous output
        return
    old = Path(tempfile.mkdtemp(prefix=_staging_prefix(target.name, "old"), dir=target.parent))
    try:
        os.rename(target, old / "x")
        os.rename(tmp, target)
    except BaseException:
        if os.path.lexists(old / "x") and not os.path.lexists(target):
            os.rename(old / "x", target)  # put the previous output back
        _remove(old)
        raise
    _remove(old)


def atomic_folder(out: str | Path, fill: Callable[[Path], None], *, markers: tuple[str, ...] = ()) -> Path:
    """Create folder ``out`` by calling ``fill(tmp)`` on a fresh folder, then moving it into place.

    The temporary folder ``.NAME.tmp-PID-XXXXXXXX`` lives beside ``out`` (same
    file system, so the move is a rename). A previous ``out`` is swapped out
    atomically (Linux ``renameat2``; elsewhere two renames with SIGINT and
    SIGTERM held back in between) and removed only once the new folder is in
    place. If ``fill`` raises or the process is interrupted, ``out`` is
    untouched and the temporary folder is removed. A process killed outright
    (SIGKILL, power loss) can leave a hidden ``.NAME.tmp-PID-*`` (or
    ``.NAME.old-PID-*``) sibling, never a changed ``out``; the next successful
    call for the same ``out`` removes such leftovers (:func:`remove_stale`).

    Parameters
    ----------
    out : path
    fill : callable
        Writes the folder's content into the path it is given.
    markers : tuple of str
        When given, an existing non-empty ``out`` is replaced only if it holds
        one of these files (the CLI passes :data:`RUN_MARKERS`).

    Raises
    ------
    OutputError
        When ``out`` or its parent cannot be created or written, or ``out`` is
        not something this may replace.
    """
    out = Path(out)
    target = Path(os.path.abspath(out))
    _check_target(out, target, markers)
    start = time.time()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=_staging_prefix(target.name, "tmp"), dir=target.parent))
    except OSError as err:
        raise OutputError(f"{out}: cannot create output folder ({err.strerror or err})") from None
    try:
        try:
            fill(tmp)
            os.chmod(tmp, 0o755)
            with _signals_deferred():
                _swap_into_place(tmp, target)
        except OSError as err:
            if isinstance(err, OutputError):
                raise
            raise OutputError(f"{out}: cannot write output folder ({err.strerror or err})") from None
    except BaseException:
        with _signals_deferred():
            _remove(tmp)
        raise
    remove_stale(target, start)
    return out


def file_mode() -> int:
    """Permissions of a new file under the current umask (``0o666 & ~umask``)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_file_atomic(path: str | os.PathLike[str], write: Callable[[str], object]) -> None:
    """Make ``path`` by ``write(tmp)`` into a temporary file next to it, then ``os.replace``.

    The file gets the usual permissions (:func:`file_mode`, not the 0600 of a
    temporary file); on any error the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
