"""``formation sweep``: a spec file in, results.parquet and a summary out."""

from __future__ import annotations

import pandas as pd
import pytest

from formation.cli import main

SPEC = """scenario = "paper"
trials = 6
seed = 3
supervisors = ["vr-only", "proposed"]
chunk = 4
duration = 4.0
dt = 0.05
"""


def run(argv, capsys) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as ex:
        main(argv)
        raise SystemExit(0)
    out = capsys.readouterr()
    return ex.value.code or 0, out.out, out.err


def test_sweep_writes_results_and_summary(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    code, out, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert len(df) == 12 and set(df["supervisor"]) == {"vr-only", "proposed"}
    assert sorted(p.name for p in (tmp_path / "o" / "chunks").iterdir()) == [
        "proposed-00000.parquet", "proposed-00001.parquet", "vr-only-00000.parquet", "vr-only-00001.parquet"
    ]
    lines = [line for line in out.splitlines() if "contact" in line]
    assert len(lines) == 2 and all("(6 trials)" in line for line in lines)
    # resume: nothing to do, same rows
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--resume", "--no-progress"], capsys)
    assert code == 0, err
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "o" / "results.parquet"), df)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (SPEC.replace("seed = 3", "sed = 3"), "sed: unknown key; did you mean 'seed'?"),
        (SPEC.replace("trials = 6", "trials = 0"), "trials: expected a positive integer, got 0"),
        (SPEC.replace("trials = 6\n", ""), "trials: missing required key"),
        (SPEC.replace('"proposed"]', '"magic"]'), "supervisors: unknown supervisor 'magic'"),
        (SPEC.replace('scenario = "paper"', 'scenario = "nope"'), "nope: no such file and no built-in scenario"),
        (SPEC + "radius = [5.0]\n", "radius: expected an annulus [min, max]"),
        ("trials = = 1", "TOML syntax error"),
    ],
)
def test_bad_spec_is_one_line_exit_2(tmp_path, capsys, text, fragment):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "o").exists()


def test_bad_options(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    code, _, err = run(["sweep", str(spec), "--executor", "mpi"], capsys)
    assert code == 2 and "--executor: expected one of inprocess, processes, dask" in err
    code, _, err = run(["sweep", str(tmp_path / "missing.toml")], capsys)
    assert code == 2 and "file not found" in err
