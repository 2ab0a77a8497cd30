"""Sweeps with levels (``[[draw.levels]]``): every level on the same starts, each as its own scenario would run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import formation as fm
from formation.params import ControlParams
from formation.report import write_report
from formation.sweep import (
    Draw,
    Level,
    SweepSpec,
    draw_trials,
    load_sweep_spec,
    replay_trial,
    run_sweep,
    summarize,
    trial_seeds,
)
from formation.uncertainty import CommParams, NoiseParams

SUPS = ("proposed", "proposed+filter")
LEVELS = (
    Level(name="exact"),
    Level(noise=NoiseParams(position=0.1, heading=0.02, clip=3.0)),
    Level(comm=CommParams(delay=0.1)),
    Level(control=ControlParams(vr="sliding")),
)
DRAWS = 3
METRICS = ["contact", "min_distance", "reached", "switches", "interventions", "formation_error_final_max",
           "path_length"]


@pytest.fixture(scope="module")
def base() -> fm.Scenario:
    sc = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains())
    return sc.with_options(dt=0.05, duration=6.0)


@pytest.fixture(scope="module")
def spec(base) -> SweepSpec:
    return SweepSpec(base, trials=DRAWS * len(LEVELS), seed=3, supervisors=SUPS, chunk=5,
                     draw=Draw(levels=LEVELS))


@pytest.fixture(scope="module")
def out(spec, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("levels")
    run_sweep(spec, folder)
    return folder


@pytest.fixture(scope="module")
def rows(out) -> pd.DataFrame:
    return pd.read_parquet(out / "results.parquet")


def test_every_level_runs_the_same_starts_with_its_own_noise_seed(spec, rows):
    starts = [c for c in rows.columns if c[0] in "xy" and c[1:].isdigit()]
    for sup in SUPS:
        g = rows[rows["supervisor"] == sup].sort_values("trial")
        assert g["level"].tolist() == [k % len(LEVELS) for k in range(spec.trials)]
        assert g["level_name"].tolist() == [LEVELS[k % len(LEVELS)].label for k in range(spec.trials)]
        for d in range(DRAWS):
            block = g[g["trial"] // len(LEVELS) == d]
            assert (block[starts].to_numpy() == block[starts].to_numpy()[0]).all()  # one start, every level
        assert g["seed"].tolist() == trial_seeds(spec.seed, spec.trials).tolist()  # each trial its own seed
        assert g["messages_dropped"].dtype == np.int64  # 0 where a level has no [comm]
    # the starts of draw d are trial d's of the same spec without levels
    plain = draw_trials(dataclasses.replace(spec, draw=Draw(), trials=DRAWS))
    for k, d in enumerate(draw_trials(spec)):
        assert np.array_equal(d.starts, plain[k // len(LEVELS)].starts)
        assert d.level == k % len(LEVELS) and d.setting is LEVELS[k % len(LEVELS)]


def test_a_level_runs_as_its_own_scenario(spec, rows, base, tmp_path):
    """Each row is the run of the base scenario with the level's tables and the trial's start and seed."""
    for k in (1, 2, 3, 6):  # noise, delay, sliding, and a second start
        level = LEVELS[k % len(LEVELS)]
        d = draw_trials(spec, [k])[0]
        sc = fm.sweep.trial_scenario(base, d)
        assert (sc.noise, sc.comm, sc.control) == (level.apply(base).noise, level.apply(base).comm,
                                                 level.apply(base).control)
        if level.noise is not None:
            sc = dataclasses.replace(sc, noise=sc.noise.replace(seed=int(trial_seeds(spec.seed, [k])[0])))
        alone = fm.sweep.run_scenarios([sc], ["proposed"], tmp_path / str(k)).iloc[0]
        row = rows[(rows["supervisor"] == "proposed") & (rows["trial"] == k)].iloc[0]
        assert alone[METRICS].tolist() == row[METRICS].tolist()


def test_levels_change_what_they_say_and_the_exact_level_is_the_plain_sweep(spec, rows, tmp_path):
    """The exact level's rows are a sweep without levels on the same starts; the others differ from it."""
    g = rows[rows["supervisor"] == "proposed"].set_index("trial")
    plain = run_sweep(dataclasses.replace(spec, draw=Draw(), trials=DRAWS, supervisors=("proposed",)),
                      tmp_path / "plain").set_index("trial")
    for d in range(DRAWS):
        exact = g.loc[d * len(LEVELS)]
        assert exact[METRICS].tolist() == plain.loc[d, METRICS].tolist()
        for lv in range(1, len(LEVELS)):
            assert g.loc[d * len(LEVELS) + lv, "path_length"] != exact["path_length"]
    assert "level" not in plain.columns


def test_rows_do_not_depend_on_the_chunks_and_a_trial_replays(spec, rows, out, tmp_path):
    other = run_sweep(dataclasses.replace(spec, chunk=spec.trials), tmp_path / "one")
    pd.testing.assert_frame_equal(other[rows.columns], rows, check_like=False)
    for k in (1, 5):
        run = replay_trial(out, k, "proposed+filter")
        row = rows[(rows["supervisor"] == "proposed+filter") & (rows["trial"] == k)].iloc[0]
        assert run.summary["switches"] == row["switches"]
        assert min(run.summary["min_distance"].values()) == pytest.approx(row["min_distance"], abs=1e-8)
    record = json.loads((out / "sweep.json").read_text())
    assert [lv["name"] for lv in record["draw"]["levels"]] == [lv.name for lv in LEVELS]


def test_the_fingerprint_without_levels_is_as_before(spec):
    """A spec without levels hashes what it did before levels existed: ``levels`` is not in the draw's repr."""
    assert "levels" not in repr(Draw())
    assert dataclasses.replace(spec, draw=Draw()).fingerprint() != spec.fingerprint()


def test_summary_and_report_are_per_level(rows, out):
    lines = summarize(rows)
    assert len(lines) == len(SUPS) * len(LEVELS)
    assert lines[0].startswith("proposed [exact]") and f"({DRAWS} trials)" in lines[0]
    files = write_report(out)
    assert out / "report-levels.png" in files
    md = (out / "report.md").read_text()
    assert "## Per level" in md and "report-levels.png" in md and "each on the same 3 starts" in md
    assert md.count("| noise position=0.1, heading=0.02, clip=3 |") == len(SUPS)


def test_a_spec_file_puts_a_level_over_the_base_tables(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('scenario = "paper-robust"\ntrials = 4\nseed = 1\nsupervisors = ["proposed"]\n'
                    '[[draw.levels]]\nname = "as paper-robust"\n'
                    '[[draw.levels]]\nnoise = { position = 0.1 }\ncomm = { delay = 0.0 }\n')
    spec = load_sweep_spec(path)
    base = spec.base
    high = spec.draw.levels[1]
    assert high.noise == base.noise.replace(position=0.1)  # heading, clip and seed kept from the base
    assert high.comm == CommParams() and high.disturbance is None
    assert [sc.noise.position for _, sc in spec.bases()] == [base.noise.position, 0.1]


@pytest.mark.parametrize(("text", "message"), [
    ('[[draw.levels]]\nnoise = { positon = 0.05 }\n', "draw.levels[0].noise.positon: unknown key; did you mean "
                                                     "'position'?"),
    ('[[draw.levels]]\nnoise = { position = -1 }\n', "draw.levels[0].noise.position: expected a value >= 0"),
    ('[[draw.levels]]\nrobot = { D = 1 }\n', "draw.levels[0].robot: unknown key"),
    ('[draw]\nlevels = 3\n', "draw.levels: expected a non-empty list of level tables"),
    ('[[draw.levels]]\n[[draw.levels]]\n', "draw.levels[1]: the same label as levels[0]"),
    ('dt = 0.05\n[draw]\nvr = [0.5, 38.0]\n[[draw.levels]]\nname = "a"\n[[draw.levels]]\n'
     'control = { vr = "sliding", eta = 1.0, layer = 0.5 }\n',
     "draw.vr: expected (k + eta / layer) x dt < 2"),
    ('[[draw.levels]]\nname = "a"\n[[draw.levels]]\nname = "b"\n[[draw.levels]]\nname = "c"\n',
     "trials: expected a multiple of the 3 levels"),
    ('supervisors = ["proposed+filter"]\n[supervisor.filter]\nregion = "auto"\n[[draw.levels]]\n'
     'noise = { position = 0.05 }\n', "at draw.levels[0] (supervisor.filter.region"),
])
def test_bad_levels_are_one_line(tmp_path, text, message):
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "paper"\ntrials = 4\nseed = 1\n{text}')
    with pytest.raises(fm.ScenarioError) as err:
        load_sweep_spec(path)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_readme_tour_runs_whole_levels() -> None:
    """README's quick look at ``paper-uncertainty``: its trials are whole levels, as many starts as it says."""
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    m = re.search(r"formation sweep paper-uncertainty --trials (\d+) .*\n.*: (\d+) starts at each of (\d+) levels",
                  readme)
    assert m is not None
    trials, starts, levels = (int(g) for g in m.groups())
    spec = load_sweep_spec("paper-uncertainty")
    assert len(spec.draw.levels) == levels and trials == starts * levels
    laws = {lv.control.vr if lv.control is not None else "linear" for lv in spec.draw.levels}
    assert laws == {"linear", "sliding"}
    assert all(lv.noise is None or lv.noise.clip > 0 for lv in spec.draw.levels)  # bounded noise


def test_columns_of_some_levels_are_whole_across_chunks(base, tmp_path) -> None:
    """A level with [comm] and one without, one trial a chunk: ``messages_dropped`` stays an integer column (0 where
    nothing was sent late or lost), as with the levels in one chunk."""
    levels = (Level(name="exact"), Level(comm=CommParams(drop=0.3)))
    spec = SweepSpec(base.with_options(duration=1.0), trials=4, seed=3, supervisors=("proposed",), chunk=1,
                     draw=Draw(levels=levels))
    one = run_sweep(spec, tmp_path / "one")
    whole = run_sweep(dataclasses.replace(spec, chunk=4), tmp_path / "whole")
    assert one["messages_dropped"].dtype == np.int64
    pd.testing.assert_frame_equal(one, whole)
    assert (one.loc[one["level"] == 0, "messages_dropped"] == 0).all()
    assert (one.loc[one["level"] == 1, "messages_dropped"] > 0).all()


def test_an_environment_refuses_levels_in_one_line() -> None:
    pytest.importorskip("gymnasium")
    from formation.envs import FollowerEnv

    with pytest.raises(ValueError, match=r"starts: expected a formation\.Draw without levels") as err:
        FollowerEnv(scenario="paper", starts=Draw(levels=LEVELS))
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=r"levels: expected a tuple of formation\.sweep\.Level"):
        Draw(levels=LEVELS[0])  # type: ignore[arg-type]
