"""Fuzzing damaged run folders: mutated copies of a saved run through ``formation plot`` and ``animate``.

A valid run folder (``formation run paper``, 2 s) is copied and damaged:
JSON mutations of ``summary.json`` (values replaced by other JSON of any kind,
keys dropped, non-finite and huge numbers, the whole document replaced), CSV
mutations of ``trajectory.csv`` and ``events.csv`` (cells replaced by text,
empty cells, nan/inf/1e308, spreadsheet formulas, lines dropped or doubled,
the file truncated at a random byte, stray bytes) and a damaged
``scenario.toml``. Either the command succeeds (exit 0) or it exits 2 with
exactly one line ``formation: ...`` (``cannot read the saved run``); never a
traceback or another exit code (docs/outputs.md, principle 6).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formation.cli import main

#: Bounded for CI; FORMATION_FUZZ_EXAMPLES=500 for a longer hunt.
EXAMPLES = int(os.environ.get("FORMATION_FUZZ_RUN_EXAMPLES", "30"))


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fuzz-runs") / "R"
    r = subprocess.run(
        [sys.executable, "-m", "formation", "run", "paper", "--duration", "2", "--no-figures", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    return out


JSON_LEAF = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**30), 10**30), st.text(max_size=8),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e308, -1e308, 0.0, -1.0, 5]),
)
JSON_VALUE = st.recursive(
    JSON_LEAF, lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=5), kids, max_size=3),
    max_leaves=6,
)
CELLS = st.one_of(
    st.sampled_from(["", "nan", "inf", "-inf", "1e308", "-1e308", "abc", '"', "=1+1", "@SUM(1)", "Робот", "1,2",
                     "VR", "LL-case9", "F1", "leader", "0x10", "1e-320"]),
    st.text(max_size=6),
)


def _mutate_json(data: Any, draw) -> Any:
    how = draw(st.sampled_from(["replace", "drop", "whole", "nested"]))
    if how == "whole" or not isinstance(data, dict) or not data:
        return draw(JSON_VALUE)
    key = draw(st.sampled_from(sorted(data)))
    if how == "drop":
        data.pop(key)
    elif how == "nested" and isinstance(data[key], dict) and data[key]:
        sub = draw(st.sampled_from(sorted(data[key])))
        data[key][sub] = draw(JSON_VALUE)
    else:
        data[key] = draw(JSON_VALUE)
    return data


def _mutate_csv(text: str, draw) -> str:
    lines = text.split("\n")
    how = draw(st.sampled_from(["cell", "cell", "drop", "double", "truncate", "bytes"]))
    k = draw(st.integers(0, max(len(lines) - 1, 0)))
    if how == "cell" and lines[k]:
        cells = lines[k].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(CELLS)
        lines[k] = ",".join(cells)
    elif how == "drop":
        del lines[k]
    elif how == "double":
        lines.insert(k, lines[k])
    elif how == "truncate":
        return text[: draw(st.integers(0, len(text)))]
    elif how == "bytes":
        lines[k] += draw(st.sampled_from(["\x00", "\ufeff", ",,,", ",x", "\r", "\x1b[2J"]))
    return "\n".join(lines)


def _damage(folder: Path, file: str, data) -> None:
    path = folder / file
    text = path.read_text(encoding="utf-8")
    if file == "summary.json":
        out = json.dumps(_mutate_json(json.loads(text), data.draw), allow_nan=True)
    elif file == "scenario.toml":
        out = data.draw(st.sampled_from([text[: len(text) // 2], text.replace("D = 3.0", "D = 1e308"),
                                         text.replace("F1", "G1"), "", "name = 5\n"]))
    else:
        out = _mutate_csv(text, data.draw)
    path.write_bytes(out.encode("utf-8", "surrogatepass"))


def _check(capsys, *args: str) -> None:
    capsys.readouterr()
    try:
        main(list(args))
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    _, err = capsys.readouterr()
    if code == 0:
        assert all(line.startswith("formation: warning: ") for line in err.splitlines()), err
    else:
        assert code == 2, err
        assert err.startswith("formation: ") and err.count("\n") == 1 and "Traceback" not in err, err
        assert "internal error" not in err, err


@pytest.mark.parametrize("command", ["plot", "animate"])
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])
@given(data=st.data())
def test_damaged_run_folders_are_exit_0_or_2_with_one_line(saved_run, capsys, command, data):
    files = data.draw(st.lists(st.sampled_from(["summary.json", "trajectory.csv", "events.csv", "scenario.toml"]),
                               min_size=1, max_size=3, unique=True))
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "R"
        shutil.copytree(saved_run, folder)
        for f in files:
            _damage(folder, f, data)
        if command == "plot":
            _check(capsys, "plot", str(folder))
        else:
            _check(capsys, "animate", str(folder), "--no-progress", "--max-frames", "2")
