"""Figures (Figure 10 / Figure 11 kinds) and reading a saved run back (formation.io.read_run)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.patches import Circle
from PIL import Image

import formation as fm
from formation import plot
from formation.io import as_run, read_run, scenario_to_toml
from formation.run import Run
from formation.supervisor import supervisor_class

EVENT_COLUMNS = ["t", "robot", "event", "case", "leader1", "leader2", "l13d", "l23d", "x", "y",
                 "other"]


def synthetic_run(with_params: bool = True) -> Run:
    """Three robots on straight lines; F2 is under l-l case 3 on [2, 4) and case 2 on [6, 8)."""
    t = np.linspace(0.0, 10.0, 101)
    S = len(t)
    q = np.zeros((S, 3, 3))
    q[:, 0, 0] = 100 + 2.5 * t
    q[:, 1, 0], q[:, 1, 1] = 90 + 2.5 * t, -10.0
    q[:, 2, 0], q[:, 2, 1] = 90 + 2.0 * t, -30 + 4.0 * t
    q[:, 2, 2] = 0.3
    u = np.zeros((S, 3, 2))
    table = supervisor_class("proposed").modes
    code = {m.name: k for k, m in enumerate(table)}
    mode = np.full((S, 3), code["VR"])
    mode[:, 0] = code["REF"]
    mode[(t >= 2) & (t < 4), 2] = code["LL-case3"]
    mode[(t >= 6) & (t < 8), 2] = code["LL-case2"]

    def ev(tt: float, event: str, case=None, l1="", l2="", other="") -> dict:
        k = round(tt * 10)
        return {"t": tt, "robot": "F2", "event": event, "case": case, "leader1": l1,
                "leader2": l2, "l13d": 11.1 if case else None, "l23d": 0.1 if case else None,
                "x": float(q[k, 2, 0]), "y": float(q[k, 2, 1]), "other": other}

    events = [
        ev(2.0, "collision", other="F1"),
        ev(2.0, "switch-to-ll", 3, "F1", "Px-F2", "F1"),
        ev(4.0, "switch-to-vr", other="F1"),
        ev(6.0, "switch-to-ll", 2, "F1", "VRR-F2", "F1"),
        ev(8.0, "switch-to-vr", other="F1"),
    ]
    return Run(
        names=("R", "F1", "F2"), t=t, q=q, u=u, mode=mode, modes=table, events=events,
        summary={"scenario": "synthetic", "supervisor": "proposed"},
        D=3.0 if with_params else None, d=1.0 if with_params else None,
        offset=np.array([[0, 0], [10, 10], [-10, 1]], dtype=float) if with_params else None,
        supervisor="proposed",
    )


@pytest.fixture(scope="module")
def short_result() -> fm.Result:
    return fm.simulate(fm.load_scenario("paper"), "proposed", duration=6.5)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def write_folder(res: fm.Result, folder: Path, *, params: bool = True) -> Path:
    """Write the contract's three files for ``res`` (independently of formation.io)."""
    folder.mkdir(parents=True, exist_ok=True)
    res.to_frame().to_csv(folder / "trajectory.csv", index=False)
    pd.DataFrame(res.events, columns=EVENT_COLUMNS).to_csv(folder / "events.csv", index=False)
    summary = dict(res.summary)
    if params:
        summary["offsets"] = {f.name: list(f.offset) for f in res.scenario.followers}
        summary["robot"] = {"D": res.scenario.robot.D, "d": res.scenario.robot.d}
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return folder


def safety_circles(ax, radius: float) -> list[Circle]:
    return [p for p in ax.patches if isinstance(p, Circle) and np.isclose(p.radius, radius)
            and p.get_linestyle() != "-"]


# --- trajectories -----------------------------------------------------------


def test_trajectories_one_line_per_robot_and_labels():
    run = synthetic_run()
    fig, ax = plot.trajectories(run)
    assert fig is ax.figure
    assert [ln.get_label() for ln in ax.lines] == ["R", "F1", "F2"]
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert "synthetic" in ax.get_title() and "proposed" in ax.get_title()
    assert ax.get_aspect() == 1.0
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"R", "F1", "F2", "collision detected", "desired place (end)"} <= set(legend)


def test_trajectories_snapshots_and_switch_labels():
    run = synthetic_run()
    _, ax = plot.trajectories(run)
    # Default: start, end and three instants in between, a safety circle per robot each.
    assert len(safety_circles(ax, 4.0)) == 5 * 3
    texts = [t.get_text() for t in ax.texts]
    assert sum(t.startswith("t = ") for t in texts) == 5
    assert sorted(t for t in texts if not t.startswith("t = ")) == ["VR", "VR", "c2", "c3"]


def test_trajectories_instants_and_given_axes():
    run = synthetic_run()
    fig0, ax0 = plt.subplots()
    fig, ax = plot.trajectories(run, ax=ax0, instants=[0.0, 5.0])
    assert ax is ax0 and fig is fig0
    assert len(safety_circles(ax, 4.0)) == 2 * 3


def test_trajectories_without_robot_params():
    run = synthetic_run(with_params=False)
    _, ax = plot.trajectories(run)
    assert len(ax.lines) == 3
    assert not [p for p in ax.patches if isinstance(p, Circle)]


def test_result_plot_and_simulated_run(short_result):
    _, ax = short_result.plot("trajectories")
    assert [ln.get_label() for ln in ax.lines] == list(short_result.names)
    _, ax = short_result.plot("distances")
    assert len(ax.lines) == 3 + 2


# --- distances --------------------------------------------------------------


def test_distances_pairs_and_thresholds():
    run = synthetic_run()
    _, ax = plot.distances(run)
    labels = [ln.get_label() for ln in ax.lines]
    assert labels[:3] == ["R-F1", "R-F2", "F1-F2"]
    assert len(ax.lines) == 3 + 2
    thr, contact = ax.lines[3], ax.lines[4]
    assert np.allclose(thr.get_ydata(), 8.0) and "collision threshold" in thr.get_label()
    assert np.allclose(contact.get_ydata(), 6.0) and "contact" in contact.get_label()
    assert ax.get_xlabel() == "t [s]" and ax.get_ylabel() == "distance [m]"
    # R-F2 distance equals the control-point distance.
    d = np.hypot(*(run.q[:, 0, :2] - run.q[:, 2, :2]).T)
    assert np.allclose(ax.lines[1].get_ydata(), d)
    # Two shaded l-l intervals of F2, labelled by case.
    spans = [p for p in ax.patches if p.get_alpha() == 0.12]
    assert len(spans) == 2
    assert {"c3", "c2"} <= {t.get_text() for t in ax.texts}


def test_distances_without_robot_params():
    _, ax = plot.distances(synthetic_run(with_params=False))
    assert len(ax.lines) == 3


def test_ll_intervals():
    run = synthetic_run()
    spans = plot.ll_intervals(run, 2)
    assert [(round(a, 6), round(b, 6), m) for a, b, m in spans] == [
        (2.0, 4.0, "LL-case3"), (6.0, 8.0, "LL-case2")]
    assert plot.ll_intervals(run, 1) == []


# --- saving -----------------------------------------------------------------


def test_save_figures_writes_two_pngs(tmp_path):
    before = set(plt.get_fignums())
    paths = plot.save_figures(synthetic_run(), tmp_path / "out")
    assert [p.name for p in paths] == ["trajectories.png", "distances.png"]
    for p in paths:
        assert p.stat().st_size > 10_000
        with Image.open(p) as im:
            assert im.format == "PNG" and im.size[0] > 800
    assert set(plt.get_fignums()) == before


def test_save_figures_warns_without_params(tmp_path):
    with pytest.warns(UserWarning, match="D, d unknown"):
        plot.save_figures(synthetic_run(with_params=False), tmp_path)


# --- loading a saved run ----------------------------------------------------


def test_read_run_round_trip(short_result, tmp_path):
    folder = write_folder(short_result, tmp_path / "run")
    run = read_run(folder)
    assert isinstance(run, Run) and run.modes == short_result.modes
    assert run.names == short_result.names
    assert np.allclose(run.t, short_result.t)
    assert np.allclose(run.q, short_result.q)
    assert np.allclose(run.u, short_result.u)
    assert (run.mode_names() == short_result.mode_names()).all()
    assert (run.mode == short_result.mode).all()
    assert run.D == 3.0 and run.d == 1.0
    assert np.allclose(run.offset, short_result.offset)
    assert np.allclose(run.formation_error(), short_result.formation_error())
    assert run.scenario_name == "paper" and run.supervisor == "proposed"
    assert len(run.events) == len(short_result.events)
    for a, b in zip(run.events, short_result.events, strict=True):
        assert a["event"] == b["event"] and a["robot"] == b["robot"] and a["case"] == b["case"]
        assert a["leader1"] == b["leader1"] and a["other"] == b["other"]
        assert np.isclose(a["t"], b["t"]) and np.isclose(a["x"], b["x"])
    # The figures from files match the figures from the result.
    _, ax1 = plot.trajectories(run)
    _, ax2 = plot.trajectories(short_result)
    assert len(ax1.lines) == len(ax2.lines) and len(ax1.texts) == len(ax2.texts)
    _, ax3 = plot.distances(as_run(folder))  # as_run: a Run, or a folder path
    assert len(ax3.lines) == 5
    with pytest.raises(TypeError, match=r"formation\.io\.read_run"):  # plot itself never reads files
        plot.distances(folder)


def test_read_run_without_params_or_events(short_result, tmp_path):
    folder = write_folder(short_result, tmp_path / "bare", params=False)
    (folder / "events.csv").write_text(",".join(EVENT_COLUMNS) + "\n", encoding="utf-8")
    run = read_run(folder)
    assert run.D is None and run.offset is None and run.events == []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths = plot.save_figures(run, folder)
    assert all(p.stat().st_size > 0 for p in paths)


def test_read_run_uses_scenario_toml(short_result, tmp_path):
    folder = write_folder(short_result, tmp_path / "toml", params=False)
    (folder / "scenario.toml").write_text(scenario_to_toml(short_result.scenario), "utf-8")
    run = read_run(folder)
    assert run.D == 3.0 and run.d == 1.0 and run.offset is not None


def test_read_run_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"trajectory\.csv"):
        read_run(tmp_path)
    (tmp_path / "trajectory.csv").write_text("t,robot,x\n0,R,1\n", encoding="utf-8")
    with pytest.raises(ValueError, match="missing column"):
        read_run(tmp_path)


def lattice_scenario(tmp_path: Path, n: int) -> Path:
    """A reference and ``n`` followers on a lattice 50 m apart, each already at its place; 1 s."""
    lines = ['name = "many"', "[robot]", "D = 3.0", "d = 1.0", "delta = 0.1",
             "[sim]", "duration = 1.0", "dt = 0.01", "save_every = 1",
             "[reference]", 'name = "R"', "pose = [0.0, 0.0, 0.0]", "velocity = [2.5, 0.0]"]
    side = int(n**0.5) + 1
    for k in range(n):
        i, j = divmod(k, side)
        x, y = -50.0 * (i + 1), 50.0 * (j - side // 2)
        lines += ["[[follower]]", f'name = "F{k + 1}"', f"pose = [{x}, {y}, 0.0]",
                  f"offset = [{-y}, {-x}]"]
    path = tmp_path / "many.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_large_team_figures_are_bounded_and_say_simplified(tmp_path):
    """Issue 12, H3: 200 followers (20100 pairs) draw in seconds, not minutes."""
    import time

    res = fm.simulate(fm.load_scenario(lattice_scenario(tmp_path, 200)))
    run = as_run(res)
    t0 = time.perf_counter()
    paths = plot.save_figures(run, tmp_path / "out")
    elapsed = time.perf_counter() - t0
    assert [p.name for p in paths] == ["trajectories.png", "distances.png"]
    assert elapsed < 10.0, elapsed
    _, ax = plot.trajectories(run)
    assert "simplified" in ax.get_title() and not ax.patches  # no snapshot discs
    assert len(ax.lines) == 201
    _, ax = plot.distances(run)
    assert "simplified" in ax.get_title() and "20 closest of 20100 pairs" in ax.get_title()
    labels = [line.get_label() for line in ax.lines]
    assert len(labels) == plot.MAX_PAIRS_DRAWN + 3 and "minimum over all 20100 pairs" in labels
    # The envelope is the minimum over all pairs: the lattice spacing.
    assert np.allclose(ax.lines[plot.MAX_PAIRS_DRAWN].get_ydata(), 50.0, atol=1.0)


def test_small_team_figures_are_not_simplified(short_result):
    for fn in (plot.trajectories, plot.distances):
        _, ax = fn(as_run(short_result))
        assert "simplified" not in ax.get_title()
