"""The comparators' variants (formation.comparators.variants): priority and right-hand deadlock breaking."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

import formation as fm
from formation.comparators.cbf import CBF, CBFParams
from formation.comparators.orca import ORCA, ORCAParams, orca_velocities
from formation.comparators.projection import si_to_uni, uni_to_si
from formation.comparators.variants import push_right, stuck
from formation.io import scenario_to_toml
from formation.sweep import load_sweep_spec, run_sweep
from formation.sweep.draws import apply_draws, draw_trial
from formation.sweep.rows import simulate_rows
from formation.sweep.spec import trial_seeds


@pytest.fixture(scope="module")
def plant8():
    """Eight copies of the paper's plant (the tests set the poses)."""
    return fm.load_scenario("paper").to_plant().take(np.zeros(8, dtype=np.int64))


def random_states(rng, B, spread=30.0, ref_far=False):
    """Poses (B, 3, 3) and inputs (B, 3, 2); with ``ref_far`` the reference is 1 km away."""
    q = np.zeros((B, 3, 3))
    q[..., :2] = rng.uniform(-spread / 2, spread / 2, (B, 3, 2))
    q[..., 2] = rng.uniform(-np.pi, np.pi, (B, 3))
    if ref_far:
        q[:, 0, :2] = 1000.0
    u = np.stack([rng.uniform(-5, 5, (B, 3)), rng.uniform(-2, 2, (B, 3))], axis=-1)
    return q, u


def test_priority_the_higher_robot_ignores_the_lower_cbf(plant8):
    rng = np.random.default_rng(0)
    ordered, joint = CBF(CBFParams(priority="ordered")), CBF()
    q, u = random_states(rng, 8, spread=14.0, ref_far=True)
    u1, _ = ordered.filter(q, u, plant8)
    # the reference is far: F1 is not constrained at all, whatever F2 does
    np.testing.assert_allclose(u1[:, 1], u[:, 1], rtol=0, atol=1e-12)  # (up to the point-ahead round trip)
    moved_any = False
    for _ in range(5):
        q2, u2 = q.copy(), u.copy()
        q2[:, 2] = q[:, 1] + rng.uniform(-6, 6, (8, 3))  # F2 anywhere near F1
        u2[:, 2] = rng.uniform(-5, 5, (8, 2))
        got, _ = ordered.filter(q2, u2, plant8)
        np.testing.assert_array_equal(got[:, 1], u1[:, 1])
        moved_any |= not np.allclose(joint.filter(q2, u2, plant8)[0][:, 1], u[:, 1], rtol=0, atol=1e-9)
    assert moved_any  # without priorities the same F2 does move F1: the check above can fail


def test_priority_the_higher_robot_ignores_the_lower_orca():
    rng = np.random.default_rng(1)
    B = 16
    pos = rng.uniform(-10, 10, (B, 3, 2))
    pos[:, 0] = 500.0  # the reference far away
    vel, pref = rng.uniform(-3, 3, (B, 3, 2)), rng.uniform(-3, 3, (B, 3, 2))
    radius, speed = np.full(B, 2.0), np.full((B, 3), 10.0)
    kw = {"tau": 2.0, "dt": 0.01, "priority": True}
    base = orca_velocities(pos, vel, pref, radius, speed, **kw)
    np.testing.assert_array_equal(base[:, 0], pref[:, 1])
    pos2, vel2 = pos.copy(), vel.copy()
    pos2[:, 2] = pos[:, 1] + rng.uniform(-4, 4, (B, 2))
    vel2[:, 2] = rng.uniform(-3, 3, (B, 2))
    np.testing.assert_array_equal(orca_velocities(pos2, vel2, pref, radius, speed, **kw)[:, 0], pref[:, 1])
    shared = orca_velocities(pos2, vel2, pref, radius, speed, tau=2.0, dt=0.01)
    assert not np.array_equal(shared[:, 0], pref[:, 1])  # RVO2's sharing does move F1 here


def test_priority_lower_robot_takes_the_whole_conflict():
    """Head-on at closing speed 2: ORCA's share of the lower robot is 1, twice RVO2's 0.5."""
    pos = np.array([[[500.0, 0.0], [0.0, 0.0], [4.2, 0.0]]])
    vel = np.array([[[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]]])
    args = (pos, vel, vel, np.array([2.0]), np.full((1, 3), 10.0))
    shared = orca_velocities(*args, tau=2.0, dt=0.01) - vel[:, 1:]
    ordered = orca_velocities(*args, tau=2.0, dt=0.01, priority=True) - vel[:, 1:]
    np.testing.assert_allclose(ordered[0, 1], 2.0 * shared[0, 1], atol=1e-12)
    np.testing.assert_array_equal(ordered[0, 0], 0.0)


def test_deadlock_rule_changes_nothing_when_no_robot_is_stuck(plant8):
    rng = np.random.default_rng(2)
    for spread in (14.0, 40.0):
        q, u = random_states(rng, 8, spread=spread)
        plain, _ = CBF().filter(q, u, plant8)
        w = uni_to_si(q, u, 1.0)
        ws = uni_to_si(q, plain, 1.0)
        free = ~stuck(ws[:, 1:], w[:, 1:], w[:, 0], 0.1, 0.5).any(axis=1)
        assert free.any()
        rule, _ = CBF(CBFParams(deadlock="right-hand")).filter(q, u, plant8)
        np.testing.assert_array_equal(rule[free], plain[free])


def head_on(plant8, L):
    """F1 and F2 nose to nose at the barrier (the reference 1 km away), nominals straight at each other."""
    q = np.zeros((8, 3, 3))
    q[:, 0, :2] = 1000.0
    q[:, 1] = [0.0, 0.0, 0.0]
    q[:, 2] = [9.0 + 2 * L, 0.0, np.pi]  # points ahead 9 m apart: h = 0 with the defaults
    w = np.zeros((8, 3, 2))
    w[:, 1] = [3.0, 0.0]
    w[:, 2] = [-3.0, 0.0]
    u = si_to_uni(q, w, L)
    u[:, 0] = 0.0
    return q, u


def test_deadlock_rule_breaks_a_symmetric_standstill_cbf(plant8):
    q, u = head_on(plant8, 1.0)
    plain, _ = CBF().filter(q, u, plant8)
    ws = uni_to_si(q, plain, 1.0)
    np.testing.assert_allclose(ws[:, 1:], 0.0, atol=1e-9)  # stuck: neither moves
    rule, _ = CBF(CBFParams(deadlock="right-hand")).filter(q, u, plant8)
    wr = uni_to_si(q, rule, 1.0)
    assert (wr[:, 1, 1] < -0.4).all() and (wr[:, 2, 1] > 0.4).all()  # each goes to its right
    np.testing.assert_allclose(wr[:, 1:, 0], 0.0, atol=1e-9)  # and no closer


def test_deadlock_rule_breaks_a_symmetric_standstill_orca(plant8):
    L = 0.5
    q, u = head_on(plant8, L)
    q[:, 2, 0] = 2 * 4.5 + 2 * L + 0.01  # points ahead just outside ORCA's 2 radius
    u = si_to_uni(q, uni_to_si(q, u, 1.0), L)
    plain = ORCA().velocities(q, u, u, plant8)
    rule = ORCA(ORCAParams(deadlock="right-hand")).velocities(q, u, u, plant8)
    pref = uni_to_si(q, u, L)
    assert stuck(plain, pref[:, 1:], pref[:, 0], 0.1, 0.5).all()  # ORCA keeps under 5% of the approach
    assert (rule[:, 0, 1] < -0.5).all() and (rule[:, 1, 1] > 0.5).all()  # each goes to its right


def test_push_right_moves_only_the_masked_rows():
    w = np.array([[[3.0, 0.0], [0.0, 2.0]]])
    out = push_right(w, np.zeros((1, 2)), 1.5, np.array([[True, False]]))
    np.testing.assert_array_equal(out, [[[3.0, -1.5], [0.0, 2.0]]])


@pytest.mark.parametrize(("cls", "bad", "key"), [
    (CBFParams, {"priority": "first"}, "priority"),
    (CBFParams, {"deadlock": "left-hand"}, "deadlock"),
    (CBFParams, {"deadlock_ratio": 1.0}, "deadlock_ratio"),
    (CBFParams, {"deadlock_push": 0.0}, "deadlock_push"),
    (CBFParams, {"deadlock_far": -1.0}, "deadlock_far"),
    (CBFParams, {"solver": "qpsolvers", "priority": "ordered"}, "supervisor.cbf"),
    (ORCAParams, {"priority": "last"}, "priority"),
    (ORCAParams, {"solver": "pyrvo", "priority": "ordered"}, "supervisor.orca"),
])
def test_variant_parameters_are_validated(cls, bad, key):
    with pytest.raises(fm.ScenarioError) as err:
        cls(**bad)
    assert key in str(err.value) and "\n" not in str(err.value)


def test_defaults_are_the_plain_methods():
    for p in (CBFParams(), ORCAParams()):
        assert (p.priority, p.deadlock) == ("none", "none")


def test_variants_round_trip_through_scenario_toml():
    sc = fm.load_scenario("paper")
    tuned = CBFParams(priority="ordered", deadlock="right-hand", deadlock_push=2.0)
    sc = fm.Scenario(**{**{f: getattr(sc, f) for f in sc.__dataclass_fields__}, "supervisor": "cbf",
                        "supervisor_params": (("cbf", tuned),)})
    text = scenario_to_toml(sc)
    assert 'priority = "ordered"' in text and "deadlock_push = 2.0" in text and "deadlock_ratio" not in text
    assert fm.parse_scenario(tomllib.loads(text), "x.toml").make_supervisor().params == tuned


SPEC = """
scenario = "paper"
trials = 6
seed = 3
supervisors = ["cbf", "orca"]
chunk = 3
duration = 3.0

[supervisor.cbf]
priority = "ordered"
margin = 0.5

[supervisor.orca]
deadlock = "right-hand"
time_horizon = 1.0
"""


def test_sweep_spec_carries_comparator_tables(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    spec = load_sweep_spec(path)
    df = run_sweep(spec, tmp_path / "out")
    record = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert record["supervisor_params"] == {"cbf": {"margin": 0.5, "priority": "ordered"},
                                           "orca": {"time_horizon": 1.0, "deadlock": "right-hand"}}
    seeds = [int(s) for s in trial_seeds(3, range(6))]
    plant = apply_draws(spec.base.to_plant(), [draw_trial(spec.base, spec.draw, np.random.default_rng(s))
                                               for s in seeds])
    for name, sup in (("cbf", CBF(CBFParams(priority="ordered", margin=0.5))),
                      ("orca", ORCA(ORCAParams(deadlock="right-hand", time_horizon=1.0)))):
        got = df[df["supervisor"] == name].reset_index(drop=True)
        want = simulate_rows(plant, sup, scenario=spec.base.name, trials=list(range(6)), seeds=seeds)
        np.testing.assert_array_equal(got["min_distance"], want["min_distance"])
        plain = simulate_rows(plant, name, scenario=spec.base.name, trials=list(range(6)), seeds=seeds)
        assert not np.array_equal(got["min_distance"], plain["min_distance"])  # the tables were applied
    assert spec.fingerprint() != load_sweep_spec(_without_tables(tmp_path)).fingerprint()


def _without_tables(tmp_path):
    p = tmp_path / "plain.toml"
    p.write_text(SPEC.split("[supervisor.cbf]")[0])
    return p


@pytest.mark.parametrize(("table", "key"), [
    ('[supervisor.cbf]\npriority = "first"\n', "supervisor.cbf: priority"),
    ('[supervisor.cbf]\nnope = 1\n', "supervisor.cbf"),
    ('[supervisor.nope]\nL = 1.0\n', "supervisor"),
    ('[supervisor]\nname = "cbf"\n', "supervisor.name"),
    ('supervisor = "cbf"\n', "supervisor"),
])
def test_sweep_spec_tables_are_validated(tmp_path, table, key):
    path = tmp_path / "spec.toml"
    head, _, _ = SPEC.partition("[supervisor.cbf]")
    if not table.startswith("["):  # a top-level key goes before any table
        head = table + head
        table = ""
    path.write_text(head + table)
    with pytest.raises(fm.ScenarioError) as err:
        load_sweep_spec(path)
    assert key in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("sup", [CBF(CBFParams(priority="ordered", deadlock="right-hand")),
                                 CBF(CBFParams(deadlock="right-hand")),
                                 ORCA(ORCAParams(priority="ordered", deadlock="right-hand"))],
                         ids=["cbf-ordered-deadlock", "cbf-deadlock", "orca-ordered-deadlock"])
def test_variants_batched_equal_one_by_one(sup):
    """A scenario's run does not depend on the other scenarios of its batch (the re-solves take subsets)."""
    from formation.sampling import random_starts
    from formation.sim import simulate_batch

    base = fm.load_scenario("paper").with_options(duration=8.0)
    base = fm.Scenario(**{**{f: getattr(base, f) for f in base.__dataclass_fields__}, "gains": fm.Gains()})
    plant = random_starts(base, 6, np.random.default_rng(11))
    batch = simulate_batch(plant, sup, record=True)
    assert not np.allclose(batch.q, simulate_batch(plant, type(sup)(), record=True).q)  # the variant acted
    for b in range(plant.B):
        one = simulate_batch(plant.take(b), sup, record=True)
        np.testing.assert_allclose(batch.q[:, b], one.q[:, 0], rtol=0, atol=1e-9)
