"""``formation view`` / ``formation.write_view``: the page's data against the files, the page alone, the file rules.

The data embedded in a page is read back with ``json`` and compared with
``trajectory.csv``, ``events.csv`` and ``results.parquet`` read by pandas,
not with what the view code computed. The browser side is in
``tests/test_view_browser.py``.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import formation as fm
from _main import run_main
from formation.io import OutputError, read_marker, write_run
from formation.view import DATA_ID
from formation.view import data as view_data

_BLOCK = re.compile(r'<script type="application/json" id="' + DATA_ID + r'">(.*?)</script>', re.S)


def embedded(page: Path) -> dict:
    """The JSON block of a page, parsed."""
    blocks = _BLOCK.findall(page.read_text(encoding="utf-8"))
    assert len(blocks) == 1
    return json.loads(blocks[0])


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """The paper scenario (20 s) under proposed (switches, no contact) and vr-only (contacts), saved."""
    d = tmp_path_factory.mktemp("view")
    sc = fm.load_scenario("paper").with_options(duration=20.0)
    out = {}
    for sup in ("proposed", "vr-only"):
        out[sup] = write_run(fm.simulate(sc, sup), d / sup, figures=False)
    return out


def _trajectory(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "trajectory.csv", dtype={"robot": str, "mode": str}, keep_default_na=False)


def test_run_page_holds_the_trajectory_as_saved(runs, tmp_path):
    folder = runs["proposed"]
    page = fm.write_view(folder)
    assert page == folder / "view.html"
    data = embedded(page)
    df = _trajectory(folder)
    names = list(dict.fromkeys(df["robot"]))
    assert data["names"] == names and data["kind"] == "run"
    t = df[df["robot"] == names[0]]["t"].to_numpy()
    assert data["samples"] == len(t) and data["sample"] == list(range(len(t)))
    assert data["t"] == t.tolist()
    for i, n in enumerate(names):
        rows = df[df["robot"] == n]
        for c in ("x", "y", "theta"):
            assert data[c][i] == rows[c].tolist(), (n, c)
        assert [u["name"] for u in data["inputs"]] == ["v", "omega"]
        assert data["inputs"][0]["values"][i] == rows["v"].tolist()
        assert data["inputs"][1]["values"][i] == rows["omega"].tolist()
        assert [data["modes"][m]["name"] for m in data["mode"][i]] == rows["mode"].tolist()
    events = pd.read_csv(folder / "events.csv", keep_default_na=False)
    assert len(events) > 0
    assert [(e["t"], e["robot"], e["event"]) for e in data["events"]] == list(
        zip(events["t"], events["robot"], events["event"], strict=True))
    sc = fm.load_scenario(folder / "scenario.toml")
    assert (data["D"], data["d"]) == (sc.robot.D, sc.robot.d)


def test_distances_and_contacts_are_those_of_the_saved_samples(runs):
    folder = runs["vr-only"]
    data = embedded(fm.write_view(folder))
    df = _trajectory(folder)
    names = data["names"]
    xy = {n: df[df["robot"] == n][["x", "y"]].to_numpy() for n in names}
    t = df[df["robot"] == names[0]]["t"].to_numpy()
    D = fm.load_scenario(folder / "scenario.toml").robot.D
    dist = data["distance"]
    assert dist["all_pairs"] == 3 and dist["envelope"] is None
    expected_contacts = []
    for (a, b), values in zip(dist["pairs"], dist["values"], strict=True):
        d_ab = np.hypot(*(xy[names[a]] - xy[names[b]]).T)
        np.testing.assert_allclose(values, d_ab, rtol=0, atol=1e-12)
        inside = np.flatnonzero(d_ab < 2 * D)
        if inside.size:  # the contact intervals of the pair: runs of consecutive samples
            for run in np.split(inside, np.flatnonzero(np.diff(inside) > 1) + 1):
                expected_contacts.append((t[run[0]], t[run[-1]], a, b))
    assert expected_contacts, "vr-only on the paper scenario makes contact"
    assert sorted((c["t0"], c["t1"], c["a"], c["b"]) for c in dist["contacts"]) == sorted(expected_contacts)
    assert data["summary"]["contact"] is True


def test_the_page_needs_nothing_from_elsewhere(runs):
    text = fm.write_view(runs["proposed"]).read_text(encoding="utf-8")
    lowered = text.lower()
    for needle in ("http://", "https://", "//cdn", "<script src", "<link", "@import", "url(", "fetch(",
                   "xmlhttprequest", "import(", "<iframe", "<img"):
        assert needle not in lowered, needle
    assert text.count("<script") == 3  # the data, the shared code, the page's code


def test_names_from_files_stay_text(tmp_path):
    """A robot named like markup cannot end the data block or become markup."""
    sc = fm.load_scenario("paper").with_options(duration=3.0)
    f = sc.followers
    odd = "F</script><b>&1"
    sc = dataclasses.replace(sc, followers=(dataclasses.replace(f[0], name=odd), f[1]))
    folder = write_run(fm.simulate(sc), tmp_path / "odd", figures=False)
    page = fm.write_view(folder)
    text = page.read_text(encoding="utf-8")
    assert odd not in text and "<b>" not in text
    assert embedded(page)["names"] == ["R", odd, "F2"]
    assert "innerHTML" not in text


def test_a_long_run_keeps_every_kth_sample_and_the_last(runs, monkeypatch):
    folder = runs["proposed"]
    df = _trajectory(folder)
    t = df[df["robot"] == "R"]["t"].to_numpy()
    monkeypatch.setattr(view_data, "MAX_RUN_VALUES", 3 * 5 * 300)  # 300 samples' worth
    data = embedded(fm.write_view(folder))
    stride = int(np.ceil(len(t) / 300))
    expected = [*range(0, len(t), stride)]
    if expected[-1] != len(t) - 1:
        expected.append(len(t) - 1)
    assert data["sample"] == expected and data["samples"] == len(t)
    assert data["t"] == t[expected].tolist()
    assert data["x"][2] == df[df["robot"] == "F2"]["x"].to_numpy()[expected].tolist()


def test_view_replaces_only_its_own_file(runs, tmp_path):
    folder = runs["proposed"]
    fm.write_view(folder)
    assert "view.html" in read_marker(folder)["files"]
    fm.write_view(folder)  # its own: replaced
    other = tmp_path / "elsewhere" / "v.html"
    assert fm.write_view(folder, other) == other and other.is_file()  # a new file anywhere
    with pytest.raises(OutputError, match="formation did not write it"):
        fm.write_view(folder, other)  # not in a marked folder that lists it: kept
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "view.html").write_text("my notes")
    with pytest.raises(OutputError, match="formation did not write it"):
        fm.write_view(folder, mine / "view.html")
    assert (mine / "view.html").read_text() == "my notes"
    with pytest.raises(ValueError, match=r"expected an \.html file"):
        fm.write_view(folder, tmp_path / "v.txt")


def _damage_csv(folder: Path) -> None:
    (folder / "trajectory.csv").write_text("t,robot,x,y,theta,v,omega,mode\n0,R,nan,0,0,1,0,REF\n")


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda p: p / "nothing", "not a folder; expected the output folder of 'formation run' or 'formation sweep'"),
        (lambda p: p, "neither a run folder (trajectory.csv) nor a sweep folder (results.parquet)"),
        (lambda p: (p / "trajectory.csv").write_text("t\n") and p, "missing events.csv"),
    ],
)
def test_not_a_run_or_sweep_is_one_line_exit_2(tmp_path, capsys, make, fragment):
    code, _, err = run_main(["view", str(make(tmp_path))], capsys)
    assert code == 2 and err.startswith("formation: ") and err.count("\n") == 1 and fragment in err, err


def test_damaged_run_and_bad_out_are_one_line_exit_2(runs, tmp_path, capsys):
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(runs["proposed"], folder)
    (folder / "view.html").unlink(missing_ok=True)
    code, _, err = run_main(["view", str(folder), "--out", str(tmp_path / "v.png")], capsys)
    assert code == 2 and "expected an .html file" in err
    code, _, err = run_main(["view", str(folder), "--out", str(tmp_path)], capsys)
    assert code == 2 and "expected an .html file" in err
    (tmp_path / "d.html").mkdir()
    code, _, err = run_main(["view", str(folder), "--out", str(tmp_path / "d.html")], capsys)
    assert code == 2 and "is a folder" in err
    _damage_csv(folder)
    code, _, err = run_main(["view", str(folder)], capsys)
    assert code == 2 and err.count("\n") == 1 and "cannot read the saved run" in err and "non-finite" in err, err
    assert not (folder / "view.html").exists()


def test_cli_prints_the_file(runs, capsys):
    code, out, err = run_main(["view", str(runs["vr-only"])], capsys)
    assert code == 0 and err == "" and out.strip() == str(runs["vr-only"] / "view.html")


# ---------------------------------------------------------------------------------------------------------------
# Sweeps
# ---------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory) -> Path:
    pytest.importorskip("pyarrow")
    from formation.sweep import Draw, SweepSpec, run_sweep

    out = tmp_path_factory.mktemp("sweepview") / "sw"
    spec = SweepSpec(fm.load_scenario("paper").with_options(duration=6.0), trials=6, seed=5,
                     supervisors=("baseline", "proposed"), draw=Draw(radius=(10.0, 30.0)), chunk=3)
    run_sweep(spec, out)
    return out


def test_sweep_page_holds_the_rows(sweep_dir):
    page = fm.write_view(sweep_dir)
    assert page == sweep_dir / "view.html" and "view.html" in read_marker(sweep_dir)["files"]
    data = embedded(page)
    df = pd.read_parquet(sweep_dir / "results.parquet")
    cols = data["columns"]
    assert data["kind"] == "sweep" and data["supervisors"] == ["baseline", "proposed"]
    assert cols["trial"] == df["trial"].tolist() and cols["supervisor"] == df["supervisor"].tolist()
    assert cols["seed"] == [str(s) for s in df["seed"]]  # 63-bit: as text
    assert cols["min_distance"] == df["min_distance"].tolist() and cols["contact"] == df["contact"].tolist()
    assert [None if np.isnan(v) else v for v in df["time_to_formation"]] == cols["time_to_formation"]
    for s in data["starts"]:
        k = s["k"]
        assert s["x"] == (df[f"x{k}"] - df["x0"]).tolist() and s["y"] == (df[f"y{k}"] - df["y0"]).tolist()
    assert [s["k"] for s in data["starts"]] == [1, 2]
    assert data["folder"] == str(sweep_dir.resolve())
    text = page.read_text(encoding="utf-8").lower()
    assert "http://" not in text and "https://" not in text


def test_a_sweep_too_large_for_a_page_is_refused(sweep_dir, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(view_data, "MAX_SWEEP_ROWS", 5)
    code, _, err = run_main(["view", str(sweep_dir), "--out", str(tmp_path / "v.html")], capsys)
    assert code == 2 and "12 rows; a view holds at most 5" in err and not (tmp_path / "v.html").exists()


def test_the_obstacles_are_on_the_page_as_in_the_scenario(runs, tmp_path):
    """Each obstacle of the saved scenario.toml, in file order, with its numbers; none without obstacles."""
    folder = write_run(fm.simulate(fm.load_scenario("obstacles").with_options(duration=0.5), "vr-only"),
                       tmp_path / "obstacles", figures=False)
    sc = fm.load_scenario(folder / "scenario.toml")
    got = embedded(fm.write_view(folder))["obstacles"]
    assert [o["name"] for o in got] == [o.name for o in sc.obstacles]
    assert [o["kind"] for o in got] == [o.kind for o in sc.obstacles]
    for o, spec in zip(got, sc.obstacles, strict=True):
        if spec.kind == "circle":
            assert [o["x"], o["y"], o["r"]] == [*spec.center, spec.radius]
            assert [o["vx"], o["vy"]] == list(spec.velocity or (0.0, 0.0))
        elif spec.kind == "wall":
            assert [o["x0"], o["y0"], o["x1"], o["y1"]] == [*spec.start, *spec.end]
        else:
            assert list(zip(o["xs"], o["ys"], strict=True)) == [tuple(v) for v in spec.vertices]
    assert embedded(fm.write_view(runs["proposed"], tmp_path / "paper.html"))["obstacles"] == []
