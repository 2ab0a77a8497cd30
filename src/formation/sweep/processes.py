"""The :class:`Processes` executor: worker processes of this machine, and how they end.

Each worker (:class:`_Worker`) runs one chunk at a time, sent over a pipe;
it ignores SIGINT, exits quietly on SIGTERM and dies with the main process
(:func:`_die_with`). A worker that ends while it runs a chunk is
:class:`WorkerDiedError`. :mod:`formation.sweep.executors` re-exports all of it.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from types import FrameType
from typing import Any

from formation.sweep.chunks import ChunkResult, ChunkTask, run_chunk

__all__ = ["WATCHDOG_SECONDS", "Processes", "WorkerDiedError", "check_workers"]

#: Seconds ended workers get to exit before they are killed.
_STOP_SECONDS = 5.0

#: How often a worker process checks that the main process is still there [s].
WATCHDOG_SECONDS = 1.0


def check_workers(workers: Any) -> int | None:
    """``workers`` if ``None`` or a positive integer.

    Raises
    ------
    ValueError
        ``workers: expected a positive integer, got ...``.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    return workers


class Processes:
    """Run the chunks in worker processes of this machine, one chunk at a time each.

    The workers are :mod:`multiprocessing` processes (default start method)
    owned by this object; each takes the next queued chunk when it is done
    with one; a task is taken from ``tasks`` only when a worker is free for
    it. :meth:`stop` drops the queued chunks and ends the workers (SIGTERM,
    then SIGKILL after 5 s). A worker ignores SIGINT (Ctrl-C reaches the
    whole process group: the main process decides), on SIGTERM exits quietly
    (no traceback), removing the temporary file of the chunk it was writing,
    and dies with the main process: on Linux the kernel sends it SIGTERM
    when the main process ends (``prctl(PR_SET_PDEATHSIG)``), and everywhere
    a watchdog thread checks every :data:`WATCHDOG_SECONDS` that the main
    process is still there, so a ``kill -9`` of the main process leaves no
    orphans. A worker that dies while running a chunk (killed by the
    system's out-of-memory killer, ``kill -9``) ends the run with
    :class:`WorkerDiedError` (a ``BrokenProcessPool``); the chunks finished
    before are kept, and a resumed run goes on from them.

    Parameters
    ----------
    workers : int, optional
        Number of worker processes (default: the number of CPUs; never more
        than there are chunks).
    """

    name = "processes"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = check_workers(workers)
        self._pool: list[_Worker] = []

    def __repr__(self) -> str:
        return f"Processes(workers={self.workers!r})"

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[ChunkResult]:
        """Run the tasks on the workers; yield each result as it arrives (in any order)."""
        queue = iter(tasks)
        if self._pool:
            raise RuntimeError("Processes: a run is under way; one at a time")
        ctx = multiprocessing.get_context()
        try:
            for _ in range(self.workers or os.cpu_count() or 1):
                task = next(queue, None)
                if task is None:
                    break
                worker = _Worker.start(ctx)
                self._pool.append(worker)
                worker.give(task)
            while busy := [w for w in self._pool if w.task is not None]:
                ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
                for w in busy:
                    if w.conn in ready or w.process.sentinel in ready:
                        result = w.receive()
                        w.give(next(queue, None))  # None: nothing left, the worker exits
                        yield result
        finally:
            self.stop()

    def stop(self) -> None:
        """Drop the queued tasks and end every worker: busy ones are terminated, idle ones have exited."""
        pool, self._pool = self._pool, []
        for w in pool:
            if w.task is not None and w.process.is_alive():
                w.process.terminate()
        deadline = time.monotonic() + _STOP_SECONDS
        for w in pool:
            w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join()
            w.conn.close()


#: Exit codes of a worker killed from outside: SIGKILL (the out-of-memory killer, ``kill -9``), SIGTERM.
_FROM_OUTSIDE = frozenset({-signal.SIGKILL, -signal.SIGTERM})


class WorkerDiedError(BrokenProcessPool):
    """A worker process ended while it ran chunk ``chunk``.

    Killed from outside (SIGKILL: out of memory, ``kill -9``; SIGTERM) or
    for an unknown reason, it is not a bug of the sweep; any other exit (an
    exit code of its own, SIGSEGV) may be one, and says so (``maybe_bug``).
    Either way the chunks finished before are kept and ``resume=True`` goes
    on from them. ``exitcode`` is the worker's (``-N``: killed by signal
    ``N``; ``None``: unknown, as for a Dask worker).
    """

    def __init__(self, exitcode: int | None, chunk: str) -> None:
        self.exitcode, self.chunk = exitcode, chunk
        self.maybe_bug = exitcode is not None and exitcode not in _FROM_OUTSIDE
        if exitcode is None:
            how = "exit code unknown"
        elif exitcode < 0:
            how = f"killed by signal {_signal_name(-exitcode)}"
        else:
            how = f"exit code {exitcode}"
        tail = ", which may be a bug (please report it)" if self.maybe_bug else ""
        super().__init__(f"a worker process ended ({how}) while running chunk {chunk}{tail}")

    def __reduce__(self) -> tuple[Any, ...]:
        return type(self), (self.exitcode, self.chunk)


def _signal_name(signum: int) -> str:
    """``SIGKILL`` for 9; the number itself for one that is not a signal of this system."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


@dataclass
class _Worker:
    """A worker process, the main process's end of its pipe, and the task it runs (``None``: idle)."""

    process: BaseProcess
    conn: Connection
    task: ChunkTask | None = None

    @classmethod
    def start(cls, ctx: Any) -> _Worker:
        ours, theirs = ctx.Pipe()
        process = ctx.Process(target=_work, args=(theirs, os.getpid()), daemon=True, name="formation-sweep-worker")
        # SIGINT and SIGTERM are blocked across the fork: the worker inherits the mask and unblocks them only
        # once its own handlers are in place (a signal in between would run the main process's handlers there).
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        theirs.close()  # only the worker holds its end: its death reads as EOF here
        return cls(process, ours)

    def give(self, task: ChunkTask | None) -> None:
        """Send a task; ``None`` tells an idle worker to exit."""
        self.task = task
        if task is None:
            with contextlib.suppress(OSError):  # it is gone already
                self.conn.send(None)
        else:
            try:
                self.conn.send(task)
            except OSError:  # it died since its last result (a closed pipe): as if it died on this task
                self.process.join(_STOP_SECONDS)
                raise WorkerDiedError(self.process.exitcode, task.path) from None

    def receive(self) -> ChunkResult:
        """The result of the task it ran; re-raise the task's exception; a dead worker is WorkerDiedError."""
        try:
            ok, value, where = self.conn.recv()
        except (EOFError, OSError):
            self.process.join(_STOP_SECONDS)
            raise WorkerDiedError(self.process.exitcode, self.task.path if self.task else "?") from None
        if ok:
            return ChunkResult(*value)
        value.add_note(f"raised in a worker process:\n{where}")
        raise value


def _work(conn: Connection, main: int) -> None:
    """A worker's loop: run the tasks sent on ``conn``, send back ``(ok, result or exception, traceback)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the main process ends the workers
    signal.signal(signal.SIGTERM, _exit_on_sigterm)  # also undoes a handler inherited on fork
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})  # blocked across the fork
    _die_with(main)
    while True:
        try:
            task = conn.recv()
        except EOFError:  # the main process is gone
            return
        if task is None:
            return
        try:
            result = run_chunk(task)
        except Exception as exc:
            where = traceback.format_exc()
            try:
                conn.send((False, exc, where))
            except Exception:  # an exception that does not pickle
                conn.send((False, RuntimeError(f"{type(exc).__name__}: {exc}"), where))
        else:
            conn.send((True, result, ""))


def _die_with(main: int) -> None:
    """End this worker (SIGTERM to itself: it exits quietly) when the main process ``main`` ends.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGTERM)``, the kernel's own notice.
    Everywhere: a daemon thread that checks every :data:`WATCHDOG_SECONDS`
    that the parent is still the one the worker started with and ``main``
    still exists.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # 1: PR_SET_PDEATHSIG

    def gone() -> bool:
        if os.getppid() != parent:
            return True
        try:
            os.kill(main, 0)
        except ProcessLookupError:
            return True
        except OSError:  # exists, another user's (cannot happen for our parent, but do not guess)
            return False
        return False

    def watch() -> None:
        while not gone():
            time.sleep(WATCHDOG_SECONDS)
        os.kill(os.getpid(), signal.SIGTERM)

    if gone():  # the main process ended before the notice was asked for
        os.kill(os.getpid(), signal.SIGTERM)
    threading.Thread(target=watch, name="formation-sweep-watchdog", daemon=True).start()


def _exit_on_sigterm(signum: int, frame: FrameType | None) -> None:
    """Exit quietly, unwinding (a chunk file being written is removed, never left half-written)."""
    raise SystemExit(128 + signum)
