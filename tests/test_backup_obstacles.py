"""The backup filter among static obstacles: its distances against shapely, its bound along the arcs and the
tails, its stop backups within the limits, and its certificate on random fields (contact in continuous time)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import formation as fm
from _recorder import Recorder
from formation.dynamics import Unicycle, UnicycleAccel
from formation.kinematics import step
from formation.obstacles import Obstacles
from formation.safety.backup import DEFAULT_BACKUP, family, rollout, turn_limit
from formation.safety.backup_obstacles import plan_obstacle_clearance, ray_clearance, ray_segment_distance
from formation.safety.certificate import certify_start
from formation.scenario import parse_scenario
from formation.schema import ScenarioError

D = 1.0
EXAMPLE = Path(__file__).parents[1] / "examples" / "scenarios" / "corridor.toml"


def _shapes(rng: np.random.Generator, around: float = 30.0) -> list[dict[str, Any]]:
    """Three static circles, two walls and two convex polygons (pentagons) in a box of half-width ``around``."""
    out: list[dict[str, Any]] = []
    for _ in range(3):
        out.append({"kind": "circle", "center": [float(x) for x in rng.uniform(-around, around, 2)],
                    "radius": float(rng.uniform(0.5, 3.0))})
    for _ in range(2):
        c, a = rng.uniform(-around, around, 2), rng.uniform(-np.pi, np.pi)
        half = rng.uniform(1.0, 4.0) * np.array([np.cos(a), np.sin(a)])
        out.append({"kind": "wall", "start": [float(x) for x in c - half], "end": [float(x) for x in c + half]})
    for _ in range(2):
        c, r = rng.uniform(-around, around, 2), float(rng.uniform(1.0, 4.0))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, 5))
        out.append({"kind": "polygon", "vertices": [[float(c[0] + r * np.cos(t)), float(c[1] + r * np.sin(t))]
                                                    for t in ang]})
    return out


def _geometry(shape: dict[str, Any]) -> Any:
    if shape["kind"] == "circle":
        return shapely.Point(shape["center"])
    if shape["kind"] == "wall":
        return shapely.LineString([shape["start"], shape["end"]])
    return shapely.Polygon(shape["vertices"]).exterior


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), still=st.booleans())
def test_ray_distances_are_shapelys(seed: int, still: bool) -> None:
    """A ray ``o + t w`` (a long segment for shapely; ``w = 0`` a point) to circles, walls and polygon edges."""
    rng = np.random.default_rng(seed)
    shapes = _shapes(rng)
    obs = Obstacles.from_shapes([{**s, "name": f"O{k}"} for k, s in enumerate(shapes)])
    o = rng.uniform(-40.0, 40.0, (6, 2))
    w = np.zeros((6, 2)) if still else rng.normal(size=(6, 2)) * rng.uniform(0.1, 5.0, (6, 1))
    got = ray_clearance(o, w, obs)
    for j in range(len(o)):
        far = o[j] + w[j] * (1e4 / max(float(np.hypot(*w[j])), 1e-300))
        ray = shapely.Point(o[j]) if still else shapely.LineString([o[j], far])
        for k, s in enumerate(shapes):
            want = ray.distance(_geometry(s)) - (s["radius"] if s["kind"] == "circle" else 0.0)
            assert got[j, k] == pytest.approx(want, abs=1e-7), (j, s["kind"])
    seg = obs.segments()[0]
    direct = ray_segment_distance(o, w, seg[:, :2], seg[:, 2:])
    assert direct.shape == (6, len(seg)) and (direct >= 0.0).all()


def _plans(rng: np.random.Generator, model: Unicycle | UnicycleAccel, b: int = 5) -> tuple[Any, ...]:
    """Every backup of the family with its stop backup, from random states, within v_max 3 and omega_max 1.5."""
    dt, K = 0.05, 60
    q = np.column_stack([rng.uniform(-20.0, 20.0, (b, 2)), rng.uniform(-np.pi, np.pi, b)])
    vel = np.column_stack([rng.uniform(-3.0, 3.0, b), rng.uniform(-1.5, 1.5, b)])
    theta_r, v_ref = rng.uniform(-np.pi, np.pi, b), rng.uniform(0.0, 2.0, b)
    v_max, w_max = np.full(b, 3.0), np.full(b, 1.5)
    fam = family(theta_r, v_ref, v_max, DEFAULT_BACKUP, stop=True)
    accel, alpha = (model.accel, model.alpha) if isinstance(model, UnicycleAccel) else (np.inf, np.inf)
    r = rollout(q, vel, fam, K, dt, turn_limit(w_max, dt), v_max, accel, alpha)
    tail = np.where((fam.v_match != 0.0)[..., None],
                    (v_ref[:, None] * np.stack([np.cos(theta_r), np.sin(theta_r)], axis=-1))[:, None, :], 0.0)
    return q, fam, r, tail, dt, (accel, alpha)


@pytest.mark.parametrize("model", [Unicycle(), UnicycleAccel(accel=2.0, alpha=4.0)], ids=lambda m: m.name)
def test_stop_backups_come_to_rest_within_the_limits(model: Unicycle | UnicycleAccel) -> None:
    """The family's last backup ends at ``(0, 0)`` and stays there; its commands within the limits and ramps."""
    _, fam, r, _, dt, (accel, alpha) = _plans(np.random.default_rng(3), model, b=40)
    assert fam.stop is not None and fam.stop[:, -1].all() and not fam.stop[:, :-1].any()
    u = r.u[:, -1]
    assert r.valid[:, -1].all()
    assert np.array_equal(u[:, -1], np.zeros((40, 2)))  # at rest at the end (then for ever)
    assert (np.abs(u[..., 0]) <= 3.0 + 1e-9).all() and (np.abs(u[..., 1]) <= 1.5 + 1e-9).all()
    if np.isfinite(accel):
        assert (np.abs(np.diff(u[..., 0], axis=-1)) <= accel * dt + 1e-9).all()
        assert (np.abs(np.diff(u[..., 1], axis=-1)) <= alpha * dt + 1e-9).all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), accel=st.booleans())
def test_the_plan_clearance_bounds_every_instant(seed: int, accel: bool) -> None:
    """Along each step's arc (20 points a step) and 200 s of tail, no plan comes closer to an obstacle than a
    positive bound of :func:`plan_obstacle_clearance`; and the bound is no more than the distance at the steps."""
    rng = np.random.default_rng(seed)
    model = UnicycleAccel(accel=2.0, alpha=4.0) if accel else Unicycle()
    q, _, r, tail, dt, _ = _plans(rng, model)
    obs = Obstacles.from_shapes([{**s, "name": f"O{k}"} for k, s in enumerate(_shapes(rng))])
    vb = r.vb
    bound = plan_obstacle_clearance(r.p, vb, tail, obs, dt)
    assert (bound <= obs.signed_distance(r.p).min(axis=-2) + 1e-12).all()
    poses = np.empty((*r.p.shape[:3], 3))
    poses[:, :, 0] = q[:, None, :]
    for n in range(r.u.shape[2]):
        poses[:, :, n + 1] = step(poses[:, :, n], r.u[:, :, n], dt)
    assert np.allclose(poses[..., :2], r.p, atol=1e-9)  # the rollout is the simulator's step
    tau = np.linspace(0.0, dt, 21)
    arcs = step(poses[:, :, :-1, None, :], r.u[:, :, :, None, :], tau)[..., :2]  # (b, c, n, 21, 2)
    seen = obs.signed_distance(arcs).min(axis=(2, 3))
    far = r.p[:, :, -1, None, :] + np.linspace(0.0, 200.0, 2001)[:, None] * tail[:, :, None, :]
    seen = np.minimum(seen, obs.signed_distance(far).min(axis=2))
    assert ((seen >= bound - 1e-9) | (bound <= 0.0)).all()  # 0 or less: the plan meets the obstacle


def field(rng: np.random.Generator, model: str = "unicycle") -> dict[str, Any]:
    """A reference along y = 0 at 1 m/s, three followers behind it, static circles, walls and polygons around its
    path; limits v_max 3 m/s, omega_max 1.5 rad/s."""
    followers = [{"name": f"F{k}", "pose": [float(rng.uniform(-25.0, 0.0)), float(rng.uniform(-15.0, 15.0)),
                                            float(rng.uniform(-np.pi, np.pi))], "offset": [float(r), float(l)]}
                 for k, (r, l) in enumerate(((5.0, 5.0), (-5.0, 5.0), (0.0, 10.0)), start=1)]
    shapes = []
    for s in _shapes(rng, around=1.0):  # moved beside the path
        dx, dy = rng.uniform(-10.0, 40.0), rng.choice([-1.0, 1.0]) * rng.uniform(6.0, 16.0)
        if s["kind"] == "circle":
            s["center"] = [s["center"][0] + dx, s["center"][1] + dy]
        elif s["kind"] == "wall":
            s["start"], s["end"] = ([p[0] + dx, p[1] + dy] for p in (s["start"], s["end"]))
        else:
            s["vertices"] = [[x + dx, y + dy] for x, y in s["vertices"]]
        shapes.append(s)
    dyn = {"model": "unicycle-accel", "accel": 2.0, "alpha": 4.0} if model == "unicycle-accel" else {}
    return {"name": "field", "robot": {"D": D, "d": 0.5, "v_max": 3.0, "omega_max": 1.5},
            "sim": {"duration": 30.0, "dt": 0.05}, "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0]},
            "follower": followers, "obstacle": shapes, **({"dynamics": dyn} if dyn else {})}


def _scenario(seed: int, model: str = "unicycle") -> fm.Scenario | None:
    try:
        return parse_scenario(field(np.random.default_rng(seed), model), "field.toml")
    except ScenarioError:
        return None  # a start touching an obstacle, a polygon that crosses itself, the reference's path


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), model=st.sampled_from(["unicycle", "unicycle-accel"]))
def test_the_certificate_holds_on_random_fields(seed: int, model: str) -> None:
    """vr-only+backup (a nominal that drives straight through the obstacles) under limits: on every start not
    infeasible, no contact of either kind over continuous time, every follower keeps its start's obstacle barrier
    (``D + margin``, lower for a start closer) and every pair its barrier; at every step the committed plans
    clear every obstacle by the barrier (the invariant)."""
    sc = _scenario(seed, model)
    assume(sc is not None)
    assert sc is not None
    plant = sc.to_plant()
    cert = certify_start(plant)
    assume(not cert.infeasible[0])
    sup = fm.get_supervisor("vr-only+backup")
    run = fm.simulate(sc, sup)
    s = run.summary
    assert not s["contact"] and not s["obstacle_contact"]
    floor = cert.obstacle_barrier[0, 1:].min(axis=-1)  # each follower's smallest obstacle barrier at the start
    for k, f in enumerate(sc.followers):
        assert s["obstacle_clearance"][f.name] >= floor[k] - 1e-6, (f.name, s["obstacle_clearance_obstacle"])
    low = np.where(np.eye(plant.N, dtype=bool), np.inf, cert.barrier[0]).min()
    assert s["min_distance_overall"] >= min(low, 2 * D + DEFAULT_BACKUP.margin) - 1e-6


@pytest.mark.parametrize("model", ["unicycle", "unicycle-accel"])
def test_the_invariant_at_every_step(model: str) -> None:
    """On fields it certifies, after every step of the run every committed plan's positions and tail (the exact
    ray) clear every obstacle by its barrier, its computed bound is within ``vb dt / 2`` of it (a plan shifted by
    a step has its first tail step bounded by the steps' rule), the barriers never fall below the start's, and
    the robots are where their plans said."""
    checked = 0
    for seed in range(40):
        sc = _scenario(seed, model)
        if sc is None:
            continue
        sc = sc.with_options(duration=10.0)
        rec = Recorder(fm.get_supervisor("vr-only+backup"))
        run = fm.simulate(sc, rec)
        first = rec.states[0]
        if first.infeasible[0]:
            continue
        plant = sc.to_plant()
        obs = plant.obstacles
        # the start, each step's, and the command at the end time the run records but does not apply
        assert obs is not None and len(rec.states) == plant.steps + 2 and len(run.pose) == plant.steps + 1
        vel_ref = np.array([sc.reference.velocity[0], 0.0])  # the reference drives along x
        for k, st_ in enumerate(rec.states):
            tails = np.where((st_.plan_vm != 0.0)[..., None], vel_ref, 0.0)[:, 1:]
            need = st_.obstacle_barrier[:, 1:] - 1e-9
            P, vb = st_.plan_p[:, 1:], st_.plan_vb[:, 1:]
            assert (obs.signed_distance(P).min(axis=-2) >= need).all(), k
            assert (ray_clearance(P[..., -1, :], tails, obs) >= need).all(), k
            bound = plan_obstacle_clearance(P, vb, tails, obs, plant.dt)
            assert (bound >= need - 0.5 * vb[..., None] * plant.dt).all(), k
            assert (st_.obstacle_barrier >= first.obstacle_barrier).all()
            if 0 < k <= plant.steps:  # the plan's first position is where the step took the robot
                assert np.allclose(rec.states[k].plan_p[0, 1:, 0], run.pose[k, 1:, :2], atol=1e-6), k
        checked += 1
        if checked == 3:
            break
    assert checked == 3


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_the_pair_clearance_with_tails_of_their_own_bounds_every_instant(seed: int) -> None:
    """Two sets of plans of the family (stop backup included), one resting and one matched tail among them: along
    20 points of every step and 200 s of tails, no two are closer than :func:`clearance` with their tails."""
    from formation.safety.backup import clearance

    rng = np.random.default_rng(seed)
    qa, _, ra, ta, dt, _ = _plans(rng, Unicycle(), b=3)
    qb, _, rb, tb, _, _ = _plans(rng, Unicycle(), b=3)
    bound = clearance(ra.p, ra.vb, rb.p, rb.vb, dt, (ta, tb))  # (b, c, m)

    def dense(q: np.ndarray, r: Any, tail: np.ndarray) -> np.ndarray:
        poses = np.empty((*r.p.shape[:3], 3))
        poses[:, :, 0] = q[:, None, :]
        for n in range(r.u.shape[2]):
            poses[:, :, n + 1] = step(poses[:, :, n], r.u[:, :, n], dt)
        arcs = step(poses[:, :, :-1, None, :], r.u[:, :, :, None, :], np.linspace(0.0, dt, 21))[..., :2]
        after = r.p[:, :, -1, None, :] + np.linspace(0.0, 200.0, 4001)[:, None] * tail[:, :, None, :]
        return np.concatenate([arcs.reshape(*arcs.shape[:2], -1, 2), after], axis=2)

    A, Bp = dense(qa, ra, ta), dense(qb, rb, tb)
    gap = np.hypot(*np.moveaxis(A[:, :, None] - Bp[:, None], -1, 0)).min(axis=-1)
    assert (gap >= bound - 1e-9).all()


def test_without_the_obstacles_in_its_plans_vr_only_runs_into_them() -> None:
    """The fields of the tests above, plain vr-only under the same limits: some follower's body touches an
    obstacle in at least half of them (the tests above have something to hold)."""
    hits = runs = 0
    for seed in range(10):
        sc = _scenario(seed)
        if sc is None:
            continue
        runs += 1
        hits += bool(fm.simulate(sc, "vr-only").summary["obstacle_contact"])
    assert runs >= 5 and hits >= runs // 2, (hits, runs)


def test_moving_circles_are_refused_with_one_line() -> None:
    doc = field(np.random.default_rng(0))
    doc["obstacle"].append({"kind": "circle", "name": "walker", "center": [-30.0, 30.0], "radius": 1.0,
                            "velocity": [-1.0, 0.0]})
    k = len(doc["obstacle"]) - 1
    with pytest.raises(ScenarioError, match=rf"field\.toml: obstacle\[{k}\]\.velocity: supervisor 'vr-only\+backup'"
                                            r": the backup filter keeps clear of static obstacles only"):
        parse_scenario({**doc, "supervisor": {"name": "vr-only+backup"}}, "field.toml")


def test_the_example_corridor_is_the_built_in_one_under_limits_and_the_backup_filter() -> None:
    example, built_in = fm.load_scenario(EXAMPLE), fm.load_scenario("corridor")
    assert example.supervisor == "proposed+backup" and (example.robot.v_max, example.robot.omega_max) == (5.0, 2.0)
    assert replace(example, robot=built_in.robot, supervisor=built_in.supervisor, source=built_in.source) == built_in


@pytest.fixture(scope="module")
def example_run() -> fm.Run:
    return fm.simulate(fm.load_scenario(EXAMPLE))  # as shipped: dt = 0.01 s, 150 s, about 90 s on numpy


def test_the_example_corridor_under_limits_and_the_backup_filter(example_run: fm.Run) -> None:
    """examples/scenarios/corridor.toml as shipped: through the gap with no contact of either kind over continuous
    time, the column and back, every follower in place; the figures docs/formations.md and README give
    (docs/data/passage.json, benchmarks/passage_table.py)."""
    s = example_run.summary
    assert not s["contact"] and not s["obstacle_contact"] and s["start_certificate"] == "certified"
    assert s["formation_changes"] == 2 and s["final_formation"] == "wedge" and s["reached"]
    assert s["obstacle_clearance_overall"] >= 3.0 + DEFAULT_BACKUP.margin - 1e-6
    assert s["min_distance_overall"] >= 6.0 + DEFAULT_BACKUP.margin - 1e-6
    root = Path(__file__).parents[1]
    data = json.loads((root / "docs" / "data" / "passage.json").read_text(encoding="utf-8"))
    row = next(r["numbers"] for r in data["results"]["rows"] if r["supervisor"] == "proposed+backup")
    for key in ("min_distance_overall", "obstacle_clearance_overall", "interventions", "formation_changes"):
        assert s[key] == pytest.approx(row[key], abs=1e-6), key
    readme = (root / "README.md").read_text(encoding="utf-8")
    assert (f"closest pair {row['min_distance_overall']:.2f} m, closest to a building "
            f"{row['obstacle_clearance_overall']:.2f} m") in readme


def test_the_example_sweep_runs_two_trials_under_each_supervisor(tmp_path: Path) -> None:
    """examples/sweeps/corridor-limits.toml: the example scenario under limits, the built-in corridor's draw."""
    from formation.sweep import load_sweep_spec, run_sweep

    sp = load_sweep_spec(EXAMPLE.parents[1] / "sweeps" / "corridor-limits.toml")
    built_in = load_sweep_spec("corridor")
    assert sp.base.name == "corridor" and (sp.base.robot.v_max, sp.base.robot.omega_max) == (5.0, 2.0)
    assert (sp.seed, sp.draw, sp.trials) == (built_in.seed, built_in.draw, built_in.trials)
    small = replace(sp, trials=2, chunk=2, base=sp.base.with_options(duration=1.0))
    df = run_sweep(small, tmp_path)
    assert len(df) == 2 * len(sp.supervisors) and (df["error"] == "").all()
    assert not df["obstacle_contact"].any() and not df["contact"].any()


def test_what_docs_formations_says_of_the_sweep_under_limits() -> None:
    """docs/formations.md "Under limits, from the same 200 starts" against its table (sweep-corridor-limits.json)."""
    root = Path(__file__).parents[1]
    table = json.loads((root / "docs/data/sweep-corridor-limits.json").read_text(encoding="utf-8"))["results"]
    rows = {r[0]: dict(zip(table["tables"][0]["header"], r, strict=True)) for r in table["tables"][0]["rows"]}
    f, b = rows["proposed+filter"], rows["proposed+backup"]
    for r in (f, b):
        assert r["runs"] == "200" and r["infeasible starts"] == "0"
        assert r["contact [95% CI]"].startswith("0.000") and r["obstacle contact [95% CI]"].startswith("0.000")
        assert r["min obstacle clearance [m]"] == "4.00"  # D + margin
    text = (root / "docs/formations.md").read_text(encoding="utf-8")
    assert "Neither filter has a contact of either kind on any of the 200 starts, and no start is infeasible" in text
    assert f"(reach {f['reached']} and {b['reached']})" in text
    readme = (root / "README.md").read_text(encoding="utf-8")
    assert f"on 200 corridor starts under those limits (reach {100 * float(b['reached']):.1f} %" in " ".join(
        readme.split())
