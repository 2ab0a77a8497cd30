"""``[[obstacle]]`` tables: read, refused in one line, written back, run, reported, drawn; numba refuses them."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import formation as fm
from _main import run_main
from formation.io.toml import scenario_to_toml
from formation.scenario import parse_scenario
from formation.schema import ScenarioError
from formation.sim import BackendError, simulate_batch


def doc(*obstacles: dict[str, Any], duration: float = 20.0) -> dict[str, Any]:
    """A scenario: the reference along y = 0 at 1 m/s, a follower 10 m behind and 10 m to its right."""
    return {"name": "obs", "sim": {"duration": duration, "dt": 0.05},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [1.0, 0.0]},
            "follower": [{"name": "F1", "pose": [-10.0, -10.0, 0.0], "offset": [10.0, 10.0]}],
            "obstacle": list(obstacles)}


CIRCLE = {"kind": "circle", "center": [8.0, -10.0], "radius": 1.0}  # on F1's lane


@pytest.mark.parametrize(("table", "key", "words"), [
    ({"kind": "square"}, "obstacle[0].kind", "expected one of circle, wall, polygon"),
    ({"kind": "circle", "center": [1.0, 30.0]}, "obstacle[0].radius", "a circle needs center and radius"),
    ({"kind": "wall", "start": [0, 30], "end": [5, 30], "radius": 1.0}, "obstacle[0].radius",
     "a wall takes start, end, not radius (circle only)"),
    ({"kind": "polygon", "vertices": [[0, 30], [1, 30]]}, "obstacle[0].vertices", "at least 3 points"),
    ({"kind": "polygon", "vertices": [[0, 30], [4, 34], [4, 30], [0, 34]]}, "obstacle[0].vertices",
     "expected a polygon with an area"),
    ({"kind": "polygon", "vertices": [[0, 30], [4, 34], [4, 30], [0, 33]]}, "obstacle[0].vertices",
     "edges do not cross, edges 0 and 2 cross"),
    ({"kind": "circle", "center": [1.0, 30.0], "radius": 1.0, "name": "F1"}, "obstacle[0].name",
     "already used by a robot"),
    ({"kind": "circle", "center": [1.0, 30.0], "radus": 1.0}, "obstacle[0].radus", "did you mean 'radius'"),
    ({"kind": "circle", "center": [-9.0, -8.0], "radius": 1.0}, "follower[0].pose",
     "F1 starts touching obstacle 'O1'"),
    ({"kind": "circle", "center": [15.0, 1.0], "radius": 1.0}, "reference",
     "the reference's path meets obstacle 'O1' at t = 15 s"),
    ({"kind": "circle", "center": [10.0, 40.0], "radius": 1.0, "velocity": [0.0, -4.0]}, "reference",
     "the reference's path meets obstacle 'O1' at t = 10 s"),
    ({"kind": "wall", "start": [12.0, -3.0], "end": [12.0, 3.0]}, "reference", "meets obstacle 'O1' at t = 12 s"),
    ({"kind": "wall", "start": [12.0, 30.0], "end": [12.0, 30.0]}, "obstacle[0].end", "a wall of some length"),
    ({"kind": "polygon", "vertices": [[0, 30], [4, 30], [4, 34], [0, 30]]}, "obstacle[0].vertices",
     "do not repeat the first vertex at the end"),
    ({"kind": "polygon", "vertices": [[k, 30 + k % 2] for k in range(1001)]}, "obstacle[0].vertices",
     "expected 3 to 1,000 points [x, y] (formation.obstacles.MAX_VERTICES), got a list of 1,001 items"),
    ({"kind": "circle", "center": [-10.0, -7.0], "radius": 0.0001}, "follower[0].pose",
     "its control point 2.9999 m from it, a body needs D = 3 m"),
])
def test_bad_obstacle_tables_get_one_line(table: dict[str, Any], key: str, words: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(doc(table), "obs.toml")
    text = str(err.value)
    assert text.startswith(f"obs.toml: {key}: ") and words in text and "\n" not in text


def test_a_default_name_taken_by_a_robot_says_it_is_the_default() -> None:
    sc = doc({**CIRCLE, "center": [8.0, 30.0]})
    sc["follower"][0]["name"] = "O1"
    with pytest.raises(ScenarioError, match=r"obstacle\[0\]\.name: default name \(its place in the file; give it a "
                                            r"name\) 'O1' is already used by a robot"):
        parse_scenario(sc, "o.toml")


def test_two_obstacles_of_one_name_are_refused() -> None:
    with pytest.raises(ScenarioError, match=r"obstacle\[1\]\.name: name 'rock' is already used by obstacle\[0\]"):
        parse_scenario(doc({**CIRCLE, "name": "rock"}, {**CIRCLE, "center": [8.0, 30.0], "name": "rock"}), "o.toml")


def test_a_moving_circle_that_crosses_after_the_reference_has_passed_is_allowed() -> None:
    sc = parse_scenario(doc({"kind": "circle", "center": [5.0, 30.0], "radius": 1.0, "velocity": [0.0, -2.0]}),
                        "o.toml")
    assert sc.obstacle_names == ("O1",)


def test_the_run_reports_obstacle_contact_in_continuous_time(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    """vr-only drives F1 through the circle on its lane: summary, events, figure, scenario.toml all say so."""
    path = tmp_path / "obs.toml"
    path.write_text(scenario_to_toml(parse_scenario(doc({**CIRCLE, "name": "rock"}), str(path))))
    code, out, err = run_main(["run", str(path), "--supervisor", "vr-only", "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err
    assert "obstacle contact=true closest" in out and "(F1-rock)" in out
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["obstacles"] == ["rock"] and s["obstacle_contact"] is True
    assert s["obstacle_clearance_obstacle"]["F1"] == "rock"
    assert s["obstacle_clearance"]["F1"] < -0.9  # through its middle: the lane is y = -10, the centre too
    assert s["obstacle_clearance"]["R"] == pytest.approx(9.0)  # 10 m from the centre, radius 1
    rows = [line.split(",") for line in (tmp_path / "o" / "events.csv").read_text().splitlines()]
    touch = [r for r in rows if r[2] == "obstacle-contact"]
    assert len(touch) == 1 and touch[0][1] == "F1" and touch[0][-1] == "rock"
    assert (tmp_path / "o" / "trajectories.png").stat().st_size > 0
    again = fm.load_scenario(tmp_path / "o" / "scenario.toml")
    assert again.obstacles == parse_scenario(doc({**CIRCLE, "name": "rock"}), "x").obstacles


def test_without_obstacles_the_summary_has_no_obstacle_keys(paper_runs: dict[str, fm.Result]) -> None:
    assert not [k for k in paper_runs["proposed"].summary if "obstacle" in k]


def test_numba_refuses_obstacles_in_one_line_and_auto_runs_numpy() -> None:
    plant = parse_scenario(doc(CIRCLE), "o.toml").to_plant()
    with pytest.raises(BackendError, match=r"^backend 'numba' does not run obstacles"):
        simulate_batch(plant, "vr-only", backend="numba")
    a = simulate_batch(plant, "vr-only", backend="auto")
    b = simulate_batch(plant, "vr-only")
    np.testing.assert_array_equal(a.tally.min_clearance, b.tally.min_clearance)


def test_stacked_plants_must_share_their_obstacles() -> None:
    one = parse_scenario(doc(CIRCLE), "o.toml").to_plant()
    other = parse_scenario(doc({**CIRCLE, "radius": 2.0}), "o.toml").to_plant()
    assert fm.Plant.stack([one, one]).K == 1
    with pytest.raises(ValueError, match="share the obstacles"):
        fm.Plant.stack([one, other])


def test_figures_draw_obstacles_and_keep_one_line_per_robot() -> None:
    from formation import plot

    sc = parse_scenario(doc(CIRCLE, {"kind": "wall", "start": [0.0, 20.0], "end": [5.0, 25.0]},
                            {"kind": "polygon", "vertices": [[20, 20], [25, 20], [22, 24]]},
                            {"kind": "circle", "center": [5.0, 40.0], "radius": 1.0, "velocity": [0.0, -1.0]},
                            duration=20.0), "o.toml")
    run = fm.simulate(sc, "vr-only")
    _, ax = plot.trajectories(run)
    assert [ln.get_label() for ln in ax.lines] == ["R", "F1"]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "obstacle" in labels and "obstacle contact" in labels
    assert len([p for p in ax.patches if type(p).__name__ == "Polygon"]) == 1


def test_sweep_rows_and_report_count_obstacle_contacts(tmp_path: Path) -> None:
    from formation.report.tables import report_table
    from formation.sweep.rows import OBSTACLE_COLUMNS, RESULT_COLUMNS, failed_rows

    sc = parse_scenario(doc({**CIRCLE, "name": "rock"}), "o.toml")
    df = fm.run_scenarios([sc], ["vr-only", "proposed"], tmp_path / "sw")
    assert list(df.columns[:len(RESULT_COLUMNS) + len(OBSTACLE_COLUMNS)]) == [*RESULT_COLUMNS, *OBSTACLE_COLUMNS]
    row = df.set_index("supervisor").loc["vr-only"]
    assert bool(row["obstacle_contact"]) and row["min_obstacle_clearance_at"] == "F1-rock"
    assert row["min_obstacle_clearance"] <= row["min_obstacle_clearance_at_steps"]
    table = report_table(df)
    assert table.loc["vr-only", "obstacle_contacts"] == 1
    bad = failed_rows(sc.to_plant(), "vr-only", "o", [0], [0], ["boom"])
    assert list(bad.columns) == list(df.columns)
    assert list(bad.dtypes) == list(df.dtypes)


def test_drawn_starts_never_touch_an_obstacle() -> None:
    from formation.sampling import random_starts, trial_starts

    rocks = (fm.ObstacleSpec(kind="circle", center=(100.0, 25.0), radius=6.0),  # inside the annulus of the draws
             fm.ObstacleSpec(kind="circle", center=(130.0, -30.0), radius=8.0))
    base = dataclasses.replace(fm.load_scenario("wedge5"), obstacles=rocks)
    obs = base.obstacle_set()
    assert obs is not None
    rng = np.random.default_rng(3)
    one = np.stack([trial_starts(base, rng, radius=(10.0, 50.0)) for _ in range(200)])
    many = random_starts(base, 200, np.random.default_rng(4), radius=(10.0, 50.0)).q0[:, 1:]
    for starts in (one, many):
        assert obs.signed_distance(starts[..., :2]).min() >= base.robot.D


def test_the_animation_moves_a_moving_circle_and_its_name() -> None:
    from formation.animate import _Scene

    walker = {"kind": "circle", "name": "walker", "center": [5.0, 40.0], "radius": 1.0, "velocity": [0.0, -1.0]}
    run = fm.simulate(parse_scenario(doc(walker, CIRCLE, duration=10.0), "o.toml"), "vr-only")
    scene = _Scene(run, dpi=40, width=6.0)
    k = len(run.t) - 1
    scene.frame(k)
    patch, label = scene.moving
    assert patch.center == pytest.approx((5.0, 40.0 - run.t[k])) and label.xyann == pytest.approx(patch.center)
