"""The ``formation`` command line: a thin layer over the library.

Each command is one library call (shown in its help). Exit codes: 0 success,
2 bad input (one line naming the file, the key and what was expected), 1 a
simulation that went non-finite or an internal error, 3 a sweep worker killed
from outside, 130 interrupted (SIGINT), 143 terminated (SIGTERM), 141 stdout
closed. Every error is one line on stderr starting with
``formation: `` (``docs/errors.md`` lists them). Set ``FORMATION_DEBUG=1`` to
see tracebacks.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
from pathlib import Path
from typing import Annotated

import click
import typer

from formation import cli_help, cli_live, cli_sweep, cli_view
from formation._version import __version__
from formation.cli_check import check
from formation.cli_export import export
from formation.cli_options import BACKEND_HELP as _BACKEND_HELP
from formation.cli_options import BACKENDS_METAVAR as _BACKENDS
from formation.cli_options import backend as _backend
from formation.cli_options import positive as _positive
from formation.cli_options import supervisor as _supervisor
from formation.cli_process import (
    EXIT_WORKER_DIED,
    BadInputError,
    Interrupted,
    StdoutClosedError,
    StdoutError,
    closed_stdout,
    matplotlib_config_dir,
    obstacle_text,
    quiet,
    say,
    shown,
    signals,
    standard_streams,
)
from formation.cli_runs import drawing as _drawing
from formation.cli_runs import load_run as _load_run
from formation.errors import MissingPackageError
from formation.io import OutputError, check_output, check_replaceable, write_run
from formation.scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario, one_line
from formation.sim import BackendError, SimulationError, simulate
from formation.sweep.executors import WorkerDiedError

# Usage errors (exit 2) are click's while typer runs on the click package (before typer 0.22); since
# 0.22 typer carries its own copy of click, whose exceptions derive from the public typer.TyperException
# (a usage error has exit_code 2). typer.Abort and typer.Exit are public in every version.
_TyperException: type[Exception] | None = getattr(typer, "TyperException", None)


def _usage_error(err: Exception) -> bool:
    """Whether ``err`` is a command-line usage error (unknown option, missing argument ...)."""
    if isinstance(err, click.UsageError):
        return True
    return _TyperException is not None and isinstance(err, _TyperException) and getattr(err, "exit_code", 0) == 2

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},  # every command's context inherits it
    help="Leader-follower formation control of unicycle robots with collision avoidance.",
)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"formation {__version__} (formation-control)")
        raise typer.Exit()


@app.callback()
def _options(
    ctx: typer.Context,
    version: Annotated[
        bool, typer.Option("--version", callback=_show_version, is_eager=True, help="Print the version and exit.")
    ] = False,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="Print nothing but errors (no progress, summaries or warnings).")
    ] = False,
) -> None:
    """Leader-follower formation control of unicycle robots with collision avoidance."""
    if quiet:
        ctx.with_resource(cli_help.silenced())


@app.command()
def run(
    scenario: Annotated[
        str, typer.Argument(metavar="SCENARIO", help="Scenario file (.toml) or built-in name (paper).")
    ],
    supervisor: Annotated[
        str | None, typer.Option(metavar="NAME", help=cli_help.supervisor_help("the scenario's"))
    ] = None,
    out: Annotated[
        Path | None, typer.Option(metavar="FOLDER", help="Output folder (default out/<scenario name>).")
    ] = None,
    dt: Annotated[float | None, typer.Option(metavar="SECONDS", help="Integration step [s].")] = None,
    duration: Annotated[float | None, typer.Option(metavar="SECONDS", help="Simulated time [s].")] = None,
    seed: Annotated[int | None, typer.Option(
        metavar="N", help="Seed of the noise and disturbances ([noise] seed), recorded in summary.json.")] = None,
    figures: Annotated[bool, typer.Option(help="Draw trajectories.png and distances.png.")] = True,
    backend: Annotated[str | None, typer.Option(metavar=_BACKENDS, help=_BACKEND_HELP)] = None,
    live: Annotated[bool, typer.Option("--live", help="Show the run in a window while it simulates.")] = False,
) -> None:
    """Simulate a scenario and write the output folder.

    Python: ``write_run(simulate(load_scenario(S), supervisor), out)``.
    """
    sc = load_scenario(scenario)
    sup = _supervisor(supervisor)
    sc = sc.with_options(dt=_positive("--dt", dt), duration=_positive("--duration", duration), supervisor=sup,
                         backend=_backend(backend))
    if seed is not None:
        sc = _with_seed(sc, seed)
    run_it = cli_live.live_simulator(sc) if live else simulate  # --live: its refusals before anything runs
    target = out if out is not None else Path("out") / sc.name
    check_output(target)
    try:
        res = run_it(sc)
    except BackendError as err:
        raise BadInputError(f"{sc.source}: {err}") from None
    except SimulationError as err:
        raise SimulationError(f"{sc.source} [supervisor {sc.supervisor}]: {err}; nothing was written") from None
    write_run(res, target, figures=figures, extra={"seed": seed} if seed is not None else None)
    s = res.summary
    worst = min(v for v in s["min_distance"].values() if v is not None)
    typer.echo(
        f"{sc.name} [{res.supervisor}]: contact={str(s['contact']).lower()} "
        f"min distance {worst:.3f} m, {obstacle_text(s)}switches {s['switches']}, "
        f"reached={str(s['reached']).lower()} -> {shown(target)}"
    )
    if live:
        cli_live.keep_open()


app.command()(check)


@app.command()
def scenarios() -> None:
    """List the built-in scenarios (formation run NAME) and sweep specs (formation sweep NAME).

    Python: ``builtin_scenarios()`` and ``builtin_sweeps()``.
    """
    from formation.sweep import builtin_sweeps

    tables = {"scenarios (formation run NAME)": builtin_scenarios(),
              "sweep specs (formation sweep NAME)": builtin_sweeps()}
    width = max(len(name) for table in tables.values() for name in table)
    for title, table in tables.items():
        typer.echo(f"{title}:")
        for name, desc in table.items():
            typer.echo(f"  {name:{width}s}  {desc}")


@app.command()
def plot(
    run_dir: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a run.")],
) -> None:
    """Re-draw trajectories.png and distances.png from a saved run.

    Python: ``plot.save_figures(read_run(DIR), DIR)`` (``read_run`` from ``formation.io``).
    """
    from formation import plot as plotting

    saved = _load_run(run_dir)
    check_replaceable(run_dir, plotting.FIGURE_FILES, kinds=("run",))  # only into a run's folder, its own figures
    with _drawing(run_dir, run_dir, "the figures"):
        paths = plotting.save_figures(saved, run_dir)
    for p in paths:
        typer.echo(shown(p))


@app.command()
def animate(
    run_dir: Annotated[Path, typer.Argument(metavar="DIR", help="Output folder of a run.")],
    out: Annotated[
        Path | None, typer.Option(metavar="FILE", help="GIF or MP4 file (default DIR/animation.gif).")
    ] = None,
    fps: Annotated[int, typer.Option(metavar="N", help="Frames per second.")] = 20,
    max_frames: Annotated[int, typer.Option(metavar="N", help="Most frames to render.")] = 800,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Render a saved run to an animated GIF (or MP4 with imageio-ffmpeg).

    Python: ``animate.animate(read_run(DIR), path)`` (or ``animate.animate(DIR, path)``).
    """
    from formation.animate import _check_format
    from formation.animate import animate as render

    if fps < 1 or max_frames < 2:
        raise BadInputError("--fps must be >= 1 and --max-frames >= 2")
    saved = _load_run(run_dir)
    target = out if out is not None else run_dir / "animation.gif"
    if target.suffix.lower() not in (".gif", ".mp4"):
        raise BadInputError(f"--out: {target}: expected a .gif or .mp4 file")
    if os.path.isdir(target) or os.path.islink(target):
        raise BadInputError(f"--out: {target}: is a folder or a symbolic link; expected a .gif or .mp4 file")
    try:
        _check_format(target)
    except ValueError as err:
        raise BadInputError(str(err)) from None
    with _drawing(run_dir, target, "the animation"):
        render(saved, target, fps=fps, max_frames=max_frames, progress=progress)
    typer.echo(shown(target))


app.command("export")(export)
app.command()(cli_sweep.sweep)
app.command()(cli_sweep.report)
app.command()(cli_view.view)
app.command()(cli_view.replay)
app.command()(cli_help.completion)
cli_help.polish_commands(app)


def _fail(code: int, msg: str) -> None:
    say(f"formation: {one_line(msg)}")  # when stderr cannot be written, the exit code alone tells
    sys.exit(code)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script."""
    debug = os.environ.get("FORMATION_DEBUG") == "1"
    if "matplotlib" not in sys.modules:
        matplotlib_config_dir()
    if os.environ.get("_FORMATION_COMPLETE"):  # the shell asks for completions (formation completion SHELL)
        cli_help.init_completion()
    try:
        with standard_streams() as stdout_closed:
            _dispatch(argv, debug)
            if stdout_closed:  # `>&-`: the command ran, its output went nowhere, as into a closed pipe
                closed_stdout()
    except StdoutError as err:  # an open stdout that cannot be written (a full device): the output is lost
        _fail(2, str(err))


def _dispatch(argv: list[str] | None, debug: bool) -> None:
    """Run the command of ``argv``; every way it ends is an exit code of docs/errors.md."""
    try:
        with signals(), quiet():
            rv = app(args=argv, prog_name=cli_help.PROG, standalone_mode=False)
    except Interrupted as err:
        _fail(128 + err.signum, "interrupted" if err.signum == signal.SIGINT else "terminated")
    except StdoutClosedError:
        closed_stdout()
    except (ScenarioError, BadInputError, OutputError, MissingPackageError) as err:  # a missing extra names its line
        _fail(2, str(err))
    except WorkerDiedError as err:  # killed from outside (out of memory, kill -9): exit 3; else maybe a bug: 1
        _fail(1 if err.maybe_bug else EXIT_WORKER_DIED,
              f"{err}; the finished chunks are kept: run the same command with --resume to go on")
    except typer.Abort:
        _fail(130, "interrupted")
    except typer.Exit as err:
        sys.exit(err.exit_code)
    except SystemExit as err:
        # click turns any EPIPE into exit 1 after swapping sys.stdout for its PacifyFlushWrapper
        if type(sys.stdout).__name__ == "PacifyFlushWrapper":
            if isinstance(err.__context__, StdoutClosedError):
                closed_stdout()
            if isinstance(err.__context__, BrokenPipeError):  # another pipe's (a worker's, a socket's)
                _internal(err.__context__, debug)
        raise
    except KeyboardInterrupt:
        _fail(130, "interrupted")
    except SimulationError as err:
        _fail(1, f"simulation failed: {err}")
    except StdoutError:
        raise
    except Exception as err:  # a usage error, else an internal error: one line unless debugging
        if _usage_error(err):
            message = err.format_message()  # type: ignore[attr-defined]  # click's and typer's usage errors have it
            if type(err).__name__ == "NoArgsIsHelpError":  # plain `formation`: the help, as click shows it
                typer.echo(message)
                sys.exit(2)
            _fail(2, f"{message} (see 'formation --help')")
        _internal(err, debug)
    else:
        # Without standalone mode typer returns, rather than raises, an exit code
        # (130 when it caught a KeyboardInterrupt itself).
        if rv == 130:
            _fail(130, "interrupted")
        if isinstance(rv, int) and not isinstance(rv, bool) and rv != 0:
            sys.exit(rv)
        try:
            if sys.stdout is not None:
                sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        except StdoutClosedError:
            closed_stdout()


def _internal(err: BaseException, debug: bool) -> None:
    """An internal error (a bug): one line, exit 1; with ``FORMATION_DEBUG=1`` raise ``err`` (its traceback)."""
    if debug:
        raise err
    _fail(1, f"internal error: {type(err).__name__}: {err} (FORMATION_DEBUG=1 shows the traceback)")


if __name__ == "__main__":  # pragma: no cover
    main()


def _with_seed(sc: Scenario, seed: int) -> Scenario:
    """``sc`` with ``[noise] seed = seed`` (one line, exit 2, for a seed out of range)."""
    try:
        return dataclasses.replace(sc, noise=sc.noise.replace(seed=seed))
    except ScenarioError as err:
        raise BadInputError(f"--seed: {err.message}") from None
