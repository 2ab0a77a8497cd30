"""The files of a sweep folder besides the chunks: ``sweep.json`` (the manifest), ``results.parquet``, the lock.

``OUT/sweep.json`` records what was swept (``kind`` ``random`` or
``scenarios``, the spec or the scenarios, a fingerprint of what determines
the rows), the seconds each chunk took (``chunk_seconds``, keyed
``<supervisor>-<chunk>``, kept across resumes), the executor and the wall
time of the last run. :func:`open_sweep` opens the folder for a run: it
takes the folder's lock (``OUT/.sweep.lock``, holding the pid: one sweep
writes into a folder at a time), checks that the folder holds only this
sweep (``sweep.json`` and every chunk's own fingerprint), and writes
``sweep.json``. :func:`write_results` merges the chunks into
``OUT/results.parquet`` and writes the final ``sweep.json``. Every file is
replaced atomically.

A resume only ever joins chunks of the same sweep: a folder whose
``sweep.json`` or any of whose chunks carries another fingerprint is refused
(on a fresh run too: nothing of another sweep is deleted); a fresh run of the
same sweep removes its own chunks first; a chunk that cannot be read
(damaged, truncated) is run again.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from formation.io import scenario_to_toml, write_file_atomic
from formation.scenario import Scenario
from formation.sweep.chunks import read_fingerprint, write_parquet
from formation.sweep.rows import fill_optional
from formation.sweep.spec import Draw, SweepSpec

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["LOCK_NAME", "SweepFolder", "open_sweep", "scenarios_record", "spec_record", "write_json", "write_results"]

#: The lock file of a sweep folder while a sweep writes into it (it holds the pid).
LOCK_NAME = ".sweep.lock"


def spec_record(spec: SweepSpec) -> dict[str, Any]:
    """The record of a random sweep (``kind`` ``random``): the spec, ``D``, ``d`` and its fingerprint.

    ``base_scenario_toml`` is the resolved base scenario (``scenario.toml``'s text), so that a trial can be
    simulated again from the folder alone (:func:`formation.sweep.replay_trial`).
    """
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
        "supervisor_params": _tables_record(spec.base),
        "base_scenario_toml": scenario_to_toml(spec.base),
        "fingerprint": spec.fingerprint(),
    }


def _tables_record(sc: Scenario) -> dict[str, dict[str, Any]]:
    """The base scenario's supervisor parameter tables: of each, the fields not at their defaults."""
    out = {}
    for key, p in sc.supervisor_params:
        base = type(p)().as_dict()
        out[key] = {k: v for k, v in p.as_dict().items() if v != base[k]}
    return out


def scenarios_record(scenarios: Sequence[Scenario], supervisors: Sequence[str]) -> dict[str, Any]:
    """The record of a sweep of scenarios (``kind`` ``scenarios``); ``D`` and ``d`` when all share them.

    ``scenarios_toml`` holds each resolved scenario (``scenario.toml``'s text), so that one can be simulated
    again from the folder alone (:func:`formation.sweep.replay_trial`).
    """
    record: dict[str, Any] = {
        "kind": "scenarios",
        "scenarios": [sc.name for sc in scenarios],
        "sources": [sc.source for sc in scenarios],
        "scenarios_toml": [scenario_to_toml(sc) for sc in scenarios],
        "supervisors": list(supervisors),
        # of the scenarios' values, not of the paths they were given by (``source``)
        "fingerprint": hashlib.sha256(repr(tuple(replace(sc, source="") for sc in scenarios)).encode()).hexdigest(),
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
        **({"levels": [level.record() for level in draw.levels]} if draw.levels else {}),
        **({"obstacles": draw.obstacles.record()} if draw.obstacles is not None else {}),
        **({"around": draw.around} if draw.around != "reference" else {}),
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


@dataclass
class SweepFolder:
    """An open sweep folder (:func:`open_sweep`).

    Attributes
    ----------
    out : Path
    timings : dict
        Chunk seconds kept from the earlier run of the same sweep (resume).
    finished : set of str
        File names of the chunks of this sweep that are there whole (resume); the others run.
    """

    out: Path
    timings: dict[str, float] = field(default_factory=dict)
    finished: set[str] = field(default_factory=set)


def _different(record: dict[str, Any], what: str) -> ValueError:
    kind = "scenario, trials, seed, draw or chunk" if record["kind"] == "random" else "scenarios"
    return ValueError(
        f"{what}: made by a different sweep ({kind} differ); use another output folder, or empty this one"
    )


def _read_manifest(manifest: Path) -> dict[str, Any] | None:
    """The earlier ``sweep.json`` (``None``: there is none). A damaged one is refused: it may not be ours."""
    try:
        text = manifest.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(
            f"{manifest}: cannot read the sweep manifest ({err}); remove it or use another folder"
        ) from None
    try:
        old = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise ValueError(f"{manifest}: not valid JSON ({err}); remove it or use another folder") from None
    if not isinstance(old, dict) or not isinstance(old.get("fingerprint"), str):
        raise ValueError(f"{manifest}: expected the JSON object of a sweep (with a fingerprint); "
                         "remove it or use another folder")
    return old


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    """Hold ``OUT/.sweep.lock`` (an exclusive ``flock``, the pid written inside) for the run.

    The kernel drops the lock when the process ends, however it ends, so a
    lock left by a killed sweep never blocks; the file is removed at the end.
    ``fcntl`` is imported here, not with the module, so that ``import
    formation`` works where it is missing; a sweep there is refused (the
    package declares POSIX).
    """
    try:
        import fcntl
    except ImportError:
        raise ValueError(f"{out}: a sweep locks its folder with fcntl.flock, which this system lacks "
                         "(formation sweeps run on POSIX systems)") from None
    path = out / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            with contextlib.suppress(OSError):
                pid = os.read(fd, 32).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            if err.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            raise ValueError(
                f"{out}: another sweep (pid {pid}) is writing into this folder; "
                "wait for it to end or use another folder"
            ) from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:  # the holder removed it just before we locked: lock the new one
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


@contextlib.contextmanager
def open_sweep(record: dict[str, Any], out: Path, paths: Sequence[Path], resume: bool) -> Iterator[SweepFolder]:
    """Open the sweep folder ``out`` for a run of ``record``: lock it, check it, write ``sweep.json``.

    Parameters
    ----------
    record : dict
        :func:`spec_record` or :func:`scenarios_record`.
    out : Path
        The sweep folder (created if needed).
    paths : sequence of Path
        Every chunk file of the sweep.
    resume : bool
        Keep the finished chunks (and their timings) of an earlier run of the same sweep.

    Yields
    ------
    SweepFolder
        What the run keeps. When the run fails before any chunk was written,
        the ``sweep.json`` it wrote and the folder it created are removed.

    Raises
    ------
    ValueError
        When another sweep is writing into the folder, its ``sweep.json`` is
        damaged or of another sweep, or a chunk in it carries another
        sweep's fingerprint.
    """
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / "sweep.json"
    wrote = False
    try:
        with _lock(out):
            folder = _check(record, out, paths, resume)
            fresh_manifest = not manifest.exists()
            write_json(manifest, {**record, "chunk_seconds": folder.timings})
            wrote = fresh_manifest
            yield folder
    except BaseException:
        if wrote and not any(p.exists() for p in paths):  # nothing done: leave nothing of this run behind
            manifest.unlink(missing_ok=True)
        raise
    finally:
        if created:
            for empty in (out / "chunks", out):
                with contextlib.suppress(OSError):
                    empty.rmdir()  # only if empty


def _check(record: dict[str, Any], out: Path, paths: Sequence[Path], resume: bool) -> SweepFolder:
    """Refuse a folder holding anything of another sweep; keep (resume) or remove (fresh) this sweep's chunks."""
    _remove_partial_files(out)
    folder = SweepFolder(out)
    old = _read_manifest(out / "sweep.json")
    if old is not None and old["fingerprint"] != record["fingerprint"]:
        raise _different(record, str(out / "sweep.json"))
    chunks = out / "chunks"
    found = sorted(chunks.glob("*.parquet")) if chunks.is_dir() else []
    mine = {p.name for p in paths}
    ours: list[Path] = []
    for p in found:
        fp = read_fingerprint(p)
        if fp is None:  # damaged: not finished; run again if it is one of ours
            if p.name in mine:
                p.unlink(missing_ok=True)
            continue
        if fp != record["fingerprint"]:
            raise _different(record, str(p))
        ours.append(p)
    if resume:
        folder.finished = {p.name for p in ours if p.name in mine}
        if old is not None:
            kept = old.get("chunk_seconds", {})
            if isinstance(kept, dict):
                folder.timings = {k: float(v) for k, v in kept.items()
                                  if isinstance(v, int | float) and not isinstance(v, bool)}
    else:
        for p in ours:
            p.unlink(missing_ok=True)
    return folder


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
        What :func:`open_sweep` wrote, without ``chunk_seconds``.
    run : dict
        ``chunk_seconds``, ``executor``, ``workers`` and ``wall_seconds`` of the run.

    Returns
    -------
    pandas.DataFrame
        The rows, one per trial x supervisor, sorted by supervisor and trial.
    """
    import pandas as pd

    df = fill_optional(pd.concat([pd.read_parquet(p, engine="pyarrow") for p in paths], ignore_index=True))
    df = df.drop_duplicates(subset=["supervisor", "trial"], keep="last")
    df = df.sort_values(["supervisor", "trial"], kind="stable").reset_index(drop=True)
    write_parquet(df, out / "results.parquet", record["fingerprint"])
    write_json(out / "sweep.json", {**record, **run})
    return df
