"""Wall time of the paper run: simulated seconds per wall second.

    python benchmarks/bench_paper.py [--repeat 3] [--backend numpy numba] [--cold]

Runs the paper scenario (3 robots, 40 s simulated) under each supervisor at
dt = 0.01 and dt = 0.001 through the single-run API (``formation.simulate``,
which records the trajectory) with each ``--backend`` and prints the best of
``--repeat`` runs (one run at dt = 0.001 with numpy).

For numba the first call of the process is timed apart from the runs: it
loads the compiled kernels from numba's cache (:mod:`formation.engine.cache`),
or compiles them when the cache has none for these sources. ``--cold`` also
times that compilation, in a fresh interpreter with an empty cache folder.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import formation as fm
from formation.sim import BackendError, resolve_backend


def first_call() -> float:
    """Wall time [s] of this process's first numba run (kernels loaded or compiled), a 0.1 s paper run."""
    sc = fm.load_scenario("paper").with_options(duration=0.1, backend="numba")
    t0 = time.perf_counter()
    fm.simulate(sc, "proposed")
    return time.perf_counter() - t0


def cold_compile() -> float:
    """:func:`first_call` in a fresh interpreter whose numba cache folder is empty: the full compilation."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        code = "import sys; sys.path.insert(0, sys.argv[1]); import bench_paper; print(bench_paper.first_call())"
        out = subprocess.run([sys.executable, "-c", code, os.path.dirname(os.path.abspath(__file__))], env=env,
                             check=True, capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--supervisors", nargs="*", default=list(fm.supervisor_names()))
    ap.add_argument("--backend", nargs="+", default=["numpy"], choices=["numpy", "numba"])
    ap.add_argument("--cold", action="store_true", help="also time compiling the kernels from an empty cache")
    args = ap.parse_args()
    sc = fm.load_scenario("paper")
    if "numba" in args.backend:
        if args.cold:
            print(f"numba: compile from an empty cache (fresh interpreter) {cold_compile():.2f} s")
        print(f"numba: first call of this process (kernels from the cache) {first_call():.2f} s")
    print(f"{'supervisor':10s} {'backend':7s} {'dt':>7s} {'steps':>7s} {'wall [s]':>9s} {'x real time':>12s} "
          f"{'us/step':>8s}")
    for sup in args.supervisors:
        for backend in args.backend:
            try:
                resolve_backend(backend, sc.to_plant(), sc.make_supervisor(sup))
            except BackendError:
                continue
            for dt in (0.01, 0.001):
                best = float("inf")
                for _ in range(args.repeat if dt == 0.01 or backend == "numba" else 1):
                    t0 = time.perf_counter()
                    fm.simulate(sc, sup, dt=dt, backend=backend)
                    best = min(best, time.perf_counter() - t0)
                steps = round(sc.sim.duration / dt)
                print(
                    f"{sup:10s} {backend:7s} {dt:7.3f} {steps:7d} {best:9.3f} {sc.sim.duration / best:12.1f} "
                    f"{1e6 * best / steps:8.1f}", flush=True
                )


if __name__ == "__main__":
    main()
