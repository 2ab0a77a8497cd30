"""A run's output folder: :func:`write_run` writes it, :func:`read_run` reads it back.

``write_run(run, out)`` writes ``trajectory.csv``, ``events.csv``,
``summary.json``, ``scenario.toml`` (the resolved scenario, so the run can be
re-drawn and re-run), ``run.json`` and the two figures into a temporary
folder beside ``out`` and renames it into place only when everything is
written (:func:`formation.io.atomic_folder`). The files hold no timestamps or
absolute paths: the same scenario and options give byte-identical files; such
metadata goes to ``run.json``.

``read_run(folder)`` gives the :class:`formation.run.Run` back: the arrays
and mode table from ``trajectory.csv``, the events, the summary, and the
scenario from ``scenario.toml``.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from formation._version import __version__
from formation.dynamics import POSE_STATES, UNICYCLE_INPUTS
from formation.errors import SimulationError, expect
from formation.io import events_csv
from formation.io.atomic import atomic_folder
from formation.io.toml import scenario_to_toml
from formation.run import Run, column_names, modes_from_names
from formation.scenario import Scenario, load_scenario
from formation.supervisor import Mode, get_supervisor
from formation.supervisor.base import is_supervisor_name

__all__ = ["TRAJECTORY_COLUMNS", "as_run", "read_run", "trajectory_columns", "write_run"]

#: Header of ``trajectory.csv`` for the unicycle (other models: :func:`trajectory_columns`).
TRAJECTORY_COLUMNS = ("t", "robot", *column_names(POSE_STATES, UNICYCLE_INPUTS), "mode")

TRAJECTORY_FILE = "trajectory.csv"
EVENTS_FILE = "events.csv"
SUMMARY_FILE = "summary.json"
SCENARIO_FILE = "scenario.toml"


# ---------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------


def trajectory_columns(run: Run) -> tuple[str, ...]:
    """Header of ``trajectory.csv``: ``t, robot``, the model's states and inputs (:attr:`Run.columns`), ``mode``."""
    return ("t", "robot", *run.columns, "mode")


def _write_trajectory(run: Run, path: Path, chunk: int = 20_000) -> None:
    """Rows of ``trajectory.csv``, formatted ``chunk`` saved steps at a time (bounded memory)."""
    S, N = run.mode.shape
    names = run.names
    modes = run.mode_names()
    with path.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(trajectory_columns(run)) + "\n")
        for lo in range(0, S, chunk):
            hi = min(lo + chunk, S)
            t_s = np.char.mod("%.10g", np.round(run.t[lo:hi], 10))
            values = np.concatenate([run.q[lo:hi], run.u[lo:hi]], axis=-1)
            cells = np.char.mod("%.10g", values)
            m = modes[lo:hi]
            f.writelines(
                f"{t_s[s]},{names[i]},{','.join(cells[s, i])},{m[s, i]}\n"
                for s in range(hi - lo)
                for i in range(N)
            )


def _non_finite(obj: Any, key: str = "") -> tuple[str, float] | None:
    """The first ``(key path, value)`` of a non-finite float in nested dicts and lists, if any."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return key, obj
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list | tuple) else ()
    for k, v in items:
        found = _non_finite(v, f"{key}.{k}" if key and isinstance(k, str) else f"{key}[{k}]" if key else str(k))
        if found:
            return found
    return None


def _save_figures(run: Run, folder: Path) -> None:
    """``trajectories.png`` and ``distances.png``: the one place ``io`` loads :mod:`formation.plot`.

    Imported when called, so that reading and writing runs needs no matplotlib;
    :mod:`formation.plot` imports nothing of ``io``, so this is no cycle.
    """
    from formation.plot import save_figures

    save_figures(run, folder)


def write_run(run: Run, out: str | Path, *, figures: bool = True, extra: dict | None = None) -> Path:
    """Write the contract's output folder for ``run`` to ``out`` (atomically).

    Parameters
    ----------
    run : formation.run.Run
        What :func:`formation.simulate` returns (it must have its ``scenario``).
    out : path
    figures : bool
        Also draw ``trajectories.png`` and ``distances.png``.
    extra : dict, optional
        Additional keys for ``summary.json`` (e.g. the seed).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    formation.io.OutputError
        When ``out`` cannot be written (see :func:`formation.io.atomic_folder`).
    formation.SimulationError
        When a summary value is not finite (the inputs overflowed); nothing is written.
    ValueError
        When ``run`` has no scenario (a run read back without ``scenario.toml``).
    """
    expect(run, Run, "write_run: run", "a formation.Run (formation.simulate(...) or read_run(...))")
    sc = run.scenario
    if sc is None:
        raise ValueError("write_run: the run has no scenario (read back without scenario.toml); nothing was written")

    def fill(tmp: Path) -> None:
        _write_trajectory(run, tmp / TRAJECTORY_FILE)
        events_csv.write_events(run.events, tmp / EVENTS_FILE)
        summary = dict(run.summary)
        summary["offsets"] = {f.name: list(f.offset) for f in sc.followers}
        summary["robot"] = {"D": sc.robot.D, "d": sc.robot.d, "delta": sc.robot.delta}
        if extra:
            summary.update(extra)
        bad = _non_finite(summary)
        if bad:
            raise SimulationError(
                f"summary value {bad[0]} is not finite ({bad[1]}): the inputs overflowed; nothing was written"
            )
        (tmp / SUMMARY_FILE).write_text(
            json.dumps(summary, indent=2, sort_keys=False, allow_nan=False) + "\n", encoding="utf-8"
        )
        (tmp / SCENARIO_FILE).write_text(scenario_to_toml(sc), encoding="utf-8")
        meta = {
            "formation_version": __version__,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "created_unix": round(time.time(), 3),
            "source": sc.source,
        }
        (tmp / "run.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        if figures:
            _save_figures(run, tmp)

    return atomic_folder(out, fill, kind="run")


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------


def _value_columns(header: list[str], path: Path) -> list[str]:
    """The state and input columns of a ``trajectory.csv`` header: everything between ``robot`` and ``mode``."""
    missing = [c for c in ("t", "robot", "mode") if c not in header]
    if not missing:
        cols = header[header.index("robot") + 1 : header.index("mode")]
        missing = [c for c in POSE_STATES if c not in cols]
        if not missing and tuple(cols[:3]) == POSE_STATES:
            return cols
    expected = ",".join(TRAJECTORY_COLUMNS[:5]) + ",...,mode"
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; expected header {expected}")
    raise ValueError(f"{path}: columns x, y, theta must come first after robot; expected header {expected}")


def _split_columns(cols: list[str], commanded: tuple[str, ...]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(states, inputs)`` of the value columns ``cols``.

    The inputs are the commands of the run's supervisor (``commanded``), written
    last (``<name>_cmd`` when a state has the name, :func:`formation.run.column_names`);
    if the header does not end with them, every column is taken as a state.
    """
    U = len(commanded)
    states = tuple(cols[: len(cols) - U])
    if len(states) >= len(POSE_STATES) and column_names(states, commanded) == tuple(cols):
        return states, commanded
    return tuple(cols), ()


def _mode_table(supervisor: Any, names: np.ndarray) -> tuple[Mode, ...]:
    """The registered supervisor's modes when they name every mode in the file, else :func:`modes_from_names`."""
    if is_supervisor_name(supervisor):
        modes: tuple[Mode, ...] = tuple(get_supervisor(supervisor).modes)
        if set(names.ravel()) <= {m.name for m in modes}:
            return modes
    return modes_from_names(names)


def _scenario(folder: Path, names: tuple[str, ...]) -> Scenario | None:
    """The scenario of ``scenario.toml`` in ``folder``, or None (missing, or not usable: warned)."""
    path = folder / SCENARIO_FILE
    if not path.exists():
        return None
    try:
        sc = load_scenario(path)
    except Exception as err:  # a broken copy must not stop the figures: summary.json has D, d, offsets
        warnings.warn(f"{path}: not used ({err})", stacklevel=3)
        return None
    if sc.names != names:
        warnings.warn(
            f"{path}: not used (its robots {', '.join(sc.names)} are not those of {TRAJECTORY_FILE}: "
            f"{', '.join(names)})",
            stacklevel=3,
        )
        return None
    return sc


def _number(value: Any, where: str) -> float | None:
    if value is None:
        return None
    try:
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise ValueError
        return float(value)
    except ValueError:
        raise ValueError(f"{where}: expected a number, got {value!r}") from None


#: Largest length read back from summary.json (as formation.scenario.MAX_MAGNITUDE for scenarios).
_MAX_LENGTH = 1e9


def _length(value: Any, where: str, low: float) -> float | None:
    x = _number(value, where)
    if x is not None and not low <= x <= _MAX_LENGTH:  # also nan
        raise ValueError(f"{where}: expected a finite length in [{low:g}, {_MAX_LENGTH:g}], got {x!r}")
    return x


def _from_summary(summary: dict[str, Any], names: tuple[str, ...]) -> tuple[Any, Any, Any]:
    """``(D, d, offset)`` from summary.json's ``robot: {D, d}`` (or top-level ``D``, ``d``) and ``offsets``."""
    robot: dict[str, Any] = summary["robot"] if isinstance(summary.get("robot"), dict) else {}
    D = _length(robot.get("D", summary.get("D")), f"{SUMMARY_FILE}: robot.D", 1e-6)
    d = _length(robot.get("d", summary.get("d")), f"{SUMMARY_FILE}: robot.d", 0.0)
    offsets = summary.get("offsets")
    offset = None
    if isinstance(offsets, dict) and all(n in offsets for n in names[1:]):
        try:
            offset = np.array([[0.0, 0.0]] + [list(offsets[n]) for n in names[1:]], dtype=float)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{SUMMARY_FILE}: offsets: expected [r, l] pairs of numbers ({err})") from None
        if offset.shape != (len(names), 2) or not (np.abs(offset) <= _MAX_LENGTH).all():
            raise ValueError(f"{SUMMARY_FILE}: offsets: expected [r, l] pairs of finite numbers")
    return D, d, offset


def read_run(folder: str | os.PathLike[str]) -> Run:
    """Read a run folder written by :func:`write_run` (``formation run --out``) back into a Run.

    Parameters
    ----------
    folder : str or path
        Holds ``trajectory.csv``, and usually ``events.csv``, ``summary.json``
        and ``scenario.toml``.

    Returns
    -------
    formation.run.Run
        * ``names``, ``t``, ``q``, ``u`` and the mode codes from ``trajectory.csv``;
          the robots in the order of ``summary.json``'s ``robots``. The state
          and input columns are everything between ``robot`` and ``mode`` (any
          robot model's; the first three are ``x, y, theta``); the inputs are
          the last columns, the commands of the supervisor.
        * ``modes``: the modes of the supervisor named in ``summary.json`` when it
          is registered and names every mode in the file, else
          :func:`formation.run.modes_from_names`.
        * ``events`` from ``events.csv`` (its columns; no ``mode``), ``summary``
          from ``summary.json``.
        * ``scenario``, ``D``, ``d`` and ``offset`` from ``scenario.toml``; when it
          is missing, or unusable (a warning says why), ``D``/``d`` come from
          ``summary.json``'s ``robot: {D, d}`` (or top-level ``D``, ``d``) and the
          offsets from its ``offsets`` (``{name: [r, l]}``), None if absent.

    Raises
    ------
    FileNotFoundError
        If the folder or its ``trajectory.csv`` is missing.
    ValueError
        If a file is damaged: ``trajectory.csv`` lacks columns, has no rows,
        holds non-numbers, or robots have different time grids; ``summary.json``
        (or its ``robot`` and ``offsets``) or ``events.csv`` cannot be parsed.
        Every problem of a damaged folder is a ValueError or an OSError
        (``formation plot`` reports them as ``cannot read the saved run``).

    Examples
    --------
    >>> from formation.io import read_run                      # doctest: +SKIP
    >>> run = read_run("out/paper")                            # doctest: +SKIP
    >>> run.to_frame().head(); fig, ax = run.plot()            # doctest: +SKIP
    """
    import pandas as pd

    folder = Path(folder)
    traj = folder / TRAJECTORY_FILE
    if not traj.exists():
        raise FileNotFoundError(f"{traj}: no such file (is {folder} a saved run folder?)")
    df = pd.read_csv(traj, dtype={"robot": str, "mode": str}, keep_default_na=False)
    cols = _value_columns([str(c) for c in df.columns], traj)
    if df.empty:
        raise ValueError(f"{traj}: no samples (only a header)")
    summary: Any = {}
    if (folder / SUMMARY_FILE).exists():
        summary = json.loads((folder / SUMMARY_FILE).read_text(encoding="utf-8"))
        if not isinstance(summary, dict):
            raise ValueError(f"{folder / SUMMARY_FILE}: expected a JSON object, got {type(summary).__name__}")
    in_file = [str(n) for n in dict.fromkeys(df["robot"])]
    listed = summary.get("robots", [])
    first = [n for n in listed if n in in_file] if isinstance(listed, list) else []
    names = tuple(first + [n for n in in_file if n not in first])
    groups = {n: g.sort_values("t", kind="stable") for n, g in df.groupby("robot", sort=False)}
    t = groups[names[0]]["t"].to_numpy(dtype=float)
    for n in names[1:]:
        tn = groups[n]["t"].to_numpy(dtype=float)
        if tn.shape != t.shape or not np.allclose(tn, t):
            raise ValueError(f"{traj}: robot {n} has a different time grid from {names[0]}")
    values = np.stack([groups[n][cols].to_numpy(dtype=float) for n in names], axis=1)
    if not (np.isfinite(t).all() and np.isfinite(values).all()):
        raise ValueError(f"{traj}: non-finite values (nan, inf); a saved run holds finite numbers only")
    mode_names = np.stack([groups[n]["mode"].to_numpy(dtype=object) for n in names], axis=1)

    sup = summary.get("supervisor", "")
    commanded = tuple(get_supervisor(sup).inputs) if is_supervisor_name(sup) else UNICYCLE_INPUTS
    states, inputs = _split_columns(cols, commanded)
    modes = _mode_table(sup, mode_names)
    lut = {m.name: k for k, m in enumerate(modes)}
    mode = np.vectorize(lut.__getitem__, otypes=[np.int64])(mode_names)

    D, d, offset = _from_summary(summary, names)  # checked even when scenario.toml has them
    sc = _scenario(folder, names)
    if sc is not None:
        D, d = sc.robot.D, sc.robot.d
        offset = sc.to_plant().sampled_offsets(t)  # (S, N, 2) when the formation changes
    return Run(
        names=names,
        t=t,
        q=values[..., : len(states)],
        u=values[..., len(states) :],
        mode=mode,
        modes=modes,
        events=events_csv.read_events(folder / EVENTS_FILE),
        summary=summary,
        supervisor=str(sup),
        scenario=sc,
        D=D,
        d=d,
        offset=offset,
        states=states,
        inputs=inputs,
    )


def as_run(run: Run | str | os.PathLike[str]) -> Run:
    """``run`` itself if it is a :class:`formation.run.Run`, else the run folder it names (:func:`read_run`).

    Raises
    ------
    TypeError
        For anything else.
    """
    if isinstance(run, Run):
        return run
    if isinstance(run, str | os.PathLike):
        return read_run(run)
    raise TypeError(f"expected a formation.run.Run or the path of a run folder, got {type(run).__name__}")
