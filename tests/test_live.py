"""``formation run --live`` / ``formation.run_live``: frames drawn while the run simulates, the plain run's results.

The drawing is checked on an Agg canvas (``figure=``): every draw is counted
through matplotlib's own ``draw_event``, and what is on the canvas then (the
clock, the discs' centres and colours) is compared with the trajectory that
:func:`formation.simulate` computes on its own. The window itself needs a
display: where there is none, ``--live`` refuses before simulating.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from typing import Any

import matplotlib
import numpy as np
import pytest
from matplotlib.backend_bases import CloseEvent
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Circle

import formation as fm
from _main import run_main
from formation.io import write_run
from formation.live import NoDisplayError

matplotlib.use("Agg")

DURATION = 6.0


class Counting:
    """A supervisor that counts its decisions (everything else is the registered one's)."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.calls = inner, 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def init(self, plant: Any) -> Any:
        return self.inner.init(plant)

    def step(self, *args: Any) -> Any:
        self.calls += 1
        return self.inner.step(*args)


def canvas() -> Figure:
    fig = Figure(figsize=(8.0, 5.0))
    FigureCanvasAgg(fig)
    return fig


def on_canvas(fig: Figure, D: float) -> tuple[float, np.ndarray, list[tuple[float, ...]]]:
    """What the canvas shows: the clock's time, the bodies' centres (N, 2) and fill colours."""
    ax = fig.axes[0]
    clock = next(t.get_text() for t in ax.texts if t.get_text().startswith("t = "))
    bodies = [p for p in ax.patches if isinstance(p, Circle) and p.get_radius() == D]
    t = float(re.fullmatch(r"t = (\S+) s", clock).group(1))  # type: ignore[union-attr]
    return t, np.array([b.get_center() for b in bodies]), [tuple(b.get_facecolor()) for b in bodies]


@pytest.mark.parametrize("supervisor", ["proposed", "baseline+filter"])
def test_frames_are_drawn_while_it_simulates_and_show_the_trajectory(paper, supervisor):
    every = 7
    sup = Counting(paper.with_options(supervisor=supervisor).make_supervisor())
    fig, frames = canvas(), []

    def drawn(_event: Any) -> None:
        frames.append((sup.calls, *on_canvas(fig, paper.robot.D)))

    fig.canvas.mpl_connect("draw_event", drawn)
    run = fm.run_live(paper, sup, duration=DURATION, every=every, speed=None, figure=fig)
    ref = fm.simulate(paper, supervisor, duration=DURATION)

    S = len(ref.t)
    shown = [*range(0, S, every), *([S - 1] if (S - 1) % every else [])]
    assert len(frames) == len(shown)
    steps = round(ref.t[1] / paper.sim.dt)  # steps a saved sample
    colours = [to_rgba(m.color) for m in ref.modes]
    for (calls, t, centres, faces), k in zip(frames, shown, strict=True):
        assert calls == k * steps + 1  # drawn as the simulation reached it, before the next step
        assert t == pytest.approx(ref.t[k], abs=0.005)  # the clock shows 2 decimals
        np.testing.assert_array_equal(centres, ref.pose[k, :, :2])
        assert faces == [colours[c] for c in ref.mode[k]]
    assert len({tuple(f[3]) for f in frames}) > 1  # the mode colours change along the run

    for name in ("t", "q", "u", "mode"):
        np.testing.assert_array_equal(getattr(run, name), getattr(ref, name), err_msg=name)
    assert run.events == ref.events and run.summary == ref.summary and run.supervisor == ref.supervisor


def test_the_files_are_those_of_the_plain_run(paper, tmp_path):
    run = fm.run_live(paper, "proposed", duration=DURATION, speed=None, figure=canvas())
    write_run(run, tmp_path / "live", figures=False)
    write_run(fm.simulate(paper, "proposed", duration=DURATION), tmp_path / "plain", figures=False)
    for name in ("trajectory.csv", "events.csv", "summary.json"):
        assert (tmp_path / "live" / name).read_bytes() == (tmp_path / "plain" / name).read_bytes(), name


def test_closing_the_window_stops_the_drawing_not_the_run(paper):
    fig, drawn = canvas(), []

    def close_at_third(_event: Any) -> None:
        drawn.append(1)
        if len(drawn) == 3:
            fig.canvas.callbacks.process("close_event", CloseEvent("close_event", fig.canvas))

    fig.canvas.mpl_connect("draw_event", close_at_third)
    run = fm.run_live(paper, "proposed", duration=DURATION, every=2, speed=None, figure=fig)
    assert len(drawn) == 3
    np.testing.assert_array_equal(run.q, fm.simulate(paper, "proposed", duration=DURATION).q)


class Unstarted(Counting):
    def init(self, plant: Any) -> Any:
        raise AssertionError("simulated")


def test_no_display_is_refused_before_simulating(paper, monkeypatch):
    sup = Unstarted(fm.get_supervisor("proposed"))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if sys.platform not in ("win32", "darwin"):
        with pytest.raises(NoDisplayError, match=r"no display .* formation view RUN"):
            fm.run_live(paper, sup)
    monkeypatch.setenv("DISPLAY", ":0")  # a display, but the backend is Agg
    with pytest.raises(NoDisplayError, match=r"(?i)backend 'agg' cannot show a window"):
        fm.run_live(paper, sup)


@pytest.mark.parametrize("bad", [{"every": 0}, {"every": 1.5}, {"speed": 0.0}, {"speed": float("nan")}])
def test_bad_every_or_speed(paper, bad):
    with pytest.raises(ValueError, match=f"run_live: {next(iter(bad))}"):
        fm.run_live(paper, Unstarted(fm.get_supervisor("proposed")), figure=canvas(), **bad)


@pytest.mark.parametrize(("env", "args", "fragment"), [
    ({}, [], "--live: no display to show a window on"),
    ({"DISPLAY": ":0"}, [], "--live: matplotlib's backend 'Agg' cannot show a window"),
    ({"DISPLAY": ":0"}, ["--backend", "numba"], "--live draws from the numpy engine's loop"),
    ({}, ["--backend", "numba"], "--live draws from the numpy engine's loop"),
])
def test_cli_refuses_in_one_line_before_simulating(tmp_path, monkeypatch, capsys, env, args, fragment):
    if not env and sys.platform in ("win32", "darwin"):
        pytest.skip("a display needs no variable here")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    out = tmp_path / "x"
    code, stdout, stderr = run_main(["run", "paper", "--live", "--out", str(out), *args], capsys)
    assert code == 2 and stdout == ""
    assert len(stderr.splitlines()) == 1 and stderr.lower().startswith(f"formation: {fragment}".lower()), stderr
    assert not out.exists()


def test_cli_live_writes_the_plain_runs_folder(tmp_path, monkeypatch, capsys):
    """The command's wiring, with the display check passed (the window is then an Agg figure of pyplot)."""
    import matplotlib.pyplot as plt

    import formation.live

    monkeypatch.setattr(formation.live, "check_display", lambda: None)
    args = ["run", "paper", "--duration", "1.5", "--no-figures", "--out"]
    code, live_out, err = run_main([*args, str(tmp_path / "live"), "--live", "--backend", "auto"], capsys)
    assert code == 0, err
    shown = plt.get_fignums()
    plt.close("all")
    assert len(shown) == 1  # the window, left open (no terminal to wait in)
    code, plain_out, err = run_main([*args, str(tmp_path / "plain")], capsys)
    assert code == 0, err
    assert live_out.split(" -> ")[0] == plain_out.split(" -> ")[0]  # the same summary line
    for name in ("trajectory.csv", "events.csv", "summary.json"):
        assert (tmp_path / "live" / name).read_bytes() == (tmp_path / "plain" / name).read_bytes(), name


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed (a virtual display)")
def test_cli_live_in_a_real_window(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY", "WAYLAND_DISPLAY")}
    env["MPLBACKEND"] = "TkAgg"
    args = [sys.executable, "-m", "formation", "run", "paper", "--duration", "2", "--no-figures"]
    live = subprocess.run(["xvfb-run", "-a", *args, "--live", "--out", str(tmp_path / "live")],
                          capture_output=True, text=True, env=env, stdin=subprocess.DEVNULL, timeout=300)
    assert live.returncode == 0, live.stderr
    plain = subprocess.run([*args, "--out", str(tmp_path / "plain")], capture_output=True, text=True, timeout=300)
    assert plain.returncode == 0, plain.stderr
    live_csv = (tmp_path / "live" / "trajectory.csv").read_bytes()
    assert live_csv == (tmp_path / "plain" / "trajectory.csv").read_bytes()
