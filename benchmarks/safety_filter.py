"""The priority safety filter on random paper-10k starts: proposed against proposed+filter.

    python benchmarks/safety_filter.py [--trials 1000] [--supervisors proposed proposed+filter]
                                       [--dt 0.01] [--chunk 500] [--previous]
                                       [--clear-below never always] [--v-max 5 --omega-max 2]
                                       [--duration 40] [--json PATH]

The starts are the first ``--trials`` trials of the built-in sweep ``paper-10k``
(its draw, seed, gains, 40 s at dt = 0.01, or ``--dt``): the same plants and the same row
metrics as ``formation.sweep.run_sweep`` (``draw_trials``, ``apply_draws``,
``batch_rows``), simulated with ``simulate_batch`` in chunks, so that the
filter's final state (its intervention counts) can be read.

``--previous`` adds a row for ``proposed+filter`` with ``prediction =
"previous"``, ``--clear-below`` one per value of ``clear_below`` given;
``--v-max``, ``--omega-max`` put actuator limits on every follower (where
the certificate stops).

Prints, per supervisor: contact rate (centre distance < 2D at some instant,
in continuous time: the runs' ``min_distance``) with a 95 % Wilson interval,
contact at the steps only, the 1st percentile and minimum of the smallest
distance (continuous time), the smallest distance at the steps, the barrier
check (the smallest ``rho_ij(k) - min(rho_ij(0), s)`` over all runs, steps and
pairs, ``s = 7`` m: >= 0 is the certificate at the steps), the floor check
(the smallest ``min_t rho_ij(t) - F(min(rho_ij(0), s))`` over all runs and pairs,
``F(m) = m - min(slack, (m - 2D) / 2)``: >= 0 is the filter's floor kept in continuous time), reach rate,
mean switches, mean intervention steps per run (smooth, fallback, rescue),
the steps where no candidate passed (unmet), runs with an intervention,
episodes per run, and wall time. ``--json`` also writes the table for
docs/safety.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from typing import Any

import numpy as np

from _docdata import add_json_option, save, table, views
from formation.metrics import wilson
from formation.plant import Plant
from formation.safety import FilterParams, SafetyFilter
from formation.safety.params import CLEAR_BELOW
from formation.sim import simulate_batch
from formation.supervisor import Geometry, get_supervisor
from formation.sweep import apply_draws, batch_rows, draw_trials, load_sweep_spec

SPEC = "paper-10k"  # a built-in sweep spec
HEADER = ("supervisor", "contact [95% CI]", "contact at steps", "min distance p1 / min [m]",
          "min at steps [m]", "barrier check [m]", "floor check [m]", "reach", "mean switches",
          "intervention steps/run (smooth, fallback, rescue)", "unmet steps", "runs filtered", "episodes/run",
          "wall [s]")
_check_view = views(None)


def render(results: dict[str, Any], view: str | None) -> str:
    """The printed table: the set-up line, then one row per supervisor."""
    _check_view(view)
    return results["setup"] + "\n\n" + table(HEADER, results["rows"])


class Probe:
    """Wraps a supervisor: keeps its last state, the distances at the start and the barrier check at the steps.

    Only for measuring (it keeps results on the object, which supervisors do not).
    """

    def __init__(self, inner: Any, s: float = 7.0) -> None:
        self.inner, self.s = inner, s
        self.name, self.modes, self.inputs = inner.name, inner.modes, inner.inputs
        self.last: Any = None
        self.slack = np.zeros(0)
        self.rho0: np.ndarray | None = None

    def init(self, plant: Plant) -> Any:
        self.slack = np.full(plant.B, np.inf)
        self.rho0 = None
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: Any, plant: Plant) -> tuple[np.ndarray, Any]:
        if self.rho0 is None:
            self.rho0 = g.rho.copy()
        iu, ju = np.triu_indices(plant.N, 1)
        gap = (g.rho - np.minimum(self.rho0, self.s))[:, iu, ju]
        np.minimum(self.slack, gap.min(axis=1), out=self.slack)
        u, new = self.inner.step(t, g, state, plant)
        self.last = new
        return u, new


def floor_check(min_distance: np.ndarray, rho0: np.ndarray, s: float, slack: float, contact: float) -> float:
    """The smallest ``min_t rho_ij(t) - F(min(rho_ij(0), s))`` over the runs and pairs (B, N, N).

    ``F(m) = m - min(slack, (m - contact) / 2)`` (``formation.safety.along.floors``, at least ``m`` once
    ``m <= contact``): the floor the filter keeps along every step, by induction over the steps.
    """
    iu, ju = np.triu_indices(rho0.shape[1], 1)
    m = np.minimum(rho0[:, iu, ju], s)
    return float((min_distance[:, iu, ju] - (m - np.clip((m - contact) / 2.0, 0.0, slack))).min())


def measure(name: str, make: Any, base: Plant, draws: list[Any], spec: Any, chunk: int) -> list[str]:
    """One supervisor's row of the table."""
    import pandas as pd

    rows, slack, counts, floors = [], [], [], []
    wall = 0.0
    trials_all = len(draws)
    for lo in range(0, trials_all, chunk):
        trials = list(range(lo, min(lo + chunk, trials_all)))
        plant = apply_draws(base, [draws[k] for k in trials])
        probe = Probe(make())
        t0 = time.perf_counter()
        br = simulate_batch(plant, probe)
        wall += time.perf_counter() - t0
        rows.append(batch_rows(br, scenario=spec.base.name, trials=trials, seeds=[0] * len(trials)))
        slack.append(probe.slack)
        st = probe.last
        params = getattr(probe.inner, "params", None)
        assert probe.rho0 is not None
        floors.append(floor_check(br.tally.min_distance, probe.rho0, probe.s, getattr(params, "slack", 0.0),
                                  2.0 * float(base.D[0])))
        if hasattr(st, "interventions"):
            counts.append(np.stack([st.interventions.sum(1), st.smooth_steps.sum(1), st.fallback_steps.sum(1),
                                    st.rescue_steps.sum(1), st.episodes.sum(1), st.unmet_steps.sum(1)], axis=1))
    df = pd.concat(rows, ignore_index=True)
    D = base.D[0]
    n = len(df)
    k = int(df["contact"].sum())
    lo_ci, hi_ci = wilson(k, n)
    at_steps = df["min_distance_at_steps"]
    p1 = float(np.percentile(df["min_distance"], 1))
    filt = unmet = filtered = episodes = "-"
    if counts:
        c = np.concatenate(counts)
        filt = f"{c[:, 0].mean():.2f} ({c[:, 1].mean():.2f}, {c[:, 2].mean():.2f}, {c[:, 3].mean():.3f})"
        unmet = f"{int(c[:, 5].sum())}"
        filtered = f"{(c[:, 0] > 0).mean():.3f}"
        episodes = f"{c[:, 4].mean():.2f}"
    check = float(np.concatenate(slack).min())
    fl = f"{min(floors):.3g}" if counts else "-"
    return [name, f"{k / n:.3f} [{lo_ci:.3f}, {hi_ci:.3f}]", f"{(at_steps < 2 * D).mean():.3f}",
            f"{p1:.2f} / {df['min_distance'].min():.2f}", f"{at_steps.min():.2f}", f"{check:.3g}", fl,
            f"{df['reached'].mean():.3f}", f"{df['switches'].mean():.2f}", filt, unmet, filtered, episodes,
            f"{wall:.1f}"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--supervisors", nargs="*", default=["proposed", "proposed+filter"])
    ap.add_argument("--dt", type=float, default=None, help="default: the spec's (0.01 s)")
    ap.add_argument("--chunk", type=int, default=500)
    ap.add_argument("--previous", action="store_true", help="add proposed+filter with prediction = 'previous'")
    ap.add_argument("--clear-below", nargs="*", default=[], choices=CLEAR_BELOW, metavar="VALUE",
                    help=f"add proposed+filter with clear_below = VALUE ({', '.join(CLEAR_BELOW)})")
    ap.add_argument("--v-max", type=float, default=math.inf)
    ap.add_argument("--omega-max", type=float, default=math.inf)
    ap.add_argument("--duration", type=float, default=None, help="default: the spec's (40 s)")
    add_json_option(ap)
    args = ap.parse_args()
    spec = load_sweep_spec(SPEC)
    if args.duration is not None or args.dt is not None:
        spec = dataclasses.replace(spec, base=spec.base.with_options(duration=args.duration, dt=args.dt))
    spec = dataclasses.replace(spec, trials=args.trials, supervisors=tuple(args.supervisors) or ("proposed+filter",))
    base = spec.base.to_plant()
    base = dataclasses.replace(base, v_max=np.full(base.B, args.v_max), omega_max=np.full(base.B, args.omega_max))
    draws = draw_trials(spec)
    runs: list[tuple[str, Any]] = [(name, lambda name=name: get_supervisor(name)) for name in args.supervisors]
    if args.previous:
        runs.append(("proposed+filter (previous)",
                     lambda: SafetyFilter("proposed", FilterParams(prediction="previous"))))
    for value in args.clear_below:
        runs.append((f"proposed+filter (clear_below = {value})",
                     lambda value=value: SafetyFilter("proposed", FilterParams(clear_below=value))))
    setup = (f"{args.trials} paper-10k starts (seed {spec.seed}), {spec.base.sim.duration:g} s at dt = "
             f"{spec.base.sim.dt:g}, gains vr={list(spec.base.gains.vr)} ll={list(spec.base.gains.ll)}, "
             f"v_max = {args.v_max:g}, omega_max = {args.omega_max:g}")
    print(setup)
    print(table(HEADER, []))
    cells = []
    for name, make in runs:
        cells.append(measure(name, make, base, draws, spec, args.chunk))
        print("| " + " | ".join(cells[-1]) + " |", flush=True)
    if args.json is not None:
        save(args.json, {"setup": setup, "rows": cells})


if __name__ == "__main__":
    main()
