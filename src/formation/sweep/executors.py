"""Executors: where the chunks of a sweep run.

An :class:`Executor` is one object: :meth:`~Executor.run` takes the list of
chunk tasks (:class:`~formation.sweep.chunks.ChunkTask`) and yields each
one's :class:`~formation.sweep.chunks.ChunkResult` as it finishes;
:meth:`~Executor.stop` ends a run at once (on an interruption, or when a
chunk failed): queued chunks are dropped and running ones ended. A chunk
file is written atomically, so it is there whole or not at all. Three ship:

* :class:`InProcess`: one chunk after the other, here;
* :class:`Processes`: worker processes of this machine;
* :class:`Dask`: Dask distributed, a ``LocalCluster`` or an existing cluster.

:func:`get_executor` maps the names of the command line (:data:`EXECUTORS`)
to them. Which executor runs a sweep never changes its rows.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from itertools import islice
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from types import FrameType
from typing import Any, Protocol, runtime_checkable

from formation.errors import MissingPackageError, install_line, require
from formation.sweep.chunks import ChunkResult, ChunkTask, run_chunk

__all__ = ["CONNECT_SECONDS", "EXECUTORS", "WATCHDOG_SECONDS", "Dask", "Executor", "InProcess", "Processes",
           "SchedulerUnreachableError", "WorkerDiedError", "bad_executor", "check_scheduler", "check_workers",
           "get_executor"]

#: Executor names of :func:`get_executor` (and of ``formation sweep --executor``).
EXECUTORS = ("inprocess", "processes", "dask")

#: Seconds ended workers get to exit before they are killed.
_STOP_SECONDS = 5.0

#: Seconds :class:`Dask` waits to connect to a ``scheduler`` before giving up.
CONNECT_SECONDS = 10.0

#: A scheduler address: ``[PROTOCOL://]HOST:PORT``.
_ADDRESS = re.compile(r"(?:(tcp|tls|ws|wss|ucx|inproc)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.-]+):([0-9]{1,5})")

#: Loggers of Dask distributed (and what it runs on) kept quiet unless ``verbose``.
_DASK_LOGGERS = ("distributed", "tornado", "asyncio")

#: How often a worker process checks that the main process is still there [s].
WATCHDOG_SECONDS = 1.0


@runtime_checkable
class Executor(Protocol):
    """Runs the chunk tasks of a sweep.

    Attributes
    ----------
    name : str
        Recorded in ``sweep.json`` (``executor``).
    workers : int or None
        Recorded in ``sweep.json`` (``workers``; ``None``: the default).
    """

    name: str
    workers: int | None

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[ChunkResult]:
        """Run every task (:func:`formation.sweep.chunks.run_chunk`); yield each result as it finishes.

        A task that raises ends the run: the exception propagates out of
        the iteration after :meth:`stop`.
        """
        ...

    def stop(self) -> None:
        """End the run now: drop the queued tasks, end the running ones. Safe to call at any time, again."""
        ...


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


class InProcess:
    """Run the chunks one after the other in this process (the default)."""

    name = "inprocess"
    workers: int | None = None

    def __repr__(self) -> str:
        return "InProcess()"

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[ChunkResult]:
        """Run each task here, in order; yield its result."""
        for task in tasks:
            yield run_chunk(task)

    def stop(self) -> None:
        """Nothing runs in the background: an interruption stops the chunk where it is."""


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


class SchedulerUnreachableError(ConnectionError):
    """:class:`Dask` could not connect to its ``scheduler`` within :data:`CONNECT_SECONDS`."""


def check_scheduler(scheduler: Any) -> str | None:
    """``scheduler`` if ``None`` or an address ``[PROTOCOL://]HOST:PORT`` (``tcp://10.0.0.5:8786``).

    Raises
    ------
    ValueError
        ``scheduler: expected an address tcp://HOST:PORT, got ...``.
    """
    if scheduler is None:
        return None
    m = _ADDRESS.fullmatch(scheduler) if isinstance(scheduler, str) else None
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise ValueError(f"scheduler: expected an address tcp://HOST:PORT, got {scheduler!r}")
    return scheduler


class Dask:
    """Run the chunks on Dask distributed (``pip install 'formation-control[sweep]'``).

    Without ``scheduler`` a ``LocalCluster`` of ``workers`` single-threaded
    worker processes is started on 127.0.0.1 for the run; with
    ``scheduler="tcp://HOST:PORT"`` an existing cluster is used (connecting
    gives up after :data:`CONNECT_SECONDS`, 10 s, with
    :class:`SchedulerUnreachableError`). Workers write the chunk files
    themselves, so the output folder must be on a file system they share. A
    chunk whose worker dies is run again elsewhere (Dask's retries, up to 3);
    one whose workers keep dying (Dask's ``KilledWorker``) ends the run with
    :class:`WorkerDiedError` (exit code unknown), as for :class:`Processes`.
    Tasks are submitted a few per worker ahead, as earlier ones finish.
    :meth:`stop` closes the client (the scheduler drops the chunks no client
    wants any more) and the local cluster.

    Dask's own logging (of this process and of the local cluster's workers)
    is silenced unless ``verbose``: a successful run, an interrupted one or a
    closing cluster print nothing. The local cluster's processes ignore
    SIGINT (Ctrl-C reaches the whole process group; this process ends them).

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: the number of CPUs).
    scheduler : str, optional
        Address of an existing cluster, ``[PROTOCOL://]HOST:PORT``.
    verbose : bool
        Let Dask log (warnings and errors of the scheduler, workers and comms).
    """

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None, verbose: bool = False) -> None:
        require("distributed", "sweep", "executor 'dask'")
        self.workers = check_workers(workers)
        self.scheduler = check_scheduler(scheduler)
        self.verbose = bool(verbose)
        self._client: Any = None
        self._cluster: Any = None

    def __repr__(self) -> str:
        return f"Dask(workers={self.workers!r}, scheduler={self.scheduler!r})"

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[ChunkResult]:
        """Submit the tasks to the cluster, a few per worker ahead; yield each result as it finishes."""
        queue = iter(tasks)
        first = next(queue, None)
        if first is None:
            return
        try:
            from distributed import Client, KilledWorker, LocalCluster, as_completed
        except ImportError as exc:  # pragma: no cover - found when constructed, then not importable
            raise MissingPackageError(f"executor 'dask': cannot import distributed ({exc}): "
                                      f"{install_line('sweep')}") from exc
        with self._quiet():
            try:
                if self.scheduler is None:
                    with _sigint_ignored():  # inherited by the cluster's processes
                        self._cluster = LocalCluster(
                            n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                            # Any free local port, no dashboard: the scheduler's HTTP server
                            # otherwise wants :8787 and warns when another cluster holds it.
                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                            scheduler_kwargs={"dashboard": False},
                            silence_logs=logging.WARNING if self.verbose else logging.CRITICAL,
                        )
                    self._client = Client(self._cluster)
                else:
                    try:
                        self._client = Client(self.scheduler, timeout=CONNECT_SECONDS)
                    except (OSError, TimeoutError) as err:
                        raise SchedulerUnreachableError(
                            f"scheduler: cannot connect to {self.scheduler} within {CONNECT_SECONDS:g} s ({err})"
                        ) from None
                ahead = 2 * max(1, sum(self._client.nthreads().values()))
                done, chunks = as_completed(), {}
                for task in (first, *islice(queue, ahead - 1)):
                    done.add(fut := self._client.submit(run_chunk, task, retries=3, pure=False))
                    chunks[fut.key] = task.path
                for fut in done:
                    try:
                        result = fut.result()
                    except KilledWorker:  # a worker died on it on each try (out of memory, killed)
                        raise WorkerDiedError(None, chunks[fut.key]) from None
                    more = next(queue, None)
                    if more is not None:
                        done.add(new := self._client.submit(run_chunk, more, retries=3, pure=False))
                        chunks[new.key] = more.path
                    yield result
            finally:
                self.stop()

    @contextlib.contextmanager
    def _quiet(self) -> Iterator[None]:
        """Dask's loggers at CRITICAL for the run (unless ``verbose``); their levels are restored after."""
        if self.verbose:
            yield
            return
        loggers = [logging.getLogger(n) for n in _DASK_LOGGERS]
        levels = [lg.level for lg in loggers]
        for lg in loggers:
            lg.setLevel(logging.CRITICAL)
        try:
            yield
        finally:
            for lg, level in zip(loggers, levels, strict=True):
                lg.setLevel(level)

    def stop(self) -> None:
        """Close the client, then the local cluster if this object started one."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        with self._quiet():
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while processes are started (in the main thread only), so that they inherit it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def bad_executor(value: object) -> ValueError:
    """The error for an ``executor`` that is neither a name of :data:`EXECUTORS` nor an :class:`Executor`."""
    return ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {value!r}")


def get_executor(
    name: str, workers: int | None = None, scheduler: str | None = None, verbose: bool = False
) -> Executor:
    """The executor of a name of :data:`EXECUTORS` (``formation sweep --executor``).

    Parameters
    ----------
    name : {"inprocess", "processes", "dask"}
    workers : int, optional
        Worker processes of ``"processes"`` and of the local cluster of
        ``"dask"`` (checked, and otherwise unused, for ``"inprocess"``).
    scheduler : str, optional
        ``"dask"`` only: the address of an existing cluster.
    verbose : bool
        ``"dask"`` only: let Dask log.

    Returns
    -------
    Executor
        :class:`InProcess`, :class:`Processes` or :class:`Dask`.

    Raises
    ------
    ValueError
        On an unknown name, a bad ``workers`` or a bad ``scheduler`` address.
    """
    if not isinstance(name, str) or name not in EXECUTORS:
        raise bad_executor(name)
    workers = check_workers(workers)
    if name == "processes":
        return Processes(workers)
    if name == "dask":
        return Dask(workers, scheduler, verbose)
    return InProcess()
