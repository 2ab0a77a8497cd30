"""Supervisor geometry and behaviour properties (hypothesis)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formation as fm
from formation.sampling import random_starts
from formation.sim import simulate_batch
from formation.supervisor.baseline import accessible_point
from formation.supervisor.geometry import gather, pair_values, select
from formation.supervisor.proposed import CASE1, rear_point
from formation.supervisor.switching import feasible_lengths

coord = st.floats(-50, 50, allow_nan=False)
point = st.tuples(coord, coord).map(np.array)


# -- geometry helpers ----------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(s=st.floats(0.5, 40), l1=st.floats(0.5, 30), l2=st.floats(0.01, 60), m=st.floats(0.01, 0.2))
def test_feasible_lengths_make_circles_cross(s, l1, l2, m):
    out = float(feasible_lengths(np.array(s), np.array(l1), np.array(l2), m))
    if s > m and s + l1 - m > abs(s - l1) + m:
        assert abs(s - l1) < out < s + l1  # two crossing points
    if abs(s - l1) + m <= l2 <= s + l1 - m:
        assert out == l2  # already fine: untouched


@settings(max_examples=100, deadline=None)
@given(a=point, b=point, own=point, target=point)
def test_accessible_point_is_admissible_and_nearest(a, b, own, target):
    R, m = 11.1, 3.0
    if np.hypot(*(b - a)) < 1.0:
        return
    p = accessible_point(a, b, own, target, np.array(R), m)
    t_hat = (b - a) / np.hypot(*(b - a))
    n_hat = np.array([-t_hat[1], t_hat[0]])
    if abs(np.dot(own - a, n_hat)) < 1e-6:
        return  # own point on the line: either side is a valid reading
    side = 1.0 if np.dot(own - a, n_hat) >= 0 else -1.0

    def admissible(x: np.ndarray) -> np.ndarray:
        return (
            (side * ((x - a) @ n_hat) >= m - 1e-7)
            & (np.hypot(*(x - a).T) >= R - 1e-7)
            & (np.hypot(*(x - b).T) >= R - 1e-7)
        )

    assert admissible(p[None])[0]
    # No admissible point of a fine grid around the target, reaching just past p, is nearer.
    dist = np.hypot(*(p - target))
    g = np.linspace(-1.0, 1.0, 241) * (dist + 1.0)
    grid = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + target
    ok = grid[admissible(grid)]
    assert len(ok) > 0  # the window reaches past p, which is admissible, so the grid finds admissible points
    best = np.hypot(*(ok - target).T).min()
    # the grid admits points up to 1e-7 inside the constraints, so it may find one that much nearer than p
    assert dist <= best + 1e-6


@settings(max_examples=100, deadline=None)
@given(pi=point, pj=point, side=st.sampled_from([-1.0, 1.0]))
def test_rear_point_on_circle_and_perpendicular(pi, pj, side):
    if np.hypot(*(pi - pj)) < 1e-3:
        return
    px = rear_point(pi, pj, np.array(11.1), np.array(side))
    assert math.isclose(np.hypot(*(px - pj)), 11.1, rel_tol=1e-12)
    assert abs(np.dot(px - pj, pi - pj)) < 1e-9 * (1 + np.hypot(*(pi - pj)))
    cross = (pi - pj)[0] * (px - pj)[1] - (pi - pj)[1] * (px - pj)[0]
    assert np.sign(cross) == side  # +1: counter-clockwise of the follower


def test_gather_select_pair_values():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 3, 2))
    idx = rng.integers(-1, 3, size=(4, 3))
    want = np.stack([[x[b, max(idx[b, i], 0)] for i in range(3)] for b in range(4)])
    assert np.array_equal(gather(x, idx), want)
    m = rng.normal(size=(4, 3, 3))
    assert np.array_equal(
        pair_values(m, idx), np.array([[m[b, i, max(idx[b, i], 0)] for i in range(3)] for b in range(4)])
    )
    c1, c2 = rng.random((4, 3)) < 0.5, rng.random((4, 3)) < 0.5
    assert np.array_equal(select([c1, c2], [1, 2], 0), np.select([c1, c2], [1, 2], 0))


# -- behaviour -----------------------------------------------------------------

BASE = dataclasses.replace(
    fm.load_scenario("paper"), gains=fm.Gains(), sim=fm.SimParams(duration=30.0, dt=0.02)
)
start = st.tuples(
    st.floats(10, 40), st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi)
)  # radius, bearing and heading around the reference


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(f1=start, f2=start)
def test_proposed_never_nonfinite_never_stalls(f1, f2):
    """Random three-robot starts without initial overlap: finite, and nobody stalls."""
    poses = [
        (100 + r * math.cos(b), r * math.sin(b), h) for r, b, h in (f1, f2)
    ]
    if math.dist(poses[0][:2], poses[1][:2]) < 2 * BASE.robot.D:
        return  # overlapping start: rejected by validation
    sc = dataclasses.replace(
        BASE,
        followers=tuple(dataclasses.replace(f, pose=p) for f, p in zip(BASE.followers, poses, strict=True)),
    )
    res = fm.simulate(sc, "proposed")
    assert np.isfinite(res.q).all() and np.isfinite(res.u).all()
    sw = sc.switching
    ll = res.mode[:, 1:] >= CASE1
    # No follower is stuck in one case past max_dwell (+ the time to get clear).
    for i in range(ll.shape[1]):
        run = 0.0
        longest = 0.0
        for k in range(1, len(res.t)):
            same = ll[k, i] and res.mode[k, i + 1] == res.mode[k - 1, i + 1]
            run = run + (res.t[k] - res.t[k - 1]) if same else 0.0
            longest = max(longest, run)
        assert longest <= sw.max_dwell + 5.0
    # No follower stands still away from its place for the last 5 s.
    last = res.t >= res.t[-1] - 5.0
    err = res.formation_error()[last, 1:]
    still = np.abs(res.u[last, 1:, 0]) < 1e-3
    assert not (still & (err > 0.5)).all(axis=0).any()


def test_many_followers_respect_priorities():
    """Six followers: the rules apply against the reference and every higher-priority follower."""
    followers = tuple(
        fm.FollowerSpec(f"F{k}", (60.0, -10.0 * k, 0.0), (r, l))
        for k, (r, l) in enumerate([(10, 10), (-10, 10), (10, 22), (-10, 22), (0, 16), (0, 30)], start=1)
    )
    sc = dataclasses.replace(
        BASE, followers=followers, reference=fm.ReferenceSpec(pose=(100.0, 0.0, 0.0), velocity=(2.0, 0.0))
    ).with_options(duration=80.0)  # large offsets (l = 30) converge slowly under VR tracking
    plant = random_starts(sc, 10, np.random.default_rng(11), radius=(8.0, 45.0))
    br = simulate_batch(plant, "proposed", record=True)
    assert np.isfinite(br.q).all()
    names = plant.names
    for b in range(plant.B):
        for e in br.events.rows(b, names, br.modes):
            if e["event"] == "switch-to-ll":
                i = names.index(e["robot"])
                for leader in (e["leader1"], e["leader2"]):
                    if leader in names:  # a robot leader: the reference or a higher-priority follower
                        assert names.index(leader) < i
                assert names.index(e["other"]) < i
    reached = (br.tally.final_error[:, 1:] < 0.5).mean()
    assert reached > 0.85
    assert not (br.mode[-1, :, 1:] >= CASE1).any()


def test_follower_straight_ahead_goes_around_the_reference():
    """Follower, reference and its place collinear (l-l exactly on its singular line).

    Case 1 must take it around the reference, not through it, and not leave it
    stuck on the line.
    """
    sc = fm.parse_scenario(
        {
            "sim": {"duration": 30.0, "dt": 0.01},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [2.0, 0.0]},
            "follower": [{"name": "F1", "pose": [20.0, 0.0, 0.0], "offset": [0.0, 10.0]}],
        }
    )
    res = fm.simulate(sc, "proposed")
    cases = [e["case"] for e in res.events if e["event"] == "switch-to-ll"]
    assert cases == [1]
    assert res.summary["contact"] is False
    assert res.summary["min_distance"]["R-F1"] > 2 * (sc.robot.D + sc.robot.d) - 0.5
    assert res.summary["reached"] is True
