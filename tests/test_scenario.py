"""Scenario files: parsing, validation messages, round trip."""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

import formation as fm
import formation.scenario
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
        # -- issue 4: shapes, types, nesting
        (mutate("robot.D", {"a": {"b": {"c": 1.0}}}), "robot.D: expected a number, got a table"),
        (mutate("robot", [1.0, 2.0]), "robot: expected a table, got a list of 2"),
        (mutate("reference", [{"pose": [0.0, 0.0, 0.0]}]), "reference: expected a table, got a list of 1"),
        (mutate("follower", {"name": "F1"}), "follower: expected an array of tables [[follower]], got a table"),
        (mutate("follower", [1.0]), "follower[0]: expected a table, got a number (1.0)"),
        (mutate("follower.0.pose", [1.0, [2.0], 0.0]), "follower[0].pose[1]: expected a number, got a list of 1"),
        (mutate("robot.x\ny", 1.0), "robot.x\\ny: unknown key; allowed: D, d, delta"),
        (mutate("supervisor", 3), "supervisor: expected a string, got a number (3)"),
        # -- names
        (mutate("name", 5), "name: expected a string, got a number (5)"),
        (mutate("follower.0.name", 5), "follower[0].name: expected a string, got a number (5)"),
        (mutate("follower.0.name", ""), "follower[0].name: expected a non-empty name"),
        (mutate("follower.0.name", "F,1"), "follower[0].name: expected a name without commas, double quotes"),
        (mutate("follower.0.name", 'F"1'), "follower[0].name: expected a name without commas"),
        (mutate("follower.0.name", "F\n1"), "got 'F\\n1'"),
        (mutate("follower.0.name", " F1"), "follower[0].name: expected a name without"),
        (mutate("reference.name", "R\x00"), "reference.name: expected a name without"),
        (mutate("name", "../x"), "name: expected a name usable as a folder name"),
        (mutate("name", "."), "name: expected a name usable as a folder name"),
        (mutate("name", "/etc"), "name: expected a name usable as a folder name"),
        # -- integers and floats
        (mutate("sim.save_every", 2.0), "sim.save_every: expected an integer, got a number (2.0)"),
        (mutate("sim.save_every", True), "sim.save_every: expected an integer, got a boolean"),
        (mutate("robot.D", 10**400), "robot.D: expected a number, got an integer too large for a float"),
        (mutate("robot.comm_range", math.nan), "robot.comm_range: expected a finite number, got nan"),
        (mutate("robot.v_max", -math.inf), "robot.v_max: expected a limit > 0, got -inf"),
        # -- extreme values
        (mutate("reference.pose", [1e300, 0.0, 0.0]), "reference.pose[0]: expected a number between -1e+09 and 1e+09"),
        (mutate("follower.0.pose", [90.0, -10.0, -1e10]), "follower[0].pose[2]: expected a number between"),
        (mutate("gains", {"vr": 1e300}), "gains.vr: expected a number between"),
        (mutate("gains", {"vr": 300.0}), "gains.vr: expected gain x dt < 2"),
        (mutate("gains", {"ll": [1.0, 250.0]}), "gains.ll: expected gain x dt < 2"),
        (mutate("robot.D", 1e-9), "robot.D: expected a body radius >= 1e-06 m"),
        (mutate("follower.1.offset", [1.0, 1e-300]), "follower[1].offset: expected l >= 1e-06 m"),
        (mutate("ll", {"damping": 1e-9}), "ll.damping: expected a value >= 1e-06"),
        (mutate("sim.duration", 1e308), "sim: run too large: more than 1e308 steps (sim.duration / sim.dt)"),
        (mutate("sim.dt", 5e-324), "sim: run too large: more than 1e308 steps"),
        (mutate("sim.duration", 1e30), "sim: run too large: about 1e+32 steps (sim.duration / sim.dt)"),
        (mutate("sim", {"duration": 1e7, "dt": 0.01, "save_every": 10**12}), "sim: run too large: 1,000,000,000 steps"),
        (
            mutate("sim.duration", 1e5),
            "sim: run too large: 30,000,003 saved samples ((steps / save_every + 1) x robots = "
            "(10,000,000 / 1 + 1) x 3; about 1.8 GB of memory and 1.31 GB of trajectory.csv) exceeds the limit of "
            "20,000,000 (formation.scenario.MAX_SAMPLES); raise sim.save_every or sim.dt, or lower sim.duration",
        ),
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
    with pytest.raises(fm.ScenarioError, match=r"built-ins: case1, .*figure6, obstacles, paper, "):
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


# -- issue 4: more of the same, from files and from Python -------------------------------

PAPER_TOML = scenario_to_toml(fm.parse_scenario(PAPER, "t.toml"))


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("a = " + "[" * 5000 + "]" * 5000 + "\n", "TOML syntax error: arrays or tables nested too deep"),
        ("a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n", "TOML syntax error: arrays or tables nested too deep"),
        ("a = 1" + "0" * 5000 + "\n", "TOML syntax error: an integer has too many digits"),
        ("[robot]\nD = 3.0\nD = 4.0\n", "TOML syntax error: Cannot overwrite a value (at line 3, column 8)"),
        ("[robot]\nD = 3.0\nd = 1.0\n[robot]\n", "TOML syntax error:"),
        (PAPER_TOML.replace("[[follower]]", "[follower]", 1).split("[[follower]]")[0], "follower: expected an array "
         "of tables [[follower]], got a table"),
        (PAPER_TOML.replace("[robot]", "[[robot]]"), "robot: expected a table, got a list of 1"),
        (PAPER_TOML.replace("[sim]", "[sim.extra]\nx = 1\n[sim]"), "sim.extra: unknown key; allowed:"),
        (PAPER_TOML.replace('name = "F1"', "name = 1.5"), "follower[0].name: expected a string, got a number (1.5)"),
        (PAPER_TOML.replace("duration = 10.0", "duration = 1e308"), "sim: run too large: more than 1e308 steps"),
        (PAPER_TOML.replace("duration = 10.0", "duration = inf"), "sim.duration: expected a finite number, got inf"),
        (PAPER_TOML.replace("D = 3.0", "D = nan"), "robot.D: expected a finite number, got nan"),
        (PAPER_TOML.replace("D = 3.0", "D = 3"), None),  # an integer where a float belongs is fine
        (PAPER_TOML.replace('name = "F1"', 'name = "Робот-1 🤖"'), None),  # unicode names are fine
        ("\ufeff" + PAPER_TOML, None),  # a byte-order mark is fine
    ],
    ids=lambda x: x[:30] if isinstance(x, str) else x,
)
def test_bad_files_name_the_key(tmp_path, text, fragment):
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    if fragment is None:
        assert fm.load_scenario(f).names[0] == "R"
        return
    with pytest.raises(fm.ScenarioError) as err:
        fm.load_scenario(f)
    msg = str(err.value)
    assert msg.startswith(f"{f}: ") and fragment in msg and "\n" not in msg, msg


def test_file_level_errors(tmp_path):
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (fm.scenario.MAX_FILE_BYTES + 1))
    with pytest.raises(fm.ScenarioError, match="file too large for a scenario"):
        fm.load_scenario(big)
    with pytest.raises(fm.ScenarioError, match="expected a scenario file"):
        fm.load_scenario("")
    with pytest.raises(fm.ScenarioError, match=r"cannot read file \(File name too long\)"):
        fm.load_scenario("x" * 5000 + ".toml")
    with pytest.raises(fm.ScenarioError, match=r"^a\\x00b\.toml: file not found$"):  # NUL shown escaped
        fm.load_scenario("a\x00b.toml")
    with pytest.raises(fm.ScenarioError, match="no such file and no built-in scenario of that name; built-ins: "):
        fm.load_scenario("papr")


def test_unicode_names_run_and_read_back(tmp_path):
    from formation.io import read_run, write_run

    doc = mutate("follower.0.name", "Робот 🤖")
    doc["reference"]["name"] = "Ω"
    doc["name"] = "сценарий"
    res = fm.simulate(fm.parse_scenario(doc, "u.toml"), "vr-only", duration=1.0)
    write_run(res, tmp_path / res.scenario.name, figures=False)
    assert read_run(tmp_path / "сценарий").names == ("Ω", "Робот 🤖", "F2")


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (lambda sc: {"followers": (fm.FollowerSpec("F", (math.nan, 0.0, 0.0), (1.0, 1.0)),)},
         "follower[0].pose[0]: expected a finite number, got nan"),
        (lambda sc: {"gains": fm.Gains(vr=0.5)}, "gains.vr: expected gains [kx, ky] (2 numbers), got a number (0.5)"),
        (lambda sc: {"supervisor": "nope"}, "supervisor: unknown supervisor 'nope'"),
        (lambda sc: {"sim": fm.SimParams(save_every=True)}, "sim.save_every: expected an integer, got a boolean"),
        (lambda sc: {"robot": fm.RobotParams(D="3")}, "robot.D: expected a number, got a string ('3')"),
        (lambda sc: {"reference": fm.ReferenceSpec(pose=(0.0, 0.0))}, "reference.pose: expected a pose"),
        (lambda sc: {"name": "a/b"}, "name: expected a name usable as a folder name"),
    ],
)
def test_python_construction_is_validated_too(paper, change, fragment):
    from dataclasses import replace

    with pytest.raises(fm.ScenarioError) as err:
        replace(paper, **change(paper))
    assert fragment in str(err.value)


def test_limits_are_documented():
    text = (Path(__file__).parents[1] / "docs" / "scenarios.md").read_text()
    for name in ("MAX_SAMPLES", "MAX_STEPS", "MAX_MAGNITUDE", "MIN_LENGTH"):
        assert name in text, name
    assert f"{fm.scenario.MAX_SAMPLES:,}" in text and f"{fm.scenario.MAX_STEPS:,}" in text


# -- [supervisor] tables: parameters of supervisors and wrappers ----------------------------------


def test_supervisor_tables_set_parameters(tmp_path):
    import tomllib

    import numpy as np

    from formation.comparators import CBF, CBFParams
    from formation.io import read_run, scenario_to_toml, write_run
    from formation.safety import FilterParams, SafetyFilter

    base = tomllib.loads(scenario_to_toml(fm.load_scenario("paper").with_options(duration=8.0)))
    base.pop("supervisor")
    sc = fm.parse_scenario(
        {**base, "supervisor": {"name": "cbf+filter", "cbf": {"gamma": 2.0}, "filter": {"margin": 2.0}}}, "s.toml"
    )
    assert dict(sc.supervisor_params) == {"cbf": CBFParams(gamma=2.0), "filter": FilterParams(margin=2.0)}
    sup = sc.make_supervisor()
    assert sup.name == "cbf+filter" and sup.inner.params.gamma == 2.0 and sup.params.margin == 2.0
    # simulate() builds the scenario's supervisor with them: the same run as the instance given by hand.
    run = fm.simulate(sc)
    by_hand = fm.simulate(sc, SafetyFilter(CBF(CBFParams(gamma=2.0)), FilterParams(margin=2.0)))
    np.testing.assert_array_equal(run.q, by_hand.q)
    default = fm.simulate(sc.with_options(supervisor="cbf"), fm.get_supervisor("cbf"))
    assert not np.array_equal(fm.simulate(sc, "cbf").q, default.q)  # "cbf" alone still takes [supervisor.cbf]
    # scenario.toml spells the tables out and reads back to the same scenario.
    back = read_run(write_run(run, tmp_path / "run", figures=False)).scenario
    assert back is not None and back.supervisor_params == sc.supervisor_params and back.supervisor == "cbf+filter"
    # A plain supervisor keeps the one-line form.
    assert 'supervisor = "proposed"' in scenario_to_toml(fm.load_scenario("paper"))


@pytest.mark.parametrize(
    ("table", "says"),
    [
        ({"name": "cbf", "cfb": {}}, "supervisor.cfb: unknown key; did you mean 'cbf'?"),
        ({"name": "cbf", "cbf": {"gama": 1.0}}, "supervisor.cbf.gama: unknown key; did you mean 'gamma'?"),
        ({"name": "cbf", "cbf": {"gamma": -1.0}}, "supervisor.cbf.gamma: expected a gain > 0, got -1"),
        ({"name": "orca", "orca": {"solver": "pyrvo", "ref_responsibility": 1.0}},
         "supervisor.orca: solver 'pyrvo' (RVO2) supports only ref_responsibility = 0.5"),
        ({"name": "nope"}, "supervisor: unknown supervisor 'nope'"),
        ({"name": "cbf", "cbf": 3}, "supervisor.cbf: expected a table, got a number (3)"),
    ],
)
def test_supervisor_table_errors(table, says):
    import re

    data = {"reference": {"pose": [0, 0, 0], "velocity": [1, 0]},
            "follower": [{"name": "F", "pose": [-10, 0, 0], "offset": [0, 5]}], "supervisor": table}
    with pytest.raises(fm.ScenarioError, match="^s.toml: " + re.escape(says)):
        fm.parse_scenario(data, "s.toml")


def test_supervisor_params_checked_in_python(paper):
    from formation.comparators import ORCAParams

    with pytest.raises(fm.ScenarioError, match=r"supervisor\.proposed: no supervisor or wrapper named 'proposed'"):
        dataclasses.replace(paper, supervisor_params=(("proposed", ORCAParams()),))
    with pytest.raises(fm.ScenarioError, match=r"supervisor\.cbf: expected a CBFParams, got"):
        dataclasses.replace(paper, supervisor_params=(("cbf", ORCAParams()),))


def test_names_and_paths_refused_before_any_work(tmp_path, paper):
    """Issue 12, X3: a name too long for its output folder fails check (not run, after simulating); a symlink loop."""
    import re
    import tomllib

    doc = tomllib.loads(scenario_to_toml(paper))
    with pytest.raises(fm.ScenarioError, match=r"^n\.toml: name: expected a name of at most 200 bytes"):
        fm.parse_scenario({**doc, "name": "x" * 240}, "n.toml")
    assert fm.parse_scenario({**doc, "name": "x" * 200}, "n.toml").name == "x" * 200
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.symlink_to(b)
    b.symlink_to(a)
    with pytest.raises(fm.ScenarioError, match=re.escape(f"{a}: a broken symbolic link or a loop of symbolic links")):
        fm.load_scenario(a)
