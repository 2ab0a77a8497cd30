"""The paper run over a grid of gains around the reproduction's: which keep the narrated events?

    python benchmarks/paper_gains.py [--kx 0.2 0.25 0.3] [--ky 0.1 0.11 0.12] [--a 0.4 0.5 0.6]

docs/reproduction.md chose ``vr = [0.2, 0.1]``, ``ll = 0.5`` for the paper
scenario. This runs ``proposed`` on the paper scenario for every ``(kx, ky,
a)`` of the grid (default: the range the page names, ``kx`` 0.2-0.3, ``ky``
0.1-0.12, ``a`` 0.4-0.6) and prints, per setting: F2's cases in order with
the time and place of each switch to l-l, contact, the closest pair, whether
both followers reach their places, and whether the run keeps the paper's
sequence (case 3, then 2, then 1) with each event within 1 s of the chosen
gains' run. The last line counts the settings without contact that reach
formation, those that keep the order of the cases, and those that also keep
each within 1 s.
"""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import replace

import formation as fm


def events(run: fm.Result) -> list[tuple[int, float, float, float]]:
    """F2's switches to l-l: (case, t, x, y)."""
    return [(int(e["case"]), float(e["t"]), float(e["x"]), float(e["y"]))
            for e in run.events if e["robot"] == "F2" and e["event"] == "switch-to-ll"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kx", type=float, nargs="+", default=[0.2, 0.25, 0.3])
    ap.add_argument("--ky", type=float, nargs="+", default=[0.1, 0.11, 0.12])
    ap.add_argument("--a", type=float, nargs="+", default=[0.4, 0.5, 0.6])
    args = ap.parse_args()
    paper = fm.load_scenario("paper")
    ref = events(fm.simulate(paper, "proposed"))
    print(f"chosen gains vr = {list(paper.gains.vr)}, ll = {list(paper.gains.ll)}: "
          + ", ".join(f"case {c} at {t:.2f} s ({x:.1f}, {y:.1f})" for c, t, x, y in ref))
    print("| kx | ky | a | F2's cases: t [s] (x, y) | contact | closest pair [m] | reached | keeps the sequence |")
    print("|---|---|---|---|---|---|---|---|")
    kept = order = clean = total = 0
    t0 = time.perf_counter()
    for kx, ky, a in itertools.product(args.kx, args.ky, args.a):
        sc = replace(paper, gains=paper.gains.replace(vr=(kx, ky), ll=(a, a)))
        run = fm.simulate(sc, "proposed")
        ev = events(run)
        s = run.summary
        same = ([c for c, *_ in ev] == [c for c, *_ in ref]
                and all(abs(t - tr) <= 1.0 for (_, t, _, _), (_, tr, _, _) in zip(ev, ref, strict=True))
                and not s["contact"])
        kept += same
        order += [c for c, *_ in ev] == [c for c, *_ in ref]
        clean += not s["contact"] and s["reached"]
        total += 1
        cells = "; ".join(f"{c}: {t:.2f} ({x:.0f}, {y:.0f})" for c, t, x, y in ev) or "none"
        print(f"| {kx:g} | {ky:g} | {a:g} | {cells} | {'yes' if s['contact'] else 'no'} | "
              f"{s['min_distance_overall']:.2f} | {'yes' if s['reached'] else 'no'} | {'yes' if same else '**no**'} |")
    print(f"{clean} of {total} settings without contact and in formation; {order} keep F2's cases in the "
          f"chosen run's order; {kept} keep them within 1 s of it, without contact ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
