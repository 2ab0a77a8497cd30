"""``backend`` of ``simulate_batch`` and ``[sim] backend`` where numba is absent (or pretended to be)."""

from __future__ import annotations

import pytest

import formation as fm
from formation import engine
from formation.io.toml import scenario_to_toml
from formation.sim import BackendError, simulate_batch


@pytest.fixture
def no_numba(monkeypatch):
    monkeypatch.setattr(engine, "available", lambda: False)


def test_auto_falls_back_to_numpy_without_numba(paper, no_numba, monkeypatch):
    import formation.engine.batch as batch

    monkeypatch.setattr(batch, "run", None)  # the compiled engine must not be called
    plant = paper.with_options(duration=2.0).to_plant()
    got = simulate_batch(plant, "proposed", backend="auto")
    ref = simulate_batch(plant, "proposed")
    assert got.events.t == ref.events.t and (got.tally.min_distance == ref.tally.min_distance).all()


def test_numba_without_numba_says_how_to_install(paper, no_numba):
    msg = r"^backend 'numba': numba is not installed \(pip install 'formation-control\[fast\]'\)"
    with pytest.raises(BackendError, match=msg):
        simulate_batch(paper.to_plant(), "proposed", backend="numba")


def test_unknown_backend(paper):
    with pytest.raises(BackendError, match="backend: expected one of numpy, numba, auto, got 'jax'"):
        simulate_batch(paper.to_plant(), "proposed", backend="jax")
    with pytest.raises(fm.ScenarioError, match="sim: backend must be 'numpy', 'numba' or 'auto', got 'jax'"):
        paper.with_options(backend="jax")


def test_backend_changes_no_value_that_is_written_or_hashed(paper):
    """Not in ``scenario.toml``, nor in ``repr`` (sweep fingerprints); still a value of the scenario."""
    fast = paper.with_options(backend="numba")
    assert fast.sim.backend == "numba" and fast.sim != paper.sim
    assert scenario_to_toml(fast) == scenario_to_toml(paper)
    assert repr(fast) == repr(paper)
