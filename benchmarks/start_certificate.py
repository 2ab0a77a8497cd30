"""The cost of the start certificate: its share of a numba call, and under limits.

    python benchmarks/start_certificate.py [--repeat 3] [--against OLD_SRC]

Cells (best of ``--repeat`` each):

* ``call``: ``simulate_batch(plant, "proposed+filter", backend="numba")`` on
  the throughput benchmark's plant (B = 10,000 random starts of the paper
  scenario, library default gains, 200 steps of dt = 0.01), and
  ``formation.sim.start_of`` (the start certificate it computes) timed
  apart: its share of the call.
* ``certify_start`` and ``start_status`` on 10,000 random paper starts
  (unbounded inputs) and on 1000 random starts of
  the built-in scenario ``paper-limits`` (v_max = 5,
  omega_max = 2) and ``paper-accel`` (``unicycle-accel``): the backup
  filter computes ``certify_start`` at the start of every run.

``--against OLD_SRC`` runs every cell in a fresh interpreter once with
``PYTHONPATH=OLD_SRC`` (e.g. ``git archive <commit> src | tar -x -C /tmp/old``)
and once with this checkout's ``src``, alternating which goes first, and
prints both: on a shared machine only ratios within one run mean much. The
numba kernels are loaded (or compiled) before the timing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CELLS = (
    ("call", "paper", 10_000), ("certify_start", "paper", 10_000), ("start_status", "paper", 10_000),
    ("certify_start", "paper-limits", 1000), ("start_status", "paper-limits", 1000),
    ("certify_start", "paper-accel", 1000), ("start_status", "paper-accel", 1000),
)


def make_plant(scenario: str, B: int, steps: int = 200, seed: int = 0):
    """``B`` random starts of ``scenario`` (``paper`` with the library's default gains), ``steps`` of dt = 0.01."""
    import formation as fm
    from formation.sampling import random_starts

    if scenario == "paper":
        base = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains())
    else:
        base = fm.load_scenario(scenario)  # a built-in: paper-limits, paper-accel
    base = base.with_options(dt=0.01, duration=steps * 0.01)
    return random_starts(base, B, np.random.default_rng(seed))


def best(f, repeat: int) -> float:
    """Best wall time [s] of ``repeat`` calls of ``f``."""
    out = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t0)
    return out


def measure(what: str, scenario: str, B: int, repeat: int) -> dict:
    """One cell in this interpreter."""
    from formation.safety import certify_start, start_status
    from formation.sim import simulate_batch, start_of
    from formation.supervisor import get_supervisor

    plant = make_plant(scenario, B)
    if what == "call":
        sup = get_supervisor("proposed+filter")
        simulate_batch(make_plant(scenario, 4, 5), sup, backend="numba")  # load the kernels
        call = best(lambda: simulate_batch(plant, sup, backend="numba"), repeat)
        cert = best(lambda: start_of(plant, sup), repeat)
        return {"wall": call, "certificate": cert, "share": cert / call}
    f = certify_start if what == "certify_start" else start_status
    f(plant.take(np.arange(4)))
    return {"wall": best(lambda: f(plant), repeat)}


def measure_in(src: Path, what: str, scenario: str, B: int, repeat: int) -> dict:
    """:func:`measure` in a fresh interpreter importing ``formation`` from ``src``."""
    env = dict(os.environ, PYTHONPATH=str(src))
    cmd = [sys.executable, __file__, "--one", what, scenario, str(B), "--repeat", str(repeat)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def show(res: dict) -> str:
    """A cell's figures: wall time, and for a call the certificate's time and share."""
    if "share" in res:
        return f"{res['wall']:8.3f} s (certificate {res['certificate']:.4f} s, {100 * res['share']:4.1f}%)"
    return f"{res['wall']:8.4f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs per cell")
    ap.add_argument("--against", type=Path, default=None, help="src folder of a version to compare with")
    ap.add_argument("--one", nargs=3, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # one cell in this interpreter, JSON out (used by --against)
        what, scenario, B = args.one
        print(json.dumps(measure(what, scenario, int(B), args.repeat)))
        return
    for k, (what, scenario, B) in enumerate(CELLS):
        label = f"{what:14s} {scenario:13s} B = {B:6d}"
        if args.against is None:
            print(f"{label}  {show(measure(what, scenario, B, args.repeat))}", flush=True)
            continue
        order = [("old", args.against), ("new", ROOT / "src")]
        res = {name: measure_in(src, what, scenario, B, args.repeat) for name, src in order[:: 1 if k % 2 else -1]}
        ratio = res["old"]["wall"] / res["new"]["wall"]
        print(f"{label}  old {show(res['old'])}  new {show(res['new'])}  old/new {ratio:5.1f}", flush=True)


if __name__ == "__main__":
    main()
