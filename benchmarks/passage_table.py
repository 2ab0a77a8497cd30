"""Print the passage table of docs/formations.md: the built-in corridor under every supervisor.

    python benchmarks/passage_table.py [--json PATH]

Five robots through a 20 m gap (built-in ``corridor``: wedge -> column ->
wedge). Each supervisor runs it as shipped (no actuator limits) and the
safety filters also with ``v_max = 5``, ``omega_max = 2`` (the scenario
``examples/scenarios/corridor.toml``, whose own supervisor is
``proposed+backup``): contacts robot-robot
and robot-obstacle (continuous time), the closest pair and the closest
approach to an obstacle [m], formation changes, the time through the
passage (from the first body reaching the gap to the last leaving it) and
whether every follower is in place at the end. ``--json`` also writes the
numbers for docs/formations.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import formation as fm
from _docdata import add_json_option, save, table, views

SUPERVISORS = ("vr-only", "proposed", "proposed+filter", "baseline", "cbf", "orca")
#: Runs with actuator limits (v_max, omega_max): the example file's.
LIMITED = ("proposed+filter", "proposed+backup")
LIMITS = (5.0, 2.0)
EXAMPLE = Path(__file__).parents[1] / "examples" / "scenarios" / "corridor.toml"
_check_view = views(None)


def through(run: fm.Run) -> float | None:
    """Seconds from the first body reaching the gap to the last one leaving it (None: not all through)."""
    sc = run.scenario
    assert sc is not None
    xs = [v[0] for o in sc.obstacles if o.vertices for v in o.vertices]
    x0, x1 = min(xs), max(xs)
    D = sc.robot.D
    x = run.pose[..., 0]
    entered = np.flatnonzero((x + D >= x0).any(axis=1))
    left = (x - D >= x1).all(axis=1)
    if not len(entered) or not left.any():
        return None
    return float(run.t[np.flatnonzero(left)[0]] - run.t[entered[0]])


def measure(run: fm.Run) -> dict[str, Any]:
    """The numbers of one row."""
    s = run.summary
    return {
        "contact": s["contact"], "min_distance_overall": s["min_distance_overall"],
        "obstacle_contact": s["obstacle_contact"], "obstacle_clearance_overall": s["obstacle_clearance_overall"],
        "formation_changes": s["formation_changes"], "through": through(run), "reached": s["reached"],
        "interventions": s["interventions"],
    }


def cell(flag: bool) -> str:
    return "**yes**" if flag else "no"


def render(results: dict[str, Any], view: str | None) -> str:
    """The table of docs/formations.md."""
    _check_view(view)
    rows = []
    for row in results["rows"]:
        m = row["numbers"]
        through_s = "not through" if m["through"] is None else f"{m['through']:.1f}"
        rows.append([f"`{row['supervisor']}`", row["limits"], cell(m["contact"]), f"{m['min_distance_overall']:.2f}",
                     cell(m["obstacle_contact"]), f"{m['obstacle_clearance_overall']:.2f}",
                     str(m["formation_changes"]), through_s, "yes" if m["reached"] else "**no**",
                     str(m["interventions"])])
    return table(["supervisor", "limits", "contact", "closest pair [m]", "obstacle contact", "closest to an "
                  "obstacle [m]", "changes", "through the gap [s]", "in place at the end", "interventions"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_json_option(ap)
    args = ap.parse_args()
    sc = fm.load_scenario("corridor")
    v_max, omega_max = LIMITS
    limited = fm.load_scenario(EXAMPLE)
    assert (limited.robot.v_max, limited.robot.omega_max) == LIMITS, "the example's limits"
    rows = []
    for sup in SUPERVISORS:
        rows.append({"supervisor": sup, "limits": "none", "numbers": measure(fm.simulate(sc, sup))})
        print(sup, "done", flush=True)
    for sup in LIMITED:
        rows.append({"supervisor": sup, "limits": f"v_max = {v_max:g}, omega_max = {omega_max:g}",
                     "numbers": measure(fm.simulate(limited, sup))})
        print(sup, "with limits done", flush=True)
    results = {"scenario": "corridor", "dt": sc.sim.dt, "duration": sc.sim.duration, "rows": rows}
    print(render(results, None))
    if args.json is not None:
        save(args.json, results)


if __name__ == "__main__":
    main()
