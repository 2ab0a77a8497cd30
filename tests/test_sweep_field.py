"""Obstacle fields drawn for a sweep (``[draw.obstacles]``): where they may lie, which trials share one, and
that a trial of a field sweep runs as its own scenario would."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from _main import run_main
from formation.scenario_obstacles import reference_clearance
from formation.sweep import (
    Draw,
    FieldDraw,
    Level,
    SweepSpec,
    draw_field,
    draw_trials,
    field_rng,
    load_sweep_spec,
    replay_trial,
    run_sweep,
    trial_scenario,
)
from formation.sweep.field import MAX_TRIES, start_region
from formation.uncertainty import NoiseParams

FIELD = FieldDraw(area=(75.0, -40.0, 175.0, 40.0), circles=6, polygons=2, radius=(1.0, 2.5), size=(2.0, 4.0),
                  sides=5, clearance=1.0, spacing=4.0, share=2)


@pytest.fixture(scope="module")
def base() -> fm.Scenario:
    return fm.load_scenario("paper").with_options(dt=0.05, duration=8.0)


@pytest.fixture(scope="module")
def spec(base) -> SweepSpec:
    return SweepSpec(base, trials=6, seed=7, supervisors=("vr-only", "proposed+filter"), chunk=4,
                     draw=Draw(radius=(10.0, 30.0), obstacles=FIELD))


def _same(a: list, b: list) -> bool:
    """Two lists of trial draws are equal: every array and every other field."""
    return len(a) == len(b) and all(
        all(np.array_equal(getattr(x, f.name), getattr(y, f.name)) if isinstance(getattr(x, f.name), np.ndarray)
            else getattr(x, f.name) == getattr(y, f.name) for f in dataclasses.fields(x))
        for x, y in zip(a, b, strict=True))


def _shape(o: fm.scenario.ObstacleSpec) -> shapely.Geometry:
    if o.kind == "circle":
        return shapely.Point(o.center).buffer(o.radius, quad_segs=256)
    return shapely.Polygon(o.vertices)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), index=st.integers(0, 10**6))
def test_a_field_keeps_its_distances(base, seed, index):
    """Every drawn obstacle is in the box, a valid shape, D + clearance from the starts' region (here the places'
    discs), the reference's start and its path over the run (exact), and ``spacing`` from every other (shapely's
    distance between the shapes)."""
    centres, reach = start_region(base, 6.0, "places")
    obs = draw_field(base, FIELD, field_rng(seed, index), index, region=(centres, reach))
    assert [o.kind for o in obs] == ["polygon"] * FIELD.polygons + ["circle"] * FIELD.circles
    assert len({o.name for o in obs}) == len(obs)
    shapes = [_shape(o) for o in obs]
    x0, y0, x1, y1 = FIELD.area
    for o, s in zip(obs, shapes, strict=True):
        assert s.is_valid and s.area > 0
        if o.kind == "polygon":
            assert len(o.vertices) == FIELD.sides
            d = np.hypot(*(np.asarray(o.vertices) - np.asarray(s.centroid.coords[0])).T)
            assert d.max() <= 2 * FIELD.size[1]
        else:
            assert x0 <= o.center[0] <= x1 and y0 <= o.center[1] <= y1
            assert FIELD.radius[0] <= o.radius <= FIELD.radius[1]
    clear = base.robot.D + FIELD.clearance
    discs = [shapely.Point(base.reference.pose[:2]), *(shapely.Point(c).buffer(reach, quad_segs=256) for c in centres)]
    for disc in discs:
        assert min(s.distance(disc) for s in shapes) >= clear - 1e-3  # the circles as polygons
    from formation.obstacles import Obstacles

    d, _ = reference_clearance(Obstacles.from_shapes([o.shape() for o in obs]), base.reference.pose,
                               list(base.reference.velocity), base.sim.duration)
    assert d.min() >= clear - 1e-9
    for i in range(len(shapes)):
        for j in range(i):
            assert shapes[i].distance(shapes[j]) >= FIELD.spacing - 1e-3


def test_trials_share_a_field_as_told_and_start_clear_of_it(spec, base):
    """Draws ``d`` and ``d'`` share a field when ``d // share == d' // share``, and only then; every start keeps D
    from every obstacle of its field, and is the start of the same spec without the field; any subset of trials
    draws what the whole draws."""
    draws = draw_trials(spec)
    assert [d.field for d in draws] == [k // FIELD.share for k in range(spec.trials)]
    for a in draws:
        for b in draws:
            assert (a.obstacles == b.obstacles) == (a.field == b.field)
    for d in draws:
        world = d.world(base)
        sd = world.obstacle_set().signed_distance(d.starts[:, :2])
        assert sd.min() >= base.robot.D
    assert _same(draw_trials(spec, [5, 2]), [draws[5], draws[2]])
    other = dataclasses.replace(spec, chunk=1)
    assert _same(draw_trials(other), draws)
    plain = draw_trials(dataclasses.replace(spec, draw=Draw(radius=spec.draw.radius)))
    assert all(np.array_equal(a.starts, b.starts) for a, b in zip(draws, plain, strict=True))


def test_a_field_is_its_own_stream(spec):
    """A field depends on (seed, index) alone: the trials' starts do not move it, and another seed draws another."""
    region = start_region(spec.base, spec.draw.radius[1])
    one = draw_field(spec.base, FIELD, field_rng(7, 1), 1, region=region)
    assert draw_trials(spec, [2])[0].obstacles == one == spec.field(1)
    assert draw_field(spec.base, FIELD, field_rng(8, 1), 1, region=region) != one
    assert draw_field(spec.base, FIELD, field_rng(7, 2), 2, region=region) != one


@pytest.fixture(scope="module")
def out(spec, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("field")
    run_sweep(spec, folder)
    return folder


def test_rows_are_the_trials_own_runs(spec, out):
    """Every row of a field sweep is the run of its trial's scenario (its field's obstacles put in): the same
    metrics as simulating that scenario alone; the rows say which field they ran."""
    df = pd.read_parquet(out / "results.parquet")
    assert list(df["field"].drop_duplicates()) == [0, 1, 2]
    assert df["min_obstacle_clearance"].notna().all()
    draws = draw_trials(spec)
    for sup in spec.supervisors:
        for k in (1, 4):
            row = df[(df.supervisor == sup) & (df.trial == k)].iloc[0]
            run = fm.simulate(trial_scenario(spec.base, draws[k], sup))
            m = run.summary
            assert row["min_distance"] == pytest.approx(m["min_distance_overall"], abs=1e-9)
            assert row["contact"] == m["contact"] and row["reached"] == m["reached"]
            assert row["obstacle_contact"] == m["obstacle_contact"]
            assert row["min_obstacle_clearance"] == pytest.approx(m["obstacle_clearance_overall"], abs=1e-9)


def test_replay_rebuilds_the_field(spec, out):
    """``formation replay`` rebuilds a trial's field from sweep.json: the same obstacles, the same row."""
    record = json.loads((out / "sweep.json").read_text())
    assert record["draw"]["obstacles"] == FIELD.record()
    run = replay_trial(out, 3, "proposed+filter")
    assert run.scenario.obstacles == draw_trials(spec, [3])[0].obstacles
    row = pd.read_parquet(out / "results.parquet").query("supervisor == 'proposed+filter' and trial == 3").iloc[0]
    assert row["min_obstacle_clearance"] == pytest.approx(run.summary["obstacle_clearance_overall"], abs=1e-9)


def test_fields_and_levels_together(base):
    """With levels, the field follows the draw (``k // L``): every level of a draw runs in the same field."""
    levels = (Level(name="exact"), Level(noise=NoiseParams(position=0.05, clip=3.0)))
    sp = SweepSpec(base, trials=8, seed=7, supervisors=("proposed",), chunk=8,
                   draw=Draw(radius=(10.0, 30.0), obstacles=FIELD, levels=levels))
    draws = draw_trials(sp)
    assert [d.field for d in draws] == [(k // 2) // FIELD.share for k in range(8)]
    assert draws[0].obstacles == draws[1].obstacles and draws[0].starts.tolist() == draws[1].starts.tolist()


def test_a_spec_without_a_field_keeps_its_fingerprint(base):
    """Adding the field option changed nothing of a spec that draws none: its fingerprint is the text it was."""
    sp = SweepSpec(base, trials=4, seed=1, chunk=2)
    assert "obstacles" not in repr(sp.draw)
    with_field = dataclasses.replace(sp, draw=Draw(obstacles=FIELD))
    assert with_field.fingerprint() != sp.fingerprint()


def _spec_file(tmp_path: Path, table: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(f'scenario = "paper"\ntrials = 2\nseed = 1\nduration = 4.0\n\n[draw.obstacles]\n{table}\n')
    return p


@pytest.mark.parametrize(("table", "key", "says"), [
    ("circles = 3", "draw.obstacles.area", "missing required key"),
    ("area = [0, 0, 1]\ncircles = 1", "draw.obstacles.area", "expected"),
    ("area = [200, -10, 100, 10]\ncircles = 1", "draw.obstacles.area", "x0 < x1"),
    ("area = [120, -10, 160, 10]", "draw.obstacles.circles", "circles + polygons from 1"),
    ("area = [120, -10, 160, 10]\ncircles = -1", "draw.obstacles.circles", "an integer from 0"),
    ("area = [120, -10, 160, 10]\ncircles = 1\nradius = [2, 1]", "draw.obstacles.radius", "min <= max"),
    ("area = [120, -10, 160, 10]\npolygons = 1\nsides = 2", "draw.obstacles.sides", "an integer from 3"),
    ("area = [120, -10, 160, 10]\ncircles = 1\nspacing = -1.0", "draw.obstacles.spacing", "a distance from 0"),
    ("area = [120, -10, 160, 10]\ncircles = 1\nshare = 0", "draw.obstacles.share", "an integer from 1"),
    ("area = [120, -10, 160, 10]\ncircle = 1", "draw.obstacles.circle", "circles"),
    ("area = [100, -1, 112, 1]\ncircles = 1", "draw.obstacles", f"no place in {MAX_TRIES:,} tries"),
])
def test_bad_field_tables_get_one_line(tmp_path, capsys, table, key, says):
    """Every bad ``[draw.obstacles]`` is refused with the file, the key and what was expected (docs/errors.md);
    the CLI says it in one line with exit code 2."""
    path = _spec_file(tmp_path, table)
    with pytest.raises(fm.ScenarioError) as err:
        load_sweep_spec(path)
    assert err.value.key == key and says in err.value.message
    code, out, errs = run_main(["sweep", str(path), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 2 and not out and len(errs.strip().splitlines()) == 1 and f"{path}: {key}: " in errs
    assert not (tmp_path / "o").exists()


def test_starts_around_their_places(base):
    """``around = "places"``: every follower starts within the annulus around its own place at t = 0 (the paper's
    VRR of the reference's start pose), the robots 2D apart; a spec that leaves it out keeps its fingerprint."""
    from formation.kinematics import vrr_point

    sp = SweepSpec(base, trials=20, seed=4, chunk=5, draw=Draw(radius=(1.0, 6.0), around="places"))
    places = vrr_point(np.asarray(base.reference.pose)[None], np.array([f.offset for f in base.followers]))
    for d in draw_trials(sp):
        gap = np.hypot(*(d.starts[:, :2] - places).T)
        assert np.all((gap >= 1.0) & (gap <= 6.0))
        pts = np.vstack([base.reference.pose[:2], d.starts[:, :2]])
        dist = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1)) + np.eye(len(pts)) * 1e9
        assert dist.min() >= 2 * base.robot.D
    plain = SweepSpec(base, trials=2, seed=4, draw=Draw(radius=(10.0, 30.0)))
    assert "around" not in repr(plain.draw)
    assert dataclasses.replace(plain, draw=Draw(radius=(10.0, 30.0), around="places")).fingerprint() \
        != plain.fingerprint()


@pytest.mark.parametrize(("draw", "says"), [
    ('around = "place"', "expected one of reference, places"),
    ('around = "places"\noffsets = [[[10.0, 10.0], [-10.0, 1.0]]]', "cannot be used with offsets"),
])
def test_bad_around_gets_one_line(tmp_path, draw, says):
    p = tmp_path / "s.toml"
    p.write_text(f'scenario = "paper"\ntrials = 2\nseed = 1\n\n[draw]\n{draw}\n')
    with pytest.raises(fm.ScenarioError) as err:
        load_sweep_spec(p)
    assert err.value.key == "draw.around" and says in err.value.message


def test_the_field_scenario_is_trial_0_of_the_field_sweep():
    """The built-in scenario ``field`` is what benchmarks/field_scenario.py writes: trial 0 of the sweep ``field``
    (its starts and field 0's obstacles); the file is the same text, and it reads back as that trial."""
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    loader = importlib.util.spec_from_file_location("field_scenario", root / "benchmarks" / "field_scenario.py")
    assert loader is not None and loader.loader is not None
    mod = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(mod)
    assert mod.PATH.read_text(encoding="utf-8") == mod.text(), "run python benchmarks/field_scenario.py"
    spec = load_sweep_spec("field")
    sc = fm.load_scenario("field")
    trial = trial_scenario(spec.base, draw_trials(spec, [0])[0], "proposed+filter")
    assert sc.obstacles == trial.obstacles and len(sc.obstacles) == 23
    assert [f.pose for f in sc.followers] == [f.pose for f in trial.followers]
    assert sc.supervisor == "proposed+filter" and sc.sim.duration == 120.0


def test_the_readme_figures_of_field():
    """The README's line for ``formation run field``: under ``proposed+filter`` no contact of either kind in
    continuous time, the closest pair 6.91 m apart, 4.00 m from the nearest obstacle, in place by 103.42 s."""
    s = fm.simulate(fm.load_scenario("field")).summary
    assert s["supervisor"] == "proposed+filter" and s["min_distance_continuous"]
    assert not s["contact"] and not s["obstacle_contact"] and s["reached"]
    figures = (f"closest pair {s['min_distance_overall']:.2f} m, closest to an obstacle "
               f"{s['obstacle_clearance_overall']:.2f} m, in place by {max(s['time_to_formation'].values()):.2f} s")
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    line = next(x for x in readme.splitlines() if x.strip().startswith("formation run field "))
    assert figures in line, line


def test_drawn_names_skip_the_base_scenarios_own(base):
    """A base scenario whose obstacle is named ``circle1`` gets ``circle2``, ... from the field, never a clash."""
    own = fm.scenario.ObstacleSpec(kind="circle", name="circle1", center=(60.0, 80.0), radius=1.0)
    sc = fm.scenario.replace(base, obstacles=(own,))
    names = [o.name for o in draw_field(sc, FIELD, field_rng(1, 0))]
    assert "circle1" not in names and names[FIELD.polygons] == "circle2" and len(set(names)) == len(names)


def test_a_field_that_cannot_be_drawn_stops_the_sweep_before_it_writes(base, tmp_path, capsys):
    """Reading the spec draws field 0; ``formation check`` and ``formation sweep`` draw every field first, so a
    later field that finds no place stops them in one line, the folder never made."""
    crowded = FieldDraw(area=(60.0, -40.0, 130.0, 40.0), circles=35, radius=(2.0, 4.0), spacing=1.0)  # field 1 fails
    sp = SweepSpec(base, trials=40, seed=1, chunk=1, draw=Draw(radius=(10.0, 30.0), obstacles=crowded))
    with pytest.raises(ValueError, match=r"^draw\.obstacles: field \d+: circle \d+ found no place"):
        sp.check_fields()
    with pytest.raises(ValueError, match="no place"):
        run_sweep(sp, tmp_path / "o")
    assert not (tmp_path / "o").exists()
    path = tmp_path / "late.toml"
    path.write_text('scenario = "paper"\ntrials = 40\nseed = 1\nchunk = 1\nduration = 8.0\ndt = 0.05\n\n[draw]\n'
                    'radius = [10.0, 30.0]\n\n[draw.obstacles]\narea = [60.0, -40.0, 130.0, 40.0]\ncircles = 35\n'
                    'radius = [2.0, 4.0]\nspacing = 1.0\n')
    for args in (["check", str(path)], ["sweep", str(path), "--out", str(tmp_path / "p"), "--no-progress"],
                 ["sweep", str(path), "--seed", "1", "--out", str(tmp_path / "p"), "--no-progress"]):
        code, _, errs = run_main(args, capsys)
        assert code == 2 and len(errs.strip().splitlines()) == 1, errs
        assert f"{path}: draw.obstacles: field " in errs and "--draw" not in errs
    assert not (tmp_path / "p").exists()


def test_the_report_says_what_was_drawn(out):
    """``formation report`` of a field sweep names the field (its counts, how many) and where the starts were."""
    from formation.report import write_report

    write_report(out)
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "annulus [10.0, 30.0] m around the reference" in text
    assert "An obstacle field for every 2 draws (3 fields): 6 circles" in text and "2 polygons (5 vertices" in text


def test_what_docs_evaluation_says_of_the_field_sweep():
    """docs/evaluation.md "An obstacle field" against its two tables (sweep-field.json, field-outcomes.json)."""
    root = Path(__file__).resolve().parents[1]
    table = json.loads((root / "docs/data/sweep-field.json").read_text(encoding="utf-8"))["results"]["tables"][0]
    rows = {r[0]: dict(zip(table["header"], r, strict=True)) for r in table["rows"]}
    outcomes = json.loads((root / "docs/data/field-outcomes.json").read_text(encoding="utf-8"))["results"]["rows"]
    out = {r["supervisor"]: r for r in outcomes}
    text = " ".join((root / "docs/evaluation.md").read_text(encoding="utf-8").split())
    section = text[text.index("## An obstacle field"):text.index("## Noise, delays and lost messages")]
    v, p, f, o = (rows[s] for s in ("vr-only", "proposed", "proposed+filter", "orca"))
    assert v["obstacle contact [95% CI]"].startswith("1.000") and f"200 of 200; {v['min obstacle clearance [m]']} m" \
        in section
    assert f"(median {out['vr-only']['median_time_to_formation']:.1f} s)" in section
    median = p["min distance p1 / p5 / p50 / p95 [m]"].split(" / ")[2]
    assert p["contact [95% CI]"].startswith("1.000") and f"median closest pair {median} m" in section
    assert f"{out['proposed']['within']['0.5']} within 0.5 m (reach {p['reached']})" in section
    assert out["proposed"]["within"]["5"] == 200 and out["proposed"]["lost"] == 0
    assert f["contact [95% CI]"].startswith("0.000") and f["obstacle contact [95% CI]"].startswith("0.000")
    assert f["infeasible starts"] == "0"
    closest = f["min distance p1 / p5 / p50 / p95 [m]"].split(" / ")[0]
    assert f"closest pair {closest} m, closest to an obstacle {f['min obstacle clearance [m]']} m" in section
    assert (f"reaches in {out['proposed+filter']['within']['0.5']} runs ({f['reached']}) and ends "
            f"{out['proposed+filter']['within']['5']} within 5 m; {out['proposed+filter']['lost']} runs") in section
    assert 80 in out["proposed+filter"]["lost_trials"] and "--trial 80 --supervisor proposed+filter" in section
    n_orca = round(200 * float(o["obstacle contact [95% CI]"].split()[0]))
    assert f"touches obstacles in {n_orca} runs ({o['obstacle contact [95% CI]'].split()[0]}; " \
           f"{-float(o['min obstacle clearance [m]']):.2f} m inside" in section
    assert f"{out['orca']['lost']} runs leave a follower" in section
    assert (f"reach {100 * float(f['reached']):.1f}%, {out['proposed+filter']['lost']} runs with a follower held"
            in text)
