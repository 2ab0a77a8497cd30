"""One declaration per parameter: the JSON Schema, the generated docs, and Python and TOML agreeing.

The scenario files are checked against ``docs/scenario.schema.json`` with
``jsonschema`` when it is installed, otherwise with the small draft 2020-12
validator below, which knows only the keywords the schema may use (an
unknown keyword fails the test, so the schema cannot drift into ones that
neither it nor the editors understand).
"""

from __future__ import annotations

import copy
import json
import math
import pickle
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from formation import scenario_docs
from formation.io import scenario_to_toml
from formation.scenario import scenario_json_schema

ROOT = Path(__file__).parents[1]
SCHEMA_FILE = ROOT / "docs" / "scenario.schema.json"
FILES = [ROOT / "src" / "formation" / "scenarios" / "paper.toml",
         *sorted(p for p in (ROOT / "src" / "formation" / "scenarios").glob("*.toml") if p.stem != "paper")]
PAPER = tomllib.loads(FILES[0].read_text(encoding="utf-8"))


# -- a small JSON Schema validator (the keywords of draft 2020-12 the schema uses) ----------------------

ANNOTATIONS = {"$schema", "$defs", "title", "description", "default", "unit", "x-allow-inf", "x-text"}


def _errors(node: dict, value: Any, root: dict, path: str = "") -> list[str]:
    out: list[str] = []
    for key, want in node.items():
        if key in ANNOTATIONS:
            continue
        if key == "$ref":
            out += _errors(root["$defs"][want.rsplit("/", 1)[1]], value, root, path)
        elif key == "type":
            ok = {
                "object": isinstance(value, dict),
                "array": isinstance(value, list),
                "string": isinstance(value, str),
                "boolean": isinstance(value, bool),
                "number": isinstance(value, int | float) and not isinstance(value, bool),
                "integer": (isinstance(value, int) and not isinstance(value, bool))
                or (isinstance(value, float) and value.is_integer()),
            }[want]
            if not ok:
                return [f"{path}: not {want}"]
        elif key == "properties":
            if isinstance(value, dict):
                for k, sub in want.items():
                    if k in value:
                        out += _errors(sub, value[k], root, f"{path}.{k}")
        elif key == "additionalProperties":
            assert want is False
            if isinstance(value, dict):
                out += [f"{path}.{k}: not allowed" for k in value if k not in node.get("properties", {})]
        elif key == "required":
            if isinstance(value, dict):
                out += [f"{path}.{k}: required" for k in want if k not in value]
        elif key == "prefixItems":
            if isinstance(value, list):
                for i, (sub, x) in enumerate(zip(want, value, strict=False)):
                    out += _errors(sub, x, root, f"{path}[{i}]")
        elif key == "items":
            if isinstance(value, list):
                for i, x in enumerate(value[len(node.get("prefixItems", [])):]):
                    out += _errors(want, x, root, f"{path}[{i}]")
        elif key in ("minItems", "maxItems"):
            if isinstance(value, list) and not (len(value) >= want if key == "minItems" else len(value) <= want):
                out.append(f"{path}: {key} {want}")
        elif key == "minLength":
            if isinstance(value, str) and len(value) < want:
                out.append(f"{path}: minLength {want}")
        elif key in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
            if isinstance(value, int | float) and not isinstance(value, bool):
                ok = {"minimum": value >= want, "maximum": value <= want, "exclusiveMinimum": value > want,
                      "exclusiveMaximum": value < want}[key]
                if not ok:
                    out.append(f"{path}: {key} {want}, got {value}")
        elif key == "pattern":
            if isinstance(value, str) and not re.search(want, value):
                out.append(f"{path}: does not match {want}")
        elif key == "enum":
            if value not in want:
                out.append(f"{path}: not one of {want}")
        elif key == "const":
            if value != want or type(value) is not type(want):
                out.append(f"{path}: not {want!r}")
        elif key == "anyOf":
            if all(_errors(sub, value, root, path) for sub in want):
                out.append(f"{path}: matches none of anyOf")
        else:
            raise AssertionError(f"keyword {key!r} at {path or 'the top'} is not known to this validator")
    return out


def schema_errors(doc: Any, sch: dict | None = None) -> list[str]:
    """Problems of ``doc`` under the schema, as ``PATH: what``; ``jsonschema``, when installed, must agree."""
    sch = sch or json.loads(SCHEMA_FILE.read_text(encoding="utf-8"))
    mine = _errors(sch, doc, sch)
    try:
        import jsonschema
    except ImportError:
        return mine
    theirs = list(jsonschema.Draft202012Validator(sch).iter_errors(doc))
    assert bool(theirs) == bool(mine), (theirs, mine)
    return mine


# -- the checked-in documents ---------------------------------------------------------


def test_checked_in_schema_is_the_generated_one():
    assert json.loads(SCHEMA_FILE.read_text(encoding="utf-8")) == scenario_json_schema()
    docs = scenario_docs.documents(ROOT / "docs")
    assert SCHEMA_FILE.read_text(encoding="utf-8") == docs[SCHEMA_FILE], "run python -m formation.scenario_docs"


def test_parameter_tables_of_the_docs_are_up_to_date():
    md = ROOT / "docs" / "scenarios.md"
    fresh = scenario_docs.documents(ROOT / "docs")[md]
    assert md.read_text(encoding="utf-8") == fresh, "run python -m formation.scenario_docs"


def test_check_mode_reports_stale_documents(tmp_path, capsys):
    docs = tmp_path / "docs"
    docs.mkdir()
    md = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    (docs / "scenarios.md").write_text(md.replace("| `D` | `3.0` |", "| `D` | `4.0` |"), encoding="utf-8")
    assert scenario_docs.main(["--docs", str(docs), "--check"]) == 1
    assert not (docs / "scenario.schema.json").exists()
    assert "out of date" in capsys.readouterr().out
    assert scenario_docs.main(["--docs", str(docs)]) == 0
    assert (docs / "scenarios.md").read_text(encoding="utf-8") == md
    assert (docs / "scenario.schema.json").read_text(encoding="utf-8") == SCHEMA_FILE.read_text(encoding="utf-8")
    assert scenario_docs.main(["--docs", str(docs), "--check"]) == 0


def test_schema_shape():
    sch = scenario_json_schema()
    assert sch["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert list(sch["properties"]) == ["name", "supervisor", "robot", "sim", "gains", "ll", "switching", "dynamics",
                                       "control", "noise", "disturbance", "comm", "reference", "follower", "obstacle",
                                       "formation", "change"]
    dyn = sch["$defs"]["DynamicsTable"]
    assert dyn["properties"]["model"]["enum"] == list(fm.dynamics_names()) and dyn["additionalProperties"] is False
    assert {"accel", "alpha", "wheelbase", "steer_max"} <= set(dyn["properties"])
    assert not schema_errors({**PAPER, "dynamics": {"model": "unicycle-accel", "accel": 1.0}}, sch)
    assert schema_errors({**PAPER, "dynamics": {"model": "car"}}, sch)
    assert sch["required"] == ["reference", "follower"] and sch["additionalProperties"] is False
    defs = sch["$defs"]
    robot = defs["RobotParams"]["properties"]
    assert robot["D"] == {"default": 3.0, "description": robot["D"]["description"], "minimum": fm.scenario.MIN_LENGTH,
                          "maximum": fm.scenario.MAX_MAGNITUDE, "type": "number", "unit": "m"}
    assert "default" not in robot["v_max"] and robot["v_max"]["x-allow-inf"] is True  # JSON has no inf
    assert "maximum" not in robot["v_max"] and robot["v_max"]["exclusiveMinimum"] == 0
    assert defs["SimParams"]["properties"]["save_every"]["type"] == "integer"
    assert [x["type"] for x in defs["Gains"]["properties"]["vr"]["anyOf"]] == ["number", "array"]
    assert defs["ReferenceSpec"]["required"] == ["pose", "velocity"]
    assert defs["FollowerSpec"]["required"] == ["name", "pose", "offset"]
    assert defs["SwitchParams"]["properties"]["px_velocity"]["enum"] == ["leader", "zero"]
    sup = sch["properties"]["supervisor"]["anyOf"]
    assert set(sup[0]["enum"]) == set(fm.supervisor_names())
    assert not schema_errors({**PAPER, "supervisor": "proposed+filter"}, sch)
    assert schema_errors({**PAPER, "supervisor": "magic+filter"}, sch)
    assert sch["properties"]["follower"]["minItems"] == 1
    for name, model in (("RobotParams", fm.RobotParams), ("SimParams", fm.SimParams), ("Gains", fm.Gains),
                        ("LLParams", fm.LLParams), ("SwitchParams", fm.SwitchParams)):
        assert list(defs[name]["properties"]) == list(model.model_fields), name  # field order kept
        assert defs[name]["additionalProperties"] is False
    json.dumps(sch, allow_nan=False)  # plain JSON


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_scenario_file_validates_against_the_schema(path):
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    assert schema_errors(doc) == []
    fm.parse_scenario(doc, str(path))  # and against the declarations themselves


@pytest.mark.parametrize(
    ("change", "where"),
    [
        (lambda d: d["robot"].update(DD=3.0), ".robot.DD"),
        (lambda d: d["robot"].update(D=-1.0), ".robot.D"),
        (lambda d: d["robot"].update(D=math.inf), ".robot.D"),
        (lambda d: d["robot"].update(v_max=0.0), ".robot.v_max"),
        (lambda d: d["sim"].update(save_every=1.5), ".sim.save_every"),
        (lambda d: d["gains"].update(vr=[1.0]), ".gains.vr"),
        (lambda d: d["gains"].update(vr=-1.0), ".gains.vr"),
        (lambda d: d["switching"].update(px_velocity="fast") if "switching" in d else d.update(
            switching={"px_velocity": "fast"}), ".switching.px_velocity"),
        (lambda d: d["reference"].pop("pose"), ".reference.pose"),
        (lambda d: d["reference"].update(velocity=[0.0, 0.0]), ".reference.velocity[0]"),
        (lambda d: d["follower"][0].update(offset=[1.0, 0.0]), ".follower[0].offset[1]"),
        (lambda d: d["follower"][0].update(name=""), ".follower[0].name"),
        (lambda d: d.update(follower=[]), ".follower"),
        (lambda d: d.pop("reference"), ".reference"),
        (lambda d: d.update(supervisor="magic"), ".supervisor"),
    ],
)
def test_the_schema_refuses_what_the_reader_refuses(change, where):
    doc = copy.deepcopy(PAPER)
    change(doc)
    with pytest.raises(fm.ScenarioError):
        fm.parse_scenario(doc, "x.toml")
    errors = schema_errors(doc)
    assert any(e.startswith(where + ":") for e in errors), errors


VALUES = st.sampled_from(
    [math.inf, -math.inf, math.nan, 1e308, -1e300, 1e10, 1e9, 5e-324, 1e-9, 0.0, -0.0, -1.0, 0.5, 2.0, 3, 0, -2,
     10**400, True, "3", "leader", "zero", "", [1.0], [1.0, 2.0], [1.0, 2.0, 3.0], [0.0, 0.0], {}, {"a": 1.0}]
)


def _locations(doc: Any, prefix: tuple = ()) -> list[tuple]:
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    out = []
    for k, v in items:
        out.append((*prefix, k))
        out += _locations(v, (*prefix, k))
    return out


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_the_schema_accepts_every_file_the_reader_accepts(data):
    """The schema is never stricter than the declarations: a file formation reads is valid for an editor too."""
    doc = copy.deepcopy(data.draw(st.sampled_from([tomllib.loads(p.read_text(encoding="utf-8")) for p in FILES])))
    for _ in range(data.draw(st.integers(1, 2))):
        *parent, key = data.draw(st.sampled_from(_locations(doc)))
        node = doc
        for k in parent:
            node = node[k]
        node[key] = copy.deepcopy(data.draw(VALUES))
    try:
        fm.parse_scenario(doc, "x.toml")
    except fm.ScenarioError:
        return
    assert schema_errors(doc) == []


# -- Python and TOML: one set of checks ----------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "key", "value"),
    [
        (fm.RobotParams, "D", -1.0), (fm.RobotParams, "D", 1e-9), (fm.RobotParams, "D", "3"),
        (fm.RobotParams, "D", True), (fm.RobotParams, "D", 10**400), (fm.RobotParams, "d", -0.5),
        (fm.RobotParams, "v_max", -math.inf), (fm.RobotParams, "v_max", 5e9), (fm.RobotParams, "comm_range", math.nan),
        (fm.SimParams, "dt", 0.0), (fm.SimParams, "duration", math.inf), (fm.SimParams, "save_every", 0),
        (fm.SimParams, "save_every", 2.0), (fm.Gains, "vr", [1.0, -1.0]), (fm.Gains, "ll", [1.0, 1e300]),
        (fm.Gains, "vr", [1.0, "x"]), (fm.LLParams, "damping", 1e-9), (fm.LLParams, "escape_speed", math.inf),
        (fm.SwitchParams, "max_dwell", 0.0), (fm.SwitchParams, "px_velocity", "fast"),
        (fm.SwitchParams, "px_velocity", 3), (fm.SwitchParams, "hysteresis", -1.0),
    ],
)
def test_python_and_toml_say_the_same(cls, key, value):
    with pytest.raises(fm.ScenarioError) as in_python:
        cls(**{key: tuple(value) if isinstance(value, list) else value})
    doc = copy.deepcopy(PAPER)
    doc.setdefault(cls.table, {})[key] = value
    with pytest.raises(fm.ScenarioError) as in_toml:
        fm.parse_scenario(doc, "x.toml")
    p, t = in_python.value, in_toml.value
    assert (p.source, t.source) == ("<scenario>", "x.toml")
    assert (p.key, p.message) == (t.key, t.message)
    assert p.key.startswith(cls.table)


def test_python_messages_read_like_the_file_ones():
    cases = [
        (lambda: fm.RobotParams(D=-1), "<scenario>: robot.D: expected a body radius > 0, got -1"),
        (lambda: fm.RobotParams(DD=1), "<scenario>: robot.DD: unknown key; did you mean 'D'?"),
        (lambda: fm.Gains(vr=(1.0, -1.0)), "<scenario>: gains.vr: expected gains > 0, got [1.0, -1.0]"),
        (lambda: fm.Gains(vr=(1.0, 1e300)), "<scenario>: gains.vr[1]: expected a number between -1e+09 and 1e+09 "
                                            "(formation.scenario.MAX_MAGNITUDE), got 1e+300"),
        (lambda: fm.SwitchParams(px_velocity="fast"), "<scenario>: switching: px_velocity must be 'leader' or "
                                                      "'zero', got 'fast'"),
        (lambda: fm.SimParams(save_every=0), "<scenario>: sim.save_every: expected an integer >= 1, got 0"),
        (lambda: fm.LLParams(damping=1e-9), "<scenario>: ll.damping: expected a value >= 1e-06 (l-l inputs near "
                                            "the singular line scale as 1/damping), got 1e-09"),
    ]
    for make, text in cases:
        with pytest.raises(fm.ScenarioError) as err:
            make()
        assert str(err.value) == text


@pytest.mark.parametrize(
    ("gains", "expected"),
    [
        ({"vr": 0.2}, "vr=(0.2, 0.2)"), ({"vr": 3}, "vr=(3.0, 3.0)"), ({"ll": [0.5, 0.25]}, "ll=(0.5, 0.25)"),
    ],
)
def test_a_toml_scalar_stands_for_a_pair(gains, expected):
    doc = copy.deepcopy(PAPER)
    doc["gains"] = gains
    assert expected in repr(fm.parse_scenario(doc).gains)


def test_toml_scalar_gain_errors_name_the_key_without_an_index():
    for value, text in ((-1.0, "gains.vr: expected gains > 0, got [-1.0, -1.0]"),
                        ("a", "gains.vr: expected a number, got a string ('a')"),
                        (1e300, "gains.vr: expected a number between")):
        doc = copy.deepcopy(PAPER)
        doc["gains"] = {"vr": value}
        with pytest.raises(fm.ScenarioError) as err:
            fm.parse_scenario(doc, "x.toml")
        assert str(err.value).startswith("x.toml: " + text)


def test_a_scenario_checks_its_tables_again_with_its_source(paper):
    """A table that skipped validation (model_construct) is still refused, and named in the scenario's file."""
    from dataclasses import replace

    with pytest.raises(fm.ScenarioError) as err:
        replace(paper, robot=fm.RobotParams.model_construct(D=-1.0, d=1.0, delta=0.1, v_max=math.inf,
                                                              omega_max=math.inf, comm_range=math.inf))
    assert str(err.value) == "paper: robot.D: expected a body radius > 0, got -1"
    with pytest.raises(fm.ScenarioError, match=r"^paper: sim: expected a SimParams, got a table$"):
        replace(paper, sim={"dt": 0.01})
    with pytest.raises(fm.ScenarioError, match=r"^paper: follower\[1\]: expected a FollowerSpec, got a tuple of 3$"):
        replace(paper, followers=(paper.followers[0], ("F2", (0.0, 0.0, 0.0), (1.0, 1.0))))
    with pytest.raises(fm.ScenarioError, match=r"^paper: follower: expected a tuple of FollowerSpec, got NoneType$"):
        replace(paper, followers=None)
    with pytest.raises(fm.ScenarioError, match=r"^paper: sim.dt: expected a step > 0, got -1$"):
        paper.with_options(dt=-1.0)


# -- the parameter classes are values -----------------------------------------------------------------


def test_params_are_frozen_hashable_values():
    rp = fm.RobotParams(D=2)
    assert rp == fm.RobotParams(D=2.0) and hash(rp) == hash(fm.RobotParams(D=2.0)) and rp != fm.RobotParams()
    assert isinstance(rp.D, float) and rp.safety == 6.0 and rp.ll_clearance == 2 * 3.0 + 2.0 + 0.1
    with pytest.raises(Exception, match="frozen"):
        rp.D = 5.0  # type: ignore[misc]
    assert {fm.SimParams(), fm.SimParams()} == {fm.SimParams()}
    assert pickle.loads(pickle.dumps(fm.SwitchParams(px_velocity="zero"))) == fm.SwitchParams(px_velocity="zero")
    assert fm.SimParams(20.0, 0.02) == fm.SimParams(duration=20.0, dt=0.02)  # positional, as the dataclasses were
    with pytest.raises(TypeError):
        fm.SimParams(20.0, duration=10.0)


def test_params_replace_validates_and_as_dict_keeps_the_order():
    sp = fm.SimParams()
    assert sp.replace(dt=0.02) == fm.SimParams(dt=0.02) and sp.replace(dt=0.02).steps == 2000
    with pytest.raises(fm.ScenarioError, match=r"sim\.dt: expected a step > 0"):
        sp.replace(dt=-1.0)
    assert list(fm.SwitchParams().as_dict()) == ["min_dwell", "hysteresis", "exit_tol", "max_dwell", "circle_margin",
                                                 "px_velocity", "line_margin"]
    assert fm.Gains().as_dict() == {"vr": (1.0, 1.0), "ll": (1.0, 1.0)}


def test_repr_is_that_of_the_dataclasses():
    """Sweep fingerprints hash repr(scenario): the parameter classes print as before."""
    assert repr(fm.RobotParams()) == "RobotParams(D=3.0, d=1.0, delta=0.1, v_max=inf, omega_max=inf, comm_range=inf)"
    assert str(fm.Gains(vr=(0.2, 0.1))) == "Gains(vr=(0.2, 0.1), ll=(1.0, 1.0))"
    assert repr(fm.SwitchParams()) == ("SwitchParams(min_dwell=0.25, hysteresis=1.0, exit_tol=1.0, max_dwell=20.0, "
                                       "circle_margin=0.1, px_velocity='leader', line_margin=3.0)")
    assert repr(fm.LLParams()) == "LLParams(sing_threshold=0.1, damping=0.1, min_length=1e-06, escape_speed=1.0)"
    assert repr(fm.SimParams()) == "SimParams(duration=40.0, dt=0.01, save_every=1)"


def test_scenario_toml_round_trip_is_unchanged(paper):
    text = scenario_to_toml(paper)
    assert "[gains]\nvr = [0.2, 0.1]\nll = [0.5, 0.5]\n" in text
    assert "[robot]\nD = 3.0\nd = 1.0\ndelta = 0.1\nv_max = inf\nomega_max = inf\ncomm_range = inf\n" in text
    assert fm.parse_scenario(tomllib.loads(text), "paper.toml").gains == paper.gains


def test_builtin_paper_is_among_the_files():
    assert FILES[0].read_text(encoding="utf-8") == resources.files("formation.scenarios").joinpath(
        "paper.toml").read_text("utf-8")


def test_the_reader_of_sweep_specs_uses_the_same_declarations():
    from formation.schema.reader import Reader

    rd = Reader("s.toml")
    assert rd.params({"vr": 0.5}, "gains", fm.Gains) == fm.Gains(vr=(0.5, 0.5))
    for data, text in (({"vv": 1.0}, "s.toml: gains.vv: unknown key; allowed: vr, ll"),
                       ({"vrr": 1.0}, "s.toml: gains.vrr: unknown key; did you mean 'vr'?"),
                       ({"vr": [1.0, 0.0]}, "s.toml: gains.vr: expected gains > 0, got [1.0, 0.0]"),
                       ([1.0], "s.toml: gains: expected a table, got a list of 1")):
        with pytest.raises(fm.ScenarioError) as err:
            rd.params(data, "gains", fm.Gains)
        assert str(err.value) == text
    assert rd.number(3, "dt") == 3.0 and isinstance(rd.number(3, "dt"), float)
    with pytest.raises(fm.ScenarioError, match=r"^s.toml: dt: expected a finite number, got inf$"):
        rd.number(math.inf, "dt")
    with pytest.raises(fm.ScenarioError, match=r"^s.toml: trials: expected an integer, got a boolean \(true\)$"):
        rd.integer(True, "trials")
    assert rd.vector([1, 2], "draw.radius", 2, "an annulus [min, max]") == (1.0, 2.0)
    with pytest.raises(fm.ScenarioError, match=r"^s.toml: draw.radius: expected an annulus \[min, max\] \(a list of 2"):
        rd.vector([1.0], "draw.radius", 2, "an annulus [min, max]")
