"""docs/outputs.md principle 1 at its edges: damaged or hand-made markers, files the tool did not write
(animations, figures, reports), listed names that are no longer the tool's files, staging markers with
impossible process ids, a full disk under a new report, and paths that are not UTF-8."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import formation.io as fio
from test_outputs import SPEC, _run_folder_plus, one_line, run_main, tree

TAG = "formation output folder"
ID = "0123456789abcdef0123456789abcdef"


def _formation(*args: str) -> None:
    r = subprocess.run([sys.executable, "-m", "formation", *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    """A run folder of ``formation run --no-figures`` (its marker lists no figures)."""
    out = tmp_path_factory.mktemp("safety") / "R"
    _formation("run", "paper", "--duration", "2", "--no-figures", "--out", str(out))
    return out


@pytest.fixture(scope="module")
def saved_sweep(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("safety-sweep")
    (d / "s.toml").write_text(SPEC)
    _formation("sweep", str(d / "s.toml"), "--out", str(d / "S"), "--no-progress")
    return d / "S"


def _users_folder_with_marker(d: Path, marker: str) -> Path:
    """A user's folder holding one regular file and the marker text ``marker``."""
    p = d / "u"
    p.mkdir()
    (p / "thesis.tex").write_text("draft")
    (p / fio.MARKER).write_text(marker)
    return p


# -- damaged or hand-made run markers: refused, never replaced --------------------------------------------------

BAD_MARKERS = {
    "no-files": json.dumps({"formation": TAG, "kind": "run", "id": ID}),
    "files-null": json.dumps({"formation": TAG, "kind": "run", "id": ID, "files": None}),
    "duplicate-key": f'{{"formation": "{TAG}", "kind": "sweep", "kind": "run", "id": "{ID}", "files": ["thesis.tex"]}}',
    "nan-in-json": f'{{"formation": "{TAG}", "kind": "run", "id": "{ID}", "files": ["thesis.tex"], "x": NaN}}',
    "infinity-in-json": f'{{"formation": "{TAG}", "kind": "run", "id": "{ID}", "files": ["thesis.tex"], '
                        f'"x": -Infinity}}',
    "files-with-a-path": json.dumps({"formation": TAG, "kind": "run", "id": ID, "files": ["thesis.tex", "../x"]}),
}


@pytest.mark.parametrize("case", list(BAD_MARKERS))
def test_damaged_run_marker_is_refused_and_the_folder_kept(tmp_path, capsys, case):
    out = _users_folder_with_marker(tmp_path, BAD_MARKERS[case])
    assert fio.read_marker(out) is None
    before = tree(tmp_path)
    code, _, err = run_main(capsys, "run", "paper", "--duration", "0.1", "--no-figures", "--out", str(out))
    assert code == 2 and one_line(err) and "is not the output folder of a run" in err, err
    assert tree(tmp_path) == before


def test_a_listed_name_that_is_now_a_users_folder_is_refused(tmp_path, capsys, saved_run):
    out = _run_folder_plus(saved_run, None)(tmp_path)
    (out / "run.json").unlink()
    (out / "run.json").mkdir()
    (out / "run.json" / "keep.txt").write_text("precious")
    before = tree(out)
    code, _, err = run_main(capsys, "run", "paper", "--duration", "0.1", "--no-figures", "--out", str(out))
    assert code == 2 and one_line(err) and "holds files that formation did not write (run.json)" in err, err
    assert tree(out) == before


def test_a_listed_name_that_is_now_a_symlink_is_refused(tmp_path, capsys, saved_run):
    out = _run_folder_plus(saved_run, None)(tmp_path)
    (tmp_path / "mine.txt").write_text("precious")
    (out / "run.json").unlink()
    (out / "run.json").symlink_to(tmp_path / "mine.txt")
    code, _, err = run_main(capsys, "run", "paper", "--duration", "0.1", "--no-figures", "--out", str(out))
    assert code == 2 and one_line(err) and "did not write (run.json)" in err, err
    assert (out / "run.json").is_symlink() and (tmp_path / "mine.txt").read_text() == "precious"


# -- files the tool did not write are never overwritten (animate, plot, report) ---------------------------------


@pytest.fixture
def run_copy(tmp_path, saved_run) -> Path:
    return _run_folder_plus(saved_run, None)(tmp_path)


@pytest.mark.parametrize("name", ["mine.gif", "mine.mp4"])
def test_animate_never_overwrites_a_users_file(tmp_path, capsys, run_copy, name):
    if name.endswith(".mp4"):
        pytest.importorskip("imageio_ffmpeg")
    mine = tmp_path / name
    mine.write_bytes(b"GIF89a my own animation")
    code, _, err = run_main(capsys, "animate", str(run_copy), "--out", str(mine), "--no-progress", "--max-frames", "3")
    assert code == 2 and one_line(err) and f"{mine}: exists and formation did not write it" in err, err
    assert mine.read_bytes() == b"GIF89a my own animation"
    assert [p.name for p in tmp_path.iterdir() if ".tmp" in p.name] == []
    new = tmp_path / "elsewhere" / f"new{mine.suffix}"  # a new file anywhere is written
    code, _, err = run_main(capsys, "animate", str(run_copy), "--out", str(new), "--no-progress", "--max-frames", "3")
    assert code == 0, err
    assert new.stat().st_size > 100


def test_animate_never_overwrites_a_users_animation_in_a_run_folder(tmp_path, capsys, run_copy):
    (run_copy / "animation.gif").write_bytes(b"GIF89a mine")
    code, _, err = run_main(capsys, "animate", str(run_copy), "--no-progress", "--max-frames", "3")
    assert code == 2 and one_line(err) and "animation.gif: exists and formation did not write it" in err, err
    assert (run_copy / "animation.gif").read_bytes() == b"GIF89a mine"
    (tmp_path / "o").mkdir()
    other = _run_folder_plus(run_copy, None)(tmp_path / "o")  # a marked folder: what the tool wrote there goes again
    for _ in range(2):
        code, _, err = run_main(capsys, "animate", str(run_copy), "--out", str(other / "x.gif"), "--no-progress",
                                "--max-frames", "3")
        assert code == 0, err
    assert "x.gif" in fio.read_marker(other)["files"]


def _unmarked_copy(run_copy: Path, d: Path) -> Path:
    u = d / "ucopy"
    u.mkdir()
    for f in ("trajectory.csv", "events.csv", "summary.json"):
        (u / f).write_bytes((run_copy / f).read_bytes())
    return u


def test_plot_of_an_unmarked_folder_is_refused(tmp_path, capsys, run_copy):
    u = _unmarked_copy(run_copy, tmp_path)
    (u / "trajectories.png").write_bytes(b"myfig")
    before = tree(u)
    code, _, err = run_main(capsys, "plot", str(u))
    assert code == 2 and one_line(err) and f"{u}: is not the output folder of a run" in err, err
    assert tree(u) == before
    (u / "trajectories.png").unlink()
    code, _, err = run_main(capsys, "plot", str(u))  # nothing to overwrite: still not a run's folder
    assert code == 2 and one_line(err) and "is not the output folder of a run" in err, err
    assert sorted(p.name for p in u.iterdir()) == ["events.csv", "summary.json", "trajectory.csv"]


def test_plot_never_overwrites_a_figure_the_marker_does_not_list(capsys, run_copy):
    assert "trajectories.png" not in fio.read_marker(run_copy)["files"]  # a --no-figures run
    (run_copy / "trajectories.png").write_bytes(b"myfig")
    code, _, err = run_main(capsys, "plot", str(run_copy))
    assert code == 2 and one_line(err) and "trajectories.png: exists and formation did not write it" in err, err
    assert (run_copy / "trajectories.png").read_bytes() == b"myfig"
    assert not (run_copy / "distances.png").exists()


def test_save_figures_never_overwrites_a_users_file(tmp_path, saved_run):
    from formation.plot import save_figures

    saved = fio.read_run(saved_run)
    (tmp_path / "distances.png").write_bytes(b"mine")
    with pytest.raises(fio.OutputError, match=r"distances\.png: exists and formation did not write it"):
        save_figures(saved, tmp_path)
    assert (tmp_path / "distances.png").read_bytes() == b"mine" and not (tmp_path / "trajectories.png").exists()


@pytest.fixture
def sweep_copy(tmp_path, saved_sweep) -> Path:
    import shutil

    shutil.copytree(saved_sweep, tmp_path / "S")
    return tmp_path / "S"


def test_report_never_overwrites_a_users_report(capsys, sweep_copy):
    (sweep_copy / "report.md").write_text("my notes")
    before = tree(sweep_copy)
    code, _, err = run_main(capsys, "report", str(sweep_copy))
    assert code == 2 and one_line(err) and "report.md: exists and formation did not write it" in err, err
    assert tree(sweep_copy) == before


def test_report_rewrites_its_own_files(tmp_path, capsys, sweep_copy):
    for out in ([], ["--out", str(tmp_path / "R")]):
        for _ in range(2):
            code, _, err = run_main(capsys, "report", str(sweep_copy), *out)
            assert code == 0, err
    assert {"report.md", "report.html"} <= set(fio.read_marker(sweep_copy)["files"])
    assert fio.read_marker(tmp_path / "R")["kind"] == "report"
    (tmp_path / "s.toml").write_text(SPEC)
    code, _, err = run_main(capsys, "sweep", str(tmp_path / "s.toml"), "--out", str(sweep_copy), "--no-progress",
                            "--resume")
    assert code == 0, err  # the sweep folder whose marker lists the report is still resumed


# -- staging markers of impossible processes ---------------------------------------------------------------------


def test_staging_markers_with_impossible_pids_do_not_fail_a_run(tmp_path, capsys):
    old = time.time() - 3600
    left = []
    for k, pid in enumerate([1180591620717411303424, 2**63, -5, 0, True]):
        p = tmp_path / f".x_left{k}"
        p.mkdir()
        (p / fio.MARKER).write_text(json.dumps({"formation": TAG, "kind": "staging", "id": ID, "pid": pid,
                                                "target": "x"}))
        os.utime(p, (old, old))
        left.append(p)
    code, _, err = run_main(capsys, "run", "paper", "--duration", "0.1", "--no-figures", "--out",
                            str(tmp_path / "x"))
    assert code == 0, err
    assert fio.read_marker(tmp_path / "x")["kind"] == "run"
    assert all(p.is_dir() for p in left)  # not a process that could have been ours: not touched


# -- a full disk under a new report ------------------------------------------------------------------------------


def _full_disk_writer(data):
    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    return write


@pytest.mark.parametrize("existing", [False, True], ids=["new", "empty"])
def test_report_to_a_new_folder_on_a_full_disk_leaves_nothing(tmp_path, capsys, monkeypatch, saved_sweep, existing):
    import formation.report.write as write

    out = tmp_path / "rep"
    if existing:
        out.mkdir()
    monkeypatch.setattr(write, "_writer", _full_disk_writer)
    code, _, err = run_main(capsys, "report", str(saved_sweep), "--out", str(out))
    assert (code, err) == (2, f"formation: {out}: cannot write output folder (No space left on device)\n")
    assert (sorted(os.listdir(out)) == []) if existing else not os.path.lexists(out)
    assert sorted(os.listdir(tmp_path)) == (["rep"] if existing else [])


# -- paths that are not UTF-8 ------------------------------------------------------------------------------------


def _bytes_name(raw: bytes) -> str:
    return os.fsdecode(raw)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``formation ARGS`` with a strict UTF-8 stdout (as under LANG=en_US.UTF-8)."""
    env = {**os.environ, "PYTHONIOENCODING": "utf-8:strict"}
    return subprocess.run([sys.executable, "-m", "formation", *args], cwd=cwd, env=env, capture_output=True,
                          timeout=300)


def test_run_into_a_folder_whose_name_is_not_utf8(tmp_path):
    name = _bytes_name(b"o_\xff\xfe")
    for _ in range(2):  # new, then replaced
        r = _cli("run", "paper", "--duration", "0.2", "--no-figures", "--out", name, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert b"-> o_\\xff\\xfe" in r.stdout
    marker = fio.read_marker(tmp_path / name)
    assert marker is not None and marker["kind"] == "run"
    assert sorted(os.listdir(tmp_path)) == [name]


def test_scenario_file_whose_name_is_not_utf8(tmp_path, capsys):
    text = (Path(__file__).parents[1] / "src/formation/scenarios/paper.toml").read_text()
    without_name = "\n".join(line for line in text.splitlines() if not line.startswith('name = "paper"'))
    f = tmp_path / _bytes_name(b"\xff\xfe.toml")
    f.write_text(without_name)
    code, _, err = run_main(capsys, "check", str(f))
    assert code == 2 and one_line(err), err
    assert "name: " in err and "not valid UTF-8" in err and "control characters" not in err, err
    r = _cli("check", _bytes_name(b"\xff\xfe.toml"), cwd=tmp_path)  # stderr shows the bytes as stdout does
    assert r.returncode == 2 and r.stderr.startswith(b"formation: \\xff\\xfe.toml: name:"), r.stderr
    (tmp_path / _bytes_name(b"\xff\xfe2.toml")).write_text('name = "ok"\n' + without_name)
    r = _cli("check", _bytes_name(b"\xff\xfe2.toml"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(b"\\xff\\xfe2.toml: ok")


def test_sweep_into_a_folder_whose_name_is_not_utf8(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / _bytes_name(b"sw_\xff")
    code, _, err = run_main(capsys, "sweep", str(tmp_path / "s.toml"), "--out", str(out), "--no-progress")
    assert code == 2 and one_line(err) and "cannot create output folder" in err and "UTF-8" in err, err
    assert not os.path.lexists(out)
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


# -- a marker lists a name only once the tool's file is there ----------------------------------------------------


def test_a_failed_rename_leaves_the_name_unlisted(monkeypatch, run_copy):
    """A rename that fails (or an interruption before it) must not leave the marker listing a file never written:
    a user's file of that name would later count as the tool's."""
    real = os.replace

    def replace(src, dst):
        if Path(dst).name == "b.png":
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError, match="No space left"):
        fio.write_owned_files(run_copy, {n: (lambda tmp: Path(tmp).write_bytes(b"png")) for n in ("a.png", "b.png")})
    assert not (run_copy / "b.png").exists()
    assert "b.png" not in (fio.read_marker(run_copy) or {})["files"]
    monkeypatch.setattr(os, "replace", real)
    fio.write_owned_files(run_copy, {"b.png": lambda tmp: Path(tmp).write_bytes(b"png")})
    assert "b.png" in (fio.read_marker(run_copy) or {})["files"]  # once written, listed
