"""Infeasible starts are reported: summary.json, sweep rows, the report, ``formation check`` (issue 9, part 2).

A start from which no input within the limits avoids contact (the certificate
at ``t = 0``, :func:`formation.safety.certify_start`) is counted apart under
every supervisor, never hidden by re-drawing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import formation as fm
from formation.io import read_run
from formation.report import report_table
from formation.safety import START_STATUSES, start_status
from formation.sweep.rows import RESULT_COLUMNS, failed_rows, simulate_rows

INFEASIBLE = """name = "in-front"
[robot]
v_max = 5.0
omega_max = 2.0
[dynamics]
model = "unicycle-accel"
[sim]
duration = 3.0
dt = 0.01
[reference]
pose = [0.0, 0.0, 0.0]
velocity = [2.5, 0.0]
[[follower]]
name = "F1"
pose = [7.0, 0.0, 3.141592653589793]
offset = [10.0, 10.0]
"""


def _scenario(tmp_path: Path, text: str = INFEASIBLE) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_start_status_words(tmp_path):
    sc = fm.load_scenario(str(_scenario(tmp_path)))
    assert list(start_status(sc.to_plant())) == ["infeasible"]
    # Without the acceleration limit the follower can back away at v_max = 5 > 2.5: certified, at a lowered barrier.
    model = 'model = "unicycle-accel"'
    kin = fm.load_scenario(str(_scenario(tmp_path, INFEASIBLE.replace(model, 'model = "unicycle"'))))
    assert list(start_status(kin.to_plant())) == ["lowered"]
    assert list(start_status(fm.load_scenario("paper").to_plant())) == ["certified"]
    # A model the backups do not cover is not certified.
    bike = fm.load_scenario(str(_scenario(tmp_path, INFEASIBLE.replace(model, 'model = "bicycle"'))))
    assert list(start_status(bike.to_plant())) == ["none"]
    assert set(START_STATUSES) == {"certified", "lowered", "infeasible", "none"}


@pytest.mark.parametrize("supervisor", ["vr-only", "proposed", "proposed+backup"])
def test_summary_reports_an_infeasible_start_under_every_supervisor(tmp_path, supervisor):
    sc = fm.load_scenario(str(_scenario(tmp_path)))
    run = fm.simulate(sc, supervisor)
    assert run.summary["infeasible_start"] is True
    assert run.summary["start_certificate"] == "infeasible"
    assert run.summary["contact"]  # it is infeasible: the contact happens, and is not hidden
    paper = fm.simulate(fm.load_scenario("paper"), supervisor, duration=1.0)
    assert paper.summary["infeasible_start"] is False and paper.summary["start_certificate"] == "certified"


def test_rows_and_report_count_infeasible_starts_apart():
    sc = fm.load_scenario("paper")
    base = sc.to_plant()
    plant = base.take(np.zeros(4, dtype=np.int64))
    q0 = plant.q0.copy()
    q0[2, 1] = [q0[2, 0, 0] + 6.8, q0[2, 0, 1], math.pi]  # scenario 2: F1 just in front of R, facing it
    plant = dataclasses.replace(plant, q0=q0, v_max=np.full(4, 5.0), omega_max=np.full(4, 2.0),
                                dynamics=fm.get_dynamics("unicycle-accel"), steps=200)
    df = simulate_rows(plant, "vr-only", scenario="paper", trials=[0, 1, 2, 3], seeds=[0, 1, 2, 3])
    assert list(df.columns[: len(RESULT_COLUMNS)]) == list(RESULT_COLUMNS)
    assert df["infeasible_start"].tolist() == [False, False, True, False]
    assert df["start_certificate"].tolist()[2] == "infeasible"
    table = report_table(df)
    assert table.loc["vr-only", "infeasible"] == 1
    assert table.loc["vr-only", "contacts_feasible"] == table.loc["vr-only", "contacts"] - int(df["contact"][2])
    # A failed trial's row still says what its start is (a property of the start, not of the run).
    bad = failed_rows(plant.take(np.array([2])), "vr-only", "paper", [2], [2], ["boom"])
    assert bad["infeasible_start"].tolist() == [True] and bad["start_certificate"].tolist() == ["infeasible"]
    assert bad.dtypes["infeasible_start"] == df.dtypes["infeasible_start"]


def test_check_warns_of_an_infeasible_start(tmp_path):
    path = _scenario(tmp_path)
    out = subprocess.run([sys.executable, "-m", "formation", "check", str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stdout.splitlines() if "infeasible" in ln]
    assert len(lines) == 1 and lines[0].strip().startswith("warning:") and "F1" in lines[0] and "R" in lines[0]
    ok = subprocess.run([sys.executable, "-m", "formation", "check", "paper"], capture_output=True, text=True)
    assert ok.returncode == 0 and "infeasible" not in ok.stdout


def test_run_writes_the_start_certificate(tmp_path):
    path = _scenario(tmp_path)
    out = subprocess.run([sys.executable, "-m", "formation", "run", str(path), "--supervisor", "vr-only",
                          "--out", str(tmp_path / "run"), "--no-figures"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["infeasible_start"] is True and summary["start_certificate"] == "infeasible"
    assert read_run(tmp_path / "run").summary["infeasible_start"] is True
