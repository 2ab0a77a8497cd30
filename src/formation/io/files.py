"""Files that appear complete or not at all: a temporary file beside the target, then a rename.

:func:`write_file_atomic` and :func:`write_files_atomic` (several files renamed
together once all are written) are the writers of every file the tool makes
(``docs/outputs.md``, principle 2); :func:`signals_deferred` holds SIGINT and
SIGTERM back while renames run. Nothing here knows about markers
(:mod:`formation.io.markers`) or output folders (:mod:`formation.io.atomic`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["file_mode", "signals_deferred", "write_file_atomic", "write_files_atomic"]


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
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


def file_mode() -> int:
    """Permissions of a new file under the current umask (``0o666 & ~umask``)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_file_atomic(path: str | os.PathLike[str], write: Callable[[str], object], *, suffix: str = "") -> None:
    """Make ``path`` by ``write(tmp)`` into a temporary file next to it, then ``os.replace``.

    The file gets the usual permissions (:func:`file_mode`, not the 0600 of a
    temporary file); on any error or interruption the temporary file is
    removed and ``path`` is left as it was. The temporary file's name ends
    with ``.tmp`` and ``suffix`` (``".gif"``: for writers that go by the suffix).
    """
    write_files_atomic(Path(path).parent, {Path(path).name: write}, suffix=suffix)


def write_files_atomic(
    folder: str | os.PathLike[str],
    files: dict[str, Callable[[str], object]],
    *,
    suffix: str = "",
    before_replace: Callable[[], object] | None = None,
    after_replace: Callable[[], object] | None = None,
) -> list[Path]:
    """Write several files of ``folder`` together: each into a temporary file, then all renamed into place.

    Nothing is replaced until every file is written, so a full disk or an
    interruption leaves all previous files as they were (the renames do not
    need space). ``before_replace`` (if given) is called once every file is
    written, before the first rename; if it raises, nothing is replaced.
    ``after_replace`` (if given) is called once every file is renamed into
    place, with SIGINT and SIGTERM still held back as for the renames.
    Returns the paths, in the order of ``files``.
    """
    folder = Path(folder)
    temps: list[tuple[str, Path]] = []
    try:
        for name, write in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{name[:100]}-", suffix=".tmp" + suffix, dir=folder)
            os.close(fd)
            temps.append((tmp, folder / name))
            write(tmp)
            os.chmod(tmp, file_mode())
        if before_replace is not None:
            before_replace()
        with signals_deferred():
            for tmp, path in temps:
                os.replace(tmp, path)
            if after_replace is not None:
                after_replace()
    except BaseException:
        for tmp, _ in temps:
            Path(tmp).unlink(missing_ok=True)
        raise
    return [path for _, path in temps]
