"""What the environments' shield and batched episodes rely on in the library (no Gymnasium needed).

* ``filter_inputs(..., only=...)`` filters some followers only: the others'
  commands are untouched, and every pair with a filtered robot ends the step
  at least ``s`` apart (unbounded inputs, ``kappa = 1``: the certificate of
  docs/safety.md, at steps);
* ``take_state`` / ``merge_state`` reach into a wrapped supervisor's state
  (a filter's ``inner``), so episodes of one batch can be decided apart.
"""

from __future__ import annotations

import numpy as np
import pytest

import formation as fm
from formation.kinematics import step
from formation.safety import DEFAULT_FILTER, filter_inputs
from formation.sampling import random_starts
from formation.supervisor.base import merge_state, take_state
from formation.supervisor.geometry import Geometry


def _close_batch(n: int, seed: int) -> tuple[fm.Plant, Geometry, np.ndarray]:
    """``n`` wedge5 starts packed close (6-14 m), with random fast commands: many pairs reach the barrier."""
    base = fm.load_scenario("wedge5")
    rng = np.random.default_rng(seed)
    plant = random_starts(base, n, rng, radius=(6.0, 14.0))
    u = np.empty((n, plant.N, 2))
    u[..., 0] = rng.uniform(-400.0, 400.0, size=(n, plant.N))
    u[..., 1] = rng.uniform(-20.0, 20.0, size=(n, plant.N))
    u[:, 0] = plant.u_ref
    g = Geometry.of(plant.q0, plant.initial_velocity(), plant)
    return plant, g, u


@pytest.mark.parametrize("only", [(2,), (1, 3), (4,), (1, 2, 3, 4)])
def test_filtering_some_followers_keeps_every_pair_with_one_of_them_apart(only):
    plant, g, u = _close_batch(300, seed=len(only))
    out, stage, _ = filter_inputs(g, u, plant, only=only)
    others = [j for j in range(plant.N) if j not in only]
    np.testing.assert_array_equal(out[:, others], u[:, others])  # fixed commands stay as given
    assert not stage[:, others].any()
    assert stage[:, list(only)].any(), "no follower was corrected: the test would not test the filter"
    # unmet may count arcs that dip below their floor inside the step (random commands of 400 m/s
    # in packed starts): the endpoints still keep s, the certificate at the steps
    end = step(plant.q0, out, plant.dt)[..., :2]  # unbounded inputs: what the simulator applies
    s = DEFAULT_FILTER.barrier(plant.D)[:, None]
    for i in only:
        for j in range(plant.N):
            if j != i:
                dist = np.hypot(*(end[:, i] - end[:, j]).T)
                assert (dist >= s[:, 0] - 1e-9).all(), (i, j, float((dist - s[:, 0]).min()))


def test_filtering_every_follower_is_the_whole_chain():
    plant, g, u = _close_batch(100, seed=7)
    whole = filter_inputs(g, u, plant)
    named = filter_inputs(g, u, plant, only=range(1, plant.N))
    for a, b in zip(whole, named, strict=True):
        np.testing.assert_array_equal(a, b)


def test_only_names_followers():
    plant, g, u = _close_batch(2, seed=1)
    with pytest.raises(ValueError, match="only: expected followers 1 to 4"):
        filter_inputs(g, u, plant, only=(0,))


def test_a_wrapped_supervisors_state_is_taken_and_merged_per_scenario():
    plant = fm.load_scenario("paper").to_plant().repeat(4)
    sup = fm.get_supervisor("proposed+filter")
    state = sup.init(plant)
    state = type(state)(**{**state.__dict__, "interventions": np.arange(12).reshape(4, 3)})
    idx = np.array([3, 1])
    sub = take_state(state, idx)
    assert type(sub.inner) is type(state.inner)
    np.testing.assert_array_equal(sub.interventions, state.interventions[idx])
    np.testing.assert_array_equal(sub.inner.mode, state.inner.mode[idx])
    changed = type(sub.inner)(**{**sub.inner.__dict__, "mode": np.full((2, 3), 7)})
    sub = type(sub)(**{**sub.__dict__, "inner": changed})
    merged = merge_state(state, idx, sub)
    np.testing.assert_array_equal(merged.inner.mode[idx], 7)
    np.testing.assert_array_equal(merged.inner.mode[[0, 2]], state.inner.mode[[0, 2]])
    assert (state.inner.mode != 7).all()  # the original is not changed
