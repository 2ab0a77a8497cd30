"""The numba engine runs the ``orca`` comparator (and ``orca+filter``) to the numpy engine's last bit.

Each test runs a plant through both engines and compares everything
(:func:`test_engine.assert_same`). The numpy run is watched to check which
of ORCA's paths the batch took: ``linearProgram3`` (an infeasible 2-D
program) and the right-hand deadlock rule's second solve.
"""

from __future__ import annotations

import collections
import dataclasses
import re

import numpy as np
import pytest

pytest.importorskip("numba")

import formation as fm
import formation.comparators.orca as orca_mod
import formation.sim as sim
from formation.comparators.orca import ORCA, ORCAParams
from formation.engine import batch as engine_batch
from formation.safety import FilterParams, SafetyFilter
from formation.sampling import random_starts
from formation.sim import BackendError, BatchResult, simulate_batch
from test_engine import assert_same, lattice
from test_engine import both as both_engines

TUNED = ORCAParams(time_horizon=1.0, deadlock="right-hand")  # the sweep paper-10k-tuned-comparators


def both(plant: fm.Plant, sup: object) -> tuple[BatchResult, collections.Counter]:
    """Both engines' results, asserted equal; the numpy result and how often it took ORCA's rare paths.

    ``lp3``: problems solved by ``linearProgram3``; ``again``: scenarios solved again by the deadlock rule.
    """
    seen: collections.Counter = collections.Counter()

    def wrap_lp3(lp3):
        def spy(pt, dr, valid, begin, radius, result, n_fixed=0):
            seen["lp3"] += int((begin >= 0).sum())
            return lp3(pt, dr, valid, begin, radius, result, n_fixed)

        return spy

    def wrap_rule(rule):
        def spy(w, w_nom, w_ref, *, solve, **kw):
            def again(idx, nominal):
                seen["again"] += len(idx)
                return solve(idx, nominal)

            return rule(w, w_nom, w_ref, solve=again, **kw)

        return spy

    a, _ = both_engines(plant, sup, spies=[(orca_mod, "_lp3", wrap_lp3), (orca_mod, "break_deadlocks", wrap_rule)])
    return a, seen


@pytest.fixture
def starts(paper):
    """8 random starts of the paper scenario, 15 s at dt = 0.01."""
    return random_starts(paper.with_options(duration=15.0), 8, np.random.default_rng(1))


@pytest.mark.parametrize("params", [ORCAParams(), TUNED], ids=["default", "tuned"])
def test_random_starts(starts, params):
    _, seen = both(starts, ORCA(params))
    assert seen["lp3"] > 0
    assert (seen["again"] > 0) == (params.deadlock == "right-hand")


def test_variants_five_robots():
    """wedge5 with priorities, a neighbour limit and range, full responsibility, a given radius and speed."""
    sc = fm.load_scenario("wedge5")
    plant = random_starts(sc.with_options(duration=10.0), 6, np.random.default_rng(5), radius=(8.0, 25.0))
    params = ORCAParams(priority="ordered", max_neighbors=2, neighbor_dist=20.0, ref_responsibility=1.0,
                        radius=2.0, max_speed=3.0, deadlock="right-hand")
    _, seen = both(plant, ORCA(params))
    assert seen["lp3"] > 0 and seen["again"] > 0


def test_actuator_limits(starts):
    """Finite v_max (the speed circle) and omega_max (clipped before ORCA and after)."""
    plant = dataclasses.replace(starts, v_max=np.full(starts.B, 3.0), omega_max=np.linspace(0.3, 1.0, starts.B))
    a, _ = both(plant, "orca")
    assert a.u is not None and np.any(np.abs(a.u[:, :, 1:, 1]) == 0.3)


def test_ten_robot_lattice(tmp_path):
    plant = random_starts(lattice(tmp_path, 9).with_options(duration=10.0), 4, np.random.default_rng(2),
                          radius=(10.0, 45.0))
    assert plant.N == 10
    _, seen = both(plant, "orca")
    assert seen["lp3"] > 0


@pytest.mark.parametrize(
    "sup",
    [SafetyFilter("orca", FilterParams(margin=2.0)),
     SafetyFilter(ORCA(TUNED), FilterParams(prediction="previous", kappa=0.5, margin=2.0))],
    ids=["filtered", "tuned-previous"],
)
def test_inside_the_filter(paper, sup):
    plant = random_starts(paper.with_options(duration=12.0, dt=0.02), 24, np.random.default_rng(1))
    a, _ = both(plant, sup)
    assert a.tally.interventions.sum() > 0


def test_paper_run(paper):
    both(paper.to_plant(), "orca")


def test_auto_runs_orca_and_pyrvo_is_refused(paper, monkeypatch):
    plant = paper.with_options(duration=1.0).to_plant()
    assert engine_batch.unsupported(plant, fm.get_supervisor("orca+filter")) is None
    with monkeypatch.context() as m:
        m.setattr(sim, "detect_events", None)  # the numpy loop would call it
        simulate_batch(plant, "orca", backend="auto")
    pyrvo = ORCA(ORCAParams(solver="pyrvo"))
    for sup, name in [(pyrvo, "orca"), (SafetyFilter(pyrvo), "orca+filter")]:
        why = f"backend 'numba' does not run supervisor '{name}' with solver 'pyrvo' (it runs the numpy solver)"
        with pytest.raises(BackendError, match=re.escape(why)):
            simulate_batch(plant, sup, backend="numba")
    pytest.importorskip("pyrvo")
    assert_same(simulate_batch(plant, pyrvo, backend="auto"), simulate_batch(plant, pyrvo))
