"""Shared fixtures. Figures never open a window in tests."""

import os
import signal

os.environ.setdefault("MPLBACKEND", "Agg")
# A shell without job control starts background commands with SIGINT ignored, and
# children inherit that: the Ctrl-C tests would see no KeyboardInterrupt. Python's
# own handler again here (its subprocesses then start with the default action).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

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
