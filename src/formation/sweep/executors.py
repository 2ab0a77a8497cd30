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
import multiprocessing
import os
import signal
import time
import traceback
from collections import deque
from collections.abc import Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from types import FrameType
from typing import Any, Protocol, runtime_checkable

from formation.sweep.chunks import ChunkResult, ChunkTask, run_chunk

__all__ = ["EXECUTORS", "Dask", "Executor", "InProcess", "Processes", "bad_executor", "check_workers", "get_executor"]

#: Executor names of :func:`get_executor` (and of ``formation sweep --executor``).
EXECUTORS = ("inprocess", "processes", "dask")

#: Seconds ended workers get to exit before they are killed.
_STOP_SECONDS = 5.0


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
    with one. :meth:`stop` drops the queued chunks and ends the workers
    (SIGTERM, then SIGKILL after 5 s). A worker ignores SIGINT (Ctrl-C
    reaches the whole process group: the main process decides) and on
    SIGTERM removes the temporary file of the chunk it was writing. A worker
    that dies raises :class:`concurrent.futures.process.BrokenProcessPool`.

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
        queue = deque(tasks)
        if not queue:
            return
        if self._pool:
            raise RuntimeError("Processes: a run is under way; one at a time")
        ctx = multiprocessing.get_context()
        try:
            for _ in range(min(self.workers or os.cpu_count() or 1, len(queue))):
                worker = _Worker.start(ctx)
                self._pool.append(worker)
                worker.give(queue.popleft())
            while busy := [w for w in self._pool if w.task is not None]:
                ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
                for w in busy:
                    if w.conn in ready or w.process.sentinel in ready:
                        result = w.receive()
                        w.give(queue.popleft() if queue else None)  # None: nothing left, the worker exits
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


@dataclass
class _Worker:
    """A worker process, the main process's end of its pipe, and the task it runs (``None``: idle)."""

    process: BaseProcess
    conn: Connection
    task: ChunkTask | None = None

    @classmethod
    def start(cls, ctx: Any) -> _Worker:
        ours, theirs = ctx.Pipe()
        process = ctx.Process(target=_work, args=(theirs,), daemon=True, name="formation-sweep-worker")
        process.start()
        theirs.close()  # only the worker holds its end: its death reads as EOF here
        return cls(process, ours)

    def give(self, task: ChunkTask | None) -> None:
        """Send a task; ``None`` tells an idle worker to exit."""
        self.task = task
        if task is None:
            with contextlib.suppress(OSError):  # it is gone already
                self.conn.send(None)
        else:
            self.conn.send(task)

    def receive(self) -> ChunkResult:
        """The result of the task it ran; re-raise the task's exception; a dead worker is BrokenProcessPool."""
        try:
            ok, value, where = self.conn.recv()
        except (EOFError, OSError):
            self.process.join(_STOP_SECONDS)
            raise BrokenProcessPool(
                f"a worker process ended (exit code {self.process.exitcode}) while running chunk "
                f"{self.task.path if self.task else '?'}"
            ) from None
        if ok:
            return ChunkResult(*value)
        value.add_note(f"raised in a worker process:\n{where}")
        raise value


def _work(conn: Connection) -> None:
    """A worker's loop: run the tasks sent on ``conn``, send back ``(ok, result or exception, traceback)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the main process ends the workers
    signal.signal(signal.SIGTERM, _exit_on_sigterm)  # also undoes a handler inherited on fork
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


def _exit_on_sigterm(signum: int, frame: FrameType | None) -> None:
    """Exit quietly, unwinding (a chunk file being written is removed, never left half-written)."""
    raise SystemExit(128 + signum)


class Dask:
    """Run the chunks on Dask distributed (``pip install 'formation[sweep]'``).

    Without ``scheduler`` a ``LocalCluster`` of ``workers`` single-threaded
    worker processes is started on 127.0.0.1 for the run; with
    ``scheduler="tcp://HOST:PORT"`` an existing cluster is used. Workers
    write the chunk files themselves, so the output folder must be on a file
    system they share. A chunk whose worker dies is run again elsewhere
    (Dask's retries, up to 3). :meth:`stop` closes the client (the scheduler
    drops the chunks no client wants any more) and the local cluster.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: the number of CPUs).
    scheduler : str, optional
        Address of an existing cluster.
    """

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        self.workers = check_workers(workers)
        self.scheduler = scheduler
        self._client: Any = None
        self._cluster: Any = None

    def __repr__(self) -> str:
        return f"Dask(workers={self.workers!r}, scheduler={self.scheduler!r})"

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[ChunkResult]:
        """Submit every task to the cluster; yield each result as it finishes."""
        todo = list(tasks)
        if not todo:
            return
        try:
            from distributed import Client, LocalCluster, as_completed
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("executor 'dask' needs dask.distributed: pip install 'formation[sweep]'") from exc
        try:
            if self.scheduler is None:
                self._cluster = LocalCluster(
                    n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address=None,
                )
                self._client = Client(self._cluster)
            else:
                self._client = Client(self.scheduler)
            futures = [self._client.submit(run_chunk, task, retries=3, pure=False) for task in todo]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            self.stop()

    def stop(self) -> None:
        """Close the client, then the local cluster if this object started one."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def bad_executor(value: object) -> ValueError:
    """The error for an ``executor`` that is neither a name of :data:`EXECUTORS` nor an :class:`Executor`."""
    return ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {value!r}")


def get_executor(name: str, workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor of a name of :data:`EXECUTORS` (``formation sweep --executor``).

    Parameters
    ----------
    name : {"inprocess", "processes", "dask"}
    workers : int, optional
        Worker processes of ``"processes"`` and of the local cluster of
        ``"dask"`` (checked, and otherwise unused, for ``"inprocess"``).
    scheduler : str, optional
        ``"dask"`` only: the address of an existing cluster.

    Returns
    -------
    Executor
        :class:`InProcess`, :class:`Processes` or :class:`Dask`.

    Raises
    ------
    ValueError
        On an unknown name or a bad ``workers``.
    """
    if not isinstance(name, str) or name not in EXECUTORS:
        raise bad_executor(name)
    workers = check_workers(workers)
    if name == "processes":
        return Processes(workers)
    if name == "dask":
        return Dask(workers, scheduler)
    return InProcess()
