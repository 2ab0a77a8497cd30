"""Wall time of the paper run: simulated seconds per wall second.

    python benchmarks/bench_paper.py [--repeat 3]

Runs the paper scenario (3 robots, 40 s simulated) under each supervisor at
dt = 0.01 and dt = 0.001 through the single-run API (``formation.simulate``,
which records the trajectory) and prints the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

import formation as fm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--supervisors", nargs="*", default=list(fm.supervisor_names()))
    args = ap.parse_args()
    sc = fm.load_scenario("paper")
    print(f"{'supervisor':10s} {'dt':>7s} {'steps':>7s} {'wall [s]':>9s} {'x real time':>12s} {'us/step':>8s}")
    for sup in args.supervisors:
        for dt in (0.01, 0.001):
            best = float("inf")
            for _ in range(args.repeat if dt == 0.01 else 1):
                t0 = time.perf_counter()
                fm.simulate(sc, sup, dt=dt)
                best = min(best, time.perf_counter() - t0)
            steps = round(sc.sim.duration / dt)
            print(
                f"{sup:10s} {dt:7.3f} {steps:7d} {best:9.3f} {sc.sim.duration / best:12.1f} "
                f"{1e6 * best / steps:8.1f}"
            )


if __name__ == "__main__":
    main()
