"""The numba engine runs ``cbf`` (engine/_cbf.py) to the numpy engine's last bit.

Each test runs a plant through both engines and compares everything
(:func:`test_engine.assert_same`). The numpy run is watched
(``qp._active_set`` wrapped) to check that the QPs were solved, and with the
box rows where the test means them to be (``M`` certificate rows, ``M + 2V``
with the box).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

pytest.importorskip("numba")

import formation as fm
import formation.comparators.qp as qp_mod
import formation.comparators.variants as variants
from formation.comparators.cbf import CBF, CBFParams
from formation.engine.batch import CBF_MAX_ROBOTS, unsupported
from formation.safety import FilterParams, SafetyFilter
from formation.sampling import random_starts
from formation.sim import BackendError, BatchResult, simulate_batch
from test_engine import assert_same, lattice
from test_engine import both as both_engines

#: The tuned setting of the built-in sweep paper-10k-tuned-comparators.
TUNED = CBFParams(margin=0.5, big_speed=100.0, priority="ordered")


def both(plant: fm.Plant, sup: object) -> tuple[BatchResult, set[int]]:
    """Both engines' results, asserted equal; the numpy result and the row counts of the QPs it solved."""
    rows: set[int] = set()

    def wrap(real):
        def spy(w0, A, b, max_iter, tol):
            rows.add(A.shape[1])
            return real(w0, A, b, max_iter, tol)

        return spy

    a, _ = both_engines(plant, sup, spies=[(qp_mod, "_active_set", wrap)])
    return a, rows


@pytest.fixture
def starts(paper):
    """Eight random starts of the paper scenario, 15 s."""
    return random_starts(paper.with_options(duration=15.0), 8, np.random.default_rng(1))


@pytest.mark.parametrize("params", [CBFParams(), TUNED], ids=["default", "tuned"])
def test_random_starts(starts, params):
    _, rows = both(starts, CBF(params))
    if params.priority == "ordered":
        assert {1, 2} <= rows  # a QP per follower: F1's (the reference) and F2's (the reference and F1)
    else:
        assert 3 in rows  # the three pairs' certificates


def test_actuator_limits(starts):
    """Finite v_max / omega_max: the box binds (QPs with the 8 box rows), the clips bind."""
    plant = dataclasses.replace(starts, v_max=np.full(starts.B, 2.0), omega_max=np.linspace(0.3, 1.0, starts.B))
    a, rows = both(plant, CBF(CBFParams(margin=0.5)))  # the joint QP
    assert rows == {3, 11}
    assert a.u is not None and np.any(np.abs(a.u[:, :, 1:, 1]) == 0.3)


@pytest.mark.parametrize(
    "params",
    [
        CBFParams(class_k="cubic", gamma=1e-5, deadlock="right-hand"),
        CBFParams(priority="ordered", deadlock="right-hand"),
    ],
    ids=["cubic-deadlock", "ordered-deadlock"],
)
def test_variants(paper, params, monkeypatch):
    """class_k = "cubic" (numpy's own power), priority = "ordered" (a QP per follower), the deadlock rule."""
    base = paper.with_options(duration=8.0, dt=0.02)
    plant = random_starts(base, 6, np.random.default_rng(4), radius=(8.0, 30.0))
    plant = dataclasses.replace(plant, v_max=np.full(plant.B, 4.0))
    pushes = []
    real = variants.push_right
    monkeypatch.setattr(variants, "push_right", lambda *a, **k: pushes.append(1) or real(*a, **k))
    _, rows = both(plant, CBF(params))
    assert rows == ({2, 6} if params.priority == "ordered" else {3, 11})  # F2's QP (F1's never binds), boxed
    assert pushes  # stuck followers were pushed


def test_ten_robot_lattice(tmp_path):
    """N = 10 (45 pairs, 81 rows with the box) from random starts."""
    sc = lattice(tmp_path, 9).with_options(duration=5.0, dt=0.02)
    plant = random_starts(sc, 3, np.random.default_rng(2), radius=(10.0, 45.0))
    plant = dataclasses.replace(plant, v_max=np.full(plant.B, 6.0))
    _, rows = both(plant, "cbf")
    assert rows == {45, 81}


def test_paper_run_and_filter(paper):
    """The paper run, and cbf inside the one-step safety filter (a margin wider than cbf's: the filter acts)."""
    both(paper.to_plant(), "cbf")
    plant = random_starts(paper.with_options(duration=8.0, dt=0.02), 6, np.random.default_rng(1))
    a, _ = both(plant, SafetyFilter("cbf", FilterParams(margin=4.0)))
    assert a.tally.intervention_episodes.sum() > 0


def test_unsupported(paper, tmp_path):
    """solver = "qpsolvers" and more than CBF_MAX_ROBOTS robots are refused, and auto runs them on numpy."""
    plant = paper.with_options(duration=0.5).to_plant()
    slow = CBF(CBFParams(solver="qpsolvers", qp_solver="clarabel"))
    why = "supervisor 'cbf' with solver 'qpsolvers' (it runs solver 'batched')"
    assert unsupported(plant, slow) == why
    assert unsupported(plant, SafetyFilter(slow)) == why.replace("'cbf'", "'cbf+filter'")
    assert unsupported(plant, CBF()) is None and unsupported(plant, SafetyFilter("cbf")) is None
    with pytest.raises(BackendError, match=re.escape(f"backend 'numba' does not run {why};")):
        simulate_batch(plant, slow, backend="numba")
    pytest.importorskip("qpsolvers")
    assert_same(simulate_batch(plant, slow, backend="auto"), simulate_batch(plant, slow))
    big = lattice(tmp_path, CBF_MAX_ROBOTS).to_plant()
    assert unsupported(big, CBF()) == (f"supervisor 'cbf' with {CBF_MAX_ROBOTS + 1} robots (it runs up to "
                                       f"{CBF_MAX_ROBOTS}: larger QPs reach OpenBLAS's threaded solver)")
    assert unsupported(big, CBF(CBFParams(priority="ordered"))) is None
