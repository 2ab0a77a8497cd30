"""The paper run over a grid of gains around the reproduction's: which keep the narrated events?

    python benchmarks/paper_gains.py [--kx 0.2 0.25 0.3] [--ky 0.1 0.11 0.12] [--a 0.4 0.5 0.6]
                                     [--setting KX,KY,A ...] [--json PATH]

docs/reproduction.md chose ``vr = [0.2, 0.1]``, ``ll = 0.5`` for the paper
scenario (``benchmarks/paper_gain_search.py`` is the search behind it). This
runs ``proposed`` on the paper scenario for every ``(kx, ky, a)`` of the grid
(default: the neighbourhood the page names, ``kx`` 0.2-0.3, ``ky`` 0.1-0.12,
``a`` 0.4-0.6), or for each ``--setting`` instead, and prints, per setting:
F2's cases in order with the time and place of each switch to l-l, contact,
the closest pair, whether both followers reach their places, and whether the
run keeps the paper's sequence (case 3, then 2, then 1) with each event
within 1 s of the chosen gains' run. The last line counts the settings
without contact that reach formation, those that keep the order of the
cases, and those that also keep each within 1 s. ``--json`` also writes the
rows for docs/reproduction.md.
"""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import replace
from typing import Any

import formation as fm
from _docdata import add_json_option, save, table, views

_check_view = views(None, "events")


def events(run: fm.Result) -> list[tuple[int, float, float, float]]:
    """F2's switches to l-l: (case, t, x, y)."""
    return [(int(e["case"]), float(e["t"]), float(e["x"]), float(e["y"]))
            for e in run.events if e["robot"] == "F2" and e["event"] == "switch-to-ll"]


def keeps(ev: list[list[float]], ref: list[list[float]]) -> bool:
    """The same cases as ``ref``, in the same order, each within 1 s of it."""
    return [c for c, *_ in ev] == [c for c, *_ in ref] and all(
        abs(e[1] - r[1]) <= 1.0 for e, r in zip(ev, ref, strict=True))


def measure(paper: fm.Scenario, kx: float, ky: float, a: float) -> dict[str, Any]:
    """``proposed`` on the paper scenario with these gains."""
    run = fm.simulate(replace(paper, gains=paper.gains.replace(vr=(kx, ky), ll=(a, a))), "proposed")
    s = run.summary
    return {"kx": kx, "ky": ky, "a": a, "events": [list(e) for e in events(run)], "contact": bool(s["contact"]),
            "closest": float(s["min_distance_overall"]), "reached": bool(s["reached"])}


def _cases(r: dict[str, Any]) -> str:
    return "; ".join(f"{int(c)}: {t:.2f} ({x:.1f}, {y:.1f})" for c, t, x, y in r["events"]) or "none"


def render(results: dict[str, Any], view: str | None) -> str:
    """The grid's table and counts (``None``), or the settings' events without the comparison (``events``)."""
    _check_view(view)
    rows, ref = results["rows"], results["chosen"]["events"]
    yes = {True: "yes", False: "no"}
    if view == "events":
        return table(["kx", "ky", "a", "F2's cases: t [s] (x, y)", "contact", "closest pair [m]", "reached"],
                     [[f"{r['kx']:g}", f"{r['ky']:g}", f"{r['a']:g}", _cases(r), yes[r["contact"]],
                       f"{r['closest']:.2f}", yes[r["reached"]]] for r in rows])
    same = [keeps(r["events"], ref) and not r["contact"] for r in rows]
    out = table(["kx", "ky", "a", "F2's cases: t [s] (x, y)", "contact", "closest pair [m]", "reached",
                 "keeps the sequence"],
                [[f"{r['kx']:g}", f"{r['ky']:g}", f"{r['a']:g}", _cases(r), yes[r["contact"]], f"{r['closest']:.2f}",
                  yes[r["reached"]], "yes" if k else "**no**"] for r, k in zip(rows, same, strict=True)])
    clean = sum(not r["contact"] and r["reached"] for r in rows)
    order = sum([c for c, *_ in r["events"]] == [c for c, *_ in ref] for r in rows)
    return (out + f"\n\n{clean} of {len(rows)} settings run without contact and reach formation; {order} keep F2's "
            f"cases in the chosen run's order; {sum(same)} keep each within 1 s of it, without contact.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kx", type=float, nargs="+", default=[0.2, 0.25, 0.3])
    ap.add_argument("--ky", type=float, nargs="+", default=[0.1, 0.11, 0.12])
    ap.add_argument("--a", type=float, nargs="+", default=[0.4, 0.5, 0.6])
    ap.add_argument("--setting", action="append", default=[], metavar="KX,KY,A",
                    help="run these gains instead of the grid (repeatable)")
    add_json_option(ap)
    args = ap.parse_args()
    paper = fm.load_scenario("paper")
    chosen = measure(paper, *paper.gains.vr, paper.gains.ll[0])
    print(f"chosen gains vr = {list(paper.gains.vr)}, ll = {list(paper.gains.ll)}: {_cases(chosen)}")
    settings = [tuple(float(x) for x in s.split(",")) for s in args.setting]
    if any(len(s) != 3 for s in settings):
        ap.error("--setting: expected KX,KY,A")
    settings = settings or list(itertools.product(args.kx, args.ky, args.a))
    t0 = time.perf_counter()
    rows = [measure(paper, *s) for s in settings]
    results = {"chosen": chosen, "rows": rows}
    print(render(results, "events" if args.setting else None))
    print(f"({time.perf_counter() - t0:.1f} s)")
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
