"""Safety under actuator and acceleration limits: proposed, the one-step filter and the backup filter.

    python benchmarks/safety_limits.py [--trials 300] [--duration 60] [--backend auto]
                                       [--models limits accel] [--accel 2 --alpha 4]

The starts are the first ``--trials`` trials of the built-in sweep ``paper-10k``
(its draw, seed and gains), run for ``--duration`` s at dt = 0.01 with every
follower limited to ``v <= 5`` m/s, ``|omega| <= 2`` rad/s, once with the
kinematic ``unicycle`` (``limits``) and once with ``unicycle-accel``
(``accel``: 2 m/s^2 and 4 rad/s^2 by default) on top.

Prints one row per model x supervisor, every distance from the run's own
metrics (``Tally.min_distance``: over continuous time, along every step's arcs;
``min_distance_at_steps`` at the steps): contacts (runs whose centre distance
falls below 2D, in continuous time; at the steps alone in brackets), the
closest distance (continuous; at the steps), barrier violations (runs with some
``rho_ij < b_ij`` at a step; in continuous time in brackets: ``b_ij = s_ij(0)``,
the backup filter's certified barrier, for ``+backup``; ``min(rho_ij(0), s)``
for the others, the one-step filter's claim at the steps, its floor along them
being ``slack`` lower), reach, starts the backup filter's certificate finds
infeasible at t = 0 (``certify_start``; the same starts for every supervisor,
and contacts counted on the certified ones apart), intervention steps per run
and wall time (on shared cores: indicative).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from formation.collision import pairwise_distances
from formation.dynamics import UnicycleAccel
from formation.metrics import wilson
from formation.safety import certify_start
from formation.sim import simulate_batch
from formation.supervisor import get_supervisor
from formation.sweep import apply_draws, draw_trials, load_sweep_spec

SPEC = "paper-10k"  # a built-in sweep spec


def _below(d: np.ndarray, bar: np.ndarray) -> np.ndarray:
    """Runs (B,) with some pair ``i < j`` of ``d`` (B, N, N) below ``bar`` (B, N, N) by more than 1e-9 m."""
    iu, ju = np.triu_indices(d.shape[1], 1)
    return np.asarray(((d - bar)[:, iu, ju] < -1e-9).any(axis=1))


def _closest(d: np.ndarray) -> np.ndarray:
    """The smallest distance of each run (B,) over its pairs."""
    iu, ju = np.triu_indices(d.shape[1], 1)
    return np.asarray(d[:, iu, ju].min(axis=1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--backend", default="auto", choices=["numpy", "numba", "auto"],
                    help="engine (auto: numba where it runs the model and supervisor; the same rows)")
    ap.add_argument("--models", nargs="*", default=["limits", "accel"])
    ap.add_argument("--supervisors", nargs="*", default=["proposed", "proposed+filter", "proposed+backup"])
    ap.add_argument("--v-max", type=float, default=5.0)
    ap.add_argument("--omega-max", type=float, default=2.0)
    ap.add_argument("--accel", type=float, default=2.0, help="unicycle-accel: m/s^2")
    ap.add_argument("--alpha", type=float, default=4.0, help="unicycle-accel: rad/s^2")
    args = ap.parse_args()
    spec = load_sweep_spec(SPEC)
    spec = dataclasses.replace(spec, base=spec.base.with_options(duration=args.duration), trials=args.trials)
    base = spec.base.to_plant()
    base = dataclasses.replace(base, v_max=np.full(base.B, args.v_max), omega_max=np.full(base.B, args.omega_max))
    draws = draw_trials(spec)
    plant0 = apply_draws(base, [draws[k] for k in range(args.trials)])
    D = float(plant0.D[0])
    s = 2 * D + 1.0
    print(f"{args.trials} paper-10k starts (seed {spec.seed}), {args.duration:g} s at dt = {spec.base.sim.dt:g}, "
          f"v_max = {args.v_max:g}, omega_max = {args.omega_max:g}; accel model: {args.accel:g} m/s^2, "
          f"{args.alpha:g} rad/s^2; distances in continuous time; s = {s:g} m, contact < {2 * D:g} m")
    print("| model | supervisor | contact runs [95% CI] (at the steps) | contacts on certified starts | "
          "closest [m] (at the steps) | barrier violations at the steps (continuous) | reach | infeasible starts | "
          "intervention steps/run | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for model in args.models:
        plant = plant0 if model == "limits" else dataclasses.replace(
            plant0, dynamics=UnicycleAccel(accel=args.accel, alpha=args.alpha))
        cert = certify_start(plant)
        bad = cert.infeasible
        for name in args.supervisors:
            if name.endswith("+backup"):
                bar = np.where(np.isfinite(cert.barrier), cert.barrier, 0.0)
            else:
                bar = np.minimum(pairwise_distances(plant.q0[..., :2]), s)
            t0 = time.perf_counter()
            br = simulate_batch(plant, get_supervisor(name), backend=args.backend)
            wall = time.perf_counter() - t0
            tl = br.tally
            touched = _closest(tl.min_distance) < 2 * D
            k = int(touched.sum())
            lo, hi = wilson(k, len(touched))
            k_steps = int((_closest(tl.min_distance_at_steps) < 2 * D).sum())
            viol = int(_below(tl.min_distance_at_steps, bar).sum())
            viol_c = int(_below(tl.min_distance, bar).sum())
            inter = f"{tl.interventions.sum(axis=1).mean():.1f}" if "+" in name else "-"
            print(f"| {model} | {name} | {k} [{lo:.3f}, {hi:.3f}] ({k_steps}) | {int((touched & ~bad).sum())} | "
                  f"{_closest(tl.min_distance).min():.2f} ({_closest(tl.min_distance_at_steps).min():.2f}) | "
                  f"{viol} ({viol_c}) | {br.metrics.reached.mean():.3f} | {int(bad.sum())} | {inter} | "
                  f"{wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
