"""The built-in sweep specs (the evaluations) and ``make evaluate`` agree, and every spec runs.

Each spec is loaded with :func:`formation.sweep.load_sweep_spec` and two of its
trials run for 1 s under each of its supervisors (the evaluations themselves,
thousands of starts, are ``make evaluate``: docs/evaluation.md).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

import formation as fm
from formation.sweep import builtin_sweeps, load_sweep_spec, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = Path(fm.__file__).parent / "scenarios" / "sweeps"
SPECS = sorted(SWEEPS.glob("*.toml"))


def _evaluate_recipe() -> str:
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    m = re.search(r"^evaluate:.*\n((?:\t.*\n)+)", text, re.MULTILINE)
    assert m, "no evaluate target in the Makefile"
    return m.group(1)


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_make_evaluate_sweeps_and_reports_every_spec(path: Path) -> None:
    recipe = _evaluate_recipe()
    out = f"out/sweep-{path.stem}"
    assert f"sweep {path.stem} --backend auto --executor processes --out {out}" in recipe
    assert f"report {out}" in recipe
    # the spec's header comment gives the same two commands
    head = path.read_text(encoding="utf-8").split("\n\n")[0]
    assert f"formation sweep {path.stem} --backend auto" in head and f"formation report {out}" in head


def test_limit_specs_carry_their_limits() -> None:
    limits, accel, ref = (load_sweep_spec(name) for name in ("paper-limits", "paper-accel", "paper-10k"))
    for sp in (limits, accel):
        assert (sp.base.robot.v_max, sp.base.robot.omega_max) == (5.0, 2.0)
        assert sp.base.sim.duration == 60.0 and sp.seed == ref.seed and sp.draw == ref.draw
        assert sp.base.gains == ref.base.gains
        assert {"proposed", "proposed+filter", "proposed+backup"} <= set(sp.supervisors)
    assert type(limits.base.to_plant().dynamics).__name__ == "Unicycle"
    dyn = accel.base.to_plant().dynamics
    assert type(dyn).__name__ == "UnicycleAccel" and (dyn.accel, dyn.alpha) == (2.0, 4.0)
    assert math.isinf(ref.base.robot.v_max)


def test_ten_robot_places_are_apart() -> None:
    sp = load_sweep_spec("ten")
    assert len(sp.base.followers) == 9 and sp.base.sim.duration == 240.0
    places = [(0.0, 0.0), *(tuple(f.offset) for f in sp.base.followers)]
    gap = min(math.dist(a, b) for i, a in enumerate(places) for b in places[i + 1:])
    assert gap > 2 * (sp.base.robot.D + sp.base.robot.d)


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_spec_runs_two_trials_under_each_supervisor(path: Path, tmp_path: Path) -> None:
    sp = load_sweep_spec(path)
    n = 2 * max(1, len(sp.draw.levels))  # two starts at each level
    small = dataclasses.replace(sp, trials=n, chunk=n, base=sp.base.with_options(duration=1.0))
    df = run_sweep(small, tmp_path)
    assert len(df) == n * len(sp.supervisors) and set(df["supervisor"]) == set(sp.supervisors)
    assert (df["error"] == "").all() and df["min_distance"].notna().all()
    assert {"interventions", "infeasible_start", "start_certificate"} <= set(df.columns)


def test_every_spec_is_built_in_by_its_name() -> None:
    """Each shipped spec runs by name (``formation sweep NAME``), the same spec as its file."""
    assert list(builtin_sweeps()) == [p.stem for p in sorted(SPECS, key=lambda p: p.stem)]
    for path in SPECS:
        assert load_sweep_spec(path.stem).fingerprint() == load_sweep_spec(path).fingerprint()
