"""Noise on what robots see and disturbances on what they do: off changes nothing, the same seed the same run,
the statistics are their parameters', a batch is its scenarios one by one, a sweep does not depend on chunking."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import formation as fm
from formation.sim import simulate_batch
from formation.supervisor import get_supervisor
from formation.supervisor.base import ModeState
from formation.supervisor.geometry import Geometry
from formation.sweep import SweepSpec, replay_trial, run_sweep
from formation.uncertainty import DisturbanceParams, NoiseParams, Streams, Uncertainty


@pytest.fixture(scope="module")
def paper() -> fm.Scenario:
    return fm.load_scenario("paper").with_options(dt=0.05, duration=20.0)


def noisy(sc: fm.Scenario, seed: int = 3, **disturbance: Any) -> fm.Scenario:
    return dataclasses.replace(sc, noise=NoiseParams(position=0.3, heading=0.05, seed=seed),
                               disturbance=DisturbanceParams(**disturbance))


def test_off_is_none_and_changes_nothing(paper: fm.Scenario) -> None:
    zeros = dataclasses.replace(paper, noise=NoiseParams(seed=9), disturbance=DisturbanceParams())
    assert zeros.to_plant().uncertainty is None
    a, b = fm.simulate(paper), fm.simulate(zeros)
    np.testing.assert_array_equal(a.q, b.q)
    assert a.summary == b.summary


def test_the_same_seed_gives_the_same_run_and_another_seed_another(paper: fm.Scenario) -> None:
    a, b = fm.simulate(noisy(paper, 3)), fm.simulate(noisy(paper, 3))
    c = fm.simulate(noisy(paper, 4))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.u, b.u)
    assert not np.array_equal(a.q, c.q)


class Recorder:
    """vr-only, keeping every pose it was shown."""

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


def test_the_noise_seen_has_the_parameters_statistics(paper: fm.Scenario) -> None:
    """Seen minus true over 400 steps x 3 robots: mean within 4 standard errors of 0, standard deviation within
    5 % of ``position`` and ``heading``."""
    sc = noisy(paper, 11)
    rec = Recorder()
    run = fm.simulate(sc, rec)
    seen = np.stack(rec.seen)[:, 0]  # (S, N, 3): the supervisor sees every step, saved every step
    err = (seen - run.pose).reshape(-1, 3)
    n = len(err)
    for col, sigma in ((0, 0.3), (1, 0.3), (2, 0.05)):
        assert abs(err[:, col].mean()) < 4 * sigma / np.sqrt(n)
        assert err[:, col].std() == pytest.approx(sigma, rel=0.05)


def test_the_velocities_heard_have_the_parameters_statistics(paper: fm.Scenario) -> None:
    """``[noise] velocity``: every robot's velocity as heard is the one it moved with over the last step (for the
    unicycle without disturbances or limits: its command) plus noise of those standard deviations (mean within 4
    standard errors of 0, standard deviation within 5 %), drawn on a stream of its own: the poses seen are the
    ones without it."""
    sc = dataclasses.replace(paper, noise=NoiseParams(position=0.3, heading=0.05, velocity=(0.2, 0.04), seed=11))
    rec, plain = Recorder(), Recorder()
    run = fm.simulate(sc, rec)
    plain_run = fm.simulate(noisy(paper, 11), plain)
    np.testing.assert_array_equal(np.stack(rec.seen), np.stack(plain.seen))
    np.testing.assert_array_equal(np.stack(plain.vel)[1:, 0], plain_run.u[:-1])  # without it: exactly what moved
    err = (np.stack(rec.vel)[1:, 0] - run.u[:-1]).reshape(-1, 2)  # from step 1: step 0 hears the starting ones
    n = len(err)
    for col, sigma in ((0, 0.2), (1, 0.04)):
        assert abs(err[:, col].mean()) < 4 * sigma / np.sqrt(n)
        assert err[:, col].std() == pytest.approx(sigma, rel=0.05)
    from formation.safety.robust import plant_bound

    assert "[noise] velocity" in plant_bound(sc.to_plant()).why  # the filter's region "auto" has no bound for it


def test_the_disturbance_has_its_parameters_statistics() -> None:
    u = Uncertainty(NoiseParams(), DisturbanceParams(additive=(0.2, 0.1), gain=(0.9, 1.1)))
    streams = Streams(u, [5])
    cmd = np.tile(np.array([[2.0, 0.3]]), (1, 4, 1))
    out = np.concatenate([streams.disturb(cmd) for _ in range(3000)])  # (3000, 4, 2)
    np.testing.assert_array_equal(out[:, 0], np.broadcast_to(cmd[0, 0], (3000, 2)))  # the reference exact
    w = out[:, 1:] - cmd[:, 1:] * np.array([0.9, 1.1])
    assert np.abs(w.reshape(-1, 2).mean(axis=0)).max() < 4 * 0.2 / np.sqrt(9000)
    np.testing.assert_allclose(w.reshape(-1, 2).std(axis=0), [0.2, 0.1], rtol=0.05)


def test_the_wheel_slip_has_its_parameters_statistics_and_its_own_stream() -> None:
    """``slip``: the applied input over the command is ``gain + slip z`` (mean ``gain`` within 4 standard errors,
    standard deviation within 5 % of ``slip``, clipped at ``clip`` standard deviations), and adding it leaves the
    additive draws as they were."""
    cmd = np.tile(np.array([[2.0, 0.3]]), (1, 4, 1))
    slip = Streams(Uncertainty(NoiseParams(), DisturbanceParams(slip=(0.05, 0.1), gain=(0.9, 1.1), clip=2.5)), [5])
    ratio = np.concatenate([slip.disturb(cmd) for _ in range(3000)])[:, 1:] / cmd[:, 1:]
    z = (ratio - np.array([0.9, 1.1])).reshape(-1, 2)
    assert np.all(np.abs(z) <= 2.5 * np.array([0.05, 0.1]) + 1e-12)
    assert np.all(np.abs(z.mean(axis=0)) < 4 * np.array([0.05, 0.1]) / np.sqrt(9000))
    np.testing.assert_allclose(z.std(axis=0), [0.05, 0.1], rtol=0.05)
    both = Streams(Uncertainty(NoiseParams(), DisturbanceParams(slip=(0.05, 0.1), additive=(0.2, 0.1))), [5])
    add = Streams(Uncertainty(NoiseParams(), DisturbanceParams(additive=(0.2, 0.1))), [5])
    for _ in range(5):
        a, b = both.disturb(cmd), add.disturb(cmd)
        assert not np.array_equal(a, b)
    assert both.rngs[0].bit_generator.state == add.rngs[0].bit_generator.state  # the additive stream untouched
    from formation.safety.robust import error_bound
    from formation.uncertainty import CommParams

    bound = error_bound(0.01, 5.0, 2.0, NoiseParams(), DisturbanceParams(slip=(0.02, 0.0), clip=3.0), CommParams())
    assert bound.arc == pytest.approx(3 * 0.02 * 5.0 * 0.01)  # dv dt: the gain drawn within 1 -+ 3 slip
    assert "slip" in error_bound(0.01, 5.0, 2.0, NoiseParams(), DisturbanceParams(slip=(0.02, 0.0)), CommParams()).why


def test_a_batch_is_its_scenarios_one_by_one(paper: fm.Scenario) -> None:
    one, two = noisy(paper, 3).to_plant(), noisy(paper, 4).to_plant()
    both = simulate_batch(fm.Plant.stack([one, two]), "proposed", record=True)
    for b, alone in enumerate((one, two)):
        single = simulate_batch(alone, "proposed", record=True)
        assert both.q is not None and single.q is not None
        np.testing.assert_array_equal(both.q[:, b], single.q[:, 0])


def test_a_sweep_does_not_depend_on_chunking_and_replays(paper: fm.Scenario, tmp_path: Path) -> None:
    base = noisy(paper.with_options(duration=10.0), additive=(0.1, 0.02))
    spec = SweepSpec(base, trials=4, seed=5, supervisors=("proposed",), chunk=4)
    whole = run_sweep(spec, tmp_path / "whole")
    split = run_sweep(dataclasses.replace(spec, chunk=1), tmp_path / "split")
    cols = ["trial", "min_distance", "formation_error_final_max", "path_length"]
    pd_whole, pd_split = whole.sort_values("trial")[cols], split.sort_values("trial")[cols]
    np.testing.assert_array_equal(pd_whole.to_numpy(), pd_split.to_numpy())
    assert len(set(np.round(pd_whole["path_length"], 9))) == 4  # each trial its own noise
    again = replay_trial(tmp_path / "whole", 2, "proposed")
    row = whole[whole["trial"] == 2].iloc[0]
    assert again.summary["min_distance_overall"] == pytest.approx(float(row["min_distance"]), abs=1e-8)  # 10 digits


def test_the_compiled_engine_and_the_environments_refuse_in_one_line(paper: fm.Scenario) -> None:
    pytest.importorskip("numba")
    with pytest.raises(ValueError, match=r"noise, disturbances and \[comm\] \(the numpy engine runs them\)"):
        simulate_batch(noisy(paper).to_plant(), "proposed", backend="numba")
    pytest.importorskip("gymnasium")
    from formation.envs import FollowerEnv

    with pytest.raises(ValueError, match=r"formation.envs: scenario: the environments do not run \[noise\]"):
        FollowerEnv(scenario=noisy(paper))


def test_the_file_round_trips(paper: fm.Scenario) -> None:
    from formation.io.toml import scenario_to_toml
    from formation.scenario import parse_toml

    sc = noisy(paper, 8, additive=(0.1, 0.0), gain=(0.95, 1.0))
    again = fm.parse_scenario(parse_toml(scenario_to_toml(sc), "x.toml"), "x.toml")
    assert again.noise == sc.noise and again.disturbance == sc.disturbance
    assert "[noise]" not in scenario_to_toml(paper)  # written only when given


def test_seeds_out_of_range_and_the_run_seed(paper: fm.Scenario, tmp_path: Path) -> None:
    """A seed beyond 64 bits or negative gets one line; `formation run --seed` seeds the noise."""
    from typer.testing import CliRunner

    from formation.cli import app
    from formation.io.toml import scenario_to_toml
    from formation.schema import ScenarioError

    for bad in (2**64, -1):
        with pytest.raises(ScenarioError, match=r"noise\.seed"):
            NoiseParams(position=0.1, seed=bad)
    path = tmp_path / "n.toml"
    path.write_text(scenario_to_toml(noisy(paper, 1)), encoding="utf-8")
    runner = CliRunner()
    outs = []
    for seed in (5, 6, 5):
        out = tmp_path / f"o{len(outs)}"
        r = runner.invoke(app, ["run", str(path), "--seed", str(seed), "--out", str(out), "--no-figures"])
        assert r.exit_code == 0, r.output
        outs.append((out / "trajectory.csv").read_bytes())
    assert outs[0] == outs[2] and outs[0] != outs[1]


def test_the_applied_input_keeps_the_limits(paper: fm.Scenario) -> None:
    limited = dataclasses.replace(paper, robot=paper.robot.replace(v_max=5.0, omega_max=2.0))
    run = fm.simulate(noisy(limited, gain=(1.3, 1.3), additive=(0.5, 0.2)))
    dv = np.diff(run.pose[:, 1:, :2], axis=0)
    speed = np.hypot(dv[..., 0], dv[..., 1]) / np.diff(run.t)[:, None]
    assert speed.max() <= 5.0 * (1 + 1e-9)


def test_the_sliding_law_gain_against_dt(paper: fm.Scenario) -> None:
    from formation.params import ControlParams
    from formation.schema import ScenarioError

    with pytest.raises(ScenarioError, match=r"control: expected \(k \+ eta / layer\) x dt < 2"):
        dataclasses.replace(paper, control=ControlParams(vr="sliding", eta=5.0, layer=0.02))
