"""The unit of work of a sweep: one chunk of trials under one supervisor, written to its own Parquet file.

An executor (:mod:`formation.sweep.executors`) runs :class:`ChunkTask` s with
:func:`run_chunk`, wherever it likes: each task carries everything it needs
(a random sweep's task draws its trials itself, from their seeds) and writes
its rows itself, atomically, to ``OUT/chunks/<supervisor>-<chunk>.parquet``.
The file's Parquet metadata holds the sweep's fingerprint
(:data:`FINGERPRINT_KEY`; :func:`read_fingerprint`), so a resume joins only
chunks of the same sweep.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from formation.io import write_file_atomic
from formation.scenario import Scenario
from formation.sweep.draws import TrialDraw, apply_draws, draw_trial
from formation.sweep.rows import fill_optional, simulate_rows
from formation.sweep.spec import Draw

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["FINGERPRINT_KEY", "ChunkResult", "ChunkTask", "chunk_path", "read_fingerprint", "run_chunk",
           "write_parquet"]

#: Key of the sweep's fingerprint in a chunk file's Parquet (schema) metadata.
FINGERPRINT_KEY = b"formation.sweep.fingerprint"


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
    draws : Draw, list of TrialDraw or None
        What each trial draws (a :class:`~formation.sweep.spec.Draw`: each
        trial is drawn here, by :func:`~formation.sweep.draws.draw_trial`
        from ``default_rng(seed)``), or one draw per trial; ``None`` runs
        ``base`` itself (one row).
    path : str
        The chunk file to write.
    fingerprint : str
        The sweep's fingerprint, written into the file's metadata.
    """

    base: Scenario
    supervisor: str
    trials: list[int]
    seeds: list[int]
    draws: Draw | list[TrialDraw] | None
    path: str
    fingerprint: str = ""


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
    import numpy as np

    draws = task.draws
    if isinstance(draws, Draw):
        draws = [draw_trial(task.base, draws, np.random.default_rng(s)) for s in task.seeds]
    if draws is None or all(d.setting is None and d.field < 0 for d in draws):
        df = _rows(task.base, task.supervisor, task.trials, task.seeds, draws)
    else:  # each level's and each field's trials as one batch of its own scenario; the rows back in trial order
        import pandas as pd

        parts = []
        for lv, fld in sorted({(d.level, d.field) for d in draws}):
            at = [i for i, d in enumerate(draws) if (d.level, d.field) == (lv, fld)]
            first = draws[at[0]]
            part = _rows(first.world(task.base), task.supervisor, [task.trials[i] for i in at],
                         [task.seeds[i] for i in at], [draws[i] for i in at])
            if first.setting is not None:
                part = part.assign(level=np.int64(lv), level_name=first.setting.label)
            if fld >= 0:
                part = part.assign(field=np.int64(fld))
            parts.append(part)
        df = fill_optional(pd.concat(parts, ignore_index=True).sort_values("trial", kind="stable")
                           .reset_index(drop=True))
    write_parquet(df, Path(task.path), task.fingerprint)
    return ChunkResult(task.path, len(task.trials), time.perf_counter() - t0)


def _rows(base: Scenario, supervisor: str, trials: list[int], seeds: list[int],
          draws: list[TrialDraw] | None) -> pd.DataFrame:
    """The rows of ``trials`` of ``base`` (its draws put in) under ``supervisor``, each with its own noise seed."""
    import numpy as np

    plant = base.to_plant()
    if draws is not None:
        plant = apply_draws(plant, draws)
    if plant.uncertainty is not None:  # each trial's noise from its own seed
        plant = replace(plant.repeat(len(seeds)) if plant.B == 1 and len(seeds) > 1 else plant,
                        seeds=np.asarray(seeds, dtype=np.int64))
    sup = base.make_supervisor(supervisor)  # with the base scenario's [supervisor.*] tables
    return simulate_rows(plant, sup, scenario=base.name, trials=trials, seeds=seeds, backend=base.sim.backend)


def chunk_path(out: str | os.PathLike[str], supervisor: str, index: int) -> Path:
    """``OUT/chunks/<supervisor>-<index>.parquet`` (index zero-padded to 5 digits)."""
    return Path(out) / "chunks" / f"{supervisor}-{index:05d}.parquet"


def write_parquet(df: pd.DataFrame, path: Path, fingerprint: str = "") -> None:
    """Write ``df`` to ``path`` atomically (a temporary file in the same folder, then ``os.replace``).

    A non-empty ``fingerprint`` goes into the file's metadata (:data:`FINGERPRINT_KEY`).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.Table.from_pandas(df, preserve_index=False)
    if fingerprint:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), FINGERPRINT_KEY: fingerprint.encode()})

    def write(tmp: str) -> None:
        pq.write_table(table, tmp)

    write_file_atomic(path, write)


def read_fingerprint(path: Path) -> str | None:
    """The sweep fingerprint in a chunk file's metadata (``""`` if it has none).

    Returns ``None`` when the file cannot be read as Parquet (damaged,
    truncated): such a chunk is not finished, and a resume runs it again.
    """
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, ValueError):  # pyarrow.ArrowInvalid is a ValueError
        return None
    return meta.get(FINGERPRINT_KEY, b"").decode("utf-8", "replace")
