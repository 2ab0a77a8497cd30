"""``formation replay`` / ``formation.replay_trial``: one trial of a finished sweep, simulated again as a run.

The replayed run is checked against the sweep's own row (its starts, offsets
and gains, its metrics), which the sweep computed in a batch, not through
the replay.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

import formation as fm
from _main import run_main
from formation.io import read_run, scenario_to_toml
from formation.sweep import Draw, SweepSpec, run_scenarios, run_sweep
from formation.sweep.replay import default_replay_out, replay_scenario

pytest.importorskip("pyarrow")

OFFSETS = (((10.0, 10.0), (-10.0, 1.0)), ((0.0, 12.0), (0.0, 24.0)))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    """A sweep of a scenario file that is then removed: only the sweep folder is left to replay from."""
    d = tmp_path_factory.mktemp("replay")
    base_file = d / "mybase.toml"
    base_file.write_text(scenario_to_toml(fm.load_scenario("paper").with_options(duration=8.0)).replace(
        'name = "paper"', 'name = "mybase"'))
    spec = SweepSpec(fm.load_scenario(base_file), trials=5, seed=7, supervisors=("baseline", "proposed"),
                     draw=Draw(radius=(10.0, 30.0), offsets=OFFSETS, vr=(0.5, 1.5)), chunk=2)
    out = d / "sw"
    df = run_sweep(spec, out)
    base_file.unlink()
    return out, df


def _check_row(run: fm.Run, row: pd.Series) -> None:
    sc = run.scenario
    assert sc is not None
    for k, f in enumerate(sc.followers, start=1):
        assert f.pose == (row[f"x{k}"], row[f"y{k}"], row[f"theta{k}"])
        assert f.offset == (row[f"r{k}"], row[f"l{k}"])
    assert sc.gains.vr == (row["kx"], row["ky"]) and sc.gains.ll == (row["a1"], row["a2"])
    s = run.summary
    assert s["min_distance_overall"] == pytest.approx(row["min_distance"], abs=1e-8)
    assert s["switches"] == row["switches"] and s["contact"] == row["contact"] and s["reached"] == row["reached"]


def test_every_row_replays_to_the_same_run(sweep):
    """Each trial under each supervisor: the draw of its row and the metrics of its row, from the folder alone."""
    out, df = sweep
    assert df["contact"].any() or df["switches"].any()  # trials that do something
    for _, row in df.iterrows():
        run = fm.replay_trial(out, int(row["trial"]), row["supervisor"])
        assert run.supervisor == row["supervisor"] and run.scenario_name == "mybase"
        _check_row(run, row)


def test_cli_writes_the_run_folder_beside_the_sweep(sweep, capsys, tmp_path):
    out, df = sweep
    row = df[(df["supervisor"] == "proposed") & (df["trial"] == 3)].iloc[0]
    code, stdout, err = run_main(["replay", str(out), "--trial", "3", "--supervisor", "proposed", "--no-figures"],
                                 capsys)
    target = default_replay_out(out, "proposed", 3)
    assert code == 0, err
    assert target == out.parent / "sw-proposed-trial3" and stdout.strip().endswith(str(target))
    saved = read_run(target)
    _check_row(saved, row)
    assert saved.summary["trial"] == 3
    # again: its own folder is replaced; --out elsewhere
    assert run_main(["replay", str(out), "--trial", "3", "--supervisor", "proposed", "--no-figures"], capsys)[0] == 0
    code, _, err = run_main(["replay", str(out), "--trial", "0", "--supervisor", "baseline", "--out",
                             str(tmp_path / "t0"), "--no-figures"], capsys)
    assert code == 0, err
    _check_row(read_run(tmp_path / "t0"), df[(df["supervisor"] == "baseline") & (df["trial"] == 0)].iloc[0])


def _copy(sweep_dir: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(sweep_dir, dst)
    return dst


def _edit(path: Path, **changes) -> None:
    rec = json.loads(path.read_text())
    for k, v in changes.items():
        if v is None:
            rec.pop(k)
        else:
            rec[k] = v
    path.write_text(json.dumps(rec))


@pytest.mark.parametrize(
    ("args", "edit", "fragment"),
    [
        (["--trial", "5", "--supervisor", "proposed"], None, "--trial: expected 0 ... 4 (the sweep's trials), got 5"),
        (["--trial", "-1", "--supervisor", "proposed"], None, "--trial: expected 0 ... 4"),
        (["--trial", "1", "--supervisor", "cbf"], None, "did not run 'cbf'; expected one of baseline, proposed"),
        (["--trial", "1"], None, "ran several supervisors; expected one of baseline, proposed"),
        (["--trial", "1", "--supervisor", "proposed", "--backend", "gpu"], None, "--backend: expected one of"),
        (["--trial", "1", "--supervisor", "proposed"], {"seed": 8}, "do not give the sweep's fingerprint"),
        (["--trial", "1", "--supervisor", "proposed"], {"draw": 5}, "cannot rebuild the sweep's spec"),
        (["--trial", "1", "--supervisor", "proposed"], {"base_scenario_toml": "[robot]\nD = -1\n"},
         "base_scenario_toml: not a valid scenario"),
        (["--trial", "1", "--supervisor", "proposed"], {"base_scenario_toml": None}, "records no base scenario"),
        (["--trial", "1", "--supervisor", "proposed"], {"kind": "other"}, "expected the record of a sweep"),
    ],
)
def test_bad_input_is_one_line_exit_2(sweep, tmp_path, capsys, args, edit, fragment):
    folder = _copy(sweep[0], tmp_path)
    if edit is not None:
        _edit(folder / "sweep.json", **edit)
    code, _, err = run_main(["replay", str(folder), *args, "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and err.startswith("formation: ") and err.count("\n") == 1, err
    assert fragment in err, err
    assert not (tmp_path / "r").exists()


def test_a_row_that_does_not_match_its_draw_is_refused(sweep, tmp_path, capsys):
    folder = _copy(sweep[0], tmp_path)
    df = pd.read_parquet(folder / "results.parquet")
    df.loc[(df["trial"] == 2) & (df["supervisor"] == "proposed"), "x1"] += 1.0
    df.to_parquet(folder / "results.parquet")
    with pytest.raises(ValueError, match="does not start where the sweep drew it"):
        replay_scenario(folder, 2, "proposed")
    assert replay_scenario(folder, 2, "baseline").followers[0].pose[0] == df.loc[
        (df["trial"] == 2) & (df["supervisor"] == "baseline"), "x1"].iloc[0]


def test_not_a_sweep_and_a_users_output_folder_are_exit_2(sweep, tmp_path, capsys):
    code, _, err = run_main(["replay", str(tmp_path), "--trial", "0"], capsys)
    assert code == 2 and "sweep.json: not found" in err
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    code, _, err = run_main(["replay", str(sweep[0]), "--trial", "0", "--supervisor", "proposed", "--out", str(mine)],
                            capsys)
    assert code == 2 and err.count("\n") == 1 and (mine / "notes.txt").read_text() == "mine"


def test_a_sweep_of_a_built_in_without_the_recorded_base_still_replays(tmp_path):
    """Folders of sweeps written before the base scenario was recorded: a built-in base is found by its fingerprint."""
    spec = SweepSpec(fm.load_scenario("paper").with_options(duration=5.0), trials=3, seed=2,
                     supervisors=("proposed",), chunk=3)
    df = run_sweep(spec, tmp_path / "sw")
    _edit(tmp_path / "sw" / "sweep.json", base_scenario_toml=None)
    for _, row in df.iterrows():
        _check_row(fm.replay_trial(tmp_path / "sw", int(row["trial"])), row)


def test_a_sweep_of_scenario_files_replays_each_scenario(tmp_path):
    files = [Path(__file__).parents[1] / "src/formation/scenarios" / f for f in ("case1.toml", "figure6.toml")]
    scenarios = [fm.load_scenario(f).with_options(duration=6.0) for f in files]
    df = run_scenarios(scenarios, ("baseline", "proposed"), tmp_path / "sw")
    for _, row in df.iterrows():
        run = fm.replay_trial(tmp_path / "sw", int(row["trial"]), row["supervisor"])
        assert run.scenario_name == row["scenario"]
        _check_row(run, row)
    with pytest.raises(ValueError, match=r"expected 0 \.\.\. 1 \(the sweep's scenarios\), got 2"):
        fm.replay_trial(tmp_path / "sw", 2, "proposed")
