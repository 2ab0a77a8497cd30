"""The backup filter with a turning reference: the reference's future path against brute force, its poses
against the simulator's, and the certificate on random turning paths among obstacles (continuous time)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import formation as fm
from _recorder import Recorder
from formation.kinematics import step
from formation.safety.backup import DEFAULT_BACKUP
from formation.safety.backup_reference import future_distance, future_path, reference_poses
from formation.safety.certificate import certify_start
from formation.scenario import parse_scenario
from formation.schema import ScenarioError
from formation.sim import BackendError

D = 1.0


def _schedule(rng: np.random.Generator, pieces: int, t0: float = 0.0) -> list[list[float]]:
    """Changes ``[t, v, omega]`` every 2-8 s: speeds 0.5-2 m/s, turn rates within 0.4 rad/s (some straight)."""
    out, t = [], t0
    for _ in range(pieces):
        t += float(rng.uniform(2.0, 8.0))
        w = 0.0 if rng.random() < 0.3 else float(rng.uniform(-0.4, 0.4))
        out.append([round(t, 2), float(rng.uniform(0.5, 2.0)), w])
    return out


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), k0=st.integers(0, 600))
def test_the_future_distance_is_the_closest_point_of_the_path(seed: int, k0: int) -> None:
    """Against the path sampled at 100,001 points a piece (the last one round its whole circle, or 300 s along
    its ray): never more than the samples' smallest distance, and no less than it by more than half the gap
    between samples."""
    rng = np.random.default_rng(seed)
    dt = 0.05
    sched = np.array(_schedule(rng, 4))
    u0 = np.array([[1.0, float(rng.uniform(-0.3, 0.3))]])
    q = np.array([[*rng.uniform(-5.0, 5.0, 2), rng.uniform(-np.pi, np.pi)]])
    pose = reference_poses(q, u0, sched, dt, 0, k0)[:, -1]
    p = rng.uniform(-60.0, 60.0, (1, 7, 2))
    got = future_distance(p, pose, u0, sched, dt, k0)
    path = future_path(pose, u0, sched, dt, k0)
    samples, gap = [], 0.0
    for j in range(path.span.size):
        v, w = path.u[0, j]
        span = path.span[j]
        if not np.isfinite(span):  # the last piece: its whole circle, or a ray far past the points
            span = 2.0 * np.pi / abs(w) if w != 0.0 else 300.0
        t = np.linspace(0.0, span, 100_001)
        gap = max(gap, abs(v) * (t[1] - t[0]))
        samples.append(step(path.q[0, j][None], path.u[0, j][None], t)[:, :2])
    pts = np.concatenate(samples)
    near = np.hypot(*np.moveaxis(p[0][:, None, :] - pts[None], -1, 0)).min(axis=1)
    assert (got[0] <= near + 1e-9).all()
    assert (got[0] >= near - 0.5 * gap - 1e-9).all()  # samples at most gap apart along the path


def test_the_reference_poses_are_the_simulators() -> None:
    """``reference_poses`` from the start and from step 137 against the reference's trajectory of a run."""
    rng = np.random.default_rng(4)
    doc = {"name": "s", "sim": {"duration": 30.0, "dt": 0.05},
           "reference": {"pose": [0.0, 0.0, 0.3], "velocity": [1.5, 0.1], "schedule": _schedule(rng, 4)},
           "follower": [{"name": "F1", "pose": [-10.0, -10.0, 0.0], "offset": [5.0, 5.0]}]}
    sc = parse_scenario(doc, "s.toml")
    run = fm.simulate(sc, "vr-only")
    plant = sc.to_plant()
    for k0 in (0, 137):
        got = reference_poses(run.pose[k0, 0][None], plant.u_ref, plant.schedule, plant.dt, k0, plant.steps - k0)
        np.testing.assert_allclose(got[0], run.pose[k0:, 0], atol=1e-9)


def field(rng: np.random.Generator, model: str = "unicycle") -> dict[str, Any]:
    """A reference turning along a random schedule at up to 2 m/s, three followers behind it, static circles
    and pentagons scattered round its start; limits v_max 3 m/s, omega_max 1.5 rad/s."""
    followers = [{"name": f"F{k}", "pose": [float(rng.uniform(-25.0, 0.0)), float(rng.uniform(-15.0, 15.0)),
                                            float(rng.uniform(-np.pi, np.pi))], "offset": [float(r), float(l)]}
                 for k, (r, l) in enumerate(((5.0, 5.0), (-5.0, 5.0), (0.0, 10.0)), start=1)]
    shapes: list[dict[str, Any]] = []
    for _ in range(4):
        c = rng.uniform(-40.0, 40.0, 2)
        if rng.random() < 0.5:
            shapes.append({"kind": "circle", "center": [float(x) for x in c], "radius": float(rng.uniform(0.5, 2.5))})
        else:
            r, ang = float(rng.uniform(1.0, 3.0)), np.sort(rng.uniform(0.0, 2 * np.pi, 5))
            shapes.append({"kind": "polygon", "vertices": [[float(c[0] + r * np.cos(t)), float(c[1] + r * np.sin(t))]
                                                           for t in ang]})
    dyn = {"dynamics": {"model": "unicycle-accel", "accel": 2.0, "alpha": 4.0}} if model == "unicycle-accel" else {}
    return {"name": "turning", "robot": {"D": D, "d": 0.5, "v_max": 3.0, "omega_max": 1.5},
            "sim": {"duration": 20.0, "dt": 0.05},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, float(rng.uniform(-0.2, 0.2))],
                          "schedule": _schedule(rng, 4)},
            "follower": followers, "obstacle": shapes, **dyn}


def _scenario(seed: int, model: str = "unicycle") -> fm.Scenario | None:
    try:
        return parse_scenario(field(np.random.default_rng(seed), model), "turning.toml")
    except ScenarioError:
        return None  # a start touching an obstacle, or the reference's path meeting one


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), model=st.sampled_from(["unicycle", "unicycle-accel"]))
def test_the_certificate_holds_on_random_turning_paths(seed: int, model: str) -> None:
    """vr-only+backup under limits behind a reference that turns along a schedule, among obstacles: on every
    start not infeasible, no contact of either kind over continuous time, every pair keeps its start barrier
    and every follower its obstacle barrier."""
    sc = _scenario(seed, model)
    assume(sc is not None)
    assert sc is not None
    plant = sc.to_plant()
    cert = certify_start(plant)
    assume(not cert.infeasible[0])
    s = fm.simulate(sc, "vr-only+backup").summary
    assert not s["contact"] and not s["obstacle_contact"]
    low = np.where(np.eye(plant.N, dtype=bool), np.inf, cert.barrier[0]).min()
    assert s["min_distance_overall"] >= min(low, 2 * D + DEFAULT_BACKUP.margin) - 1e-6
    floor = cert.obstacle_barrier[0, 1:].min(axis=-1)
    for k, f in enumerate(sc.followers):
        assert s["obstacle_clearance"][f.name] >= floor[k] - 1e-6, f.name


def test_without_the_filter_vr_only_touches_on_those_paths() -> None:
    """The same fields, plain vr-only: a contact of some kind in some of them (the test above has something to
    hold)."""
    hits = runs = 0
    for seed in range(12):
        sc = _scenario(seed)
        if sc is None:
            continue
        runs += 1
        s = fm.simulate(sc, "vr-only").summary
        hits += bool(s["contact"] or s["obstacle_contact"])
    assert runs >= 6 and hits >= 2, (hits, runs)


def test_a_stop_plan_may_not_lie_on_the_references_path_ahead() -> None:
    """A follower standing 20 m ahead on a reference's straight path: its only backup (at rest) meets the
    reference, so the start is infeasible; 20 m to the side it is certified."""
    base = {"name": "ahead", "robot": {"D": D, "d": 0.5, "v_max": 3.0, "omega_max": 1.5},
            "sim": {"duration": 10.0, "dt": 0.05},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0], "schedule": [[50.0, 1.0, 0.1]]},
            "follower": [{"name": "F1", "pose": [20.0, 0.0, 0.0], "offset": [0.0, 5.0]}]}
    assert certify_start(parse_scenario(base, "a.toml").to_plant()).infeasible[0]
    base["follower"][0]["pose"] = [0.0, -20.0, 0.0]
    assert not certify_start(parse_scenario(base, "a.toml").to_plant()).infeasible[0]


def test_a_constantly_turning_reference_runs_on_numpy_and_numba_refuses_it() -> None:
    doc = {"name": "circle", "robot": {"D": D, "d": 0.5, "v_max": 3.0, "omega_max": 1.5},
           "sim": {"duration": 20.0, "dt": 0.05}, "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.05]},
           "follower": [{"name": "F1", "pose": [-10.0, -10.0, 0.0], "offset": [5.0, 5.0]}]}
    sc = parse_scenario({**doc, "supervisor": {"name": "proposed+backup"}}, "c.toml")
    s = fm.simulate(sc).summary
    assert not s["contact"] and s["start_certificate"] == "certified"
    with pytest.raises(BackendError, match=r"a turning reference under \+backup \(the numpy engine runs it\)"):
        fm.simulate(sc, backend="numba")
    assert fm.simulate(sc, "proposed", backend="numba").summary["contact"] is False  # the kernels run the rest


def test_city_block_under_limits_and_the_backup_filter() -> None:
    """The built-in city-block (a scheduled reference round a block) under v_max 5, omega_max 2 and
    proposed+backup, at dt = 0.1 s: no contact of either kind over continuous time, every pair at its barrier or
    more (reach is measured at dt = 0.01 s by benchmarks/backup_world.py, docs/safety.md)."""
    sc = fm.load_scenario("city-block").with_options(dt=0.1)
    sc = sc.with_options(supervisor="proposed+backup")
    from dataclasses import replace

    sc = replace(sc, robot=sc.robot.replace(v_max=5.0, omega_max=2.0))
    s = fm.simulate(sc).summary
    assert s["start_certificate"] == "certified"
    assert not s["contact"] and not s["obstacle_contact"]
    assert s["min_distance_overall"] >= 2 * sc.robot.D + DEFAULT_BACKUP.margin - 1e-6


def test_what_docs_safety_says_of_city_block_under_limits() -> None:
    """docs/safety.md "A turning reference under the backup filter" against its table (backup-world.json)."""
    import json
    from pathlib import Path

    root = Path(__file__).parents[1]
    data = json.loads((root / "docs/data/backup-world.json").read_text(encoding="utf-8"))["results"]
    rows = {r["supervisor"]: r["numbers"] for r in data["rows"]}
    b = rows["proposed+backup"]
    assert data["dt"] == 0.01 and data["limits"] == {"v_max": 5.0, "omega_max": 2.0}
    assert not b["contact"] and not b["obstacle_contact"] and b["start_certificate"] == "certified"
    assert b["min_distance_overall"] >= 2 * 3.0 + DEFAULT_BACKUP.margin - 1e-6
    assert b["obstacle_clearance_overall"] >= 3.0 + DEFAULT_BACKUP.margin - 1e-6
    text = (root / "docs/safety.md").read_text(encoding="utf-8")
    said = "The backup filter's run has no contact of either kind, but it does\nnot bring every follower into place"
    assert (said in text) == (not b["reached"])


def test_committed_plans_are_their_commands_behind_a_turning_reference() -> None:
    """No obstacle, a reference turning for ever: after every step each follower's committed plan is the arcs of
    its own commands from where it is (a plan kept at rest stays where it rests), so the others check against
    where it will be."""
    doc = {"name": "circle", "robot": {"D": D, "d": 0.5, "v_max": 3.0, "omega_max": 1.5},
           "sim": {"duration": 15.0, "dt": 0.05}, "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.05]},
           "follower": [{"name": f"F{k}", "pose": [-10.0 * k, -8.0 * k, 0.0], "offset": [5.0 * k, 5.0]}
                        for k in (1, 2)]}
    rec = Recorder(fm.get_supervisor("vr-only+backup"))
    run = fm.simulate(parse_scenario(doc, "c.toml"), rec)
    dt = 0.05
    for k, st_ in enumerate(rec.states[1:-1], start=1):
        P, U = st_.plan_p[0, 1:], st_.plan_u[0, 1:]  # (F, K + 1, 2), (F, K, 2)
        np.testing.assert_allclose(P[:, 0], run.pose[k, 1:, :2], atol=1e-6)
        pose = run.pose[k, 1:].copy()
        for n in range(U.shape[1]):
            pose = step(pose, U[:, n], dt)
            np.testing.assert_allclose(pose[:, :2], P[:, n + 1], atol=1e-6, err_msg=f"step {k}, plan step {n}")
