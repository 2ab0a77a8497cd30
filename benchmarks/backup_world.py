"""Print the table of docs/safety.md "A turning reference under the backup filter": city-block under limits.

    python benchmarks/backup_world.py [--json PATH]

The built-in ``city-block`` (a reference driving a schedule of four streets and four left turns round a
block, the block a polygon) with ``v_max = 5``, ``omega_max = 2``, from the file's start at its own dt
(0.01 s, 180 s), under ``proposed``, ``proposed+filter`` and ``proposed+backup``: contacts robot-robot and
robot-obstacle over continuous time, the closest pair and the closest approach to the block [m], the start
certificate, whether every follower is in place at the end and when the last one got there, interventions
and the wall time. ``--json`` also writes the numbers for docs/safety.md.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from typing import Any

import formation as fm
from _docdata import add_json_option, save, table, views

SUPERVISORS = ("proposed", "proposed+filter", "proposed+backup")
LIMITS = (5.0, 2.0)
_check_view = views(None)


def measure(run: fm.Run, wall: float) -> dict[str, Any]:
    """The numbers of one row."""
    s = run.summary
    times = [t for t in s["time_to_formation"].values() if t is not None]
    return {
        "contact": s["contact"], "min_distance_overall": s["min_distance_overall"],
        "obstacle_contact": s["obstacle_contact"], "obstacle_clearance_overall": s["obstacle_clearance_overall"],
        "start_certificate": s["start_certificate"], "reached": s["reached"],
        "last_in_place": max(times) if s["reached"] and times else None,
        "interventions": s.get("interventions"), "wall": round(wall, 1),
    }


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/safety.md."""
    _check_view(view)
    rows = []
    for row in results["rows"]:
        m = row["numbers"]
        rows.append([f"`{row['supervisor']}`", "**yes**" if m["contact"] else "no", f"{m['min_distance_overall']:.2f}",
                     "**yes**" if m["obstacle_contact"] else "no", f"{m['obstacle_clearance_overall']:.2f}",
                     m["start_certificate"], "yes" if m["reached"] else "**no**",
                     "-" if m["last_in_place"] is None else f"{m['last_in_place']:.1f}",
                     "-" if m["interventions"] is None else str(m["interventions"]), f"{m['wall']:.0f}"])
    return table(["supervisor", "contact", "closest pair [m]", "obstacle contact", "closest to the block [m]",
                  "start certificate", "in place at the end", "last in place [s]", "interventions", "wall [s]"],
                 rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_json_option(ap)
    args = ap.parse_args()
    sc = fm.load_scenario("city-block")
    v_max, omega_max = LIMITS
    sc = replace(sc, robot=sc.robot.replace(v_max=v_max, omega_max=omega_max))
    rows = []
    for sup in SUPERVISORS:
        t0 = time.perf_counter()
        run = fm.simulate(sc, sup)
        rows.append({"supervisor": sup, "numbers": measure(run, time.perf_counter() - t0)})
        print(sup, "done", flush=True)
    results = {"scenario": "city-block", "dt": sc.sim.dt, "duration": sc.sim.duration,
               "limits": {"v_max": v_max, "omega_max": omega_max}, "rows": rows}
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
