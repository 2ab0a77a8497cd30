"""formation report: the table's statistics, the two figures, the self-contained HTML and bad input."""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

import formation as fm
from _main import run_main as run
from formation.metrics import wilson
from formation.report import (
    OUTCOMES,
    PERCENTILES,
    ReportError,
    figure_min_distance_cdf,
    figure_start_map,
    load_results,
    outcome,
    report_table,
    write_report,
)
from formation.sweep import SweepSpec, run_sweep

FILES = ["report.md", "report.html", "report-min-distance.png", "report-starts.png"]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    base = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains()).with_options(dt=0.05, duration=20.0)
    spec = SweepSpec(base, trials=24, seed=5, supervisors=("vr-only", "proposed"), chunk=12)
    out = tmp_path_factory.mktemp("sweep")
    run_sweep(spec, out)
    return out


def test_wilson_known_values():
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    low, high = wilson(0, 1000)
    assert low == 0.0 and high == pytest.approx(0.00383, abs=1e-5)
    assert wilson(1000, 1000)[1] == 1.0
    with pytest.raises(ValueError, match="positive count"):
        wilson(0, 0)


@given(st.integers(1, 100_000), st.data())
def test_wilson_brackets_the_rate(n, data):
    k = data.draw(st.integers(0, n))
    low, high = wilson(k, n)
    assert 0.0 <= low <= k / n <= high <= 1.0
    assert high - low <= 2 * 1.96 * math.sqrt(0.25 / n) + 1e-12  # never wider than the worst normal case


def _frame() -> pd.DataFrame:
    """A hand-made results table: 4 runs of A (one contact), 3 of B (none)."""
    return pd.DataFrame({
        "supervisor": ["A"] * 4 + ["B"] * 3,
        "trial": [0, 1, 2, 3, 0, 1, 2],
        "contact": [True, False, False, False, False, False, False],
        "min_distance": [1.0, 7.0, 8.0, 9.0, 6.5, 7.5, 9.5],
        "reached": [False, True, True, False, True, True, True],
        "time_to_formation": [np.nan, 10.0, 20.0, np.nan, 12.0, 14.0, 40.0],
        "switches": [2, 0, 4, 6, 1, 1, 1],
        "path_length": [10.0, 20.0, 30.0, 40.0, 1.0, 2.0, 3.0],
        "control_effort": [1.0, 1.0, 1.0, 5.0, 2.0, 2.0, 2.0],
        "x0": 0.0, "y0": 0.0, "x1": [1.0, 2, 3, 4, 5, 6, 7], "y1": 1.0, "x2": 2.0, "y2": [3.0, 4, 5, 6, 7, 8, 9],
    })


def test_table_statistics():
    meta = {"supervisors": ["B", "A"], "chunk_seconds": {"A-00000": 1.5, "A-00001": 2.0, "B-00000": 4.0}}
    t = report_table(_frame(), meta)
    assert list(t.index) == ["B", "A"]  # the sweep's order
    a, b = t.loc["A"], t.loc["B"]
    assert (a["runs"], a["contacts"], a["contact_rate"]) == (4, 1, 0.25)
    assert (a["contact_low"], a["contact_high"]) == pytest.approx(wilson(1, 4))
    for p in PERCENTILES:
        assert a[f"min_distance_p{p}"] == pytest.approx(np.percentile([1.0, 7.0, 8.0, 9.0], p))
    assert a["reach_rate"] == 0.5 and a["median_time_to_formation"] == 15.0  # of the reached runs only
    assert b["median_time_to_formation"] == 14.0
    assert a["mean_switches"] == 3.0 and a["mean_path_length"] == 25.0 and a["mean_control_effort"] == 2.0
    assert a["compute_seconds"] == 3.5 and b["compute_seconds"] == 4.0
    assert math.isnan(report_table(_frame())["compute_seconds"].iloc[0])  # not recorded
    none = _frame().assign(reached=False)
    assert math.isnan(report_table(none).loc["A", "median_time_to_formation"])


def test_outcome_codes():
    df = _frame()
    assert outcome(df).tolist() == [2, 0, 0, 1, 0, 0, 0]
    assert [name for name, _ in OUTCOMES] == ["reached, no contact", "not reached, no contact", "contact",
                                             "failed (non-finite)"]
    assert outcome(df.assign(error=["", "", "x", "", "", "", ""])).tolist() == [2, 0, 3, 1, 0, 0, 0]


def test_figures_show_every_run():
    df = _frame()
    _, ax = figure_min_distance_cdf(df, {"D": 3.0, "d": 1.0})
    lines = [ln for ln in ax.get_lines() if ln.get_label() in ("A", "B")]
    assert [len(ln.get_xdata()) for ln in lines] == [4, 3]
    assert sorted(ln.get_xdata()[0] for ln in ax.get_lines() if "2D" in ln.get_label() or "D+d" in ln.get_label()) \
        == [6.0, 8.0]
    _fig, axes = figure_start_map(df)
    assert axes.shape == (2, 2)  # followers x supervisors
    for c, sup in enumerate(["A", "B"]):
        for r in range(2):
            pts = np.concatenate([col.get_offsets() for col in axes[r, c].collections])
            g = df[df["supervisor"] == sup]
            assert len(pts) == len(g)
            np.testing.assert_allclose(np.sort(pts[:, 1]), np.sort(g[f"y{r + 1}"] - g["y0"]))
        # each outcome is drawn in its colour
        colours = [tuple(np.round(col.get_facecolor()[0][:3], 3)) for col in axes[0, c].collections
                   if len(col.get_offsets())]
        assert len(colours) == len(set(outcome(df[df["supervisor"] == sup])))


def test_write_report_files(sweep_dir):
    paths = write_report(sweep_dir)
    assert [p.name for p in paths] == FILES and all(p.stat().st_size > 0 for p in paths)
    df, meta = load_results(sweep_dir)
    table = report_table(df, meta)
    md = (sweep_dir / "report.md").read_text()
    for sup, r in table.iterrows():
        row = next(line for line in md.splitlines() if line.startswith(f"| {sup} |"))
        assert f"{r['contact_rate']:.3f} [{r['contact_low']:.3f}, {r['contact_high']:.3f}]" in row
        assert f"| {int(r['runs'])} |" in row and f"{r['reach_rate']:.3f}" in row
    assert "24 random trials of scenario `paper`, seed 5" in md
    assert "(report-min-distance.png)" in md and "(report-starts.png)" in md
    page = (sweep_dir / "report.html").read_text()
    srcs = re.findall(r'src="([^"]*)"', page)
    assert len(srcs) == 2 and all(s.startswith("data:image/png;base64,") for s in srcs)  # self-contained
    for s, name in zip(srcs, FILES[2:], strict=True):
        assert base64.b64decode(s.split(",", 1)[1]) == (sweep_dir / name).read_bytes()
    assert "href=" not in page and "<script" not in page


def test_report_cli(sweep_dir, tmp_path, capsys):
    code, out, err = run(["report", str(sweep_dir), "--out", str(tmp_path / "r")], capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("vr-only ") and lines[1].startswith("proposed ")
    assert "(24 runs)" in lines[0] and "contact" in lines[0]
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == sorted([*FILES, ".formation.json"])  # marked


def test_report_of_a_scenario_sweep(tmp_path, capsys):
    code, _, err = run(["sweep", "figure6", "case3",
                        "--out", str(tmp_path), "--no-progress"], capsys)
    assert code == 0, err
    code, _out, err = run(["report", str(tmp_path)], capsys)
    assert code == 0, err
    md = (tmp_path / "report.md").read_text()
    assert "2 scenarios: `figure6`, `case3`." in md and "## Per scenario" in md
    # figure6: the baseline runs into contact, the proposed scheme does not (tests/test_examples.py)
    assert "| figure6 | baseline | 1 | yes |" in md and "| figure6 | proposed | 1 | no |" in md


def _bad_folders(root, sweep_dir):
    """(folder, message fragment) for each kind of bad input."""
    missing = root / "missing"
    empty = root / "empty"
    empty.mkdir()
    corrupt = root / "corrupt"
    corrupt.mkdir()
    (corrupt / "results.parquet").write_bytes(b"PAR1 not really")
    foreign = root / "foreign"
    foreign.mkdir()
    pd.DataFrame({"a": [1]}).to_parquet(foreign / "results.parquet")
    norows = root / "norows"
    norows.mkdir()
    pd.read_parquet(sweep_dir / "results.parquet").iloc[:0].to_parquet(norows / "results.parquet")
    badjson = root / "badjson"
    badjson.mkdir()
    (badjson / "results.parquet").write_bytes((sweep_dir / "results.parquet").read_bytes())
    (badjson / "sweep.json").write_text("{not json")
    listjson = root / "listjson"
    listjson.mkdir()
    (listjson / "results.parquet").write_bytes((sweep_dir / "results.parquet").read_bytes())
    (listjson / "sweep.json").write_text(json.dumps([1, 2]))
    return [
        (missing, "no such folder"),
        (empty, "results.parquet: not found"),
        (corrupt, "cannot read Parquet"),
        (foreign, "missing columns supervisor, trial"),
        (norows, "no rows"),
        (badjson, "sweep.json: not valid JSON"),
        (listjson, "sweep.json: expected a JSON object"),
    ]


def test_bad_input_is_one_line_exit_2_and_writes_nothing(sweep_dir, tmp_path, capsys):
    for folder, fragment in _bad_folders(tmp_path, sweep_dir):
        before = sorted(p.name for p in folder.iterdir()) if folder.exists() else None
        code, out, err = run(["report", str(folder)], capsys)
        assert code == 2, (folder, err)
        assert len(err.strip().splitlines()) == 1 and fragment in err, err
        assert "Traceback" not in err and out == ""
        after = sorted(p.name for p in folder.iterdir()) if folder.exists() else None
        assert after == before  # nothing half-written
        with pytest.raises(ReportError):
            write_report(folder)


def test_breakdown_by_formation_and_by_scenario():
    from formation.report import breakdown_table

    df = _frame().assign(r1=[10.0, 10, 0, 0, 10, 0, 0], l1=12.0, r2=-10.0, l2=1.0, scenario="paper")
    parts = breakdown_table(df, {"kind": "random", "supervisors": ["A", "B"]})
    assert list(parts["group"].unique()) == ["F1 (10, 12), F2 (-10, 1)", "F1 (0, 12), F2 (-10, 1)"]
    a10 = parts[(parts["supervisor"] == "A") & (parts["group"] == "F1 (10, 12), F2 (-10, 1)")].iloc[0]
    assert (a10["runs"], a10["contact_rate"], a10["min_distance_min"], a10["reach_rate"]) == (2, 0.5, 1.0, 0.5)
    assert parts["runs"].sum() == len(df)
    assert breakdown_table(df.assign(r1=10.0), {"kind": "random"}) is None  # one formation: nothing to break down
    by_scenario = breakdown_table(df.assign(scenario=["s0", "s1", "s2", "s3", "s0", "s1", "s2"]), {"kind": "scenarios"})
    assert list(by_scenario["group"].unique()) == ["s0", "s1", "s2", "s3"]
    assert (by_scenario["runs"] == 1).all() and len(by_scenario) == 7


def test_report_breaks_down_drawn_formations(tmp_path):
    from formation.sweep import Draw

    base = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains()).with_options(dt=0.05, duration=5.0)
    sets = (((10.0, 10.0), (-10.0, 1.0)), ((0.0, 12.0), (0.0, 24.0)))
    spec = SweepSpec(base, trials=10, seed=2, supervisors=("proposed",), draw=Draw(offsets=sets))
    run_sweep(spec, tmp_path)
    write_report(tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert "## Per formation" in md
    assert "| F1 (10, 10), F2 (-10, 1) | proposed |" in md and "| F1 (0, 12), F2 (0, 24) | proposed |" in md
    assert "Per formation" in (tmp_path / "report.html").read_text()
