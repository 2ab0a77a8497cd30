"""Tuning of the comparators ``cbf`` and ``orca``: a small grid on the same random starts.

    python benchmarks/comparators_tuning.py [--trials 200] [--check 1000] [--comparators cbf orca]

The starts are trials ``0 .. trials-1`` of the built-in sweep ``paper-10k``
(the same seed, annulus, gains, 40 s at ``dt = 0.01``): the first rows of the
evaluation of ``docs/evaluation.md``. Every setting of a comparator's grid
(:data:`GRIDS`, full factorial) runs on them, in one batch per setting.
``big_speed`` is cbf's box on the certified velocity of a point ahead (the
plant has no ``v_max``): 1000 m/s (the default) or 100 m/s. A first grid
without it (``margin`` 0.5, 1, 2 instead) is in ``docs/evaluation.md``.

Prints, per comparator, one row per setting (the parameters that differ from
the defaults; ``default`` for none): contact rate (some pair closer than
``2D``) with a 95% Wilson interval, reach rate (every follower within 0.5 m
of its place at the end), p1 of the min distance, the median time to
formation of the runs that reach it and the mean path length.

**The rule.** Among the settings with no more contacts than the default on
these starts, the one that reaches formation most often; ties go to fewer
contacts, then to fewer parameters changed from the defaults, then to the
first in grid order. The chosen setting (marked ``*``) and the default then
run on ``--check`` other starts (trials ``trials .. trials+check-1``, not
used to choose) and a second table compares them there.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from typing import Any

import numpy as np

from formation.comparators.cbf import CBF, CBFParams
from formation.comparators.orca import ORCA, ORCAParams
from formation.metrics import wilson
from formation.plant import Plant
from formation.sweep import load_sweep_spec
from formation.sweep.draws import apply_draws, draw_trial
from formation.sweep.rows import simulate_rows
from formation.sweep.spec import SweepSpec, trial_seeds

SPEC = "paper-10k"  # a built-in sweep spec

#: The grid of each comparator: parameter -> values (the default among them).
GRIDS: dict[str, dict[str, list[Any]]] = {
    "cbf": {
        "L": [0.5, 1.0],
        "margin": [0.5, 1.0],
        "gamma": [1.0, 4.0],
        "big_speed": [1000.0, 100.0],
        "priority": ["none", "ordered"],
        "deadlock": ["none", "right-hand"],
    },
    "orca": {
        "L": [0.5, 1.0],
        "time_horizon": [1.0, 2.0, 5.0],
        "ref_responsibility": [0.5, 1.0],
        "priority": ["none", "ordered"],
        "deadlock": ["none", "right-hand"],
    },
}
_TYPES: dict[str, tuple[type, type]] = {"cbf": (CBF, CBFParams), "orca": (ORCA, ORCAParams)}


def starts(spec: SweepSpec, trials: range) -> tuple[Plant, list[int], list[int]]:
    """The plant of the given trials of ``spec`` (as its sweep draws them), their numbers and seeds."""
    seeds = [int(s) for s in trial_seeds(spec.seed, trials)]
    draws = [draw_trial(spec.base, spec.draw, np.random.default_rng(s)) for s in seeds]
    return apply_draws(spec.base.to_plant(), draws), list(trials), seeds


def changed(params: Any) -> dict[str, Any]:
    """The fields of ``params`` that differ from their defaults, in declaration order."""
    base = type(params)().as_dict()
    return {k: v for k, v in params.as_dict().items() if v != base[k]}


def label(params: Any) -> str:
    """``default`` or ``key=value, ...`` of the changed fields."""
    ch = changed(params)
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in ch.items()) or "default"


def measure(plant: Plant, trials: list[int], seeds: list[int], name: str, params: Any) -> dict[str, Any]:
    """Run one setting on the starts: counts and summary numbers of its rows."""
    sup_cls, _ = _TYPES[name]
    t0 = time.perf_counter()
    df = simulate_rows(plant, sup_cls(params), scenario="tuning", trials=trials, seeds=seeds)
    n = len(df)
    k = int(df["contact"].sum())
    reached = df["reached"].to_numpy(bool)
    return {
        "params": params, "n": n, "contacts": k, "reached": int(reached.sum()),
        "p1": float(np.quantile(df["min_distance"], 0.01)),
        "ttf": float(np.median(df["time_to_formation"][reached])) if reached.any() else math.nan,
        "path": float(df["path_length"].mean()), "seconds": time.perf_counter() - t0,
    }


def choose(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The rule of the module docstring (``results[0]`` must be the default's)."""
    default = results[0]
    ok = [r for r in results if r["contacts"] <= default["contacts"]]
    return min(ok, key=lambda r: (-r["reached"], r["contacts"], len(changed(r["params"])), results.index(r)))


def table(results: list[dict[str, Any]], best: dict[str, Any] | None = None, names: list[str] | None = None) -> str:
    """The Markdown table of ``results`` (``names``: a comparator name before each setting)."""
    lines = ["| setting | contact [95% CI] | reached | min distance p1 [m] | median time to formation [s] "
             "| mean path length [m] |", "|---|---|---|---|---|---|"]
    for i, r in enumerate(results):
        lo, hi = wilson(r["contacts"], r["n"])
        mark = " *" if r is best else ""
        who = f"{names[i]}: " if names else ""
        lines.append(f"| {who}{label(r['params'])}{mark} | {r['contacts'] / r['n']:.3f} [{lo:.3f}, {hi:.3f}] | "
                     f"{r['reached'] / r['n']:.3f} | {r['p1']:.2f} | {r['ttf']:.2f} | {r['path']:.1f} |")
    return "\n".join(lines)


def grid(name: str) -> list[Any]:
    """Every setting of the comparator's grid, the default first."""
    _, params_cls = _TYPES[name]
    keys = list(GRIDS[name])
    combos = itertools.product(*GRIDS[name].values())
    settings = [params_cls(**dict(zip(keys, values, strict=True))) for values in combos]
    default = params_cls()
    return [default, *(p for p in settings if p != default)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200, help="starts the grid runs on (trials 0 .. N-1)")
    ap.add_argument("--check", type=int, default=1000, help="other starts for default vs chosen (0: none)")
    ap.add_argument("--comparators", nargs="*", default=["cbf", "orca"], choices=sorted(GRIDS))
    args = ap.parse_args()
    spec = load_sweep_spec(SPEC)
    plant, trials, seeds = starts(spec, range(args.trials))
    print(f"starts: trials 0-{args.trials - 1} of {SPEC} (seed {spec.seed}), "
          f"{spec.base.sim.duration:g} s at dt = {spec.base.sim.dt:g}")
    chosen = {}
    for name in args.comparators:
        t0 = time.perf_counter()
        results = [measure(plant, trials, seeds, name, p) for p in grid(name)]
        best = choose(results)
        chosen[name] = best["params"]
        print(f"\n{name}: {len(results)} settings x {args.trials} starts, {time.perf_counter() - t0:.0f} s\n")
        print(table(results, best))
        print(f"\nchosen: {label(best['params'])}")
    if args.check > 0:
        plant, trials, seeds = starts(spec, range(args.trials, args.trials + args.check))
        print(f"\ncheck: trials {args.trials}-{args.trials + args.check - 1} (not used to choose)\n")
        checked = [(name, measure(plant, trials, seeds, name, p))
                   for name, best_params in chosen.items() for p in (type(best_params)(), best_params)]
        print(table([r for _, r in checked], names=[n for n, _ in checked]))

if __name__ == "__main__":
    main()
