"""An interactive view of a saved run or of a sweep: one self-contained HTML file (:func:`write_view`).

* A **run** folder (``formation run --out DIR``): a map of the robots at a
  time cursor (bodies of radius ``D`` in the colour of their mode, a line
  along the heading, the safety circle of radius ``D + d``, the path, each
  follower's desired place, event markers, contacts ringed in red), play and
  pause, a time slider, a speed, zoom (wheel) and pan (drag); charts of the
  distances between robots and of the inputs over time, linked to the
  cursor; the event list (a click goes to the event's time).
* A **sweep** folder (``formation sweep --out DIR``): a sortable table of the
  rows, the per-supervisor rates, and a start map (one dot per trial, where a
  follower started relative to the reference, coloured by outcome); a click
  on a dot or a row shows the commands that open that trial's run
  (``formation replay DIR --trial N --supervisor S``, then ``formation view``).

The page holds its scripts, its stylesheet and its data (inline JSON): it
opens from disk with no network. ``window.formationView.state()`` gives what
is drawn (the robots' poses and their pixels at the cursor, the camera).

::

    import formation as fm

    fm.write_view("out/paper")                  # out/paper/view.html
    fm.write_view("out/sweep-paper-10k", "sweep.html")
"""

from __future__ import annotations

import os
from pathlib import Path

from formation.errors import expect
from formation.io.markers import check_replaceable, write_owned_files
from formation.view.data import MAX_PAIRS, MAX_RUN_VALUES, MAX_SWEEP_ROWS, run_data, sweep_data
from formation.view.page import DATA_ID, embedded_data, render

__all__ = ["DATA_ID", "MAX_PAIRS", "MAX_RUN_VALUES", "MAX_SWEEP_ROWS", "VIEW_FILE", "embedded_data", "folder_kind",
           "render", "run_data", "sweep_data", "view_html", "write_view"]

#: The default file name, in the folder viewed.
VIEW_FILE = "view.html"

#: What reading a hand-edited folder can raise beyond the loaders' own checks (values of the wrong kind or size).
_DAMAGED = (ValueError, KeyError, TypeError, IndexError, OverflowError, AttributeError)


def folder_kind(path: str | os.PathLike[str]) -> str:
    """``"run"`` or ``"sweep"``: what the folder ``path`` holds.

    Raises
    ------
    ValueError
        Not a folder, or neither a run's (``trajectory.csv``, ``events.csv``, ``summary.json``) nor a
        sweep's (``results.parquet``).
    """
    folder = Path(path)
    if not folder.is_dir():
        raise ValueError(f"{path}: not a folder; expected the output folder of 'formation run' or 'formation sweep'")
    if (folder / "results.parquet").is_file():
        return "sweep"
    if (folder / "trajectory.csv").is_file():
        for f in ("events.csv", "summary.json"):
            if not (folder / f).is_file():
                raise ValueError(f"{path}: missing {f}; expected the output folder of 'formation run'")
        return "run"
    raise ValueError(f"{path}: neither a run folder (trajectory.csv) nor a sweep folder (results.parquet); "
                     "expected the output folder of 'formation run' or 'formation sweep'")


def view_html(path: str | os.PathLike[str]) -> str:
    """The page of the run or sweep folder ``path`` (what :func:`write_view` writes).

    Raises
    ------
    ValueError
        As :func:`folder_kind`; ``PATH: cannot read the saved run (...)`` or ``cannot read the sweep (...)``
        for a damaged folder (an unreadable file included); a sweep of more than :data:`MAX_SWEEP_ROWS` rows.
    """
    kind = folder_kind(path)
    title = str(path)
    if kind == "run":
        from formation.io.run import read_run

        try:
            data = run_data(read_run(path), title)
        except (OSError, *_DAMAGED) as err:
            raise ValueError(f"{path}: cannot read the saved run ({err})") from None
        return render(data)
    from formation.report.tables import load_results

    try:
        df, meta = load_results(path)
        data = sweep_data(df, meta, path)
    except (OSError, *_DAMAGED) as err:
        raise ValueError(f"{path}: cannot read the sweep ({err})") from None
    return render(data)


def write_view(path_in: str | os.PathLike[str], out_html: str | os.PathLike[str] | None = None) -> Path:
    """Write the interactive view of a run or sweep folder: one self-contained HTML file.

    Parameters
    ----------
    path_in : path
        Output folder of ``formation run`` or of ``formation sweep``.
    out_html : path, optional
        The ``.html`` file to write (default ``path_in/view.html``). A new file is created (its folder too);
        an existing one is replaced only if it is a regular file that the ``.formation.json`` marker of its
        folder lists (the tool wrote it): a file of the user's is never replaced.

    Returns
    -------
    Path
        The file written (atomically: a temporary file beside it, then a rename).

    Raises
    ------
    ValueError
        A bad ``path_in`` (:func:`view_html`) or an ``out_html`` that does not end with ``.html`` or is a
        folder; nothing is written.
    formation.io.OutputError
        An existing ``out_html`` the tool did not write, checked before any work.
    OSError
        The file cannot be written.
    TypeError
        Arguments that are not paths.
    """
    expect(path_in, (str, os.PathLike), "write_view: path_in", "the path of a run or sweep folder")
    if out_html is not None:
        expect(out_html, (str, os.PathLike), "write_view: out_html", "the path of an .html file")
    out = Path(path_in) / VIEW_FILE if out_html is None else Path(out_html)
    if out.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"{out}: expected an .html file")
    if out.is_dir() and not out.is_symlink():
        raise ValueError(f"{out}: is a folder; expected an .html file")
    folder_kind(path_in)
    check_replaceable(out.parent, [out.name])  # before the work: a file the tool did not write stays
    text = view_html(path_in)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_owned_files(out.parent, {out.name: lambda tmp: Path(tmp).write_text(text, encoding="utf-8")})
    return out
