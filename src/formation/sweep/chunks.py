"""The unit of work of a sweep: one chunk of trials under one supervisor, written to its own Parquet file.

An executor (:mod:`formation.sweep.executors`) runs :class:`ChunkTask` s with
:func:`run_chunk`, wherever it likes: each task carries everything it needs
and writes its rows itself, atomically, to ``OUT/chunks/<supervisor>-<chunk>.parquet``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from formation.io import write_file_atomic
from formation.scenario import Scenario
from formation.sweep.draws import TrialDraw, apply_draws
from formation.sweep.rows import simulate_rows

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ChunkResult", "ChunkTask", "chunk_path", "run_chunk", "write_parquet"]


@dataclass(frozen=True)
class ChunkTask:
    """One chunk of trials under one supervisor (picklable; runs in any process).

    Attributes
    ----------
    base : Scenario
        The scenario the draws are put into (or, with ``draws=None``, the one
        scenario to run as it is).
    supervisor : str
        A registered supervisor name.
    trials, seeds : list of int
        Trial number and seed of each row.
    draws : list of TrialDraw or None
        One draw per trial; ``None`` runs ``base`` itself (one row).
    path : str
        The chunk file to write.
    """

    base: Scenario
    supervisor: str
    trials: list[int]
    seeds: list[int]
    draws: list[TrialDraw] | None
    path: str


class ChunkResult(NamedTuple):
    """What a finished chunk reports: its file, its number of rows and the seconds it took."""

    path: str
    rows: int
    seconds: float


def run_chunk(task: ChunkTask) -> ChunkResult:
    """Simulate one chunk under its supervisor and write its rows (runs in a worker).

    Parameters
    ----------
    task : ChunkTask

    Returns
    -------
    ChunkResult
    """
    t0 = time.perf_counter()
    plant = task.base.to_plant()
    if task.draws is not None:
        plant = apply_draws(plant, task.draws)
    sup = task.base.make_supervisor(task.supervisor)  # with the base scenario's [supervisor.*] tables
    df = simulate_rows(plant, sup, scenario=task.base.name, trials=task.trials, seeds=task.seeds)
    write_parquet(df, Path(task.path))
    return ChunkResult(task.path, len(task.trials), time.perf_counter() - t0)


def chunk_path(out: str | os.PathLike[str], supervisor: str, index: int) -> Path:
    """``OUT/chunks/<supervisor>-<index>.parquet`` (index zero-padded to 5 digits)."""
    return Path(out) / "chunks" / f"{supervisor}-{index:05d}.parquet"


def write_parquet(df: pd.DataFrame, path: Path) -> None:
    """Write ``df`` to ``path`` atomically (a temporary file in the same folder, then ``os.replace``)."""
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: str) -> None:
        df.to_parquet(tmp, engine="pyarrow", index=False)

    write_file_atomic(path, write)
