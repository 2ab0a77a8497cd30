"""Every robot model on the compiled engine: ``unicycle-accel`` and ``bicycle`` give numpy's results to the last bit.

The kernels clip a follower's command as the model's ``clip`` does (the
bicycle's curvature bound after the speed and turn-rate limits) and move it
along the arc of the velocity the model holds (``unicycle-accel``'s ramp from
the last velocity); the saved states are the model's (five columns for
``unicycle-accel``). A safety filter predicts with the unicycle only: wrapped
supervisors on the other models are refused in one line (``auto`` runs numpy).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

numba = pytest.importorskip("numba")

import formation as fm  # noqa: E402
from formation.sampling import random_starts  # noqa: E402
from formation.sim import BackendError, SimulationError, simulate_batch  # noqa: E402
from test_engine import both  # noqa: E402

MODELS = {"unicycle-accel": {"accel": 2.0, "alpha": 4.0}, "bicycle": {"wheelbase": 2.5, "steer_max": 0.6}}
SUPERVISORS = ("vr-only", "proposed", "baseline", "cbf", "orca")


def with_model(sc: fm.Scenario, model: str, **params: float) -> fm.Scenario:
    return dataclasses.replace(sc, dynamics=fm.get_dynamics(model, {**MODELS[model], **params}))


@pytest.mark.parametrize("supervisor", SUPERVISORS)
@pytest.mark.parametrize("model", sorted(MODELS))
def test_paper_run(paper, model, supervisor):
    """The paper's 40 s (v_max = 5, omega_max = 2, as paper-accel) under each supervisor."""
    sc = dataclasses.replace(paper, robot=paper.robot.replace(v_max=5.0, omega_max=2.0))
    a, _ = both(with_model(sc, model).to_plant(), supervisor)
    assert a.q is not None and a.q.shape[-1] == len(fm.get_dynamics(model).states)
    if supervisor == "proposed":  # the model acts: a unicycle's run is another one
        plain, _ = both(sc.to_plant(), supervisor)
        assert not np.array_equal(plain.q[..., :3], a.q[..., :3])


def test_the_built_in_accel_scenario():
    sc = fm.load_scenario("paper-accel")
    assert sc.dynamics.name == "unicycle-accel"
    a, _ = both(sc.with_options(duration=30.0).to_plant(), "proposed")
    ramp = np.abs(np.diff(a.q[:, 0, 1:, 3], axis=0))  # |dv| per step of the followers' held speed
    assert ramp.max() <= 2.0 * sc.sim.dt * (1 + 1e-12) and ramp.max() > 0.5 * 2.0 * sc.sim.dt


@pytest.mark.parametrize("supervisor", ("proposed", "baseline"))
@pytest.mark.parametrize("model", sorted(MODELS))
def test_random_starts_with_limits(paper, model, supervisor):
    """32 random starts, 20 s at dt = 0.02, every 7th step saved; speed and turn-rate limits per scenario."""
    base = paper.with_options(duration=20.0, dt=0.02)
    base = dataclasses.replace(base, sim=base.sim.replace(save_every=7))
    plant = random_starts(with_model(base, model), 32, np.random.default_rng(4))
    plant = dataclasses.replace(plant, v_max=np.linspace(2.0, 6.0, plant.B), omega_max=np.full(plant.B, 1.5))
    a, _ = both(plant, supervisor)
    assert a.tally.switches.sum() > 0


@pytest.mark.parametrize(("accel", "alpha"), [(0.5, 0.25), (np.inf, 3.0), (40.0, np.inf)])
def test_accel_limits(paper, accel, alpha):
    """Slow, one-sided and loose ramps (an infinite rate is the command itself)."""
    plant = random_starts(with_model(paper.with_options(duration=10.0), "unicycle-accel", accel=accel, alpha=alpha),
                          8, np.random.default_rng(5))
    both(plant, "proposed")


@pytest.mark.parametrize("steer_max", [0.05, 1.5])
def test_bicycle_curvature_binds(paper, steer_max):
    """A tight and a loose steering limit: where it binds, |omega| = |v| tan(steer_max) / wheelbase."""
    sc = with_model(paper.with_options(duration=10.0), "bicycle", steer_max=steer_max)
    a, _ = both(random_starts(sc, 8, np.random.default_rng(6)), "proposed")
    v, w = a.u[:, :, 1:, 0], a.u[:, :, 1:, 1]
    bound = np.abs(v) * fm.get_dynamics("bicycle", {**MODELS["bicycle"], "steer_max": steer_max}).curvature_max
    assert np.all(np.abs(w) <= bound) and (steer_max > 1 or np.any((np.abs(w) == bound) & (bound > 0)))


@pytest.mark.parametrize("model", sorted(MODELS))
def test_a_wrapped_supervisor_is_refused_in_one_line(paper, model):
    plant = with_model(paper.with_options(duration=1.0), model).to_plant()
    want = f"backend 'numba' does not run supervisor 'proposed+filter' with robot model '{model}' (it runs +filter on"
    with pytest.raises(BackendError, match=re.escape(want)):
        simulate_batch(plant, "proposed+filter", backend="numba")
    auto = simulate_batch(plant, "proposed+filter", backend="auto")
    assert auto.q is None or auto.q.shape[-1] == len(plant.dynamics.states)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_non_finite_state_is_the_same_error(paper, model):
    """A NaN start: both engines name the robot, the step and the model's states (five for unicycle-accel) alike."""
    plant = with_model(paper.with_options(duration=2.0), model).to_plant()
    q0 = plant.q0.copy()
    q0[0, 1, 1] = np.nan
    plant = dataclasses.replace(plant, q0=q0)
    errors = []
    for backend in ("numpy", "numba"):
        with np.errstate(all="ignore"), pytest.raises(SimulationError) as err:
            simulate_batch(plant, "proposed", backend=backend)
        errors.append(str(err.value))
    assert errors[0] == errors[1]
    assert f"non-finite state ({', '.join(plant.dynamics.states)}) = (" in errors[0]
