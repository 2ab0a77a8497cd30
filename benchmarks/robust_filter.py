"""Print a table of docs/evaluation.md, "The filter's uncertainty region": the one-step filter under bounded
noise and delays, with and without the region.

    python benchmarks/robust_filter.py [--spec paper-limits|paper-10k] [--trials 1000] [--workers 2] [--json PATH]

The starts are trials ``0 .. trials-1`` of a built-in sweep: ``paper-limits``
(paper-10k's starts under ``v_max = 5`` m/s, ``omega_max = 2`` rad/s, 60 s)
or ``paper-10k`` (no limits, 40 s), at ``dt = 0.01``, each with its trial's
seed for the noise. Every row of the spec's :data:`ROWS` runs ``proposed+filter`` on the numpy engine (the compiled one
refuses ``[noise]`` and ``[comm]``) with ``[supervisor.filter] region``: 0
(the plain filter), ``"auto"`` (the bound of the row's own tables,
:func:`formation.safety.robust.error_bound`) or the bound of other tables (a
filter designed for one level, run at another: where it stops). Every metric
is on the true poses: contact (some pair closer than ``2D``, in continuous
time) with a 95% Wilson interval, the smallest distance (p1 over the runs, and
the least), the steps with no passing input (``unmet_steps``), reach (every
follower within 0.5 m of its place at the end) and intervention steps per run.
``--json`` also writes the numbers for the docs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import pandas as pd

from _docdata import add_json_option, runs_cell, save, table, views
from formation.metrics import wilson
from formation.plant import Plant
from formation.safety.params import FilterParams
from formation.safety.robust import error_bound
from formation.sim import simulate_batch
from formation.supervisor.geometry import Geometry
from formation.sweep import apply_draws, draw_trials, load_sweep_spec
from formation.sweep.rows import batch_rows
from formation.sweep.spec import trial_seeds
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams

CLIP = 3.0  # every noise draw clipped at 3 standard deviations: a bounded noise


def _noise(sigma: float, clip: float = CLIP, heading: bool = True) -> dict[str, Any]:
    """Noise of ``sigma`` [m] on x and y and ``sigma / 5`` [rad] on theta (or none), clipped at ``clip``."""
    return {"noise": {"position": sigma, "heading": sigma / 5.0 if heading else 0.0, "clip": clip}}


def _delay(tau: float) -> dict[str, Any]:
    return {"comm": {"delay": tau}}


def _label(tables: dict[str, Any]) -> str:
    n, c = tables.get("noise"), tables.get("comm")
    out = [f"noise {n['position']:g} m, {n['heading']:g} rad" + ("" if n["clip"] else ", not clipped")] if n else []
    return ", ".join(out + ([f"delay {c['delay']:g} s"] if c else []))


Row = tuple[dict[str, Any], Any]
#: Each spec's rows: the tables (``noise``: position [m], heading [rad], clip; ``comm``: delay [s]) and the
#: filter's region: a number [m], ``"auto"`` (its own tables' bound) or the tables it is designed for.
#: ``paper-limits`` (under actuator limits) takes noise on the heading and delays; ``paper-10k`` (no limits)
#: noise on the position only, the one uncertainty whose bound needs no speed limit.
ROWS: dict[str, tuple[Row, ...]] = {
    "paper-limits": (
        *((_noise(s), r) for s in (0.02, 0.05, 0.1, 0.2) for r in (0.0, "auto")),
        *((_delay(t), r) for t in (0.02, 0.05, 0.1) for r in (0.0, "auto")),
        *((_noise(s), _noise(0.05)) for s in (0.1, 0.2)),
        (_noise(0.05, 0.0), _noise(0.05)),
    ),
    "paper-10k": (
        *((_noise(s, heading=False), r) for s in (0.02, 0.05, 0.1) for r in (0.0, "auto")),
        *((_noise(s, heading=False), _noise(0.05, heading=False)) for s in (0.1, 0.2)),
        (_noise(0.05, 0.0, heading=False), _noise(0.05, heading=False)),
    ),
}
_TABLES = {"noise": NoiseParams, "disturbance": DisturbanceParams, "comm": CommParams}
CHUNK = 250
_check_view = views(None)


class Last:
    """Wraps a supervisor and keeps its last state (for ``unmet_steps``; only for measuring)."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.last = inner, None
        self.name, self.modes, self.inputs = inner.name, inner.modes, inner.inputs

    def init(self, plant: Plant) -> Any:
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: Any, plant: Plant) -> tuple[np.ndarray, Any]:
        u, self.last = self.inner.step(t, g, state, plant)
        return u, self.last


def _built(tables: dict[str, Any]) -> dict[str, Any]:
    return {k: _TABLES[k](**v) for k, v in tables.items()}


def _bound(tables: dict[str, Any], dt: float, v_max: float, omega_max: float) -> float:
    t = {"noise": NoiseParams(), "disturbance": DisturbanceParams(), "comm": CommParams(), **_built(tables)}
    return error_bound(dt, v_max, omega_max, t["noise"], t["disturbance"], t["comm"]).region


def region_of(row: Row, dt: float, v_max: float, omega_max: float) -> tuple[float, str]:
    """The filter's region [m] of a row and how the table says it: a number, ``auto``, or designed for."""
    tables, region = row
    if region == "auto":
        return _bound(tables, dt, v_max, omega_max), "auto"
    if isinstance(region, dict):
        return _bound(region, dt, v_max, omega_max), f"designed for {_label(region)}"
    return float(region), f"{region:g}"


def _chunk(name: str, row: int, trials: list[int]) -> pd.DataFrame:
    spec = load_sweep_spec(name)
    tables, region = ROWS[name][row]
    rob = spec.base.robot
    value, _ = region_of(ROWS[name][row], spec.base.sim.dt, rob.v_max, rob.omega_max)
    value = "auto" if region == "auto" else value  # as a user gives it: the filter works it out
    draws = draw_trials(dataclasses.replace(spec, trials=max(trials) + 1))
    seeds = [int(s) for s in trial_seeds(spec.seed, trials)]
    base = dataclasses.replace(spec.base, **_built(tables),
                               supervisor_params=(("filter", FilterParams(region=value)),))
    plant = apply_draws(base.to_plant(), [draws[k] for k in trials])
    plant = dataclasses.replace(plant, seeds=np.asarray(seeds, dtype=np.int64))
    sup = Last(base.make_supervisor("proposed+filter"))
    df = batch_rows(simulate_batch(plant, sup), scenario=name, trials=trials, seeds=seeds)
    df["unmet_steps"] = sup.last.unmet_steps.sum(axis=1)
    return df


def measure(name: str, trials: int, workers: int) -> dict[str, Any]:
    """Every row of spec ``name`` on its first ``trials`` starts, in chunks of :data:`CHUNK` over ``workers``
    processes."""
    spec = load_sweep_spec(name)
    rob, dt = spec.base.robot, spec.base.sim.dt
    chunks = [list(range(a, min(a + CHUNK, trials))) for a in range(0, trials, CHUNK)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as ex:
        futures = [[ex.submit(_chunk, name, r, c) for c in chunks] for r in range(len(ROWS[name]))]
        rows = []
        for r, fs in enumerate(futures):
            df = pd.concat([f.result() for f in fs], ignore_index=True)
            label = _label(ROWS[name][r][0])
            value, says = region_of(ROWS[name][r], dt, rob.v_max, rob.omega_max)
            k = int(df["contact"].sum())
            lo, hi = wilson(k, trials)
            rows.append({"setting": label, "region": float(value), "says": says, "contacts": k, "ci": [lo, hi],
                         "p1": float(np.percentile(df["min_distance"], 1)), "min": float(df["min_distance"].min()),
                         "unmet": int(df["unmet_steps"].sum()), "reach": float(df["reached"].mean()),
                         "interventions": float(df["interventions"].mean())})
            print(label, says, f"{value:.3f} m", f"{k} contacts", f"{time.perf_counter() - t0:.0f} s", flush=True)
    return {"spec": name, "trials": trials, "duration": spec.base.sim.duration, "dt": dt,
            "v_max": None if math.isinf(rob.v_max) else rob.v_max,  # JSON has no infinity: None, no limit
            "omega_max": None if math.isinf(rob.omega_max) else rob.omega_max, "clip": CLIP,
            "wall": time.perf_counter() - t0, "rows": rows}


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/evaluation.md."""
    _check_view(view)
    n = results["trials"]
    out = []
    for r in results["rows"]:
        region = f"{r['region']:.3g} ({r['says']})" if r["says"] != "0" else "0"
        out.append([r["setting"], region, runs_cell(r, n),
                    f"{r['p1']:.2f} / {r['min']:.2f}", f"{r['unmet']}", f"{r['reach']:.3f}",
                    f"{r['interventions']:.1f}"])
    return table(["setting", "region [m]", "contact runs [95% CI]", "min distance p1 / min [m]", "unmet steps",
                  "reach", "intervention steps / run"], out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", choices=sorted(ROWS), default="paper-limits", help="the built-in sweep whose starts run")
    ap.add_argument("--trials", type=int, default=1000, help="starts: trials 0 .. N-1 of the spec")
    ap.add_argument("--workers", type=int, default=2, help="processes")
    add_json_option(ap)
    args = ap.parse_args()
    results = measure(args.spec, args.trials, args.workers)
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
