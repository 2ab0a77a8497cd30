"""``formation export RUN --format mcap``: a saved run as a ROS 2 bag (docs/ros2.md).

A thin layer over :func:`formation.io.mcap_export.export_mcap` (``formation.export_mcap``);
:mod:`formation.cli` registers it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from formation.cli_process import shown
from formation.cli_runs import BadInputError, drawing, load_run
from formation.io.mcap_export import TOPICS, check_frame, check_topics, export_mcap, require_mcap

__all__ = ["FORMATS", "export"]

#: The formats of ``--format``, each with its file suffix.
FORMATS = {"mcap": ".mcap"}


def _topics(text: str | None) -> tuple[str, ...]:
    if text is None:
        return TOPICS
    try:
        return check_topics(t.strip() for t in text.split(","))
    except ValueError as err:
        raise BadInputError(f"--{err}") from None


def export(
    run_dir: Annotated[Path, typer.Argument(metavar="RUN", help="Output folder of a run.")],
    fmt: Annotated[str, typer.Option("--format", help="mcap: a ROS 2 bag (MCAP, CDR messages).")] = "mcap",
    out: Annotated[Path | None, typer.Option(help="The file to write (default RUN/run.mcap).")] = None,
    topics: Annotated[
        str | None, typer.Option(help=f"Comma-separated, some of {','.join(TOPICS)} (default all).")
    ] = None,
    frame: Annotated[str, typer.Option(help="World frame of the poses, transforms and markers.")] = "map",
) -> None:
    """Write a saved run as a ROS 2 bag (MCAP).

    For ros2 bag play and Foxglove (docs/ros2.md).

    Python: ``formation.export_mcap(RUN, FILE)``.
    """
    if fmt not in FORMATS:
        raise BadInputError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    chosen = _topics(topics)
    try:
        check_frame(frame)
        require_mcap()
    except (ValueError, ImportError) as err:
        raise BadInputError(f"--{err}" if isinstance(err, ValueError) else str(err)) from None
    saved = load_run(run_dir)
    target = out if out is not None else run_dir / f"run{FORMATS[fmt]}"
    if target.suffix.lower() != FORMATS[fmt]:
        raise BadInputError(f"--out: {target}: expected a {FORMATS[fmt]} file")
    if os.path.isdir(target) or os.path.islink(target):
        raise BadInputError(f"--out: {target}: is a folder or a symbolic link; expected a {FORMATS[fmt]} file")
    with drawing(run_dir, target, "the MCAP file"):
        export_mcap(saved, target, topics=chosen, frame=frame)
    typer.echo(shown(target))
