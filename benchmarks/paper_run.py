"""The paper scenario under every supervisor: events, distances, figures and wall times for the docs.

    python benchmarks/paper_run.py [--repeat 1] [--json PATH]

* ``vr-only``, ``baseline`` and ``proposed`` run through the command line
  (``formation run paper --supervisor NAME --out DIR``, 40 s at dt = 0.01);
  their ``trajectories.png`` and ``distances.png`` are copied to
  ``docs/figures/paper-NAME-trajectories.png`` and ``-distances.png`` (with
  ``--json``), and their summaries and F2's events are kept.
* ``proposed`` at dt = 0.001 (``formation run paper --dt 0.001``): its events.
* ``proposed``, ``cbf`` (also with ``solver = "qpsolvers"``) and ``orca``
  (also with ``solver = "pyrvo"``) through ``formation.simulate``, wall time
  the best of ``--repeat`` runs; and ``proposed``, ``cbf``, ``orca`` with
  actuator limits (``[robot] v_max = 5``, ``omega_max = 2``).

Prints the tables of docs/reproduction.md ("Side by side", "The baseline and
VR tracking alone on the same start") and docs/supervisors.md ("Measured
behaviour"); ``--json`` also writes the numbers and the figures.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import formation as fm
from _docdata import ROOT, add_json_option, number, save, table, views
from formation.comparators.cbf import CBF, CBFParams
from formation.comparators.orca import ORCA, ORCAParams
from formation.io import read_run

FIGURES = ROOT / "docs" / "figures"
CLI_SUPERVISORS = ("vr-only", "baseline", "proposed")
#: The comparators' rows of docs/supervisors.md: label -> supervisor.
COMPARATORS: dict[str, Any] = {
    "`proposed`": "proposed",
    "`cbf`": "cbf",
    "`cbf` (qpsolvers, OSQP)": CBF(CBFParams(solver="qpsolvers")),
    "`orca`": "orca",
    "`orca` (pyrvo)": ORCA(ORCAParams(solver="pyrvo")),
}
LIMITED = ("proposed", "cbf", "orca")
#: Section 5's narration of F2's three meetings: (paper's words, time [s], place).
PAPER = (
    ("F2 meets F1 near (100, -20) at about 2.5 s; rear route (case 3, Figure 9); F2 gets to its target's side of "
     "line F1-R, back to VR", 2.5, (100.0, -20.0)),
    ("meets F1 again near (100, -20) at the 6th second; case 2 (Figure 8)", 6.0, (100.0, -20.0)),
    ("meets the reference near (130, 0) at the 14th second; case 1 (Figure 7)", 14.0, (130.0, 0.0)),
)
_check_view = views("events", "supervisors", "comparators", "limits", "dt", "figure-proposed", "figure-baseline")


def _f2_events(run: Any) -> list[dict[str, Any]]:
    """F2's switches to l-l, each with the time it went back to VR (``None``: never)."""
    out: list[dict[str, Any]] = []
    for e in run.events:
        if e["robot"] != "F2":
            continue
        if e["event"] == "switch-to-ll":
            out.append({k: e[k] for k in ("t", "case", "leader1", "leader2", "l13d", "l23d", "x", "y", "other")})
            out[-1]["vr"] = None
        elif e["event"] == "switch-to-vr" and out and out[-1]["vr"] is None:
            out[-1]["vr"] = [e["t"], e["x"], e["y"]]
    return out


def _summary(s: dict[str, Any]) -> dict[str, Any]:
    keys = ("contact", "min_distance", "min_distance_time", "switches", "switches_per_robot",
            "formation_error_final", "time_to_formation", "reached", "duration")
    return {k: s[k] for k in keys}


def cli_runs(out: Path | None) -> dict[str, Any]:
    """vr-only, baseline and proposed through ``formation run``; figures copied into ``out`` (if given)."""
    runs = {}
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    with tempfile.TemporaryDirectory() as tmp:
        for sup in CLI_SUPERVISORS:
            folder = Path(tmp) / sup
            subprocess.run([sys.executable, "-m", "formation", "run", "paper", "--supervisor", sup,
                            "--out", str(folder)], check=True, env=env, stdout=subprocess.DEVNULL)
            run = read_run(folder)
            runs[sup] = {"summary": _summary(run.summary), "events": _f2_events(run)}
            if out is not None:
                for fig in ("trajectories", "distances"):
                    shutil.copyfile(folder / f"{fig}.png", out / f"paper-{sup}-{fig}.png")
    return runs


def timed(sc: fm.Scenario, sup: Any, repeat: int) -> dict[str, Any]:
    """One simulated run's summary and the best wall time of ``repeat``."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run = fm.simulate(sc, sup)
        best = min(best, time.perf_counter() - t0)
    return {"summary": _summary(run.summary), "wall": best}


def _clean(x: Any) -> Any:
    """The summary as JSON: NaN and infinity become ``None``."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return number(x) if isinstance(x, float) else x


def _leader(name: str) -> str:
    return "P_x" if name.startswith("Px-") else name


def _event_cell(e: dict[str, Any] | None, paper: tuple[str, float, tuple[float, float]]) -> str:
    if e is None:
        return "no such meeting"
    _, tp, (xp, yp) = paper
    late = e["t"] - tp
    off = math.hypot(e["x"] - xp, e["y"] - yp)
    vr = e["vr"]
    back = f"back to VR at {vr[0]:.2f} s at ({vr[1]:.1f}, {vr[2]:.1f})" if vr else "never back to VR"
    when = "after" if late >= 0 else "before"
    return (f"F2 meets {e['other']} at ({e['x']:.1f}, {e['y']:.1f}) at **{e['t']:.2f} s** ({abs(late):.2f} s "
            f"{when} the paper's time, {off:.1f} m from its place); **case {e['case']}**, "
            f"leaders {_leader(e['leader1'])} and {_leader(e['leader2'])}, lengths {e['l13d']:.4g} and "
            f"{e['l23d']:.4g}; {back}")


def _closest(s: dict[str, Any]) -> tuple[str, float]:
    pair = min(s["min_distance"], key=s["min_distance"].get)
    return pair, s["min_distance"][pair]


def _events_table(results: dict[str, Any]) -> str:
    run = results["cli"]["proposed"]
    s, ev = run["summary"], run["events"]
    rows = [[f"{('1st', '2nd', '3rd')[i]} event", p[0], _event_cell(ev[i] if i < len(ev) else None, p)]
            for i, p in enumerate(PAPER)]
    if len(ev) > len(PAPER):
        rows.append(["later", "none", "; ".join(f"case {e['case']} at {e['t']:.2f} s" for e in ev[len(PAPER):])])
    ttf, err = s["time_to_formation"]["F2"], s["formation_error_final"]["F2"]
    f1 = s["switches_per_robot"]["F1"]
    end = (f"F2 within 0.5 m of its place from {ttf:.1f} s on" if ttf is not None else "F2 never in place") + \
        f", {err:.2f} m at {s['duration']:g} s; " + ("F1 never switches" if f1 == 0 else f"F1 switches {f1} times")
    pairs = sorted(s["min_distance"], key=s["min_distance"].get)
    closest = ", ".join(f"{p} {s['min_distance'][p]:.2f} m at {s['min_distance_time'][p]:.2f} s" for p in pairs[:2])
    rows.append(["end", "F2 reaches its place", end])
    rows.append(["collisions", "none", f"{'contact' if s['contact'] else 'no contact'} (closest pairs: {closest}; "
                                       "contact is < 6 m)"])
    return table(["", "paper (Section 5 text)", "ours (`formation run paper`, dt = 0.01)"], rows)


def _pairs(s: dict[str, Any]) -> str:
    return ", ".join(f"{s['min_distance'][p]:.2f}" for p in ("R-F1", "R-F2", "F1-F2"))


def _ttf(s: dict[str, Any]) -> str:
    return ", ".join("never" if s["time_to_formation"][f] is None else f"{s['time_to_formation'][f]:.1f}"
                     for f in ("F1", "F2"))


def _err(s: dict[str, Any]) -> str:
    return ", ".join(f"{s['formation_error_final'][f]:.2f}" for f in ("F1", "F2"))


def render(results: dict[str, Any], view: str | None) -> str:
    """One of the views of the module docstring's tables (``events``, ``supervisors``, ...), or the figures."""
    _check_view(view)
    yes = {True: "yes", False: "no"}
    if view == "events":
        return _events_table(results)
    if view == "supervisors":
        rows = []
        for sup in CLI_SUPERVISORS:
            s = results["cli"][sup]["summary"]
            pair, dist = _closest(s)
            rows.append([f"`{sup}`", yes[s["contact"]], f"{pair} {dist:.2f} m", str(s["switches"]),
                         f"{s['formation_error_final']['F2']:.2f} m"])
        return table(["supervisor", "contact", "closest pair", "switches", "F2's error at 40 s"], rows)
    if view == "comparators":
        return table(["supervisor", "contact", "min distance [m] (R-F1, R-F2, F1-F2)", "time to formation F1, F2 [s]",
                      "final error F1, F2 [m]", "wall [s]"],
                     [[label, yes[r["summary"]["contact"]], _pairs(r["summary"]), _ttf(r["summary"]),
                       _err(r["summary"]), f"{r['wall']:.1f}"] for label, r in results["comparators"].items()])
    if view == "limits":
        return table(["supervisor (`v_max = 5`, `omega_max = 2`)", "contact", "min distance [m] (R-F1, R-F2, F1-F2)",
                      "time to formation F1, F2 [s]", "final error F1, F2 [m]"],
                     [[f"`{sup}`", yes[s["contact"]], _pairs(s), _ttf(s), _err(s)]
                      for sup, s in results["limits"].items()])
    if view == "dt":
        ev, s = results["dt_0.001"]["events"], results["dt_0.001"]["summary"]
        pair, dist = _closest(s)
        return table(["dt [s]", "F2's cases: t [s]", "closest pair [m]", "contact"],
                     [[f"{dt:g}", ", ".join(f"{e['case']}: {e['t']:.3f}" for e in evs), f"{p} {d:.2f}",
                       yes[ss["contact"]]]
                      for dt, evs, (p, d), ss in ((0.01, results["cli"]["proposed"]["events"],
                                                   _closest(results["cli"]["proposed"]["summary"]),
                                                   results["cli"]["proposed"]["summary"]),
                                                  (0.001, ev, (pair, dist), s))])
    sup = view.removeprefix("figure-")
    if sup == "proposed":
        return ("![Figure 10](figures/paper-proposed-trajectories.png)\n"
                "![Figure 11](figures/paper-proposed-distances.png)")
    return f"![{sup}](figures/paper-{sup}-trajectories.png)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="wall time: best of this many runs")
    add_json_option(ap)
    args = ap.parse_args()
    paper = fm.load_scenario("paper")
    results: dict[str, Any] = {"cli": cli_runs(FIGURES if args.json is not None else None)}
    fine = fm.simulate(paper.with_options(dt=0.001), "proposed")
    results["dt_0.001"] = {"summary": _summary(fine.summary), "events": _f2_events(fine)}
    results["comparators"] = {label: timed(paper, sup, args.repeat) for label, sup in COMPARATORS.items()}
    limited = replace(paper, robot=paper.robot.replace(v_max=5.0, omega_max=2.0))
    results["limits"] = {sup: _summary(fm.simulate(limited, sup).summary) for sup in LIMITED}
    results = _clean(results)
    for view in ("events", "supervisors", "dt", "comparators", "limits"):
        print(render(results, view), end="\n\n")
    if args.json is not None:
        figures = [FIGURES / f"paper-{s}-{f}.png" for s in CLI_SUPERVISORS for f in ("trajectories", "distances")]
        save(args.json, results, figures)


if __name__ == "__main__":
    main()
