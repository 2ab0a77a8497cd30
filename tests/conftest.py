"""Shared fixtures. Figures never open a window in tests."""

import os
import signal

os.environ.setdefault("MPLBACKEND", "Agg")
# A shell without job control starts background commands with SIGINT ignored, and
# children inherit that: the Ctrl-C tests would see no KeyboardInterrupt. Python's
# own handler again here (its subprocesses then start with the default action).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import math

import pytest

import formation as fm


@pytest.hookimpl(optionalhook=True)  # pytest-xdist's hook; harmless without it
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``pytest -n auto`` (``make test``): one process per core this process may use.

    The cores it may run on, fewer if a cgroup CPU quota (a container's
    ``--cpus``) allows less: a container shows the host's cores, and a
    process per host core would compile the numba kernels in each.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:
            quota, period = f.read().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, math.ceil(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, cores)


@pytest.fixture(scope="session")
def paper() -> fm.Scenario:
    """The built-in paper scenario."""
    return fm.load_scenario("paper")


@pytest.fixture(scope="session")
def paper_runs(paper: fm.Scenario) -> dict[str, fm.Result]:
    """The paper scenario under every registered supervisor (simulated once per session)."""
    return {name: fm.simulate(paper, name) for name in fm.supervisor_names()}
