"""The backup filter's escape rule on paper-accel starts: reach and contacts for settings of ``[supervisor.backup]``.

    python benchmarks/backup_escape.py --trials 1000 1500 [--set escape_for=6] [--set escape_after=1]
                                       [--spec paper-accel] [--chunk 125]

Runs ``proposed+backup`` on trials ``LO..HI`` of the spec (its draw, seed and
60 s; the same plants as ``formation sweep``: ``draw_trials``,
``apply_draws``) with the default ``BackupParams`` and with each ``--set``
(one changed field each), and prints, per setting and chunk, the runs that
reach formation, the runs with contact and the starts the certificate finds
infeasible. docs/evaluation.md ("Acceleration limits") quotes
``--trials 1000 1500 --set escape_for=6``: trials 0-999 are those the
setting was chosen on, 1000-1499 are held out.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from formation.safety import BackupFilter, BackupParams
from formation.sim import simulate_batch
from formation.sweep import apply_draws, draw_trials, load_sweep_spec

SPEC = "paper-accel"  # a built-in sweep spec (formation scenarios lists them), or a file


def setting(text: str) -> tuple[str, BackupParams]:
    """``KEY=VALUE`` as its label and the parameters with that one field changed."""
    key, _, value = text.partition("=")
    return text, BackupParams(**{key: float(value)})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, nargs=2, default=[1000, 1500], metavar=("LO", "HI"))
    ap.add_argument("--set", dest="sets", action="append", default=[], help="KEY=VALUE of [supervisor.backup]")
    ap.add_argument("--spec", default=SPEC)
    ap.add_argument("--chunk", type=int, default=125)
    args = ap.parse_args()
    lo, hi = args.trials
    spec = load_sweep_spec(args.spec)
    spec = dataclasses.replace(spec, trials=max(hi, spec.trials))
    draws = draw_trials(spec)
    base = spec.base.to_plant()
    print(f"proposed+backup, trials {lo}-{hi - 1} of {Path(args.spec).stem}, {spec.base.sim.duration:g} s")
    for label, params in [("default", BackupParams()), *map(setting, args.sets)]:
        reached = contact = infeasible = n = 0
        t0 = time.perf_counter()
        for a in range(lo, hi, args.chunk):
            ks = list(range(a, min(a + args.chunk, hi)))
            m = simulate_batch(apply_draws(base, [draws[k] for k in ks]), BackupFilter("proposed", params)).metrics
            reached += int(m.reached.sum())
            contact += int(m.contact.sum())
            infeasible += int((m.start == "infeasible").sum())
            n += len(ks)
            print(f"{label:20s} trials {lo}-{ks[-1]}: reached {reached}/{n}, contact {contact}, "
                  f"infeasible {infeasible} ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
