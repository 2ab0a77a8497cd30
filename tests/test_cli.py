"""The command line, as a user types it (subprocess for exit codes and stderr)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

CONTRACT_FILES = ("trajectory.csv", "events.csv", "summary.json", "trajectories.png", "distances.png")


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "formation", *args],
        capture_output=True, text=True, cwd=cwd, timeout=300,
    )


@pytest.fixture(scope="module")
def paper_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "paper"
    r = cli("run", "paper", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "contact=false" in r.stdout
    return out


def test_run_writes_contract_files(paper_out):
    for name in CONTRACT_FILES:
        assert (paper_out / name).stat().st_size > 0, name
    header = (paper_out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,robot,x,y,theta,v,omega,mode"
    ev = (paper_out / "events.csv").read_text().splitlines()
    assert ev[0].startswith("t,robot,event,case,leader1,leader2,l13d,l23d,x,y")
    assert any(",switch-to-ll,3,F1,Px-F2," in line for line in ev)
    s = json.loads((paper_out / "summary.json").read_text())
    for key in ("scenario", "supervisor", "duration", "dt", "min_distance", "contact",
                "switches", "formation_error_final", "time_to_formation", "events"):
        assert key in s
    assert s["supervisor"] == "proposed" and s["contact"] is False
    assert set(s["min_distance"]) == {"R-F1", "R-F2", "F1-F2"}
    assert not [p for p in paper_out.parent.iterdir() if p.name.startswith(".")]


def test_vr_only_shows_contact(tmp_path):
    r = cli("run", "paper", "--supervisor", "vr-only", "--out", str(tmp_path / "v"), "--no-figures")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "v" / "summary.json").read_text())["contact"] is True


def test_plot_redraws(paper_out):
    (paper_out / "distances.png").unlink()
    r = cli("plot", str(paper_out))
    assert r.returncode == 0, r.stderr
    assert (paper_out / "distances.png").stat().st_size > 0


def test_check_and_scenarios():
    r = cli("check", "paper")
    assert r.returncode == 0 and "ok" in r.stdout and "F2 (priority 2)" in r.stdout
    r = cli("scenarios")
    assert r.returncode == 0 and r.stdout.startswith("scenarios (formation run NAME):\n")
    assert "\n  paper " in r.stdout and "\nsweep specs (formation sweep NAME):\n" in r.stdout


def test_check_warns_about_start_inside_safety(tmp_path):
    text = (Path(__file__).parents[1] / "src/formation/scenarios/paper.toml").read_text()
    f = tmp_path / "close.toml"
    f.write_text(text.replace("[90.0, -30.0, 0.0]", "[97.0, -10.0, 0.0]"))
    r = cli("check", str(f))
    assert r.returncode == 0 and "warning: F1 and F2 start 7 m apart" in r.stdout


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("run", "nope"), "nope: no such file and no built-in scenario"),
        (("run", "missing.toml"), "missing.toml: file not found"),
        (("check", "."), "is a directory"),
        (("run", "paper", "--supervisor", "magic"), "--supervisor: unknown supervisor 'magic'"),
        (("run", "paper", "--dt", "-1"), "--dt: expected a finite number > 0"),
        (("run", "paper", "--dt", "abc"), "Invalid value for '--dt'"),
        (("run",), "Missing argument"),
        (("frobnicate",), "No such command"),
        (("plot", "nowhere"), "nowhere: not a folder of a saved run"),
        # issue 4
        (("check", "papr"), "papr: no such file and no built-in scenario of that name; built-ins: case1, case2,"),
        (("check", ""), "'': expected a scenario file (.toml) or a built-in name"),
        (("check", "sub/none.toml"), "sub/none.toml: file not found"),
        (("run", "paper", "--duration", "1e308"), "paper: sim: run too large: more than 1e308 steps"),
        (("run", "paper", "--duration", "1e6"), "paper: sim: run too large: 300,000,003 saved samples"),
        (("run", "paper", "--duration", "nan"), "--duration: expected a finite number > 0, got nan"),
        (("run", "paper", "--dt", "inf"), "--dt: expected a finite number > 0, got inf"),
        (("run", "paper", "--dt", "5"), "paper: gains.ll: expected gain x dt < 2"),
        (("run", "paper", "--out", "."), ".: is the current folder or one of its parents"),
        (("run", "paper", "--out", ""), ": is the current folder or one of its parents"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, args, fragment):
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_unwritable_output_is_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = cli("run", "paper", "--duration", "1", "--out", str(blocker / "sub"))
    assert r.returncode == 2 and "cannot create output folder" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_directory_and_unreadable_files_are_exit_2(tmp_path):
    (tmp_path / "d.toml").mkdir()
    r = cli("check", "d.toml", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr == "formation: d.toml: is a directory, expected a scenario file (.toml)\n"
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    r = cli("run", "bin.toml", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr == "formation: bin.toml: not a text file (expected UTF-8 TOML)\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin.toml", "d.toml"]


def test_output_exists_as_file_or_unrelated_folder_is_exit_2(tmp_path):
    (tmp_path / "f").write_text("x")
    r = cli("run", "paper", "--out", "f", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr == "formation: f: exists and is not a folder\n"
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("keep")
    r = cli("run", "paper", "--out", "notes", cwd=tmp_path)
    assert r.returncode == 2 and "notes: exists and is not the output folder of a run" in r.stderr
    assert (tmp_path / "notes" / "a.txt").read_text() == "keep"


def test_rerun_replaces_a_previous_output(tmp_path):
    out = tmp_path / "o"
    for duration in ("1", "2"):
        r = cli("run", "paper", "--duration", duration, "--no-figures", "--out", str(out))
        assert r.returncode == 0, r.stderr
        assert json.loads((out / "summary.json").read_text())["duration"] == float(duration)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_no_arguments_shows_the_help():
    r = cli()
    assert r.returncode == 2 and r.stdout.startswith("Usage: ") and "run" in r.stdout and r.stderr == ""


def test_unusable_matplotlib_config_dir_is_silent(tmp_path):
    """Issue 12, M1: matplotlib's two warning lines about MPLCONFIGDIR never reach stderr.

    A folder under a file cannot be created, even by root (chmod would not stop root).
    """
    import os

    (tmp_path / "afile").write_text("")
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "MPLCONFIGDIR": str(tmp_path / "afile" / "sub"), "MPLBACKEND": "Agg",
           "TMPDIR": str(tmp_path / "tmp")}
    r = subprocess.run(
        [sys.executable, "-m", "formation", "run", "paper", "--duration", "2", "--out", "o"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300, env=env,
    )
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert (tmp_path / "o" / "trajectories.png").is_file()
    assert not list((tmp_path / "tmp").iterdir())  # the temporary config folder is removed
