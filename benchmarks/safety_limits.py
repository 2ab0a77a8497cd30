"""Safety under actuator and acceleration limits: proposed, the one-step filter and the backup filter.

    python benchmarks/safety_limits.py [--trials 300] [--duration 60] [--between 10]
                                       [--models limits accel] [--accel 2 --alpha 4]

The starts are the first ``--trials`` trials of the built-in sweep ``paper-10k``
(its draw, seed and gains), run for ``--duration`` s at dt = 0.01 with every
follower limited to ``v <= 5`` m/s, ``|omega| <= 2`` rad/s, once with the
kinematic ``unicycle`` (``limits``) and once with ``unicycle-accel``
(``accel``: 2 m/s^2 and 4 rad/s^2 by default) on top.

Prints one row per model x supervisor: contacts (runs whose centre distance
falls below 2D at a step, or at ``--between`` instants sampled inside each
step's arcs), the closest distance (steps and between), barrier violations
(runs with some ``rho_ij < b_ij`` at a step or between: ``b_ij = s_ij(0)``, the
backup filter's certified barrier, for ``+backup``; ``min(rho_ij(0), s)`` for
the others, the one-step filter's claim), reach, starts the backup filter's
certificate finds infeasible at t = 0 (``certify_start``; the same starts for
every supervisor, and contacts counted on the certified ones apart),
intervention steps per run and wall time (on shared cores: indicative).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import numpy as np

from formation.dynamics import UnicycleAccel
from formation.kinematics import step
from formation.metrics import wilson
from formation.plant import Plant
from formation.safety import certify_start
from formation.sim import simulate_batch
from formation.supervisor import Geometry, get_supervisor
from formation.sweep import apply_draws, draw_trials, load_sweep_spec

SPEC = "paper-10k"  # a built-in sweep spec


class Probe:
    """Wraps a supervisor; measures distances at steps and inside them against a barrier per pair (B, N, N)."""

    def __init__(self, inner: Any, between: int, barrier: np.ndarray | None, s: float) -> None:
        self.inner, self.between, self.barrier, self.s = inner, between, barrier, s
        self.name, self.modes, self.inputs = inner.name, inner.modes, inner.inputs
        self.last: Any = None

    def init(self, plant: Plant) -> Any:
        B = plant.B
        self.closest = np.full(B, np.inf)
        self.closest_between = np.full(B, np.inf)
        self.slack = np.full(B, np.inf)
        self.slack_between = np.full(B, np.inf)
        self.bar: np.ndarray | None = self.barrier
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: Any, plant: Plant) -> tuple[np.ndarray, Any]:
        iu, ju = np.triu_indices(plant.N, 1)
        if self.bar is None:
            self.bar = np.minimum(g.rho, self.s)
        rho = g.rho[:, iu, ju]
        bar = self.bar[:, iu, ju]
        np.minimum(self.closest, rho.min(axis=1), out=self.closest)
        np.minimum(self.slack, (rho - bar).min(axis=1), out=self.slack)
        u, new = self.inner.step(t, g, state, plant)
        self.last = new
        if self.between > 0 and t < plant.steps * plant.dt - 0.5 * plant.dt:
            dyn = plant.dynamics
            x = g.q if len(dyn.states) == 3 else np.concatenate([g.q, g.u_prev], axis=-1)
            vel = dyn.velocity(x, dyn.clip(u, plant.v_max, plant.omega_max), plant.dt)
            tau = plant.dt * np.arange(1, self.between + 1) / (self.between + 1)
            p = step(g.q[None], vel[None], tau[:, None, None])[..., :2]  # (K, B, N, 2)
            d = p[:, :, iu] - p[:, :, ju]
            dist = np.hypot(d[..., 0], d[..., 1])
            np.minimum(self.closest_between, dist.min(axis=(0, 2)), out=self.closest_between)
            np.minimum(self.slack_between, (dist - bar[None]).min(axis=(0, 2)), out=self.slack_between)
        return u, new


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--between", type=int, default=10, help="samples inside each step's arcs (0: off)")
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
          f"{args.alpha:g} rad/s^2; {args.between} samples between steps; s = {s:g} m, contact < {2 * D:g} m")
    print("| model | supervisor | contact runs [95% CI] (between steps) | contacts on certified starts | "
          "closest [m] (between) | barrier violations (between) | reach | infeasible starts | "
          "intervention steps/run | wall [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for model in args.models:
        plant = plant0 if model == "limits" else dataclasses.replace(
            plant0, dynamics=UnicycleAccel(accel=args.accel, alpha=args.alpha))
        cert = certify_start(plant)
        bad = cert.infeasible
        for name in args.supervisors:
            sup = get_supervisor(name)
            barrier = np.where(np.isfinite(cert.barrier), cert.barrier, 0.0) if name.endswith("+backup") else None
            probe = Probe(sup, args.between, barrier, s)
            t0 = time.perf_counter()
            br = simulate_batch(plant, probe)
            wall = time.perf_counter() - t0
            m = br.metrics
            touched = (probe.closest < 2 * D) | (probe.closest_between < 2 * D)
            k = int(touched.sum())
            lo, hi = wilson(k, len(touched))
            kb = int((probe.closest_between < 2 * D).sum())
            viol = int((probe.slack < -1e-9).sum())
            viol_b = int((probe.slack_between < -1e-9).sum())
            st = probe.last
            inter = "-"
            if hasattr(st, "interventions"):
                inter = f"{st.interventions.sum(axis=1).mean():.1f}"
            print(f"| {model} | {name} | {k} [{lo:.3f}, {hi:.3f}] ({kb}) | {int((touched & ~bad).sum())} | "
                  f"{probe.closest.min():.2f} ({probe.closest_between.min():.2f}) | {viol} ({viol_b}) | "
                  f"{m.reached.mean():.3f} | {int(bad.sum())} | {inter} | {wall:.0f} |", flush=True)


if __name__ == "__main__":
    main()
