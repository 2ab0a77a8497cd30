"""Shared fixtures. Figures never open a window in tests."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

import formation as fm


@pytest.fixture(scope="session")
def paper() -> fm.Scenario:
    """The built-in paper scenario."""
    return fm.load_scenario("paper")


@pytest.fixture(scope="session")
def paper_runs(paper: fm.Scenario) -> dict[str, fm.Result]:
    """The paper scenario under every registered supervisor (simulated once per session)."""
    return {name: fm.simulate(paper, name) for name in fm.supervisor_names()}
