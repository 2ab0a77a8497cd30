"""The compiled engine at its edges: integers it cannot hold, an invalid numba environment, a damaged cache, signals.

Each is refused in one line (``--backend numba``: exit 2), runs on numpy
(``--backend auto``), is repaired (the cache) or stops at once (SIGINT and
SIGTERM during the kernel's loop), never an internal error or a silent
difference. The command-line cases run ``python -m formation`` in a child
process: numba reads its environment once, when imported.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from _wait import default_signals

numba = pytest.importorskip("numba")

import formation as fm  # noqa: E402
from formation.engine.cache import cache_dir, writable  # noqa: E402
from formation.events import EventLog  # noqa: E402
from formation.metrics import Tally  # noqa: E402
from formation.sim import BackendError, BatchResult, simulate_batch  # noqa: E402

PAPER = Path(fm.__file__).parent / "scenarios" / "paper.toml"


def scenario_with(tmp_path: Path, extra: str, **replace: str) -> fm.Scenario:
    """The paper scenario with ``extra`` TOML appended and lines starting with a key of ``replace`` replaced."""
    lines = [next((f"{k} = {v}" for k, v in replace.items() if ln.startswith(f"{k} =")), ln)
             for ln in PAPER.read_text().splitlines()]
    path = tmp_path / "s.toml"
    path.write_text("\n".join(lines) + "\n" + textwrap.dedent(extra))
    return fm.load_scenario(str(path))


def same(a: BatchResult, b: BatchResult) -> None:
    for f in dataclasses.fields(Tally):
        np.testing.assert_array_equal(getattr(a.tally, f.name), getattr(b.tally, f.name), strict=True)
    for f in dataclasses.fields(EventLog):
        np.testing.assert_array_equal(np.asarray(getattr(a.events, f.name)), np.asarray(getattr(b.events, f.name)),
                                      strict=True)
    np.testing.assert_array_equal(a.q, b.q, strict=True)


def cli(*args: str, env: dict[str, str] | None = None, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "formation", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=timeout)


# -- integers beyond the kernels' int64 and float64 ------------------------------------------------


CBF = '[supervisor]\nname = "cbf"\n[supervisor.cbf]\nmax_iter = {}\n'
ORCA = '[supervisor]\nname = "orca"\n[supervisor.orca]\nmax_neighbors = {}\n'
IN_FLOATS, IN_INT64 = "(it runs integer parameters up to 2**53)", "(it runs integers up to 2**63 - 1)"


@pytest.mark.parametrize(
    ("extra", "replace", "what"),
    [
        (CBF.format(2**63), {}, f"supervisor 'cbf' with max_iter = {2**63} {IN_FLOATS}"),
        (CBF.format(2**63 - 1), {}, f"supervisor 'cbf' with max_iter = {2**63 - 1} {IN_FLOATS}"),
        (CBF.format(2**64), {}, f"supervisor 'cbf' with max_iter = {2**64} {IN_FLOATS}"),
        (CBF.format(2**53 + 1), {}, f"supervisor 'cbf' with max_iter = {2**53 + 1} {IN_FLOATS}"),
        (CBF.format(10**400), {}, f"supervisor 'cbf' with max_iter = 10000000... (401 digits) {IN_FLOATS}"),
        (ORCA.format(2**63), {}, f"supervisor 'orca' with max_neighbors = {2**63} {IN_FLOATS}"),
        ("", {"save_every": str(2**64)}, f"save_every = {2**64} {IN_INT64}"),
        ("", {"save_every": str(2**63)}, f"save_every = {2**63} {IN_INT64}"),
    ],
    ids=["max_iter_2pow63", "max_iter_2pow63m1", "max_iter_2pow64", "max_iter_2pow53p1", "max_iter_401_digits",
         "max_neighbors_2pow63", "save_every_2pow64", "save_every_2pow63"],
)
def test_an_integer_the_kernels_cannot_hold_is_refused(tmp_path, extra, replace, what):
    """numba refuses it in one line (a wrapped or rounded integer would give other results); auto runs numpy."""
    sc = scenario_with(tmp_path, extra, **replace).with_options(duration=1.0)
    plant, sup = sc.to_plant(), sc.make_supervisor()
    with pytest.raises(BackendError) as err:
        simulate_batch(plant, sup, record=True, backend="numba")
    assert str(err.value) == f"backend 'numba' does not run {what}; use backend 'numpy' (or 'auto' to fall back to it)"
    same(simulate_batch(plant, sup, record=True, backend="auto"), simulate_batch(plant, sup, record=True))


@pytest.mark.parametrize(
    ("held", "beyond"),
    [((CBF.format(2**53), {}), (CBF.format(2**53 + 1), {})),
     (("", {"save_every": str(2**63 - 1)}), ("", {"save_every": str(2**63)}))],
    ids=["max_iter_2pow53", "save_every_2pow63m1"],
)
def test_the_largest_integer_it_holds_runs_compiled_the_next_is_refused(tmp_path, held, beyond):
    sc = scenario_with(tmp_path, held[0], **held[1]).with_options(duration=1.0)
    plant, sup = sc.to_plant(), sc.make_supervisor()
    same(simulate_batch(plant, sup, record=True, backend="numba"), simulate_batch(plant, sup, record=True))
    sc = scenario_with(tmp_path, beyond[0], **beyond[1]).with_options(duration=1.0)
    with pytest.raises(BackendError, match=r"\(it runs integer"):
        simulate_batch(sc.to_plant(), sc.make_supervisor(), record=True, backend="numba")


def test_cli_save_every_2pow64_is_one_line_exit_2(tmp_path):
    path = tmp_path / "se.toml"
    path.write_text(PAPER.read_text().replace("\nsave_every = 1\n", f"\nsave_every = {2**64}\n"))
    r = cli("run", str(path), "--duration", "1", "--no-figures", "--backend", "numba", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and r.stderr == (
        f"formation: {path}: backend 'numba' does not run save_every = {2**64} (it runs integers up to 2**63 - 1); "
        "use backend 'numpy' (or 'auto' to fall back to it)\n"), r.stderr
    assert not (tmp_path / "o").exists()


# -- numba's environment ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def numpy_run(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("np") / "o"
    r = cli("run", "paper", "--duration", "1", "--no-figures", "--backend", "numpy", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return (out / "trajectory.csv").read_bytes()


ENVIRONMENTS = [
    ({"NUMBA_NUM_THREADS": "0"},
     "numba cannot start with NUMBA_NUM_THREADS='0' (ValueError: Number of threads specified must be > 0.)"),
    ({"NUMBA_NUM_THREADS": "abc"},
     "numba cannot start: its environment variable NUMBA_NUM_THREADS='abc' could not be parsed"),
    ({"NUMBA_DEBUG": "xyz"}, "numba cannot start: its environment variable NUMBA_DEBUG='xyz' could not be parsed"),
    ({"NUMBA_DISABLE_JIT": "1"}, "NUMBA_DISABLE_JIT is set (the engine runs only compiled code); unset it"),
]


@pytest.mark.parametrize(("env", "why"), ENVIRONMENTS, ids=["threads_0", "threads_abc", "debug_xyz", "disable_jit"])
def test_an_invalid_numba_environment_is_refused_or_runs_numpy(tmp_path, numpy_run, env, why):
    out = tmp_path / "o"
    args = ("run", "paper", "--duration", "1", "--no-figures", "--out", str(out))
    r = cli(*args, "--backend", "numba", env=env)
    assert (r.returncode, r.stderr) == (
        2, f"formation: paper: backend 'numba': {why}; use backend 'numpy' (or 'auto' to fall back to it)\n")
    assert not out.exists()
    r = cli(*args, "--backend", "auto", env=env)
    assert (r.returncode, r.stderr) == (0, f"formation: warning: backend 'auto' runs numpy: {why}\n")
    assert (out / "trajectory.csv").read_bytes() == numpy_run


def test_numba_threads_that_do_not_start_are_refused_or_run_numpy(paper):
    """A batch runs on numba's threads: an unknown threading layer fails when they start (not at import)."""
    code = textwrap.dedent("""
        import warnings
        import numpy as np
        import formation as fm
        from formation.sampling import random_starts
        from formation.sim import BackendError
        plant = random_starts(fm.load_scenario("paper").with_options(duration=1.0), 3, np.random.default_rng(0))
        try:
            fm.simulate_batch(plant, "proposed", backend="numba")
        except BackendError as err:
            print(err)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            auto = fm.simulate_batch(plant, "proposed", backend="auto")
        ref = fm.simulate_batch(plant, "proposed")
        print([str(w.message) for w in caught])
        print(bool((auto.tally.min_distance == ref.tally.min_distance).all() and auto.events.t == ref.events.t))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                       env={**os.environ, "NUMBA_THREADING_LAYER": "bogus"})
    why = ("numba cannot start with NUMBA_THREADING_LAYER='bogus' "
           "(its threads: ValueError: The threading layer requested 'bogus' is unknown to Numba.)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [
        f"backend 'numba': {why}; use backend 'numpy' (or 'auto' to fall back to it)",
        str([f"backend 'auto' runs numpy: {why}"]),
        "True",
    ]


# -- a damaged numba cache ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def filled_cache(paper) -> Path:
    """The engine's cache folder, holding the kernel ``formation run`` calls (compiled here if it was not)."""
    simulate_batch(paper.with_options(duration=0.1).to_plant(), "proposed", record=True, backend="numba")
    return writable(cache_dir())


def _swap(a: Path, b: Path) -> None:
    tmp = a.with_name("swap")
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)


def _garbage(folder: Path, pattern: str) -> None:
    for index in folder.rglob(pattern):  # one subfolder per checkout of the sources (numba's per-path folders)
        index.write_bytes(np.random.default_rng(0).bytes(300))


def _garbage_index(folder: Path) -> None:
    _garbage(folder, "_loop.run_batch_serial-*.nbi")


def _garbage_eager_index(folder: Path) -> None:
    """The index of a function compiled (or loaded) when its module is imported (it has a signature)."""
    _garbage(folder, "_cbf.sumprod-*.nbi")


def _swapped_data(folder: Path) -> None:
    """The batch kernel's data file and one of another function (that takes other arguments), swapped."""
    for data in folder.rglob("_loop.run_batch_serial-*.1.nbc"):
        (other,) = data.parent.glob("_memory.keep_alive-*.1.nbc")
        _swap(data, other)


@pytest.mark.parametrize(
    ("damage", "kernel"),
    [(_garbage_index, "run_batch_serial"), (_swapped_data, "run_batch_serial"), (_garbage_eager_index, "sumprod")],
    ids=["nbi_garbage", "nbc_swapped", "eager_nbi_garbage"],
)
def test_a_damaged_cache_entry_is_discarded_and_compiled_afresh(tmp_path, filled_cache, numpy_run, damage, kernel):
    copy = tmp_path / "nc" / "formation" / filled_cache.name
    shutil.copytree(filled_cache, copy)
    damage(copy)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "nc")}
    out = tmp_path / "o"
    r = cli("run", "paper", "--duration", "1", "--no-figures", "--backend", "numba", "--out", str(out), env=env)
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith(f"formation: warning: numba cache {copy}: discarded the damaged compiled kernel "
                               f"{kernel} (") and r.stderr.endswith("); compiling afresh\n"), r.stderr
    assert len(r.stderr.splitlines()) == 1
    assert (out / "trajectory.csv").read_bytes() == numpy_run
    r = cli("run", "paper", "--duration", "1", "--no-figures", "--backend", "numba", "--out", str(out), env=env)
    assert (r.returncode, r.stderr) == (0, "")  # repaired: loaded, no warning


# -- SIGINT and SIGTERM during the kernel's loop ----------------------------------------------------

#: ``formation run ARGV`` after loading the kernels, announcing on stdout when the batch kernel is called.
DRIVER = textwrap.dedent("""
    import sys
    import formation as fm
    from formation.cli import main
    from formation.engine import kernels

    fm.simulate(fm.load_scenario(sys.argv[1]).with_options(duration=0.1), backend="numba")  # loaded before
    loop = kernels()
    real = loop.run_batch_serial

    class Announced:
        def __getattr__(self, name):
            return getattr(real, name)

        def __call__(self, *args):
            print("kernel called", flush=True)
            return real(*args)

    loop.run_batch_serial = Announced()
    main(["run", *sys.argv[1:]])
""")


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize(("sig", "code", "said"), [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_a_compiled_run(tmp_path, filled_cache, sig, code, said):
    """10**8 steps of cbf (minutes compiled): the signal is acted on at once, the previous output is kept."""
    long = tmp_path / "long.toml"
    text = PAPER.read_text()
    assert "\nduration = 40.0\n" in text and "\nsave_every = 1\n" in text
    long.write_text(text.replace("\nduration = 40.0\n", "\nduration = 1000000.0\n")
                    .replace("\nsave_every = 1\n", "\nsave_every = 100000\n"))
    out = tmp_path / "runs" / "o"
    r = cli("run", str(long), "--duration", "0.5", "--no-figures", "--backend", "numpy", "--out", str(out))
    assert r.returncode == 0, r.stderr
    before = snapshot(out)
    p = subprocess.Popen(
        [sys.executable, "-c", DRIVER, str(long), "--supervisor", "cbf", "--backend", "numba", "--no-figures", "--out",
         str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=default_signals,
    )
    try:
        assert p.stdout is not None
        assert p.stdout.readline() == "kernel called\n"
        t0 = time.monotonic()
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        p.kill()
        p.wait()
    assert (p.returncode, err) == (code, f"formation: {said}\n")
    assert took < 20, took  # the run alone takes minutes; a step, the exit and a loaded machine much less
    assert snapshot(out) == before
    assert sorted(q.name for q in out.parent.iterdir()) == ["o"]
