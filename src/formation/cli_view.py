"""``formation view`` and ``formation replay``: the commands (registered by :mod:`formation.cli`).

Each is one library call: ``formation.write_view(PATH, OUT)``, and
``write_run(formation.replay_trial(SWEEP, N, S), OUT)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from formation.cli_process import BadInputError, obstacle_text, shown, warnings_if_ok
from formation.io import OutputError, check_output, write_run
from formation.sim import BackendError, SimulationError, simulate

__all__ = ["replay", "view"]


def view(
    path: Annotated[
        Path, typer.Argument(metavar="RUN|SWEEP", help="Output folder of 'formation run' or of 'formation sweep'.")
    ],
    out: Annotated[Path | None, typer.Option(help="The HTML file to write (default RUN/view.html).")] = None,
) -> None:
    """Write an interactive view: one self-contained HTML file to open in a browser (no network needed).

    A run: play, pause, a time slider and speed, zoom and pan, robots with heading and safety circle in
    the colours of their modes, events and contacts, distance and input charts. A sweep: a sortable table
    and a start map; a click on a trial shows the command that opens its run.

    Python: ``formation.write_view(PATH, OUT)``.
    """
    from formation.view import write_view

    try:
        with warnings_if_ok():
            written = write_view(path, out)
    except OutputError:
        raise
    except ValueError as err:
        raise BadInputError(str(err)) from None
    except OSError as err:
        target = out if out is not None else path / "view.html"
        raise OutputError(f"{target}: cannot write the view ({err.strerror or err})") from None
    typer.echo(shown(written))


def replay(
    sweep: Annotated[Path, typer.Argument(metavar="SWEEP", help="Output folder of 'formation sweep'.")],
    trial: Annotated[int, typer.Option(help="The trial (the 'trial' column of its row).")],
    supervisor: Annotated[
        str | None,
        typer.Option(metavar="NAME", help="The supervisor of its row (may be left out when the sweep ran one)."),
    ] = None,
    out: Annotated[
        Path | None, typer.Option(help="Output folder of the run (default SWEEP-<supervisor>-trial<N> beside SWEEP).")
    ] = None,
    figures: Annotated[bool, typer.Option(help="Draw trajectories.png and distances.png.")] = True,
    backend: Annotated[
        str | None,
        typer.Option(metavar="[numpy|numba|auto]", help="Engine: numpy, numba or auto (default: the sweep's)."),
    ] = None,
) -> None:
    """Simulate one trial of a sweep again and write its run folder (for plot, animate and view).

    Python: ``write_run(formation.replay_trial(SWEEP, N, S), OUT)``.
    """
    from formation.engine import BACKENDS
    from formation.sweep.replay import default_replay_out, replay_scenario

    if backend is not None and backend not in BACKENDS:
        raise BadInputError(f"--backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    try:
        sc = replay_scenario(sweep, trial, supervisor)
    except ValueError as err:
        msg = str(err)
        raise BadInputError(f"--{msg}" if msg.startswith(("trial:", "supervisor:")) else msg) from None
    target = out if out is not None else default_replay_out(sweep, sc.supervisor, trial)
    check_output(target)
    try:
        run = simulate(sc, backend=backend)
    except BackendError as err:
        raise BadInputError(f"{sweep} trial {trial}: {err}") from None
    except SimulationError as err:
        raise SimulationError(f"{sweep} trial {trial} [supervisor {sc.supervisor}]: {err}; nothing was written") \
            from None
    written = write_run(run, target, figures=figures, extra={"trial": trial})
    s = run.summary
    typer.echo(
        f"trial {trial} [{sc.supervisor}]: contact={str(s['contact']).lower()} "
        f"min distance {s['min_distance_overall']:.3f} m, {obstacle_text(s)}switches {s['switches']}, "
        f"reached={str(s['reached']).lower()} -> {shown(written)}"
    )
