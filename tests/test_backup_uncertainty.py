"""The backup filter when the robots are not exact: its committed plans rolled out again from the poses seen.

Two starts of ``paper-limits`` (paper-10k's draw) under bounded noise where committed plans played open loop
ended in contact: a follower parked on its matched backup drifted into the reference by its heading error
(4.2 m apart after 60 s), and two followers backing on plans whose turn restarted at every step's heading error
kept the turning speed and ran into each other (0.42 m at 11.7 s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formation as fm
from formation.safety.backup_filter import BackupFilter
from formation.sim import simulate_batch
from formation.sweep import draw_trials, load_sweep_spec, trial_scenario, trial_seeds
from formation.uncertainty import NoiseParams


def _start(draw: int, noise_trial: int, duration: float) -> fm.Scenario:
    """paper-limits from paper-10k's start ``draw``, noise 0.05 m / 0.01 rad clipped at 3, seeded as ``noise_trial``."""
    spec = load_sweep_spec("paper-limits")
    sc = trial_scenario(spec.base, draw_trials(spec, [draw])[0])
    seed = int(trial_seeds(spec.seed, [noise_trial])[0])
    return dataclasses.replace(sc, noise=NoiseParams(position=0.05, heading=0.01, clip=3.0, seed=seed)).with_options(
        duration=duration, supervisor="proposed+backup")


@pytest.mark.parametrize(("draw", "noise_trial", "duration"), [(84, 168, 60.0), (152, 760, 15.0)])
def test_noisy_starts_that_touched_keep_their_distance(draw: int, noise_trial: int, duration: float) -> None:
    run = fm.simulate(_start(draw, noise_trial, duration))
    assert not run.summary["contact"]
    assert min(run.summary["min_distance"].values()) > 6.5  # the barrier is 7 m; the noise is 0.15 m at most


def test_a_parked_plan_starts_where_the_robot_is_seen() -> None:
    """Under noise, a follower on its committed plan (stage 3) plans its next step from the pose it was seen at."""
    sc = _start(152, 760, 6.0)
    plant = sc.to_plant()
    sup = BackupFilter("proposed")
    seen: list[tuple[np.ndarray, ...]] = []
    step = sup.step

    def spy(t, g, state, plant_):
        u, new = step(t, g, state, plant_)
        seen.append((g.q.copy(), u.copy(), new.plan_p.copy(), new.stage.copy()))
        return u, new

    sup.step = spy  # type: ignore[method-assign]
    simulate_batch(plant, sup, record=False, backend="numpy")
    parked = 0
    for q, u, plan, stage in seen:
        nxt = fm.kinematics.step(q, plant.dynamics.clip(u, plant.v_max, plant.omega_max), plant.dt)
        on = stage == 3
        on[:, 0] = False
        parked += int(on.sum())
        assert np.allclose(plan[:, :, 0][on], nxt[..., :2][on], atol=1e-9)  # the arc from the pose seen
    assert parked > 50
