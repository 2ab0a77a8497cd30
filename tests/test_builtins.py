"""The scenarios and sweep specs shipped with the package run by name, from any folder.

What is shipped is read from the package's folders here (``formation/scenarios/*.toml``,
``formation/scenarios/sweeps/*.toml``) and compared with what ``formation scenarios``
lists and what the names load.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

import formation as fm
from _main import run_main as run
from formation.sweep import is_sweep_spec, load_sweep_spec

PACKAGE = Path(fm.__file__).parent / "scenarios"
SCENARIO_FILES = sorted(PACKAGE.glob("*.toml"))
SPEC_FILES = sorted((PACKAGE / "sweeps").glob("*.toml"))


def _listing(out: str) -> dict[str, dict[str, str]]:
    """``formation scenarios``'s output: {section title: {name: description}}."""
    sections: dict[str, dict[str, str]] = {}
    for line in out.splitlines():
        if not line.startswith(" "):
            title = line.rstrip(":")
            sections[title] = {}
        else:
            name, desc = line.strip().split(None, 1)
            sections[title][name] = desc
    return sections


def test_scenarios_lists_every_shipped_file_with_its_first_line(capsys):
    code, out, err = run(["scenarios"], capsys)
    assert (code, err) == (0, "")
    listed = _listing(out)
    assert list(listed) == ["scenarios (formation run NAME)", "sweep specs (formation sweep NAME)"]
    for files, names in ((SCENARIO_FILES, listed["scenarios (formation run NAME)"]),
                         (SPEC_FILES, listed["sweep specs (formation sweep NAME)"])):
        assert len(files) >= 8 and sorted(names) == sorted(p.stem for p in files)
        for p in files:
            first = p.read_text(encoding="utf-8").splitlines()[0]
            assert first.startswith("# ") and names[p.stem] == first[2:].strip()


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=[p.stem for p in SCENARIO_FILES])
def test_every_scenario_loads_by_name_as_its_file(path):
    by_name, by_file = fm.load_scenario(path.stem), fm.load_scenario(path)
    assert by_name.source == path.stem and replace(by_name, source="") == replace(by_file, source="")


@pytest.mark.parametrize("path", SPEC_FILES, ids=[p.stem for p in SPEC_FILES])
def test_every_spec_loads_by_name_and_names_a_built_in_scenario(path):
    assert is_sweep_spec(path.stem)
    spec = load_sweep_spec(path.stem)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert (spec.trials, spec.seed) == (data["trials"], data["seed"])
    assert data["scenario"] in fm.builtin_scenarios()  # a name, so that it resolves wherever the package is


def test_a_scenario_name_is_not_a_spec():
    assert not is_sweep_spec("figure6") and not is_sweep_spec("paper")


def test_run_figure6_by_name_from_an_empty_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["run", "figure6", "--out", "f6", "--no-figures"], capsys)
    assert code == 0, err
    summary = json.loads((tmp_path / "f6" / "summary.json").read_text())
    assert summary["scenario"] == "figure6" and summary["supervisor"] == "proposed"


def test_sweep_paper_10k_by_name_from_an_empty_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["sweep", "paper-10k", "--trials", "2", "--supervisors", "proposed", "--no-progress"],
                         capsys)
    assert code == 0, err
    folder = tmp_path / "out" / "sweep-paper-10k"  # the default folder is named after the spec
    spec = tomllib.loads((PACKAGE / "sweeps" / "paper-10k.toml").read_text(encoding="utf-8"))
    record = json.loads((folder / "sweep.json").read_text())
    assert (record["kind"], record["scenario"], record["seed"], record["trials"]) == (
        "random", spec["scenario"], spec["seed"], 2)
    assert (record["duration"], record["dt"]) == (spec["duration"], spec["dt"])
    df = pd.read_parquet(folder / "results.parquet")
    assert list(df["trial"]) == [0, 1] and set(df["supervisor"]) == {"proposed"}


def test_a_file_of_that_name_is_read_as_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("paper-10k").write_text('scenario = "paper"\ntrials = 3\nseed = 7\n')
    spec = load_sweep_spec("paper-10k")
    assert (spec.trials, spec.seed) == (3, 7)


def test_an_unknown_name_lists_the_specs_and_scenarios(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["sweep", "paper-10K"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("formation: paper-10K: no such file, built-in sweep spec or built-in scenario")
    assert "sweep specs: circles, city-block, corridor, field, paper-10k, " in err and "scenarios: case1, " in err
    assert not list(tmp_path.iterdir())
