"""Long run: accuracy against the reference's closed form, peak memory, wall time.

    python benchmarks/long_run.py                       # one simulated hour at dt = 0.001 (3.6 M steps)
    python benchmarks/long_run.py --duration 60         # shorter
    python benchmarks/long_run.py --omega 0.05          # a turning reference (arcs, not a line)

Runs the paper scenario (``--supervisor``, default proposed) through
``formation.sim.simulate_batch`` keeping every ``--save-every``-th sample
(default 1000, so memory does not grow with the duration), then prints the
reference robot's final-pose error against its closed form
(``Plant.reference_pose(T)``: the exact arc of eq. 1 over the whole time),
the number of saved samples, peak memory (``ru_maxrss``; ``--tracemalloc``
adds Python-level tracing, which slows the run) and wall time.

At roughly 0.5-1 ms per step the default hour takes 30-60 minutes; CI runs
the same check on 600 s at dt = 0.05 (tests/test_hardening.py).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from dataclasses import replace

import numpy as np

import formation as fm
from formation.kinematics import wrap_angle
from formation.sim import simulate_batch


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3600.0, help="simulated time [s] (default 3600)")
    ap.add_argument("--dt", type=float, default=0.001, help="step [s] (default 0.001)")
    ap.add_argument("--save-every", type=int, default=1000, help="keep every Nth step (default 1000)")
    ap.add_argument("--supervisor", default="proposed", choices=fm.supervisor_names())
    ap.add_argument("--omega", type=float, default=None, help="reference turn rate [rad/s] (default: the paper's 0)")
    ap.add_argument("--tracemalloc", action="store_true", help="also report the traced Python peak")
    args = ap.parse_args(argv)

    sc = fm.load_scenario("paper")
    sc = replace(sc, sim=fm.SimParams(duration=args.duration, dt=args.dt, save_every=args.save_every))
    if args.omega is not None:
        sc = replace(sc, reference=replace(sc.reference, velocity=(sc.reference.velocity[0], args.omega)))
    plant = sc.to_plant()
    print(
        f"paper [{args.supervisor}]: {args.duration:g} s at dt = {args.dt:g} ({plant.steps:,} steps), "
        f"save_every = {args.save_every}",
        flush=True,
    )
    if args.tracemalloc:
        tracemalloc.start()
    t0 = time.perf_counter()
    br = simulate_batch(plant, args.supervisor, record=True)
    wall = time.perf_counter() - t0
    traced = tracemalloc.get_traced_memory()[1] if args.tracemalloc else None

    assert br.q is not None and br.t is not None
    T = plant.steps * plant.dt
    exact = plant.reference_pose(T)[0]
    got = br.q[-1, 0, 0]
    pos_err = float(np.hypot(*(got[:2] - exact[:2])))
    head_err = float(abs(wrap_angle(got[2] - exact[2])))
    expected_samples = plant.steps // plant.save_every + 1 + (plant.steps % plant.save_every != 0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rss_mb = rss / 1e6 if sys.platform == "darwin" else rss / 1e3  # bytes on macOS, kB on Linux
    print(f"reference final-pose error: position {pos_err:.3e} m, heading {head_err:.3e} rad (t = {T:g} s)")
    print(f"saved samples: {br.t.shape[0]} (expected {expected_samples}) x {plant.N} robots")
    print(f"peak memory: {rss_mb:.1f} MB (max RSS)" + (f", {traced / 1e6:.1f} MB traced" if traced else ""))
    print(f"wall time: {wall:.2f} s ({1e3 * wall / max(plant.steps, 1):.3f} ms/step, {T / wall:.1f}x real time)")
    md = float(br.tally.min_distance[0][np.triu_indices(plant.N, 1)].min())
    print(f"min distance {md:.3f} m (contact below {2 * sc.robot.D:g} m), switches {int(br.tally.switches[0].sum())}")


if __name__ == "__main__":
    main()
