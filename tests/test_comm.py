"""Delayed and lost broadcasts (``[comm]``): the supervisors act on the poses of ``delay`` s ago, a lost
broadcast leaves the last one heard, the losses are counted and have the parameter's rate, off changes nothing,
the same seed gives the same run, and the numba engine refuses it in one line."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import formation as fm
from formation.sim import BackendError, simulate_batch
from formation.supervisor import get_supervisor
from formation.supervisor.base import ModeState
from formation.supervisor.geometry import Geometry
from formation.sweep.rows import batch_rows
from formation.uncertainty import CommParams, NoiseParams


@pytest.fixture(scope="module")
def paper() -> fm.Scenario:
    return fm.load_scenario("paper").with_options(dt=0.05, duration=20.0)


def with_comm(sc: fm.Scenario, seed: int = 3, **comm: Any) -> fm.Scenario:
    return dataclasses.replace(sc, comm=CommParams(**comm), noise=NoiseParams(seed=seed))


class Recorder:
    """vr-only, keeping every pose and velocity it was shown."""

    def __init__(self) -> None:
        self.inner = get_supervisor("vr-only")
        self.modes = self.inner.modes
        self.seen: list[np.ndarray] = []
        self.vel: list[np.ndarray] = []

    def init(self, plant: fm.Plant) -> ModeState:
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: ModeState, plant: fm.Plant) -> tuple[np.ndarray, ModeState]:
        self.seen.append(g.q.copy())
        self.vel.append(g.u_prev.copy())
        return self.inner.step(t, g, state, plant)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def test_off_changes_nothing(paper: fm.Scenario) -> None:
    assert dataclasses.replace(paper, comm=CommParams()).to_plant().uncertainty is None
    a, b = fm.simulate(paper), fm.simulate(dataclasses.replace(paper, comm=CommParams()))
    np.testing.assert_array_equal(a.q, b.q)
    assert a.summary == b.summary and "messages_dropped" not in a.summary


@pytest.mark.parametrize("delay", [0.05, 0.5, 0.52])
def test_the_poses_acted_on_are_delay_old(paper: fm.Scenario, delay: float) -> None:
    """``delay`` rounded to whole steps (0.52 s at dt = 0.05: 10 steps); until then the starting poses."""
    rec = Recorder()
    run = fm.simulate(with_comm(paper, delay=delay), rec)
    lag = round(delay / 0.05)
    seen = np.stack(rec.seen)[:, 0]
    true = run.pose  # saved at every step
    np.testing.assert_array_equal(seen[lag:], true[:len(true) - lag])
    np.testing.assert_array_equal(seen[:lag], np.broadcast_to(true[0], seen[:lag].shape))
    assert run.summary["messages_dropped"] == 0


def test_a_lost_broadcast_leaves_the_last_heard_and_is_counted(paper: fm.Scenario) -> None:
    """With ``drop`` each robot's pose acted on is, at every step, either its true pose of that step or the one
    acted on the step before; the steps where it is held (and the true pose moved) are losses, counted per robot,
    at the parameter's rate (within 5 standard errors)."""
    p = 0.3
    rec = Recorder()
    run = fm.simulate(with_comm(paper, drop=p, seed=7), rec)
    seen = np.stack(rec.seen)[:, 0]
    true = run.pose
    fresh = (seen == true).all(axis=-1)
    held = (seen[1:] == seen[:-1]).all(axis=-1)
    assert (fresh[1:] | held).all() and fresh[0].all()
    moved = ~(true[1:] == true[:-1]).all(axis=-1)
    lost = held & ~fresh[1:] & moved
    counts = run.summary["messages_dropped_per_robot"]
    steps = len(seen) - 1
    for i, name in enumerate(run.summary["robots"]):
        assert counts[name] >= lost[:, i].sum()
        assert abs(counts[name] - p * steps) < 5 * np.sqrt(p * (1 - p) * steps)
    assert run.summary["messages_dropped"] == sum(counts.values())


def test_the_same_seed_gives_the_same_run(paper: fm.Scenario) -> None:
    a, b = fm.simulate(with_comm(paper, drop=0.2, delay=0.1)), fm.simulate(with_comm(paper, drop=0.2, delay=0.1))
    c = fm.simulate(with_comm(paper, 4, drop=0.2, delay=0.1))
    np.testing.assert_array_equal(a.q, b.q)
    assert a.summary == b.summary
    assert not np.array_equal(a.q, c.q)


def test_a_batch_is_its_scenarios_one_by_one_and_rows_count_the_losses(paper: fm.Scenario) -> None:
    scs = [with_comm(paper, seed, drop=0.1, delay=0.1) for seed in (1, 2, 3)]
    plants = [sc.to_plant() for sc in scs]
    batch = simulate_batch(fm.Plant.stack(plants), "proposed", record=True)
    rows = batch_rows(batch, scenario="paper", trials=[0, 1, 2], seeds=[1, 2, 3])
    for b, sc in enumerate(scs):
        one = fm.simulate(sc, "proposed")
        np.testing.assert_array_equal(batch.q[:, b], one.q)
        assert rows["messages_dropped"][b] == one.summary["messages_dropped"] > 0


def test_the_compiled_engine_refuses_it(paper: fm.Scenario) -> None:
    with pytest.raises(BackendError, match=r"\[comm\] \(the numpy engine runs them\)"):
        fm.simulate(with_comm(paper, delay=0.1), "proposed", backend="numba")


def test_a_run_folder_repeats_and_a_sweep_trial_replays(paper: fm.Scenario, tmp_path) -> None:
    """``scenario.toml`` keeps ``[comm]``: the run read back is the same run, and a sweep's trial replays as its
    row (the recorded base scenario gives the sweep's fingerprint)."""
    from formation.io import write_run
    from formation.scenario import load_scenario
    from formation.sweep import SweepSpec, replay_trial, run_sweep

    sc = with_comm(paper.with_options(duration=5.0), 9, delay=0.1, drop=0.2)
    run = fm.simulate(sc, "proposed")
    write_run(run, tmp_path / "run")
    again = fm.simulate(load_scenario(tmp_path / "run" / "scenario.toml"), "proposed")
    np.testing.assert_array_equal(run.q, again.q)
    assert again.summary["messages_dropped"] == run.summary["messages_dropped"] > 0
    spec = SweepSpec(base=sc, trials=4, seed=5, supervisors=("proposed",), chunk=2)
    rows = run_sweep(spec, tmp_path / "sweep")
    one = replay_trial(tmp_path / "sweep", 1, "proposed")
    assert one.summary["messages_dropped"] == rows.set_index("trial").loc[1, "messages_dropped"]


def test_check_warns_of_a_delay_that_does_nothing_or_never_ends(paper: fm.Scenario) -> None:
    short = dataclasses.replace(paper, comm=CommParams(delay=0.02))  # dt = 0.05
    assert any("under half a step" in w for w in short.warnings())
    long = dataclasses.replace(paper, comm=CommParams(delay=20.0))
    assert any("not shorter than the run" in w for w in long.warnings())
    assert not [w for w in dataclasses.replace(paper, comm=CommParams(delay=0.1)).warnings() if "[comm]" in w]


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_sweep_rows_count_the_runs_that_leave_the_comm_range(paper: fm.Scenario, tmp_path, backend: str) -> None:
    """``[robot] comm_range`` set: each row says whether every follower stayed within it of the reference at every
    step, how far the farthest went (the summary's ``max_distance_to_reference``) and for how many steps (counted
    from the trajectory); unset: no such columns."""
    from formation.sweep import SweepSpec, run_sweep

    sc = dataclasses.replace(paper, robot=paper.robot.replace(comm_range=40.0)).with_options(backend=backend)
    df = run_sweep(SweepSpec(sc, trials=8, seed=1, supervisors=("proposed",), chunk=4), tmp_path / "r")
    assert (df["comm_range_kept"] == (df["max_distance_to_reference"] <= 40.0)).all()
    assert 0 < df["comm_range_kept"].sum() < len(df)  # some runs leave it, some do not
    assert ((df["steps_out_of_range"] > 0) == ~df["comm_range_kept"]).all()
    for k in (0, 5):
        run = fm.simulate(fm.sweep.replay_scenario(tmp_path / "r", k, "proposed"))
        s = run.summary
        assert s["comm_range_kept"] == df.loc[k, "comm_range_kept"]
        assert max(s["max_distance_to_reference"].values()) == pytest.approx(df.loc[k, "max_distance_to_reference"])
        far = np.hypot(*(run.q[:, 1:, :2] - run.q[:, :1, :2]).transpose(2, 0, 1)) > 40.0  # (S, N - 1), every step
        assert s["steps_out_of_range_per_robot"] == {n: int(far[:, i].sum()) for i, n in enumerate(("F1", "F2"))}
        assert s["steps_out_of_range"] == df.loc[k, "steps_out_of_range"] == far.sum()
    plain = run_sweep(SweepSpec(paper, trials=2, seed=1, supervisors=("proposed",)), tmp_path / "p")
    assert "comm_range_kept" not in plain.columns
