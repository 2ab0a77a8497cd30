"""``executor="dask"``: a LocalCluster on loopback, an existing cluster, a worker killed mid-sweep."""

from __future__ import annotations

import dataclasses
import os
import signal

import pandas as pd
import pytest

import formation as fm
from _wait import wait_until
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
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},  # as executors.py: no port 8787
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


# -- reliability (issue 12) ------------------------------------------------------------------------------

TINY = """scenario = "paper"
trials = 6
seed = 3
chunk = 1
duration = 2.0
dt = 0.05
supervisors = ["vr-only"]
"""


def test_unreachable_scheduler_is_one_line_after_the_connect_timeout(tmp_path, capsys, monkeypatch):
    """E3: nothing listening: SchedulerUnreachableError after CONNECT_SECONDS, one line, exit 2, nothing left."""
    from _main import run_main
    from formation.sweep import executors

    assert executors.CONNECT_SECONDS == 10.0  # documented
    monkeypatch.setattr(executors, "CONNECT_SECONDS", 1.0)
    spec = tmp_path / "s.toml"
    spec.write_text(TINY)
    code, _, err = run_main(["sweep", str(spec), "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1",
                             "--out", str(tmp_path / "X"), "--no-progress"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("formation: --scheduler: cannot connect to tcp://127.0.0.1:1 within 1 s (")
    assert not (tmp_path / "X").exists()


def test_many_worker_sweep_prints_nothing_on_stderr(tmp_path):
    """T2, M1: Dask's logging is quiet unless --verbose: a successful many-worker sweep prints no traceback.

    Dask's default dashboard port is held meanwhile (another cluster, another sweep): no
    "Port 8787 is already in use" warning either.
    """
    import socket
    import subprocess
    import sys

    spec = tmp_path / "s.toml"
    spec.write_text(TINY)
    cmd = [sys.executable, "-m", "formation", "sweep", str(spec), "--executor", "dask", "--workers", "6",
           "--out", str(tmp_path / "o"), "--no-progress"]
    with socket.socket() as held:
        try:
            held.bind(("", 8787))
            held.listen()
        except OSError:
            pass  # already held by something else: the same situation
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert "6 rows" in done.stdout


def test_ctrl_c_of_a_dask_sweep_is_one_line(tmp_path):
    """T2: SIGINT to the whole process group (a terminal's Ctrl-C): exit 130, `formation: interrupted` only."""
    import subprocess
    import sys

    spec = tmp_path / "s.toml"
    spec.write_text(TINY.replace("trials = 6", "trials = 40").replace("duration = 2.0", "duration = 20.0"))
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "formation", "sweep", str(spec), "--executor", "dask", "--workers", "2",
           "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    wait_until(lambda: bool(list((out / "chunks").glob("*.parquet"))), "a chunk written")
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err == "formation: interrupted\n", err
