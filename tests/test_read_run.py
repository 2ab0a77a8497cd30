"""Reading a run folder back: formation.io.read_run gives the Run that write_run wrote."""

from __future__ import annotations

import json
import shutil
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import formation as fm
from formation.cli import main
from formation.io import as_run, read_run, write_run
from formation.run import Run
from formation.supervisor import supervisor_class

RUN_FILES = ("trajectory.csv", "events.csv", "summary.json", "scenario.toml")


@pytest.fixture(scope="module")
def runs(paper) -> dict[str, Run]:
    return {sup: fm.simulate(paper, sup, duration=12.0) for sup in ("proposed", "baseline", "cbf")}


@pytest.fixture(scope="module")
def folders(runs, tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("runs")
    return {sup: write_run(run, base / sup, figures=False, extra={"seed": 3}) for sup, run in runs.items()}


def copy_of(folder: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(folder, tmp_path / folder.name))


def edit_summary(folder: Path, change: Callable[[dict], object]) -> None:
    p = folder / "summary.json"
    s = json.loads(p.read_text())
    change(s)
    p.write_text(json.dumps(s))


@pytest.mark.parametrize("sup", ["proposed", "baseline", "cbf"])
def test_read_gives_the_run_back(runs, folders, sup):
    res, run = runs[sup], read_run(folders[sup])
    assert isinstance(run, Run)
    assert run.names == res.names and run.supervisor == sup
    assert run.modes == res.modes == supervisor_class(sup).modes  # the supervisor's own mode table
    assert (run.mode == res.mode).all() and (run.mode_names() == res.mode_names()).all()
    assert np.allclose(run.t, res.t) and np.allclose(run.q, res.q) and np.allclose(run.u, res.u)
    assert (run.states, run.inputs, run.columns) == (res.states, res.inputs, res.columns)
    assert run.scenario == replace(res.scenario, source=str(folders[sup] / "scenario.toml"))
    assert (run.D, run.d) == (res.D, res.d) and np.array_equal(run.offset, res.offset)
    sc = res.scenario
    assert run.summary == {
        **json.loads(json.dumps(res.summary)), "offsets": {f.name: list(f.offset) for f in sc.followers},
        "robot": {"D": sc.robot.D, "d": sc.robot.d, "delta": sc.robot.delta}, "seed": 3,
    }
    assert len(run.events) == len(res.events)
    for a, b in zip(run.events, res.events, strict=True):
        saved = {k: round(v, 10) if isinstance(v, float) else v for k, v in b.items()}  # as events.csv holds them
        assert a == {k: saved[k] for k in a} and set(a) == set(b) - {"mode"}  # read runs have no mode
    assert run.to_frame().columns.tolist() == res.to_frame().columns.tolist()


@pytest.mark.parametrize("sup", ["proposed", "baseline"])
def test_write_read_write_is_byte_identical(folders, sup, tmp_path):
    again = write_run(read_run(folders[sup]), tmp_path / "again", figures=False)
    for name in RUN_FILES:
        assert (again / name).read_bytes() == (folders[sup] / name).read_bytes(), name


def test_other_robot_models_columns(runs, tmp_path):
    """States and inputs come from the header: everything between robot and mode, inputs last."""
    res = runs["proposed"]
    accel = replace(res, q=np.concatenate([res.q, res.u], axis=-1), states=(*res.states, "v", "omega"))
    folder = write_run(accel, tmp_path / "accel", figures=False)
    header = (folder / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,robot,x,y,theta,v,omega,v_cmd,omega_cmd,mode"
    back = read_run(folder)
    assert back.states == ("x", "y", "theta", "v", "omega") and back.inputs == ("v", "omega")
    assert np.allclose(back.q, accel.q) and np.allclose(back.u, accel.u) and back.pose.shape[-1] == 3
    soc = replace(res, q=np.concatenate([res.q, res.q[..., :1] * 0 + 0.5], axis=-1), states=(*res.states, "soc"))
    back = read_run(write_run(soc, tmp_path / "soc", figures=False))
    assert (back.states, back.inputs) == (("x", "y", "theta", "soc"), ("v", "omega"))
    # Without the commanded inputs at the end every column is a state (nothing is lost).
    bare = replace(res, u=res.u[..., :0], inputs=())
    back = read_run(write_run(bare, tmp_path / "bare", figures=False))
    assert (back.states, back.inputs, back.u.shape) == (("x", "y", "theta"), (), (*res.mode.shape, 0))


def test_mode_table_of_unknown_supervisors(folders, tmp_path):
    folder = copy_of(folders["proposed"], tmp_path)
    names = read_run(folder).mode_names()
    for sup in ("my-own", "vr-only"):  # not registered / registered but without the LL-case modes
        edit_summary(folder, lambda s, sup=sup: s.update(supervisor=sup))
        run = read_run(folder)
        assert [m.name for m in run.modes[:2]] == ["REF", "VR"] and run.modes != supervisor_class("proposed").modes
        assert (run.mode_names() == names).all()
        ll = [m for m in run.modes if m.name.startswith("LL")]
        assert ll and all(m.ll and m.label == m.name and m.color == "#dddddd" for m in ll)


def test_scenario_toml_wins_and_summary_is_the_fallback(folders, tmp_path):
    folder = copy_of(folders["proposed"], tmp_path)
    edit_summary(folder, lambda s: (s["robot"].update(D=99.0), s["offsets"].update(F1=[5.0, 5.0])))
    run = read_run(folder)
    assert run.scenario is not None and (run.D, run.d) == (3.0, 1.0) and run.offset[1].tolist() == [10.0, 10.0]
    (folder / "scenario.toml").write_text("name = \n", encoding="utf-8")
    with pytest.warns(UserWarning, match=r"scenario\.toml: not used \(.*TOML syntax error"):
        run = read_run(folder)
    assert run.scenario is None and run.D == 99.0 and run.offset[1].tolist() == [5.0, 5.0]
    assert run.scenario_name == "paper"  # from summary.json
    shutil.copy(folders["baseline"] / "scenario.toml", folder / "scenario.toml")
    (folder / "scenario.toml").write_text(
        (folder / "scenario.toml").read_text().replace('name = "F2"', 'name = "F9"'), encoding="utf-8"
    )
    with pytest.warns(UserWarning, match=r"not used \(its robots R, F1, F9 are not those of trajectory\.csv"):
        assert read_run(folder).scenario is None
    (folder / "scenario.toml").unlink()
    edit_summary(folder, lambda s: [s.pop("robot"), s.pop("offsets")])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = read_run(folder)
    assert run.D is None and run.d is None and run.offset is None and run.safety is None
    with pytest.raises(ValueError, match="write_run: the run has no scenario"):
        write_run(run, tmp_path / "nope", figures=False)
    assert not (tmp_path / "nope").exists()


def test_as_run(runs, folders):
    assert as_run(runs["proposed"]) is runs["proposed"]
    assert as_run(str(folders["proposed"])).names == runs["proposed"].names
    with pytest.raises(TypeError, match=r"expected a formation\.run\.Run or the path of a run folder"):
        as_run(42)


def _lines(f: str, change: Callable[[list[str]], list[str]]) -> Callable[[Path], None]:
    def go(folder: Path) -> None:
        p = folder / f
        p.write_text("\n".join(change(p.read_text().splitlines())) + "\n", encoding="utf-8")

    return go


def _summary(change: Callable[[dict], object]) -> Callable[[Path], None]:
    return lambda folder: edit_summary(folder, change)


DAMAGE = {
    "trajectory-column-missing": _lines("trajectory.csv", lambda ls: [ls[0].replace(",x,", ",X,"), *ls[1:]]),
    "trajectory-header-only": _lines("trajectory.csv", lambda ls: ls[:1]),
    "trajectory-empty": lambda f: (f / "trajectory.csv").write_text(""),
    "trajectory-not-a-number": _lines("trajectory.csv", lambda ls: [ls[0], ls[1].replace(",R,", ",R,abc,"), *ls[2:]]),
    "trajectory-row-cut": _lines("trajectory.csv", lambda ls: [*ls[:-1], ls[-1].rsplit(",", 3)[0]]),
    "trajectory-row-missing": _lines("trajectory.csv", lambda ls: ls[:5] + ls[6:]),
    "trajectory-binary": lambda f: (f / "trajectory.csv").write_bytes(b"\xff\xfe\x00garbage"),
    "trajectory-no-mode": _lines("trajectory.csv", lambda ls: [x.rsplit(",", 1)[0] for x in ls]),
    "trajectory-pose-not-first": _lines(
        "trajectory.csv", lambda ls: [",".join([c[0], c[1], c[3], c[2], *c[4:]]) for c in (x.split(",") for x in ls)]
    ),
    "summary-cut": lambda f: (f / "summary.json").write_text((f / "summary.json").read_text()[:100]),
    "summary-not-an-object": lambda f: (f / "summary.json").write_text("[1, 2]"),
    "summary-D-text": _summary(lambda s: s["robot"].update(D="abc")),
    "summary-D-list": _summary(lambda s: s["robot"].update(D=[1])),
    "summary-offsets": _summary(lambda s: s["offsets"].update(F1="ab")),
    "summary-offsets-3": _summary(lambda s: s.update(offsets={"F1": [1, 2, 3], "F2": [1, 2, 3]})),
    "events-binary": lambda f: (f / "events.csv").write_bytes(b"\xff\xfe\x00garbage"),
    "events-case-text": _lines("events.csv", lambda ls: [x.replace("-to-ll,3,", "-to-ll,?,") for x in ls]),
    "events-column-missing": _lines("events.csv", lambda ls: [ls[0].replace(",x,", ",X,"), *ls[1:]]),
}


@pytest.mark.parametrize("damage", DAMAGE)
def test_damaged_folder_is_exit_2_cannot_read(folders, tmp_path, capsys, damage):
    folder = copy_of(folders["proposed"], tmp_path)
    DAMAGE[damage](folder)
    with pytest.raises((ValueError, OSError, KeyError)):  # what the CLI maps to exit 2
        read_run(folder)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["plot", str(folder)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith(f"formation: {folder}: cannot read the saved run (") and (
        err.count("\n") == 1
    ), err
    assert not (folder / "trajectories.png").exists()


def test_contract_events_without_other_column(folders, tmp_path):
    folder = copy_of(folders["proposed"], tmp_path)
    _lines("events.csv", lambda ls: [x.rsplit(",", 1)[0] for x in ls])(folder)
    run = read_run(folder)
    assert run.events and all(e["other"] == "" for e in run.events)
