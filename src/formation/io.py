"""Writing a run's output folder (the contract's files), atomically.

``write_run(result, out)`` writes ``trajectory.csv``, ``events.csv``,
``summary.json``, ``scenario.toml`` (the resolved scenario, so the run can be
re-drawn and re-run) and the two figures into a temporary folder beside
``out`` and renames it into place only when everything is written. An
interrupted run never leaves a half-written or mixed folder, and an existing
``out`` is replaced only by a complete new one (see :func:`atomic_folder`).

The files hold no timestamps or absolute paths: the same scenario and options
give byte-identical files. Such metadata goes to ``run.json``.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import math
import os
import platform
import re
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from formation.scenario import Scenario

__all__ = [
    "EVENT_COLUMNS",
    "RUN_MARKERS",
    "TRAJECTORY_COLUMNS",
    "OutputError",
    "atomic_folder",
    "check_output",
    "remove_stale",
    "scenario_to_toml",
    "write_run",
]

TRAJECTORY_COLUMNS = ("t", "robot", "x", "y", "theta", "v", "omega", "mode")
EVENT_COLUMNS = ("t", "robot", "event", "case", "leader1", "leader2", "l13d", "l23d", "x", "y", "other")


class OutputError(OSError):
    """The output folder cannot be written (one line for the user)."""


def _fmt(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        if math.isnan(x):
            return ""
        return repr(round(x, 10))
    return str(x)


def _write_trajectory(result: Any, path: Path, chunk: int = 20_000) -> None:
    """Rows of ``trajectory.csv``, formatted ``chunk`` saved steps at a time (bounded memory)."""
    S, N = result.mode.shape
    names = result.names
    modes = result.mode_names()
    with path.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(TRAJECTORY_COLUMNS) + "\n")
        for lo in range(0, S, chunk):
            hi = min(lo + chunk, S)
            t_s = np.char.mod("%.10g", np.round(result.t[lo:hi], 10))
            q, u = result.q[lo:hi], result.u[lo:hi]
            x = np.char.mod("%.10g", q[..., 0])
            y = np.char.mod("%.10g", q[..., 1])
            th = np.char.mod("%.10g", q[..., 2])
            v = np.char.mod("%.10g", u[..., 0])
            w = np.char.mod("%.10g", u[..., 1])
            m = modes[lo:hi]
            f.writelines(
                f"{t_s[s]},{names[i]},{x[s, i]},{y[s, i]},{th[s, i]},{v[s, i]},{w[s, i]},{m[s, i]}\n"
                for s in range(hi - lo)
                for i in range(N)
            )


def _write_events(events: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(EVENT_COLUMNS) + "\n")
        for e in events:
            f.write(",".join(_fmt(e[c]) for c in EVENT_COLUMNS) + "\n")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def scenario_to_toml(sc: Scenario) -> str:
    """The scenario as a TOML document that :func:`formation.load_scenario` reads back."""
    from dataclasses import asdict

    lines = [f"name = {_toml_value(sc.name)}", f"supervisor = {_toml_value(sc.supervisor)}"]
    for table in ("robot", "sim", "gains", "ll", "switching"):
        lines += ["", f"[{table}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in getattr(sc, table).as_dict().items()]
    lines += ["", "[reference]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(sc.reference).items()]
    for f in sc.followers:
        lines += ["", "[[follower]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(f).items()]
    return "\n".join(lines) + "\n"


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
        for sig in pending:
            signal.raise_signal(sig)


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
    removed = []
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


def write_run(result: Any, out: str | Path, *, figures: bool = True, extra: dict | None = None) -> Path:
    """Write the contract's output folder for ``result`` to ``out`` (atomically).

    Parameters
    ----------
    result : formation.sim.Result
    out : path
    figures : bool
        Also draw ``trajectories.png`` and ``distances.png``.
    extra : dict, optional
        Additional keys for ``summary.json`` (e.g. the seed).
    """

    def fill(tmp: Path) -> None:
        _write_trajectory(result, tmp / "trajectory.csv")
        _write_events(result.events, tmp / "events.csv")
        summary = dict(result.summary)
        sc = result.scenario
        summary["offsets"] = {f.name: list(f.offset) for f in sc.followers}
        summary["robot"] = {"D": sc.robot.D, "d": sc.robot.d, "delta": sc.robot.delta}
        if extra:
            summary.update(extra)
        bad = _non_finite(summary)
        if bad:
            from formation.sim import SimulationError

            raise SimulationError(
                f"summary value {bad[0]} is not finite ({bad[1]}): the inputs overflowed; nothing was written"
            )
        (tmp / "summary.json").write_text(
            json.dumps(summary, indent=2, sort_keys=False, allow_nan=False) + "\n", encoding="utf-8"
        )
        (tmp / "scenario.toml").write_text(scenario_to_toml(sc), encoding="utf-8")
        (tmp / "run.json").write_text(
            json.dumps(
                {
                    "formation_version": _version(),
                    "python": platform.python_version(),
                    "numpy": np.__version__,
                    "created_unix": round(time.time(), 3),
                    "source": sc.source,
                },
                indent=2,
            )
            + "\n",
            encoding="utf-8",
        )
        if figures:
            from formation.plot import save_figures

            save_figures(result, tmp)

    return atomic_folder(out, fill, markers=RUN_MARKERS)


def _non_finite(obj: Any, key: str = "") -> tuple[str, float] | None:
    """The first ``(key path, value)`` of a non-finite float in nested dicts and lists, if any."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return key, obj
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list | tuple) else ()
    for k, v in items:
        found = _non_finite(v, f"{key}.{k}" if key and isinstance(k, str) else f"{key}[{k}]" if key else str(k))
        if found:
            return found
    return None


def _version() -> str:
    from formation import __version__

    return __version__


def file_mode() -> int:
    """Permissions of a new file under the current umask (``0o666 & ~umask``)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_file_atomic(path: str | os.PathLike, write: Callable[[str], None]) -> None:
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
