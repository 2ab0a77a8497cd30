"""The reference through waypoints: corners rounded by arcs of the turn radius, exact to rounding, and one-line
errors for paths it cannot drive."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import formation as fm
from formation.reference_path import WaypointError, pieces, waypoint_inputs, waypoint_pieces
from formation.scenario import parse_scenario
from formation.schema import ScenarioError


def doc(waypoints: Any, **reference: Any) -> dict[str, Any]:
    return {"name": "wp", "sim": {"duration": 200.0, "dt": 0.01},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [2.0, 0.0], "waypoints": waypoints, **reference},
            "follower": [{"name": "F1", "pose": [-10.0, -10.0, 0.0], "offset": [10.0, 10.0]}]}


def path_points(pose: Any, u0: np.ndarray, schedule: np.ndarray, dt: float, steps: int) -> np.ndarray:
    """The reference's position at every step (closed form, piece by piece)."""
    from formation.kinematics import step

    out = [np.asarray(pose, dtype=float)[None, :2]]
    for _, span, q, u in pieces(np.asarray(pose, dtype=float), u0, schedule, dt, steps):
        n = round(span / dt)
        out.append(step(q, u, np.arange(1, n + 1) * dt)[:, :2])
    return np.concatenate(out)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), radius=st.floats(2.0, 15.0))
def test_the_path_rounds_every_corner_with_its_arc(seed: int, radius: float) -> None:
    """Through random waypoints: each corner's closest approach is the fillet's, R / cos(delta / 2) - R from the
    corner (delta the turn there), the last waypoint is passed through, the turns never exceed v / R."""
    rng = np.random.default_rng(seed)
    w = np.cumsum(rng.uniform(-60.0, 60.0, (4, 2)), axis=0) + np.array([40.0, 0.0])
    try:
        parts = waypoint_pieces((0.0, 0.0, 0.0), 2.0, w, radius)
    except WaypointError:
        assume(False)
        return
    dt = 0.01
    u0, schedule = waypoint_inputs((0.0, 0.0, 0.0), 2.0, w, radius, dt)
    total = sum(length for length, _ in parts)
    steps = round(total / (2.0 * dt)) + 500
    xy = path_points((0.0, 0.0, 0.0), u0, schedule, dt, steps)
    rates, speeds = np.abs(np.r_[u0[1], schedule[:, 2]]), np.r_[u0[0], schedule[:, 1]]
    assert rates.max() <= 2.0 / radius * (1 + 1e-12) and speeds.max() <= 2.0 * (1 + 1e-12)  # within v, v / R
    arcs = [(round(t0 / dt), round((t0 + span) / dt)) for t0, span, _, u in pieces(np.zeros(3), u0, schedule, dt, steps)
            if u[1] != 0.0]
    turns = [turn for _, turn in parts if turn]
    if parts[0][1]:  # the turn towards the first waypoint is not a corner
        arcs, turns = arcs[1:], turns[1:]
    corners = [k for k in range(len(w) - 1) if abs(math.remainder(
        math.atan2(*(w[k + 1] - w[k])[::-1]) - math.atan2(*(w[k] - (w[k - 1] if k else xy[arcs[0][0] - 1]))[::-1]),
        2 * math.pi)) > 1e-9]
    assert len(corners) == len(turns) == len(arcs)
    for k, delta, (a, b) in zip(corners, turns, arcs, strict=True):
        want = radius / math.cos(delta / 2) - radius  # the arc's midpoint, from the corner
        got = np.hypot(*(xy[a : b + 1] - w[k]).T).min()
        assert got == pytest.approx(want, abs=0.03), (k, got, want)  # a step is 0.02 m
    assert np.hypot(*(xy - w[-1]).T).min() < 0.03


def test_a_square_round_a_block() -> None:
    u0, schedule = waypoint_inputs((0.0, 0.0, 0.0), 2.0, [(50, 0), (50, 50), (0, 50), (0, 0)], 10.0, 0.01)
    path = pieces(np.zeros(3), u0, schedule, 0.01, 10_000)
    corners = [q for _, _, q, u in path if u[1] == 0.0][1:]  # where each straight leg after an arc starts
    np.testing.assert_allclose([q[:2] for q in corners[:3]], [(50, 10), (40, 50), (0, 40)], atol=1e-9)
    np.testing.assert_allclose([q[2] for q in corners[:3]], [np.pi / 2, np.pi, 3 * np.pi / 2], atol=1e-9)


def test_a_run_through_waypoints() -> None:
    sc = parse_scenario(doc([[60.0, 0.0], [60.0, 60.0], [120.0, 60.0]]), "wp.toml")
    run = fm.simulate(sc.with_options(duration=120.0, dt=0.05))
    ref = run.pose[-1, 0]
    assert abs(ref[1] - 60.0) < 1e-6 and abs(math.remainder(ref[2], 2 * math.pi)) < 1e-9  # on the last leg
    assert run.summary["reached"] and not run.summary["contact"]


BAD = [
    (doc([[5.0, 3.0]]), "reference.waypoints[0]", "within the turn radius 10 m"),
    (doc([[50.0, 0.0], [50.0, 10.0], [0.0, 10.0]]), "reference.waypoints[1]",
     "starts 10 m before it, but its leg is 10 m long (10 m of it taken by the arc before)"),
    (doc([[50.0, 0.0], [0.0, 0.0]]), "reference.waypoints[0]", "turns back"),
    (doc([[50.0, 0.0]], schedule=[[5.0, 2.0, 0.1]]), "reference.waypoints", "waypoints or a schedule, not both"),
    (doc([[50.0, 0.0]], velocity=[2.0, 0.1]), "reference.velocity", "expected omega = 0"),
    ({**doc([[50.0, 0.0]], turn_radius=1.0), "robot": {"omega_max": 1.0}}, "reference.turn_radius",
     "expected turn_radius >= 2 m"),
    (doc(5.0), "reference.waypoints", "expected a list of points"),
    (doc([[0.0, 0.0], [50.0, 0.0]]), "reference.waypoints[0]", "it is where the reference starts"),
    (doc([[50.0, 0.0], [50.0, 0.0], [90.0, 0.0]]), "reference.waypoints[1]", "it repeats waypoint 0"),
    (doc([[1.0]]), "reference.waypoints[0]", "a point [x, y]"),
]


@pytest.mark.parametrize(("document", "key", "message"), BAD, ids=[f"{b[1]}-{i}" for i, b in enumerate(BAD)])
def test_bad_waypoints_get_one_line(document: dict[str, Any], key: str, message: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(document, "wp.toml")
    text = str(err.value)
    assert "\n" not in text and f"wp.toml: {key}" in text and message in text, text


def test_waypoints_round_trip_and_backup_runs_them() -> None:
    from formation.io.toml import scenario_to_toml
    from formation.scenario import parse_toml

    sc = parse_scenario(doc([[60.0, 0.0], [60.0, 60.0]], turn_radius=8.0), "wp.toml")
    again = parse_scenario(parse_toml(scenario_to_toml(sc), "x.toml"), "x.toml")
    assert again.reference == sc.reference
    assert sc.with_options(supervisor="proposed+backup").supervisor == "proposed+backup"  # the turn: stop backups
    straight = parse_scenario(doc([[60.0, 0.0], [120.0, 0.0]]), "wp.toml")
    assert straight.with_options(supervisor="proposed+backup").supervisor == "proposed+backup"


def test_far_from_the_origin_as_near_it() -> None:
    """At 1e7 m: a waypoint dead ahead needs no turn (not a whole circle), a corner that exactly fits its legs fits."""
    x0 = 1e7
    for heading in np.linspace(-np.pi, np.pi, 61):
        ahead = (x0 + 50.0 * math.cos(heading), x0 + 50.0 * math.sin(heading))
        parts = waypoint_pieces((x0, x0, heading), 2.0, [ahead], 10.0)
        assert parts[0][1] == 0.0 and parts[0][0] == pytest.approx(50.0, abs=1e-6)
    for heading in np.linspace(-np.pi, np.pi, 50):
        e, n = np.array([math.cos(heading), math.sin(heading)]), np.array([-math.sin(heading), math.cos(heading)])
        p = np.array([x0, x0])
        w = [p + 40.0 * e, p + 40.0 * e + 20.0 * n, p + 20.0 * n]  # legs of exactly 2R between two quarter turns
        waypoint_pieces((x0, x0, heading), 2.0, w, 10.0)


def test_a_straight_path_has_no_schedule() -> None:
    sc = parse_scenario(doc([[50.0, 0.0], [100.0, 0.0]]), "wp.toml")
    u0, schedule = sc.reference_inputs()
    assert schedule is None and tuple(u0) == (2.0, 0.0) and sc.to_plant().schedule is None
