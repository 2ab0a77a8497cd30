"""What a view page holds: the data of a run or of a sweep, as plain JSON-ready values.

:func:`run_data` takes a :class:`formation.run.Run` (a saved run read back);
:func:`sweep_data` the rows and record of a sweep folder. Both give lists of
Python floats taken from the arrays as they are (JSON writes each float's
shortest exact form, so a number on the page is the number of the file).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from formation.plot_obstacles import obstacles_of
from formation.plot_style import robot_colors
from formation.report.tables import follower_columns
from formation.run import Run

__all__ = ["MAX_CONTACTS", "MAX_PAIRS", "MAX_RUN_VALUES", "MAX_SWEEP_ROWS", "SWEEP_COLUMNS", "run_data",
           "sample_indices", "sweep_data"]

#: Most numbers a run's page holds (samples x robots x (states + inputs)); beyond, every k-th sample is kept.
MAX_RUN_VALUES = 3_000_000
#: Most pairs whose distance is drawn; beyond, the closest pairs and the minimum over all.
MAX_PAIRS = 20
#: Most rows a sweep's page holds.
MAX_SWEEP_ROWS = 200_000
#: Most contact intervals listed.
MAX_CONTACTS = 1000


def _css_color(c: str) -> str:
    """``c`` as ``#rrggbb`` (a Mode may name a colour as matplotlib does: ``tab:blue``, ``C1``)."""
    if isinstance(c, str) and len(c) == 7 and c.startswith("#"):
        return c.lower()
    try:
        from matplotlib.colors import to_hex

        return str(to_hex(c, keep_alpha=False))
    except (ValueError, TypeError):
        return "#999999"


def _plain(x: Any) -> Any:
    """A cell as JSON: NaN and infinities as None, NumPy scalars as Python ones."""
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def sample_indices(n_samples: int, n_values: int, limit: int | None = None) -> np.ndarray:
    """Saved samples a page keeps: all of them, or every k-th and the last when there are more than ``limit`` values.

    ``n_values`` is the numbers per sample (robots x columns); ``limit`` defaults to :data:`MAX_RUN_VALUES`.
    """
    stride = max(1, math.ceil(n_samples * n_values / (MAX_RUN_VALUES if limit is None else limit)))
    idx = np.arange(0, n_samples, stride)
    if idx[-1] != n_samples - 1:
        idx = np.append(idx, n_samples - 1)
    return idx


def _pairs(xy: np.ndarray, names: tuple[str, ...]) -> tuple[list[tuple[int, int]], np.ndarray]:
    """Every pair ``(i, j)`` and their distances over time, (S, P)."""
    N = len(names)
    pairs = [(i, j) for i in range(N) for j in range(i + 1, N)]
    if not pairs:
        return [], np.zeros((xy.shape[0], 0))
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    return pairs, np.hypot(xy[:, a, 0] - xy[:, b, 0], xy[:, a, 1] - xy[:, b, 1])


def _contacts(t: np.ndarray, dist: np.ndarray, pairs: list[tuple[int, int]], limit: float) -> list[dict[str, Any]]:
    """Intervals of saved samples where a pair is closer than ``limit`` (``2D``): start, end, pair, closest."""
    out: list[dict[str, Any]] = []
    for p, (i, j) in enumerate(pairs):
        inside = dist[:, p] < limit
        if not inside.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
        for lo, hi in zip(edges[::2], edges[1::2], strict=True):
            out.append({"t0": float(t[lo]), "t1": float(t[hi - 1]), "a": i, "b": j,
                        "min": float(dist[lo:hi, p].min())})
    out.sort(key=lambda c: (c["t0"], c["a"], c["b"]))
    return out[:MAX_CONTACTS]


def _events(run: Run) -> list[dict[str, Any]]:
    keys = ("t", "robot", "event", "case", "leader1", "leader2", "x", "y", "other")
    return [{k: _plain(e.get(k)) for k in keys} for e in run.events]


def _distance_data(run: Run, idx: np.ndarray) -> dict[str, Any]:
    """Pair distances at the kept samples: every pair, or the closest :data:`MAX_PAIRS` and the minimum of all."""
    pairs, dist = _pairs(run.pose[..., :2], run.names)
    shown = list(range(len(pairs)))
    envelope = None
    if len(pairs) > MAX_PAIRS:
        shown = sorted(np.argsort(dist.min(axis=0), kind="stable")[:MAX_PAIRS].tolist())
        envelope = dist.min(axis=1)[idx].tolist()
    contacts = _contacts(run.t, dist, pairs, 2.0 * run.D) if run.D is not None else []
    return {
        "pairs": [[pairs[p][0], pairs[p][1]] for p in shown],
        "values": [dist[idx, p].tolist() for p in shown],
        "envelope": envelope,
        "all_pairs": len(pairs),
        "contacts": contacts,
    }


def run_data(run: Run, title: str = "") -> dict[str, Any]:
    """The data of a run's page: samples, robots, modes, events, distances, contacts and the summary.

    Parameters
    ----------
    run : formation.run.Run
    title : str
        What the page calls the run (the folder it was read from).

    Returns
    -------
    dict
        ``t``, ``sample`` (the index of each kept sample in ``trajectory.csv``'s time grid), per robot
        ``x, y, theta``, ``inputs`` (each input's values per robot), ``mode`` (codes into ``modes``),
        ``desired`` (each robot's desired place, or None), ``obstacles`` (:func:`obstacle_data`), ``events``,
        ``distance`` and ``summary``.
    """
    S, N = run.mode.shape
    idx = sample_indices(S, N * (run.q.shape[-1] + run.u.shape[-1]))
    pose = run.pose[idx]
    desired = run.desired_places() if run.offset is not None else None
    inputs = [{"name": col, "values": run.u[idx, :, j].T.tolist()}
              for j, col in enumerate(run.columns[len(run.states):])]
    s = run.summary
    return {
        "kind": "run",
        "title": title,
        "scenario": run.scenario_name,
        "supervisor": run.supervisor,
        "names": list(run.names),
        "colors": robot_colors(N),
        "D": run.D,
        "d": run.d,
        "t": run.t[idx].tolist(),
        "sample": idx.tolist(),
        "samples": S,
        "x": pose[..., 0].T.tolist(),
        "y": pose[..., 1].T.tolist(),
        "theta": pose[..., 2].T.tolist(),
        "inputs": inputs,
        "mode": run.mode[idx].T.tolist(),
        "modes": [{"name": m.name, "label": m.label, "color": _css_color(m.color)} for m in run.modes],
        "desired": None if desired is None else {"x": desired[idx, :, 0].T.tolist(),
                                                 "y": desired[idx, :, 1].T.tolist()},
        "obstacles": obstacle_data(run),
        "events": _events(run),
        "distance": _distance_data(run, idx),
        "summary": {k: _plain(s.get(k)) for k in ("duration", "dt", "contact", "min_distance_overall", "switches",
                                                  "reached", "interventions", "start_certificate")
                    if not isinstance(s.get(k), dict | list)},
    }


def obstacle_data(run: Run) -> list[dict[str, Any]]:
    """The run's obstacles for the page, in file order: a circle's ``x, y, r`` at ``t = 0`` and velocity
    ``vx, vy``, a wall's ends ``x0, y0, x1, y1``, a polygon's ``xs, ys``; each with ``kind`` and ``name``."""
    obs = obstacles_of(run)
    if obs is None:
        return []
    out: list[dict[str, Any]] = []
    for k, (code, j) in enumerate(zip(obs.kind.tolist(), obs.index.tolist(), strict=True)):
        item: dict[str, Any] = {"name": obs.names[k]}
        if code == 0:
            (x, y, r), (vx, vy) = obs.circles[j].tolist(), obs.velocity[j].tolist()
            item.update(kind="circle", x=x, y=y, r=r, vx=vx, vy=vy)
        elif code == 1:
            x0, y0, x1, y1 = obs.walls[j].tolist()
            item.update(kind="wall", x0=x0, y0=y0, x1=x1, y1=y1)
        else:
            v = obs.vertices[obs.starts[j]:obs.starts[j + 1]]
            item.update(kind="polygon", xs=v[:, 0].tolist(), ys=v[:, 1].tolist())
        out.append(item)
    return out


#: Columns of a sweep's table, in order (those the rows have).
SWEEP_COLUMNS = ("trial", "seed", "field", "supervisor", "scenario", "contact", "reached", "min_distance",
                 "min_distance_pair", "obstacle_contact", "min_obstacle_clearance", "time_to_formation", "switches",
                 "interventions", "events", "formation_error_final_max", "path_length", "control_effort",
                 "start_certificate", "error")


def sweep_data(df: Any, meta: dict[str, Any], folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The data of a sweep's page: its rows (columns :data:`SWEEP_COLUMNS` it has), starts, outcomes and record.

    Parameters
    ----------
    df : pandas.DataFrame
        The rows of ``results.parquet``.
    meta : dict
        The record of ``sweep.json`` (``{}`` if absent).
    folder : path
        The sweep folder: the commands the page shows name it (absolute).

    Raises
    ------
    ValueError
        More than :data:`MAX_SWEEP_ROWS` rows.
    """
    from formation.report.tables import OUTCOMES, outcome

    if len(df) > MAX_SWEEP_ROWS:
        raise ValueError(f"{len(df):,} rows; a view holds at most {MAX_SWEEP_ROWS:,} "
                         "(formation.view.MAX_SWEEP_ROWS): view a smaller sweep")
    sups = [s for s in meta.get("supervisors", []) if isinstance(s, str)]
    sups += [s for s in dict.fromkeys(df["supervisor"].astype(str)) if s not in sups]
    columns: dict[str, list[Any]] = {}
    for c in SWEEP_COLUMNS:
        if c in df.columns:
            values = df[c].tolist()
            # seeds are 63-bit: as text, which a browser's numbers (53 bits) would round
            columns[c] = [str(v) for v in values] if c == "seed" else [_plain(v) for v in values]
    rel = "x0" in df.columns and "y0" in df.columns
    starts = []
    for k in follower_columns(df):
        x = df[f"x{k}"].to_numpy(float) - (df["x0"].to_numpy(float) if rel else 0.0)
        y = df[f"y{k}"].to_numpy(float) - (df["y0"].to_numpy(float) if rel else 0.0)
        starts.append({"k": k, "x": [_plain(v) for v in x.tolist()], "y": [_plain(v) for v in y.tolist()]})
    full = os.path.abspath(folder)  # the page's commands: formation replay FOLDER ... --out FOLDER-<S>-trial<N>
    return {
        "kind": "sweep",
        "title": str(folder),
        "folder": full,
        "supervisors": sups,
        "columns": columns,
        "outcome": outcome(df).tolist(),
        "outcomes": [{"name": n, "color": c} for n, c in OUTCOMES],
        "relative": rel,
        "reference_heading": _plain(float(df["theta0"].iloc[0])) if "theta0" in df.columns else None,
        "starts": starts,
        "meta": {k: _plain(meta.get(k)) for k in ("kind", "scenario", "trials", "seed", "chunk", "duration", "dt",
                                                  "D", "d") if not isinstance(meta.get(k), dict | list)},
        "scenarios": [str(s) for s in meta.get("scenarios", [])] if isinstance(meta.get("scenarios"), list) else [],
    }
