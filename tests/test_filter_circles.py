"""The safety filter keeps every follower clear of circular obstacles, static or moving, in continuous time."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import formation as fm
from formation.safety import DEFAULT_FILTER
from formation.scenario import parse_scenario
from formation.schema import ScenarioError

D = 1.0


def scenario(rng: np.random.Generator, moving: bool) -> dict[str, Any]:
    """A reference along y = 0 at 1 m/s, three followers scattered behind it, eight circles around its path."""
    followers = [{"name": f"F{k}", "pose": [*rng.uniform(-25.0, 0.0, 1), *rng.uniform(-15.0, 15.0, 1),
                                            float(rng.uniform(-np.pi, np.pi))],
                  "offset": [float(r), float(l)]} for k, (r, l) in enumerate(((5.0, 5.0), (-5.0, 5.0), (0.0, 10.0)),
                                                                            start=1)]
    circles = []
    for k in range(8):
        c = {"kind": "circle", "center": [float(rng.uniform(-10.0, 40.0)), float(rng.uniform(-12.0, 12.0))],
             "radius": float(rng.uniform(0.3, 2.0))}
        if moving and k < 3:
            c["velocity"] = [float(v) for v in rng.uniform(-1.0, 1.0, 2)]
        circles.append(c)
    return {"name": "field", "robot": {"D": D, "d": 0.5}, "sim": {"duration": 30.0, "dt": 0.05},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0]}, "follower": followers,
            "obstacle": circles}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), moving=st.booleans())
def test_no_follower_touches_a_circle_and_each_keeps_its_floor(seed: int, moving: bool) -> None:
    """Starts at the barrier or more from every circle: every follower keeps ``D + margin - slack`` from every
    circle at every instant (the pairs' floor with contact at D + r), under vr-only, which drives straight at them."""
    rng = np.random.default_rng(seed)
    try:
        sc = parse_scenario(scenario(rng, moving), "field.toml")
    except ScenarioError:
        assume(False)  # a start touching a circle, or the reference's path through one
        return
    obs = sc.obstacle_set()
    assert obs is not None
    poses = np.array([f.pose for f in sc.followers])[:, :2]
    p = DEFAULT_FILTER
    assume(bool((obs.signed_distance(poses) >= D + p.margin).all()))
    run = fm.simulate(sc, "vr-only+filter")
    s = run.summary
    floor = D + p.margin - p.slack
    near = min(s["obstacle_clearance"][f.name] for f in sc.followers)
    assert near >= floor - 1e-9, (near, s["obstacle_clearance_obstacle"])
    assert not s["obstacle_contact"] or s["obstacle_clearance"]["R"] < D


def test_on_the_circles_scenario_vr_only_drives_through_a_rock_proposed_goes_round() -> None:
    """The built-in ``circles`` (docs/safety.md, "Obstacles"): the figures quoted there. ``proposed`` goes round
    the rocks by its obstacle case and is in formation by 120 s; the filter around it never changes a command."""
    sc = fm.load_scenario("circles")
    plain = fm.simulate(sc, "vr-only").summary
    around = fm.simulate(sc, "proposed").summary
    filtered = fm.simulate(sc, "proposed+filter").summary
    assert plain["obstacle_contact"] and round(plain["obstacle_clearance_overall"], 3) == -2.0
    for s in (around, filtered):
        assert not s["obstacle_contact"] and not s["contact"] and s["reached"]
        assert abs(s["obstacle_clearance_overall"] - 4.928) < 5e-3, s["obstacle_clearance_overall"]
        assert abs(s["min_distance_overall"] - 7.383) < 5e-3 and 83.0 < max(s["time_to_formation"].values()) < 84.0
    assert filtered["interventions"] == 0
    held = fm.simulate(sc, "vr-only+filter").summary  # the filter alone: safe, held behind rock2
    assert not held["obstacle_contact"] and not held["contact"] and not held["reached"]
    assert abs(held["obstacle_clearance_overall"] - 3.9) < 5e-3 and held["formation_error_final"]["F1"] > 100.0


def test_the_backup_filter_refuses_moving_circles_only() -> None:
    with pytest.raises(ScenarioError, match=r"circles: obstacle\[4\]\.velocity: supervisor 'vr-only\+backup': the "
                                            r"backup filter keeps clear of static obstacles only, and 'walker1' moves"):
        fm.load_scenario("circles").with_options(supervisor="vr-only+backup")
    fm.load_scenario("corridor").with_options(supervisor="vr-only+backup")  # polygons: taken


def test_cbf_rows_against_circles_are_the_certificate_of_each_follower() -> None:
    """One row per follower and circle, on that follower's velocity only: ``n . (w_i - v_c) >= -gamma h / (2 r)``."""
    from formation.comparators.qp import circle_constraints

    rng = np.random.default_rng(7)
    B, N, C = 3, 4, 5
    p = rng.uniform(-20.0, 20.0, (B, N, 2))
    centre = rng.uniform(-20.0, 20.0, (B, C, 2))
    vel = rng.uniform(-2.0, 2.0, (C, 2))
    s = rng.uniform(1.0, 5.0, (B, C))
    A, b = circle_constraints(p, centre, vel, s, gamma=0.7)
    assert A.shape == (B, (N - 1) * C, 2 * (N - 1)) and b.shape == (B, (N - 1) * C)
    w = rng.uniform(-3.0, 3.0, (B, N - 1, 2))
    for k in range(B):
        for i in range(1, N):
            for c in range(C):
                e = p[k, i] - centre[k, c]
                r = np.hypot(*e)
                h = r * r - s[k, c] ** 2
                lhs = 2.0 * e @ (w[k, i - 1] - vel[c]) + 0.7 * h  # >= 0 is the certificate
                row = (i - 1) * C + c
                got = A[k, row] @ w[k].ravel() - b[k, row]
                assert got == pytest.approx(lhs / (2.0 * r), abs=1e-9)
                assert not A[k, row].reshape(N - 1, 2)[np.arange(N - 1) != i - 1].any()


def test_cbf_keeps_clear_of_a_circle_on_a_followers_lane_and_refuses_ordered() -> None:
    """A rock on F1's lane, met at an angle: plain VR tracking drives through it, cbf around it."""
    doc = {"name": "lane", "sim": {"duration": 40.0, "dt": 0.01},
           "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0]},
           "follower": [{"name": "F1", "pose": [-10.0, -25.0, 0.5], "offset": [10.0, 10.0]}],
           "obstacle": [{"kind": "circle", "name": "rock", "center": [12.0, -11.0], "radius": 1.5}]}
    sc = parse_scenario(doc, "lane.toml")
    assert fm.simulate(sc, "vr-only").summary["obstacle_contact"]
    s = fm.simulate(sc, "cbf").summary
    assert not s["obstacle_contact"] and s["obstacle_clearance"]["F1"] > sc.robot.D
    with pytest.raises(ScenarioError, match=r"supervisor\.cbf\.priority: supervisor 'cbf': priority 'ordered' does "
                                            r"not keep clear of obstacles yet"):
        parse_scenario({**doc, "supervisor": {"name": "cbf", "cbf": {"priority": "ordered"}}}, "lane.toml")


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_orca_takes_the_whole_of_a_conflict_with_a_circle(seed: int) -> None:
    """One follower, one circle (static or moving), the preferred velocity straight at it: the new velocity keeps
    the combined disc out of the way for the time horizon (ORCA's half-plane with responsibility 1)."""
    from formation.comparators.orca import orca_velocities

    rng = np.random.default_rng(seed)
    tau, radius, r = 5.0, 3.0, float(rng.uniform(0.5, 3.0))
    p = np.zeros((1, 2, 2))
    p[0, 0] = [-100.0, 0.0]  # the reference, far away
    c = rng.uniform(-30.0, 30.0, 2)
    assume(np.hypot(*c) > radius + r + 0.5)
    vc = rng.uniform(-2.0, 2.0, 2) * rng.integers(0, 2)
    pref = np.zeros((1, 2, 2))
    pref[0, 1] = c / np.hypot(*c) * rng.uniform(1.0, 10.0)
    vel = pref.copy()
    w = orca_velocities(p, vel, pref, np.array([radius]), np.array([[1.0, 20.0]]), tau=tau, dt=0.01,
                        circles=(c[None, None], vc[None, None], np.array([[r]])))[0, 0]
    s = np.linspace(0.0, tau, 2001)
    gap = np.hypot(*(c[:, None] + np.outer(vc - w, s)))  # the centre relative to the follower over the horizon
    assert gap.min() >= radius + r - 1e-6
