"""The search for the paper run's gains: every (kx, ky, a) of a grid, scored against the paper's narration.

    python benchmarks/paper_gain_search.py [--kx ...] [--ky ...] [--a ...] [--top 10] [--json PATH]

The paper gives no gains. This runs ``proposed`` on the paper scenario
(``formation run paper``: 40 s at dt = 0.01) for every ``vr = [kx, ky]``,
``ll = a`` of the grid (default: ``kx`` and ``ky`` 0.1-0.7, ``a`` 0.3-2), all
settings in one batch (``simulate_batch``), and scores each run against the
three events Section 5 narrates for F2:

==========  =====  ===========  =================
event       case   paper time   paper place
==========  =====  ===========  =================
1st         3      2.5 s        near (100, -20)
2nd         2      6 s          near (100, -20)
3rd         1      14 s         near (130, 0)
==========  =====  ===========  =================

A run is *admissible* when it has no contact, both followers reach their
places, F1 never switches and F2's switches to l-l are exactly cases 3, 2,
1 in that order. Its *score* is the sum over the three events of the time
error plus the place error divided by the reference's speed (2.5 m/s: a
place error counted as the time the reference takes to drive it), in
seconds; lower is better. Prints the ``--top`` admissible settings, how many
are admissible, and the rank of the scenario's own gains (the reproduction's
``vr = [0.2, 0.1]``, ``ll = 0.5``). ``--json`` also writes them for
docs/reproduction.md.
"""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import replace
from typing import Any

import numpy as np

import formation as fm
from _docdata import add_json_option, save, table, views
from formation.events import EVENT_KINDS
from formation.sim import simulate_batch

#: Section 5's three events for F2: (case, time [s], place (x, y) [m]).
PAPER_EVENTS = ((3, 2.5, (100.0, -20.0)), (2, 6.0, (100.0, -20.0)), (1, 14.0, (130.0, 0.0)))
KX = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7]
A = [0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.5, 2.0]
_check_view = views(None)


def switches(br: Any, robot: int) -> list[list[tuple[int, float, float, float]]]:
    """Each scenario's switches to l-l of one robot: (case, t, x, y)."""
    ev = br.events
    out: list[list[tuple[int, float, float, float]]] = [[] for _ in range(br.plant.B)]
    ll = EVENT_KINDS.index("switch-to-ll")
    for b, r, k, c, t, x, y in zip(ev.batch, ev.robot, ev.kind, ev.case, ev.t, ev.x, ev.y, strict=True):
        if r == robot and k == ll:
            out[b].append((int(c), float(t), float(x), float(y)))
    return out


def score(ev: list[tuple[int, float, float, float]], speed: float) -> float:
    """Time error plus place error / ``speed`` over the three events [s] (cases assumed 3, 2, 1)."""
    return sum(abs(t - tp) + float(np.hypot(x - xp, y - yp)) / speed
               for (_, t, x, y), (_, tp, (xp, yp)) in zip(ev, PAPER_EVENTS, strict=True))


def search(kx: list[float], ky: list[float], a: list[float]) -> dict[str, Any]:
    """Every setting of the grid in one batch: admissible ones with their scores."""
    paper = fm.load_scenario("paper")
    grid = list(itertools.product(kx, ky, a))
    plant = paper.to_plant().repeat(len(grid))
    g = np.array(grid)
    plant = replace(plant, k_vr=g[:, :2].copy(), k_ll=np.repeat(g[:, 2:], 2, axis=1))
    br = simulate_batch(plant, "proposed")
    f1, f2 = switches(br, 1), switches(br, 2)
    m = br.metrics
    speed = float(paper.reference.velocity[0])
    chosen = (*paper.gains.vr, paper.gains.ll[0])
    rows = []
    for i, (kx_, ky_, a_) in enumerate(grid):
        ok = (not m.contact[i] and bool(m.reached[i]) and not f1[i] and [c for c, *_ in f2[i]] == [3, 2, 1])
        if ok:
            rows.append({"kx": kx_, "ky": ky_, "a": a_, "events": [list(e) for e in f2[i]],
                         "score": score(f2[i], speed), "closest": float(m.pair_min[i]),
                         "chosen": bool(np.allclose((kx_, ky_, a_), chosen))})
    rows.sort(key=lambda r: r["score"])
    return {"grid": {"kx": kx, "ky": ky, "a": a}, "settings": len(grid),
            "contacts": int(m.contact.sum()), "chosen": list(chosen), "admissible": rows}


def render(results: dict[str, Any], view: str | None) -> str:
    """The ``--top`` admissible settings and the chosen one's rank."""
    _check_view(view)
    top = results["top"]
    rows = results["admissible"]
    rank = next((i for i, r in enumerate(rows) if r["chosen"]), None)
    shown = [(i, r) for i, r in enumerate(rows) if i < top or i == rank]
    cells = [[str(i + 1), f"{r['kx']:g}", f"{r['ky']:g}", f"{r['a']:g}",
              "; ".join(f"{int(c)}: {t:.2f} ({x:.1f}, {y:.1f})" for c, t, x, y in r["events"]),
              f"{r['closest']:.2f}", f"{r['score']:.2f}"] for i, r in shown]
    cells = [[f"**{c}**" for c in cell] if r["chosen"] else cell for cell, (_, r) in zip(cells, shown, strict=True)]
    g = results["grid"]
    out = table(["rank", "kx", "ky", "a", "F2's cases: t [s] (x, y)", "closest pair [m]", "score [s]"], cells)
    where = (f"the scenario's gains ({', '.join(f'{x:g}' for x in results['chosen'])}) rank {rank + 1}"
             if rank is not None else "the scenario's gains are not admissible")
    grid = "; ".join(f"`{k}` in {', '.join(f'{x:g}' for x in g[k])}" for k in ("kx", "ky", "a"))
    return (out + f"\n\n{results['settings']} settings ({grid}): {results['contacts']} end in contact, "
            f"{len(rows)} are admissible; {where}.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kx", type=float, nargs="+", default=KX)
    ap.add_argument("--ky", type=float, nargs="+", default=KX)
    ap.add_argument("--a", type=float, nargs="+", default=A)
    ap.add_argument("--top", type=int, default=10)
    add_json_option(ap)
    args = ap.parse_args()
    t0 = time.perf_counter()
    results = {**search(args.kx, args.ky, args.a), "top": args.top}
    print(render(results, None))
    print(f"({time.perf_counter() - t0:.1f} s)")
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
