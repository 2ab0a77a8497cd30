"""Monte Carlo sweeps: many random trials of one scenario, or many scenarios, under several supervisors.

A :class:`SweepSpec` names a base scenario, the number of trials, a seed, the
supervisors and a :class:`Draw`: what is drawn per trial (follower starts in
an annulus around the reference, headings, offsets from a list, gains).
:func:`run_sweep` runs it and returns one row per trial x supervisor;
:func:`run_scenarios` runs given scenarios as they are::

    import formation as fm
    from formation.sweep import Draw, SweepSpec, run_sweep

    spec = SweepSpec(fm.load_scenario("paper"), trials=1000, seed=1,
                     supervisors=("vr-only", "baseline", "proposed"), draw=Draw(radius=(10.0, 40.0)))
    df = run_sweep(spec, "out/sweep", executor="processes", workers=2)

Randomness: ``numpy.random.SeedSequence(seed).spawn(trials)`` gives each trial
its own child; the child's state gives the trial's integer ``seed`` (the
column of the same name) and the trial's generator is
``numpy.random.default_rng(seed)``, from which :func:`draw_trial` draws, in
order, the follower starts (:func:`formation.sampling.trial_starts`), the
offset set and the gains. A trial's draw therefore depends only on
``(spec.seed, trial)``, never on the chunk size or the executor, and
``draw_trial(base, spec.draw, default_rng(row.seed))`` repeats it.

Trials run in chunks of ``spec.chunk`` (one :func:`formation.sim.simulate_batch`
call per chunk x supervisor). Each finished chunk is written at once, atomically,
to ``OUT/chunks/<supervisor>-<chunk>.parquet``; at the end all chunks are merged
into ``OUT/results.parquet`` (sorted by supervisor, trial). ``resume=True``
skips chunks whose file exists; ``OUT/sweep.json`` records the spec (so that a
resume with a different spec is refused) and how long each chunk took.
:mod:`formation.report` turns the folder into a report.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from formation.io import write_file_atomic
from formation.metrics import FORMATION_TOL
from formation.params import Gains
from formation.plant import Plant
from formation.sampling import trial_starts
from formation.scenario import Scenario, ScenarioError
from formation.sim import SimulationError, simulate_batch
from formation.supervisor import supervisor_names

__all__ = [
    "EXECUTORS",
    "RESULT_COLUMNS",
    "Draw",
    "SweepSpec",
    "TrialDraw",
    "apply_draws",
    "batch_rows",
    "chunk_path",
    "completed",
    "draw_starts",
    "draw_trial",
    "draw_trials",
    "is_sweep_spec",
    "load_sweep_spec",
    "run_scenarios",
    "run_sweep",
    "scenario_paths",
    "simulate_rows",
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
    "error",
)

_SEED_MASK = (1 << 63) - 1  # trial seeds fit a signed 64-bit Parquet column


@dataclass(frozen=True)
class Draw:
    """What is drawn per trial of a sweep (``[draw]`` of a sweep spec).

    Parameters
    ----------
    radius : (float, float)
        Inner and outer radius [m] of the annulus around the reference's start
        in which each follower starts (uniform by area; no two robots closer
        than ``2D``, else the whole draw is repeated).
    heading : (float, float)
        Range [rad] of the followers' start headings, relative to the
        reference's start heading (uniform). Default: all headings.
    offsets : tuple of offset sets
        Each set holds one ``(r, l)`` per follower (priority order); each
        trial takes one set, uniformly at random. Empty (default): the base
        scenario's offsets.
    vr, ll : (float, float), optional
        Ranges of the gains: each component of ``gains.vr`` (``kx, ky``),
        respectively ``gains.ll`` (``a1, a2``), is drawn uniformly in
        ``[min, max]``, independently. ``None`` (default): the base's gains.

    Raises
    ------
    ValueError
        On a bad range (``min > max``, not finite, a negative radius or a
        non-positive gain), or an offset set that is not a list of pairs.
    """

    radius: tuple[float, float] = (10.0, 40.0)
    heading: tuple[float, float] = (-math.pi, math.pi)
    offsets: tuple[tuple[tuple[float, float], ...], ...] = ()
    vr: tuple[float, float] | None = None
    ll: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        def pair(key: str, x: Any) -> tuple[float, float]:
            try:
                lo, hi = (float(v) for v in x)
            except (TypeError, ValueError):
                raise ValueError(f"{key}: expected a range (min, max), got {x!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"{key}: expected finite min <= max, got {x!r}")
            return lo, hi

        r_in, r_out = pair("radius", self.radius)
        if not (0.0 <= r_in < r_out):
            raise ValueError(f"radius: expected 0 <= min < max (finite), got {self.radius!r}")
        object.__setattr__(self, "radius", (r_in, r_out))
        object.__setattr__(self, "heading", pair("heading", self.heading))
        for key in ("vr", "ll"):
            x = getattr(self, key)
            if x is not None:
                lo, hi = pair(key, x)
                if lo <= 0:
                    raise ValueError(f"{key}: expected gains > 0, got {x!r}")
                object.__setattr__(self, key, (lo, hi))
        sets = []
        for k, group in enumerate(self.offsets):
            try:
                sets.append(tuple((float(r), float(l)) for r, l in group))
            except (TypeError, ValueError):
                raise ValueError(f"offsets[{k}]: expected a list of [r, l] pairs, got {group!r}") from None
            if not sets[-1]:
                raise ValueError(f"offsets[{k}]: expected a list of [r, l] pairs, got an empty list")
        object.__setattr__(self, "offsets", tuple(sets))


@dataclass(frozen=True)
class TrialDraw:
    """One trial's draw: follower start poses, offsets and gains.

    Attributes
    ----------
    starts : array (N - 1, 3)
        Follower start poses, priority order.
    offsets : array (N - 1, 2)
        Follower ``(r, l)``.
    k_vr, k_ll : array (2,)
        Gains.
    """

    starts: np.ndarray
    offsets: np.ndarray
    k_vr: np.ndarray
    k_ll: np.ndarray


def draw_trial(base: Scenario, draw: Draw, rng: np.random.Generator) -> TrialDraw:
    """Draw one trial from its own generator.

    In this order: the starts (:func:`formation.sampling.trial_starts`), then,
    only if they are drawn, the offset set (``rng.integers``), the VR gains
    and the l-l gains (``rng.uniform``, two each). A spec that draws only
    starts therefore gives the same starts as one that draws more.
    """
    starts = trial_starts(base, rng, radius=draw.radius, heading=draw.heading)
    offsets = np.array([f.offset for f in base.followers], dtype=float)
    if draw.offsets:
        offsets = np.array(draw.offsets[int(rng.integers(len(draw.offsets)))], dtype=float)
    k_vr = np.array(base.gains.vr, dtype=float)
    if draw.vr is not None:
        k_vr = rng.uniform(draw.vr[0], draw.vr[1], size=2)
    k_ll = np.array(base.gains.ll, dtype=float)
    if draw.ll is not None:
        k_ll = rng.uniform(draw.ll[0], draw.ll[1], size=2)
    return TrialDraw(starts, offsets, k_vr, k_ll)


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Parameters
    ----------
    base : Scenario
        Robots, reference motion, time grid and everything :class:`Draw` does
        not draw.
    trials : int
        Number of random trials.
    seed : int
        Root of ``numpy.random.SeedSequence(seed).spawn(trials)``.
    supervisors : tuple of str
        Registered supervisor names; every trial runs under each.
    draw : Draw
        What is drawn per trial (default: follower starts in the annulus
        10-40 m, any heading).
    chunk : int
        Trials per batched call (and per chunk file).

    Raises
    ------
    ValueError
        On a non-positive ``trials`` or ``chunk``, a negative ``seed``, an
        unknown or repeated supervisor, offset sets that do not fit the base
        scenario's followers or break its rules (``l > 0``), or gain ranges
        too large for its ``dt``.
    """

    base: Scenario
    trials: int
    seed: int
    supervisors: tuple[str, ...] = ("vr-only", "baseline", "proposed")
    draw: Draw = Draw()
    chunk: int = 250

    def __post_init__(self) -> None:
        object.__setattr__(self, "supervisors", tuple(self.supervisors))
        for key, low in (("trials", 1), ("chunk", 1), ("seed", 0)):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < low:
                what = "a positive" if low else "a non-negative"
                raise ValueError(f"{key}: expected {what} integer, got {x!r}")
            object.__setattr__(self, key, int(x))
        _check_supervisors(self.supervisors)
        n = len(self.base.followers)
        for k, group in enumerate(self.draw.offsets):
            if len(group) != n:
                raise ValueError(
                    f"draw.offsets[{k}]: expected {n} [r, l] pairs (one per follower of {self.base.name!r}), "
                    f"got {len(group)}"
                )
            followers = tuple(replace(f, offset=o) for f, o in zip(self.base.followers, group, strict=True))
            try:
                replace(self.base, followers=followers)
            except ScenarioError as err:
                raise ValueError(f"draw.offsets[{k}]: {err.message}") from None
        for key in ("vr", "ll"):
            rng_ = getattr(self.draw, key)
            if rng_ is not None and rng_[1] * self.base.sim.dt >= 2:
                raise ValueError(
                    f"draw.{key}: expected max gain x dt < 2 (the loop diverges otherwise), "
                    f"got {rng_[1]:g} x {self.base.sim.dt:g}"
                )

    @property
    def chunks(self) -> int:
        """Number of chunks, ``ceil(trials / chunk)``."""
        return -(-self.trials // self.chunk)

    def chunk_trials(self, index: int) -> range:
        """Trial numbers of chunk ``index``."""
        return range(index * self.chunk, min((index + 1) * self.chunk, self.trials))

    def fingerprint(self) -> str:
        """A hash of everything that determines the rows (not of how they are computed)."""
        text = repr((self.base, self.trials, self.seed, self.draw, self.chunk))
        return hashlib.sha256(text.encode()).hexdigest()


def _check_supervisors(names: tuple[str, ...]) -> None:
    if not names:
        raise ValueError("supervisors: expected at least one supervisor name")
    known = supervisor_names()
    for s in names:
        if s not in known:
            raise ValueError(f"supervisors: unknown supervisor {s!r}; expected one of {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"supervisors: names repeat in {list(names)}")


def trial_seeds(seed: int, trials: int) -> np.ndarray:
    """Integer seed of each trial, from ``SeedSequence(seed).spawn(trials)``, shape (trials,).

    Each is 63 bits of the trial's child sequence's state; the trial's
    generator is ``numpy.random.default_rng(seed)``.
    """
    children = np.random.SeedSequence(seed).spawn(trials)
    return np.array(
        [int(c.generate_state(1, np.uint64)[0]) & _SEED_MASK for c in children], dtype=np.int64
    )


def draw_trials(spec: SweepSpec, trials: Iterable[int] | None = None) -> list[TrialDraw]:
    """The draws of the given trials (all by default), each from its own generator.

    Trial ``k`` uses only ``numpy.random.default_rng(trial_seeds(...)[k])``,
    so any subset gives the same draw for the same trial.
    """
    seeds = trial_seeds(spec.seed, spec.trials)
    idx = range(spec.trials) if trials is None else trials
    return [draw_trial(spec.base, spec.draw, np.random.default_rng(int(seeds[k]))) for k in idx]


def draw_starts(spec: SweepSpec, trials: Iterable[int] | None = None) -> np.ndarray:
    """Follower start poses of the given trials (all by default), shape (T, N - 1, 3)."""
    out = [d.starts for d in draw_trials(spec, trials)]
    return np.stack(out) if out else np.empty((0, len(spec.base.followers), 3))


def apply_draws(plant: Plant, draws: list[TrialDraw]) -> Plant:
    """A batch of ``len(draws)`` copies of a one-scenario ``plant`` with the draws put in."""
    batch = plant.repeat(len(draws))
    q0, offset = batch.q0.copy(), batch.offset.copy()
    q0[:, 1:] = np.stack([d.starts for d in draws])
    offset[:, 1:] = np.stack([d.offsets for d in draws])
    k_vr = np.stack([d.k_vr for d in draws])
    k_ll = np.stack([d.k_ll for d in draws])
    return replace(batch, q0=q0, offset=offset, k_vr=k_vr, k_ll=k_ll)


def batch_rows(br, *, scenario: str | Iterable[str], trials: Iterable[int], seeds: Iterable[int]):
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
        pairs and steps, ``min_distance_pair`` its pair (``"F1-F2"``);
        ``contact`` means it fell below ``2D``; ``reached`` that every
        follower ends within 0.5 m of its place; ``time_to_formation`` is the
        latest follower's (NaN if not reached); ``switches`` the switches of
        all robots; ``path_length`` and ``control_effort`` are sums over the
        followers.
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
    if isinstance(scenario, str):
        scen = np.full(B, scenario, dtype=object)
    else:
        scen = np.array(list(scenario), dtype=object)
    cols: dict[str, Any] = {
        "scenario": scen,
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
        "error": np.full(B, "", dtype=object),
    }
    cols.update(_draw_columns(plant))
    return pd.DataFrame(cols)


def _draw_columns(plant: Plant) -> dict[str, np.ndarray]:
    """Start poses ``x0, y0, theta0, x1, ...``, offsets ``r1, l1, ...`` and gains ``kx, ky, a1, a2`` of a batch."""
    cols: dict[str, np.ndarray] = {}
    for k in range(plant.N):
        cols[f"x{k}"] = plant.q0[:, k, 0]
        cols[f"y{k}"] = plant.q0[:, k, 1]
        cols[f"theta{k}"] = plant.q0[:, k, 2]
    for k in range(1, plant.N):
        cols[f"r{k}"] = plant.offset[:, k, 0]
        cols[f"l{k}"] = plant.offset[:, k, 1]
    cols["kx"], cols["ky"] = plant.k_vr[:, 0], plant.k_vr[:, 1]
    cols["a1"], cols["a2"] = plant.k_ll[:, 0], plant.k_ll[:, 1]
    return cols


def chunk_path(out: str | os.PathLike, supervisor: str, index: int) -> Path:
    """``OUT/chunks/<supervisor>-<index>.parquet`` (index zero-padded to 5 digits)."""
    return Path(out) / "chunks" / f"{supervisor}-{index:05d}.parquet"


def _write_parquet(df, path: Path) -> None:
    """Write ``df`` to ``path`` atomically (a temporary file in the same folder, then ``os.replace``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_file_atomic(path, lambda tmp: df.to_parquet(tmp, engine="pyarrow", index=False))


#: What a failed trial's row holds in place of each metric (every other metric column is NaN).
_NO_METRIC: dict[str, Any] = {"contact": False, "reached": False, "min_distance_pair": "", "switches": 0, "events": 0}


def _failed_rows(plant: Plant, supervisor: str, scenario: str, trials: list[int], seeds: list[int],
                 errors: list[str]):
    """Rows of trials whose simulation failed: the draw, the message in ``error``, no metrics (NaN, 0, False)."""
    import pandas as pd

    B = plant.B
    given: dict[str, Any] = {
        "scenario": np.full(B, scenario, dtype=object),
        "trial": np.asarray(trials, dtype=np.int64),
        "seed": np.asarray(seeds, dtype=np.int64),
        "supervisor": np.full(B, supervisor, dtype=object),
        "steps": np.full(B, plant.steps, dtype=np.int64),
        "error": np.asarray(errors, dtype=object),
    }
    cols = {
        c: given.get(c, np.full(B, _NO_METRIC.get(c, np.nan), dtype=object if c == "min_distance_pair" else None))
        for c in RESULT_COLUMNS
    }
    cols.update(_draw_columns(plant))
    return pd.DataFrame(cols)


def simulate_rows(plant: Plant, supervisor: str, *, scenario: str, trials: list[int], seeds: list[int]):
    """Rows of a batch (see :func:`batch_rows`); a trial whose simulation fails gets a row with its ``error``.

    :func:`formation.sim.simulate_batch` stops the whole batch at the first
    non-finite state or input; here that trial is set aside (its row keeps
    the draw and the message, with no metrics) and the rest of the batch is
    simulated again, so one bad trial never costs a sweep its other rows.
    """
    import pandas as pd

    keep = list(range(plant.B))
    failed: list[tuple[int, str]] = []
    parts = []
    while keep:
        try:
            br = simulate_batch(plant.take(np.asarray(keep)), supervisor)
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
        parts.append(_failed_rows(plant.take(np.asarray(idx)), supervisor, scenario, [trials[k] for k in idx],
                                  [seeds[k] for k in idx], [m for _, m in failed]))
    df = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    return df.sort_values("trial", kind="stable").reset_index(drop=True)


def _run_chunk(
    base: Scenario, supervisor: str, trials: list[int], seeds: list[int], draws: list[TrialDraw] | None, path: str
) -> tuple[str, int, float]:
    """Simulate one chunk under one supervisor and write its rows (runs in a worker).

    ``draws=None`` runs ``base`` itself (one row). Returns the chunk file,
    its number of rows and the seconds it took.
    """
    t0 = time.perf_counter()
    plant = base.to_plant()
    if draws is not None:
        plant = apply_draws(plant, draws)
    df = simulate_rows(plant, supervisor, scenario=base.name, trials=trials, seeds=seeds)
    _write_parquet(df, Path(path))
    return path, len(trials), time.perf_counter() - t0


def _run_on_dask(todo: list[tuple], workers: int | None, scheduler: str | None):
    """Run chunk tasks on a Dask cluster; yield each finished chunk's result."""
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
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write_json(path: Path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_file_atomic(path, lambda tmp: Path(tmp).write_text(json.dumps(record, indent=2) + "\n"))


def _open_manifest(record: dict, out: Path, resume: bool) -> dict[str, float]:
    """Write ``OUT/sweep.json``; on resume, refuse a folder made by a different sweep.

    Returns the chunk timings kept from the earlier run when resuming.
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
    _write_json(manifest, {**record, "chunk_seconds": kept})
    return kept


def _execute(
    todo: list[tuple],
    paths: list[Path],
    out: Path,
    record: dict,
    timings: dict[str, float],
    *,
    executor: str,
    workers: int | None,
    scheduler: str | None,
    progress: Callable[[int, int], None] | None,
    done: int,
    total: int,
):
    """Run the chunk tasks, merge every chunk into ``results.parquet``, record timings; return the rows."""
    import pandas as pd

    if progress is not None:
        progress(done, total)

    def finished(result: tuple[str, int, float]) -> None:
        nonlocal done
        path, n, seconds = result
        timings[Path(path).stem] = round(seconds, 4)
        done += n
        if progress is not None:
            progress(done, total)

    t0 = time.perf_counter()
    if executor == "inprocess" or not todo:
        for task in todo:
            finished(_run_chunk(*task))
    elif executor == "processes":
        pool = ProcessPoolExecutor(max_workers=workers)
        try:
            futures = [pool.submit(_run_chunk, *task) for task in todo]
            for fut in as_completed(futures):
                finished(fut.result())
        except BaseException:  # interrupted, or a chunk failed: stop at once, keep the finished chunks
            _stop_pool(pool)
            raise
        pool.shutdown()
    else:
        for result in _run_on_dask(todo, workers, scheduler):
            finished(result)
    wall = time.perf_counter() - t0
    df = pd.concat([pd.read_parquet(p, engine="pyarrow") for p in paths], ignore_index=True)
    df = df.drop_duplicates(subset=["supervisor", "trial"], keep="last")
    df = df.sort_values(["supervisor", "trial"], kind="stable").reset_index(drop=True)
    _write_parquet(df, out / "results.parquet")
    _write_json(
        out / "sweep.json",
        {**record, "chunk_seconds": dict(sorted(timings.items())), "executor": executor,
         "workers": workers, "wall_seconds": round(wall, 3)},
    )
    return df


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued chunks and end the running ones (their files are never half-written)."""
    procs = list(getattr(pool, "_processes", {}).values())  # no public way before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def _remove_partial_files(out: Path) -> None:
    """Temporary files of chunks whose worker was killed while writing."""
    chunks = out / "chunks"
    if chunks.is_dir():
        for tmp in chunks.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)


def _check_run_options(executor: str, workers: int | None) -> None:
    try:
        import pyarrow  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("formation.sweep writes Parquet and needs pyarrow: pip install 'formation[sweep]'") from exc
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {', '.join(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")


def _draw_record(draw: Draw) -> dict[str, Any]:
    return {
        "radius": list(draw.radius),
        "heading": list(draw.heading),
        "offsets": [[list(o) for o in group] for group in draw.offsets],
        "vr": None if draw.vr is None else list(draw.vr),
        "ll": None if draw.ll is None else list(draw.ll),
    }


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
    executor : {"inprocess", "processes", "dask"}
        Run the chunks one after the other here, in a
        :class:`concurrent.futures.ProcessPoolExecutor`, or on Dask distributed.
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
        supervisor and trial. ``sweep.json`` records the spec, the seconds
        each chunk took (``chunk_seconds``, keyed ``<supervisor>-<chunk>``)
        and the wall time of the run.

    Raises
    ------
    ValueError
        On an unknown executor, a bad ``workers``, or resuming into a folder
        of a different spec.
    ImportError
        When pyarrow is not installed (the ``sweep`` extra).
    """
    _check_run_options(executor, workers)
    out = Path(out)
    record = {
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
    timings = _open_manifest(record, out, resume)
    seeds = trial_seeds(spec.seed, spec.trials)
    total = spec.trials * len(spec.supervisors)
    paths, todo, done = [], [], 0
    draws: dict[int, list[TrialDraw]] = {}
    for sup in spec.supervisors:
        for c in range(spec.chunks):
            path = chunk_path(out, sup, c)
            paths.append(path)
            idx = spec.chunk_trials(c)
            if resume and path.exists():
                done += len(idx)
                continue
            if c not in draws:
                draws[c] = draw_trials(spec, idx)
            todo.append((spec.base, sup, list(idx), seeds[idx.start:idx.stop].tolist(), draws[c], str(path)))
    return _execute(
        todo, paths, out, record, timings, executor=executor, workers=workers, scheduler=scheduler,
        progress=progress, done=done, total=total,
    )


def run_scenarios(
    scenarios: Iterable[Scenario],
    supervisors: Iterable[str],
    out: str | os.PathLike,
    *,
    executor: str = "inprocess",
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
):
    """Run each scenario as it is under every supervisor; rows as :func:`run_sweep`'s.

    ``trial`` is the scenario's place in ``scenarios`` and ``seed`` is 0; the
    chunk of scenario ``k`` under ``s`` is ``OUT/chunks/<s>-<k>.parquet``.
    Options and files as :func:`run_sweep`.
    """
    _check_run_options(executor, workers)
    scenarios = tuple(scenarios)
    supervisors = tuple(supervisors)
    if not scenarios:
        raise ValueError("scenarios: expected at least one scenario")
    _check_supervisors(supervisors)
    out = Path(out)
    record = {
        "kind": "scenarios",
        "scenarios": [sc.name for sc in scenarios],
        "sources": [sc.source for sc in scenarios],
        "supervisors": list(supervisors),
        "fingerprint": hashlib.sha256(repr(scenarios).encode()).hexdigest(),
    }
    robots = {(sc.robot.D, sc.robot.d) for sc in scenarios}
    if len(robots) == 1:
        record["D"], record["d"] = robots.pop()
    timings = _open_manifest(record, out, resume)
    paths, todo, done = [], [], 0
    for sup in supervisors:
        for k, sc in enumerate(scenarios):
            path = chunk_path(out, sup, k)
            paths.append(path)
            if resume and path.exists():
                done += 1
                continue
            todo.append((sc.with_options(supervisor=sup), sup, [k], [0], None, str(path)))
    return _execute(
        todo, paths, out, record, timings, executor=executor, workers=workers, scheduler=scheduler,
        progress=progress, done=done, total=len(scenarios) * len(supervisors),
    )


_SPEC_KEYS = ("scenario", "trials", "seed", "supervisors", "chunk", "duration", "dt", "gains", "draw")
_DRAW_KEYS = ("radius", "heading", "offsets", "vr", "ll")


def _read_toml(path: str | os.PathLike) -> dict[str, Any]:
    """The TOML document of ``path``, or one-line :class:`ScenarioError`."""
    import tomllib

    source = str(path)
    p = Path(path)
    if not p.is_file():
        what = "is a directory, expected a sweep spec (.toml)" if p.is_dir() else "file not found"
        raise ScenarioError(source, "", what)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(source, "", "not a text file (expected UTF-8 TOML)") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(source, "", f"TOML syntax error: {err}") from None


def is_sweep_spec(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a TOML file with a top-level key only sweep specs have (``trials``, ``scenario``, ...).

    Scenario files have none of them (their name key is ``name``), so a
    spec with a typo or a missing key is still read, and reported, as a spec.
    """
    try:
        data = _read_toml(path)
    except (ScenarioError, OSError):
        return False
    return any(k in data for k in _SPEC_KEYS if k != "gains")


def _read_draw(rd, data: Any) -> Draw:
    tbl = rd.table(data, "draw", _DRAW_KEYS)
    kw: dict[str, Any] = {}
    for key, what in (("radius", "an annulus [min, max]"), ("heading", "a range [min, max]"),
                      ("vr", "a gain range [min, max]"), ("ll", "a gain range [min, max]")):
        if key in tbl:
            kw[key] = rd.vector(tbl[key], f"draw.{key}", 2, what)
    if "offsets" in tbl:
        sets = tbl["offsets"]
        if not isinstance(sets, list) or not sets:
            raise rd.fail("draw.offsets", "expected a non-empty list of offset sets [[r1, l1], [r2, l2], ...]")
        groups = []
        for k, group in enumerate(sets):
            if not isinstance(group, list) or not group:
                raise rd.fail(f"draw.offsets[{k}]", "expected a list of [r, l] pairs, one per follower")
            groups.append(tuple(rd.vector(o, f"draw.offsets[{k}][{i}]", 2, "clearances [r, l]")
                                for i, o in enumerate(group)))
        kw["offsets"] = tuple(groups)
    try:
        return Draw(**kw)
    except ValueError as err:
        key, _, msg = str(err).partition(": ")
        raise rd.fail(f"draw.{key}", msg) from None


def load_sweep_spec(path: str | os.PathLike) -> SweepSpec:
    """Read a sweep spec file (TOML; format in ``docs/sweeps.md``).

    ``scenario`` is a built-in name or a scenario file, relative to the spec's
    folder; ``duration`` and ``dt`` optionally override the scenario's; the
    optional ``[draw]`` table is a :class:`Draw`.

    Raises
    ------
    formation.ScenarioError
        One line naming the file, the key and what was expected.
    """
    from formation.scenario import _Reader, load_scenario

    source = str(path)
    p = Path(path)
    data = _read_toml(p)
    rd = _Reader(source)
    for key in _DRAW_KEYS:
        if key in data and key not in _SPEC_KEYS:
            raise rd.fail(key, f"unknown key at the top level; it belongs in the [draw] table (draw.{key})")
    top = rd.table(data, "", _SPEC_KEYS)
    for key in ("scenario", "trials", "seed"):
        if key not in top:
            raise rd.fail(key, "missing required key")
    name = rd.string(top["scenario"], "scenario")
    local = p.parent / name
    base = load_scenario(local if local.is_file() else name)
    overrides = {k: rd.number(top[k], k) for k in ("duration", "dt") if k in top}
    try:
        if overrides:
            base = base.with_options(**overrides)
        if "gains" in top:
            base = replace(base, gains=rd.params(top["gains"], "gains", Gains))
    except ScenarioError as err:  # the scenario's own rules (e.g. gain x dt < 2), named as spec keys
        raise ScenarioError(source, err.key.removeprefix("sim."), err.message) from None
    kw: dict[str, Any] = {"trials": rd.integer(top["trials"], "trials"), "seed": rd.integer(top["seed"], "seed")}
    if "chunk" in top:
        kw["chunk"] = rd.integer(top["chunk"], "chunk")
    if "draw" in top:
        kw["draw"] = _read_draw(rd, top["draw"])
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


def scenario_paths(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Scenario files of ``paths``: files as given, folders as their ``*.toml`` (sorted).

    Raises
    ------
    formation.ScenarioError
        On a path that does not exist or a folder without ``.toml`` files.
    """
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in p.glob("*.toml") if q.is_file())
            if not found:
                raise ScenarioError(str(p), "", "folder holds no scenario files (*.toml)")
            out.extend(found)
        else:
            out.append(p)
    return out


def completed(df):
    """The rows whose simulation finished (``error`` empty); failed trials have no metrics."""
    if "error" not in df:
        return df
    return df[df["error"].fillna("") == ""]


def summarize(df) -> list[str]:
    """One line per supervisor: contact rate, reach rate, median time to formation, mean switches.

    Rates are over the completed runs; failed runs (non-finite, see
    :func:`simulate_rows`) are counted apart.
    """
    lines = []
    for sup, g in df.groupby("supervisor", sort=False):
        ok = completed(g)
        failed = len(g) - len(ok)
        ttf = ok.loc[ok["reached"], "time_to_formation"]
        med = f"{ttf.median():.2f} s" if len(ttf) else "-"
        rates = (f"contact {ok['contact'].mean():.3f}  reached {ok['reached'].mean():.3f}  "
                 f"median time to formation {med}  mean switches {ok['switches'].mean():.2f}") if len(ok) else "-"
        more = f", {failed} failed" if failed else ""
        lines.append(f"{sup:10s} {rates}  ({len(g)} trials{more})")
    return lines
