"""The safety filter keeps every follower clear of walls and polygons in continuous time."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import formation as fm
from formation.obstacles import Obstacles
from formation.safety import DEFAULT_FILTER
from formation.safety.walls import SEGMENT_TOL, walls_at
from formation.scenario import parse_scenario
from formation.schema import ScenarioError

D = 1.0


def field(rng: np.random.Generator) -> dict[str, Any]:
    """A reference along y = 0 at 1 m/s, three followers behind it, walls and convex polygons around its path."""
    followers = [{"name": f"F{k}", "pose": [float(rng.uniform(-25.0, 0.0)), float(rng.uniform(-15.0, 15.0)),
                                            float(rng.uniform(-np.pi, np.pi))], "offset": [float(r), float(l)]}
                 for k, (r, l) in enumerate(((5.0, 5.0), (-5.0, 5.0), (0.0, 10.0)), start=1)]
    shapes: list[dict[str, Any]] = []
    def off_path(half: float) -> np.ndarray:  # a centre beside the reference's path (y = 0)
        return np.array([rng.uniform(-10.0, 40.0), rng.choice([-1.0, 1.0]) * rng.uniform(3.0 + half, 16.0)])

    for _ in range(4):
        c, along = off_path(3.0), rng.uniform(-np.pi, np.pi)
        half = rng.uniform(1.0, 3.0) * np.array([np.cos(along), np.sin(along)])
        shapes.append({"kind": "wall", "start": [float(x) for x in c - half], "end": [float(x) for x in c + half]})
    for _ in range(3):
        r = float(rng.uniform(0.5, 3.0))
        c = off_path(r)
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, 5))
        shapes.append({"kind": "polygon", "vertices": [[float(c[0] + r * np.cos(t)), float(c[1] + r * np.sin(t))]
                                                       for t in ang]})
    return {"name": "walls", "robot": {"D": D, "d": 0.5}, "sim": {"duration": 30.0, "dt": 0.05},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0]}, "follower": followers,
            "obstacle": shapes}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_no_follower_touches_a_wall_or_a_polygon_and_each_keeps_its_floor(seed: int) -> None:
    """Starts at the barrier ``D + margin`` or more from every wall and polygon: under vr-only+filter (whose nominal
    drives straight at them) every follower keeps ``D + margin - slack`` from each over continuous time (the
    run's obstacle clearance, measured along every step's arc)."""
    rng = np.random.default_rng(seed)
    try:
        sc = parse_scenario(field(rng), "walls.toml")
    except ScenarioError:
        assume(False)  # a start touching an obstacle, a polygon that crosses itself, the reference's path
        return
    obs = sc.obstacle_set()
    assert obs is not None
    p = DEFAULT_FILTER
    poses = np.array([f.pose for f in sc.followers])[:, :2]
    assume(bool((obs.signed_distance(poses) >= D + p.margin).all()))
    s = fm.simulate(sc, "vr-only+filter").summary
    near = min(s["obstacle_clearance"][f.name] for f in sc.followers)
    assert near >= D + p.margin - p.slack - 1e-9, (near, s["obstacle_clearance_obstacle"])


def test_without_the_walls_in_the_filter_vr_only_runs_into_them() -> None:
    """The same kind of field, plain vr-only: some follower's body touches a wall or a polygon (the test above
    has something to hold)."""
    hits = 0
    for seed in range(8):
        try:
            sc = parse_scenario(field(np.random.default_rng(seed)), "walls.toml")
        except ScenarioError:
            continue
        hits += bool(fm.simulate(sc, "vr-only").summary["obstacle_contact"])
    assert hits >= 3


def test_standing_still_always_passes_a_wall_it_is_outside_the_barrier_of() -> None:
    """The rescue ``short`` at ``v = 0``: endpoint and arc stay where the follower is, at or beyond ``R``."""
    rng = np.random.default_rng(5)
    obs = Obstacles.from_shapes([{"kind": "wall", "start": [0.0, 0.0], "end": [10.0, 0.0]},
                                 {"kind": "polygon", "vertices": [[20.0, 0.0], [24.0, 0.0], [22.0, 3.0]]}])
    seg, _ = obs.segments()
    q = np.column_stack([rng.uniform(-10.0, 35.0, 200), rng.uniform(-10.0, 10.0, 200), rng.uniform(-3, 3, 200)])
    Dv = np.full(200, D)
    keep = obs.signed_distance(q[:, :2]).min(axis=1) >= D + DEFAULT_FILTER.margin
    w = walls_at(seg, q[keep, :2], Dv[keep], DEFAULT_FILTER)
    still = np.zeros((int(keep.sum()), 2))
    assert w.passes(q[keep], still, q[keep], 0.1).all()
    turning = still.copy()
    turning[:, 1] = 2.0
    assert w.passes(q[keep], turning, q[keep], 0.1).all()  # a turn on the spot: the control point stays
    assert SEGMENT_TOL < 1e-6


def test_a_follower_starting_inside_the_barrier_of_a_wall_comes_no_closer() -> None:
    """3.5 m from a fence (barrier D + margin = 4 m), its place across it: the filter never lets it come closer
    than its floor ``F(min(rho(0), s))`` = 3.4 m; plain vr-only drives through the fence."""
    doc = {"name": "inside", "robot": {"D": 3.0, "d": 1.0}, "sim": {"duration": 10.0, "dt": 0.01},
           "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0]},
           "follower": [{"name": "F1", "pose": [-10.0, 8.5, -1.5707963], "offset": [0.0, 10.0]}],
           "obstacle": [{"kind": "wall", "name": "fence", "start": [-60.0, 5.0], "end": [60.0, 5.0]}]}
    sc = parse_scenario(doc, "inside.toml")
    assert fm.simulate(sc, "vr-only").summary["obstacle_contact"]
    s = fm.simulate(sc, "vr-only+filter").summary
    assert not s["obstacle_contact"] and s["obstacle_clearance"]["F1"] >= 3.4 - 1e-9, s["obstacle_clearance"]


def test_the_built_in_obstacles_under_the_filter() -> None:
    """The figures docs/safety.md quotes: vr-only+filter keeps every follower off the fence, the building and the
    walker but holds F3 and F4 behind them; proposed+filter goes round with 4 intervention steps."""
    sc = fm.load_scenario("obstacles")
    held = fm.simulate(sc, "vr-only+filter").summary
    assert not held["obstacle_contact"] and not held["contact"]
    assert abs(held["obstacle_clearance_overall"] - 3.904) < 5e-3 and abs(held["obstacle_clearance"]["F3"] - 4.0) < 1e-3
    err = held["formation_error_final"]
    assert round(err["F3"]) == 74 and round(err["F4"]) == 21
    around = fm.simulate(sc, "proposed+filter").summary
    assert not around["obstacle_contact"] and not around["contact"] and around["interventions"] == 4
    assert abs(around["obstacle_clearance_overall"] - 4.593) < 5e-3


def test_cbf_rows_against_segments_are_the_certificate_of_the_closest_point() -> None:
    """One row per follower and segment, on that follower's velocity only: the circle's row for a still point at
    the segment's point closest to the follower's point ahead (h = dist^2 - s^2)."""
    from formation.comparators.qp import segment_constraints
    from formation.obstacles import segment_distance

    rng = np.random.default_rng(11)
    B, N, S = 3, 4, 5
    p = rng.uniform(-20.0, 20.0, (B, N, 2))
    seg = rng.uniform(-20.0, 20.0, (S, 4))
    s = rng.uniform(1.0, 5.0, B)
    A, b = segment_constraints(p, seg, s, gamma=0.7)
    assert A.shape == (B, (N - 1) * S, 2 * (N - 1)) and b.shape == (B, (N - 1) * S)
    w = rng.uniform(-3.0, 3.0, (B, N - 1, 2))
    eps = 1e-6

    def dist(x: np.ndarray, j: int) -> float:
        return float(segment_distance(x, seg[j : j + 1, :2], seg[j : j + 1, 2:])[0])

    for k in range(B):
        for i in range(1, N):
            for j in range(S):
                r = dist(p[k, i], j)
                h = r * r - s[k] ** 2
                # d h / dt along w_i by central differences of the exact distance
                ahead, behind = dist(p[k, i] + eps * w[k, i - 1], j), dist(p[k, i] - eps * w[k, i - 1], j)
                dh = (ahead**2 - behind**2) / (2.0 * eps)
                row = (i - 1) * S + j
                got = A[k, row] @ w[k].ravel() - b[k, row]
                assert got == pytest.approx((dh + 0.7 * h) / (2.0 * r), abs=1e-5)
                assert not A[k, row].reshape(N - 1, 2)[np.arange(N - 1) != i - 1].any()


def test_cbf_keeps_clear_of_walls_and_polygons() -> None:
    """The built-in city-block: cbf drove through the block before it took walls and polygons; now it keeps
    every body off it (continuous time) with no robot contact."""
    sc = fm.load_scenario("city-block").with_options(dt=0.05)
    s = fm.simulate(sc, "cbf").summary
    assert not s["obstacle_contact"] and not s["contact"]
    assert s["obstacle_clearance_overall"] > sc.robot.D
