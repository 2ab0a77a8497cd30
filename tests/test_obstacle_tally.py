"""Robot-obstacle clearance over continuous time: against dense sampling of every step, bit for bit without the
prefilter, contact inside a step that the steps miss, and contact episodes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from formation.arcs import DIP
from formation.kinematics import step as arc_step
from formation.metrics import Tally
from formation.obstacle_tally import ObstacleTally
from formation.obstacles import Obstacles

DT = 0.1
SAMPLES = 4001


def field(rng: np.random.Generator) -> Obstacles:
    """A static circle, a moving one, a wall and a non-convex polygon around the origin, drawn by ``rng``."""
    c = rng.uniform(-4.0, 4.0, (2, 2))
    w = rng.uniform(-5.0, 5.0, 4)
    centre = rng.uniform(-3.0, 3.0, 2)
    ang = 2.0 * np.pi * (np.arange(6) + rng.uniform(0.0, 0.4, 6)) / 6
    rad = rng.uniform(0.5, 2.5, 6)
    poly = np.column_stack([centre[0] + rad * np.cos(ang), centre[1] + rad * np.sin(ang)])
    return Obstacles.from_shapes([
        {"kind": "circle", "center": list(c[0]), "radius": float(rng.uniform(0.3, 2.0))},
        {"kind": "circle", "center": list(c[1]), "radius": float(rng.uniform(0.3, 2.0)),
         "velocity": list(rng.uniform(-8.0, 8.0, 2))},
        {"kind": "wall", "start": list(w[:2]), "end": list(w[2:])},
        {"kind": "polygon", "vertices": poly.tolist()},
    ])


def drive(obs: Obstacles, q0: np.ndarray, us: np.ndarray, D: float, *, prefilter: bool = True) -> tuple[
        Tally, ObstacleTally, list[np.ndarray]]:
    """Run the tally over the steps of inputs ``us`` (S, B, N, 2) from poses ``q0`` (B, N, 3); the poses too."""
    B, N = q0.shape[:2]
    tally = Tally.new(B, N, len(obs))
    ot = ObstacleTally(tally, obs, DT, np.full(B, D), prefilter=prefilter)
    mode = np.zeros((B, N), dtype=np.int64)
    q, poses = q0, [q0]
    for k, u in enumerate(us):
        t = k * DT
        ot.observe(k, t, q, mode)
        q_next = arc_step(q, u, DT)
        ot.add(k, t, q, u, q_next, mode)
        q = q_next
        poses.append(q)
    ot.observe(len(us), len(us) * DT, q, mode)
    ot.finish()
    return tally, ot, poses


def dense(obs: Obstacles, poses: list[np.ndarray], us: np.ndarray) -> np.ndarray:
    """Each robot's smallest signed distance to each obstacle over ``SAMPLES`` instants of every step (B, N, K)."""
    tau = np.linspace(0.0, DT, SAMPLES)
    best = np.full((*poses[0].shape[:2], len(obs)), np.inf)
    for k, u in enumerate(us):
        q = poses[k]
        p = arc_step(np.broadcast_to(q[None], (SAMPLES, *q.shape)), np.broadcast_to(u[None], (SAMPLES, *u.shape)),
                     tau[:, None, None])
        sd = obs.signed_distance(p[..., :2], (k * DT + tau)[:, None, None])  # (S, B, N, K)
        best = np.minimum(best, sd.min(axis=0))
    return best


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_clearance_against_dense_sampling_and_without_the_prefilter(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obs = field(rng)
    B, N, S = 2, 4, 6
    q0 = np.concatenate([rng.uniform(-7.0, 7.0, (B, N, 2)), rng.uniform(-np.pi, np.pi, (B, N, 1))], axis=-1)
    v = rng.choice([-1.0, 1.0], (S, B, N)) * rng.uniform(0.0, 40.0, (S, B, N))  # up to 4 m a step
    w = rng.choice([0.0, 1.0, 30.0], (S, B, N)) * rng.uniform(-1.0, 1.0, (S, B, N))
    us = np.stack([v, w], axis=-1)
    tally, _, poses = drive(obs, q0, us, D=1.0)
    other, _, _ = drive(obs, q0, us, D=1.0, prefilter=False)
    np.testing.assert_array_equal(tally.min_clearance, other.min_clearance)
    np.testing.assert_array_equal(tally.t_min_clearance, other.t_min_clearance)
    got, ref = tally.min_clearance, dense(obs, poses, us)
    speed = np.abs(us[..., 0]).max(axis=0)[..., None] + np.hypot(*obs.velocity[1])  # a bound of |h'|
    err = speed * DT / (SAMPLES - 1) + 1e-9  # between two samples the distance moves at most this
    assert np.all(got >= ref - err), "below what the samples allow"
    polygon = np.asarray(obs.kind == 2)
    exact = ~polygon[None, None] | (ref >= 0.0)  # outside a polygon (everywhere for circles and walls): exact
    assert np.all((got <= ref + DIP + 1e-9)[exact]), "a dip missed"
    inside = polygon[None, None] & (ref < 0.0)
    assert np.all(got[inside] <= DIP + 1e-9), "a polygon entered without the boundary being seen"
    assert np.all(tally.min_clearance <= tally.min_clearance_at_steps)


def test_a_body_passing_through_a_wall_inside_one_step_is_seen() -> None:
    """At 200 m/s and dt = 0.1 s the robot is 10 m before the wall at one step and 10 m past it at the next."""
    obs = Obstacles.from_shapes([{"kind": "wall", "name": "thin", "start": [0.0, -5.0], "end": [0.0, 5.0]}])
    q0 = np.array([[[-10.0, 0.0, 0.0]]])
    us = np.array([[[[200.0, 0.0]]]])
    tally, ot, _ = drive(obs, q0, us, D=0.5)
    assert tally.min_clearance_at_steps[0, 0, 0] == 10.0
    assert tally.min_clearance[0, 0, 0] <= 1e-9
    assert abs(tally.t_min_clearance[0, 0, 0] - 0.05) < 1e-9
    ev = ot.events()
    assert ev["t"].tolist() == [tally.t_min_clearance[0, 0, 0]] and ev["other"].tolist() == [0]


def test_contact_episodes_start_after_a_step_out_of_contact() -> None:
    """A robot drives into a circle, out, and back: two episodes, each at its first instant below D."""
    obs = Obstacles.from_shapes([{"kind": "circle", "center": [0.0, 0.0], "radius": 1.0}])
    D = 0.5
    q0 = np.array([[[-5.0, 0.0, 0.0]]])
    v = np.r_[np.full(50, 1.0), np.full(80, -1.0), np.full(80, 1.0)]  # to the centre, 8 m back out, back in
    us = np.stack([v, np.zeros_like(v)], axis=-1)[:, None, None, :]
    tally, ot, poses = drive(obs, q0, us, D)
    x = np.array([p[0, 0, 0] for p in poses])
    touching = np.abs(x) - 1.0 < D
    starts = np.flatnonzero(touching[1:] & ~touching[:-1]) + 1
    ev = ot.events()
    assert len(ev["t"]) == len(starts) == 2
    np.testing.assert_allclose(ev["t"], starts * DT, atol=1e-9)
    assert abs(tally.min_clearance[0, 0, 0] + 1.0) < 1e-9  # at the centre


def test_no_dip_is_lost_to_the_prefilter_on_a_long_pass() -> None:
    """A robot drives past a circle at 1 m/s for 20 s: its closest approach inside a step is the law's."""
    obs = Obstacles.from_shapes([{"kind": "circle", "center": [0.0, 2.0], "radius": 1.0}])
    q0 = np.array([[[-10.05, 0.0, 0.0]]])  # the closest instant falls inside a step, 0.05 s past one
    us = np.tile(np.array([1.0, 0.0]), (200, 1, 1, 1))
    tally, _, _ = drive(obs, q0, us, D=0.1)
    assert abs(tally.min_clearance[0, 0, 0] - 1.0) < 1e-9
    assert abs(tally.t_min_clearance[0, 0, 0] - 10.05) < 1e-6
    assert tally.min_clearance_at_steps[0, 0, 0] > 1.0 + 5e-4
