"""``formation run --live``: the refusals before simulating, the window's simulation, and keeping it open.

:mod:`formation.cli` calls :func:`live_simulator` before anything is
simulated or written and :func:`keep_open` after the run is written. The
run is one library call: ``formation.run_live(scenario)``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import typer

from formation.cli_process import BadInputError
from formation.run import Run
from formation.scenario import Scenario

__all__ = ["keep_open", "live_simulator"]


def live_simulator(sc: Scenario) -> Callable[[Scenario], Run]:
    """``run_live`` for ``formation run --live``; refuses the numba engine and a process with no display.

    Raises
    ------
    BadInputError
        ``--backend numba`` (or ``[sim] backend = "numba"``), or no window can
        be shown (:func:`formation.live.check_display`).
    """
    from formation.live import NoDisplayError, check_display, run_live

    if sc.sim.backend == "numba":
        raise BadInputError("--live draws from the numpy engine's loop; use --backend numpy or auto (the same run)")
    if sc.comm.own_views:
        raise BadInputError("--live: [comm] ranged or predict: every follower acts on its own view, and the window "
                            "draws one; run without --live (formation view plays the run)")
    try:
        check_display()
    except NoDisplayError as err:
        raise BadInputError(f"--live: {err}") from None
    return run_live


def keep_open() -> None:
    """In a terminal, wait until the live window (showing the last frame) is closed; else return at once."""
    import matplotlib.pyplot as plt

    if plt.get_fignums() and sys.stdin is not None and sys.stdin.isatty():
        typer.echo("close the window to exit", err=True)
        plt.show()
