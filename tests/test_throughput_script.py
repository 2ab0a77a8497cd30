"""benchmarks/throughput.py: its formations, its grid, its pyrvo loop, and one tiny run of the script."""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).parents[1]
SCRIPT = ROOT / "benchmarks" / "throughput.py"


@pytest.fixture(scope="module")
def tp():
    spec = importlib.util.spec_from_file_location("throughput", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("N", [3, 5, 10, 50, 100])
def test_formations(tp, N):
    """N robots, places at least 2(D + d) apart, random starts without overlap, the same starts for one seed."""
    sc, radius = tp.formation_scenario(N)
    assert len(sc.names) == N
    places = np.array([(0.0, 0.0)] + [f.offset for f in sc.followers])
    gaps = np.hypot(*(places[:, None] - places[None]).transpose(2, 0, 1))
    assert gaps[~np.eye(N, dtype=bool)].min() >= sc.robot.safety
    plant = tp.make_plant(2, 7, 1, N)
    assert (plant.B, plant.N, plant.steps) == (2, N, 7)
    np.testing.assert_array_equal(plant.q0, tp.make_plant(2, 7, 1, N).q0)
    start = np.hypot(*(plant.q0[:, 1:, :2] - plant.q0[:, :1, :2]).transpose(2, 0, 1))
    assert radius[0] <= start.min() and start.max() <= radius[1]


def test_default_grid(tp):
    """N = 3 at three batch sizes with the 2-thread and 2-process rows; cbf and orca at N = 3 only."""
    args = argparse.Namespace(supervisors=None, robots=[3, 10, 50, 100], batches=None, steps=None, quick=False,
                              backend=["numpy", "numba"], against=None, workers=2)
    grid = tp.cells(args)
    prop = [(c.N, c.B, c.workers, c.threads, c.steps) for c in grid if c.supervisor == "proposed+filter"]
    thr = tp.numba_threads() > 1  # one process, numba on all its threads
    assert prop == [
        (3, 1, 1, 1, 3000), (3, 100, 1, 1, 3000), (3, 10_000, 1, 1, 200), *[(3, 10_000, 1, None, 200)] * thr,
        (3, 10_000, 2, 1, 200), (10, 1, 1, 1, 3000), (10, 100, 1, 1, 300), *[(10, 100, 1, None, 300)] * thr,
        (10, 100, 2, 1, 300), (50, 1, 1, 1, 300), (100, 1, 1, 1, 100),
    ]
    assert {c.N for c in grid if c.supervisor == "cbf"} == {3}
    args.supervisors, args.batches, args.quick = ["cbf"], [1], True
    assert [(c.N, c.steps) for c in tp.cells(args)] == [(3, 300), (10, 300), (50, 30), (100, 10)]


def test_pyrvo_loop_drives_agents_to_their_places(tp):
    pytest.importorskip("pyrvo")
    plant = tp.make_plant(1, 200, 0, 10)
    r = tp.pyrvo_run(plant, tau=2.0, max_speed=5.0)
    assert r["neighbor_dist"] == 2 * 4.0 + 2 * 5.0 * 2.0
    assert 0 < r["do_step"] < r["wall"]
    assert r["gap1"] < r["gap0"] - 5.0  # 2 s at up to 5 m/s


def test_script_runs_both_backends_and_pyrvo():
    pytest.importorskip("numba")
    pytest.importorskip("pyrvo")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run(
        [sys.executable, str(SCRIPT), "--supervisors", "proposed+filter", "proposed+backup", "proposed+filter+backup",
         "--robots", "3", "10",
         "--batches", "1", "--steps", "3", "--workers", "1", "--pyrvo-robots", "10", "--pyrvo-steps", "3"],
        capture_output=True, text=True, timeout=600, env=env,
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["supervisor", "N", "B", "cores", "steps", "numpy", "numba", "numba/numpy"]
    rows = [line.split() for line in lines[1:7]]
    sups = ("proposed+filter", "proposed+backup", "proposed+filter+backup")
    want = [[sup, N, "1", "1", "3"] for sup in sups for N in ("3", "10")]
    assert [row[:5] for row in rows] == want
    for row in rows[:4]:  # numba/numpy of the printed rates (3 digits) and ratio (2 decimals)
        assert float(row[7]) == pytest.approx(float(row[6]) / float(row[5]), rel=0.03)
    assert [row[6:] for row in rows[4:]] == [["-", "-"], ["-", "-"]]  # a wrapper around a wrapper: numpy only
    text = r.stdout
    assert "N = 10, one scenario (seed 0), 3 steps" in text
    for name in ("proposed+filter, numba, B = 1", "less its 1-step run", "pyrvo: Python loop + do_step",
                 "pyrvo: do_step alone"):
        assert name in text
    assert "neighbour distance 28 m, max neighbours 9" in text
