"""Sweeps (formation.sweep): reproducible, chunk- and executor-independent, resumable."""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np
import pandas as pd
import pytest

import formation as fm
from formation.sampling import trial_starts
from formation.sweep import RESULT_COLUMNS, SweepSpec, chunk_path, draw_starts, run_sweep, trial_seeds

SUPS = ("vr-only", "baseline", "proposed")
TRIALS = 20


@pytest.fixture(scope="module")
def base() -> fm.Scenario:
    """The paper scenario with the library's default gains, 15 s at dt = 0.05 (some trials reach formation)."""
    sc = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains())
    return sc.with_options(dt=0.05, duration=15.0)


@pytest.fixture(scope="module")
def spec(base) -> SweepSpec:
    return SweepSpec(base, trials=TRIALS, seed=7, supervisors=SUPS, chunk=5)


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory) -> pd.DataFrame:
    """The in-process sweep with chunks of 5."""
    return run_sweep(spec, tmp_path_factory.mktemp("ref"))


def test_rows_and_columns(reference, spec):
    assert len(reference) == TRIALS * len(SUPS)
    n = len(spec.base.followers)
    starts = [f"{a}{k}" for k in range(1, n + 1) for a in ("x", "y", "theta")]
    assert list(reference.columns) == [*RESULT_COLUMNS, *starts]
    assert not reference.duplicated(["supervisor", "trial"]).any()
    expected = pd.DataFrame(
        [(s, t) for s in sorted(SUPS) for t in range(TRIALS)], columns=["supervisor", "trial"]
    )
    pd.testing.assert_frame_equal(reference[["supervisor", "trial"]], expected, check_dtype=False)
    assert (reference["steps"] == spec.base.sim.steps).all()
    assert (reference["scenario"] == "paper").all()
    # time_to_formation is NaN exactly when not reached
    assert (reference["time_to_formation"].isna() == ~reference["reached"]).all()
    # the same starts for every supervisor
    by = {s: g.reset_index(drop=True) for s, g in reference.groupby("supervisor")}
    for s in SUPS:
        pd.testing.assert_frame_equal(by[s][["trial", "seed", *starts]], by[SUPS[0]][["trial", "seed", *starts]])


def test_same_seed_same_rows(reference, spec, tmp_path):
    again = run_sweep(spec, tmp_path)
    pd.testing.assert_frame_equal(again, reference)
    on_disk = pd.read_parquet(tmp_path / "results.parquet")
    pd.testing.assert_frame_equal(on_disk, reference)


def test_other_seed_other_starts(spec):
    other = dataclasses.replace(spec, seed=8)
    assert not np.allclose(draw_starts(other), draw_starts(spec))


def test_chunk_size_does_not_matter(reference, spec, tmp_path):
    whole = run_sweep(dataclasses.replace(spec, chunk=20), tmp_path)
    pd.testing.assert_frame_equal(whole, reference)
    uneven = draw_starts(dataclasses.replace(spec, chunk=7))
    np.testing.assert_array_equal(uneven, draw_starts(spec))


def test_trial_draw_is_its_own(spec):
    seeds = trial_seeds(spec.seed, spec.trials)
    assert len(set(seeds.tolist())) == spec.trials and (seeds >= 0).all()
    assert np.array_equal(trial_seeds(spec.seed, 5), seeds[:5])  # prefix of a longer spawn
    all_starts = draw_starts(spec)
    np.testing.assert_array_equal(draw_starts(spec, [13]), all_starts[13:14])
    one = trial_starts(spec.base, np.random.default_rng(int(seeds[13])), radius=spec.radius)
    np.testing.assert_array_equal(one, all_starts[13])
    ref = np.asarray(spec.base.reference.pose[:2])
    r = np.linalg.norm(all_starts[..., :2] - ref, axis=-1)
    assert ((r >= spec.radius[0]) & (r <= spec.radius[1])).all()
    assert (np.abs(all_starts[..., 2]) <= np.pi).all()
    p = np.concatenate([np.broadcast_to(ref, (spec.trials, 1, 2)), all_starts[..., :2]], axis=1)
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + np.eye(p.shape[1]) * 1e9
    assert (d >= 2 * spec.base.robot.D).all()


def test_processes_equal_inprocess(reference, spec, tmp_path):
    df = run_sweep(spec, tmp_path, executor="processes", workers=2)
    pd.testing.assert_frame_equal(df, reference)


def test_resume_recomputes_only_missing_chunk(reference, spec, tmp_path):
    run_sweep(spec, tmp_path)
    paths = [chunk_path(tmp_path, s, c) for s in SUPS for c in range(spec.chunks)]
    assert all(p.exists() for p in paths) and len(paths) == len(SUPS) * 4
    old = {p: p.stat().st_mtime_ns for p in paths}
    gone = chunk_path(tmp_path, "baseline", 2)
    gone.unlink()
    time.sleep(0.01)
    seen = []
    df = run_sweep(spec, tmp_path, resume=True, progress=lambda done, total: seen.append((done, total)))
    assert gone.exists()
    assert all(p.stat().st_mtime_ns == old[p] for p in paths if p != gone)
    pd.testing.assert_frame_equal(df, reference)
    merged = pd.read_parquet(tmp_path / "results.parquet")
    assert not merged.duplicated(["supervisor", "trial"]).any()
    assert len(merged) == TRIALS * len(SUPS)
    total = TRIALS * len(SUPS)
    assert seen == [(total - 5, total), (total, total)]
    assert not [f for f in os.listdir(tmp_path / "chunks") if not f.endswith(".parquet")]  # no temp files


def test_resume_refuses_other_spec(spec, tmp_path):
    run_sweep(dataclasses.replace(spec, trials=5), tmp_path)
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(spec, tmp_path, resume=True)


def test_rows_agree_with_single_runs(reference, spec):
    n = len(spec.base.followers)
    picked = []
    for _, g in reference.groupby("supervisor"):
        picked += [g[g["reached"]].index[0], g[g["contact"]].index[0], g["switches"].idxmax(), g.index[0]]
    rows = reference.loc[sorted(set(picked))]
    assert rows["reached"].any() and rows["contact"].any() and (rows["switches"] > 0).any()
    for _, row in rows.iterrows():
        followers = tuple(
            dataclasses.replace(f, pose=(row[f"x{k}"], row[f"y{k}"], row[f"theta{k}"]))
            for k, f in enumerate(spec.base.followers, start=1)
        )
        assert len(followers) == n
        res = fm.simulate(dataclasses.replace(spec.base, followers=followers), row["supervisor"])
        s = res.summary
        assert bool(row["contact"]) == s["contact"]
        assert row["min_distance"] == pytest.approx(s["min_distance_overall"], abs=1e-8)
        assert s["min_distance"][row["min_distance_pair"]] == pytest.approx(row["min_distance"], abs=1e-8)
        assert int(row["switches"]) == s["switches"]
        assert bool(row["reached"]) == s["reached"]
        assert int(row["events"]) == s["events"]
        assert row["path_length"] == pytest.approx(sum(s["path_length"].values()), abs=1e-6)
        assert row["control_effort"] == pytest.approx(sum(s["control_effort"].values()), abs=1e-6)
        assert row["formation_error_final_max"] == pytest.approx(
            max(s["formation_error_final"].values()), abs=1e-8
        )
        ttf = [v for v in s["time_to_formation"].values()]
        if s["reached"]:
            assert row["time_to_formation"] == pytest.approx(max(ttf), abs=1e-8)
        else:
            assert np.isnan(row["time_to_formation"])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"trials": 0}, "trials"),
        ({"chunk": 0}, "chunk"),
        ({"seed": -1}, "seed"),
        ({"supervisors": ("nope",)}, "unknown supervisor"),
        ({"supervisors": ("proposed", "proposed")}, "repeat"),
        ({"supervisors": ()}, "at least one"),
        ({"radius": (40.0, 10.0)}, "radius"),
    ],
)
def test_bad_spec(base, kw, match):
    with pytest.raises(ValueError, match=match):
        SweepSpec(base, **{"trials": 3, "seed": 0, **kw})


def test_bad_executor(spec, tmp_path):
    with pytest.raises(ValueError, match="executor"):
        run_sweep(spec, tmp_path, executor="mpi")
    with pytest.raises(ValueError, match="workers"):
        run_sweep(spec, tmp_path, executor="processes", workers=0)


def test_annulus_too_small(base):
    with pytest.raises(ValueError, match="widen the annulus"):
        trial_starts(base, np.random.default_rng(0), radius=(0.0, 1.0), max_draws=50)
