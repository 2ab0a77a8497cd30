"""A sweep spec under both engines: wall time of each, and whether their rows are identical.

    python benchmarks/sweep_backends.py [SPEC] [--trials N] [--workers 2]
                                        [--backends numba numpy] [--supervisors ...] [--out DIR]

Runs ``SPEC`` (default the built-in sweep ``paper-10k``, the first sweep of
``make evaluate``: 10,000 starts x 5 supervisors) with
:func:`formation.sweep.run_sweep` once per backend (``[sim] backend`` of the
spec's base scenario set as ``formation sweep --backend`` does), each into a
fresh temporary folder (``--out DIR``: ``DIR/<backend>``, kept, for
``formation report``) with ``executor="processes"``, and prints each run's
wall time (the whole call: workers' start-up, loading the compiled kernels
from their cache, writing the chunks and ``results.parquet``), the rate in
runs per second and, when both ran, the ratio and the result of
``pandas.testing.assert_frame_equal`` on the two row sets. Exit status 1 if
the rows differ.

A cold numba cache adds the kernels' compile time to the numba run; run it
twice (or run any numba simulation first) to time the warm case, which is
what ``make evaluate`` sees after its first sweep.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from formation.sweep import load_sweep_spec, run_sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("spec", nargs="?", default="paper-10k", help="a sweep spec file or a built-in name")
    ap.add_argument("--trials", type=int, default=None, help="the spec's first N trials (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backends", nargs="+", default=["numba", "numpy"], choices=["numba", "numpy", "auto"])
    ap.add_argument("--supervisors", nargs="+", default=None, help="default: the spec's")
    ap.add_argument("--out", type=Path, default=None, help="keep each backend's sweep folder in OUT/<backend>")
    args = ap.parse_args()

    spec = load_sweep_spec(args.spec)
    spec = dataclasses.replace(
        spec,
        trials=spec.trials if args.trials is None else args.trials,
        supervisors=spec.supervisors if args.supervisors is None else tuple(args.supervisors),
    )
    runs = spec.trials * len(spec.supervisors)
    print(f"{Path(args.spec).stem}: {spec.trials} trials x {len(spec.supervisors)} supervisors "
          f"({', '.join(spec.supervisors)}) = {runs} runs, {spec.base.sim.duration:g} s at dt = {spec.base.sim.dt:g}, "
          f"executor processes, {args.workers} workers")
    rows: dict[str, pd.DataFrame] = {}
    wall: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="sweep-backends-") as tmp:
        for backend in args.backends:
            sp = dataclasses.replace(spec, base=spec.base.with_options(backend=backend))
            t0 = time.perf_counter()
            out = (args.out if args.out is not None else Path(tmp)) / backend
            rows[backend] = run_sweep(sp, out, executor="processes", workers=args.workers)
            wall[backend] = time.perf_counter() - t0
            print(f"  {backend:>6}: {wall[backend]:8.1f} s wall, {runs / wall[backend]:9.1f} runs/s")
    if len(rows) < 2:
        return 0
    (a, ra), (b, rb) = list(rows.items())[:2]
    print(f"  {a}/{b} speed: {wall[b] / wall[a]:.1f}x")
    try:
        pd.testing.assert_frame_equal(ra, rb)
    except AssertionError as err:
        print(f"  rows differ: {str(err).splitlines()[0]}")
        return 1
    print(f"  rows identical ({len(ra)} rows, assert_frame_equal)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
