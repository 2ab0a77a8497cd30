"""The files of a sweep folder besides the chunks: ``sweep.json`` (the manifest) and ``results.parquet``.

``OUT/sweep.json`` records what was swept (``kind`` ``random`` or
``scenarios``, the spec or the scenarios, a fingerprint of what determines
the rows), the seconds each chunk took (``chunk_seconds``, keyed
``<supervisor>-<chunk>``, kept across resumes), the executor and the wall
time of the last run. It is written when a run starts (:func:`open_manifest`,
which refuses to resume into a folder of a different sweep) and when it ends
(:func:`write_results`, which also merges the chunks into
``OUT/results.parquet``). Every file is replaced atomically.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from formation.io import write_file_atomic
from formation.scenario import Scenario
from formation.sweep.chunks import write_parquet
from formation.sweep.spec import Draw, SweepSpec

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["open_manifest", "scenarios_record", "spec_record", "write_json", "write_results"]


def spec_record(spec: SweepSpec) -> dict[str, Any]:
    """The record of a random sweep (``kind`` ``random``): the spec, ``D``, ``d`` and its fingerprint."""
    return {
        "kind": "random",
        "scenario": spec.base.name,
        "trials": spec.trials,
        "seed": spec.seed,
        "supervisors": list(spec.supervisors),
        "draw": _draw_record(spec.draw),
        "chunk": spec.chunk,
        "duration": spec.base.sim.duration,
        "dt": spec.base.sim.dt,
        "D": spec.base.robot.D,
        "d": spec.base.robot.d,
        "fingerprint": spec.fingerprint(),
    }


def scenarios_record(scenarios: Sequence[Scenario], supervisors: Sequence[str]) -> dict[str, Any]:
    """The record of a sweep of scenarios (``kind`` ``scenarios``); ``D`` and ``d`` when all share them."""
    record: dict[str, Any] = {
        "kind": "scenarios",
        "scenarios": [sc.name for sc in scenarios],
        "sources": [sc.source for sc in scenarios],
        "supervisors": list(supervisors),
        "fingerprint": hashlib.sha256(repr(tuple(scenarios)).encode()).hexdigest(),
    }
    robots = {(sc.robot.D, sc.robot.d) for sc in scenarios}
    if len(robots) == 1:
        record["D"], record["d"] = robots.pop()
    return record


def _draw_record(draw: Draw) -> dict[str, Any]:
    return {
        "radius": list(draw.radius),
        "heading": list(draw.heading),
        "offsets": [[list(o) for o in group] for group in draw.offsets],
        "vr": None if draw.vr is None else list(draw.vr),
        "ll": None if draw.ll is None else list(draw.ll),
    }


def write_json(path: Path, record: dict[str, Any]) -> None:
    """Write ``record`` as indented JSON to ``path``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: str) -> None:
        Path(tmp).write_text(json.dumps(record, indent=2) + "\n")

    write_file_atomic(path, write)


def _remove_partial_files(out: Path) -> None:
    """Temporary files of chunks whose worker was killed while writing."""
    chunks = out / "chunks"
    if chunks.is_dir():
        for tmp in chunks.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)


def open_manifest(record: dict[str, Any], out: Path, resume: bool) -> dict[str, float]:
    """Write ``OUT/sweep.json`` at the start of a run; on resume, refuse a folder made by a different sweep.

    Parameters
    ----------
    record : dict
        :func:`spec_record` or :func:`scenarios_record`.
    out : Path
        The sweep folder.
    resume : bool
        Keep the chunk timings of the earlier run of the same sweep.

    Returns
    -------
    dict
        The chunk timings kept from the earlier run (empty unless resuming).

    Raises
    ------
    ValueError
        When resuming into a folder whose ``sweep.json`` has another fingerprint.
    """
    manifest = out / "sweep.json"
    _remove_partial_files(out)
    kept: dict[str, float] = {}
    if resume and manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("fingerprint") != record["fingerprint"]:
            what = "scenario, trials, seed, draw or chunk" if record["kind"] == "random" else "scenarios"
            raise ValueError(
                f"{manifest}: made by a different sweep ({what} differ); use another folder or resume=False"
            )
        kept = {k: float(v) for k, v in old.get("chunk_seconds", {}).items()}
    write_json(manifest, {**record, "chunk_seconds": kept})
    return kept


def write_results(
    out: Path, paths: Sequence[Path], record: dict[str, Any], run: dict[str, Any]
) -> pd.DataFrame:
    """Merge the chunk files into ``OUT/results.parquet``; write the final ``OUT/sweep.json``; return the rows.

    Parameters
    ----------
    out : Path
        The sweep folder.
    paths : sequence of Path
        Every chunk file of the sweep.
    record : dict
        What :func:`open_manifest` wrote, without ``chunk_seconds``.
    run : dict
        ``chunk_seconds``, ``executor``, ``workers`` and ``wall_seconds`` of the run.

    Returns
    -------
    pandas.DataFrame
        The rows, one per trial x supervisor, sorted by supervisor and trial.
    """
    import pandas as pd

    df = pd.concat([pd.read_parquet(p, engine="pyarrow") for p in paths], ignore_index=True)
    df = df.drop_duplicates(subset=["supervisor", "trial"], keep="last")
    df = df.sort_values(["supervisor", "trial"], kind="stable").reset_index(drop=True)
    write_parquet(df, out / "results.parquet")
    write_json(out / "sweep.json", {**record, **run})
    return df
