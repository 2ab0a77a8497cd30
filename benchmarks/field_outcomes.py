"""Print the table of docs/evaluation.md "An obstacle field": how far from their places the followers end.

    python benchmarks/field_outcomes.py out/sweep-field [--json PATH]

From a finished field sweep's ``results.parquet`` (``formation sweep field``), for every supervisor: the
runs whose farthest follower ends within 0.5 m of its place (reached), within 2 m and within 5 m, the runs
that leave a follower more than 50 m from its place (lost: held at an obstacle while the team drives on), the
runs with a contact of either kind, and the median time to formation of the runs that reach. ``--json`` also
writes the numbers for docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import pandas as pd

from _docdata import add_json_option, number, save, table, views

#: The distances [m] of the farthest follower from its place at the end that the table counts runs within.
WITHIN = (0.5, 2.0, 5.0)
#: Farther than this [m] at the end: a follower lost.
LOST = 50.0
_check_view = views(None)


def measure(df: pd.DataFrame) -> list[dict[str, Any]]:
    """One row per supervisor, in the sweep's order."""
    rows = []
    for sup, part in df.groupby("supervisor", sort=False):
        err = part["formation_error_final_max"].to_numpy(float)
        lost = part[part["formation_error_final_max"] > LOST]
        ttf = part.loc[part["reached"].astype(bool), "time_to_formation"]
        rows.append({
            "supervisor": str(sup), "runs": len(part),
            "within": {f"{w:g}": int((err < w).sum()) for w in WITHIN},
            "lost": len(lost), "lost_trials": [int(t) for t in lost["trial"].sort_values()],
            "contact": int(part["contact"].astype(bool).sum()),
            "obstacle_contact": int(part["obstacle_contact"].astype(bool).sum()),
            "median_time_to_formation": number(float(ttf.median())) if len(ttf) else None,
        })
    return rows


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/evaluation.md."""
    _check_view(view)
    rows = []
    for r in results["rows"]:
        n = r["runs"]
        ttf = r["median_time_to_formation"]
        rows.append([f"`{r['supervisor']}`", str(n), *(f"{r['within'][f'{w:g}']} of {n}" for w in WITHIN),
                     f"{r['lost']} of {n}", str(r["contact"]), str(r["obstacle_contact"]),
                     "-" if ttf is None else f"{ttf:.1f}"])
    return table(["supervisor", "runs", *(f"in {w:g} m at the end" for w in WITHIN), f"a follower > {LOST:g} m away",
                  "contact runs", "obstacle contact runs", "median time to formation [s]"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="a finished field sweep's folder (holds results.parquet)")
    add_json_option(ap)
    args = ap.parse_args()
    df = pd.read_parquet(args.sweep / "results.parquet")
    record = args.sweep / "sweep.json"
    order = json.loads(record.read_text(encoding="utf-8"))["supervisors"] if record.is_file() else []
    order += [s for s in dict.fromkeys(df["supervisor"]) if s not in order]
    df["supervisor"] = pd.Categorical(df["supervisor"], categories=order)
    results = {"sweep": args.sweep.name, "rows": measure(df.sort_values(["supervisor", "trial"]))}
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
