"""``formation sweep``: a spec file in, results.parquet and a summary out."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import formation as fm
from _main import run_main as run
from _wait import wait_until

#: The built-in scenario files.
SCENARIOS = Path(fm.__file__).parent / "scenarios"

SPEC = """scenario = "paper"
trials = 6
seed = 3
supervisors = ["vr-only", "proposed"]
chunk = 4
duration = 4.0
dt = 0.05
"""


def test_sweep_writes_results_and_summary(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    code, out, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(df) == 12 and set(df["supervisor"]) == {"vr-only", "proposed"}
    assert sorted(p.name for p in (tmp_path / "o" / "chunks").iterdir()) == [
        "proposed-00000.parquet", "proposed-00001.parquet", "vr-only-00000.parquet", "vr-only-00001.parquet"
    ]
    lines = [line for line in out.splitlines() if "contact" in line]
    assert len(lines) == 2 and all("(6 trials)" in line for line in lines)
    # resume: nothing to do, same rows
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--resume", "--no-progress"], capsys)
    assert code == 0, err
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "o" / "results.parquet"), df)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (SPEC.replace("seed = 3", "sed = 3"), "sed: unknown key; did you mean 'seed'?"),
        (SPEC.replace("trials = 6", "trials = 0"), "trials: expected a positive integer, got 0"),
        (SPEC.replace("trials = 6\n", ""), "trials: missing required key"),
        (SPEC.replace('"proposed"]', '"magic"]'), "supervisors: unknown supervisor 'magic'"),
        (SPEC.replace('scenario = "paper"', 'scenario = "nope"'), "nope: no such file and no built-in scenario"),
        (SPEC + "radius = [5.0, 9.0]\n", "radius: unknown key at the top level; it belongs in the [draw] table"),
        (SPEC + "[draw]\nradius = [5.0]\n", "draw.radius: expected an annulus [min, max]"),
        (SPEC + "[draw]\nradius = [9.0, 5.0]\n", "draw.radius: expected finite min <= max, got (9.0, 5.0)"),
        (SPEC + "[draw]\nradus = [5.0, 9.0]\n", "draw.radus: unknown key; did you mean 'radius'?"),
        (SPEC + "[draw]\nheading = [1.0, -1.0]\n", "draw.heading: expected finite min <= max"),
        (SPEC + "[draw]\nvr = [0.5, 60.0]\n", "draw.vr: expected max gain x dt < 2"),
        (SPEC + "[draw]\nll = [0.0, 1.0]\n", "draw.ll: expected gains > 0"),
        (SPEC + "[draw]\noffsets = []\n", "draw.offsets: expected a non-empty list of offset sets"),
        (SPEC + "[draw]\noffsets = [[[10.0, 10.0]]]\n", "draw.offsets[0]: expected 2 [r, l] pairs"),
        (SPEC + "[draw]\noffsets = [[[10.0, 10.0], [1.0]]]\n", "draw.offsets[0][1]: expected clearances [r, l]"),
        (SPEC + "[draw]\noffsets = [[[10.0, 10.0], [-10.0, -1.0]]]\n", "draw.offsets[0]: expected l > 0"),
        (SPEC + "[gains]\nvr = 50.0\n", "gains.vr: expected gain x dt < 2"),
        (SPEC + "[gains]\nvv = 1.0\n", "gains.vv: unknown key; allowed: vr, ll"),
        ("trials = = 1", "TOML syntax error"),
    ],
)
def test_bad_spec_is_one_line_exit_2(tmp_path, capsys, text, fragment):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "o").exists()


def test_bad_options(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    code, _, err = run(["sweep", str(spec), "--executor", "mpi"], capsys)
    assert code == 2 and "--executor: expected one of inprocess, processes, dask" in err
    code, _, err = run(["sweep", str(tmp_path / "missing.toml")], capsys)
    assert code == 2 and "file not found" in err
    code, _, err = run(["sweep", str(spec), "--supervisors", "proposed,magic"], capsys)
    assert code == 2 and "--supervisors: unknown supervisor 'magic'" in err
    code, _, err = run(["sweep", str(spec), "--supervisors", "proposed,proposed"], capsys)
    assert code == 2 and "--supervisors: names repeat" in err
    code, _, err = run(["sweep", str(spec), "--trials", "0"], capsys)
    assert code == 2 and "--trials: expected a positive integer, got 0" in err
    code, _, err = run(["sweep", str(spec), "--seed", "-1"], capsys)
    assert code == 2 and "--seed: expected a non-negative integer, got -1" in err
    code, _, err = run(["sweep", "case1", "--trials", "3"], capsys)
    assert code == 2 and "--trials: only with a sweep spec" in err
    (tmp_path / "empty").mkdir()
    code, _, err = run(["sweep", str(tmp_path / "empty")], capsys)
    assert code == 2 and "folder holds no scenario files (*.toml)" in err
    assert not (tmp_path / "out").exists()


DRAW = SPEC + """[gains]
vr = 1.0
ll = [1.0, 0.8]
[draw]
radius = [12.0, 30.0]
heading = [-0.5, 0.5]
offsets = [[[10.0, 10.0], [-10.0, 1.0]], [[-10.0, 10.0], [10.0, 2.0]]]
vr = [0.5, 2.0]
"""


def test_trials_and_seed_override_the_spec(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "a"), "--no-progress", "--trials", "3",
                        "--seed", "9"], capsys)
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "a" / "results.parquet")
    assert sorted(set(df["trial"])) == [0, 1, 2]
    from formation.sweep import trial_seeds

    assert df.loc[df["supervisor"] == "proposed", "seed"].tolist() == trial_seeds(9, 3).tolist()


def test_spec_draws_offsets_and_gains(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(DRAW)
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress",
                          "--supervisors", "proposed"], capsys)
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert set(df["supervisor"]) == {"proposed"} and len(df) == 6  # --supervisors overrides the spec's
    assert set(map(tuple, df[["r1", "l1", "r2", "l2"]].to_numpy())) <= {(10, 10, -10, 1), (-10, 10, 10, 2)}
    assert df["kx"].between(0.5, 2.0).all() and df["kx"].nunique() == 6
    assert (df["a1"] == 1.0).all() and (df["a2"] == 0.8).all()  # [gains] fixes what is not drawn
    assert (df["theta1"] - df["theta0"]).abs().max() <= 0.5


def test_sweep_of_scenario_files_and_folders(tmp_path, capsys):
    folder = tmp_path / "sc"
    folder.mkdir()
    for name in ("case1", "case2"):
        text = (SCENARIOS / f"{name}.toml").read_text()
        (folder / f"{name}.toml").write_text(text)
    code, out, err = run(["sweep", str(folder), "figure6", "--out", str(tmp_path / "o"),
                          "--supervisors", "baseline,proposed", "--no-progress"], capsys)
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(df) == 6 and set(df["supervisor"]) == {"baseline", "proposed"}
    assert list(df.loc[df["supervisor"] == "proposed", "scenario"]) == ["case1", "case2", "figure6"]
    assert "6 rows" in out
    # default supervisors: vr-only, baseline, proposed
    code, out, err = run(["sweep", str(SCENARIOS / "figure6.toml"), "--out", str(tmp_path / "p"),
                          "--no-progress"], capsys)
    assert code == 0, err
    assert set(pd.read_parquet(tmp_path / "p" / "results.parquet")["supervisor"]) == {
        "vr-only", "baseline", "proposed"}
    # a bad scenario among the paths: one line, nothing written
    (folder / "bad.toml").write_text("[robot]\nD = -1\n")
    code, _, err = run(["sweep", str(folder), "--out", str(tmp_path / "q"), "--no-progress"], capsys)
    assert code == 2 and "bad.toml" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "q").exists()


def test_interrupted_sweep_resumes_without_duplicates(tmp_path):
    """SIGINT mid-sweep (worker processes): exit 130, finished chunks kept, --resume completes the same rows."""
    import os
    import signal
    import subprocess
    import sys
    import time

    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.replace("trials = 6", "trials = 24").replace("duration = 4.0", "duration = 20.0")
                    .replace("chunk = 4", "chunk = 2"))
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "formation", "sweep", str(spec), "--out", str(out), "--no-progress",
           "--executor", "processes", "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_until(lambda: len(list((out / "chunks").glob("*.parquet"))) >= 3, "three chunks written")
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 10  # the queued chunks are cancelled, the running ones stopped
    assert proc.returncode == 130, err
    assert err.strip() == "formation: interrupted"
    kept = sorted(p.name for p in (out / "chunks").glob("*.parquet"))
    assert 3 <= len(kept) < 24 and not (out / "results.parquet").exists()
    # resume: only the missing chunks run, and the rows are those of an uninterrupted sweep
    mtimes = {n: os.stat(out / "chunks" / n).st_mtime_ns for n in kept}
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert all(os.stat(out / "chunks" / n).st_mtime_ns == t for n, t in mtimes.items())
    assert not [p for p in (out / "chunks").iterdir() if not p.name.endswith(".parquet")]
    resumed = pd.read_parquet(out / "results.parquet")
    assert len(resumed) == 48 and not resumed.duplicated(["supervisor", "trial"]).any()
    whole = subprocess.run([*cmd[:6], str(tmp_path / "w"), "--no-progress"], capture_output=True, text=True,
                           timeout=300)
    assert whole.returncode == 0, whole.stderr
    pd.testing.assert_frame_equal(resumed, pd.read_parquet(tmp_path / "w" / "results.parquet"))


def test_progress_bar_shows_runs_rate_and_eta(tmp_path, monkeypatch, capsys):
    """The bar (on a terminal) counts runs and shows the rate and the ETA; the summary follows."""
    import io

    from rich.console import Console

    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    screen = io.StringIO()
    console = Console(file=screen, force_terminal=True, width=120)
    import rich.progress

    real = rich.progress.Progress

    def on_screen(*args, **kw):
        return real(*args, **{**kw, "console": console, "transient": False})

    monkeypatch.setattr(rich.progress, "Progress", on_screen)
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err
    text = screen.getvalue()
    assert "12/12" in text and "runs/s" in text and "ETA" in text


# -- reliability (issue 12) ------------------------------------------------------------------------------


def _deep() -> str:
    return "trials = 1\nx = " + "[" * 50_000 + "]" * 50_000 + "\n"


@pytest.mark.parametrize(
    ("name", "content", "args", "fragment"),
    [
        ("H2", SPEC, ["--trials", "1000000000"], "--trials: expected at most 10,000,000 trials, got 1,000,000,000"),
        ("O1", SPEC + "[draw]\nradius = [0.0, 5.0]\n", [],
         "s.toml: draw.radius: no follower starts at least 6 m apart found in 10000 draws"),
        ("O1-scheduler", SPEC, ["--executor", "dask", "--scheduler", "not a url"],
         "--scheduler: expected an address tcp://HOST:PORT, got 'not a url'"),
        ("verbose", SPEC, ["--verbose"], "--verbose: only with --executor dask"),
        ("E2-deep", _deep(), [], "s.toml: TOML syntax error: arrays or tables nested too deep"),
        ("E2-integer", SPEC.replace("seed = 3", "seed = " + "9" * 5000), [],
         "s.toml: TOML syntax error: an integer has too many digits"),
        ("H6", SPEC + "x = [" + ", ".join(["1.0"] * 300_000) + "]\n", [],
         "s.toml: file too large for a sweep spec (more than 1,000,000 bytes)"),
    ],
    ids=lambda v: v if isinstance(v, str) and len(v) < 14 and not v.startswith(("s", "-")) else "",
)
def test_refused_before_anything_is_written(tmp_path, capsys, name, content, args, fragment):
    """H2, O1, E2, H6: one line, exit 2, and no output folder (the spec and options are checked first)."""
    spec = tmp_path / "s.toml"
    spec.write_text(content)
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress", *args], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("formation: ") and fragment in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("manifest", "fragment"),
    [
        ("[1]\n", "sweep.json: expected the JSON object of a sweep (with a fingerprint)"),
        ('"s"\n', "sweep.json: expected the JSON object of a sweep (with a fingerprint)"),
        ("{\n", "sweep.json: not valid JSON ("),
        ('{"fingerprint": 5}\n', "sweep.json: expected the JSON object of a sweep"),
        ('{"fingerprint": "other"}\n', "sweep.json: made by a different sweep (scenario, trials, seed, draw or chunk"),
    ],
)
@pytest.mark.parametrize("resume", [True, False], ids=["resume", "fresh"])
def test_a_damaged_or_foreign_sweep_json_is_one_line(tmp_path, capsys, manifest, fragment, resume):
    """E4, I2: --resume (or a fresh run) into a folder whose sweep.json is damaged or another sweep's."""
    from formation.io.atomic import MARKER, claim_output

    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "o"
    claim_output(out, kind="sweep")  # a sweep's folder (marked), with a damaged or foreign sweep.json
    (out / "sweep.json").write_text(manifest)
    code, _, err = run(["sweep", str(spec), "--out", str(out), "--no-progress", *(["--resume"] * resume)], capsys)
    assert code == 2 and err.count("\n") == 1 and fragment in err, err
    assert err.count(str(out)) == 1  # the folder named once
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "sweep.json"]
    assert (out / "sweep.json").read_text() == manifest


def test_resume_of_another_sweep_is_refused_and_of_the_same_typed_otherwise_accepted(tmp_path, capsys, monkeypatch):
    """I2 (repro_I2.sh: B --resume into A's folder), X1 (the same spec by another path resumes)."""
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "a.toml").write_text(SPEC)
    (sub / "b.toml").write_text(SPEC.replace("seed = 3", "seed = 4"))
    monkeypatch.chdir(tmp_path)
    assert run(["sweep", "sub/a.toml", "--out", "S", "--no-progress"], capsys)[0] == 0
    rows = pd.read_parquet(tmp_path / "S" / "results.parquet")
    for extra in ([], ["--resume"]):
        code, _, err = run(["sweep", "sub/b.toml", "--out", "S", "--no-progress", *extra], capsys)
        assert code == 2 and "made by a different sweep" in err and err.count("\n") == 1, err
    code, _, err = run(["sweep", str(sub.resolve() / "a.toml"), "--out", "S", "--no-progress", "--resume"], capsys)
    assert code == 0, err
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "S" / "results.parquet"), rows)


def test_spec_with_a_bom_is_a_spec_and_a_spec_among_paths_is_refused(tmp_path, capsys):
    """X2: a spec starting with a UTF-8 BOM runs as a spec; a spec given with other paths is refused by name."""
    spec = tmp_path / "s.toml"
    spec.write_text("\ufeff" + SPEC, encoding="utf-8")
    code, out, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 0 and "12 rows" in out, err
    for paths in ([str(spec), str(spec)], ["case1", str(spec)], [str(tmp_path)]):
        code, _, err = run(["sweep", *paths, "--out", str(tmp_path / "x"), "--no-progress"], capsys)
        assert code == 2 and err.count("\n") == 1, err
        assert "s.toml: is a sweep spec; give one spec alone, or only scenario files" in err
    assert not (tmp_path / "x").exists()


def _slow_spec(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.replace("trials = 6", "trials = 40").replace("duration = 4.0", "duration = 30.0")
                    .replace("chunk = 4", "chunk = 2"))
    return spec


def _children(pid: int) -> list[int]:
    from pathlib import Path

    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie waiting for init is gone for our purpose
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc (Linux)")
def test_workers_are_silent_on_ctrl_c_and_die_with_a_killed_main_process(tmp_path):
    """T1: Ctrl-C to the process group: exit 130, one line, no worker traceback. H5: kill -9: no orphans."""
    import os
    import signal
    import subprocess
    import sys

    spec = _slow_spec(tmp_path)
    for how in ("ctrl-c", "kill-9"):
        out = tmp_path / how
        cmd = [sys.executable, "-m", "formation", "sweep", str(spec), "--out", str(out), "--no-progress",
               "--executor", "processes", "--workers", "2"]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        wait_until(lambda chunks=out / "chunks": bool(list(chunks.glob("*.parquet"))), "a chunk written")
        workers = _children(proc.pid)
        assert len(workers) == 2
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)  # what a terminal does
            _, err = proc.communicate(timeout=60)
            assert proc.returncode == 130 and err == "formation: interrupted\n", err
        else:
            proc.kill()
            proc.communicate(timeout=60)
        wait_until(lambda ws=workers: not any(_alive(w) for w in ws), f"the workers gone after {how}", timeout=60)
    # after kill -9 the lock (flock) is gone with the process: --resume finishes
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stderr == "", done.stderr
