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


def test_on_the_circles_scenario_the_filter_goes_around_the_rocks_proposed_drives_through() -> None:
    """The built-in ``circles`` (docs/safety.md, "Obstacles"): the figures quoted there."""
    sc = fm.load_scenario("circles")
    plain = fm.simulate(sc, "proposed").summary
    filtered = fm.simulate(sc, "proposed+filter").summary
    assert plain["obstacle_contact"] and round(plain["obstacle_clearance_overall"], 3) == -2.0
    assert not filtered["obstacle_contact"] and round(filtered["obstacle_clearance_overall"], 3) == 3.9
    assert not filtered["contact"] and not filtered["reached"]


def test_walls_and_polygons_are_refused_by_the_filter_and_obstacles_by_the_backup_filter() -> None:
    sc = fm.load_scenario("obstacles")
    with pytest.raises(ScenarioError, match=r"obstacle\[2\]\.kind: supervisor 'proposed\+filter': the safety filter "
                                            r"\(\+filter\) keeps clear of circles only"):
        sc.with_options(supervisor="proposed+filter")
    with pytest.raises(ScenarioError, match=r"obstacle: supervisor 'vr-only\+backup': the backup filter"):
        fm.load_scenario("circles").with_options(supervisor="vr-only+backup")
