"""Issue 4 (hardening): atomic output, interrupts, non-finite numerics, angles, long runs, determinism."""

from __future__ import annotations

import ast
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
import formation.io as fio
import formation.io.atomic as fio_atomic
import formation.io.events_csv as fio_events_csv
from _wait import default_signals, read_line, wait_until
from formation.cli import main
from formation.kinematics import side_of_line, wrap_angle
from formation.sim import simulate_batch
from formation.supervisor import base
from formation.supervisor.vr_only import VROnly

ROOT = Path(__file__).parents[1]
SRC = ROOT / "src" / "formation"
OUTPUT_FILES = ("trajectory.csv", "events.csv", "summary.json", "scenario.toml")


def cli_proc(
    *args: str, cwd: Path | None = None, env: dict | None = None, script: str | None = None
) -> subprocess.Popen:
    """``python -m formation ARGS`` (or ``python -c SCRIPT ARGS``) whose SIGINT and SIGTERM arrive
    (:func:`_wait.default_signals`)."""
    return subprocess.Popen(
        [sys.executable, *(["-c", script] if script else ["-m", "formation"]), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
        env={**os.environ, **(env or {})},
        preexec_fn=default_signals,
    )


def snapshot(folder: Path) -> dict[str, bytes]:
    """The files of ``folder`` but its marker (a new random id per write)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != fio.MARKER}


def hidden(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """``formation ARGS`` in-process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    try:
        main(list(args))
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def signal_self_and_wait(sig: int) -> None:
    """Send ``sig`` to this process; return once the handler installed now has run (or raised).

    The handler runs at the next check of the interpreter, not inside ``os.kill``:
    the poll is what lets it run, and its deadline is what fails a handler that never runs.
    """
    handled: list[int] = []
    inner = signal.getsignal(sig)
    assert callable(inner), inner

    def recording(signum, frame):
        handled.append(signum)
        inner(signum, frame)

    signal.signal(sig, recording)
    try:
        os.kill(os.getpid(), sig)
        wait_until(lambda: bool(handled), f"the handler of signal {sig} to run", timeout=60)
    finally:
        signal.signal(sig, inner)


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


# -- atomic output folder ----------------------------------------------------------


def fill_with(text: str):
    def fill(tmp: Path) -> None:
        (tmp / "a.txt").write_text(text)

    return fill


def test_atomic_folder_replaces_only_when_fill_succeeds(tmp_path):
    out = tmp_path / "run"
    fio.atomic_folder(out, fill_with("one"))
    assert (out / "a.txt").read_text() == "one"

    def broken(tmp: Path) -> None:
        (tmp / "a.txt").write_text("half")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        fio.atomic_folder(out, broken)
    assert (out / "a.txt").read_text() == "one"
    assert hidden(tmp_path) == []

    def interrupted(tmp: Path) -> None:
        (tmp / "a.txt").write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fio.atomic_folder(out, interrupted)
    assert (out / "a.txt").read_text() == "one" and hidden(tmp_path) == []

    fio.atomic_folder(out, fill_with("two"))
    assert snapshot(out) == {"a.txt": b"two"} and hidden(tmp_path) == []


def test_atomic_folder_without_exchange_falls_back_and_rolls_back(tmp_path, monkeypatch):
    out = tmp_path / "run"
    fio.atomic_folder(out, fill_with("one"))
    monkeypatch.setattr(fio_atomic, "_exchange", lambda a, b: False)
    fio.atomic_folder(out, fill_with("two"))
    assert (out / "a.txt").read_text() == "two" and hidden(tmp_path) == []

    real_rename = os.rename

    def failing_rename(src, dst):
        if ".tmp-" in str(src):  # the move of the new folder into place
            raise OSError(28, "No space left on device")
        real_rename(src, dst)

    monkeypatch.setattr(fio_atomic.os, "rename", failing_rename)
    with pytest.raises(fio.OutputError, match="cannot write output folder"):
        fio.atomic_folder(out, fill_with("three"))
    assert (out / "a.txt").read_text() == "two"  # the previous folder was put back
    assert [n for n in hidden(tmp_path) if ".tmp-" in n] == []


def test_signals_are_held_during_the_swap(tmp_path, monkeypatch):
    steps = []
    with pytest.raises(KeyboardInterrupt):
        with fio_atomic._signals_deferred():
            signal_self_and_wait(signal.SIGINT)
            steps.append("swap finished")
    assert steps == ["swap finished"]

    out = tmp_path / "run"
    fio.atomic_folder(out, fill_with("one"))
    real = fio_atomic._exchange

    def ctrl_c_mid_swap(a, b):
        signal_self_and_wait(signal.SIGINT)
        return real(a, b)

    monkeypatch.setattr(fio_atomic, "_exchange", ctrl_c_mid_swap)
    with pytest.raises(KeyboardInterrupt):
        fio.atomic_folder(out, fill_with("two"))
    assert snapshot(out) == {"a.txt": b"two"}  # the swap completed; the old copy is gone
    assert hidden(tmp_path) == []


def test_atomic_folder_refuses_unrelated_folders(tmp_path, monkeypatch):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("precious")
    with pytest.raises(fio.OutputError, match="is not the output folder of a run"):
        fio.atomic_folder(mine, fill_with("x"))
    assert (mine / "chapter1.tex").read_text() == "precious"
    empty = tmp_path / "empty"
    empty.mkdir()
    fio.atomic_folder(empty, fill_with("x"))  # an empty folder may go
    monkeypatch.chdir(mine)
    with pytest.raises(fio.OutputError, match="is the current folder"):
        fio.atomic_folder(".", fill_with("x"))
    with pytest.raises(fio.OutputError, match="is the current folder or one of its parents"):
        fio.atomic_folder("..", fill_with("x"))
    with pytest.raises(fio.OutputError, match="root folder"):
        fio.atomic_folder("/", fill_with("x"))
    (tmp_path / "file").write_text("x")
    with pytest.raises(fio.OutputError, match="exists and is not a folder"):
        fio.atomic_folder(tmp_path / "file", fill_with("x"))
    assert (mine / "chapter1.tex").read_text() == "precious"


def test_stale_staging_folders_are_removed_by_the_next_run(tmp_path):
    """I6: leftovers are recognised by the staging marker inside them, never by their name."""
    out = tmp_path / "run"
    fio.atomic_folder(out, fill_with("one"))
    gone = dead_pid()
    old = time.time() - 3600
    stale = [tmp_path / f".run.tmp-{gone}-abcdefgh", tmp_path / f".run.old-{gone}-ijklmnop", tmp_path / ".any-name"]
    keep = {
        tmp_path / f".run.tmp-{os.getppid()}-qrstuvwx": os.getppid(),  # a live process: maybe still writing
        tmp_path / f".run.tmp-{gone}-fresh123": gone,  # changed after this run started
        tmp_path / f".other.tmp-{gone}-abcdefgh": gone,  # another output folder's (target "other")
        tmp_path / ".run.tmp-nopid": None,  # no marker
        tmp_path / f".run.tmp-{gone}-mine": None,  # a user's folder that looks like a leftover: no marker
    }
    for p in stale:
        p.mkdir()
        fio.write_marker(p, "staging", pid=gone, target="run")
    for p, pid in keep.items():
        p.mkdir()
        if pid is not None:
            fio.write_marker(p, "staging", pid=pid, target=p.name.split(".")[1])
    for p in [*stale, *keep]:
        (p / "trajectory.csv").write_text("partial")
        os.utime(p, (old, old))
    future = time.time() + 3600
    os.utime(tmp_path / f".run.tmp-{gone}-fresh123", (future, future))
    fio.atomic_folder(out, fill_with("two"))
    assert all(not p.exists() for p in stale)
    assert all(p.exists() for p in keep)
    assert (out / "a.txt").read_text() == "two"


def test_killed_while_writing_leaves_previous_folder_and_next_run_cleans(tmp_path):
    out = tmp_path / "run"
    fio.atomic_folder(out, fill_with("previous"))
    child = textwrap.dedent(
        """
        import signal, sys
        from pathlib import Path
        from formation.io import atomic_folder

        def fill(tmp):
            (tmp / "a.txt").write_text("half-written")
            print("filling", flush=True)
            while True:
                signal.pause()  # until the test's signal ends this run (the test kills it if that fails)

        atomic_folder(Path(sys.argv[1]), fill)
        """
    )
    for sig in (signal.SIGINT, signal.SIGKILL):
        p = subprocess.Popen(
            [sys.executable, "-c", child, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=default_signals,
        )
        try:
            assert read_line(p.stdout, "the child to say it is filling the folder") == "filling\n"
            p.send_signal(sig)
            p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        assert p.returncode != 0
        assert snapshot(out) == {"a.txt": b"previous"}
        left = [n for n in hidden(tmp_path) if n.startswith(".run.tmp-")]
        if sig == signal.SIGINT:
            assert left == []  # cleaned up on the way out
        else:
            assert left == [f".run.tmp-{p.pid}-" + left[0].rsplit("-", 1)[1]]  # documented leftover
    leftover = (tmp_path / left[0]).stat().st_mtime
    # the next run removes only leftovers last changed before it started: wait for the clock, not a guess
    wait_until(lambda: time.time() > leftover, "the clock to pass the leftover's last change", timeout=60)
    fio.atomic_folder(out, fill_with("next"))
    assert snapshot(out) == {"a.txt": b"next"}
    assert hidden(tmp_path) == []


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("interrupt") / "DIR"
    p = cli_proc("run", "paper", "--duration", "1", "--no-figures", "--out", str(out))
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    return out


#: ``formation ARGS`` (``formation.cli.main``, as ``python -m formation``) that says ``simulating`` on stderr once
#: the numpy engine has made its first steps (``Proposed.step``): past the imports, the signal handlers and any
#: module still to import, so the signal finds it in the time loop. (Sent as the run began, a signal was seen
#: lost 1 time in about 10 on a loaded machine: its handler ran inside the import of the engine's modules, while
#: Python compiled one of them, as it does for every import under ``PYTHONDONTWRITEBYTECODE``; the exception
#: did not come out of the import and the run went on to its end.)
SAYS_WHEN_SIMULATING = """
import signal
import sys
from formation.supervisor.proposed import Proposed
import formation.cli as cli

real = Proposed.step
steps = []

def step(self, *args, **kwargs):
    steps.append(1)
    if len(steps) == 3:
        handlers = [getattr(h, "__name__", str(h)) for h in map(signal.getsignal, (signal.SIGINT, signal.SIGTERM))]
        blocked = sorted(s.name for s in signal.pthread_sigmask(signal.SIG_BLOCK, []))
        print("simulating", *handlers, "blocked:", *blocked, file=sys.stderr, flush=True)
    return real(self, *args, **kwargs)

Proposed.step = step
cli.main(sys.argv[1:])
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL, signal.SIGTERM], ids=["SIGINT", "SIGKILL", "SIGTERM"])
def test_interrupted_cli_run_leaves_previous_output(finished_run, sig):
    """The signal is sent once the run says it is simulating (never after a guessed delay: under load the
    imports alone can take seconds); the 400 s run on the numpy engine takes far longer than the signal to
    arrive (the compiled engine, its kernels cached, would end it within a second: its signals are
    tests/test_engine_edges.py's)."""
    before = snapshot(finished_run)
    p = cli_proc("run", "paper", "--duration", "400", "--backend", "numpy", "--out", str(finished_run),
                 script=SAYS_WHEN_SIMULATING)
    try:
        # where the signal lands: the run's own handlers in place, neither signal blocked
        said = read_line(p.stderr, "the run to say it is simulating")
        assert said == "simulating _raise_interrupted _raise_interrupted blocked:\n"
        t0 = time.monotonic()
        p.send_signal(sig)
        _, err = p.communicate(timeout=300)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    if sig == signal.SIGINT:
        assert (p.returncode, err, took < 60) == (130, "formation: interrupted\n", True), took
    elif sig == signal.SIGTERM:
        assert (p.returncode, err) == (143, "formation: terminated\n")
    else:
        assert p.returncode == -signal.SIGKILL
    assert snapshot(finished_run) == before
    assert hidden(finished_run.parent) == []


# -- CLI output and input errors, in-process --------------------------------------


def test_unreadable_file_is_exit_2(tmp_path, capsys, monkeypatch):
    import formation.scenario_files as scenario_files

    f = tmp_path / "locked.toml"
    f.write_text((SRC / "scenarios" / "paper.toml").read_text())
    real_open = os.open

    def deny(path, *args, **kwargs):
        if Path(path) == f:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(scenario_files.os, "open", deny)
    code, _, err = run_main(capsys, "check", str(f))
    assert code == 2 and err == f"formation: {f}: cannot read file (Permission denied)\n"


def test_unreadable_file_chmod_000(tmp_path):
    f = tmp_path / "locked.toml"
    f.write_text("name = 'x'\n")
    f.chmod(0)
    try:
        if os.access(f, os.R_OK):
            pytest.skip("running as root: chmod 000 does not stop reading (see the monkeypatched test)")
        r = subprocess.run([sys.executable, "-m", "formation", "check", str(f)], capture_output=True, text=True)
        assert r.returncode == 2 and r.stderr == f"formation: {f}: cannot read file (Permission denied)\n"
    finally:
        f.chmod(0o644)


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda d: d / "file", "exists and is not a folder"),
        (lambda d: d / "file" / "sub", "cannot create output folder (Not a directory"),
        (lambda d: d / "mine", "exists and is not the output folder of a run"),
        (lambda d: Path("/"), "is the root folder"),
    ],
    ids=["out-is-a-file", "parent-is-a-file", "unrelated-folder", "root"],
)
def test_bad_output_folder_is_exit_2_before_simulating(tmp_path, capsys, make, fragment):
    (tmp_path / "file").write_text("x")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    out = make(tmp_path)
    t0 = time.perf_counter()
    code, _, err = run_main(capsys, "run", "paper", "--no-figures", "--out", str(out))
    assert code == 2 and err.startswith("formation: ") and err.count("\n") == 1 and fragment in err, err
    assert time.perf_counter() - t0 < 2.0  # refused before a 40 s simulation
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"
    assert hidden(tmp_path) == []


def test_output_parent_without_write_permission_is_exit_2(tmp_path, capsys, monkeypatch):
    """chmod cannot stop root, so the permission check itself is stubbed."""
    monkeypatch.setattr(fio_atomic.os, "access", lambda path, mode: False)
    out = tmp_path / "o"
    code, _, err = run_main(capsys, "run", "paper", "--no-figures", "--out", str(out))
    assert (code, err) == (2, f"formation: {out}: cannot create output folder (Permission denied: {tmp_path})\n")
    assert list(tmp_path.iterdir()) == []


def test_output_not_writable_while_writing_is_exit_2(tmp_path, capsys, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fio_events_csv, "write_events", full)
    out = tmp_path / "o"
    code, _, err = run_main(capsys, "run", "paper", "--duration", "0.1", "--no-figures", "--out", str(out))
    assert (code, err) == (2, f"formation: {out}: cannot write output folder (No space left on device)\n")
    assert not out.exists() and hidden(tmp_path) == []


# -- numerics ----------------------------------------------------------------------


@pytest.fixture
def nan_supervisors():
    """Two test-only supervisors: F1's input turns NaN at t >= 1 s / huge (the pose overflows) at t >= 2 s."""

    class NaNInput(VROnly):
        def step(self, t, q, state, plant):
            u, st = super().step(t, q, state, plant)
            if t >= 1.0:
                u = u.copy()
                u[:, 1, 0] = np.nan
            return u, st

    class HugeInput(VROnly):
        def step(self, t, q, state, plant):
            u, st = super().step(t, q, state, plant)
            if t >= 2.0:
                u = u.copy()
                u[:, 1] = (1.5e308, 0.0)
            return u, st

    base.register("test-nan-input")(NaNInput)
    base.register("test-huge-input")(HugeInput)
    try:
        yield
    finally:
        base._REGISTRY.pop("test-nan-input", None)
        base._REGISTRY.pop("test-huge-input", None)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # overflow on the way to inf, by design
def test_non_finite_input_stops_with_robot_time_controller(paper, nan_supervisors):
    with pytest.raises(fm.SimulationError) as err:
        fm.simulate(paper, "test-nan-input", duration=5.0)
    e = err.value
    assert (e.robot, e.t, e.mode) == ("F1", 1.0, "VR")
    assert str(e).startswith("robot F1: non-finite input (v, omega) = (nan, ")
    assert str(e).endswith(") at t = 1 s under VR tracking (mode VR)")
    sc = paper.with_options(dt=1.0, duration=10.0)
    with pytest.raises(fm.SimulationError, match=r"robot F1: non-finite state \(x, y, theta\) = \(inf, .* at t = 4 s"):
        fm.simulate(sc, "test-huge-input")
    plant = paper.with_options(duration=5.0).to_plant()
    with pytest.raises(fm.SimulationError, match=r"\(scenario 0 of the batch\)"):
        simulate_batch(plant.repeat(2), "test-nan-input")


def test_non_finite_cli_run_is_exit_1_and_writes_nothing(tmp_path, capsys, nan_supervisors):
    out = tmp_path / "o"
    code, _, err = run_main(
        capsys, "run", "paper", "--supervisor", "test-nan-input", "--duration", "5", "--out", str(out)
    )
    assert code == 1, err
    assert err.startswith(
        "formation: simulation failed: paper [supervisor test-nan-input]: robot F1: non-finite input (v, omega)"
    )
    assert err.count("\n") == 1 and "at t = 1 s under VR tracking (mode VR); nothing was written" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_test_supervisors_were_unregistered():
    """Runs after the two tests above: the fixture removed its registry entries."""
    assert not [n for n in fm.supervisor_names() if n.startswith("test-")]


@settings(max_examples=300, deadline=None)
@given(a=st.floats(-1e6, 1e6, allow_nan=False), k=st.integers(-1000, 1000))
def test_wrap_angle(a, k):
    w = float(wrap_angle(a))
    assert -math.pi <= w <= math.pi  # documented [-pi, pi); see the edge case below
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    if -math.pi <= a < math.pi:
        assert w == a or abs(w - a) < 1e-12
    shifted = float(wrap_angle(a + 2 * math.pi * k))
    assert abs(float(wrap_angle(shifted - w))) < 1e-9  # same angle however many turns away
    assert abs(float(wrap_angle(w)) - w) < 1e-12 or abs(abs(w) - math.pi) < 1e-12  # idempotent


def test_side_of_line_sign():
    a, b = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    assert side_of_line(a, b, np.array([0.5, 2.0])) > 0 > side_of_line(a, b, np.array([0.5, -2.0]))


def _heading_like(node: ast.AST) -> bool:
    for sub in ast.walk(node):
        if isinstance(sub, ast.Name) and sub.id in ("theta", "th", "heading_angle", "psi"):
            return True
        if isinstance(sub, ast.Attribute) and sub.attr == "theta":
            return True
        if isinstance(sub, ast.Subscript) and isinstance(sub.slice, ast.Tuple):
            last = sub.slice.elts[-1] if sub.slice.elts else None
            if isinstance(last, ast.Constant) and last.value == 2:
                return True
    return False


def test_no_raw_heading_comparisons_in_src():
    """Headings are compared only through wrap_angle / side_of_line (kinematics.py defines them)."""
    offenders = []
    for path in SRC.rglob("*.py"):
        if path.name == "kinematics.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare) and any(
                _heading_like(x) for x in (node.left, *node.comparators)
            ):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub):
                if _heading_like(node.left) and _heading_like(node.right):
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []


def test_long_run_stays_on_the_reference_closed_form_in_bounded_memory(paper):
    """600 s at dt = 0.05 under vr-only; a turning copy too (heading compared via wrap_angle)."""
    sim = fm.SimParams(duration=600.0, dt=0.05, save_every=1000)
    straight = replace(paper, sim=sim).to_plant()
    turning_sc = replace(paper, sim=sim, reference=replace(paper.reference, velocity=(2.5, 0.05)))
    plant = fm.Plant.stack([straight, turning_sc.to_plant()])
    br = simulate_batch(plant, "vr-only", record=True)
    assert plant.steps == 12_000
    assert br.t.shape[0] == plant.steps // plant.save_every + 1 == 13  # memory bounded by save_every
    assert br.t[-1] == pytest.approx(600.0)
    exact = plant.reference_pose(plant.steps * plant.dt)
    got = br.q[-1, :, 0]
    assert np.hypot(*(got[:, :2] - exact[:, :2]).T).max() < 1e-6
    assert np.abs(wrap_angle(got[:, 2] - exact[:, 2])).max() < 1e-9
    assert np.isfinite(br.q).all()


def test_long_run_benchmark_script_runs():
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "long_run.py"), "--duration", "2", "--dt", "0.01",
         "--save-every", "50"],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "reference final-pose error" in r.stdout and "peak memory" in r.stdout and "wall time" in r.stdout
    assert "saved samples: 5" in r.stdout


# -- determinism -------------------------------------------------------------------


def test_same_run_twice_gives_identical_files(tmp_path):
    procs = [
        cli_proc("run", "paper", "--seed", "7", "--no-figures", "--out", str(tmp_path / f"run{k}"),
                 env={"PYTHONHASHSEED": str(k)})
        for k in (1, 2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    a, b = tmp_path / "run1", tmp_path / "run2"
    for name in OUTPUT_FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
        text = (a / name).read_text()
        assert str(tmp_path) not in text and "created" not in text
    assert '"seed": 7' in (a / "summary.json").read_text()
    assert "created_unix" in (a / "run.json").read_text()  # the metadata lives here
