"""Monte Carlo over random three-robot starts: every supervisor on the same starts.

    python benchmarks/random_starts.py [--trials 1000] [--seed 1] [--gains default|paper]

Followers start uniformly in an annulus of radii 10-40 m around the paper's
reference, with uniform headings and no initial overlap (distance >= 2D);
offsets, reference motion and D, d, delta are the paper's. ``--gains
default`` uses the library defaults (K = diag(1, 1), a = 1); ``paper`` the
paper scenario's reproduction gains (slower, so the run is 80 s). All trials
run as one batch per supervisor.

Prints, per supervisor: contact rate (some pair closer than 2D) with a 95%
Wilson interval, the fraction that reach formation (every follower within
0.5 m of its place at the end), the median time to formation of those that
reach it (the later follower's), and the mean number of switches.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import formation as fm
from formation.metrics import FORMATION_TOL, wilson
from formation.sampling import random_starts
from formation.sim import simulate_batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gains", choices=("default", "paper"), default="default")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--supervisors", nargs="*", default=["vr-only", "baseline", "proposed", "cbf", "orca"])
    args = ap.parse_args()
    base = fm.load_scenario("paper")
    if args.gains == "default":
        base = dataclasses.replace(base, gains=fm.Gains())
        duration = 40.0
    else:
        duration = 80.0
    base = base.with_options(dt=args.dt, duration=duration)
    plant = random_starts(base, args.trials, np.random.default_rng(args.seed))
    print(
        f"{args.trials} random starts, seed {args.seed}, gains {args.gains} "
        f"(vr={list(base.gains.vr)}, ll={list(base.gains.ll)}), {duration:g} s at dt={args.dt:g}"
    )
    print("| supervisor | contact rate [95% CI] | reach formation | median time to formation [s] "
          "| mean switches | wall [s] |")
    print("|---|---|---|---|---|---|")
    iu = np.triu_indices(plant.N, 1)
    for sup in args.supervisors:
        t0 = time.perf_counter()
        br = simulate_batch(plant, sup)
        wall = time.perf_counter() - t0
        mins = br.tally.min_distance[:, iu[0], iu[1]].min(axis=1)
        contact = mins < 2 * plant.D
        reached = (br.tally.final_error[:, 1:] < FORMATION_TOL).all(axis=1)
        ttf = br.tally.time_to_formation(plant.dt)[:, 1:]
        latest = np.where(reached, np.max(np.nan_to_num(ttf, nan=np.inf), axis=1), np.nan)
        med = float(np.nanmedian(latest)) if reached.any() else float("nan")
        lo, hi = wilson(int(contact.sum()), plant.B)
        sw = br.tally.switches.sum(axis=1).mean()
        print(f"| {sup} | {contact.mean():.3f} [{lo:.3f}, {hi:.3f}] | {reached.mean():.3f} | "
              f"{med:.2f} | {sw:.2f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
