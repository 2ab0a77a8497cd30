"""How the ``formation`` command line presents itself: command lists, choices, ``--quiet``, shell completion.

Nothing here simulates: :mod:`formation.cli` uses these so that ``formation
--help`` lists every command with its whole first line, options show their
choices, ``formation --quiet COMMAND`` prints nothing but errors and
``formation completion SHELL`` prints a completion script.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import re
import sys
from collections.abc import Iterable, Iterator
from typing import Annotated, Any

import typer
from typer.core import TyperCommand

from formation.cli_process import BadInputError
from formation.supervisor import supervisor_names
from formation.supervisor.base import wrapper_suffixes

__all__ = [
    "COMPLETION_SHELLS",
    "PROG",
    "PlainCommand",
    "choices",
    "completion",
    "completion_script",
    "init_completion",
    "polish_commands",
    "rate_column",
    "silenced",
    "supervisor_help",
]

#: The program's name, in usage lines and in the completion scripts (``_FORMATION_COMPLETE``).
PROG = "formation"

#: Shells ``formation completion`` writes a script for.
COMPLETION_SHELLS = ("bash", "zsh", "fish")


def choices(names: Iterable[str]) -> str:
    """A metavar listing the choices of an option: ``[numpy|numba|auto]``."""
    return "[" + "|".join(names) + "]"


def supervisor_help(default: str) -> str:
    """The help of a ``--supervisor`` option: every registered name and the wrapped forms, in one order."""
    forms = ", ".join(f"NAME+{w}" for w in wrapper_suffixes())
    return f"NAME is one of {', '.join(supervisor_names())}, or any of them wrapped: {forms} (default: {default})."


#: The Python type typer shows after an option without a metavar: ``--out <path>``, ``--format <str>``.
_TYPE = re.compile(r"<([^<>]*)>(\.\.\.)?$")


def _plain(shown: str, flag: str) -> str:
    """``shown`` with typer's type label replaced: by the choices of a choice type, else by the option's name."""
    m = _TYPE.search(shown)
    if m is None:
        return shown
    label = m.group(1)
    name = "[" + label + "]" if "|" in label else flag.lstrip("-").replace("-", "_").upper()
    return shown[: m.start()] + name + (m.group(2) or "")


class PlainCommand(TyperCommand):
    """A command whose help shows no Python types: ``SCENARIO`` (not ``SCENARIO <str>``), ``--out OUT``."""

    def format_options(self, ctx: Any, formatter: Any) -> None:
        """The Arguments and Options sections, as typer writes them but without Python types after arguments."""
        args, opts = [], []
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if param.param_type_name == "argument":
                args.append((param.metavar or (param.name or "").upper(), record[1]))
            elif param.param_type_name == "option":
                opts.append((_plain(record[0], max(param.opts, key=len)), record[1]))
        for title, rows in (("Arguments", args), ("Options", opts)):
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)


def polish_commands(app: typer.Typer) -> None:
    """Give every registered command its whole first docstring line in ``formation --help``, and plain arguments.

    click cuts a command's line to the terminal's width with ``...``; a short
    help set explicitly is wrapped instead, never cut.
    """
    for info in app.registered_commands:
        if info.short_help is None and info.callback is not None:
            doc = inspect.getdoc(info.callback) or ""
            info.short_help = doc.split("\n\n", 1)[0].replace("\n", " ").strip() or None
        if info.cls in (None, TyperCommand):
            info.cls = PlainCommand


def rate_column() -> Any:
    """A rich progress column: runs per second (trial x supervisor runs)."""
    from rich.progress import ProgressColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task) -> Text:
            speed = task.finished_speed or task.speed
            return Text("-- runs/s" if speed is None else f"{speed:,.1f} runs/s")

    return RateColumn()


@contextlib.contextmanager
def silenced() -> Iterator[None]:
    """Send what a command writes on stdout and stderr (summaries, progress, warnings) nowhere.

    Errors are printed after the command has ended, by :func:`formation.cli.main`, so they still show.
    """
    saved = sys.stdout, sys.stderr
    with open(os.devnull, "w", encoding="utf-8") as null:  # a real file: code that asks for a fileno() gets one
        sys.stdout = sys.stderr = null
        try:
            yield
        finally:
            sys.stdout, sys.stderr = saved


def completion_script(shell: str) -> str:
    """The script that makes ``shell`` complete ``formation``'s commands, options and files.

    Parameters
    ----------
    shell : str
        One of :data:`COMPLETION_SHELLS`.

    Returns
    -------
    str
        The script (source it, or save it where the shell loads completions from).

    Raises
    ------
    ValueError
        For a shell not in :data:`COMPLETION_SHELLS`.
    """
    from typer.completion import get_completion_script

    if shell not in COMPLETION_SHELLS:
        raise ValueError(f"expected one of {', '.join(COMPLETION_SHELLS)}, got {shell!r}")
    return get_completion_script(prog_name=PROG, complete_var=f"_{PROG.upper()}_COMPLETE", shell=shell)


def completion(
    shell: Annotated[str, typer.Argument(metavar=choices(COMPLETION_SHELLS), help="The shell to complete in.")],
) -> None:
    """Print a shell completion script (bash: eval "$(formation completion bash)" in ~/.bashrc).

    Python: ``formation.cli_help.completion_script(SHELL)``.
    """
    try:
        script = completion_script(shell)
    except ValueError as err:
        raise BadInputError(f"completion: {err}") from None
    typer.echo(script)


def init_completion() -> None:
    """Set up typer's completion classes (which the scripts of :func:`completion_script` talk to)."""
    from typer.completion import completion_init

    completion_init()
