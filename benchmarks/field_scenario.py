"""Write the built-in scenario ``field``: trial 0 of the sweep ``field``, as a scenario file.

    python benchmarks/field_scenario.py [--check]

The ten robots of the scenario ``ten`` with trial 0's starts (each follower 0-8 m from
its place) among the obstacles of field 0, 120 s, under ``proposed+filter``. The file is
the draw written out (``formation.io.scenario_to_toml``) under a header;
``tests/test_sweep_field.py`` checks that it still is. ``--check`` writes nothing and
exits 1 when the file differs from what would be written.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from formation.io import scenario_to_toml
from formation.sweep import draw_trials, load_sweep_spec, trial_scenario

PATH = Path(__file__).resolve().parents[1] / "src" / "formation" / "scenarios" / "field.toml"
HEADER = """\
# Ten robots through an obstacle field: trial 0 of the sweep field, written out.
#
# The scenario ten's reference and nine followers (a wedge with a tail), each
# follower 0-8 m from its place, among the 20 circles and 3 polygons of the sweep
# field's field 0, 120 s, under the one-step safety filter. The sweep draws a field
# for every ten starts (docs/sweeps.md, "Obstacle fields"; docs/evaluation.md, "An
# obstacle field"). Written by benchmarks/field_scenario.py; do not edit by hand.
"""


def text() -> str:
    """The file's text: the header, then trial 0 of the sweep ``field`` under ``proposed+filter``."""
    spec = load_sweep_spec("field")
    sc = trial_scenario(spec.base, draw_trials(spec, [0])[0], "proposed+filter")
    return HEADER + scenario_to_toml(replace(sc, name="field"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when the file is out of date; write nothing")
    args = ap.parse_args()
    new = text()
    if args.check:
        same = PATH.is_file() and PATH.read_text(encoding="utf-8") == new
        print(f"{PATH}: {'up to date' if same else 'out of date'}")
        return 0 if same else 1
    PATH.write_text(new, encoding="utf-8")
    print(f"wrote {PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
