"""Wrong types at the public Python API's edge: a TypeError naming the argument and what it expected (issue 12, E10)."""

from __future__ import annotations

import re

import pytest

import formation as fm
from formation.io import write_run
from formation.sweep import run_scenarios, run_sweep


@pytest.fixture(scope="module")
def sc() -> fm.Scenario:
    return fm.load_scenario("paper")


CASES = [
    ("simulate-name", lambda sc, o: fm.simulate("paper"), "simulate: scenario: expected a formation.Scenario"),
    ("simulate-sup", lambda sc, o: fm.simulate(sc, 123), "simulate: supervisor: expected a supervisor name (str)"),
    ("batch-plant", lambda sc, o: fm.simulate_batch("x", "proposed"),
     "simulate_batch: plant: expected a formation.Plant"),
    ("batch-sup", lambda sc, o: fm.simulate_batch(sc.to_plant(), 5), "simulate_batch: supervisor: expected"),
    ("write_run", lambda sc, o: write_run(None, o), "write_run: run: expected a formation.Run"),
    ("scenarios-str", lambda sc, o: run_scenarios("paper", ["proposed"], o),
     "run_scenarios: scenarios: expected a list"),
    ("scenarios-item", lambda sc, o: run_scenarios(["paper"], ["proposed"], o),
     "run_scenarios: scenarios[0]: expected a formation.Scenario"),
    ("supervisors-str", lambda sc, o: run_scenarios([sc], "proposed", o),
     "run_scenarios: supervisors: expected a list"),
    ("run_sweep", lambda sc, o: run_sweep("x.toml", o), "run_sweep: spec: expected a formation.SweepSpec"),
]


@pytest.mark.parametrize(("call", "says"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_wrong_types_are_one_clear_type_error(sc, tmp_path, call, says):
    out = tmp_path / "out"
    with pytest.raises(TypeError, match="^" + re.escape(says)):
        call(sc, out)
    assert not out.exists()  # refused before anything is written
