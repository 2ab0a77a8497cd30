"""Hearing within a range (``[comm] ranged``): a follower hears another only within ``[robot] comm_range`` of it,
keeps the last broadcast it heard for ``hold`` s, then assumes the other at its place; every follower acts on its
own view, and with every pair in range the run is the one without the range, to the last bit."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from formation.hearing import hold_steps, own_rows, own_state
from formation.io.toml import scenario_to_toml
from formation.kinematics import vrr_point
from formation.scenario import ScenarioError
from formation.supervisor import get_supervisor
from formation.supervisor.base import ModeState
from formation.supervisor.geometry import Geometry
from formation.supervisor.switching import LLState
from formation.uncertainty import CommParams, NoiseParams

R = 10.0  # under vr-only the paper's followers start 20 m apart, close to 1.9 m, and part again


@pytest.fixture(scope="module")
def paper() -> fm.Scenario:
    return fm.load_scenario("paper").with_options(duration=20.0, dt=0.05)


def ranged(sc: fm.Scenario, comm_range: float = R, seed: int = 3, **comm: Any) -> fm.Scenario:
    return dataclasses.replace(sc, robot=sc.robot.replace(comm_range=comm_range),
                               comm=CommParams(ranged=True, **comm), noise=NoiseParams(seed=seed))


class Recorder:
    """vr-only, keeping every view it was shown (each follower's copy is a scenario of the batch)."""

    def __init__(self) -> None:
        self.inner = get_supervisor("vr-only")
        self.modes = self.inner.modes
        self.seen: list[np.ndarray] = []

    def init(self, plant: fm.Plant) -> ModeState:
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: ModeState, plant: fm.Plant) -> tuple[np.ndarray, ModeState]:
        self.seen.append(g.q.copy())
        return self.inner.step(t, g, state, plant)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def expected_view(q: np.ndarray, offset: np.ndarray, i: int, j: int, lag: int, hold: float) -> np.ndarray:
    """Follower ``i``'s view of robot ``j`` at every step, from the true poses ``q`` (S, N, 3) alone: the pose
    sent ``lag`` steps earlier when the two were within ``R`` then (the reference and oneself always), until
    then the start; the last one heard for ``hold`` steps, then ``j``'s place as ``i`` sees the reference."""
    S = len(q)
    out = np.empty((S, 3))
    last, heard_at = q[0], 0
    for k in range(S):
        s = max(k - lag, 0)
        if k <= lag or j in (0, i) or np.hypot(*(q[s, i, :2] - q[s, j, :2])) <= R:
            last, heard_at = q[s], k
        out[k] = last[j]
        if k - heard_at > hold:
            ref = q[max(k - lag, 0), 0]  # the reference is always heard
            out[k, :2] = vrr_point(ref, offset[j])
            out[k, 2] = ref[2]
    return out


@pytest.mark.parametrize(("delay", "hold"), [(0.0, 0.5), (0.25, 1.0), (0.1, float("inf"))])
def test_an_out_of_range_neighbour_is_not_heard(paper: fm.Scenario, delay: float, hold: float) -> None:
    """Every follower's view of every robot at every step is what the true poses say it heard: the other
    follower's pose only from the steps the two were within range, held ``hold`` s, then its place."""
    sc = ranged(paper, delay=delay, hold=hold)
    rec = Recorder()
    run = fm.simulate(sc, rec)
    q, dt = run.q, sc.sim.dt
    lag, h = round(delay / dt), hold_steps(hold, dt)
    seen = np.stack(rec.seen)  # (S, N - 1, N, 3): copy i - 1 is follower i's
    offset = sc.to_plant().offset[0]
    gap = np.hypot(*(q[:, 1, :2] - q[:, 2, :2]).T)
    assert (gap > R).any() and (gap <= R).any()  # the pair leaves the range and comes into it
    for i in (1, 2):
        for j in range(3):
            np.testing.assert_array_equal(seen[:, i - 1, j], expected_view(q, offset, i, j, lag, h), err_msg=f"{i} {j}")
    out = seen[:, 1, 1] != q[np.maximum(np.arange(len(q)) - lag, 0), 1]
    assert out.any(axis=1).sum() > 10  # F2 did not see F1 where it was for a good many steps


def test_the_broadcasts_out_of_range_are_counted(paper: fm.Scenario) -> None:
    """``messages_out_of_range``: for each listener, the other follower's broadcasts sent beyond the range (the
    first ``lag`` steps' arrivals are the start, known to all)."""
    sc = ranged(paper, delay=0.1)
    run = fm.simulate(sc, "vr-only")
    lag = 2
    gap = np.hypot(*(run.q[:, 1, :2] - run.q[:, 2, :2]).T)
    far = int((gap[: len(gap) - lag] > R)[1:].sum())  # sent at steps 1 .. S - 1 - lag, received after lag
    per = run.summary["messages_out_of_range_per_robot"]
    assert per == {"R": 0, "F1": far, "F2": far} and run.summary["messages_out_of_range"] == 2 * far > 0


@pytest.mark.parametrize("supervisor", ["proposed", "proposed+filter", "proposed+backup", "cbf"])
def test_every_pair_in_range_is_the_run_without_range(paper: fm.Scenario, supervisor: str) -> None:
    """A range no pair leaves: every copy sees the same, so every command and output is the shared channel's,
    bit for bit (with delay and losses: ``hold`` counts from the last step in range, so even ``hold = 0`` keeps a
    lost pose as the shared channel does)."""
    sc = paper.with_options(duration=8.0)
    sc = dataclasses.replace(sc, robot=sc.robot.replace(comm_range=1e6))
    shared = dataclasses.replace(sc, comm=CommParams(delay=0.1, drop=0.2), noise=NoiseParams(seed=5))
    a = fm.simulate(shared, supervisor)
    b = fm.simulate(ranged(sc, 1e6, seed=5, delay=0.1, drop=0.2, hold=0.0), supervisor)  # losses never age
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.mode, b.mode)
    s = dict(b.summary)
    assert s.pop("messages_out_of_range") == 0
    s.pop("messages_out_of_range_per_robot")
    assert s == a.summary


def test_followers_act_on_their_own_views(paper: fm.Scenario) -> None:
    """Under the proposed scheme the range changes what the followers do: out of range F2 does not yield to F1
    until it hears it (the run differs from the one with every pair heard)."""
    sc = paper.with_options(duration=15.0)
    near = fm.simulate(ranged(sc, 4.0, hold=float("inf")), "proposed")
    everyone = fm.simulate(ranged(sc, 1e6, hold=float("inf")), "proposed")
    assert not np.array_equal(near.q[:, 2], everyone.q[:, 2])
    np.testing.assert_array_equal(near.q[:, 0], everyone.q[:, 0])  # the reference drives its input


def test_own_rows_take_each_robot_from_its_own_copy() -> None:
    """``own_rows``: follower ``i``'s row from copy ``i - 1``, the reference's from the first; a state's
    per-scenario fields from the first copy."""
    B, N = 2, 4
    L = N - 1
    x = np.arange(B * L * N * 2, dtype=float).reshape(B * L, N, 2)
    y = own_rows(x, B, L)
    for b in range(B):
        assert (y[b, 0] == x[b * L, 0]).all()
        for i in range(1, N):
            assert (y[b, i] == x[b * L + i - 1, i]).all()
    mode = np.arange(B * L * N).reshape(B * L, N)
    st = LLState(mode=mode, leader1=mode, leader2=mode, other=mode, side=mode * 1.0, t_switch=mode * 1.0,
                 l1d=mode * 1.0, l2d=mode * 1.0)
    got = own_state(st, B, L)
    assert got.mode.shape == (B, N) and (got.mode == own_rows(mode, B, L)).all()


class StateRecorder:
    """A supervisor, keeping every copy's state it returned."""

    def __init__(self, name: str) -> None:
        self.inner = get_supervisor(name)
        self.modes = self.inner.modes
        self.states: list[Any] = []

    def init(self, plant: fm.Plant) -> ModeState:
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: Any, plant: fm.Plant) -> tuple[np.ndarray, Any]:
        u, new = self.inner.step(t, g, state, plant)
        self.states.append(new)
        return u, new

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def test_the_group_state_is_every_robots_own_row_of_its_own_copy(paper: fm.Scenario) -> None:
    """Out of range the copies differ; the run's modes and its filter's intervention count are every follower's
    own row of its own copy (the reference's of the first), step by step."""
    sc = ranged(paper.with_options(duration=15.0), 4.0, hold=float("inf"))
    rec = StateRecorder("proposed+filter")
    run = fm.simulate(sc, rec)
    modes = np.stack([s.mode for s in rec.states])  # (S, N - 1, N): copy i - 1 is follower i's
    assert (modes[:, 0] != modes[:, 1]).any()  # the two followers' copies disagree somewhere
    np.testing.assert_array_equal(run.mode[:, 1], modes[:, 0, 1])
    np.testing.assert_array_equal(run.mode[:, 2], modes[:, 1, 2])
    active = np.stack([s.active for s in rec.states])
    assert run.summary["interventions"] == int(active[:, 0, 1].sum() + active[:, 1, 2].sum())


def test_own_state_takes_per_scenario_fields_from_the_first_copy_and_refuses_others() -> None:
    """A (B * L,) field comes from the first follower's copy; a field with a second axis that is not the robots'
    is refused in one line."""
    from dataclasses import dataclass

    @dataclass(frozen=True, eq=False)
    class Odd(ModeState):
        flag: np.ndarray

    B, L, N = 2, 2, 3
    st = Odd(mode=np.zeros((B * L, N), dtype=np.int64), flag=np.array([1, 2, 3, 4]))
    assert own_state(st, B, L).flag.tolist() == [1, 3]
    bad = Odd(mode=np.zeros((B * L, N), dtype=np.int64), flag=np.zeros((B * L, 2)))
    with pytest.raises(ValueError, match=r"Odd\.flag: .* per robot \(B, N, \.\.\.\) or per scenario \(B,\)"):
        own_state(bad, B, L)


def test_ranged_needs_a_range(paper: fm.Scenario, tmp_path) -> None:
    """``ranged = true`` with no finite ``[robot] comm_range`` is one line naming the key."""
    with pytest.raises(ScenarioError, match=r"comm\.ranged: expected a finite \[robot\] comm_range"):
        dataclasses.replace(paper, comm=CommParams(ranged=True)).validate()
    sc = ranged(paper, hold=2.5)
    path = tmp_path / "s.toml"
    path.write_text(scenario_to_toml(sc))
    back = fm.load_scenario(path)
    assert back.comm == sc.comm and back.robot.comm_range == R


def test_sweep_rows_carry_the_count_and_a_trial_replays(paper: fm.Scenario, tmp_path) -> None:
    """A sweep row of a ranged scenario has ``messages_out_of_range``, and the trial replayed has its count; the
    rows do not depend on chunking."""
    from formation.sweep import SweepSpec, replay_trial, run_sweep

    sc = ranged(paper.with_options(duration=10.0), 8.0, delay=0.1, drop=0.1)
    rows = {c: run_sweep(SweepSpec(base=sc, trials=4, seed=5, supervisors=("proposed",), chunk=c), tmp_path / f"c{c}")
            for c in (1, 4)}
    assert rows[1].equals(rows[4])
    one = replay_trial(tmp_path / "c4", 2, "proposed")
    far = rows[4].set_index("trial").loc[2, "messages_out_of_range"]
    assert one.summary["messages_out_of_range"] == far > 0


def test_range_keeper_keeps_the_paper_run_within_range(paper: fm.Scenario) -> None:
    """``+range`` on the paper's start with ``comm_range = 33`` m (F2 starts 31.6 m out): ``proposed`` takes F2
    34.8 m from the reference, ``proposed+range`` keeps it within ``33 - margin`` and still reaches formation
    without contact, the safety filter outside it too."""
    sc = dataclasses.replace(paper.with_options(duration=40.0, dt=0.01), robot=paper.robot.replace(comm_range=33.0))
    free, kept, both = (fm.simulate(sc, s).summary for s in ("proposed", "proposed+range", "proposed+range+filter"))
    assert free["steps_out_of_range"] > 0 and not free["comm_range_kept"]
    assert free["max_distance_to_reference"]["F2"] > 34.0
    for s in (kept, both):
        assert s["steps_out_of_range"] == 0 and s["comm_range_kept"] and s["reached"] and not s["contact"]
        assert max(s["max_distance_to_reference"].values()) < 33.0 - 1.0 + 0.05  # margin 1 m, within a step's motion


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=50, deadline=None)
def test_range_speeds_meet_the_barrier_condition_and_change_nothing_else(seed: int) -> None:
    """The speed law: every speed meets ``a v <= c`` or is the best within the given speed's magnitude (never
    faster than given); a change moves towards the bound, and a speed that meets it is kept."""
    from formation.safety.keep_range import range_speeds

    rng = np.random.default_rng(seed)
    B, F = 4, 3
    q = np.concatenate([rng.uniform(-50, 50, (B, F, 2)), rng.uniform(-np.pi, np.pi, (B, F, 1))], axis=-1)
    v = rng.uniform(-10, 10, (B, F))
    p_ref, vel_ref = rng.uniform(-50, 50, (B, 2)), rng.uniform(-3, 3, (B, 2))
    radius, rate = rng.uniform(5, 60, B), float(rng.uniform(0.1, 3))
    out, changed = range_speeds(q, v, p_ref, vel_ref, radius, rate)
    rel = q[..., :2] - p_ref[:, None]
    r = np.hypot(rel[..., 0], rel[..., 1])
    n = rel / r[..., None]
    a = (n * np.stack([np.cos(q[..., 2]), np.sin(q[..., 2])], axis=-1)).sum(-1)
    c = (n * vel_ref[:, None]).sum(-1) + rate * (radius[:, None] - r)
    fast = np.abs(v)
    assert np.all(np.abs(out) <= fast)
    met = a * out <= c + 1e-9 * (1 + abs(c))
    assert np.all(met | (out == -np.sign(a) * fast))  # not met: the best within |v|
    kept = a * v <= c
    np.testing.assert_array_equal(out[kept], v[kept])  # a speed that meets the condition is kept
    assert np.all(a[changed] * out[changed] < a[changed] * v[changed])  # a change moves towards the bound


def test_range_keeper_refuses_no_range_and_numba_in_one_line(paper: fm.Scenario) -> None:
    """``+range`` with ``comm_range = inf`` is one line naming ``robot.comm_range``; the compiled engine refuses
    it in one line."""
    from formation.sim import BackendError

    msg = r"robot\.comm_range: supervisor .proposed\+range.: expected a finite comm_range to keep"
    with pytest.raises(ScenarioError, match=msg):
        paper.with_options(supervisor="proposed+range").validate()
    sc = dataclasses.replace(paper, robot=paper.robot.replace(comm_range=40.0))
    with pytest.raises(BackendError, match=r"proposed\+range"):
        fm.simulate(sc, "proposed+range", backend="numba")
    from formation.safety import RangeParams

    wide = sc.with_options(supervisor="proposed+range")
    with pytest.raises(ScenarioError, match=r"supervisor\.range\.margin: .*expected a margin below comm_range"):
        dataclasses.replace(wide, supervisor_params=(("range", RangeParams(margin=40.0)),)).validate()


def test_the_readme_figures_of_paper_range() -> None:
    """The README's line for ``formation run paper-range``: F2 within 31.78 m (34.79 m under ``proposed``), no
    contact in continuous time, the closest pair 7.97 m apart, in place at the end."""
    sc = fm.load_scenario("paper-range")
    kept, free = fm.simulate(sc).summary, fm.simulate(sc, "proposed").summary
    assert kept["supervisor"] == "proposed+range" and sc.comm.ranged
    assert round(kept["max_distance_to_reference"]["F2"], 2) == 31.78
    assert round(free["max_distance_to_reference"]["F2"], 2) == 34.79 and free["steps_out_of_range"] > 0
    assert kept["steps_out_of_range"] == 0 and not kept["contact"] and kept["min_distance_continuous"]
    assert round(kept["min_distance_overall"], 2) == 7.97 and kept["reached"]


def test_predict_rolls_the_own_pose_through_the_own_commands(paper: fm.Scenario) -> None:
    """``[comm] predict`` with a delay: each follower's own pose as it acts on it is its true pose now (its pose of
    ``delay`` ago rolled through its own commands, exact for the unicycle without disturbances), the reference's
    is its true pose too (its velocity heard held: its input is constant), another follower's is the heard one
    rolled with its velocity held."""
    from formation.kinematics import step

    sc = dataclasses.replace(paper, comm=CommParams(delay=0.25, predict=True), noise=NoiseParams(seed=1))
    rec = Recorder()
    run = fm.simulate(sc, rec)
    seen, q, lag, dt = np.stack(rec.seen), run.q, 5, sc.sim.dt
    for i in (1, 2):
        np.testing.assert_allclose(seen[:, i - 1, i], q[:, i], rtol=0, atol=1e-9)
        np.testing.assert_allclose(seen[:, i - 1, 0], q[:, 0], rtol=0, atol=1e-9)
    k = np.arange(lag + 1, len(q))
    other = q[k - lag, 2]  # F1's view of F2: F2's pose of lag steps ago with its velocity then held
    held = np.stack([run.u[k - lag - 1, 2, 0], run.u[k - lag - 1, 2, 1]], axis=-1)
    np.testing.assert_allclose(seen[k, 0, 2], step(other, held, lag * dt), rtol=0, atol=1e-9)
    assert np.abs(seen[k, 0, 2] - q[k, 2]).max() > 0.01  # a guess, not the truth


def test_hold_without_ranged_warns_and_live_refuses_own_views(paper: fm.Scenario) -> None:
    """``hold`` does nothing without ``ranged`` (a warning); ``run_live`` draws one view of the group, so it refuses
    ``ranged`` and ``predict`` in one line."""
    from matplotlib.figure import Figure

    from formation.live import run_live

    held = dataclasses.replace(paper, comm=CommParams(hold=3.0))
    assert any("[comm] hold without ranged" in w for w in held.warnings())
    for comm in (CommParams(ranged=True), CommParams(delay=0.1, predict=True)):
        sc = dataclasses.replace(paper.with_options(duration=1.0), robot=paper.robot.replace(comm_range=R), comm=comm)
        with pytest.raises(ValueError, match=r"run_live: .*every follower acts on its own view"):
            run_live(sc, figure=Figure())


def test_predict_without_a_delay_is_the_plain_run_and_warns(paper: fm.Scenario) -> None:
    """Nothing to roll forward: the run is the one without ``[comm]``, bit for bit, and ``formation check`` says
    so."""
    sc = paper.with_options(duration=6.0)
    a = fm.simulate(sc, "proposed+filter")
    on = dataclasses.replace(sc, comm=CommParams(predict=True), noise=NoiseParams(seed=1))
    b = fm.simulate(on, "proposed+filter")
    np.testing.assert_array_equal(a.q, b.q)
    assert any("predict with no delay" in w for w in on.warnings())


def test_check_warns_of_range_outside_the_filter_and_places_beyond_the_kept_radius(paper: fm.Scenario) -> None:
    """``+range`` outside a safety filter, and a kept radius that leaves a follower's place outside it, are
    warnings of ``formation check`` (the run goes on)."""
    from formation.safety import RangeParams

    sc = dataclasses.replace(paper, robot=paper.robot.replace(comm_range=33.0))
    assert not [w for w in sc.with_options(supervisor="proposed+range+filter").warnings() if "+range" in w]
    outside = sc.with_options(supervisor="proposed+filter+range").warnings()
    assert any("+range is outside the safety filter" in w for w in outside)
    tight = dataclasses.replace(sc.with_options(supervisor="proposed+range"),
                                supervisor_params=(("range", RangeParams(margin=20.0)),))
    assert any("the place of F1 is beyond +range's kept radius comm_range - margin = 13 m" in w
               for w in tight.warnings())
