"""Result rows: one per trial x supervisor, from a batch run or for a trial whose run failed.

:func:`simulate_rows` runs a batch under one supervisor and returns its rows
(:func:`batch_rows`); a trial that goes non-finite is set aside with a row of
its own (:func:`failed_rows`) and the rest is run again. :func:`completed`
and :func:`summarize` read the rows.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.plant import Plant
from formation.safety.certificate import start_status
from formation.sim import BatchResult, SimulationError, simulate_batch
from formation.supervisor import Supervisor
from formation.sweep.draws import draw_columns

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["COMM_COLUMNS", "FORMATION_COLUMNS", "OBSTACLE_COLUMNS", "RANGE_COLUMNS", "RESULT_COLUMNS", "aligned",
           "batch_rows", "completed", "failed_rows", "fill_optional", "simulate_rows",
           "summarize"]

#: The columns every results table has, in order; the start poses
#: ``x1, y1, theta1, x2, ...`` (followers in priority order) follow them.
RESULT_COLUMNS = (
    "scenario",
    "trial",
    "seed",
    "supervisor",
    "contact",
    "min_distance",
    "min_distance_pair",
    "min_distance_at_steps",
    "reached",
    "time_to_formation",
    "switches",
    "interventions",
    "intervention_episodes",
    "formation_error_final_max",
    "path_length",
    "control_effort",
    "events",
    "start_certificate",
    "infeasible_start",
    "steps",
    "error",
)

#: The columns a results table has after :data:`RESULT_COLUMNS` when its scenario has obstacles
#: (:meth:`formation.metrics.Metrics.obstacle_columns`).
OBSTACLE_COLUMNS = ("obstacle_contact", "min_obstacle_clearance", "min_obstacle_clearance_at",
                    "min_obstacle_clearance_at_steps")
#: The columns after those when its scenario changes formation (:meth:`formation.metrics.Metrics.formation_columns`).
FORMATION_COLUMNS = ("formation_changes", "final_formation")
#: The column after those when its scenario has a ``[comm]`` table (:meth:`formation.metrics.Metrics.comm_columns`).
COMM_COLUMNS = ("messages_dropped",)
#: The column after that with ``[comm] ranged`` (:meth:`formation.metrics.Metrics.comm_columns`).
RANGED_COLUMNS = ("messages_out_of_range",)
#: The columns after those when its scenario sets ``[robot] comm_range``
#: (:meth:`formation.metrics.Metrics.range_columns`).
RANGE_COLUMNS = ("comm_range_kept", "max_distance_to_reference", "steps_out_of_range")


def batch_rows(
    br: BatchResult, *, scenario: str | Iterable[str], trials: Iterable[int], seeds: Iterable[int]
) -> pd.DataFrame:
    """The rows of a :class:`formation.sim.BatchResult`: one per scenario of the batch.

    Parameters
    ----------
    br : BatchResult
    scenario : str or iterable of str
        Value of the ``scenario`` column (one for all, or one per scenario).
    trials, seeds : iterable of int
        Trial number and seed of each scenario of the batch.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`RESULT_COLUMNS`, then the start poses ``x0, y0,
        theta0`` (the reference), ``x1, y1, theta1, ...`` (the followers), the
        offsets ``r1, l1, ...`` and the gains ``kx, ky, a1, a2``.
        ``min_distance`` is the smallest control-point distance over all
        pairs and continuous time (along every step's arcs, for a robot
        model that moves on them), ``min_distance_pair`` its pair
        (``"F1-F2"``), ``min_distance_at_steps`` the smallest at the steps
        only; ``contact`` means ``min_distance`` fell below ``2D``; ``reached`` that every
        follower ends within 0.5 m of its place; ``time_to_formation`` is the
        latest follower's (NaN if not reached); ``switches`` the switches of
        all robots; ``path_length`` and ``control_effort`` are sums over the
        followers. ``start_certificate`` is what the certificate at ``t = 0``
        says of the start (``certified``, ``lowered``, ``infeasible``, ``none``:
        :func:`formation.safety.start_status`) and ``infeasible_start`` whether
        it is ``infeasible``: no input within the limits keeps it out of
        contact; count these apart.
    """
    import pandas as pd

    plant = br.plant
    B = plant.B
    if isinstance(scenario, str):
        scen = np.full(B, scenario, dtype=object)
    else:
        scen = np.array(list(scenario), dtype=object)
    cols: dict[str, Any] = {
        "scenario": scen,
        "trial": np.fromiter(trials, dtype=np.int64, count=B),
        "seed": np.fromiter(seeds, dtype=np.int64, count=B),
        "supervisor": np.full(B, br.supervisor, dtype=object),
        **br.metrics.columns(),
        "steps": np.full(B, plant.steps, dtype=np.int64),
        "error": np.full(B, "", dtype=object),
        **br.metrics.obstacle_columns(),
        **br.metrics.formation_columns(),
        **br.metrics.comm_columns(),
        **br.metrics.range_columns(),
    }
    cols.update(draw_columns(plant))
    return pd.DataFrame(cols)


#: What a failed trial's row holds in place of each metric (every other metric column is NaN).
_NO_METRIC: dict[str, Any] = {"contact": False, "reached": False, "min_distance_pair": "", "switches": 0, "events": 0,
                              "interventions": 0, "intervention_episodes": 0, "infeasible_start": False,
                              "obstacle_contact": False, "min_obstacle_clearance_at": "",
                              "final_formation": "", "messages_dropped": 0, "messages_out_of_range": 0,
                              "steps_out_of_range": 0, "comm_range_kept": False}
_TEXT = ("min_distance_pair", "start_certificate", "min_obstacle_clearance_at", "final_formation")


def failed_rows(
    plant: Plant, supervisor: str, scenario: str, trials: list[int], seeds: list[int], errors: list[str]
) -> pd.DataFrame:
    """Rows of trials whose simulation failed: the draw, the message in ``error``, no metrics (NaN, 0, False).

    Parameters
    ----------
    plant : Plant
        The failed trials, one scenario each.
    supervisor, scenario : str
        Values of the ``supervisor`` and ``scenario`` columns.
    trials, seeds : list of int
        Trial number and seed of each scenario of ``plant``.
    errors : list of str
        Each trial's message (the ``error`` column).

    Returns
    -------
    pandas.DataFrame
        The columns of :func:`batch_rows`, with the same dtypes.
    """
    import pandas as pd

    B = plant.B
    given: dict[str, Any] = {
        "scenario": np.full(B, scenario, dtype=object),
        "trial": np.asarray(trials, dtype=np.int64),
        "seed": np.asarray(seeds, dtype=np.int64),
        "supervisor": np.full(B, supervisor, dtype=object),
        "steps": np.full(B, plant.steps, dtype=np.int64),
        "error": np.asarray(errors, dtype=object),
        "start_certificate": start_status(plant),  # a property of the start: known without the run
    }
    cols = {
        c: given.get(c, np.full(B, _NO_METRIC.get(c, np.nan), dtype=object if c in _TEXT else None))
        for c in RESULT_COLUMNS + (OBSTACLE_COLUMNS if plant.K else ())
        + (FORMATION_COLUMNS if plant.formations is not None else ())
        + (COMM_COLUMNS if plant.uncertainty is not None and plant.uncertainty.comm.on else ())
        + (RANGED_COLUMNS if plant.uncertainty is not None and plant.uncertainty.comm.ranged else ())
        + (RANGE_COLUMNS if np.isfinite(plant.comm_range).any() else ())
    }
    cols["infeasible_start"] = np.asarray(cols["start_certificate"] == "infeasible", dtype=bool)
    cols.update(draw_columns(plant))
    return pd.DataFrame(cols)


def simulate_rows(
    plant: Plant,
    supervisor: str | Supervisor,
    *,
    scenario: str,
    trials: list[int],
    seeds: list[int],
    backend: str = "numpy",
) -> pd.DataFrame:
    """Rows of a batch (see :func:`batch_rows`); a trial whose simulation fails gets a row with its ``error``.

    :func:`formation.sim.simulate_batch` stops the whole batch at the first
    non-finite state or input; here that trial is set aside (its row keeps
    the draw and the message, with no metrics) and the rest of the batch is
    simulated again, so one bad trial never costs a sweep its other rows.

    Parameters
    ----------
    plant : Plant
        The batch.
    supervisor : str
        A registered supervisor name.
    scenario : str
        Value of the ``scenario`` column.
    trials, seeds : list of int
        Trial number and seed of each scenario of the batch.
    backend : str
        The engine (:func:`formation.sim.simulate_batch`).

    Returns
    -------
    pandas.DataFrame
        One row per scenario of the batch, sorted by trial.
    """
    import pandas as pd

    keep = list(range(plant.B))
    failed: list[tuple[int, str]] = []
    parts = []
    while keep:
        try:
            br = simulate_batch(plant.take(np.asarray(keep)), supervisor, backend=backend)
        except SimulationError as err:
            if err.batch is None:  # pragma: no cover - every SimulationError of simulate_batch names its scenario
                raise
            failed.append((keep.pop(err.batch), err.detail))
            continue
        parts.append(batch_rows(br, scenario=scenario, trials=[trials[k] for k in keep],
                                seeds=[seeds[k] for k in keep]))
        break
    if failed:
        idx = [k for k, _ in failed]
        name = supervisor if isinstance(supervisor, str) else supervisor.name
        parts.append(failed_rows(plant.take(np.asarray(idx)), name, scenario, [trials[k] for k in idx],
                                 [seeds[k] for k in idx], [m for _, m in failed]))
    df = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    return df.sort_values("trial", kind="stable").reset_index(drop=True)


def fill_optional(df: pd.DataFrame) -> pd.DataFrame:
    """Rows joined from batches whose scenarios differ (levels, scenario files): the columns only some batches have,
    filled where a batch had no such thing (``messages_dropped``, ``messages_out_of_range``, ``steps_out_of_range``
    0, ``comm_range_kept`` true: no broadcast, no range), with their own dtypes."""
    for col, empty, dtype in (("messages_dropped", 0, np.int64), ("messages_out_of_range", 0, np.int64),
                              ("steps_out_of_range", 0, np.int64), ("comm_range_kept", True, bool)):
        if col in df and df[col].isna().any():
            df[col] = df[col].astype(object).where(df[col].notna(), empty).astype(dtype)
    return df


def completed(df: pd.DataFrame) -> pd.DataFrame:
    """The rows whose simulation finished (``error`` empty); failed trials have no metrics."""
    if "error" not in df:
        return df
    return df[df["error"].fillna("") == ""]


def summarize(df: pd.DataFrame) -> list[str]:
    """One line per supervisor (and level, for a sweep with levels: ``proposed [noise position=0.05]``): contact
    rate (and obstacle contact rate), reach rate, median time to formation, mean switches.

    Rates are over the completed runs; failed runs (non-finite, see
    :func:`simulate_rows`) are counted apart. Supervisors come in
    :func:`~formation.supervisor.supervisor_order`; the columns are aligned.
    """
    from formation.supervisor import supervisor_order

    rows = []
    levels = list(dict.fromkeys(df["level_name"].astype(str))) if "level_name" in df else [None]
    for sup in supervisor_order(df["supervisor"]):
        for level in levels:
            g = df[df["supervisor"] == sup]
            if level is not None:
                g = g[g["level_name"].astype(str) == level]
            rows.append(_summary_row(str(sup) if level is None else f"{sup} [{level}]", g))
    return aligned(rows)


def _summary_row(name: str, g: pd.DataFrame) -> tuple[str, list[tuple[str, str]], str]:
    """One line of :func:`summarize`: the rates of the runs ``g``."""
    ok = completed(g)
    failed = len(g) - len(ok)
    ttf = ok.loc[ok["reached"], "time_to_formation"]
    n = len(ok)
    cells = [("contact", f"{ok['contact'].mean():.3f}" if n else "-"),
             *([("obstacle contact", f"{ok['obstacle_contact'].astype(bool).mean():.3f}" if n else "-")]
               if "obstacle_contact" in ok else []),
             ("reached", f"{ok['reached'].mean():.3f}" if n else "-"),
             ("median time to formation", f"{ttf.median():.2f} s" if len(ttf) else "-"),
             ("mean switches", f"{ok['switches'].mean():.2f}" if n else "-")]
    bad = int(ok["infeasible_start"].sum()) if "infeasible_start" in ok else 0
    more = (f", {failed} failed" if failed else "") + (f", {bad} infeasible starts" if bad else "")
    return name, cells, f"({len(g)} trials{more})"


def aligned(rows: list[tuple[str, list[tuple[str, str]], str]]) -> list[str]:
    """Lines ``NAME  label value  label value  ...  TAIL`` whose names and values line up in columns.

    Each row is ``(name, [(label, value), ...], tail)``; rows have the same
    labels. Names are left-aligned, values right-aligned.
    """
    width = max((len(name) for name, _, _ in rows), default=0)
    widths = [max(len(cells[k][1]) for _, cells, _ in rows) for k in range(len(rows[0][1]))] if rows else []
    return ["  ".join([name.ljust(width),
                       *(f"{label} {value:>{w}}" for (label, value), w in zip(cells, widths, strict=True)), tail])
            for name, cells, tail in rows]
