"""The numbers of a sweep report: the results it reads and the tables it computes from them.

:func:`load_results` reads ``results.parquet`` and ``sweep.json`` (or raises
:class:`ReportError`), :func:`report_table` gives one row of statistics per
supervisor, :func:`breakdown_table` the rates per scenario or formation, and
:func:`outcome` each run's outcome (an index into :data:`OUTCOMES`).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from formation.errors import install_line, installed
from formation.metrics import wilson
from formation.sweep import completed

__all__ = ["OUTCOMES", "PERCENTILES", "ReportError", "breakdown_table", "load_results", "outcome", "report_lines",
           "report_table"]


#: Percentiles of min distance in the table.
PERCENTILES = (1, 5, 50, 95)

#: Outcome of a trial, in drawing order, with its colour.
OUTCOMES = (
    ("reached, no contact", "#2a9d8f"),
    ("not reached, no contact", "#e9a23b"),
    ("contact", "#d62828"),
    ("failed (non-finite)", "#555555"),
)

_NEEDED = ("supervisor", "trial", "contact", "min_distance", "reached", "time_to_formation", "switches",
           "path_length", "control_effort")


class ReportError(ValueError):
    """A folder that holds no readable sweep results (one line for the user)."""


def load_results(folder: str | os.PathLike) -> tuple[Any, dict[str, Any]]:
    """The rows of ``folder/results.parquet`` and the record of ``folder/sweep.json`` (``{}`` if absent).

    Raises
    ------
    ReportError
        When the folder, the table or its columns are missing or unreadable.
    """
    import pandas as pd

    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder (expected the output folder of 'formation sweep')")
    path = folder / "results.parquet"
    if not path.is_file():
        raise ReportError(f"{path}: not found (expected the output folder of a finished 'formation sweep')")
    if not installed("pyarrow"):
        raise ReportError(f"{path}: reading Parquet needs pyarrow, which is not installed: {install_line('parquet')}")
    try:
        df = pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise ReportError(f"{path}: cannot read Parquet ({type(err).__name__}: {err})") from None
    missing = [c for c in _NEEDED if c not in df.columns]
    if missing:
        raise ReportError(f"{path}: missing columns {', '.join(missing)} (not a results table of formation sweep)")
    if df.empty:
        raise ReportError(f"{path}: no rows")
    meta: dict[str, Any] = {}
    mpath = folder / "sweep.json"
    if mpath.is_file():
        try:
            meta = json.loads(mpath.read_text())
        except (ValueError, UnicodeDecodeError) as err:
            raise ReportError(f"{mpath}: not valid JSON ({err})") from None
        if not isinstance(meta, dict):
            raise ReportError(f"{mpath}: expected a JSON object")
    return df, meta


def outcome(df) -> np.ndarray:
    """Index into :data:`OUTCOMES` of each row: 0 reached without contact, 1 not reached, 2 contact, 3 failed."""
    contact = df["contact"].to_numpy(bool)
    reached = df["reached"].to_numpy(bool)
    failed = df["error"].fillna("").to_numpy(str) != "" if "error" in df else np.zeros(len(df), bool)
    return np.where(failed, 3, np.where(contact, 2, np.where(reached, 0, 1)))


def _order(df, meta: dict[str, Any]) -> list[str]:
    """The supervisors of ``df`` in the one order of every table (:func:`formation.supervisor.supervisor_order`).

    Names not registered (in this process) follow, in the sweep's order (``meta``, ``sweep.json``) when known.
    """
    from formation.supervisor import supervisor_order

    present = list(dict.fromkeys(df["supervisor"]))
    return supervisor_order([*(s for s in meta.get("supervisors", []) if s in present), *present])


def report_table(df, meta: dict[str, Any] | None = None):
    """One row per supervisor with the report's statistics.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of ``results.parquet``.
    meta : dict, optional
        ``sweep.json``; gives the supervisors' compute time
        (the sum of their chunks' seconds).

    Returns
    -------
    pandas.DataFrame
        Indexed by supervisor: ``runs`` (completed), ``failed`` (runs whose
        simulation went non-finite: no metrics, left out of every statistic),
        ``contacts, contact_rate, contact_low, contact_high`` (95% Wilson interval), ``min_distance_p1 ... _p95``
        [m], ``reach_rate``, ``median_time_to_formation`` [s] (of the runs
        that reach formation; NaN if none), ``mean_switches``,
        ``mean_interventions`` (steps a safety filter changed the command),
        ``infeasible`` (starts the certificate at ``t = 0`` finds infeasible:
        no input within the limits keeps them out of contact; 0 for results
        written before the column existed), ``contacts_feasible`` (contacts
        on the other starts), ``mean_path_length`` [m],
        ``mean_control_effort`` (integral of v^2 + omega^2, summed over
        followers), ``compute_seconds`` (NaN when not recorded); with ``[robot] comm_range``,
        ``range_kept_rate`` (runs whose every follower stayed within it of the reference at every step) and
        ``mean_steps_out_of_range`` (the followers' steps beyond it, per run).
    """
    import pandas as pd

    meta = meta or {}
    seconds = meta.get("chunk_seconds", {}) or {}
    rows = []
    for sup in _order(df, meta):
        every = df[df["supervisor"] == sup]
        g = completed(every)
        n = len(g)
        k = int(g["contact"].sum())
        low, high = wilson(k, n) if n else (math.nan, math.nan)
        md = g["min_distance"].to_numpy(float)
        ttf = g.loc[g["reached"].astype(bool), "time_to_formation"]
        bad = g["infeasible_start"].to_numpy(bool) if "infeasible_start" in g else np.zeros(n, bool)
        hit = g["contact"].to_numpy(bool)
        secs = [float(v) for key, v in seconds.items() if key.rsplit("-", 1)[0] == sup]
        row = {
            "supervisor": sup,
            "runs": n,
            "failed": len(every) - n,
            "contacts": k,
            "contact_rate": k / n if n else math.nan,
            "contact_low": low,
            "contact_high": high,
            **{f"min_distance_p{p}": float(np.percentile(md, p)) if n else math.nan for p in PERCENTILES},
            "reach_rate": float(g["reached"].mean()) if n else math.nan,
            "median_time_to_formation": float(ttf.median()) if len(ttf) else math.nan,
            "mean_switches": float(g["switches"].mean()),
            "mean_interventions": float(g["interventions"].mean()) if "interventions" in g else math.nan,
            "infeasible": int(bad.sum()),
            "contacts_feasible": int((hit & ~bad).sum()),
            "mean_path_length": float(g["path_length"].mean()),
            "mean_control_effort": float(g["control_effort"].mean()),
            "compute_seconds": float(sum(secs)) if secs else math.nan,
        }
        if "obstacle_contact" in g:  # a scenario with obstacles: its contacts beside the robots'
            ko = int(g["obstacle_contact"].astype(bool).sum())
            olow, ohigh = wilson(ko, n) if n else (math.nan, math.nan)
            row |= {"obstacle_contacts": ko, "obstacle_contact_rate": ko / n if n else math.nan,
                    "obstacle_contact_low": olow, "obstacle_contact_high": ohigh,
                    "min_obstacle_clearance_min": float(g["min_obstacle_clearance"].min()) if n else math.nan}
        if "formation_changes" in g:  # a scenario that changes formation: how often
            row["mean_formation_changes"] = float(g["formation_changes"].mean()) if n else math.nan
        if "comm_range_kept" in g:  # a scenario with [robot] comm_range: the runs that kept it, the steps beyond
            row["range_kept_rate"] = float(g["comm_range_kept"].astype(bool).mean()) if n else math.nan
            out = g["steps_out_of_range"] if "steps_out_of_range" in g else None
            row["mean_steps_out_of_range"] = float(out.mean()) if n and out is not None else math.nan
        rows.append(row)
    return pd.DataFrame(rows).set_index("supervisor")


def report_lines(table) -> list[str]:
    """One aligned line per supervisor of a :func:`report_table`: contact rate and interval, reach, p5 distance."""
    from formation.sweep.rows import aligned

    def obstacle(r: Any) -> list[tuple[str, str]]:
        if "obstacle_contact_rate" not in r:
            return []
        rate, low, high = r["obstacle_contact_rate"], r["obstacle_contact_low"], r["obstacle_contact_high"]
        return [("obstacle contact", f"{rate:.3f} [{low:.3f}, {high:.3f}]")]

    rows = [
        (str(sup), [("contact", f"{r['contact_rate']:.3f} [{r['contact_low']:.3f}, {r['contact_high']:.3f}]"),
                    *obstacle(r), ("reached", f"{r['reach_rate']:.3f}"),
                    ("min distance p5", f"{r['min_distance_p5']:.2f} m")],
         f"({int(r['runs'])} runs)")
        for sup, r in table.iterrows()
    ]
    return aligned(rows)


def _offset_labels(df) -> np.ndarray | None:
    """A label per row naming its formation (the followers' offsets), or None without offset columns."""
    ks = [k for k in follower_columns(df) if f"r{k}" in df.columns and f"l{k}" in df.columns]
    if not ks:
        return None
    parts = [
        df[f"r{k}"].map("{:g}".format).radd(f"F{k} (") + ", " + df[f"l{k}"].map("{:g}".format) + ")"
        for k in ks
    ]
    label = parts[0]
    for extra in parts[1:]:
        label = label + ", " + extra
    return label.to_numpy()


def breakdown_table(df, meta: dict[str, Any] | None = None):
    """Contact and reach rates per group of runs and supervisor.

    The groups are the scenarios of a sweep of scenario files (``sweep.json``
    ``kind`` ``scenarios``), the levels of a sweep with levels (``level_name``),
    else the formations (offset sets) when a random sweep drew more than one;
    ``None`` when there is nothing to break down.

    Returns
    -------
    pandas.DataFrame or None
        Columns ``group, supervisor, runs, contact_rate, contact_low,
        contact_high, min_distance_min, reach_rate, mean_switches``,
        ``formation_error_mean`` and ``formation_error_half`` (the mean of
        ``formation_error_final_max`` and its 95% interval's half-width,
        1.96 standard errors).
    """
    import pandas as pd

    meta = meta or {}
    if _kind(df, meta) == "scenarios":
        groups = df["scenario"].astype(str).to_numpy()
        names = dict(zip(df["trial"], groups, strict=True))
        if len(set(names.values())) < len(names):  # two scenarios of the same name: number them
            groups = np.array([f"{g} (#{t})" for g, t in zip(groups, df["trial"], strict=True)], dtype=object)
    elif "level_name" in df:
        groups = df["level_name"].astype(str).to_numpy()
    else:
        groups = _offset_labels(df)
        if groups is None or len(set(groups)) < 2:
            return None
    rows = []
    work = df.assign(_group=groups)
    work = completed(work)
    for group in dict.fromkeys(groups):
        for sup in _order(df, meta):
            g = work[(work["_group"] == group) & (work["supervisor"] == sup)]
            if g.empty:
                continue
            k, n = int(g["contact"].sum()), len(g)
            low, high = wilson(k, n) if n else (math.nan, math.nan)
            err = (g["formation_error_final_max"].to_numpy(float) if "formation_error_final_max" in g
                   else np.full(n, np.nan))
            half = 1.96 * float(np.std(err, ddof=1)) / math.sqrt(n) if n > 1 else math.nan
            rows.append({
                "group": group, "supervisor": sup, "runs": n, "contact_rate": k / n, "contact_low": low,
                "contact_high": high, "min_distance_min": float(g["min_distance"].min()),
                "reach_rate": float(g["reached"].mean()), "mean_switches": float(g["switches"].mean()),
                "formation_error_mean": float(err.mean()), "formation_error_half": half,
            })
    return pd.DataFrame(rows)


def _kind(df, meta: dict[str, Any]) -> str:
    """``scenarios`` for a sweep of scenario files, else ``random`` (from sweep.json, or guessed from the rows)."""
    if meta.get("kind") in ("random", "scenarios"):
        return meta["kind"]
    return "scenarios" if "scenario" in df and df["scenario"].nunique() > 1 else "random"


def follower_columns(df: Any) -> list[int]:
    """The followers ``k`` whose start columns ``xk``, ``yk`` a sweep's rows have (1, 2, ...)."""
    ks = []
    k = 1
    while f"x{k}" in df.columns and f"y{k}" in df.columns:
        ks.append(k)
        k += 1
    return ks
