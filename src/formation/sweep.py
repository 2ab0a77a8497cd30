"""Monte Carlo sweeps: many random starts of one scenario under several supervisors.

A :class:`SweepSpec` names a base scenario, the number of trials, a seed, the
supervisors and the annulus in which followers start. :func:`run_sweep` runs
it and returns one row per trial x supervisor::

    import formation as fm
    from formation.sweep import SweepSpec, run_sweep

    spec = SweepSpec(fm.load_scenario("paper"), trials=1000, seed=1,
                     supervisors=("vr-only", "baseline", "proposed"))
    df = run_sweep(spec, "out/sweep", executor="processes", workers=2)

Randomness: ``numpy.random.SeedSequence(seed).spawn(trials)`` gives each trial
its own child; the child's state gives the trial's integer ``seed`` (the
column of the same name) and the trial's generator is
``numpy.random.default_rng(seed)``, from which
:func:`formation.sampling.trial_starts` draws its follower starts. A trial's
draw therefore depends only on ``(spec.seed, trial)``, never on the chunk
size or the executor, and ``trial_starts(base, default_rng(row.seed))``
repeats it.

Trials run in chunks of ``spec.chunk`` (one :func:`formation.sim.simulate_batch`
call per chunk x supervisor). Each finished chunk is written at once, atomically,
to ``OUT/chunks/<supervisor>-<chunk>.parquet``; at the end all chunks are merged
into ``OUT/results.parquet`` (sorted by supervisor, trial). ``resume=True``
skips chunks whose file exists; ``OUT/sweep.json`` records the spec so that a
resume with a different spec is refused.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import tempfile
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formation.metrics import FORMATION_TOL
from formation.sampling import trial_starts
from formation.scenario import Scenario
from formation.sim import simulate_batch
from formation.supervisor import supervisor_names

__all__ = [
    "EXECUTORS",
    "RESULT_COLUMNS",
    "SweepSpec",
    "batch_rows",
    "chunk_path",
    "draw_starts",
    "load_sweep_spec",
    "run_sweep",
    "summarize",
    "trial_seeds",
]

#: Executors of :func:`run_sweep`.
EXECUTORS = ("inprocess", "processes", "dask")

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
    "reached",
    "time_to_formation",
    "switches",
    "formation_error_final_max",
    "path_length",
    "control_effort",
    "events",
    "steps",
)

_SEED_MASK = (1 << 63) - 1  # trial seeds fit a signed 64-bit Parquet column


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Parameters
    ----------
    base : Scenario
        Robots, offsets, gains, reference motion and time grid of every trial;
        only the followers' start poses are drawn.
    trials : int
        Number of random starts.
    seed : int
        Root of ``numpy.random.SeedSequence(seed).spawn(trials)``.
    supervisors : tuple of str
        Registered supervisor names; every trial runs under each.
    radius : (float, float)
        Inner and outer radius [m] of the annulus around the reference's start
        in which followers start (uniform by area, uniform heading, no two
        robots closer than ``2D``).
    chunk : int
        Trials per batched call (and per chunk file).

    Raises
    ------
    ValueError
        On a non-positive ``trials`` or ``chunk``, a negative ``seed``, an
        unknown or repeated supervisor, or a bad annulus.
    """

    base: Scenario
    trials: int
    seed: int
    supervisors: tuple[str, ...] = ("vr-only", "baseline", "proposed")
    radius: tuple[float, float] = (10.0, 40.0)
    chunk: int = 250

    def __post_init__(self) -> None:
        object.__setattr__(self, "supervisors", tuple(self.supervisors))
        object.__setattr__(self, "radius", tuple(float(r) for r in self.radius))
        for key, low in (("trials", 1), ("chunk", 1), ("seed", 0)):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < low:
                what = "a positive" if low else "a non-negative"
                raise ValueError(f"{key}: expected {what} integer, got {x!r}")
            object.__setattr__(self, key, int(x))
        if not self.supervisors:
            raise ValueError("supervisors: expected at least one supervisor name")
        known = supervisor_names()
        for s in self.supervisors:
            if s not in known:
                raise ValueError(f"supervisors: unknown supervisor {s!r}; expected one of {', '.join(known)}")
        if len(set(self.supervisors)) != len(self.supervisors):
            raise ValueError(f"supervisors: names repeat in {list(self.supervisors)}")
        if len(self.radius) != 2:
            raise ValueError(f"radius: expected (min, max), got {self.radius!r}")
        r_in, r_out = self.radius
        if not (math.isfinite(r_in) and math.isfinite(r_out) and 0.0 <= r_in < r_out):
            raise ValueError(f"radius: expected 0 <= min < max (finite), got {self.radius!r}")

    @property
    def chunks(self) -> int:
        """Number of chunks, ``ceil(trials / chunk)``."""
        return -(-self.trials // self.chunk)

    def chunk_trials(self, index: int) -> range:
        """Trial numbers of chunk ``index``."""
        return range(index * self.chunk, min((index + 1) * self.chunk, self.trials))

    def fingerprint(self) -> str:
        """A hash of everything that determines the rows (not of how they are computed)."""
        text = repr((self.base, self.trials, self.seed, self.radius, self.chunk))
        return hashlib.sha256(text.encode()).hexdigest()


def trial_seeds(seed: int, trials: int) -> np.ndarray:
    """Integer seed of each trial, from ``SeedSequence(seed).spawn(trials)``, shape (trials,).

    Each is 63 bits of the trial's child sequence's state; the trial's
    generator is ``numpy.random.default_rng(seed)``.
    """
    children = np.random.SeedSequence(seed).spawn(trials)
    return np.array(
        [int(c.generate_state(1, np.uint64)[0]) & _SEED_MASK for c in children], dtype=np.int64
    )


def draw_starts(spec: SweepSpec, trials: Iterable[int] | None = None) -> np.ndarray:
    """Follower start poses of the given trials (all by default), shape (T, N - 1, 3).

    Trial ``k`` uses only its own generator, so any subset gives the same
    poses for the same trial.
    """
    seeds = trial_seeds(spec.seed, spec.trials)
    idx = range(spec.trials) if trials is None else trials
    n = len(spec.base.followers)
    out = [trial_starts(spec.base, np.random.default_rng(int(seeds[k])), radius=spec.radius) for k in idx]
    return np.stack(out) if out else np.empty((0, n, 3))


def batch_rows(br, *, scenario: str, trials: Iterable[int], seeds: Iterable[int]):
    """The rows of a :class:`formation.sim.BatchResult`: one per scenario of the batch.

    Parameters
    ----------
    br : BatchResult
    scenario : str
        Value of the ``scenario`` column.
    trials, seeds : iterable of int
        Trial number and seed of each scenario of the batch.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`RESULT_COLUMNS`, then ``x1, y1, theta1, ...`` (the
        followers' start poses). ``min_distance`` is the smallest
        control-point distance over all pairs and steps, ``min_distance_pair``
        its pair (``"F1-F2"``); ``contact`` means it fell below ``2D``;
        ``reached`` that every follower ends within 0.5 m of its place;
        ``time_to_formation`` is the latest follower's (NaN if not reached);
        ``switches`` the switches of all robots; ``path_length`` and
        ``control_effort`` are sums over the followers.
    """
    import pandas as pd

    plant, tally = br.plant, br.tally
    B, N, names = plant.B, plant.N, plant.names
    iu, ju = np.triu_indices(N, 1)
    pair_d = tally.min_distance[:, iu, ju]  # (B, P)
    best = np.argmin(pair_d, axis=1)
    min_d = pair_d[np.arange(B), best]
    pair_names = np.array([f"{names[i]}-{names[j]}" for i, j in zip(iu, ju, strict=True)], dtype=object)
    reached = np.all(tally.final_error[:, 1:] < FORMATION_TOL, axis=1)
    ttf = tally.time_to_formation(plant.dt)[:, 1:]
    latest = np.full(B, np.nan)
    if N > 1:
        latest[reached] = np.max(ttf[reached], axis=1)
    events = np.bincount(np.asarray(br.events.batch, dtype=np.int64), minlength=B)[:B]
    cols: dict[str, Any] = {
        "scenario": np.full(B, scenario, dtype=object),
        "trial": np.fromiter(trials, dtype=np.int64, count=B),
        "seed": np.fromiter(seeds, dtype=np.int64, count=B),
        "supervisor": np.full(B, br.supervisor, dtype=object),
        "contact": min_d < 2.0 * plant.D,
        "min_distance": min_d,
        "min_distance_pair": pair_names[best],
        "reached": reached,
        "time_to_formation": latest,
        "switches": tally.switches.sum(axis=1).astype(np.int64),
        "formation_error_final_max": tally.final_error[:, 1:].max(axis=1, initial=0.0),
        "path_length": tally.path_length[:, 1:].sum(axis=1),
        "control_effort": tally.effort[:, 1:].sum(axis=1),
        "events": events.astype(np.int64),
        "steps": np.full(B, plant.steps, dtype=np.int64),
    }
    for k in range(1, N):
        cols[f"x{k}"] = plant.q0[:, k, 0]
        cols[f"y{k}"] = plant.q0[:, k, 1]
        cols[f"theta{k}"] = plant.q0[:, k, 2]
    return pd.DataFrame(cols)


def chunk_path(out: str | os.PathLike, supervisor: str, index: int) -> Path:
    """``OUT/chunks/<supervisor>-<index>.parquet`` (index zero-padded to 5 digits)."""
    return Path(out) / "chunks" / f"{supervisor}-{index:05d}.parquet"


def _write_parquet(df, path: Path) -> None:
    """Write ``df`` to ``path`` atomically: a temporary file in the same folder, then ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".parquet.tmp", dir=path.parent)
    os.close(fd)
    try:
        df.to_parquet(tmp, engine="pyarrow", index=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _run_chunk(
    base: Scenario, supervisor: str, trials: list[int], seeds: list[int], starts: np.ndarray, path: str
) -> tuple[str, int]:
    """Simulate one chunk under one supervisor and write its rows (runs in a worker)."""
    from dataclasses import replace

    plant = base.to_plant().repeat(len(trials))
    q0 = plant.q0.copy()
    q0[:, 1:] = starts
    br = simulate_batch(replace(plant, q0=q0), supervisor)
    df = batch_rows(br, scenario=base.name, trials=trials, seeds=seeds)
    _write_parquet(df, Path(path))
    return path, len(trials)


def _run_on_dask(todo: list[tuple], workers: int | None, scheduler: str | None):
    """Run chunk tasks on a Dask cluster; yield each finished chunk's trial count."""
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("executor 'dask' needs dask.distributed: pip install 'formation[sweep]'") from exc
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
            host="127.0.0.1", dashboard_address=None,
        )
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = [client.submit(_run_chunk, *task, retries=3, pure=False) for task in todo]
        for fut in dask_completed(futures):
            _, n = fut.result()
            yield n
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _check_manifest(spec: SweepSpec, out: Path, resume: bool) -> None:
    """Write ``OUT/sweep.json``; on resume, refuse a folder made by a different spec."""
    manifest = out / "sweep.json"
    record = {
        "scenario": spec.base.name,
        "trials": spec.trials,
        "seed": spec.seed,
        "supervisors": list(spec.supervisors),
        "radius": list(spec.radius),
        "chunk": spec.chunk,
        "fingerprint": spec.fingerprint(),
    }
    if resume and manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("fingerprint") != record["fingerprint"]:
            raise ValueError(
                f"{manifest}: made by a different sweep (scenario, trials, seed, radius or chunk differ); "
                "use another folder or resume=False"
            )
    out.mkdir(parents=True, exist_ok=True)
    tmp = manifest.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, manifest)


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike,
    *,
    executor: str = "inprocess",
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
):
    """Run a sweep; write its chunks and ``results.parquet`` into ``out``; return the rows.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        Output folder: ``chunks/``, ``results.parquet``, ``sweep.json``.
    executor : {"inprocess", "processes"}
        Run the chunks one after the other here, or in a
        :class:`concurrent.futures.ProcessPoolExecutor`.
    workers : int, optional
        Worker processes for ``"processes"``, or of the local Dask cluster
        (default: the number of CPUs).
    resume : bool
        Skip the chunks whose file exists (from an interrupted run of the same spec).
    progress : callable, optional
        Called as ``progress(done, total)`` (trial x supervisor runs) after
        each finished chunk, and once at the start.
    scheduler : str, optional
        ``executor="dask"`` only: the address of an existing Dask cluster
        (``tcp://HOST:PORT``); without it a ``LocalCluster`` is started on
        loopback for the sweep. Workers write the chunk files themselves, so
        ``out`` must be on a file system they share. A chunk whose worker dies
        is run again elsewhere (Dask's retries); its file is written
        atomically, so no chunk is lost or doubled.

    Returns
    -------
    pandas.DataFrame
        The rows of ``results.parquet`` (see :func:`batch_rows`), sorted by
        supervisor and trial.

    Raises
    ------
    ValueError
        On an unknown executor, a bad ``workers``, or resuming into a folder
        of a different spec.
    ImportError
        When pyarrow is not installed (the ``sweep`` extra).
    """
    import pandas as pd

    try:
        import pyarrow  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("formation.sweep writes Parquet and needs pyarrow: pip install 'formation[sweep]'") from exc
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    out = Path(out)
    _check_manifest(spec, out, resume)
    seeds = trial_seeds(spec.seed, spec.trials)
    total = spec.trials * len(spec.supervisors)
    paths = []
    todo = []
    done = 0
    starts: dict[int, np.ndarray] = {}
    for sup in spec.supervisors:
        for c in range(spec.chunks):
            path = chunk_path(out, sup, c)
            paths.append(path)
            idx = spec.chunk_trials(c)
            if resume and path.exists():
                done += len(idx)
                continue
            if c not in starts:
                starts[c] = draw_starts(spec, idx)
            todo.append((spec.base, sup, list(idx), seeds[idx.start:idx.stop].tolist(), starts[c], str(path)))
    if progress is not None:
        progress(done, total)
    if executor == "inprocess" or not todo:
        for task in todo:
            _, n = _run_chunk(*task)
            done += n
            if progress is not None:
                progress(done, total)
    elif executor == "processes":
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_run_chunk, *task) for task in todo]
            for fut in as_completed(futures):
                _, n = fut.result()
                done += n
                if progress is not None:
                    progress(done, total)
    else:
        for n in _run_on_dask(todo, workers, scheduler):
            done += n
            if progress is not None:
                progress(done, total)
    df = pd.concat([pd.read_parquet(p, engine="pyarrow") for p in paths], ignore_index=True)
    df = df.drop_duplicates(subset=["supervisor", "trial"], keep="last")
    df = df.sort_values(["supervisor", "trial"], kind="stable").reset_index(drop=True)
    _write_parquet(df, out / "results.parquet")
    return df


_SPEC_KEYS = ("scenario", "trials", "seed", "supervisors", "radius", "chunk", "duration", "dt")


def load_sweep_spec(path: str | os.PathLike) -> SweepSpec:
    """Read a sweep spec file (TOML; format in ``docs/sweeps.md``).

    ``scenario`` is a built-in name or a scenario file, relative to the spec's
    folder; ``duration`` and ``dt`` optionally override the scenario's.

    Raises
    ------
    formation.ScenarioError
        One line naming the file, the key and what was expected.
    """
    import tomllib

    from formation.scenario import ScenarioError, _Reader, load_scenario

    source = str(path)
    p = Path(path)
    if not p.is_file():
        what = "is a directory, expected a sweep spec (.toml)" if p.is_dir() else "file not found"
        raise ScenarioError(source, "", what)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(source, "", "not a text file (expected UTF-8 TOML)") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(source, "", f"TOML syntax error: {err}") from None
    rd = _Reader(source)
    top = rd.table(data, "", _SPEC_KEYS)
    for key in ("scenario", "trials", "seed"):
        if key not in top:
            raise rd.fail(key, "missing required key")
    name = rd.string(top["scenario"], "scenario")
    local = p.parent / name
    base = load_scenario(local if local.is_file() else name)
    overrides = {k: rd.number(top[k], k) for k in ("duration", "dt") if k in top}
    if overrides:
        base = base.with_options(**overrides)
    kw: dict[str, Any] = {"trials": rd.integer(top["trials"], "trials"), "seed": rd.integer(top["seed"], "seed")}
    if "chunk" in top:
        kw["chunk"] = rd.integer(top["chunk"], "chunk")
    if "radius" in top:
        kw["radius"] = rd.vector(top["radius"], "radius", 2, "an annulus [min, max]")
    if "supervisors" in top:
        sups = top["supervisors"]
        if not isinstance(sups, list):
            raise rd.fail("supervisors", "expected a list of supervisor names")
        kw["supervisors"] = tuple(rd.string(s, f"supervisors[{i}]") for i, s in enumerate(sups))
    try:
        return SweepSpec(base, **kw)
    except ValueError as err:
        key, _, msg = str(err).partition(": ")
        raise ScenarioError(source, key, msg) from None


def summarize(df) -> list[str]:
    """One line per supervisor: contact rate, reach rate, median time to formation, mean switches."""
    lines = []
    for sup, g in df.groupby("supervisor", sort=False):
        ttf = g.loc[g["reached"], "time_to_formation"]
        med = f"{ttf.median():.2f} s" if len(ttf) else "-"
        lines.append(
            f"{sup:10s} contact {g['contact'].mean():.3f}  reached {g['reached'].mean():.3f}  "
            f"median time to formation {med}  mean switches {g['switches'].mean():.2f}  ({len(g)} trials)"
        )
    return lines
