"""Results stay bit-identical across refactors.

``tests/golden/digests.json`` holds sha256 digests of ``trajectory.csv``,
``events.csv``, ``summary.json`` and ``scenario.toml`` of every example under
every supervisor, and of the rows of a 500-trial sweep, written by the commit
named in the file (``python tests/golden/make_golden.py --write``). A change
that is meant to change results regenerates the file and says so.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
import make_golden as golden

DIGESTS = json.loads((Path(__file__).parent / "golden" / "digests.json").read_text())


def test_every_example_and_supervisor_has_a_digest():
    want = {f"{sc}|{sup}" for sc in golden.SCENARIOS for sup in golden.SUPERVISORS}
    assert set(DIGESTS["runs"]) == want


@pytest.mark.parametrize("scenario", golden.SCENARIOS)
@pytest.mark.parametrize("supervisor", golden.SUPERVISORS)
def test_run_outputs_bit_identical(scenario, supervisor):
    got = golden.run_digests(scenario, supervisor)
    assert got == DIGESTS["runs"][f"{scenario}|{supervisor}"]


def test_sweep_rows_bit_identical():
    assert DIGESTS["sweep_settings"] == golden.SWEEP
    assert golden.sweep_digests() == DIGESTS["sweep"]
