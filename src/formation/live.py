"""Show a run while it simulates: a matplotlib window drawn from inside the simulation loop.

::

    import formation as fm
    from formation.live import run_live

    run = run_live(fm.load_scenario("paper"), speed=2.0)   # a window; the same Run as fm.simulate

The simulation is :func:`formation.simulate` itself on the numpy engine: the
supervisor is wrapped so that, after each of its decisions at a saved
sample, the robots are drawn there (the wrapper passes its commands and
states through untouched, so the run is the plain run to the last bit).
Each frame shows the robots as discs of radius ``D`` filled with the colour
of their mode, their heading, their dashed safety circles of radius
``D + d``, their paths so far and a clock; the axes grow as the robots move.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from formation.errors import expect, expect_supervisor
from formation.plot_style import robot_colors
from formation.scenario import Scenario
from formation.sim import simulate

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from formation.plant import Plant
    from formation.run import Run
    from formation.supervisor.base import Mode, Supervisor
    from formation.supervisor.geometry import Geometry

__all__ = ["FPS", "NoDisplayError", "check_display", "run_live"]

#: Frames a second of wall-clock time the window aims at (the default ``every``).
FPS = 25.0

_NOT_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}
_POINTER = "simulate without the window and open the run in a browser: formation view RUN (docs/viewer.md)"


class NoDisplayError(RuntimeError):
    """No window can be shown here: no display, or a non-interactive matplotlib backend."""


def check_display() -> None:
    """Raise :class:`NoDisplayError` where no matplotlib window can be shown in this process.

    On Linux (and other X11/Wayland systems) a display needs ``DISPLAY`` or
    ``WAYLAND_DISPLAY``; matplotlib's backend must be an interactive one
    (not ``Agg``, ``pdf``, ``svg``, ..., nor a notebook's inline backend).
    """
    if sys.platform not in ("win32", "darwin") and not (os.environ.get("DISPLAY") or
                                                        os.environ.get("WAYLAND_DISPLAY")):
        raise NoDisplayError(f"no display to show a window on (neither DISPLAY nor WAYLAND_DISPLAY is set); "
                             f"{_POINTER}")
    import matplotlib

    backend = str(matplotlib.get_backend())  # resolves matplotlib's automatic choice
    name = backend.lower().removeprefix("module://")
    if name in _NOT_INTERACTIVE or "inline" in name:
        raise NoDisplayError(f"matplotlib's backend {backend!r} cannot show a window (is MPLBACKEND set?); "
                             f"{_POINTER}")


class _Watched:
    """``inner`` with a callback after each decision: ``seen(t, g, new_state, plant)``.

    Commands and states pass through untouched; everything else is ``inner``'s.
    """

    def __init__(self, inner: Supervisor, seen: Callable[[float, Geometry, Any, Plant], None]) -> None:
        self.inner = inner
        self._seen = seen

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # not set yet (a copy being made)
            raise AttributeError(name)
        return getattr(self.inner, name)

    def init(self, plant: Plant) -> Any:
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: Any, plant: Plant) -> tuple[Any, Any]:
        u, new = self.inner.step(t, g, state, plant)
        self._seen(t, g, new, plant)
        return u, new


class _LiveScene:
    """The figure: robots, safety circles, headings, paths and a clock, redrawn at each frame."""

    def __init__(self, fig: Figure, sc: Scenario, modes: tuple[Mode, ...], title: str) -> None:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle, Patch

        self.fig, self.D, self.d = fig, sc.robot.D, sc.robot.d
        self.face = [m.color for m in modes]
        names = sc.names
        colors = robot_colors(len(names))
        ax = self.ax = fig.add_axes((0.08, 0.09, 0.64, 0.84))  # the legend on the right
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, lw=0.4, alpha=0.4)
        ax.set_title(title, fontsize=11)
        self.paths = [ax.plot([], [], color=c, lw=1.2, zorder=3)[0] for c in colors]
        self.bodies = [Circle((0, 0), self.D, facecolor="#dddddd", edgecolor=c, lw=1.6, zorder=5) for c in colors]
        self.rings = [Circle((0, 0), self.D + self.d, facecolor="none", edgecolor=c, lw=0.8, ls=(0, (4, 3)),
                             zorder=4) for c in colors]
        for patch in (*self.bodies, *self.rings):
            ax.add_patch(patch)
        self.ticks = [ax.plot([], [], color="k", lw=1.2, zorder=6)[0] for _ in colors]
        self.labels = [ax.text(0, 0, n, ha="center", va="bottom", fontsize=8, color=c, fontweight="bold", zorder=7)
                       for n, c in zip(names, colors, strict=True)]
        self.clock = ax.text(0.01, 0.98, "", transform=ax.transAxes, ha="left", va="top", fontsize=10,
                             family="monospace", zorder=10,
                             bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "0.7", "alpha": 0.9})
        handles: list[Any] = [Patch(facecolor=m.color, edgecolor="0.3", label=m.label) for m in modes]
        handles.append(Line2D([], [], ls=(0, (4, 3)), color="0.3", lw=0.8, label="safety circle D + d"))
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False,
                  borderaxespad=0.0)
        self.box: tuple[float, float, float, float] | None = None
        self.xy: list[np.ndarray] = []

    def add(self, pose: np.ndarray) -> None:
        """Extend the paths with a saved sample's poses (N, 3)."""
        self.xy.append(pose[:, :2].copy())

    def show(self, t: float, pose: np.ndarray, mode: np.ndarray) -> None:
        """Put the robots at ``pose`` (N, 3) in their ``mode`` codes (N,) at time ``t``."""
        D, d = self.D, self.d
        path = np.asarray(self.xy)
        for i, (x, y, th) in enumerate(pose[:, :3]):
            self.paths[i].set_data(path[:, i, 0], path[:, i, 1])
            self.bodies[i].set_center((x, y))
            self.bodies[i].set_facecolor(self.face[int(mode[i])])
            self.rings[i].set_center((x, y))
            self.ticks[i].set_data([x, x + D * math.cos(th)], [y, y + D * math.sin(th)])
            self.labels[i].set_position((x, y + D + d + 0.3))
        self.clock.set_text(f"t = {t:.2f} s")
        self._fit(pose)

    def _fit(self, pose: np.ndarray) -> None:
        """Grow the axes (by a margin, so not at every frame) until every robot and its circle is inside."""
        pad = self.D + self.d + 1.0
        lo, hi = pose[:, :2].min(axis=0) - pad, pose[:, :2].max(axis=0) + pad
        if self.box is not None:
            x0, x1, y0, y1 = self.box
            if lo[0] >= x0 and lo[1] >= y0 and hi[0] <= x1 and hi[1] <= y1:
                return
            lo, hi = np.minimum(lo, (x0, y0)), np.maximum(hi, (x1, y1))
            grow = 0.25 * (hi - lo)
            lo, hi = lo - grow * (lo < (x0, y0)), hi + grow * (hi > (x1, y1))
        self.box = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        self.ax.set_xlim(self.box[0], self.box[1])
        self.ax.set_ylim(self.box[2], self.box[3])


def _window(sc: Scenario) -> Figure:
    """A new pyplot window (a :class:`NoDisplayError` where none can be shown)."""
    check_display()
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(10.0, 6.5))
    manager = fig.canvas.manager
    if manager is not None:
        manager.set_window_title(f"formation: {sc.name}")
    plt.show(block=False)
    return fig


def run_live(
    scenario: Scenario,
    supervisor: str | Supervisor | None = None,
    *,
    dt: float | None = None,
    duration: float | None = None,
    every: int | None = None,
    speed: float | None = 1.0,
    figure: Figure | None = None,
) -> Run:
    """Simulate one scenario on the numpy engine while drawing it; the same :class:`~formation.run.Run` as
    :func:`formation.simulate`.

    Parameters
    ----------
    scenario : Scenario
    supervisor : str or Supervisor, optional
        As for :func:`formation.simulate` (default: the scenario's).
    dt, duration : float, optional
        Override the scenario's ``[sim]`` values.
    every : int, optional
        Draw every ``every``-th saved sample (and the last). Default: about
        :data:`FPS` frames a second of wall-clock time at ``speed``.
    speed : float or None
        Simulated seconds per wall-clock second: the simulation waits (the
        window staying responsive) where it runs ahead. ``None``: as fast as
        it runs.
    figure : matplotlib Figure, optional
        Draw on this figure (any canvas, ``Agg`` included) instead of a new
        window. Without it a display is needed.

    Raises
    ------
    NoDisplayError
        Without ``figure``, where no window can be shown (:func:`check_display`),
        before anything is simulated.

    Notes
    -----
    The window stays open after the run (``matplotlib.pyplot.show()`` keeps
    it up); closing it during the run stops the drawing, not the simulation.
    The scenario's ``[sim] backend`` is not used: the drawing needs the numpy
    loop (the numba engine gives the same run, without the window).
    """
    expect(scenario, Scenario, "run_live: scenario", "a formation.Scenario (formation.load_scenario(...))")
    if supervisor is not None:
        expect_supervisor(supervisor, "run_live: supervisor")
    if every is not None and (isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1):
        raise ValueError(f"run_live: every: expected a whole number of saved samples >= 1, got {every!r}")
    if speed is not None and not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
        raise ValueError(f"run_live: speed: expected a positive number of simulated seconds a second, got {speed!r}")
    if scenario.comm.own_views:
        raise ValueError("run_live: [comm] ranged or predict: every follower acts on its own view, and the window "
                         "draws one; run without --live (formation view plays the run)")
    name = supervisor if isinstance(supervisor, str) else None
    sc = scenario.with_options(dt=dt, duration=duration, supervisor=name, backend="numpy")
    sup = supervisor if supervisor is not None and not isinstance(supervisor, str) else sc.make_supervisor()
    fig = figure if figure is not None else _window(sc)
    sup_name = getattr(sup, "name", type(sup).__name__)
    scene = _LiveScene(fig, sc, tuple(sup.modes), f"{sc.name} — {sup_name} supervisor")
    sample = sc.sim.dt * sc.sim.save_every
    stride = int(every) if every is not None else max(1, round((speed or 1.0) / (FPS * sample)))
    closed = []
    fig.canvas.mpl_connect("close_event", lambda _event: closed.append(True))
    start = time.perf_counter()

    def seen(t: float, g: Geometry, state: Any, plant: Plant) -> None:
        k = round(t / plant.dt)
        last = k == plant.steps
        if k % plant.save_every and not last:
            return
        pose = g.q[0]
        scene.add(pose)
        if closed or ((len(scene.xy) - 1) % stride and not last):
            return
        scene.show(t, pose, state.mode[0])
        fig.canvas.draw_idle()
        wait = 0.0 if speed is None else t / speed - (time.perf_counter() - start)
        if wait > 0:
            fig.canvas.start_event_loop(wait)
        else:
            fig.canvas.flush_events()

    return simulate(sc, cast("Supervisor", _Watched(sup, seen)), backend="numpy")
