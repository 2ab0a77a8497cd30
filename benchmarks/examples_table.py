"""Print the example-scenario table of docs/supervisors.md.

    python benchmarks/examples_table.py [--json PATH]

Each built-in example scenario under every supervisor: contact / closest
pair [m] / switches / every follower in place at the end. ``--json`` also
writes the numbers for docs/supervisors.md ("Example scenarios").
"""

from __future__ import annotations

import argparse
from typing import Any

import formation as fm
from _docdata import add_json_option, save, table, views

#: The built-in example scenarios (their results are keyed by file name, NAME.toml).
EXAMPLES = ("case1", "case2", "case3", "case4", "figure6", "target-near-line", "wedge5")
SUPERVISORS = ("proposed", "baseline", "vr-only")
#: What each example sets up (the table's second column).
GEOMETRY = {
    "case1.toml": "F1 20 m ahead of R on its path, its place behind-right of R: falling back it meets R",
    "case2.toml": "F1 20 m behind R (> 4(D+d)); F2 must cross between them",
    "case3.toml": "F1 only 12 m behind R; F2 crosses from R's right to its left: rear route",
    "case4.toml": "F2 meets R (case 1), then R and F1 together (case 4)",
    "figure6.toml": "the paper's Figure 6: F1 behind R facing backwards; its VR swings it into R",
    "target-near-line.toml": "F2's place 1.4 m across the line from R to F1's place, F2 starts on the far side",
    "wedge5.toml": "five robots (reference at (100, 0), 2.5 m/s, 60 s): four followers from scattered starts into a V",
}
_check_view = views(None)


def measure(summary: dict[str, Any]) -> dict[str, Any]:
    """The numbers of one cell."""
    return {k: summary[k] for k in ("contact", "min_distance_overall", "switches", "reached")}


def cell(s: dict[str, Any]) -> str:
    contact = "**contact**" if s["contact"] else "no"
    reached = "yes" if s["reached"] else "**no**"
    return f"{contact} / {s['min_distance_overall']:.2f} / {s['switches']} / {reached}"


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/supervisors.md."""
    _check_view(view)
    return table(["file", "geometry", *SUPERVISORS],
                 [[f"`{name}`", GEOMETRY.get(name, ""), *(cell(row[s]) for s in SUPERVISORS)]
                  for name, row in results["files"].items()])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_json_option(ap)
    args = ap.parse_args()
    files = {}
    for name in EXAMPLES:
        sc = fm.load_scenario(name)
        files[f"{name}.toml"] = {sup: measure(fm.simulate(sc, sup).summary) for sup in SUPERVISORS}
        print(name, "done", flush=True)
    results = {"files": files}
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
