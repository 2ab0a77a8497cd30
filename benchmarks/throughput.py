"""Throughput of the batched engine: robot-steps per wall second.

    python benchmarks/throughput.py [--supervisors proposed ...] [--batches 1 100 10000]
                                    [--steps N] [--quick] [--against OLD_SRC]
                                    [--backend numpy numba]

For each supervisor and batch size ``B`` this times
``formation.sim.simulate_batch(plant, supervisor)`` (``record=False``) on
``B`` random three-robot starts of the paper scenario (library default gains,
``dt = 0.01``; :func:`formation.sampling.random_starts` with ``--seed``) over a
fixed number of steps, and prints ``robot-steps/s = B * N * steps / wall``
(best of ``--repeat``) and the wall time per step. For the largest batch it
also prints a "2 cores" figure: the batch split in two halves simulated
concurrently in two worker processes (:class:`ProcessPoolExecutor`), over the
wall time of both.

The default number of steps depends on ``B`` (3000 at B = 1, 200 at
B = 10,000; a few seconds per cell at the time of writing); ``--steps`` fixes
it for every cell, ``--quick`` divides the defaults by 10.

``--against OLD_SRC`` compares two versions of the library in one run: every
cell is run in a fresh subprocess, once with ``PYTHONPATH=OLD_SRC`` (e.g. a
``git archive`` of an older commit's ``src``) and once with this checkout's
``src``, alternating which goes first, and the ratio new/old is printed.
CPU time is shared on most machines, so quote ratios measured in one run.

``--backend numpy numba`` times every cell with both engines
(``simulate_batch(..., backend=...)``) in the same run and prints them side
by side with the ratio numba/numpy; a supervisor the numba engine does not
run shows ``-``. The kernels are loaded (or compiled) before the timing. In
one process they use every core (``numba.prange`` over the batch); in the
"2 cores" row each worker process runs its half in its own thread (as the
sweep workers do), so that row is the sum over the processes for both
engines. Supervisor names may be wrapped: ``--supervisors proposed+filter``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SUPERVISORS = ("vr-only", "baseline", "proposed", "cbf", "orca")
BATCHES = (1, 100, 10_000)
DT = 0.01
SRC = Path(__file__).resolve().parents[1] / "src"


def default_steps(B: int, quick: bool = False) -> int:
    """Steps per cell: about the same work per cell above B = 100, capped at 3000."""
    steps = max(50, min(3000, round(2_000_000 / B)))
    return max(10, steps // 10) if quick else steps


def make_plant(B: int, steps: int, seed: int):
    """``B`` random three-robot starts of the paper scenario, ``steps`` steps of ``DT``."""
    import formation as fm
    from formation.sampling import random_starts

    base = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains())
    base = base.with_options(dt=DT, duration=steps * DT)
    plant = random_starts(base, B, np.random.default_rng(seed))
    assert plant.steps == steps, (plant.steps, steps)
    return plant


def timed_run(plant, supervisor: str, backend: str = "numpy") -> float:
    """Wall time [s] of one ``simulate_batch`` call (``record=False``)."""
    from formation.sim import simulate_batch

    t0 = time.perf_counter()
    simulate_batch(plant, supervisor, backend=backend)
    return time.perf_counter() - t0


def _warm(supervisor: str, backend: str = "numpy") -> float:
    """Import the library and run a few steps (a worker's first task; loads the numba kernels, both of them)."""
    return sum(timed_run(make_plant(B, 5, 0), supervisor, backend) for B in (1, 4))


def runs_on(supervisor: str, backend: str) -> bool:
    """Whether ``backend`` runs ``supervisor`` on the benchmark's plants."""
    from formation.sim import BackendError, resolve_backend

    try:
        resolve_backend(backend, make_plant(1, 1, 0), supervisor)
    except BackendError:
        return False
    return True


def measure(
    supervisor: str, B: int, steps: int, seed: int, repeat: int, workers: int = 1, backend: str = "numpy"
) -> dict:
    """Best wall time of ``repeat`` runs of one cell; ``workers > 1`` splits the batch over processes."""
    plant = make_plant(B, steps, seed)
    N = plant.N
    _warm(supervisor, backend)
    best = float("inf")
    if workers == 1:
        for _ in range(repeat):
            best = min(best, timed_run(plant, supervisor, backend))
    else:
        edges = np.linspace(0, B, workers + 1).round().astype(int)
        parts = [plant.take(slice(int(a), int(b))) for a, b in itertools.pairwise(edges)]
        with ProcessPoolExecutor(max_workers=workers) as pool:
            list(pool.map(_warm, [supervisor] * workers, [backend] * workers))
            for _ in range(repeat):
                t0 = time.perf_counter()
                list(pool.map(timed_run, parts, [supervisor] * workers, [backend] * workers))
                best = min(best, time.perf_counter() - t0)
    return {
        "supervisor": supervisor, "backend": backend, "B": B, "N": N, "steps": steps, "workers": workers, "wall": best,
        "rate": B * N * steps / best, "us_per_step": 1e6 * best / steps,
    }


def measure_in(src: Path, supervisor: str, B: int, steps: int, seed: int, repeat: int, workers: int) -> dict:
    """:func:`measure` in a fresh interpreter importing ``formation`` from ``src``."""
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [
        sys.executable, __file__, "--one", supervisor, str(B), str(steps), str(workers),
        "--seed", str(seed), "--repeat", str(repeat),
    ]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def cells(args) -> list[tuple[str, int, int, int]]:
    """(supervisor, B, steps, workers) of every cell, the 2-core one after the largest batch."""
    out = []
    for sup in args.supervisors:
        for B in args.batches:
            steps = args.steps or default_steps(B, args.quick)
            out.append((sup, B, steps, 1))
            if B == max(args.batches) and B >= 2 and args.workers > 1:
                out.append((sup, B, steps, args.workers))
    return out


def side_by_side(args) -> None:
    """Every cell under each backend of ``args.backend``, and the ratio of the last to the first."""
    first, last = args.backend[0], args.backend[-1]
    print(f"{'supervisor':16s} {'B':>6s} {'cores':>5s} {'steps':>6s} "
          + " ".join(f"{b + ' r-s/s':>13s} {b + ' us/step':>15s}" for b in args.backend)
          + f" {last + '/' + first:>12s}")
    for sup, B, steps, workers in cells(args):
        res = {}
        for backend in args.backend:
            if runs_on(sup, backend):
                res[backend] = measure(sup, B, steps, args.seed, args.repeat, workers, backend)
        cols = " ".join(
            f"{res[b]['rate']:13.3g} {res[b]['us_per_step']:15.1f}" if b in res else f"{'-':>13s} {'-':>15s}"
            for b in args.backend
        )
        ratio = f"{res[last]['rate'] / res[first]['rate']:12.2f}" if first in res and last in res else f"{'-':>12s}"
        print(f"{sup:16s} {B:6d} {workers:5d} {steps:6d} {cols} {ratio}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--supervisors", nargs="+", default=list(SUPERVISORS))
    ap.add_argument("--batches", nargs="+", type=int, default=list(BATCHES))
    ap.add_argument("--steps", type=int, default=None, help="steps per cell (default: by batch size)")
    ap.add_argument("--quick", action="store_true", help="a tenth of the default steps")
    ap.add_argument("--repeat", type=int, default=1, help="best of this many runs per cell")
    ap.add_argument("--workers", type=int, default=2, help="processes of the multi-core figure (1: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, default=None, help="src folder of a version to compare with")
    ap.add_argument("--backend", nargs="+", default=["numpy"], choices=["numpy", "numba"],
                    help="engine(s); two: side by side with the ratio")
    ap.add_argument("--one", nargs=4, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.against is not None and len(args.backend) > 1:
        ap.error("--against compares versions of one backend; give one --backend")

    if args.one:  # one cell in this interpreter, JSON out (used by --against)
        sup, B, steps, workers = args.one
        print(json.dumps(measure(sup, int(B), int(steps), args.seed, args.repeat, int(workers))))
        return

    if len(args.backend) > 1:
        side_by_side(args)
        return
    backend = args.backend[0]
    head = f"{'supervisor':16s} {'B':>6s} {'cores':>5s} {'steps':>6s} {'wall [s]':>9s} {'us/step':>10s}"
    if args.against is None:
        print(f"{head} {'robot-steps/s':>14s}")
    else:
        print(f"{head} {'old r-s/s':>12s} {'new r-s/s':>12s} {'new/old':>8s}")
    for k, (sup, B, steps, workers) in enumerate(cells(args)):
        if args.against is None:
            r = measure(sup, B, steps, args.seed, args.repeat, workers, backend)
            print(f"{sup:16s} {B:6d} {workers:5d} {steps:6d} {r['wall']:9.2f} {r['us_per_step']:10.1f} "
                  f"{r['rate']:14.3g}", flush=True)
            continue
        order = [("old", args.against), ("new", SRC)]
        if k % 2:
            order.reverse()
        res = {name: measure_in(src, sup, B, steps, args.seed, args.repeat, workers) for name, src in order}
        old, new = res["old"], res["new"]
        print(f"{sup:16s} {B:6d} {workers:5d} {steps:6d} {new['wall']:9.2f} {new['us_per_step']:10.1f} "
              f"{old['rate']:12.3g} {new['rate']:12.3g} {new['rate'] / old['rate']:8.2f}", flush=True)


if __name__ == "__main__":
    main()
