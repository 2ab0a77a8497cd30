"""What the commands that read a saved run share: :class:`BadInputError`, :func:`load_run`, :func:`drawing`.

``formation plot``, ``animate`` and ``export`` read the folder of a
``formation run`` and write something from it; a damaged folder or an output
that cannot be written is one line and exit 2 (docs/errors.md), never a
traceback. Nothing here is a command.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from formation.cli_process import BadInputError, warnings_if_ok
from formation.io import OutputError, read_run
from formation.run import Run

__all__ = ["DAMAGED", "BadInputError", "drawing", "load_run", "run_dir", "warnings_if_ok"]


def run_dir(path: Path) -> Path:
    """``path`` if it holds the files of a saved run, else :class:`BadInputError`."""
    if not path.is_dir():
        raise BadInputError(f"{path}: not a folder of a saved run")
    for f in ("trajectory.csv", "events.csv", "summary.json"):
        if not (path / f).is_file():
            raise BadInputError(f"{path}: missing {f}; expected the output folder of 'formation run'")
    return path


#: What drawing a hand-edited run can raise beyond read_run's checks (values of the wrong kind or size).
DAMAGED = (ValueError, KeyError, TypeError, IndexError, OverflowError, AttributeError)


def load_run(path: Path) -> Run:
    """The saved run of folder ``path`` (:func:`formation.io.read_run`); a damaged one is :class:`BadInputError`."""
    folder = run_dir(path)
    try:
        with warnings_if_ok():
            return read_run(folder)
    except (OSError, *DAMAGED) as err:  # a damaged or hand-edited folder
        raise BadInputError(f"{path}: cannot read the saved run ({err})") from None


@contextlib.contextmanager
def drawing(path: Path, out: Path, what: str) -> Iterator[None]:
    """Errors while drawing the saved run ``path`` into ``out``: the run's fault or the output's; exit 2, one line."""
    try:
        with warnings_if_ok():
            yield
    except OutputError:
        raise
    except OSError as err:  # previous files untouched: every file is written atomically
        raise OutputError(f"{out}: cannot write {what} ({err.strerror or err})") from None
    except DAMAGED as err:
        raise BadInputError(f"{path}: cannot read the saved run ({type(err).__name__}: {err})") from None
