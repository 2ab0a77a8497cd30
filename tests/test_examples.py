"""The built-in example scenarios (``formation/scenarios/``) do what their comments say.

Each file is simulated once per supervisor. Files with the same robots and
time grid are stacked into one batch (``simulate_batch``), so the whole
module costs a handful of simulation runs.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

import formation as fm
from formation.sim import simulate_batch
from formation.supervisor.base import supervisor_problem

EXAMPLES = Path(fm.__file__).parent / "scenarios"
FILES = ("case1", "case2", "case3", "case4", "figure6", "target-near-line", "wedge5")
MANY = {"wedge5": 4}  # files with more followers than the paper's two
CASE_FILES = {"case1": 1, "case2": 2, "case3": 3, "case4": 4}
MIN_GAP = 0.2  # no robot leaves l-l or changes case within this many seconds of its last switch

Run = dict[str, Any]  # {"summary": dict, "events": list of dict}


def path(stem: str) -> Path:
    return EXAMPLES / f"{stem}.toml"


@pytest.fixture(scope="module")
def scenarios() -> dict[str, fm.Scenario]:
    return {stem: fm.load_scenario(path(stem)) for stem in FILES}


@pytest.fixture(scope="module")
def runs(scenarios: dict[str, fm.Scenario]) -> dict[tuple[str, str], Run]:
    """``(file, supervisor) -> {"summary", "events"}`` for every file and supervisor."""
    groups: dict[tuple, list[str]] = defaultdict(list)
    for stem, sc in scenarios.items():
        p = sc.to_plant()
        groups[(p.names, p.dt, p.steps, p.save_every, p.ll, p.switch)].append(stem)
    out: dict[tuple[str, str], Run] = {}
    for stems in groups.values():
        for sup in fm.supervisor_names():
            stems_run = [s for s in stems if supervisor_problem(sup, {}, scenarios[s].to_plant()) is None]
            if not stems_run:
                continue
            plant = fm.Plant.stack([scenarios[s].to_plant() for s in stems_run])
            br = simulate_batch(plant, sup)
            for b, stem in enumerate(stems_run):
                sc = scenarios[stem]
                summ = br.metrics.summary(
                    b, scenario=sc.name, supervisor=br.supervisor, duration=sc.sim.duration, dt=sc.sim.dt
                )
                out[stem, sup] = {"summary": summ, "events": br.events.rows(b, plant.names, br.modes)}
    return out


def ll_switches(run: Run) -> list[dict[str, Any]]:
    return [e for e in run["events"] if e["event"] == "switch-to-ll"]


# --- the files themselves -----------------------------------------------------


@pytest.mark.parametrize("stem", FILES)
def test_example_loads_and_is_small(stem: str) -> None:
    sc = fm.load_scenario(path(stem))
    assert sc.name == stem
    assert 1 <= len(sc.followers) <= MANY.get(stem, 2)
    assert sc.sim.dt == 0.01 and sc.sim.duration <= 60.0
    lines = path(stem).read_text(encoding="utf-8").splitlines()
    # A one-line description (shown in listings), then a comment block on the geometry.
    assert lines[0].startswith("# ") and len(lines[0]) > 10
    assert lines[1] == "#" and lines[2].startswith("# ")
    poses = [sc.reference.pose, *(f.pose for f in sc.followers)]
    for i in range(len(poses)):
        for j in range(i + 1, len(poses)):
            assert math.dist(poses[i][:2], poses[j][:2]) >= 2 * sc.robot.D


def test_batched_run_matches_simulate(scenarios, runs) -> None:
    """The stacked runs of this module are the runs a user gets from ``simulate``."""
    res = fm.simulate(scenarios["case1"], "proposed")
    assert res.summary == runs["case1", "proposed"]["summary"]
    assert res.events == runs["case1", "proposed"]["events"]


# --- what each file is for (proposed supervisor) --------------------------------


@pytest.mark.parametrize("stem", CASE_FILES)
def test_case_file_triggers_its_case(runs, stem: str) -> None:
    cases = {e["case"] for e in ll_switches(runs[stem, "proposed"])}
    assert CASE_FILES[stem] in cases


def test_case4_is_reached_during_the_run(scenarios, runs) -> None:
    """Case 4 comes up while driving, not because F2 starts inside two safety circles."""
    sc = scenarios["case4"]
    thr = sc.robot.safety
    start = {sc.reference.name: sc.reference.pose, **{f.name: f.pose for f in sc.followers}}
    hits = [e for e in ll_switches(runs["case4", "proposed"]) if e["case"] == 4]
    assert hits and hits[0]["t"] > 1.0
    robot = hits[0]["robot"]
    near = [n for n, p in start.items() if n != robot and math.dist(p[:2], start[robot][:2]) <= thr]
    assert len(near) < 2


def test_case3_is_not_the_paper_scenario(scenarios, paper) -> None:
    def shape(sc: fm.Scenario) -> list:
        x0, y0 = sc.reference.pose[:2]
        return [((f.pose[0] - x0, f.pose[1] - y0), f.offset) for f in sc.followers]

    assert shape(scenarios["case3"]) != shape(paper)


def test_figure6_baseline_runs_into_the_reference_proposed_does_not(runs) -> None:
    base = runs["figure6", "baseline"]["summary"]
    prop = runs["figure6", "proposed"]["summary"]
    assert base["contact"] is True
    assert prop["contact"] is False
    assert 1 in {e["case"] for e in ll_switches(runs["figure6", "proposed"])}


def test_target_near_line_baseline_switches_again_and_again(runs) -> None:
    base = runs["target-near-line", "baseline"]["summary"]["switches"]
    prop = runs["target-near-line", "proposed"]["summary"]["switches"]
    assert prop < base
    assert base >= 10 and base >= 3 * prop


def test_wedge5_vr_only_and_baseline_collide_proposed_does_not(runs) -> None:
    """Five robots: without avoidance and under the baseline robots touch; the proposed scheme keeps them apart."""
    vr, base, prop = (runs["wedge5", s]["summary"] for s in ("vr-only", "baseline", "proposed"))
    assert vr["contact"] and base["contact"] and not prop["contact"]
    assert base["switches"] >= 10 * prop["switches"] > 0  # the baseline chatters
    assert not base["reached"] and prop["reached"]
    # every follower pair is watched: four followers give ten pairs in the summary
    assert len(prop["min_distance"]) == 10


@pytest.mark.parametrize("stem", FILES)
def test_proposed_no_contact_and_formation_reached(runs, stem: str) -> None:
    s = runs[stem, "proposed"]["summary"]
    assert s["contact"] is False, s["min_distance"]
    assert s["reached"] is True, s["formation_error_final"]
    assert all(t is not None for t in s["time_to_formation"].values())


# --- every file, every supervisor -----------------------------------------------


@pytest.mark.parametrize("sup", fm.supervisor_names())
@pytest.mark.parametrize("stem", FILES)
def test_min_dwell_guards_leaving_ll_and_case_changes_only(runs, stem: str, sup: str) -> None:
    """``min_dwell`` (0.25 s) keeps a robot in l-l, and in a case, at least that long; entering l-l is never delayed.

    A supervisor that refuses a file (``groups`` with members level with their leader) is not run on it."""
    if (stem, sup) not in runs:
        assert supervisor_problem(sup, {}, fm.load_scenario(path(stem)).to_plant()) is not None
        pytest.skip(f"{sup} refuses {stem}")
    last: dict[str, dict] = {}
    for e in runs[stem, sup]["events"]:
        if e["event"] not in ("switch-to-ll", "switch-to-vr"):
            continue
        prev = last.get(e["robot"])
        leaves_ll = prev is not None and prev["event"] == "switch-to-ll"  # to VR or to another case
        assert not leaves_ll or e["t"] - prev["t"] >= MIN_GAP - 1e-9, (e["robot"], prev["t"], e["t"])
        last[e["robot"]] = e
