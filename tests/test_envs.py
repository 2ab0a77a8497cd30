"""The Gymnasium and PettingZoo environments (formation.envs, docs/envs.md).

Their dynamics are checked against the library's own runs: a learner that
sends the supervisor's command reproduces ``formation.simulate`` to the last
bit, observations and rewards are recomputed from that run's trajectory.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import formation as fm
import formation.envs
from formation.envs import FollowerEnv, FollowersParallelEnv, FollowerVectorEnv, RewardWeights
from formation.kinematics import heading, normal, wrap_angle
from formation.metrics import formation_error
from formation.safety import DEFAULT_FILTER
from formation.sim import BackendError, simulate_batch
from formation.supervisor.base import MODE_REF, MODE_VR, ModeState

ROOT = Path(__file__).resolve().parents[1]
UNLIMITED = {"limits": (math.inf, math.inf), "normalize": False}
#: Starts packed close around the reference: contacts come quickly.
CLOSE = fm.Draw(radius=(6.5, 14.0))
#: What check_env says of any observation space with unbounded entries (ours: distances and speeds).
UNBOUNDED = ("minimum value is -infinity", "maximum value is infinity")


def _run(env: FollowerEnv, seed: int, policy) -> tuple[list[np.ndarray], list[float], list[dict]]:
    obs, info = env.reset(seed=seed)
    seen, rewards, infos, done = [obs], [], [info], False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs, info))
        seen.append(obs)
        rewards.append(r)
        infos.append(info)
        done = term or trunc
    return seen, rewards, infos


def _follow(obs, info):
    return info["supervisor_action"]


# -- the APIs ----------------------------------------------------------------------------------


@pytest.mark.parametrize("options", [{}, {"starts": "random", "shield": True, "terminate_on_contact": True}])
def test_check_env_passes(options):
    env = gym.make(formation.envs.ENV_ID, duration=1.0, **options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    said = [str(w.message) for w in caught]
    assert all(any(u in m for u in UNBOUNDED) for m in said), said


@pytest.mark.parametrize("options", [{"starts": "random", "shield": True},
                                     {"scenario": "wedge5", "starts": CLOSE,
                                      "terminate_on_contact": True, "supervisor": "vr-only"}])
def test_parallel_api_test_passes(options):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(FollowersParallelEnv(duration=1.0, **options), num_cycles=150)


def test_make_vec_gives_the_batched_environment():
    envs = gym.make_vec(formation.envs.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", duration=0.5)
    assert isinstance(envs.unwrapped, FollowerVectorEnv)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3, *envs.single_observation_space.shape) and info["t"].shape == (3,)
    obs, rew, _term, _trunc, info = envs.step(envs.action_space.sample())
    assert rew.shape == (3,) and info["_applied"].all()


def test_import_formation_does_not_import_gymnasium():
    code = "import sys, formation; assert 'gymnasium' not in sys.modules and 'pettingzoo' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


# -- the dynamics are the library's ---------------------------------------------------------------


@pytest.mark.parametrize("learner", ["F1", "F2"])
def test_following_the_supervisor_reproduces_the_plain_run(paper, learner):
    env = FollowerEnv(scenario=paper, learner=learner, duration=8.0, **UNLIMITED)
    seen, _, infos = _run(env, 0, _follow)
    run = fm.simulate(paper, "proposed", duration=8.0)
    assert len(seen) == len(run.t)
    i = paper.names.index(learner)
    applied = np.array([inf["applied"] for inf in infos[1:]])
    np.testing.assert_array_equal(applied, run.u[:-1, i])  # every command, to the last bit
    assert {e["event"] for e in run.events} >= {"switch-to-ll"}  # the run has switches: not a trivial one


def test_following_the_supervisor_reproduces_random_starts_and_limits():
    sc = fm.load_scenario("paper-limits")
    env = FollowerEnv(scenario=sc, starts="random", duration=4.0, normalize=False)  # limits: the robots' own
    _, info = env.reset(seed=11)
    plant = env.episodes.plant  # the drawn start
    q = [env.episodes.x[0].copy()]
    done = False
    while not done:
        _obs, _, term, trunc, info = env.step(info["supervisor_action"])
        q.append(env.episodes.x[0].copy())
        done = term or trunc
    ref = simulate_batch(plant, "proposed", record=True)
    assert ref.q is not None
    np.testing.assert_array_equal(np.array(q), ref.q[:, 0])


def test_every_agent_following_under_the_shield_is_the_filtered_supervisor(paper):
    env = FollowersParallelEnv(scenario=paper, duration=6.0, shield=True, **UNLIMITED)
    _, infos = env.reset(seed=0)
    applied = []
    while env.agents:
        _obs, _, _, _, infos = env.step({a: infos[a]["supervisor_action"] for a in env.agents})
        applied.append([infos[a]["applied"] for a in env.possible_agents])
    run = fm.simulate(paper, "proposed+filter", duration=6.0)
    np.testing.assert_array_equal(np.array(applied), run.u[:-1, 1:])


def test_observations_and_rewards_from_the_trajectory(paper):
    w = RewardWeights(error=0.5, contact=3.0, effort=0.2)
    env = FollowerEnv(scenario=paper, duration=6.0, reward=w, **UNLIMITED)
    seen, rewards, _ = _run(env, 0, _follow)
    run = fm.simulate(paper, "proposed", duration=6.0)
    q, u, dt, D = run.q, run.u, paper.sim.dt, paper.robot.D
    i = 2  # F2, the default learner
    offset = np.array([(0.0, 0.0), *(f.offset for f in paper.followers)])
    err = formation_error(q, offset)[:, i]
    for k in (0, 1, 150, 400, len(q) - 1):
        e, n = heading(q[k, i, 2]), normal(q[k, i, 2])
        place = q[k, 0, :2] - offset[i, 1] * heading(q[k, 0, 2]) - offset[i, 0] * normal(q[k, 0, 2])  # (r, l)
        d = place - q[k, i, :2]
        np.testing.assert_allclose(seen[k][:2], [d @ e, d @ n], atol=1e-9)
        assert seen[k][2] == pytest.approx(float(wrap_angle(q[k, 0, 2] - q[k, i, 2])), abs=1e-12)
        np.testing.assert_array_equal(seen[k][5:7], u[k - 1, i] if k else [0.0, 0.0])
        others = sorted((float(np.hypot(*(q[k, j, :2] - q[k, i, :2]))), j) for j in range(3) if j != i)
        for slot, (_, j) in enumerate(others):
            rel = q[k, j, :2] - q[k, i, :2]
            np.testing.assert_allclose(seen[k][7 + 5 * slot:10 + 5 * slot], [1.0, rel @ e, rel @ n], atol=1e-9)
    rho = np.hypot(*(q[1:, i, None, :2] - q[1:, :, :2]).transpose(2, 0, 1))
    rho[:, i] = np.inf
    expected = -(w.error * err[1:] * dt + w.contact * (rho.min(axis=1) < 2 * D)
                 + w.effort * (u[:-1, i] ** 2).sum(axis=1) * dt)
    np.testing.assert_allclose(rewards, expected, rtol=1e-12, atol=1e-12)


def test_episodes_are_truncated_at_the_duration(paper):
    env = FollowerEnv(scenario=paper, duration=0.5)
    _seen, rewards, infos = _run(env, 0, lambda o, i: np.zeros(2))
    assert len(rewards) == 50 and infos[-1]["t"] == pytest.approx(0.5)


# -- seeds and batches -----------------------------------------------------------------------------


def _random_policy(seed: int):
    rng = np.random.default_rng(seed)
    return lambda obs, info: rng.uniform(-1.0, 1.0, size=2)


def test_same_seed_same_episode_and_another_seed_another():
    make = lambda: FollowerEnv(starts="random", duration=1.0, shield=True)  # noqa: E731
    a, b, c = (_run(make(), seed, _random_policy(5)) for seed in (3, 3, 4))
    for x, y in zip(a[0], b[0], strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[1] == b[1]
    assert not np.array_equal(a[0][0], c[0][0])


def test_the_vector_env_equals_its_episodes_one_by_one():
    opts = {"duration": 1.5, "starts": CLOSE, "terminate_on_contact": True, "supervisor": "proposed+filter"}
    B, S, seed = 5, 400, 20
    acts = np.random.default_rng(9).uniform(-1.0, 1.0, size=(S, B, 2))
    venv = FollowerVectorEnv(num_envs=B, **opts)
    obs, _ = venv.reset(seed=seed)
    batch = [(obs, np.zeros(B), np.zeros(B, bool), np.zeros(B, bool))]
    batch += [venv.step(acts[k])[:4] for k in range(S)]
    ends = 0
    for b in range(B):
        env = FollowerEnv(**opts)
        obs, _ = env.reset(seed=seed + b)
        np.testing.assert_array_equal(obs, batch[0][0][b])
        again = False
        for k in range(S):
            if again:
                (obs, _), r, term, trunc = env.reset(), 0.0, False, False
            else:
                obs, r, term, trunc, _ = env.step(acts[k, b])
            again = term or trunc
            ends += term
            v_obs, v_r, v_term, v_trunc = batch[k + 1]
            np.testing.assert_array_equal(obs, v_obs[b], err_msg=f"env {b}, step {k}")
            assert (r, term, trunc) == (v_r[b], v_term[b], v_trunc[b]), (b, k)
    assert ends >= 2, "no episode ended on a contact: the episodes never ran at different steps"


# -- the shield ------------------------------------------------------------------------------------


def _charge(obs, info):
    """Drive at the nearest robot, full speed: a policy that collides."""
    dx, dy = obs[8], obs[9]
    return np.array([1.0, np.clip(2.0 * math.atan2(dy, dx), -1.0, 1.0)])


def test_the_shield_keeps_the_learner_apart_at_every_step():
    opts = {"starts": CLOSE, "duration": 3.0, "limits": (20.0, 5.0)}
    s = float(DEFAULT_FILTER.barrier(np.array([3.0]))[0])
    closest = {}
    for shield in (False, True):
        env = FollowerEnv(shield=shield, **opts)
        closest[shield] = min(min(inf["min_distance"] for inf in _run(env, seed, _charge)[2][1:])
                              for seed in range(4))
    assert closest[False] < 2 * 3.0  # unshielded, it hits someone
    assert closest[True] >= s - 1e-9


# -- options ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(("options", "error", "says"), [
    ({"learner": "F9"}, ValueError, "learner: expected a follower's name (F1, F2)"),
    ({"starts": "grid"}, ValueError, "starts: expected 'scenario', 'random' or a formation.Draw"),
    ({"limits": (math.inf, 1.0)}, ValueError, "finite limits with normalize=True"),
    ({"supervisor": "nope"}, ValueError, "unknown supervisor 'nope'"),
    ({"backend": "numba"}, BackendError, "backend 'numba'"),
])
def test_bad_options_are_one_line(options, error, says):
    with pytest.raises(error) as err:
        FollowerEnv(**options)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_bad_reward_weights_are_one_line():
    with pytest.raises(ValueError, match=r"^formation.envs: reward.error: expected a finite number >= 0, got -1.0$"):
        RewardWeights(error=-1.0)


def test_bad_actions_are_refused(paper):
    env = FollowerEnv(scenario=paper, duration=0.1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected finite numbers"):
        env.step(np.array([np.nan, 0.0]))


class Clock:
    """A supervisor that commands ``v = t``: what each episode's supervisor was told the time is."""

    name = "clock"
    modes = (MODE_REF, MODE_VR)
    inputs = ("v", "omega")

    def init(self, plant):
        return ModeState.initial(plant)

    def step(self, t, g, state, plant):
        u = np.zeros_like(g.u_vr)
        u[:, 0] = g.u_vr[:, 0]
        u[:, 1:, 0] = t
        return u, state


def test_episodes_at_different_steps_are_decided_at_their_own_time():
    venv = FollowerVectorEnv(num_envs=4, supervisor=Clock(), starts=CLOSE, terminate_on_contact=True,
                             duration=1.5, learner="F1", **UNLIMITED)
    _, info = venv.reset(seed=3)
    times = set()
    for _ in range(300):
        _, _, _, _, info = venv.step(np.tile([400.0, 20.0], (4, 1)))  # fast and turning: contacts
        np.testing.assert_array_equal(info["supervisor_action"][:, 0], info["t"])
        times.add(tuple(np.round(info["t"], 6)))
    assert any(len(set(t)) > 1 for t in times), "the episodes never ran at different steps"


def test_the_measuring_script_writes_what_its_table_shows(tmp_path):
    out = tmp_path / "envs.json"
    subprocess.run([sys.executable, "benchmarks/envs_random_policy.py", "--episodes", "3", "--duration", "0.3",
                    "--json", str(out)], check=True, capture_output=True, cwd=ROOT)
    record = json.loads(out.read_text(encoding="utf-8"))
    rows = record["results"]["rows"]
    assert [(r["policy"], r["shield"]) for r in rows] == [("random", False), ("random", True),
                                                         ("scripted", False), ("scripted", True)]
    assert all(r["episodes"] == 3 and 0 <= r["learner_contacts"] <= r["any_contacts"] <= 3 for r in rows)


def test_a_partial_reset_re_plans_the_formation_changes_of_its_rows_only() -> None:
    """corridor's changes with drawn starts: after resetting rows 3 and 7 the batch's plan is the one computed
    afresh for every row (each row's changes equal, its offsets equal at every step), and the rows kept keep
    their plan's arrays."""
    from dataclasses import replace

    from formation.sweep.spec import Draw

    env = FollowerVectorEnv(scenario="corridor", num_envs=6, starts=Draw())
    env.reset(seed=0)
    ep = env.episodes
    before = ep.plant.plan
    ep.reset(np.array([1, 4]), [np.random.default_rng(1), np.random.default_rng(2)])
    assert "plan" in ep.plant.__dict__  # spliced by the reset, not computed again for every row
    plan, fresh = ep.plant.plan, replace(ep.plant).plan
    assert plan is not None and fresh is not None
    assert [plan.changes(b) for b in range(6)] == [fresh.changes(b) for b in range(6)]
    for k in range(0, ep.plant.steps + 1, 97):
        np.testing.assert_array_equal(plan.offset_at(k), fresh.offset_at(k))
    kept = [0, 2, 3, 5]
    np.testing.assert_array_equal(plan.offset_at(0)[kept], before.offset_at(0)[kept])
