"""Running a sweep: :func:`run_sweep` (random trials of a spec) and :func:`run_scenarios` (scenarios as they are).

Both open the sweep folder (:func:`formation.sweep.manifest.open_sweep`: its
lock, the check that it holds only this sweep), plan the chunk tasks
(skipping finished chunks on resume), hand them to an executor
(:mod:`formation.sweep.executors`) one by one as it asks for them (a task is
made only then: a random sweep's trials are seeded and drawn per chunk,
never all up front), count the finished runs, and merge the chunk files into
``results.parquet`` (:mod:`formation.sweep.manifest`).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from formation.errors import expect, require
from formation.io.atomic import MARKER, OutputError, claim_output
from formation.scenario import Scenario
from formation.schema import kind
from formation.sim import BackendError, resolve_backend
from formation.sweep.chunks import ChunkTask, chunk_path
from formation.sweep.draws import TrialDraw, draw_trials, trial_seeds
from formation.sweep.executors import Executor, bad_executor, get_executor
from formation.sweep.manifest import SweepFolder, open_sweep, scenarios_record, spec_record, write_results
from formation.sweep.spec import Draw, SweepSpec, check_supervisors

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["check_backend", "run_scenarios", "run_sweep"]

#: ``progress(done, total)``: trial x supervisor runs finished, of all.
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class _Options:
    """How a run goes: the executor, the ``workers`` recorded in ``sweep.json``, resume, progress."""

    executor: Executor
    workers: int | None
    resume: bool
    progress: Progress | None


@dataclass
class _Plan:
    """What a run does: every chunk file and the record of ``sweep.json``.

    ``tasks(folder)`` yields the tasks of the chunks still to make (those not
    in ``folder.finished``), each made when the executor asks for it.
    """

    out: Path
    record: dict[str, Any]
    total: int
    paths: list[Path]
    tasks: Callable[[SweepFolder], Iterator[ChunkTask]]
    rows: Callable[[Path], int] = field(default=lambda path: 1)
    #: A scenario and supervisor the compiled engine runs (``None``: none does), for :func:`_warm`.
    compiled: tuple[Scenario, str] | None = None


def _options(
    executor: str | Executor, workers: int | None, scheduler: str | None, resume: bool, progress: Progress | None
) -> _Options:
    """Check the run options; an executor name becomes its :class:`Executor` (:func:`get_executor`)."""
    require("pyarrow", "parquet", "a sweep's results (Parquet files)")
    if isinstance(executor, str):
        return _Options(get_executor(executor, workers, scheduler), workers, resume, progress)
    if not isinstance(executor, Executor):
        raise bad_executor(executor)
    for key, value in (("workers", workers), ("scheduler", scheduler)):
        if value is not None:
            raise ValueError(f"{key}: only with an executor name; give it to the executor object ({executor!r})")
    return _Options(executor, executor.workers, resume, progress)


def _utf8(path: str) -> bool:
    """Whether ``path`` is valid UTF-8 (not a name with bytes Python holds as surrogate escapes)."""
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _claim(out: str | os.PathLike[str]) -> str:
    """Claim ``out`` for a sweep (:func:`formation.io.atomic.claim_output`): "new", "empty" or "" (a sweep's)."""
    path = Path(out)
    try:
        full = os.path.abspath(path)
    except OSError:  # a deleted current folder: claim_output says so in one line
        full = str(path)
    if not _utf8(full):
        raise OutputError(
            f"{out}: cannot create output folder (the path is not valid UTF-8, and Parquet files need it; "
            f"choose another name)"
        )
    try:
        was = "" if path.is_symlink() else "new" if not path.exists() else (
            "empty" if path.is_dir() and not any(path.iterdir()) else "")
    except OSError:  # a name too long, a folder that cannot be read: claim_output says so in one line
        was = ""
    claim_output(out, kind="sweep")  # before anything is written: new, empty, or a sweep's folder (OutputError)
    return was


def _release_on_failure(was: str, out: Path, plan: _Plan, opts: _Options) -> pd.DataFrame:
    """:func:`_execute`; a folder this run claimed new or empty is given back as it was when nothing else is in it."""
    try:
        return _execute(plan, opts)
    except BaseException:
        if was and out.is_dir() and {p.name for p in out.iterdir()} <= {MARKER}:
            with contextlib.suppress(OSError):
                (out / MARKER).unlink(missing_ok=True)
                if was == "new":
                    out.rmdir()
        raise


def _execute(plan: _Plan, opts: _Options) -> pd.DataFrame:
    """Open the folder, run the plan's tasks, merge every chunk into ``results.parquet``; return the rows."""
    with open_sweep(plan.record, plan.out, plan.paths, opts.resume) as folder:
        timings = folder.timings
        done, total = sum(plan.rows(p) for p in plan.paths if p.name in folder.finished), plan.total
        if opts.progress is not None:
            opts.progress(done, total)
        t0 = time.perf_counter()
        if plan.compiled is not None and opts.executor.name != "inprocess":
            _warm(*plan.compiled)
        try:
            for result in opts.executor.run(plan.tasks(folder)):
                path, n, seconds = result
                timings[Path(path).stem] = round(seconds, 4)
                done += n
                if opts.progress is not None:
                    opts.progress(done, total)
        except BaseException:  # interrupted, or a chunk failed: stop at once, keep the finished chunks
            opts.executor.stop()
            raise
        wall = time.perf_counter() - t0
        run = {"chunk_seconds": dict(sorted(timings.items())), "executor": opts.executor.name,
               "workers": opts.workers, "wall_seconds": round(wall, 3)}
        return write_results(plan.out, plan.paths, plan.record, run)


def check_backend(scenarios: Sequence[Scenario], supervisors: Sequence[str]) -> list[tuple[Scenario, str]]:
    """Refuse, before any chunk runs, a ``[sim] backend`` that cannot run a scenario under a supervisor.

    Returns
    -------
    list of (Scenario, str)
        The scenarios and supervisors the compiled engine will run.

    Raises
    ------
    formation.sim.BackendError
        Naming the scenario, the supervisor and what the engine lacks.
    """
    compiled = []
    for sc in scenarios:
        if sc.sim.backend == "numpy":
            continue
        plant = sc.to_plant()
        for sup in supervisors:
            try:
                if resolve_backend(sc.sim.backend, plant, sc.make_supervisor(sup)) == "numba":
                    compiled.append((sc, sup))
            except BackendError as err:
                raise BackendError(f"scenario {sc.name!r} under {sup}: {err}") from None
    return compiled


def _warm(scenario: Scenario, supervisor: str) -> None:
    """Load the compiled kernels in this process (compile them, the first time for these sources) before workers start.

    One step of ``scenario`` under ``supervisor``: forked workers inherit the
    loaded kernels, spawned ones (Dask) load them from the cache this fills,
    so a sweep compiles once, not once per worker started on a cold cache.
    """
    from formation.sim import simulate_batch

    plant = scenario.with_options(duration=scenario.sim.dt).to_plant()
    simulate_batch(plant, scenario.make_supervisor(supervisor), backend="numba")


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    *,
    executor: str | Executor = "inprocess",
    workers: int | None = None,
    resume: bool = False,
    progress: Progress | None = None,
    scheduler: str | None = None,
) -> pd.DataFrame:
    """Run a sweep; write its chunks and ``results.parquet`` into ``out``; return the rows.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        Output folder: ``chunks/``, ``results.parquet``, ``sweep.json``.
    executor : {"inprocess", "processes", "dask"} or Executor
        Where the chunks run: one after the other here
        (:class:`~formation.sweep.executors.InProcess`), in worker processes
        (:class:`~formation.sweep.executors.Processes`) or on Dask distributed
        (:class:`~formation.sweep.executors.Dask`); a name is turned into its
        executor by :func:`~formation.sweep.executors.get_executor` with
        ``workers`` and ``scheduler``. An executor object carries its own
        (``executor=Processes(workers=2)``).
    workers : int, optional
        With an executor name: worker processes for ``"processes"``, or of
        the local Dask cluster (default: the number of CPUs).
    resume : bool
        Skip the chunks whose file exists (from an interrupted run of the same spec).
    progress : callable, optional
        Called as ``progress(done, total)`` (trial x supervisor runs) after
        each finished chunk, and once at the start.
    scheduler : str, optional
        With ``executor="dask"``: the address of an existing Dask cluster
        (``tcp://HOST:PORT``); without it a ``LocalCluster`` is started on
        loopback for the sweep. Workers write the chunk files themselves, so
        ``out`` must be on a file system they share. A chunk whose worker dies
        is run again elsewhere (Dask's retries); its file is written
        atomically, so no chunk is lost or doubled.

    Returns
    -------
    pandas.DataFrame
        The rows of ``results.parquet`` (see :func:`~formation.sweep.rows.batch_rows`),
        sorted by supervisor and trial. ``sweep.json`` records the spec, the
        seconds each chunk took (``chunk_seconds``, keyed
        ``<supervisor>-<chunk>``) and the wall time of the run.

    Raises
    ------
    formation.io.OutputError
        When ``out`` is not new, empty or the folder of a sweep (its
        ``.formation.json`` marker), or cannot be created: checked first.
    ValueError
        On an unknown executor, a bad ``workers``, ``workers`` or
        ``scheduler`` given with an executor object, or resuming into a
        folder of a different spec.
    formation.errors.MissingPackageError
        An :class:`ImportError`: pyarrow is not installed (the ``parquet``
        extra), or executor ``"dask"`` without Dask distributed (the ``sweep``
        extra); before anything is written.
    """
    expect(spec, SweepSpec, "run_sweep: spec", "a formation.SweepSpec (formation.load_sweep_spec(...))")
    opts = _options(executor, workers, scheduler, resume, progress)
    compiled = []
    for key, base in spec.bases():
        try:
            compiled += check_backend([base], spec.supervisors)
        except BackendError as err:
            raise BackendError(f"{key}: {err}" if key else str(err)) from None
    spec.check_fields()  # every field drawn (draw.obstacles: field F: ...) before anything is written
    fresh = _claim(out)
    out = Path(out)
    record = spec_record(spec)
    paths = [chunk_path(out, sup, c) for sup in spec.supervisors for c in range(spec.chunks)]

    drawn: dict[int, list[TrialDraw]] = {}  # levels and fields: drawn here, once for every supervisor

    def tasks(folder: SweepFolder) -> Iterator[ChunkTask]:
        for sup in spec.supervisors:
            for c in range(spec.chunks):
                path = chunk_path(out, sup, c)
                if path.name in folder.finished:
                    continue
                idx = spec.chunk_trials(c)
                draws: Draw | list[TrialDraw] = spec.draw
                if spec.draw.levels or spec.draw.obstacles is not None:  # drawn from other seeds
                    draws = drawn[c] if c in drawn else drawn.setdefault(c, draw_trials(spec, idx))
                yield ChunkTask(spec.base, sup, list(idx), trial_seeds(spec.seed, idx).tolist(), draws, str(path),
                                record["fingerprint"])

    def rows(path: Path) -> int:
        return len(spec.chunk_trials(int(path.stem.rpartition("-")[2])))

    plan = _Plan(out, record, spec.trials * len(spec.supervisors), paths, tasks, rows,
                 compiled[0] if compiled else None)
    return _release_on_failure(fresh, out, plan, opts)


def run_scenarios(
    scenarios: Iterable[Scenario],
    supervisors: Iterable[str],
    out: str | os.PathLike[str],
    *,
    executor: str | Executor = "inprocess",
    workers: int | None = None,
    resume: bool = False,
    progress: Progress | None = None,
    scheduler: str | None = None,
) -> pd.DataFrame:
    """Run each scenario as it is under every supervisor; rows as :func:`run_sweep`'s.

    ``trial`` is the scenario's place in ``scenarios`` and ``seed`` is 0; the
    chunk of scenario ``k`` under ``s`` is ``OUT/chunks/<s>-<k>.parquet``.
    Options and files as :func:`run_sweep`.

    Raises
    ------
    ValueError
        As :func:`run_sweep`; also on no scenarios, or an unknown or repeated
        supervisor.
    """
    opts = _options(executor, workers, scheduler, resume, progress)
    for arg, value, what in (("scenarios", scenarios, "formation.Scenario"), ("supervisors", supervisors, "names")):
        if isinstance(value, str | bytes | Scenario) or not hasattr(value, "__iter__"):
            raise TypeError(f"run_scenarios: {arg}: expected a list of {what}, got {kind(value)}")
    scenarios = tuple(scenarios)
    supervisors = tuple(supervisors)
    for k, sc in enumerate(scenarios):
        expect(sc, Scenario, f"run_scenarios: scenarios[{k}]", "a formation.Scenario (formation.load_scenario(...))")
    if not scenarios:
        raise ValueError("scenarios: expected at least one scenario")
    check_supervisors(supervisors)
    compiled = check_backend(scenarios, supervisors)
    fresh = _claim(out)
    out = Path(out)
    record = scenarios_record(scenarios, supervisors)
    paths = [chunk_path(out, sup, k) for sup in supervisors for k in range(len(scenarios))]

    def tasks(folder: SweepFolder) -> Iterator[ChunkTask]:
        for sup in supervisors:
            for k, sc in enumerate(scenarios):
                path = chunk_path(out, sup, k)
                if path.name not in folder.finished:
                    yield ChunkTask(sc.with_options(supervisor=sup), sup, [k], [sc.noise.seed], None, str(path),
                                    record["fingerprint"])

    plan = _Plan(out, record, len(scenarios) * len(supervisors), paths, tasks,
                 compiled=compiled[0] if compiled else None)
    return _release_on_failure(fresh, out, plan, opts)
