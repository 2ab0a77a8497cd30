"""``orca``: the batched numpy ORCA against RVO2 (pyrvo), and the closed loop."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import formation as fm
from _safety_cases import HEAD_ON, F, scenario
from formation.comparators import DEFAULT_ORCA, ORCA, ORCAParams
from formation.comparators.orca import orca_velocities, orca_velocities_pyrvo
from formation.comparators.projection import point_ahead, uni_to_si
from formation.supervisor.base import VR
from formation.supervisor.geometry import Geometry

#: numpy (float64) vs RVO2 (float32): new velocities agree to this [m/s]
VELOCITY_TOL = 5e-4



def random_agents(rng: np.random.Generator, B: int, N: int):
    pos = rng.uniform(-15, 15, (B, N, 2))
    vel = rng.normal(0, 3, (B, N, 2))
    pref = rng.normal(0, 3, (B, N, 2))
    radius = rng.uniform(1.0, 4.5, B)
    speed = np.hypot(pref[..., 0], pref[..., 1])
    max_speed = np.maximum(rng.uniform(2, 8, (B, N)), speed * rng.choice([0.5, 1.0], (B, N)))
    max_speed[:, 0] = speed[:, 0] + 1e-3
    return pos, vel, pref, radius, max_speed


@pytest.mark.parametrize("N", [2, 3, 4, 5])
def test_numpy_orca_matches_pyrvo(N):
    """600 random instances: collisions, infeasible programs (linearProgram3), speed limits."""
    pytest.importorskip("pyrvo")
    rng = np.random.default_rng(N)
    args = random_agents(rng, 150, N)
    a, infeasible = orca_velocities(*args, tau=2.0, dt=0.01, return_infeasible=True)
    b = orca_velocities_pyrvo(*args, tau=2.0, dt=0.01)
    np.testing.assert_allclose(a, b, rtol=0, atol=VELOCITY_TOL)
    if N >= 3:
        assert infeasible.sum() >= 5  # the least-penetration branch is exercised


def test_numpy_orca_matches_pyrvo_with_neighbour_limits():
    pytest.importorskip("pyrvo")
    args = random_agents(np.random.default_rng(9), 150, 5)
    kw = {"tau": 1.0, "dt": 0.02, "neighbor_dist": 12.0, "max_neighbors": 2}
    np.testing.assert_allclose(
        orca_velocities(*args, **kw), orca_velocities_pyrvo(*args, **kw), rtol=0, atol=VELOCITY_TOL
    )


def test_numpy_orca_matches_pyrvo_along_the_paper_run(paper_runs):
    """The situations the paper run meets (every 20th step): the same new velocities.

    The closed loop rides the ORCA boundary (points ahead exactly ``2 radius``
    apart, to 1e-6 m); there RVO2's single precision puts a pair on the other
    side of its ``distSq > combinedRadiusSq`` test, i.e. in its "collision"
    branch, and the velocities differ by up to 0.1 m/s. Every disagreement
    must be such a state, and most states agree.
    """
    pytest.importorskip("pyrvo")
    res = paper_runs["orca"]
    plant = res.scenario.to_plant()
    k = np.arange(1, len(res.t), 20)
    q, u_prev = res.q[k], res.u[k - 1]
    plants = plant.repeat(len(k))
    u_nom = Geometry.of(q, plants.initial_velocity(), plants).u_vr
    a = ORCA().velocities(q, u_nom, u_prev, plants)
    b = ORCA(ORCAParams(solver="pyrvo")).velocities(q, u_nom, u_prev, plants)
    pref = uni_to_si(q, u_nom, DEFAULT_ORCA.L)[:, 1:]
    assert (np.abs(a - pref).max(axis=(1, 2)) > 1e-3).sum() >= 10  # ORCA acts on this run
    p = point_ahead(q, DEFAULT_ORCA.L)
    iu = np.triu_indices(p.shape[1], 1)
    dist = np.hypot(*(p[:, iu[0]] - p[:, iu[1]]).transpose(2, 0, 1))
    radius = DEFAULT_ORCA.agent_radius(plants.D, plants.d)
    on_boundary = np.abs(dist - 2 * radius[:, None]).min(axis=1) < 1e-5
    agree = np.abs(a - b).max(axis=(1, 2)) <= VELOCITY_TOL
    assert (agree | on_boundary).all()
    assert agree.mean() > 0.75 and (~on_boundary).sum() >= 20


def test_far_apart_orca_keeps_the_preferred_velocity():
    sc = scenario([F("F1", (-12.0, -9.0, 0.3), (10.0, 10.0)), F("F2", (0.0, 12.0, -0.2), (-10.0, 1.0))],
                  duration=10.0)
    a = fm.simulate(sc, "vr-only")
    b = fm.simulate(sc, ORCA(ORCAParams(time_horizon=0.5)))
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", HEAD_ON)
def test_head_on_no_contact(name):
    """ORCA keeps the points ahead 2 radius apart (to 1e-2 m) where VR tracking alone collides."""
    sc = scenario(HEAD_ON[name])
    res = fm.simulate(sc, "orca")
    p = point_ahead(res.q, DEFAULT_ORCA.L)
    iu = np.triu_indices(p.shape[1], 1)
    dist = np.hypot(*(p[:, iu[0]] - p[:, iu[1]]).transpose(2, 0, 1))
    radius = float(DEFAULT_ORCA.agent_radius(sc.robot.D, sc.robot.d))
    assert dist.min() >= 2 * radius - 1e-2
    assert res.summary["contact"] is False
    assert res.summary["min_distance_overall"] >= 2 * (sc.robot.D + sc.robot.d) - 1e-2


def test_full_responsibility_option():
    """``ref_responsibility = 1`` takes the whole change against the reference in one step."""
    rng = np.random.default_rng(3)
    args = random_agents(rng, 200, 2)
    half = orca_velocities(*args, tau=2.0, dt=0.01)
    full = orca_velocities(*args, tau=2.0, dt=0.01, ref_responsibility=1.0)
    assert (np.abs(full - half).max(axis=(1, 2)) > 1e-6).mean() > 0.2
    with pytest.raises(ValueError, match="pyrvo"):
        ORCAParams(solver="pyrvo", ref_responsibility=1.0)


# -- conformance on the paper scenario ----------------------------------------------


def test_paper_scenario_no_contact(paper_runs):
    res = paper_runs["orca"]
    assert np.isfinite(res.q).all() and np.isfinite(res.u).all()
    assert res.summary["contact"] is False
    assert (res.mode[:, 1:] == VR).all()
    assert res.summary["switches"] == 0


def test_pyrvo_closed_loop_on_the_paper_scenario(paper):
    pytest.importorskip("pyrvo")
    res = fm.simulate(paper, ORCA(ORCAParams(solver="pyrvo")), duration=20.0)
    assert res.summary["contact"] is False


# Batched equals one-by-one: tests/test_sim.py::test_batched_equals_one_by_one runs every supervisor.


def test_parameters():
    assert fm.get_supervisor("orca").params == DEFAULT_ORCA == ORCAParams()
    for bad in ({"L": -1.0}, {"radius": 0.0}, {"time_horizon": 0.0}, {"max_neighbors": 0},
                {"ref_responsibility": 0.0}, {"solver": "rvo3"}):
        with pytest.raises(ValueError):
            ORCAParams(**bad)


def test_core_install_does_not_import_the_optional_solvers():
    """``formation`` registers cbf and orca without importing qpsolvers or pyrvo."""
    code = (
        "import sys, formation as fm\n"
        "sc = fm.load_scenario('paper')\n"
        "for name in ('cbf', 'orca'):\n"
        "    fm.simulate(sc, name, duration=1.0)\n"
        "assert {'cbf', 'orca'} <= set(fm.supervisor_names())\n"
        "assert 'qpsolvers' not in sys.modules and 'pyrvo' not in sys.modules, sorted(sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _obstacle(rng: np.random.Generator, kind: str) -> list[dict[str, object]]:
    """A wall, a convex pentagon or a non-convex L at random, either way round."""
    if kind == "wall":
        return [{"kind": "wall", "name": "w", "start": list(rng.uniform(-12, 12, 2)),
                 "end": list(rng.uniform(-12, 12, 2))}]
    c = rng.uniform(-8, 8, 2)
    if kind == "convex":
        ang = np.sort(rng.uniform(0, 2 * np.pi, 5))
        v = c + rng.uniform(2, 6) * np.column_stack([np.cos(ang), np.sin(ang)])
    else:
        th = rng.uniform(0, 2 * np.pi)
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        v = c + rng.uniform(3, 8) * np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float) @ rot.T
    return [{"kind": "polygon", "name": "p", "vertices": (v if rng.random() < 0.5 else v[::-1]).tolist()}]


def _rvo2_chain(obs):
    """The vertices RVO2 keeps after its k-d tree (which splits edges crossing another edge's line), as a Chain:
    a vertex it added is convex (RVO2 marks split points so)."""
    import pyrvo

    from formation.comparators.orca_obstacles import Chain, obstacle_loops

    sim = pyrvo.RVOSimulator()
    given = set()
    for loop in obstacle_loops(obs):
        sim.add_obstacle([(float(x), float(y)) for x, y in loop])
        given |= {(float(np.float32(x)), float(np.float32(y))) for x, y in loop}
    sim.process_obstacles()
    n = sim.get_num_obstacle_vertices()
    p = np.array([[sim.get_obstacle_vertex(i).x, sim.get_obstacle_vertex(i).y] for i in range(n)])
    nxt = np.array([sim.get_next_obstacle_vertex(i) for i in range(n)])
    prv = np.array([sim.get_prev_obstacle_vertex(i) for i in range(n)])
    d = (p[nxt] - p) / np.hypot(*(p[nxt] - p).T)[:, None]
    left = (p[prv] - p[nxt])[:, 0] * (p - p[prv])[:, 1] - (p[prv] - p[nxt])[:, 1] * (p - p[prv])[:, 0]
    convex = (left >= 0) | (nxt[nxt] == np.arange(n)) | np.array([tuple(map(float, x)) not in given for x in p])
    return Chain(p, p[nxt], d, d[nxt], d[prv], convex, convex[nxt])


@pytest.mark.parametrize("kind", ["wall", "convex", "nonconvex"])
def test_numpy_obstacle_lines_match_pyrvo(kind):
    """RVO2's obstacle lines (collisions with a vertex or an edge, legs, foreign legs, cut-offs, already covered)
    ported: 40 random obstacles x 20 scenarios of 4 agents. With RVO2's own vertices every new velocity agrees; with
    ours (no k-d tree, so no split edges) walls and convex polygons agree too."""
    pytest.importorskip("pyrvo")
    from formation.comparators.orca_obstacles import obstacle_chain
    from formation.obstacles import Obstacles

    errors, own = [], []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        obs = Obstacles.from_shapes(_obstacle(rng, kind))
        args = random_agents(rng, 20, 4)
        want = orca_velocities_pyrvo(*args, tau=2.0, dt=0.01, obstacles=obs, tau_obst=2.0)
        got = orca_velocities(*args, tau=2.0, dt=0.01, chain=_rvo2_chain(obs), tau_obst=2.0)
        errors.append(np.abs(got - want).max(axis=-1).ravel())
        mine = orca_velocities(*args, tau=2.0, dt=0.01, chain=obstacle_chain(obs), tau_obst=2.0)
        own.append(np.abs(mine - want).max(axis=-1).ravel())
    err, err_own = np.concatenate(errors), np.concatenate(own)
    # RVO2 computes in single precision: 99 % agree to VELOCITY_TOL; the rest are least-penetration programs
    # (linearProgram3, its hard obstacle lines kept), whose comparisons of penetration depths float32 may tip
    # (seen: 1e-2 m/s)
    assert err.max() < 2e-2 and np.mean(err < VELOCITY_TOL) >= 0.99, (err.max(), np.mean(err < VELOCITY_TOL))
    if kind != "nonconvex":
        assert err_own.max() < 2e-2 and np.mean(err_own < VELOCITY_TOL) >= 0.99


def test_orca_keeps_clear_of_walls_and_polygons():
    """The built-in city-block: orca drove through the block before it took RVO2's obstacle lines."""
    sc = fm.load_scenario("city-block").with_options(dt=0.05)
    s = fm.simulate(sc, "orca").summary
    assert not s["obstacle_contact"] and not s["contact"]
    assert s["obstacle_clearance_overall"] > sc.robot.D


def test_orca_sees_a_wall_from_its_own_line():
    """A follower driving along a wall's line towards its end: RVO2 sees neither of the wall's edges from the
    right there; this port sees both and keeps clear (a polygon always has an edge seen)."""
    doc = {"name": "endon", "sim": {"duration": 40.0, "dt": 0.01},
           "reference": {"pose": [0.0, 20.0, 0.0], "velocity": [2.0, 0.0]},
           "follower": [{"name": "F1", "pose": [0.0, 0.0, 0.0], "offset": [20.0, 0.5]}],
           "obstacle": [{"kind": "wall", "start": [30.0, 0.0], "end": [60.0, 0.0]}]}
    s = fm.simulate(fm.parse_scenario(doc, "endon.toml"), "orca").summary
    assert not s["obstacle_contact"] and s["obstacle_clearance"]["F1"] > 4.0
