"""Scenario files: parsing, validation messages, round trip."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest

import formation as fm
from formation.io import scenario_to_toml

PAPER = {
    "name": "t",
    "robot": {"D": 3.0, "d": 1.0, "delta": 0.1},
    "sim": {"duration": 10.0, "dt": 0.01, "save_every": 1},
    "reference": {"name": "R", "pose": [100.0, 0.0, 0.0], "velocity": [2.5, 0.0]},
    "follower": [
        {"name": "F1", "pose": [90.0, -10.0, 0.0], "offset": [10.0, 10.0]},
        {"name": "F2", "pose": [90.0, -30.0, 0.0], "offset": [-10.0, 1.0]},
    ],
}


def mutate(path: str, value=None, delete: bool = False) -> dict:
    doc = copy.deepcopy(PAPER)
    node = doc
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if isinstance(node, list):
        last = int(last)
    if delete:
        del node[last]
    else:
        node[last] = value
    return doc


def test_builtin_paper_has_section5_values(paper):
    assert paper.robot.D == 3 and paper.robot.d == 1 and paper.robot.delta == 0.1
    assert paper.reference.pose == (100.0, 0.0, 0.0) and paper.reference.velocity == (2.5, 0.0)
    assert [f.offset for f in paper.followers] == [(10.0, 10.0), (-10.0, 1.0)]
    assert paper.names == ("R", "F1", "F2")
    assert "paper" in fm.builtin_scenarios()


def test_roundtrip_through_toml(paper):
    again = fm.parse_scenario(tomllib.loads(scenario_to_toml(paper)), "x.toml")
    assert again.to_plant().q0.tolist() == paper.to_plant().q0.tolist()
    assert (again.robot, again.sim, again.gains, again.ll, again.switching) == (
        paper.robot, paper.sim, paper.gains, paper.ll, paper.switching
    )


def test_inf_limits_allowed():
    sc = fm.parse_scenario(mutate("robot.v_max", math.inf))
    assert math.isinf(sc.robot.v_max)


@pytest.mark.parametrize(
    ("doc", "fragment"),
    [
        (mutate("robot.DD", 3.0), "robot.DD: unknown key; did you mean 'D'?"),
        (mutate("refrence", {}), "refrence: unknown key; did you mean 'reference'?"),
        (mutate("follower.0.ofset", [1.0, 1.0]), "follower[0].ofset: unknown key; did you mean 'offset'?"),
        (mutate("robot.D", "3"), "robot.D: expected a number, got a string ('3')"),
        (mutate("robot.D", True), "robot.D: expected a number, got a boolean"),
        (mutate("robot.D", math.nan), "robot.D: expected a finite number"),
        (mutate("robot.D", math.inf), "robot.D: expected a finite number"),
        (mutate("robot.D", 0.0), "robot.D: expected a body radius > 0"),
        (mutate("robot.d", -1.0), "robot.d: expected a clearance >= 0"),
        (mutate("robot.delta", 0.0), "robot.delta: expected a margin > 0"),
        (mutate("robot.v_max", -1.0), "robot.v_max: expected a limit > 0"),
        (mutate("sim.dt", 0.0), "sim.dt: expected a step > 0"),
        (mutate("sim.dt", 20.0), "sim.dt: expected dt <= duration"),
        (mutate("sim.save_every", 0), "sim.save_every: expected an integer >= 1"),
        (mutate("sim.save_every", 1.5), "sim.save_every: expected an integer"),
        (mutate("gains", {"vr": -1.0}), "gains.vr: expected gains > 0"),
        (mutate("reference.pose", [1.0, 2.0]), "reference.pose: expected a pose [x, y, theta]"),
        (mutate("reference.velocity", [0.0, 0.0]), "reference.velocity: expected v > 0"),
        (mutate("reference.pose", delete=True), "reference.pose: missing required key"),
        (mutate("reference", delete=True), "reference: missing required table"),
        (mutate("follower", []), "follower: expected at least one"),
        (mutate("follower", delete=True), "follower: missing required [[follower]]"),
        (mutate("follower.1.offset", [1.0, 0.0]), "follower[1].offset: expected l > 0"),
        (mutate("follower.1.offset", [1.0, -2.0]), "follower[1].offset: expected l > 0"),
        (mutate("follower.1.name", "F1"), "follower[1].name: name 'F1' is already used"),
        (mutate("follower.0.name", "R"), "follower[0].name: name 'R' is already used by reference.name"),
        (mutate("follower.1.pose", [92.0, -10.0, 0.0]), "follower[1].pose: F2 overlaps F1 at the start"),
        (mutate("follower.0.pose", [99.0, 1.0, 0.0]), "follower[0].pose: F1 overlaps R at the start"),
        (mutate("supervisor", "fancy"), "supervisor: unknown supervisor 'fancy'"),
        (mutate("switching", {"px_velocity": "fast"}), "switching: px_velocity must be"),
        (mutate("sim.duration", 1e9), "sim: run too large"),
    ],
)
def test_bad_scenarios_name_the_key(doc, fragment):
    with pytest.raises(fm.ScenarioError) as err:
        fm.parse_scenario(doc, "bad.toml")
    msg = str(err.value)
    assert msg.startswith("bad.toml: ")
    assert fragment in msg
    assert "\n" not in msg


def test_start_inside_safety_circle_is_a_warning():
    sc = fm.parse_scenario(mutate("follower.1.pose", [97.0, -10.0, 0.0]))
    (w,) = sc.warnings()
    assert "F1 and F2 start 7 m apart" in w


def test_load_errors(tmp_path):
    with pytest.raises(fm.ScenarioError, match="built-ins: paper"):
        fm.load_scenario("nope")
    with pytest.raises(fm.ScenarioError, match="file not found"):
        fm.load_scenario(tmp_path / "missing.toml")
    with pytest.raises(fm.ScenarioError, match="is a directory"):
        fm.load_scenario(str(tmp_path) + "/")
    bad = tmp_path / "syntax.toml"
    bad.write_text("[robot]\nD = = 3\n")
    with pytest.raises(fm.ScenarioError, match=r"TOML syntax error: .*line 2"):
        fm.load_scenario(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(fm.ScenarioError, match="not a text file"):
        fm.load_scenario(binary)


def test_with_options_revalidates(paper):
    with pytest.raises(fm.ScenarioError, match=r"sim\.dt"):
        paper.with_options(dt=-1.0)
    assert paper.with_options(duration=5.0).sim.steps == 500
