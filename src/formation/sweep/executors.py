"""Executors: where the chunks of a sweep run.

An :class:`Executor` is one object: :meth:`~Executor.run` takes the list of
chunk tasks (:class:`~formation.sweep.chunks.ChunkTask`) and yields each
one's :class:`~formation.sweep.chunks.ChunkResult` as it finishes;
:meth:`~Executor.stop` ends a run at once (on an interruption, or when a
chunk failed): queued chunks are dropped and running ones ended. A chunk
file is written atomically, so it is there whole or not at all. Three ship:

* :class:`InProcess`: one chunk after the other, here;
* :class:`Processes`: worker processes of this machine (:mod:`formation.sweep.processes`);
* :class:`Dask`: Dask distributed, a ``LocalCluster`` or an existing cluster.

:func:`get_executor` maps the names of the command line (:data:`EXECUTORS`)
to them. Which executor runs a sweep never changes its rows.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
import threading
from collections.abc import Iterable, Iterator
from itertools import islice
from typing import Any, Protocol, runtime_checkable

from formation.errors import MissingPackageError, install_line, require
from formation.sweep.chunks import ChunkResult, ChunkTask, run_chunk
from formation.sweep.processes import WATCHDOG_SECONDS, Processes, WorkerDiedError, check_workers

__all__ = ["CONNECT_SECONDS", "EXECUTORS", "WATCHDOG_SECONDS", "Dask", "Executor", "InProcess", "Processes",
           "SchedulerUnreachableError", "WorkerDiedError", "bad_executor", "check_scheduler", "check_workers",
           "get_executor"]

#: Executor names of :func:`get_executor` (and of ``formation sweep --executor``).
EXECUTORS = ("inprocess", "processes", "dask")

#: Seconds :class:`Dask` waits to connect to a ``scheduler`` before giving up.
CONNECT_SECONDS = 10.0

#: A scheduler address: ``[PROTOCOL://]HOST:PORT``.
_ADDRESS = re.compile(r"(?:(tcp|tls|ws|wss|ucx|inproc)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.-]+):([0-9]{1,5})")

#: Loggers of Dask distributed (and what it runs on) kept quiet unless ``verbose``.
_DASK_LOGGERS = ("distributed", "tornado", "asyncio")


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
