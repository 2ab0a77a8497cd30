"""The process around a command: closed or unwritable standard streams, a sweep worker killed from outside.

Each case runs ``python -m formation`` in a shell (the redirections are the
user's: ``>&-``, ``> /dev/full``, ``2>/dev/full``) and checks the exit code of
docs/errors.md and that stderr holds at most one ``formation: `` line.
"""

from __future__ import annotations

import multiprocessing
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from formation.sweep import load_sweep_spec, run_sweep

pytestmark = pytest.mark.skipif(not os.path.exists("/dev/full") or sys.platform != "linux",
                                reason="needs a shell, /dev/full and fork (Linux)")

RUN_FILES = {".formation.json", "events.csv", "run.json", "scenario.toml", "summary.json", "trajectory.csv"}

SPEC = """scenario = "paper"
trials = 4
seed = 3
supervisors = ["vr-only"]
chunk = 1
duration = 2.0
dt = 0.05
"""


def shell(args: list[str], redirect: str, cwd: Path | None = None,
          env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m formation ARGS REDIRECT`` in bash (``env``: added to the environment); its exit code."""
    cmd = " ".join(shlex.quote(a) for a in [sys.executable, "-m", "formation", *args])
    return subprocess.run(["bash", "-c", f"{cmd} {redirect}"], capture_output=True, text=True, timeout=300,
                          cwd=cwd, env={**os.environ, **(env or {})})


def commands(tmp_path: Path) -> dict[str, list[str]]:
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    return {
        "check": ["check", "paper"],
        "scenarios": ["scenarios"],
        "run": ["run", "paper", "--duration", "1", "--no-figures", "--out", str(tmp_path / "run")],
        "sweep": ["sweep", str(spec), "--no-progress", "--out", str(tmp_path / "sweep")],
    }


@pytest.mark.parametrize("command", ["check", "scenarios", "run", "sweep"])
def test_closed_stdout_is_exit_141_without_a_message(tmp_path, command):
    """`formation CMD >&-`: the command does its work; its output goes nowhere, as into a closed pipe (141)."""
    args = commands(tmp_path)[command]
    r = shell(args, ">&-")
    assert (r.returncode, r.stderr) == (141, "")
    if command == "run":
        assert {p.name for p in (tmp_path / "run").iterdir()} == RUN_FILES  # the folder is complete
    if command == "sweep":
        assert (tmp_path / "sweep" / "results.parquet").is_file()


def test_closed_stdout_and_stderr_is_exit_141(tmp_path):
    r = shell(commands(tmp_path)["run"], ">&- 2>&-")
    assert (r.returncode, r.stdout, r.stderr) == (141, "", "")
    assert {p.name for p in (tmp_path / "run").iterdir()} == RUN_FILES


@pytest.mark.parametrize("command", ["check", "run"])
def test_full_stdout_is_one_line_exit_2(tmp_path, command):
    """`formation CMD > /dev/full`: not an internal error; the work is done, the line says what was lost."""
    r = shell(commands(tmp_path)[command], "> /dev/full")
    assert (r.returncode, r.stderr) == (2, "formation: stdout: cannot write (No space left on device)\n")
    if command == "run":
        assert {p.name for p in (tmp_path / "run").iterdir()} == RUN_FILES


@pytest.mark.parametrize("redirect", ["> /dev/full", "| head -c0; exit ${PIPESTATUS[0]}"])
def test_stdout_written_as_bytes_is_guarded_too(tmp_path, redirect):
    """An ASCII stdout (PYTHONIOENCODING=ascii): click writes UTF-8 bytes to its buffer; the same one line, exit."""
    r = shell(["check", "paper"], redirect, env={"PYTHONIOENCODING": "ascii"})
    if redirect.startswith(">"):
        assert (r.returncode, r.stderr) == (2, "formation: stdout: cannot write (No space left on device)\n")
    else:
        assert (r.returncode, r.stderr) == (141, "")


@pytest.mark.parametrize("redirect", ["2>/dev/full", ">&- 2>/dev/full", "> /dev/full 2>/dev/full"])
def test_bad_input_is_exit_2_when_stderr_cannot_be_written(tmp_path, redirect):
    """The message cannot be shown, but the exit code still says: bad input."""
    r = shell(["run", "nope.toml", "--out", str(tmp_path / "o")], redirect)
    assert (r.returncode, r.stdout, r.stderr) == (2, "", "")
    assert not (tmp_path / "o").exists()


def test_warning_on_a_full_stderr_does_not_change_the_outcome(tmp_path):
    """`formation plot` of a run whose scenario.toml is damaged warns; a full stderr leaves it a success."""
    out = tmp_path / "run"
    assert shell(commands(tmp_path)["run"], "").returncode == 0
    (out / "scenario.toml").write_text("junk = = 1\n")
    r = shell(["plot", str(out)], "2>/dev/full")
    assert (r.returncode, r.stdout) == (0, f"{out / 'trajectories.png'}\n{out / 'distances.png'}\n")


# -- a sweep worker killed from outside ---------------------------------------------------------------------

#: ``formation ARGS`` whose worker kills itself (SIGKILL, as the out-of-memory killer does) on chunk 2.
KILLING_WORKER = """
import multiprocessing, os, signal, sys
multiprocessing.set_start_method("fork", force=True)  # the patch below reaches the workers
import formation.sweep.processes as processes
from formation.cli import main

real = processes.run_chunk

def run_chunk(task):
    if task.path.endswith("vr-only-00002.parquet"):
        os.kill(os.getpid(), signal.SIGKILL)
    return real(task)

processes.run_chunk = run_chunk
main(sys.argv[1:])
"""


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_killed_sweep_worker_is_exit_3_and_resume_finishes(tmp_path):
    """A worker killed mid-chunk: exit 3, one line naming the signal, the chunk and --resume; resume = a clean run."""
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "o"
    args = ["sweep", str(spec), "--out", str(out), "--no-progress", "--executor", "processes", "--workers", "2"]
    r = subprocess.run([sys.executable, "-c", KILLING_WORKER, *args], capture_output=True, text=True, timeout=300)
    chunk = out / "chunks" / "vr-only-00002.parquet"
    assert r.returncode == 3, r.stderr
    assert r.stderr == (
        f"formation: a worker process ended (killed by signal SIGKILL) while running chunk {chunk}; "
        "the finished chunks are kept: run the same command with --resume to go on\n"
    )
    assert not chunk.exists() and not (out / "results.parquet").exists()
    done = subprocess.run([sys.executable, "-m", "formation", *args, "--resume"], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    clean = run_sweep(load_sweep_spec(spec), tmp_path / "clean")
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), clean)


#: ``formation ARGS`` whose worker, once it has sent the result of chunk 1, is killed (SIGKILL) while idle; the
#: main process takes the result only once the worker is gone, so the next chunk is sent to a dead worker.
DYING_BETWEEN_CHUNKS = """
import multiprocessing, os, signal, sys
multiprocessing.set_start_method("fork", force=True)  # the patches below reach the workers
import formation.sweep.processes as processes
from formation.cli import main

real_work, real_receive = processes._work, processes._Worker.receive

class Dying:
    def __init__(self, conn):
        self.conn = conn
    def recv(self):
        return self.conn.recv()
    def send(self, message):
        self.conn.send(message)
        os.kill(os.getpid(), signal.SIGKILL)

def work(conn, main):
    real_work(Dying(conn), main)

def receive(self):
    result = real_receive(self)
    self.process.join()
    return result

processes._work, processes._Worker.receive = work, receive
main(sys.argv[1:])
"""


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_worker_dead_between_chunks_is_exit_3(tmp_path):
    """A worker gone when the next chunk is sent to it: the one line and exit 3 of a worker that died (not 141)."""
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "o"
    args = ["sweep", str(spec), "--out", str(out), "--no-progress", "--executor", "processes", "--workers", "1"]
    r = subprocess.run([sys.executable, "-c", DYING_BETWEEN_CHUNKS, *args], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 3, r.stderr
    assert r.stderr == (
        f"formation: a worker process ended (killed by signal SIGKILL) while running chunk "
        f"{out / 'chunks' / 'vr-only-00001.parquet'}; "
        "the finished chunks are kept: run the same command with --resume to go on\n"
    )
    assert (out / "chunks" / "vr-only-00000.parquet").is_file()


def test_broken_pipe_that_is_not_stdout_is_an_internal_error(monkeypatch, capsys):
    """EPIPE of another pipe (a worker's, a socket) is not a closed stdout: one line, exit 1, never a silent 141."""
    import errno

    import formation.cli as cli
    import formation.cli_check as cli_check

    def broken(name):
        raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(cli_check, "load_scenario", broken)
    monkeypatch.setattr(sys, "stderr", sys.stderr)  # restored after, whatever the command does with it
    with pytest.raises(SystemExit) as exc:
        cli.main(["check", "paper"])
    out, err = capsys.readouterr()
    assert (exc.value.code, out) == (1, "")
    assert err == ("formation: internal error: BrokenPipeError: [Errno 32] Broken pipe "
                   "(FORMATION_DEBUG=1 shows the traceback)\n")


def test_embedding_program_without_sys_stdout_succeeds(monkeypatch):
    """A program that set ``sys.stdout = None`` and calls main(): the command succeeds (its output is dropped)."""
    from formation.cli import main

    monkeypatch.setattr(sys, "stdout", None)
    try:
        main(["check", "paper"])
        code = 0
    except SystemExit as exc:
        code = exc.code
    assert code == 0


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_worker_that_exits_by_itself_may_be_a_bug(tmp_path):
    """A worker that ends with an exit code of its own (not killed from outside): exit 1, says it may be a bug."""
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "o"
    args = ["sweep", str(spec), "--out", str(out), "--no-progress", "--executor", "processes", "--workers", "2"]
    script = KILLING_WORKER.replace("os.kill(os.getpid(), signal.SIGKILL)", "os._exit(7)")
    r = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    chunk = out / "chunks" / "vr-only-00002.parquet"
    assert r.stderr == (
        f"formation: a worker process ended (exit code 7) while running chunk {chunk}, which may be a bug "
        "(please report it); "
        "the finished chunks are kept: run the same command with --resume to go on\n"
    )


@pytest.mark.parametrize(("exitcode", "how", "bug"), [
    (-9, "killed by signal SIGKILL", False), (-15, "killed by signal SIGTERM", False),
    (None, "exit code unknown", False), (-11, "killed by signal SIGSEGV", True), (-200, "killed by signal 200", True),
])
def test_worker_died_error_says_how(exitcode, how, bug):
    from formation.sweep import WorkerDiedError

    err = WorkerDiedError(exitcode, "c.parquet")
    tail = ", which may be a bug (please report it)" if bug else ""
    assert str(err) == f"a worker process ended ({how}) while running chunk c.parquet{tail}"
    assert err.maybe_bug is bug
