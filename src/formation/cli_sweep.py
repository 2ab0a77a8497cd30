"""``formation sweep`` and ``formation report``: a sweep's runs and the report of its rows (registered by cli.py)."""

from __future__ import annotations

import contextlib
import errno
from pathlib import Path
from typing import Annotated, Any

import typer

from formation import cli_help
from formation.cli_options import BACKEND_HELP, BACKENDS_METAVAR, supervisor_option
from formation.cli_options import backend as backend_option
from formation.cli_process import BadInputError, shown
from formation.io import OutputError
from formation.scenario import load_scenario
from formation.sweep.executors import EXECUTORS
from formation.sweep.spec import DEFAULT_SUPERVISORS

__all__ = ["report", "sweep"]


#: errno values of a folder that cannot be written (full, read-only, not allowed, not a folder, ...).
_FS_ERRNOS = frozenset(
    getattr(errno, name) for name in (
        "ENOSPC", "EDQUOT", "EROFS", "EACCES", "EPERM", "ENOTDIR", "EISDIR", "EEXIST", "ENAMETOOLONG", "EIO",
        "ENOENT", "ELOOP", "EFBIG", "EMLINK",
    ) if hasattr(errno, name)
)


def _file_system_error(err: OSError) -> bool:
    return not isinstance(err, TimeoutError | ConnectionError) and err.errno in _FS_ERRNOS


def sweep(
    paths: Annotated[
        list[Path],
        typer.Argument(
            metavar="PATH",
            help="One sweep spec (.toml with trials, seed, ...; docs/sweeps.md), or scenario files and folders.",
        ),
    ],
    out: Annotated[
        Path | None, typer.Option(metavar="FOLDER", help="Output folder (default out/sweep-<first path name>).")
    ] = None,
    supervisors: Annotated[
        str | None,
        typer.Option(metavar="NAME,...", help="Comma-separated supervisors. "
                     + cli_help.supervisor_help(f"the spec's, or {','.join(DEFAULT_SUPERVISORS)}")),
    ] = None,
    trials: Annotated[
        int | None, typer.Option(metavar="N", help="Sweep spec only: run this many trials instead.")
    ] = None,
    seed: Annotated[int | None, typer.Option(metavar="N", help="Sweep spec only: use this seed instead.")] = None,
    executor: Annotated[
        str, typer.Option(metavar=cli_help.choices(EXECUTORS), help="Where the runs go: this process, worker "
                          "processes or a Dask cluster.")
    ] = "inprocess",
    workers: Annotated[int | None, typer.Option(metavar="N", help="Worker processes for --executor processes.")] = None,
    resume: Annotated[bool, typer.Option(help="Skip chunks already written by an interrupted run.")] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
    scheduler: Annotated[
        str | None,
        typer.Option(metavar="ADDRESS", help="--executor dask: address of an existing cluster, tcp://HOST:PORT "
                     "(default: a local one)."),
    ] = None,
    verbose: Annotated[bool, typer.Option(help="--executor dask: let Dask log (quiet by default).")] = False,
    backend: Annotated[
        str | None, typer.Option(metavar=BACKENDS_METAVAR, help=BACKEND_HELP.replace("scenario's", "scenarios'"))
    ] = None,
) -> None:
    """Run a Monte Carlo sweep (random starts of a scenario) or a set of scenarios under several supervisors.

    Python: ``run_sweep(load_sweep_spec(SPEC), out)`` or
    ``run_scenarios([load_scenario(p) for p in scenario_paths(PATHS)], supervisors, out)``.
    """
    from dataclasses import replace

    from formation.sweep import (
        SchedulerUnreachableError,
        check_scheduler,
        get_executor,
        is_sweep_spec,
        load_sweep_spec,
        run_scenarios,
        run_sweep,
        scenario_paths,
        summarize,
    )

    if executor not in EXECUTORS:
        raise BadInputError(f"--executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if scheduler is not None and executor != "dask":
        raise BadInputError("--scheduler: only with --executor dask")
    if verbose and executor != "dask":
        raise BadInputError("--verbose: only with --executor dask")
    try:
        check_scheduler(scheduler)
    except ValueError as err:
        raise BadInputError(f"--{err}") from None
    if workers is not None and workers < 1:
        raise BadInputError(f"--workers: expected an integer >= 1, got {workers}")
    sups = None
    if supervisors is not None:
        sups = tuple(s.strip() for s in supervisors.split(",") if s.strip())
        for s in sups or ("",):
            supervisor_option("--supervisors", s)
        if len(set(sups)) != len(sups):
            raise BadInputError(f"--supervisors: names repeat in {supervisors!r}")
    spec_mode = len(paths) == 1 and is_sweep_spec(paths[0])
    if not spec_mode and (trials is not None or seed is not None):
        raise BadInputError(f"--{'trials' if trials is not None else 'seed'}: only with a sweep spec")
    if spec_mode:
        sp = load_sweep_spec(paths[0])
        try:
            sp = replace(
                sp,
                supervisors=sp.supervisors if sups is None else sups,
                trials=sp.trials if trials is None else trials,
                seed=sp.seed if seed is None else seed,
                base=sp.base.with_options(backend=backend_option(backend)),
            )
        except ValueError as err:  # an option's own message (--trials, --seed, --supervisors), or the spec's
            key = str(err).partition(":")[0]
            raise BadInputError(f"--{err}" if key in ("trials", "seed", "supervisors") else f"{paths[0]}: {err}") \
                from None
        try:
            sp.check_fields()
        except ValueError as err:
            raise BadInputError(f"{paths[0]}: {err}") from None
        total = sp.trials * len(sp.supervisors)
    else:
        files = scenario_paths(paths)
        for f in files:
            if is_sweep_spec(f):
                raise BadInputError(f"{f}: is a sweep spec; give one spec alone, or only scenario files")
        scenarios = [load_scenario(str(f)).with_options(backend=backend_option(backend)) for f in files]
        run_sups = sups or DEFAULT_SUPERVISORS
        total = len(scenarios) * len(run_sups)
    target = out if out is not None else Path("out") / f"sweep-{paths[0].stem or 'scenarios'}"
    bar: contextlib.AbstractContextManager[Any] = contextlib.nullcontext(None)
    if progress:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn, TimeRemainingColumn

        bar = Progress(
            "sweep", BarColumn(), MofNCompleteColumn(), "runs", cli_help.rate_column(), TimeElapsedColumn(), "ETA",
            TimeRemainingColumn(), transient=True,
        )
    with bar as pb:
        task = pb.add_task("runs", total=total) if pb is not None else None

        def report(done: int, total: int) -> None:
            if pb is not None:
                pb.update(task, completed=done)

        ex = get_executor(executor, workers, scheduler, verbose)
        try:
            if spec_mode:
                df = run_sweep(sp, target, executor=ex, resume=resume, progress=report)
            else:
                df = run_scenarios(scenarios, run_sups, target, executor=ex, resume=resume, progress=report)
        except SchedulerUnreachableError as err:
            raise BadInputError(f"--{err}") from None
        except ValueError as err:  # the folder's messages name it; others are said of it
            msg = str(err)
            raise BadInputError(msg if msg.startswith(str(target)) else f"{target}: {msg}") from None
        except OSError as err:
            if isinstance(err, OutputError) or not _file_system_error(err):
                raise
            raise OutputError(f"{target}: cannot write output folder ({err.strerror or err})") from None
    for line in summarize(df):
        typer.echo(line)
    typer.echo(f"{len(df)} rows -> {shown(target / 'results.parquet')}")


def report(
    sweep_dir: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of 'formation sweep'.")],
    out: Annotated[Path | None, typer.Option(metavar="FOLDER", help="Where to write the report (default DIR).")] = None,
) -> None:
    """Write report.md and a self-contained report.html (table, CDF of min distance, start map) for a sweep.

    Python: ``report.write_report(DIR)``.
    """
    from formation.report import ReportError, load_results, report_lines, report_table, write_report

    try:
        paths = write_report(sweep_dir, out)
        table = report_table(*load_results(sweep_dir))
    except ReportError as err:
        raise BadInputError(str(err)) from None
    for line in report_lines(table):
        typer.echo(line)
    for p in paths:
        typer.echo(shown(p))
