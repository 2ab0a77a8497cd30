"""Print the table of docs/evaluation.md, "Noise, delays and lost messages": the paper's starts when the robots
are not exact.

    python benchmarks/uncertainty_table.py [--trials 200] [--json PATH]

The starts are trials ``0 .. trials-1`` of the built-in sweep ``paper-10k``
(its draw, seed, gains, 40 s at ``dt = 0.01``), each with its trial's seed for
the noise and the losses (as a sweep gives them). Every setting of
:data:`SETTINGS` (``[noise]``, ``[disturbance]`` and ``[comm]`` tables;
``exact`` is none of them) runs under ``proposed`` and ``proposed+filter`` on
the numpy engine (the compiled one refuses these tables). Every metric is on
the true poses: contact (some pair closer than ``2D``, in continuous time)
with a 95% Wilson interval, the smallest distance (p1 over the runs, and the
least), reach (every follower within 0.5 m of its place at the end) and the
safety filter's intervention steps per run. ``--json`` also writes the
numbers for the docs.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import numpy as np

from _docdata import add_json_option, runs_cell, save, table, views
from formation.metrics import wilson
from formation.sweep import apply_draws, draw_trials, load_sweep_spec
from formation.sweep.rows import simulate_rows
from formation.sweep.spec import trial_seeds
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams

SPEC = "paper-10k"  # a built-in sweep spec
SUPERVISORS = ("proposed", "proposed+filter")
#: Each setting: its label and its tables (``noise``: position [m], heading [rad]; ``disturbance``: additive
#: standard deviations [m/s, rad/s] and gains; ``comm``: delay [s], drop).
SETTINGS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("exact", {}),
    ("noise 0.05 m, 0.01 rad", {"noise": {"position": 0.05, "heading": 0.01}}),
    ("noise 0.2 m, 0.05 rad", {"noise": {"position": 0.2, "heading": 0.05}}),
    ("noise 0.5 m, 0.1 rad", {"noise": {"position": 0.5, "heading": 0.1}}),
    ("inputs 5% short, 0.2 m/s, 0.05 rad/s", {"disturbance": {"gain": (0.95, 0.95), "additive": (0.2, 0.05)}}),
    ("delay 0.05 s", {"comm": {"delay": 0.05}}),
    ("delay 0.2 s", {"comm": {"delay": 0.2}}),
    ("delay 0.5 s", {"comm": {"delay": 0.5}}),
    ("30% of messages lost", {"comm": {"drop": 0.3}}),
    ("70% of messages lost", {"comm": {"drop": 0.7}}),
    ("noise 0.2 m, delay 0.2 s, 30% lost", {"noise": {"position": 0.2, "heading": 0.05},
                                           "comm": {"delay": 0.2, "drop": 0.3}}),
)
_TABLES = {"noise": NoiseParams, "disturbance": DisturbanceParams, "comm": CommParams}
_check_view = views(None)


def measure(trials: int) -> dict[str, Any]:
    """Every setting under every supervisor on the first ``trials`` starts."""
    spec = load_sweep_spec(SPEC)
    draws = draw_trials(dataclasses.replace(spec, trials=trials))
    seeds = [int(s) for s in trial_seeds(spec.seed, trials)]
    rows = []
    for label, tables in SETTINGS:
        base = dataclasses.replace(spec.base, **{k: _TABLES[k](**v) for k, v in tables.items()})
        plant = apply_draws(base.to_plant(), [draws[k] for k in range(trials)])
        if plant.uncertainty is not None:
            plant = dataclasses.replace(plant, seeds=np.asarray(seeds, dtype=np.int64))
        for sup in SUPERVISORS:
            t0 = time.perf_counter()
            df = simulate_rows(plant, base.make_supervisor(sup), scenario="paper", trials=list(range(trials)),
                               seeds=seeds)
            k = int(df["contact"].sum())
            lo, hi = wilson(k, trials)
            rows.append({"setting": label, "supervisor": sup, "contacts": k, "ci": [lo, hi],
                         "p1": float(np.percentile(df["min_distance"], 1)), "min": float(df["min_distance"].min()),
                         "reach": float(df["reached"].mean()), "interventions": float(df["interventions"].mean()),
                         "wall": time.perf_counter() - t0})
            print(label, sup, f"{rows[-1]['wall']:.0f} s", flush=True)
    return {"spec": SPEC, "trials": trials, "duration": spec.base.sim.duration, "dt": spec.base.sim.dt,
            "rows": rows}


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/evaluation.md."""
    _check_view(view)
    n = results["trials"]
    out = []
    for r in results["rows"]:
        inter = f"{r['interventions']:.1f}" if "+" in r["supervisor"] else "-"
        out.append([r["setting"], f"`{r['supervisor']}`", runs_cell(r, n),
                    f"{r['p1']:.2f} / {r['min']:.2f}", f"{r['reach']:.3f}", inter])
    return table(["setting", "supervisor", "contact runs [95% CI]", "min distance p1 / min [m]", "reach",
                  "intervention steps / run"], out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200, help="starts: trials 0 .. N-1 of paper-10k")
    add_json_option(ap)
    args = ap.parse_args()
    results = measure(args.trials)
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
