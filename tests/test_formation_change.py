"""Formation change: the assignment, the free space against shapely, the plan against the corridor's geometry,
runs through a passage, and the tables' one-line errors."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from formation.formation_change import assign_places, formation_extent, free_space, ray_distance
from formation.io.toml import scenario_to_toml
from formation.kinematics import vrr_point
from formation.obstacles import Obstacles
from formation.scenario import parse_toml
from formation.sim import simulate_batch

shapely = pytest.importorskip("shapely")

CORRIDOR = Path(fm.__file__).parent / "scenarios" / "corridor.toml"


def corridor(**sim: float) -> fm.Scenario:
    sc = fm.load_scenario(CORRIDOR)
    return sc.with_options(**sim) if sim else sc


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 6), how=st.sampled_from(["distance", "order"]))
def test_every_change_gives_each_place_to_exactly_one_follower(seed: int, m: int, how: str) -> None:
    rng = np.random.default_rng(seed)
    now, new = rng.uniform(-30, 30, (m, 2)), rng.uniform(-30, 30, (m, 2))
    got = assign_places(now, new, how)
    taken = [int(np.flatnonzero((new == row).all(axis=1))[0]) for row in got]
    assert sorted(taken) == list(range(m))  # a permutation of the places
    if how == "order":
        np.testing.assert_array_equal(got, new)
    else:  # the least total distance over every permutation
        best = min(sum(math.dist(now[i], new[p[i]]) for i in range(m)) for p in itertools.permutations(range(m)))
        assert sum(math.dist(now[i], got[i]) for i in range(m)) == pytest.approx(best, abs=1e-9)


def _shapes(rng: np.random.Generator) -> tuple[Obstacles, object]:
    """A circle, a wall and a convex polygon at random places, and their shapely union's boundary."""
    c, r = rng.uniform(-20, 20, 2), rng.uniform(1, 5)
    a, b = rng.uniform(-20, 20, 2), rng.uniform(-20, 20, 2)
    centre = rng.uniform(-20, 20, 2)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 5))
    poly = centre + rng.uniform(2, 6) * np.column_stack([np.cos(ang), np.sin(ang)])
    obs = Obstacles.from_shapes([
        {"kind": "circle", "name": "c", "center": list(c), "radius": r},
        {"kind": "wall", "name": "w", "start": list(a), "end": list(b)},
        {"kind": "polygon", "name": "p", "vertices": poly.tolist()},
    ])
    shape = shapely.union_all([shapely.Point(c).buffer(r, quad_segs=4096).exterior, shapely.LineString([a, b]),
                               shapely.Polygon(poly).exterior])
    return obs, shape


@pytest.mark.parametrize("seed", range(8))
def test_ray_distance_against_shapely(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obs, shape = _shapes(rng)
    p = rng.uniform(-30, 30, (200, 2))
    ang = rng.uniform(0, 2 * np.pi, 200)
    u = np.column_stack([np.cos(ang), np.sin(ang)])
    got = ray_distance(obs, p, u, np.zeros(200))
    for k in range(200):
        hit = shapely.LineString([p[k], p[k] + 200.0 * u[k]]).intersection(shape)
        want = np.inf if hit.is_empty else shapely.Point(p[k]).distance(hit)
        if np.isinf(want):
            assert np.isinf(got[k])
        else:  # the circle is a 16,384-gon in shapely: 1e-3 m
            assert got[k] == pytest.approx(want, abs=1e-3)


def test_a_moving_circle_is_met_where_it_is_then() -> None:
    obs = Obstacles.from_shapes([{"kind": "circle", "name": "c", "center": [0.0, 10.0], "radius": 1.0,
                                  "velocity": [1.0, 0.0]}])
    p, up = np.zeros((2, 2)), np.array([[0.0, 1.0], [0.0, 1.0]])
    got = ray_distance(obs, p, up, np.array([0.0, 5.0]))
    assert got[0] == pytest.approx(9.0) and np.isinf(got[1])  # at t = 5 the circle is at x = 5


def test_free_space_beside_the_corridor() -> None:
    obs = corridor().obstacle_set()
    assert obs is not None
    q = np.array([[180.0, 0.0, 0.0], [180.0, 3.0, 0.0], [100.0, 0.0, 0.0], [180.0, 0.0, np.pi]])
    left, right = free_space(obs, q, np.zeros(4))
    np.testing.assert_allclose(left, [10.0, 7.0, np.inf, 10.0])
    np.testing.assert_allclose(right, [10.0, 13.0, np.inf, 10.0])


def test_formation_extent() -> None:
    left, right, behind = formation_extent(np.array([[10.0, 10.0], [-10.0, 10.0], [20.0, 20.0], [-20.0, 20.0]]))
    assert (left, right, behind) == (20.0, 20.0, 20.0)
    left, right, behind = formation_extent(np.array([[5.0, 10.0], [8.0, 20.0]]))  # the reference at r = 0
    assert (left, right, behind) == (0.0, 8.0, 20.0)


def test_the_corridor_plan_follows_its_geometry() -> None:
    """Column from 50 m (ahead) before the gap; the wedge again once the column's tail (40 m + D + d) is out."""
    sc = corridor()
    plant = sc.to_plant()
    plan = plant.plan
    assert plan is not None
    dt, v = sc.sim.dt, sc.reference.velocity[0]
    gap_start, gap_end = 150.0, 210.0
    into = math.ceil((gap_start - 50.0) / (v * dt) - 1e-9)  # the first step with the gap within 50 m ahead
    out = math.floor((gap_end + 40.0 + sc.robot.D + sc.robot.d) / (v * dt) + 1e-9)  # the tail leaves it
    (k1, f1), (k2, f2) = plan.changes(0)
    assert sc.formation_names[f1] == "column" and sc.formation_names[f2] == "wedge"
    assert abs(k1 - into) <= 1 and abs(k2 - out) <= 1
    column = np.array(sc.formations[0].offsets)
    placed = plant.offset_at(k1 + 1)[0, 1:]
    assert sorted(map(tuple, placed)) == sorted(map(tuple, column))
    np.testing.assert_array_equal(plant.offset_at(k2)[0], plant.offset[0])  # back to the wedge's own places
    np.testing.assert_array_equal(plant.offset_at(k1 - 1), plant.offset)


def test_a_batch_plans_each_scenario_as_alone() -> None:
    sc = corridor()
    one = sc.to_plant()
    other = replace(one, q0=one.q0 + np.array([-60.0, 0.0, 0.0]))  # 60 m further back: changes 24 s later
    both = fm.Plant.stack([one, other])
    for b, alone in enumerate((one, other)):
        assert alone.plan is not None and both.plan is not None
        assert both.plan.changes(b) == alone.plan.changes(0)
    assert both.plan.changes(1)[0][0] - both.plan.changes(0)[0][0] == round(60.0 / (2.5 * sc.sim.dt))


def test_changes_at_times_and_order_assignment() -> None:
    sc = corridor()
    ch = replace(sc.change, narrow="", at=((10.0, "column"), (20.0, "wedge")), assign="order")
    plant = replace(sc, change=ch, obstacles=()).to_plant()
    assert plant.plan is not None
    assert plant.plan.changes(0) == [(1000, 1), (2000, 0)]
    np.testing.assert_array_equal(plant.offset_at(1500)[0, 1:], np.array(sc.formations[0].offsets))


@pytest.fixture(scope="module")
def passage() -> fm.Run:
    return fm.simulate(corridor(), "proposed")  # as shipped: dt = 0.01 s, 150 s


def test_a_run_through_the_passage_changes_twice_and_ends_in_place(passage: fm.Run) -> None:
    """What README and docs/formations.md say of the shipped corridor under proposed (docs/data/passage.json)."""
    s = passage.summary
    assert s["formation_changes"] == 2 and s["final_formation"] == "wedge"
    assert not s["contact"] and not s["obstacle_contact"] and s["reached"]
    data = json.loads((Path(__file__).parents[1] / "docs" / "data" / "passage.json").read_text(encoding="utf-8"))
    row = next(r["numbers"] for r in data["results"]["rows"] if r["supervisor"] == "proposed")
    assert s["min_distance_overall"] == pytest.approx(row["min_distance_overall"], abs=0.05)
    assert f"closest pair {row['min_distance_overall']:.2f} m" in (Path(__file__).parents[1] / "README.md").read_text(
        encoding="utf-8")
    rows = [e for e in passage.events if e["event"] == "formation-change"]
    assert [(e["robot"], e["other"]) for e in rows] == [("R", "column"), ("R", "wedge")]
    first = rows[0]["t"]
    k = int(np.searchsorted(passage.t, first))
    ref = passage.pose[k, 0]
    assert (rows[0]["x"], rows[0]["y"]) == pytest.approx((ref[0], ref[1]))


def test_the_places_follow_the_plan(passage: fm.Run) -> None:
    """The run's desired places are the VRR of the offsets the plan has at each saved time."""
    sc = passage.scenario
    assert sc is not None and passage.offset is not None and passage.offset.ndim == 3
    plant = sc.to_plant()
    for s in range(0, len(passage.t), 97):
        k = round(passage.t[s] / plant.dt)
        np.testing.assert_array_equal(passage.offset[s], plant.offset_at(k)[0])
    want = vrr_point(passage.pose[:, 0:1], passage.offset)
    np.testing.assert_array_equal(passage.desired_places(), want)
    # in the column inside the gap: every follower within 4 m of the reference's line (the wedge's places are
    # 10 and 20 m off it), in single file behind the reference
    inside = (passage.pose[:, 0, 0] > 185.0) & (passage.pose[:, 0, 0] < 200.0)
    assert inside.any() and np.all(np.abs(passage.pose[inside, 1:, 1]) < 4.0)
    assert np.all(np.diff(np.sort(passage.pose[inside, :, 0], axis=1), axis=1) > 2 * sc.robot.D)


def test_without_a_change_rule_nothing_changes() -> None:
    sc = corridor()
    plain = replace(sc, change=type(sc.change)(), formations=())
    assert plain.to_plant().formations is None and plain.to_plant().plan is None
    br = simulate_batch(replace(plain, sim=plain.sim.replace(duration=5.0)).to_plant(), "proposed")
    assert "formation_changes" not in br.metrics.summary(0, scenario="x", supervisor="p", duration=5.0, dt=0.01)


def test_the_file_round_trips_and_sweep_rows_count_changes(tmp_path: Path) -> None:
    sc = corridor(dt=0.1)
    again = fm.parse_scenario(parse_toml(scenario_to_toml(sc), "x.toml"), "x.toml")
    assert again.formations == sc.formations and again.change == sc.change
    from formation.sweep.rows import batch_rows

    plant = sc.to_plant()
    br = simulate_batch(plant, "vr-only")
    rows = batch_rows(br, scenario="corridor", trials=[0], seeds=[0])
    assert rows["formation_changes"].tolist() == [2] and rows["final_formation"].tolist() == ["wedge"]


def test_the_compiled_engine_refuses_in_one_line() -> None:
    pytest.importorskip("numba")
    sc = replace(corridor(dt=0.1), obstacles=())
    sc = replace(sc, change=replace(sc.change, narrow="", at=((5.0, "column"),)))
    with pytest.raises(ValueError, match=r"formation changes \(the numpy engine runs them\)"):
        simulate_batch(sc.to_plant(), "proposed", backend="numba")


BAD = [
    ({"formation": [{"name": "column", "offsets": [[0.0, 10.0]]}]}, "formation[0].offsets",
     "expected one place [r, l] per follower (4), got 1"),
    ({"formation": [{"name": "wedge", "offsets": [[0.0, 10.0]] * 4}]}, "formation[0].name",
     "name 'wedge' is already used by change.initial"),
    ({"change": {"initial": "wedge", "narrow": "line"}}, "change.narrow", "no formation named 'line'"),
    ({"change": {"initial": "wedge", "at": [[5.0, "line"]]}}, "change.at", "change 0: no formation named 'line'"),
    ({"change": {"initial": "wedge", "at": [[5.0, "column"], [4.0, "wedge"]]}}, "change.at",
     "expected increasing times"),
    ({"change": {"initial": "wedge", "at": [5.0]}}, "change.at", "expected a change [t, NAME] or [K, NAME]"),
    ({"change": {"initial": "wedge", "assign": "nearest"}}, "change.assign", "expected one of distance, order"),
    ({"change": {"initial": "wedge", "ahead": -1.0}}, "change.ahead", "expected"),
    ({"formation": [{"name": "column", "offsets": [[0.0, -1.0]] * 4}]}, "formation[0].offsets", "l > 0"),
    ({"change": {"initial": "wedge", "at": [[5.0, 3]]}}, "change.at",
     "expected a formation's name (a string) second, got a number (3) (change 0)"),
    ({"change": {"initial": "wedge", "narrow": "column", "at": [[5.001, "column"], [5.002, "wedge"]]}},
     "change.at", "changes 0 and 1 (t = 5.001 and 5.002 s) fall on one step (dt = 0.01 s)"),
    ({"formation": [{"name": "F1", "offsets": [[0.0, 10.0]] * 4}], "change": {"initial": "wedge"}},
     "formation[0].name", "name 'F1' is already a robot's name"),
    ({"change": {"initial": "north"}}, "change.initial", "name 'north' is already an obstacle's name"),
]


@pytest.mark.parametrize(("patch", "key", "message"), BAD, ids=[b[1] + str(i) for i, b in enumerate(BAD)])
def test_bad_tables_get_one_line(patch: dict[str, object], key: str, message: str) -> None:
    doc = parse_toml(CORRIDOR.read_text(encoding="utf-8"), "corridor.toml")
    doc.update(patch)
    with pytest.raises(fm.ScenarioError) as err:
        fm.parse_scenario(doc, "corridor.toml")
    text = str(err.value)
    assert "\n" not in text and key in text and message in text, text


def test_the_report_counts_formation_changes() -> None:
    """A sweep's report gets a column of mean formation changes when its rows have them (and only then)."""
    from formation.report.tables import report_table
    from formation.report.write import _cells, _header
    from formation.sweep.rows import batch_rows

    sc = corridor(dt=0.1)
    br = simulate_batch(sc.to_plant(), "vr-only")
    rows = batch_rows(br, scenario="corridor", trials=[0], seeds=[0])
    table = report_table(rows)
    assert _header(table)[-1] == "mean formation changes" and _cells(table)[0][-1] == "2.00"
    plain = report_table(rows.drop(columns=["formation_changes", "final_formation"]))
    assert "mean formation changes" not in _header(plain)


def test_a_start_already_narrow_changes_at_step_0() -> None:
    """The reference starts 20 m before the gap: the column is taken from the first step, an event at t = 0, and
    the followers track the column from there (their own offsets are the wedge before the start)."""
    sc = corridor()
    sc = replace(sc, reference=replace(sc.reference, pose=(130.0, 0.0, 0.0)),
                 followers=tuple(replace(f, pose=(120.0 - 10.0 * k, 0.0, 0.0)) for k, f in enumerate(sc.followers)))
    plant = sc.with_options(duration=30.0, dt=0.05).to_plant()
    assert plant.plan is not None
    (k, f), *_ = plant.plan.changes(0)
    assert (k, sc.formation_names[f]) == (0, "column")
    assert sorted(map(tuple, plant.offset_at(0)[0, 1:])) == sorted(map(tuple, sc.formations[0].offsets))
    run = fm.simulate(sc.with_options(duration=30.0, dt=0.05), "vr-only")
    rows = [e for e in run.events if e["event"] == "formation-change"]
    assert rows[0]["t"] == 0.0 and rows[0]["other"] == "column" and run.summary["formation_changes"] == len(rows)


def test_formations_refuse_places_for_other_followers() -> None:
    plant = corridor().to_plant()
    assert plant.formations is not None
    two = replace(plant.formations, places=plant.formations.places[:, :2])
    with pytest.raises(ValueError, match="expected 4 places"):
        two.places_of(plant.offset[0, 1:])


def test_a_long_path_is_planned_in_chunks_as_at_once() -> None:
    """The free space of more poses than a chunk: the same plan as the chunk-free rule would make."""
    from formation import formation_change as fc

    sc = corridor(dt=0.01)
    plant = sc.to_plant()
    assert plant.formations is not None and plant.plan is not None and plant.steps + 1 > fc._CHUNK
    old = fc._CHUNK
    try:
        fc._CHUNK = 10**9
        again = replace(plant, q0=plant.q0.copy())
        assert again.plan is not None and again.plan.changes(0) == plant.plan.changes(0)
    finally:
        fc._CHUNK = old


def test_changes_at_waypoints() -> None:
    """A column from the first corner's arc (its middle) to the second waypoint: the plan's steps are the
    waypoints' passes; a waypoint the reference has not, or two changes on one step, get one line."""
    from formation.reference_path import waypoint_passes

    sc = corridor(dt=0.05)
    ref = replace(sc.reference, waypoints=((60.0, 0.0), (60.0, 80.0), (140.0, 80.0)), turn_radius=15.0)
    ch = replace(sc.change, narrow="", at_waypoint=((0, "column"), (2, "wedge")))
    sc = replace(sc, reference=ref, change=ch, obstacles=())
    passes = waypoint_passes(ref.pose, ref.velocity[0], ref.waypoints, ref.turn_radius, sc.sim.dt)
    plan = sc.to_plant().plan
    assert plan is not None and plan.changes(0) == [(int(passes[0]), 1), (int(passes[2]), 0)]
    with pytest.raises(fm.ScenarioError, match=r"change\.at_waypoint: change 0: no waypoint 3: the reference has 3"):
        replace(sc, change=replace(ch, at_waypoint=((3, "column"),)))
    with pytest.raises(fm.ScenarioError, match=r"change\.at_waypoint: two changes fall on step"):
        replace(sc, change=replace(ch, at=((float(passes[0]) * sc.sim.dt, "wedge"),)))
