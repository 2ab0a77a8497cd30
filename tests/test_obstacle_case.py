"""``proposed``'s obstacle case: l-l control with the closest obstacle point as leader 1 (docs/supervisors.md)."""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import nearest_points

import formation as fm
from formation.contract import CASE1, OBSTACLE_CASE, OBSTACLE_LEADER, PX_LEADER, REF
from formation.io.run import write_run
from formation.obstacles import Obstacles
from formation.scenario import parse_scenario
from formation.supervisor.geometry import Geometry
from formation.supervisor.obstacle_case import boundary_point, entry_side, guard, target_free
from formation.supervisor.proposed import Proposed

coord = st.floats(-30.0, 30.0, allow_nan=False)


def _convex(angles: list[float], radius: float, cx: float, cy: float) -> list[list[float]]:
    a = np.unique(np.round(np.sort(np.asarray(angles) % (2 * np.pi)), 3))
    return [[cx + radius * np.cos(t), cy + radius * np.sin(t)] for t in a]


@settings(max_examples=60, deadline=None)
@given(angles=st.lists(st.floats(0.0, 6.28), min_size=3, max_size=8, unique=True), radius=st.floats(1.0, 10.0),
       cx=coord, cy=coord, wall=st.tuples(coord, coord, coord, coord),
       circle=st.tuples(coord, coord, st.floats(0.5, 5.0)),
       points=st.lists(st.tuples(coord, coord), min_size=1, max_size=20), t=st.floats(0.0, 5.0))
def test_nearest_is_shapelys_closest_boundary_point(angles: list[float], radius: float, cx: float, cy: float,
                                                    wall: tuple[float, ...], circle: tuple[float, ...],
                                                    points: list[tuple[float, float]], t: float) -> None:
    """The closest point of walls and polygons is shapely's (to 1e-9), of a moving circle on its rim at time t;
    ``point + clearance * normal`` is the point itself, ``which`` the nearest by signed distance."""
    vertices = _convex(angles, radius, cx, cy)
    shapes: list[dict[str, Any]] = [{"kind": "circle", "center": list(circle[:2]), "radius": circle[2],
                                     "velocity": [1.0, -0.5]}]
    geoms: list[Any] = [None]
    if wall[:2] != wall[2:]:
        shapes.append({"kind": "wall", "start": list(wall[:2]), "end": list(wall[2:])})
        geoms.append(LineString([wall[:2], wall[2:]]))
    if len(vertices) >= 3 and Polygon(vertices).area > 1e-3:
        shapes.append({"kind": "polygon", "vertices": vertices})
        geoms.append(Polygon(vertices).exterior)
    obs = Obstacles.from_shapes(shapes)
    p = np.array(points, dtype=float)
    near = obs.nearest(p, t)
    sd = obs.signed_distance(p, t)
    np.testing.assert_array_equal(near.clearance, sd.min(axis=-1))
    np.testing.assert_allclose(near.point + near.clearance[:, None] * near.normal, p, atol=1e-9)
    np.testing.assert_allclose(np.hypot(*near.normal.T), 1.0, atol=1e-12)
    centre = np.array(circle[:2]) + t * np.array([1.0, -0.5])
    for k, (x, y) in enumerate(points):
        w = int(near.which[k])
        assert sd[k, w] == sd[k].min()
        if w == 0:
            assert abs(np.hypot(*(near.point[k] - centre)) - circle[2]) < 1e-9
            np.testing.assert_array_equal(near.velocity[k], [1.0, -0.5])
        else:
            q = nearest_points(Point(x, y), geoms[w])[1]
            assert abs(np.hypot(q.x - near.point[k, 0], q.y - near.point[k, 1])) < 1e-9
            np.testing.assert_array_equal(near.velocity[k], [0.0, 0.0])


def test_the_virtual_leader_is_on_the_circle_of_radius_Lc_h_out_of_the_boundary() -> None:
    """``P_o``: ``|P_o - o| = Lc``, ``(P_o - o) . n = Lc - 2D``, ahead along ``rot90(n)`` for side +1."""
    rng = np.random.default_rng(3)
    o = rng.normal(size=(50, 2)) * 10
    ang = rng.uniform(-np.pi, np.pi, 50)
    n = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    side = rng.choice([-1.0, 1.0], 50)
    Lc, D = np.full(50, 11.1), np.full(50, 3.0)
    po = boundary_point(o, n, side, Lc, D)
    r = po - o
    np.testing.assert_allclose(np.hypot(*r.T), Lc)
    np.testing.assert_allclose(np.sum(r * n, axis=-1), Lc - 2 * D)
    tangent = np.stack([-n[:, 1], n[:, 0]], axis=-1)
    assert (np.sign(np.sum(r * tangent, axis=-1)) == side).all()
    np.testing.assert_array_equal(guard(np.array(3.0), np.array(1.0)), 5.0)  # D + 2d: bodies 2d apart, as eq. 9
    p = np.zeros((2, 2))
    assert list(entry_side(np.array([[1.0, 0.0]] * 2), p, np.array([[0.0, 5.0], [0.0, -5.0]]))) == [1.0, -1.0]
    assert list(target_free(np.array([[1.0, 0.0]] * 2), p, np.array([[2.0, 9.0], [-2.0, 9.0]]))) == [True, False]


LANE = {
    "rock": [{"kind": "circle", "center": [40.0, -20.0], "radius": 2.0}],
    "wall": [{"kind": "wall", "start": [35.0, -28.0], "end": [45.0, -12.0]}],
    "block": [{"kind": "polygon", "vertices": [[36, -26], [48, -26], [48, -14], [44, -14], [44, -22], [36, -22]]}],
    "walker": [{"kind": "circle", "center": [60.0, -20.0], "radius": 1.0, "velocity": [-1.0, 0.0]}],
}


def lane(name: str) -> fm.Scenario:
    """One follower whose place runs 20 m right of the reference's path, through the obstacle ``name``."""
    return parse_scenario({
        "name": name, "sim": {"duration": 60.0, "dt": 0.01},
        "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [2.0, 0.0]},
        "follower": [{"name": "F1", "pose": [-10.0, -20.0, 0.0], "offset": [20.0, 10.0]}],
        "obstacle": LANE[name]}, f"{name}.toml")


@pytest.mark.parametrize("name", sorted(LANE))
def test_proposed_goes_round_an_obstacle_on_the_followers_lane_vr_only_drives_into_it(name: str) -> None:
    """A circle, a wall, a non-convex polygon and a circle walking down the lane towards the follower: vr-only's
    body touches it; proposed's never does over continuous time, runs the obstacle case, and ends in place."""
    sc = lane(name)
    plain = fm.simulate(sc, "vr-only").summary
    assert plain["obstacle_contact"] and plain["obstacle_clearance_overall"] < sc.robot.D
    run = fm.simulate(sc, "proposed")
    s = run.summary
    assert not s["obstacle_contact"] and not s["contact"]
    assert s["obstacle_clearance_overall"] > sc.robot.D + 1.0, s["obstacle_clearance_overall"]
    assert (run.mode == OBSTACLE_CASE).any()
    assert s["formation_error_final"]["F1"] < 0.5


def test_the_obstacle_case_in_the_event_log(tmp_path: Path) -> None:
    """Its switches name the closest obstacle point and P_o as leaders, with the lengths of eq. 12 (Lc, delta)."""
    sc = lane("block")
    run = fm.simulate(sc, "proposed")
    write_run(run, tmp_path, figures=False)
    rows = list(csv.DictReader((tmp_path / "events.csv").open()))
    ob = [r for r in rows if r["event"] == "switch-to-ll" and r["leader1"] == "Obstacle-F1"]
    assert ob and all(r["leader2"] == "Px-F1" and r["case"] == "" and r["other"] == "" for r in ob)
    Lc, delta = 2 * (sc.robot.D + sc.robot.d) + sc.robot.D + sc.robot.delta, sc.robot.delta
    assert all(float(r["l13d"]) == pytest.approx(Lc) and float(r["l23d"]) == pytest.approx(delta) for r in ob)
    assert Proposed.modes[OBSTACLE_CASE].name == "LL-obstacle" and Proposed.modes[OBSTACLE_CASE].ll


def test_an_obstacle_starts_the_case_at_once_even_within_min_dwell() -> None:
    """An obstacle never yields: a follower that switched to case 1 this instant goes to the obstacle case at once
    when it comes within ``guard`` of one (``min_dwell`` holds every other change of case)."""
    sc = lane("rock")
    plant = sc.to_plant()
    sup = Proposed()
    t = 1.0
    q = np.array([[[0.0, 0.0, 0.0], [36.0, -20.0, 0.0]]])  # F1 2 m from the rock's rim: within guard = 5 m
    g = Geometry.of(q, np.zeros((1, 2, 2)), plant)
    state = sup.init(plant)
    state = replace(state, mode=np.array([[REF, CASE1]]), t_switch=np.array([[-np.inf, t]]),
                    other=np.array([[-1, 0]]), l1d=np.array([[np.nan, 11.1]]), l2d=np.array([[np.nan, 5.0]]),
                    leader1=np.array([[-1, 0]]), leader2=np.array([[-1, -2]]))
    _, new = sup.step(t, g, state, plant)
    assert new.mode[0, 1] == OBSTACLE_CASE and new.t_switch[0, 1] == t and new.side[0, 1] in (-1.0, 1.0)
    assert new.leader1[0, 1] == OBSTACLE_LEADER and new.leader2[0, 1] == PX_LEADER
    far = np.array([[[0.0, 0.0, 0.0], [20.0, -20.0, 0.0]]])  # 18 m from the rim: case 1 is held by min_dwell
    _, held = sup.step(t, Geometry.of(far, np.zeros((1, 2, 2)), plant), state, plant)
    assert held.mode[0, 1] == CASE1
