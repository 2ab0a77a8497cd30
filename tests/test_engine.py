"""The numba engine (issue 10) gives the numpy engine's results to the last bit.

Every test runs the same plant through both engines and compares tallies,
event logs and recorded samples exactly (NaN equal to NaN, dtypes equal), so a
change to either implementation alone fails here. The kernels compile once
per set of sources (tens of seconds) and are then loaded from the numba cache.
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import formation as fm  # noqa: E402
from formation.engine import batch as engine_batch  # noqa: E402
from formation.engine.cache import KERNEL_SOURCES, cache_dir, source_key  # noqa: E402
from formation.events import EventLog  # noqa: E402
from formation.metrics import Tally  # noqa: E402
from formation.sampling import random_starts  # noqa: E402
from formation.sim import BackendError, BatchResult, SimulationError, simulate_batch  # noqa: E402

#: The built-in example scenarios (cases 1-4, figure 6, target near the line, five robots).
EXAMPLES = ("case1", "case2", "case3", "case4", "figure6", "target-near-line", "wedge5")
SUPERVISORS = ("vr-only", "proposed", "baseline")


def assert_same(a: BatchResult, b: BatchResult) -> None:
    """Exact equality of everything a batch result holds (NaN-aware)."""
    assert (a.supervisor, a.modes) == (b.supervisor, b.modes)
    for f in dataclasses.fields(Tally):
        x, y = getattr(a.tally, f.name), getattr(b.tally, f.name)
        assert x.dtype == y.dtype and x.shape == y.shape, f.name
        np.testing.assert_array_equal(x, y, err_msg=f"tally.{f.name}", strict=True)
    assert len(a.events) == len(b.events)
    for f in dataclasses.fields(EventLog):
        x, y = getattr(a.events, f.name), getattr(b.events, f.name)
        assert [type(v) for v in x] == [type(v) for v in y], f"events.{f.name}"
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f"events.{f.name}", strict=True)
    for name in ("t", "q", "u", "mode"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name, strict=True)


#: A spy of the numpy run: module, attribute, and what replaces it given the original.
Spy = tuple[object, str, Callable[[Any], Any]]


def both(
    plant: fm.Plant, supervisor: object, record: bool = True, spies: Iterable[Spy] = ()
) -> tuple[BatchResult, BatchResult]:
    """The numpy and numba engines' results of ``plant``, asserted equal (:func:`assert_same`).

    Each spy ``(module, name, wrap)`` replaces ``module.name`` by
    ``wrap(original)`` for the numpy run only (to see which paths it took);
    the originals are back before the numba run.
    """
    with contextlib.ExitStack() as stack:
        for module, name, wrap in spies:
            stack.enter_context(mock.patch.object(module, name, wrap(getattr(module, name))))
        a = simulate_batch(plant, supervisor, record=record)  # type: ignore[arg-type]
    b = simulate_batch(plant, supervisor, record=record, backend="numba")  # type: ignore[arg-type]
    assert_same(a, b)
    return a, b


def filter_stages(stages: set[int]) -> Spy:
    """A spy of ``safety.filter.filter_inputs`` adding the filter stages it used (but 0) to ``stages``."""
    import formation.safety.filter as filter_mod

    def wrap(real: Callable[..., Any]) -> Callable[..., Any]:
        def spy(*args: Any, **kwargs: Any) -> Any:
            u, stage, unmet = real(*args, **kwargs)
            stages.update(int(s) for s in np.unique(stage[:, 1:]))
            return u, stage, unmet

        return spy

    return (filter_mod, "filter_inputs", wrap)


def modes_entered(br: BatchResult) -> set[int]:
    return {m for m, k in zip(br.events.mode, br.events.kind, strict=True) if k == 1}


@pytest.mark.parametrize("supervisor", SUPERVISORS)
def test_paper_run(paper, supervisor):
    a, _ = both(paper.to_plant(), supervisor)
    assert len(a.events) > 0


def test_paper_run_through_simulate(paper):
    """``simulate`` takes the scenario's ``[sim] backend``: the same Run, file for file."""
    sc = paper.with_options(duration=15.0)
    ref = fm.simulate(sc, "proposed")
    got = fm.simulate(sc.with_options(backend="numba"), "proposed")
    assert got.scenario.sim.backend == "numba"
    assert got.events == ref.events
    assert got.summary == ref.summary
    for name in ("t", "q", "u", "mode"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), strict=True)


@pytest.mark.parametrize("supervisor", SUPERVISORS)
def test_examples(supervisor):
    """Every example scenario (cases 1-4, figure 6, wedge5 ...), 15 s at dt = 0.02; cases 1-3 are entered."""
    entered: set[int] = set()
    for name in EXAMPLES:
        sc = fm.load_scenario(name)
        sc = sc.with_options(duration=min(sc.sim.duration, 15.0), dt=0.02)
        a, _ = both(sc.to_plant(), supervisor)
        entered |= modes_entered(a)
    if supervisor == "proposed":
        assert entered == {2, 3, 4, 5}  # every case (case4.toml enters case 4 at 5.85 s)
    if supervisor == "baseline":
        assert entered == {2}


@pytest.mark.parametrize("supervisor", SUPERVISORS)
def test_random_starts_saved_every(paper, supervisor):
    """32 random starts, 20 s at dt = 0.02, every 7th step saved (the last step too); every case is entered."""
    base = paper.with_options(duration=20.0, dt=0.02)
    base = dataclasses.replace(base, sim=base.sim.replace(save_every=7))
    plant = random_starts(base, 32, np.random.default_rng(1))
    a, _ = both(plant, supervisor)
    assert a.t is not None and a.t[-1] == plant.steps * plant.dt
    assert modes_entered(a) == {"vr-only": set(), "proposed": {2, 3, 4, 5}, "baseline": {2}}[supervisor]


def lattice(tmp_path: Path, followers: int) -> fm.Scenario:
    """A reference and ``followers`` followers whose places form a lattice behind it."""
    lines = ['name = "lattice"', "[sim]", "duration = 15.0", "dt = 0.01",
             "[reference]", 'name = "R"', "pose = [0.0, 0.0, 0.0]", "velocity = [2.0, 0.05]"]
    side = int(np.ceil(np.sqrt(followers)))
    for k in range(followers):
        row, col = divmod(k, side)
        lines += ["[[follower]]", f'name = "F{k + 1}"', f"pose = [{-15.0 * (k + 1)}, 0.0, 0.0]",
                  f"offset = [{12.0 * (col - side // 2)}, {12.0 * (row + 1)}]"]
    path = tmp_path / f"lattice{followers}.toml"
    path.write_text("\n".join(lines) + "\n")
    return fm.load_scenario(str(path))


@pytest.mark.parametrize("supervisor", ("proposed", "baseline"))
def test_ten_robot_lattice(tmp_path, supervisor):
    """N = 10 from random starts in an annulus: many conflicts at once."""
    plant = random_starts(lattice(tmp_path, 9), 8, np.random.default_rng(2), radius=(10.0, 45.0))
    assert plant.N == 10
    a, _ = both(plant, supervisor)
    assert a.tally.switches.sum() > 0


@pytest.mark.parametrize("supervisor", ("proposed", "baseline"))
def test_fifty_robots(tmp_path, supervisor):
    """N = 50 (1225 pairs) from random starts, 10 s at dt = 0.02."""
    sc = lattice(tmp_path, 49).with_options(duration=10.0, dt=0.02)
    plant = random_starts(sc, 2, np.random.default_rng(6), radius=(10.0, 150.0))
    assert plant.N == 50
    a, _ = both(plant, supervisor)
    assert a.tally.switches.sum() > 0 and (a.events.counts(2) > 0).all()


@pytest.mark.parametrize("supervisor", ("proposed", "baseline"))
def test_actuator_limits_and_px_velocity_zero(paper, supervisor):
    """Finite v_max / omega_max (the clip binds) and ``px_velocity = "zero"``."""
    base = dataclasses.replace(paper, switching=paper.switching.replace(px_velocity="zero"))
    plant = random_starts(base.with_options(duration=15.0), 16, np.random.default_rng(3))
    plant = dataclasses.replace(plant, v_max=np.full(plant.B, 3.0), omega_max=np.linspace(0.3, 1.0, plant.B))
    a, _ = both(plant, supervisor)
    assert a.u is not None and np.any(np.abs(a.u[:, :, 1:, 1]) == 0.3)  # omega hit its limit


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**32 - 1),
    supervisor=st.sampled_from(SUPERVISORS),
    B=st.integers(1, 4),
    px=st.sampled_from(("leader", "zero")),
    v_max=st.sampled_from((np.inf, 2.0, 4.0)),
    every=st.integers(1, 5),
    min_dwell=st.sampled_from((0.0, 0.25, 1.0)),
    max_dwell=st.sampled_from((np.inf, 20.0, 1.5)),
    exit_tol=st.sampled_from((1.0, 0.2)),
    hysteresis=st.sampled_from((0.0, 1.0, 3.0)),
    sing_threshold=st.sampled_from((0.1, 0.5)),
    five=st.booleans(),
)
def test_random_starts_hypothesis(
    paper, seed, supervisor, B, px, v_max, every, min_dwell, max_dwell, exit_tol, hysteresis, sing_threshold, five
):
    """Random starts (3 robots, or the 5 of wedge5), switching rules, l-l singularity handling, limits, sampling."""
    if five:
        paper = fm.load_scenario("wedge5")
    sw = paper.switching.replace(px_velocity=px, min_dwell=min_dwell, max_dwell=max_dwell, exit_tol=exit_tol,
                                 hysteresis=hysteresis)
    base = dataclasses.replace(paper, switching=sw, ll=paper.ll.replace(sing_threshold=sing_threshold),
                               sim=paper.sim.replace(duration=6.0, save_every=every))
    plant = random_starts(base, B, np.random.default_rng(seed), radius=(8.0, 30.0))
    plant = dataclasses.replace(plant, v_max=np.full(B, v_max))
    both(plant, supervisor)


def test_without_recording_and_many_events(paper, monkeypatch):
    """``record=False``; scenarios with more events than the kernel keeps are run again, in order."""
    plant = random_starts(paper.with_options(duration=20.0), 16, np.random.default_rng(4))
    a = simulate_batch(plant, "baseline")
    assert a.t is None
    counts = a.events.counts(plant.B)
    monkeypatch.setattr(engine_batch, "EVENT_ROOM", int(np.median(counts)))
    b = simulate_batch(plant, "baseline", backend="numba")
    assert (counts > engine_batch.EVENT_ROOM).any()
    assert_same(a, b)


@pytest.mark.parametrize("at_start", [False, True, "nan-clipped"])
def test_non_finite_error_is_the_same(paper, at_start):
    """The same SimulationError (robot, time, mode, scenario, message) from both engines.

    ``D = 0`` in scenarios 1 and 2: their l-l commands divide by it (the
    first of two scenarios failing at the same step is named); or a NaN
    start; or a follower whose VR offset is ``(0, 0)`` (``v = 0 * inf``, NaN,
    which the actuator clip must not turn into a number).
    """
    plant = paper.with_options(duration=15.0).to_plant().repeat(3)
    D = plant.D.copy()
    D[1:] = 0.0
    plant = dataclasses.replace(plant, D=D)
    if at_start is True:
        q0 = plant.q0.copy()
        q0[2, 1, 1] = np.nan
        plant = dataclasses.replace(plant, q0=q0)
    if at_start == "nan-clipped":
        offset = plant.offset.copy()
        offset[2, 2] = 0.0
        plant = dataclasses.replace(plant, offset=offset, v_max=np.full(3, 2.0), omega_max=np.full(3, 0.5))
    errors = []
    for backend in ("numpy", "numba"):
        with np.errstate(all="ignore"), pytest.raises(SimulationError) as info:
            simulate_batch(plant, "proposed", backend=backend)
        err = info.value
        errors.append((str(err), err.robot, err.t, err.mode, err.batch, err.detail))
    assert errors[0] == errors[1]
    assert errors[0][4] == (1 if at_start is False else 2)
    assert (errors[0][2] == 0) == (at_start is not False)
    if at_start == "nan-clipped":
        assert "non-finite input (v, omega) = (nan, " in errors[0][0]


@pytest.mark.parametrize(
    ("supervisor", "model", "names"),
    [
        ("proposed+backup+filter", "unicycle", "supervisor 'proposed+backup+filter'"),
        ("proposed+filter+backup", "unicycle", "supervisor 'proposed+filter+backup'"),
        ("proposed+filter", "unicycle-accel", "supervisor 'proposed+filter' with robot model 'unicycle-accel'"),
        ("orca+filter", "bicycle", "supervisor 'orca+filter' with robot model 'bicycle'"),
    ],
)
def test_unsupported_is_refused_or_falls_back(paper, supervisor, model, names):
    sc = paper.with_options(duration=1.0)
    if model != "unicycle":
        sc = dataclasses.replace(sc, dynamics=fm.get_dynamics(model))
    plant = sc.to_plant()
    with pytest.raises(BackendError, match=re.escape(f"backend 'numba' does not run {names} (it runs")):
        simulate_batch(plant, supervisor, backend="numba")
    auto = simulate_batch(plant, supervisor, backend="auto")  # numpy
    assert_same(auto, simulate_batch(plant, supervisor))


def test_sim_backend_key_of_a_scenario_file(tmp_path, capsys, monkeypatch):
    """``[sim] backend = "auto"`` in a file: ``formation run`` takes the kernels (the numpy loop is not called)."""
    import formation.sim as sim
    from _main import run_main

    path = tmp_path / "s.toml"
    text = (Path(fm.__file__).parent / "scenarios" / "paper.toml").read_text()
    assert "[sim]\n" in text
    path.write_text(text.replace("[sim]\n", '[sim]\nbackend = "auto"\n').replace("duration = 40.0", "duration = 2.0"))
    assert fm.load_scenario(str(path)).sim.backend == "auto"
    monkeypatch.setattr(sim, "detect_events", None)  # the numpy loop would call it
    code, _, err = run_main(["run", str(path), "--no-figures", "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err


def test_auto_runs_numba(paper, monkeypatch):
    """``auto`` takes the kernels where they run the plant (the numpy loop is not called)."""
    import formation.sim as sim

    monkeypatch.setattr(sim, "detect_events", None)  # the numpy loop would call it
    plant = paper.with_options(duration=2.0).to_plant()
    simulate_batch(plant, "proposed", backend="auto")


def test_cache_key_follows_every_kernel_source(tmp_path, monkeypatch):
    """Editing any file the kernels are built from (a helper, a mode code) changes the cache folder."""
    package = Path(fm.__file__).parent
    for rel in KERNEL_SOURCES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(package / rel, tmp_path / rel)
    key = source_key(tmp_path)
    assert key == source_key()
    assert source_key(tmp_path, numba_version="0.0") != key
    keys = {key}
    for rel, old, new in [
        ("engine/_scalar.py", "return 1.0 - a * a / 6.0", "return 1.0 - a * a / 6.000001"),
        ("contract.py", "CASE1, CASE2, CASE3, CASE4 = 2, 3, 4, 5", "CASE1, CASE2, CASE3, CASE4 = 2, 3, 5, 4"),
        ("contract.py", "FORMATION_TOL = 0.5", "FORMATION_TOL = 0.25"),
    ]:
        text = (tmp_path / rel).read_text()
        assert old in text
        (tmp_path / rel).write_text(text.replace(old, new))
        keys.add(source_key(tmp_path))
        (tmp_path / rel).write_text(text)
    assert len(keys) == 4
    assert source_key(tmp_path) == key
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nc"))
    assert cache_dir(key) == tmp_path / "nc" / "formation" / key
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("FORMATION_CACHE_DIR", raising=False)
    assert cache_dir(key) == tmp_path / "xdg" / "formation" / "numba" / key


def test_numpy_modules_are_not_kernel_sources(tmp_path):
    """The kernels read codes from the contract only: editing a supervisor or a metric keeps numba's cache."""
    assert "contract.py" in KERNEL_SOURCES
    assert all(rel.startswith("engine/_") or rel == "contract.py" for rel in KERNEL_SOURCES)
    package = Path(fm.__file__).parent
    for rel in (*KERNEL_SOURCES, "supervisor/proposed.py", "metrics.py"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(package / rel, tmp_path / rel)
    key = source_key(tmp_path)
    for rel in ("supervisor/proposed.py", "metrics.py"):
        with open(tmp_path / rel, "a") as f:
            f.write("\nEDITED = 1\n")
    assert source_key(tmp_path) == key


def test_an_unwritable_cache_folder_falls_back_to_tmp(tmp_path, monkeypatch):
    from formation.engine.cache import writable

    blocked = tmp_path / "file"
    blocked.write_text("")  # a file where the folder's parent should be
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    got = writable(blocked / "abc123")
    assert got.name == "abc123" and got.is_dir() and got.parent.parent == tmp_path / "tmp"
    assert writable(tmp_path / "ok" / "k") == tmp_path / "ok" / "k"


def test_kernels_are_cached_in_the_keyed_folder():
    from formation.engine import kernels

    kernels()
    folder = cache_dir()
    assert any(folder.rglob("_loop.run_batch-*.nbi")), folder  # numba's index of the batch kernel
    assert any(folder.rglob("_loop.run_scenario-*.nbi")), folder


def test_cli_run_backend_writes_the_same_files(tmp_path, capsys):
    from _main import run_main

    folders = {}
    for backend in ("numpy", "numba"):
        out = tmp_path / backend
        code, _, err = run_main(["run", "paper", "--duration", "12", "--no-figures", "--backend", backend,
                                 "--out", str(out)], capsys)
        assert code == 0, err
        folders[backend] = out
    for name in ("trajectory.csv", "events.csv", "summary.json", "scenario.toml"):
        assert (folders["numba"] / name).read_bytes() == (folders["numpy"] / name).read_bytes(), name


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--supervisor", "proposed+filter+backup", "--backend", "numba"],
         "backend 'numba' does not run supervisor 'proposed+filter+backup'"),
        (["--backend", "jax"], "--backend: expected one of numpy, numba, auto, got 'jax'"),
    ],
)
def test_cli_run_backend_refused(tmp_path, capsys, args, fragment):
    from _main import run_main

    code, _, err = run_main(["run", "paper", "--duration", "1", "--out", str(tmp_path / "o"), *args], capsys)
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def same_sweep_rows(tmp_path: Path, capsys: Any, spec_text: str) -> Path:
    """``formation sweep`` of ``spec_text`` under ``--backend numpy`` and ``numba``: the rows are identical.

    Returns the spec's path.
    """
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    from _main import run_main

    spec = tmp_path / "s.toml"
    spec.write_text(spec_text)
    frames = []
    for backend in ("numpy", "numba"):
        out = tmp_path / backend
        code, _, err = run_main(["sweep", str(spec), "--out", str(out), "--no-progress", "--backend", backend], capsys)
        assert code == 0, err
        frames.append(pd.read_parquet(out / "results.parquet"))
    pd.testing.assert_frame_equal(frames[0], frames[1])
    return spec


def test_cli_sweep_backend(tmp_path, capsys):
    """``formation sweep --backend numba``: the workers run the kernels; the same rows."""
    from _main import run_main

    spec = same_sweep_rows(tmp_path, capsys, 'scenario = "paper"\ntrials = 6\nseed = 3\n'
                           'supervisors = ["baseline", "proposed"]\nchunk = 4\nduration = 6.0\ndt = 0.02\n')
    code, _, err = run_main(["sweep", str(spec), "--out", str(tmp_path / "c"), "--no-progress", "--backend", "numba",
                             "--supervisors", "proposed,proposed+filter+backup"], capsys)
    assert code == 2 and ("under proposed+filter+backup: backend 'numba' does not run supervisor "
                          "'proposed+filter+backup'") in err, err
    assert not (tmp_path / "c").exists()


def test_a_process_sweep_loads_the_kernels_once_before_its_workers_start(tmp_path):
    """``run_sweep(executor="processes")`` on the compiled engine loads (or compiles) the kernels in the caller first.

    Forked workers inherit them and spawned ones load the cache it filled: a
    cold cache is compiled once per sweep, not once per worker. The caller
    runs no chunk itself, so without that step it would hold no compiled kernel.
    """
    import subprocess
    import sys

    pytest.importorskip("pyarrow")
    code = (
        "import dataclasses\n"
        "import formation as fm\n"
        "from formation.engine import kernels\n"
        "spec = fm.load_sweep_spec('S')\n"
        "spec = dataclasses.replace(spec, base=spec.base.with_options(backend='numba'))\n"
        "fm.run_sweep(spec, 'OUT', executor='processes', workers=2)\n"
        "print(len(kernels().run_batch_serial.signatures))\n"
    )
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "paper"\ntrials = 4\nseed = 3\nsupervisors = ["proposed"]\n'
                    'chunk = 2\nduration = 1.0\ndt = 0.02\n')
    code = code.replace("S", str(spec)).replace("OUT", str(tmp_path / "o"))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1] == "1"


def test_sweep_workers_use_the_backend(paper, monkeypatch):
    """A chunk runs ``simulate_batch`` with its base scenario's backend."""
    import formation.sweep.rows as rows
    from formation.sweep.chunks import ChunkTask, run_chunk

    pytest.importorskip("pyarrow")
    seen = []

    def spy(plant, supervisor, *, record=False, backend="numpy"):
        seen.append(backend)
        return simulate_batch(plant, supervisor, record=record, backend=backend)

    monkeypatch.setattr(rows, "simulate_batch", spy)
    base = paper.with_options(duration=1.0, backend="numba")
    task = ChunkTask(base, "proposed", [0], [0], None, str(Path(__file__).parent / "_never_written.parquet"))
    monkeypatch.setattr("formation.sweep.chunks.write_parquet", lambda *a, **k: None)
    run_chunk(task)
    assert seen == ["numba"]


def test_sweep_in_worker_processes_after_a_parallel_run(paper, tmp_path):
    """Processes forked after this process ran numba's threads: the workers run their batches in one thread."""
    pytest.importorskip("pyarrow")
    from formation.sweep import load_sweep_spec, run_sweep

    simulate_batch(random_starts(paper.with_options(duration=1.0), 8, np.random.default_rng(0)), "proposed",
                   backend="numba")  # numba's thread pool is up in this process
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "paper"\ntrials = 8\nseed = 2\nsupervisors = ["proposed"]\nchunk = 4\n'
                    "duration = 5.0\ndt = 0.02\n")
    sp = load_sweep_spec(spec)
    frames = []
    for backend in ("numba", "numpy"):
        sb = dataclasses.replace(sp, base=sp.base.with_options(backend=backend))
        frames.append(run_sweep(sb, tmp_path / backend, executor="processes", workers=2))
    import pandas as pd

    pd.testing.assert_frame_equal(frames[0], frames[1])
