"""``executor="dask"``: a LocalCluster on loopback, an existing cluster, a worker killed mid-sweep."""

from __future__ import annotations

import dataclasses
import os
import signal

import pandas as pd
import pytest

import formation as fm
from formation.sweep import SweepSpec, run_sweep

distributed = pytest.importorskip("distributed")

BASE = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains()).with_options(duration=6.0, dt=0.05)
SPEC = SweepSpec(BASE, trials=16, seed=5, supervisors=("vr-only", "proposed"), chunk=2)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> pd.DataFrame:
    return run_sweep(SPEC, tmp_path_factory.mktemp("inprocess"))


def test_local_cluster_gives_the_inprocess_rows(tmp_path, reference):
    df = run_sweep(SPEC, tmp_path, executor="dask", workers=2)
    pd.testing.assert_frame_equal(df, reference)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "results.parquet"), reference)


def test_worker_killed_mid_sweep_loses_nothing(tmp_path, reference):
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:  # closed before run_sweep opens its own
            pids = sorted(client.run(os.getpid).values())
        killed: list[int] = []

        def kill_one(done: int, total: int) -> None:
            if done > 0 and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        df = run_sweep(SPEC, tmp_path, executor="dask", scheduler=cluster.scheduler_address, progress=kill_one)
    assert killed, "no worker was killed"
    pd.testing.assert_frame_equal(df, reference)
    assert not df.duplicated(["supervisor", "trial"]).any()
    assert len(list((tmp_path / "chunks").glob("*.parquet"))) == SPEC.chunks * len(SPEC.supervisors)
