"""Obstacles' signed distances against shapely, and their tables' one-line errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.kinematics import step as arc_step
from formation.obstacles import (
    Obstacles,
    arc_circle_min,
    arc_segment_min,
    polygon_signed_distance,
    segment_distance,
    segment_distance_pairs,
)

shapely = pytest.importorskip("shapely")


def star(rng: np.random.Generator, n: int, center: tuple[float, float]) -> np.ndarray:
    """A star-shaped polygon of ``n`` vertices around ``center`` (not convex in general, never self-crossing)."""
    ang = 2.0 * np.pi * (np.arange(n) + rng.uniform(0.0, 0.4, n)) / n  # increasing, every gap below pi
    r = rng.uniform(0.5, 5.0, n)
    return np.column_stack([center[0] + r * np.cos(ang), center[1] + r * np.sin(ang)])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 12))
def test_polygons_against_shapely(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    polys = [star(rng, n, (0.0, 0.0)), star(rng, 3 + n % 5, (6.0, -2.0))]
    vertices = np.concatenate(polys)
    starts = np.array([0, len(polys[0]), len(vertices)])
    p = rng.uniform(-8.0, 12.0, (50, 2))
    got = polygon_signed_distance(p, vertices, starts)
    for k, poly in enumerate(polys):
        shape = shapely.Polygon(poly)
        assert shape.is_valid
        pts = shapely.points(p)
        want = shapely.distance(pts, shape.exterior) * np.where(shapely.contains(shape, pts), -1.0, 1.0)
        np.testing.assert_allclose(got[:, k], want, rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_walls_against_shapely(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-5, 5, (6, 2)), rng.uniform(-5, 5, (6, 2))
    b[0] = a[0]  # a degenerate wall is its point
    p = rng.uniform(-8, 8, (40, 2))
    got = segment_distance(p, a, b)
    pts = shapely.points(p)
    for k in range(len(a)):
        line = shapely.LineString([a[k], b[k]]) if k else shapely.Point(a[k])
        np.testing.assert_allclose(got[:, k], shapely.distance(pts, line), rtol=0, atol=1e-9)


def test_declared_order_kinds_and_moving_circles() -> None:
    obs = Obstacles.from_shapes([
        {"kind": "wall", "name": "w", "start": [0.0, -1.0], "end": [0.0, 1.0]},
        {"kind": "circle", "name": "c", "center": [10.0, 0.0], "radius": 2.0, "velocity": [1.0, 0.0]},
        {"kind": "polygon", "name": "sq", "vertices": [[-1, 5], [1, 5], [1, 7], [-1, 7]]},
    ])
    assert obs.names == ("w", "c", "sq") and len(obs) == 3
    p = np.array([[3.0, 0.0], [0.0, 6.0]])
    d0 = obs.signed_distance(p)
    np.testing.assert_allclose(d0, [[3.0, 5.0, np.hypot(2.0, 5.0)], [5.0, np.hypot(10.0, 6.0) - 2.0, -1.0]])
    d2 = obs.signed_distance(p, t=2.0)  # the circle's centre at (12, 0)
    np.testing.assert_allclose(d2[:, 1], [7.0, np.hypot(12.0, 6.0) - 2.0])
    batch = obs.signed_distance(np.broadcast_to(p, (4, 2, 2)), t=np.array([0.0, 1.0, 2.0, 3.0])[:, None])
    np.testing.assert_allclose(batch[2], d2)


@pytest.mark.parametrize(("shape", "message"), [
    ({"kind": "disc", "name": "x"}, "obstacle 'x': kind: expected one of circle, wall, polygon, got 'disc'"),
    ({"kind": "circle", "name": "x", "center": [0, 0], "radius": -1.0}, "obstacle 'x': radius: expected > 0"),
    ({"kind": "circle", "name": "x", "center": [0], "radius": 1.0}, "obstacle 'x': center: expected [x, y]"),
    ({"kind": "wall", "name": "x", "start": [0, 0], "end": [1, "a"]}, "obstacle 'x': end: expected [x, y]"),
    ({"kind": "polygon", "name": "x", "vertices": [[0, 0], [1, 1]]}, "obstacle 'x': vertices: expected 3 to 1,000"),
    ({"kind": "polygon", "name": "x", "vertices": [[0, 0], [1, 0]] * 600}, "got a list of 1,200 items"),
    ({"kind": "polygon", "name": "x", "vertices": [[0, 0], [1, 0], [1, 1], [0, 0]]},
     "expected each vertex once, got vertex 0 repeating vertex 3 at [0.0, 0.0]"),
    ({"kind": "polygon", "name": "x", "vertices": [[float(k), float(k % 2)] for k in range(500)] + [[250.0, 5.0]]},
     "edges do not cross"),
    ({"kind": "wall", "name": "x", "start": [1, 2], "end": [1, 2]}, "end: expected a wall of some length"),
    ({"kind": "wall", "name": "x", "start": [1, 2], "end": [3, 2], "radius": 1.0}, "a wall takes start, end, not "),
    ({"kind": "circle", "name": "x", "center": [0, 1e300], "radius": 1.0}, "magnitude at most 1e+09"),
    ("rock", "obstacle 0: expected a dict of its keys"),
    ({"kind": "polygon", "name": "x", "vertices": [[0, 0], [1, 1], [2, 2]]},
     "obstacle 'x': vertices: expected a polygon with an area"),
    ({"kind": "polygon", "name": "x", "vertices": [[0, 0], [4, 2], [4, 0], [0, 3]]},
     "obstacle 'x': vertices: expected a polygon whose edges do not cross, edges 0 and 2 cross"),
])
def test_bad_shapes_get_one_line(shape: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        Obstacles.from_shapes([shape])
    assert "\n" not in str(err.value) and len(str(err.value)) < 300


def test_names_default_to_their_place_and_are_unique() -> None:
    wall = {"kind": "wall", "start": [0, 0], "end": [1, 0]}
    assert Obstacles.from_shapes([wall, {**wall, "name": "w"}, wall]).names == ("O1", "w", "O3")
    with pytest.raises(ValueError, match="obstacle 'w': name: expected a name of its own"):
        Obstacles.from_shapes([{**wall, "name": "w"}, {**wall, "name": "w"}])


def test_a_polygon_of_the_most_vertices_is_accepted() -> None:
    ang = np.linspace(0.0, 2.0 * np.pi, 1000, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang)]) * 50.0
    obs = Obstacles.from_shapes([{"kind": "polygon", "vertices": ring.tolist()}])
    assert len(obs.vertices) == 1000
    assert obs.signed_distance(np.zeros(2))[0] < -49.9


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), speed=st.sampled_from([1.0, 30.0, 3000.0]),
       turn=st.sampled_from([0.0, 1e-9, 1e-3, 1.0, 50.0, 300.0]), dt=st.sampled_from([0.01, 0.1]))
def test_arc_to_segment_against_dense_sampling(seed: int, speed: float, turn: float, dt: float) -> None:
    """Arcs straight, nearly straight, turning and turning many times within the step, at up to 3,000 m/s."""
    rng = np.random.default_rng(seed)
    n = 16
    q = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    u = np.column_stack([speed * rng.uniform(-1, 1, n), turn * rng.choice([-1.0, 1.0], n)])
    reach = speed * dt
    a = q[:, :2] + rng.uniform(-1, 1, (n, 2)) * reach
    b = a + rng.uniform(-1, 1, (n, 2)) * rng.choice([0.0, 0.1, 1.0], (n, 1)) * max(reach, 1.0)
    dmin, tau = arc_segment_min(q, u, dt, a, b)
    m = 200_001
    t = np.linspace(0.0, dt, m)
    p = arc_step(np.repeat(q[:, None], m, axis=1), np.repeat(u[:, None], m, axis=1), t)[..., :2]
    sampled = segment_distance_pairs(p, a[:, None], b[:, None]).min(axis=1)
    slack = np.abs(u[:, 0]) * dt / (m - 1)  # the samples' spacing along the arc
    assert (dmin <= sampled + 1e-9).all(), (dmin - sampled).max()
    assert (dmin >= sampled - slack - 1e-9).all(), (sampled - slack - dmin).max()
    at = arc_step(q, u, tau)[:, :2]
    np.testing.assert_allclose(segment_distance_pairs(at, a, b), dmin, rtol=0, atol=1e-9)
    assert ((tau >= 0.0) & (tau <= dt)).all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), speed=st.sampled_from([1.0, 30.0, 3000.0]),
       turn=st.sampled_from([0.0, 1e-9, 1.0, 300.0]), moving=st.booleans())
def test_arc_to_circle_against_dense_sampling(seed: int, speed: float, turn: float, moving: bool) -> None:
    """Static and moving circles: the signed clearance over the step, bracketed by ``lower`` and ``dmin``."""
    rng = np.random.default_rng(seed)
    n, dt, t0 = 16, 0.05, 3.0
    q = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    u = np.column_stack([speed * rng.uniform(-1, 1, n), turn * rng.choice([-1.0, 1.0], n)])
    vel = rng.uniform(-20, 20, (n, 2)) if moving else np.zeros((n, 2))
    circles = np.column_stack([q[:, :2] - t0 * vel + rng.uniform(-1, 1, (n, 2)) * speed * dt, rng.uniform(0.1, 3, n)])
    dmin, tau, lower = arc_circle_min(q, u, dt, circles, vel, t0)
    m = 100_001
    t = np.linspace(0.0, dt, m)
    p = arc_step(np.repeat(q[:, None], m, axis=1), np.repeat(u[:, None], m, axis=1), t)[..., :2]
    centre = circles[:, None, :2] + (t0 + t)[None, :, None] * vel[:, None]
    sampled = (np.hypot(*(p - centre).transpose(2, 0, 1)) - circles[:, None, 2]).min(axis=1)
    spacing = (np.abs(u[:, 0]) + np.hypot(vel[:, 0], vel[:, 1])) * dt / (m - 1)
    assert (lower <= sampled + 1e-9).all() and (dmin <= sampled + 1e-9).all()
    assert (dmin >= sampled - spacing - 1e-9).all() and (dmin - lower <= 1e-6).all()
    assert ((tau >= 0.0) & (tau <= dt)).all()


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("w", [5e-324, -1e-310, 1e-300])
def test_a_subnormal_turn_rate_is_the_straight_step_without_a_warning(w: float) -> None:
    """``2 pi / |omega|`` overflows for a subnormal ``omega``: the step is still the straight one, silently."""
    q = np.array([[0.0, 1.0, 0.3], [2.0, -1.0, -2.0]])
    a, b = np.array([[-1.0, 0.0]] * 2), np.array([[1.0, 0.0]] * 2)
    straight = arc_segment_min(q, np.array([[1.0, 0.0], [3.0, 0.0]]), 0.5, a, b)
    tiny = arc_segment_min(q, np.array([[1.0, w], [3.0, w]]), 0.5, a, b)
    assert np.allclose(tiny[0], straight[0], atol=1e-12) and np.allclose(tiny[1], straight[1], atol=1e-12)
