"""Sweeps (formation.sweep): reproducible, chunk- and executor-independent, resumable."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import formation as fm
from formation.sampling import trial_starts
from formation.sweep import (
    EXECUTORS,
    RESULT_COLUMNS,
    Dask,
    Draw,
    Executor,
    InProcess,
    Processes,
    SweepSpec,
    chunk_path,
    draw_starts,
    draw_trials,
    get_executor,
    run_scenarios,
    run_sweep,
    trial_seeds,
)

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
    offsets = [f"{a}{k}" for k in range(1, n + 1) for a in ("r", "l")]
    assert list(reference.columns) == [*RESULT_COLUMNS, "x0", "y0", "theta0", *starts, *offsets, "kx", "ky", "a1", "a2"]
    # nothing but the starts drawn: the base's reference start, offsets and gains in every row
    assert (reference[["x0", "y0", "theta0"]].to_numpy() == spec.base.reference.pose).all()
    assert (reference[offsets].to_numpy() == np.ravel([f.offset for f in spec.base.followers])).all()
    assert (reference[["kx", "ky", "a1", "a2"]].to_numpy() == [*spec.base.gains.vr, *spec.base.gains.ll]).all()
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
    one = trial_starts(spec.base, np.random.default_rng(int(seeds[13])), radius=spec.draw.radius)
    np.testing.assert_array_equal(one, all_starts[13])
    ref = np.asarray(spec.base.reference.pose[:2])
    r = np.linalg.norm(all_starts[..., :2] - ref, axis=-1)
    assert ((r >= spec.draw.radius[0]) & (r <= spec.draw.radius[1])).all()
    assert (np.abs(all_starts[..., 2]) <= np.pi).all()
    p = np.concatenate([np.broadcast_to(ref, (spec.trials, 1, 2)), all_starts[..., :2]], axis=1)
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + np.eye(p.shape[1]) * 1e9
    assert (d >= 2 * spec.base.robot.D).all()


def test_processes_equal_inprocess(reference, spec, tmp_path):
    df = run_sweep(spec, tmp_path, executor="processes", workers=2)
    pd.testing.assert_frame_equal(df, reference)


def test_executor_objects_equal_inprocess(reference, spec, tmp_path):
    """An Executor object gives the rows of its name; sweep.json records its name and workers."""
    df = run_sweep(spec, tmp_path / "p", executor=Processes(workers=2))
    pd.testing.assert_frame_equal(df, reference)
    rec = json.loads((tmp_path / "p" / "sweep.json").read_text())
    assert rec["executor"] == "processes" and rec["workers"] == 2
    pd.testing.assert_frame_equal(run_sweep(spec, tmp_path / "i", executor=InProcess()), reference)


def test_get_executor_maps_the_names():
    assert isinstance(get_executor("inprocess"), InProcess)
    ex = get_executor("processes", workers=3)
    assert isinstance(ex, Processes) and ex.workers == 3
    ex = get_executor("dask", workers=2, scheduler="tcp://127.0.0.1:1")
    assert isinstance(ex, Dask) and (ex.workers, ex.scheduler) == (2, "tcp://127.0.0.1:1")
    assert all(isinstance(get_executor(n), Executor) for n in EXECUTORS)
    with pytest.raises(ValueError, match="executor: expected one of inprocess, processes, dask, got 'mpi'"):
        get_executor("mpi")
    with pytest.raises(ValueError, match="workers: expected a positive integer, got 0"):
        Processes(workers=0)


def test_executor_object_takes_no_workers(spec, tmp_path):
    with pytest.raises(ValueError, match="workers: only with an executor name"):
        run_sweep(spec, tmp_path, executor=Processes(workers=2), workers=2)
    with pytest.raises(ValueError, match="scheduler: only with an executor name"):
        run_sweep(spec, tmp_path, executor=Dask(), scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ValueError, match="executor: expected one of"):
        run_sweep(spec, tmp_path, executor=3)
    assert not tmp_path.joinpath("sweep.json").exists()


@pytest.mark.skipif(multiprocessing.get_start_method() != "fork", reason="a patch reaches forked workers only")
@pytest.mark.parametrize("how", ["raises", "dies"])
def test_failed_chunk_in_a_worker_ends_the_run(spec, tmp_path, monkeypatch, how):
    """A chunk that raises re-raises its error here; a worker that dies is BrokenProcessPool; no worker is left."""
    from concurrent.futures.process import BrokenProcessPool

    import formation.sweep.processes as processes

    real = processes.run_chunk

    def bad(task):
        if task.trials[0] == 5:
            if how == "dies":
                os._exit(7)
            raise ZeroDivisionError("boom")
        return real(task)

    monkeypatch.setattr(processes, "run_chunk", bad)
    before = set(multiprocessing.active_children())
    with pytest.raises(ZeroDivisionError if how == "raises" else BrokenProcessPool):
        run_sweep(spec, tmp_path, executor="processes", workers=2)
    assert set(multiprocessing.active_children()) <= before  # the workers are ended, none left behind
    assert not (tmp_path / "results.parquet").exists()


def test_resume_recomputes_only_missing_chunk(reference, spec, tmp_path):
    run_sweep(spec, tmp_path)
    paths = [chunk_path(tmp_path, s, c) for s in SUPS for c in range(spec.chunks)]
    assert all(p.exists() for p in paths) and len(paths) == len(SUPS) * 4
    old = 1_000_000_000_000_000_000  # a past time stamp (ns) no rewrite can give a chunk: never a wait for the clock
    for p in paths:
        os.utime(p, ns=(old, old))
    gone = chunk_path(tmp_path, "baseline", 2)
    gone.unlink()
    seen = []
    df = run_sweep(spec, tmp_path, resume=True, progress=lambda done, total: seen.append((done, total)))
    assert gone.exists()
    assert all(p.stat().st_mtime_ns == old for p in paths if p != gone)  # the others were not rewritten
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
        ({"draw": {"offsets": (((10.0, 10.0),),)}}, r"draw.offsets\[0\]: expected 2 \[r, l\] pairs"),
        ({"draw": {"offsets": (((10.0, 10.0), (-10.0, 0.0)),)}}, r"draw.offsets\[0\]: expected l > 0"),
        ({"draw": {"vr": (0.5, 50.0)}}, r"draw.vr: expected max gain x dt < 2"),
    ],
)
def test_bad_spec(base, kw, match):
    if "draw" in kw:
        kw = {"draw": Draw(**kw["draw"])}
    with pytest.raises(ValueError, match=match):
        SweepSpec(base, **{"trials": 3, "seed": 0, **kw})


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"radius": (40.0, 10.0)}, "radius"),
        ({"radius": (-1.0, 10.0)}, "radius"),
        ({"radius": (1.0, float("inf"))}, "radius"),
        ({"heading": (1.0, -1.0)}, "heading: expected finite min <= max"),
        ({"vr": (0.0, 1.0)}, "vr: expected gains > 0"),
        ({"ll": (2.0, 1.0)}, "ll: expected finite min <= max"),
        ({"ll": 3.0}, "ll: expected a range"),
        ({"offsets": ((),)}, r"offsets\[0\]: expected a list of \[r, l\] pairs, got an empty list"),
        ({"offsets": ((1.0, 2.0),)}, r"offsets\[0\]: expected a list of \[r, l\] pairs"),
    ],
)
def test_bad_draw(kw, match):
    with pytest.raises(ValueError, match=match):
        Draw(**kw)


def test_bad_executor(spec, tmp_path):
    with pytest.raises(ValueError, match="executor"):
        run_sweep(spec, tmp_path, executor="mpi")
    with pytest.raises(ValueError, match="workers"):
        run_sweep(spec, tmp_path, executor="processes", workers=0)


def test_annulus_too_small(base):
    with pytest.raises(ValueError, match="widen the annulus"):
        trial_starts(base, np.random.default_rng(0), radius=(0.0, 1.0), max_draws=50)


OFFSET_SETS = (((10.0, 10.0), (-10.0, 1.0)), ((-10.0, 10.0), (10.0, 2.0)), ((0.0, 12.0), (0.0, 24.0)))


@pytest.fixture(scope="module")
def drawn(base, tmp_path_factory) -> tuple[SweepSpec, pd.DataFrame]:
    """A sweep that draws headings, offsets and both gains."""
    draw = Draw(radius=(12.0, 30.0), heading=(-0.5, 0.5), offsets=OFFSET_SETS, vr=(0.5, 2.0), ll=(0.5, 1.5))
    sp = SweepSpec(base, trials=12, seed=11, supervisors=("proposed", "baseline"), draw=draw, chunk=5)
    return sp, run_sweep(sp, tmp_path_factory.mktemp("drawn"))


def test_drawn_values_are_in_their_ranges(drawn):
    sp, df = drawn
    sets = {tuple(np.ravel(o)) for o in OFFSET_SETS}
    got = {tuple(r) for r in df[["r1", "l1", "r2", "l2"]].to_numpy()}
    assert got <= sets and len(got) > 1  # every row one of the sets, and more than one set used
    gains = df[["kx", "ky", "a1", "a2"]].to_numpy()
    assert ((gains[:, :2] >= 0.5) & (gains[:, :2] <= 2.0)).all()
    assert ((gains[:, 2:] >= 0.5) & (gains[:, 2:] <= 1.5)).all()
    assert len(np.unique(gains[:, 0])) == sp.trials  # drawn per trial
    rel = df[["theta1", "theta2"]].to_numpy() - df[["theta0"]].to_numpy()
    assert (np.abs(rel) <= 0.5).all()
    r = np.hypot(df["x1"] - df["x0"], df["y1"] - df["y0"])
    assert ((r >= 12.0) & (r <= 30.0)).all()
    # the same draw under every supervisor
    cols = ["trial", "seed", "x1", "y1", "theta1", "r1", "l1", "r2", "l2", "kx", "ky", "a1", "a2"]
    by = [g[cols].reset_index(drop=True) for _, g in df.groupby("supervisor")]
    pd.testing.assert_frame_equal(by[0], by[1])


def test_more_draws_keep_the_same_starts(drawn, base):
    """Starts come first from a trial's generator: drawing offsets and gains too leaves them unchanged."""
    sp, _ = drawn
    starts_only = dataclasses.replace(sp, draw=Draw(radius=sp.draw.radius, heading=sp.draw.heading))
    np.testing.assert_array_equal(draw_starts(sp), draw_starts(starts_only))
    again = draw_trials(sp, [3, 4])
    first = draw_trials(sp)
    for a, b in zip(again, first[3:5], strict=True):
        np.testing.assert_array_equal(a.offsets, b.offsets)
        np.testing.assert_array_equal(a.k_vr, b.k_vr)


def test_drawn_rows_are_single_runs_with_those_values(drawn):
    """A row is what one run of the base with that row's starts, offsets and gains gives."""
    sp, df = drawn
    for _, row in df.iloc[[0, 5, 13, 20]].iterrows():
        followers = tuple(
            dataclasses.replace(
                f, pose=(row[f"x{k}"], row[f"y{k}"], row[f"theta{k}"]), offset=(row[f"r{k}"], row[f"l{k}"])
            )
            for k, f in enumerate(sp.base.followers, start=1)
        )
        gains = fm.Gains(vr=(row["kx"], row["ky"]), ll=(row["a1"], row["a2"]))
        sc = dataclasses.replace(sp.base, followers=followers, gains=gains)
        s = fm.simulate(sc, row["supervisor"]).summary
        assert row["min_distance"] == pytest.approx(s["min_distance_overall"], abs=1e-8)
        assert int(row["switches"]) == s["switches"] and bool(row["reached"]) == s["reached"]
        assert row["control_effort"] == pytest.approx(sum(s["control_effort"].values()), abs=1e-6)


def test_sweep_json_records_spec_and_chunk_times(drawn, tmp_path):
    sp, _ = drawn
    run_sweep(sp, tmp_path)
    rec = json.loads((tmp_path / "sweep.json").read_text())
    assert rec["kind"] == "random" and rec["trials"] == 12 and rec["seed"] == 11
    assert rec["draw"]["offsets"] == [[list(o) for o in g] for g in OFFSET_SETS]
    assert rec["draw"]["vr"] == [0.5, 2.0] and rec["D"] == sp.base.robot.D
    assert sorted(rec["chunk_seconds"]) == [f"{s}-{c:05d}" for s in ("baseline", "proposed") for c in range(3)]
    assert all(v > 0 for v in rec["chunk_seconds"].values()) and rec["wall_seconds"] > 0


def test_files_get_the_usual_permissions(spec, tmp_path):
    old = os.umask(0o022)
    try:
        run_sweep(dataclasses.replace(spec, trials=2), tmp_path)
    finally:
        os.umask(old)
    for p in [tmp_path / "results.parquet", tmp_path / "sweep.json", chunk_path(tmp_path, "proposed", 0)]:
        assert p.stat().st_mode & 0o777 == 0o644, p


def test_run_scenarios_rows_are_single_runs(tmp_path):
    scenarios = [fm.load_scenario(n).with_options(duration=12.0)
                 for n in ("case1", "figure6")]
    df = run_scenarios(scenarios, ("baseline", "proposed"), tmp_path)
    assert len(df) == 4 and list(df["scenario"]) == ["case1", "figure6"] * 2
    assert list(df["trial"]) == [0, 1, 0, 1]
    for _, row in df.iterrows():
        sc = scenarios[int(row["trial"])]
        s = fm.simulate(sc, row["supervisor"]).summary
        assert row["min_distance"] == pytest.approx(s["min_distance_overall"], abs=1e-9)
        assert int(row["switches"]) == s["switches"] and bool(row["contact"]) == s["contact"]
        assert row["x1"] == sc.followers[0].pose[0]
    rec = json.loads((tmp_path / "sweep.json").read_text())
    assert rec["kind"] == "scenarios" and rec["scenarios"] == ["case1", "figure6"]
    again = run_scenarios(scenarios, ("baseline", "proposed"), tmp_path, resume=True)
    pd.testing.assert_frame_equal(again, df)
    with pytest.raises(ValueError, match="different sweep"):
        run_scenarios(scenarios[:1], ("baseline",), tmp_path, resume=True)


SWEEP_EXAMPLES = sorted((Path(fm.__file__).parent / "scenarios" / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SWEEP_EXAMPLES, ids=[p.stem for p in SWEEP_EXAMPLES])
def test_example_sweep_specs_load_and_run(path, tmp_path):
    """Every shipped spec reads, and a few of its trials run under every supervisor it names."""
    from formation.sweep import is_sweep_spec, load_sweep_spec

    assert is_sweep_spec(path)
    sp = load_sweep_spec(path)
    assert sp.trials >= 200  # ten.toml: 200 (ten robots); the others 1,000 or more
    n = 3 * max(1, len(sp.draw.levels))  # three starts, at each level
    small = dataclasses.replace(sp, trials=n, chunk=n, base=sp.base.with_options(duration=1.0))
    df = run_sweep(small, tmp_path)
    assert len(df) == n * len(sp.supervisors) and df["min_distance"].notna().all()
    if sp.draw.offsets:
        sets = {tuple(np.ravel(o)) for o in sp.draw.offsets}
        n = len(sp.base.followers)
        cols = [f"{a}{k}" for k in range(1, n + 1) for a in ("r", "l")]
        assert {tuple(r) for r in df[cols].to_numpy()} <= sets


@pytest.fixture
def failing_supervisor():
    """A test-only supervisor: ``proposed``, except that F1's input turns NaN at t >= 1 s in trials where F1
    starts left of x = 95 (x0 - 5)."""
    from formation.supervisor import base as sbase
    from formation.supervisor.proposed import Proposed

    class SometimesNaN(Proposed):
        def step(self, t, q, state, plant):  # no geometry keyword: the simulator calls it plainly
            u, st = super().step(t, q, state, plant)
            bad = plant.q0[:, 1, 0] < plant.q0[:, 0, 0] - 5.0
            if t >= 1.0 and bad.any():
                u = u.copy()
                u[bad, 1, 0] = np.nan
            return u, st

    sbase.register("test-sometimes-nan")(SometimesNaN)
    try:
        yield "test-sometimes-nan"
    finally:
        sbase._REGISTRY.pop("test-sometimes-nan", None)


def test_a_failing_trial_costs_only_its_own_row(spec, reference, failing_supervisor, tmp_path):
    """One non-finite trial does not stop the sweep: its row has the message and no metrics; the rest are intact."""
    from formation.report import report_table
    from formation.sweep import summarize

    sp = dataclasses.replace(spec, supervisors=("proposed", failing_supervisor))
    df = run_sweep(sp, tmp_path)
    bad = df[df["supervisor"] == failing_supervisor].reset_index(drop=True)
    good = reference[reference["supervisor"] == "proposed"].reset_index(drop=True)
    fails = bad["error"] != ""
    expected = good["x1"] < good["x0"] - 5.0
    # a failed trial's row has the columns and types of every other row
    pd.testing.assert_series_equal(bad.dtypes, good.dtypes)
    assert fails.tolist() == expected.tolist() and 0 < fails.sum() < TRIALS
    assert bad.loc[fails, "error"].str.startswith("robot F1: non-finite input (v, omega) = (nan, ").all()
    assert "of the batch" not in " ".join(bad["error"])
    assert bad.loc[fails, "min_distance"].isna().all() and not bad.loc[fails, "contact"].any()
    # the failed rows keep their draw; the others are exactly the proposed rows
    pd.testing.assert_frame_equal(bad[["trial", "seed", "x1", "y1", "theta1"]], good[["trial", "seed", "x1", "y1",
                                                                                       "theta1"]])
    cols = [c for c in good.columns if c != "supervisor"]
    pd.testing.assert_frame_equal(bad.loc[~fails, cols].reset_index(drop=True),
                                  good.loc[~expected, cols].reset_index(drop=True), check_exact=True)
    # statistics leave them out and count them
    t = report_table(df).loc[failing_supervisor]
    assert t["failed"] == fails.sum() and t["runs"] == TRIALS - fails.sum()
    assert t["contact_rate"] == pytest.approx(good.loc[~expected, "contact"].mean())
    line = next(x for x in summarize(df) if x.startswith(failing_supervisor))
    assert line.endswith(f"({TRIALS} trials, {int(fails.sum())} failed)")
    from formation.report import write_report

    write_report(tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert f"| {failing_supervisor} | {TRIALS - int(fails.sum())} ({int(fails.sum())} failed) |" in md


def test_sweep_uses_the_scenarios_supervisor_tables(base, tmp_path):
    """A base scenario's [supervisor.cbf] table reaches every chunk (in-process and in workers)."""
    from formation.comparators import CBF, CBFParams
    from formation.sweep import apply_draws
    from formation.sweep.rows import batch_rows

    tuned = dataclasses.replace(base, supervisor_params=(("cbf", CBFParams(gamma=3.0, L=0.8)),))
    sp = SweepSpec(tuned, trials=4, seed=3, supervisors=("cbf",), chunk=2)
    df = run_sweep(sp, tmp_path / "a", executor="processes", workers=2)
    draws = draw_trials(sp)
    br = fm.simulate_batch(apply_draws(tuned.to_plant(), draws), CBF(CBFParams(gamma=3.0, L=0.8)))
    want = batch_rows(br, scenario=tuned.name, trials=range(4), seeds=trial_seeds(3, 4))
    pd.testing.assert_frame_equal(df.reset_index(drop=True)[want.columns], want)
    default = run_sweep(dataclasses.replace(sp, base=base), tmp_path / "b")
    assert not np.array_equal(default["control_effort"].to_numpy(), df["control_effort"].to_numpy())


# -- reliability (issue 12): a resume joins only chunks of its own sweep; bounds before work -----------------


@pytest.fixture(scope="module")
def small(base) -> SweepSpec:
    """4 trials of 2 s in chunks of 2, one supervisor: a sweep folder in well under a second."""
    return SweepSpec(base.with_options(duration=2.0), trials=4, seed=3, supervisors=("vr-only",), chunk=2)


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(
    ("resume", "manifest"),
    [(False, True), (True, True), (True, False), (False, False)],
    ids=["fresh", "resume", "resume-without-sweep.json", "fresh-without-sweep.json"],
)
def test_a_folder_of_another_sweep_is_refused_and_kept(small, tmp_path, resume, manifest):
    """I2: sweep B into a folder of sweep A, fresh or --resume, with or without A's sweep.json: refused, A intact."""
    run_sweep(small, tmp_path)
    if not manifest:
        (tmp_path / "sweep.json").unlink()
    before = _files(tmp_path)
    other = dataclasses.replace(small, seed=4)
    with pytest.raises(ValueError, match="made by a different sweep"):
        run_sweep(other, tmp_path, resume=resume)
    assert _files(tmp_path) == before


def test_chunks_carry_the_fingerprint_and_a_resume_runs_damaged_ones_again(small, tmp_path):
    """I2, X3: each chunk's Parquet metadata holds the fingerprint; a damaged chunk is re-run, not fatal."""
    from formation.sweep.chunks import read_fingerprint

    want = run_sweep(small, tmp_path)
    paths = [chunk_path(tmp_path, "vr-only", c) for c in range(small.chunks)]
    assert {read_fingerprint(p) for p in [*paths, tmp_path / "results.parquet"]} == {small.fingerprint()}
    paths[1].write_bytes(b"PAR1 damaged")
    pd.testing.assert_frame_equal(run_sweep(small, tmp_path, resume=True), want)
    assert read_fingerprint(paths[1]) == small.fingerprint()


def test_a_fresh_run_of_the_same_sweep_replaces_only_its_own_chunks(small, tmp_path):
    want = run_sweep(small, tmp_path)
    first, second = chunk_path(tmp_path, "vr-only", 0), chunk_path(tmp_path, "vr-only", 1)
    first.write_bytes(second.read_bytes())  # this sweep's fingerprint, but not chunk 0's rows
    pd.testing.assert_frame_equal(run_sweep(small, tmp_path), want)  # written again, not taken as done


def test_two_sweeps_cannot_write_into_one_folder_at_once(small, tmp_path):
    """I2: the folder's lock (.sweep.lock with the pid) refuses a second sweep while the first runs."""
    from formation.io.atomic import claim_output
    from formation.sweep.manifest import LOCK_NAME, _lock

    out = tmp_path / "sweep"
    claim_output(out, kind="sweep")  # the folder of a sweep (marked), as the first sweep left it
    with _lock(out):
        assert (out / LOCK_NAME).read_text().strip() == str(os.getpid())
        with pytest.raises(ValueError, match=rf"another sweep \(pid {os.getpid()}\) is writing into this folder"):
            run_sweep(small, out)
    assert not (out / LOCK_NAME).exists()
    (out / LOCK_NAME).write_text("999999999\n")  # left by a killed sweep: not locked, so not in the way
    run_sweep(small, out)
    assert not (out / LOCK_NAME).exists()


def test_fingerprint_is_of_the_resolved_spec_not_the_path(tmp_path, monkeypatch):
    """X1: the same spec given by a relative and an absolute path is the same sweep."""
    from formation.sweep import load_sweep_spec

    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "sc.toml").write_text(resources_paper())
    (sub / "s.toml").write_text('scenario = "sc.toml"\ntrials = 2\nseed = 1\nduration = 1.0\n')
    monkeypatch.chdir(tmp_path)
    rel, absolute = load_sweep_spec("sub/s.toml"), load_sweep_spec(sub.resolve() / "s.toml")
    assert rel.base.source != absolute.base.source and rel.fingerprint() == absolute.fingerprint()


def resources_paper() -> str:
    from importlib import resources

    return resources.files("formation.scenarios").joinpath("paper.toml").read_text("utf-8")


def test_nothing_is_left_when_a_run_fails_before_any_chunk(small, tmp_path):
    """E3, O1: a run that fails before its first chunk leaves no folder (or no sweep.json) behind."""

    class Broken(InProcess):
        def run(self, tasks):
            raise ConnectionError("no cluster")
            yield  # pragma: no cover

    with pytest.raises(ConnectionError):
        run_sweep(small, tmp_path / "new", executor=Broken())
    assert not (tmp_path / "new").exists()
    with pytest.raises(ConnectionError):
        run_sweep(small, tmp_path, executor=Broken())
    assert list(tmp_path.iterdir()) == []


def test_trial_seeds_of_a_chunk_are_the_spawned_children():
    """H2: a chunk's seeds need no spawn of every trial, and equal SeedSequence(seed).spawn's children."""
    children = np.random.SeedSequence(11).spawn(30)
    full = [int(c.generate_state(1, np.uint64)[0]) & ((1 << 63) - 1) for c in children]
    assert trial_seeds(11, 30).tolist() == full
    assert trial_seeds(11, range(10, 30)).tolist() == full[10:]


def test_trials_are_bounded_and_drawn_per_chunk(base, small, tmp_path, monkeypatch):
    """H2: at most MAX_TRIALS trials; a sweep never spawns (or draws) all its trials up front."""
    from formation.sweep import MAX_TRIALS

    with pytest.raises(ValueError, match=r"trials: expected at most 10,000,000 trials, got 1,000,000,000"):
        SweepSpec(base, trials=10**9, seed=1)
    assert MAX_TRIALS == 10_000_000

    class NoSpawn(np.random.SeedSequence):
        def spawn(self, n):
            raise AssertionError(f"SeedSequence.spawn({n})")

    monkeypatch.setattr(np.random, "SeedSequence", NoSpawn)
    df = run_sweep(small, tmp_path)
    assert df["seed"].tolist() == trial_seeds(small.seed, range(small.trials)).tolist()


def test_an_annulus_too_small_for_the_robots_is_refused_at_once(base):
    """H4, O1: random_starts gives up after max_draws like trial_starts; a spec names draw.radius."""
    from formation.sampling import random_starts

    rng = np.random.default_rng(1)
    with pytest.raises(ValueError, match="no follower starts at least 6 m apart found in 50 draws"):
        random_starts(base, 1, rng, radius=(0.0, 5.0), max_draws=50)
    assert random_starts(base, 3, np.random.default_rng(1)).B == 3
    with pytest.raises(ValueError, match=r"^draw\.radius: no follower starts .* widen the annulus"):
        SweepSpec(base, trials=2, seed=1, draw=Draw(radius=(0.0, 5.0)))
