"""Render a run as an animation (GIF with Pillow, MP4 with ffmpeg).

::

    import formation as fm
    from formation.animate import animate

    res = fm.simulate(fm.load_scenario("paper"))
    animate(res, "paper.gif")                 # or a saved run folder: animate("out/paper", ...)
    animate(res, "paper.mp4", fps=30)         # needs `pip install 'formation-control[video]'`

Each frame shows the robots as discs of radius ``D`` coloured by their mode
(the colours and legend labels of the run's own modes, ``run.modes``:
reference, VR tracking, each l-l case, the baseline's l-l), their heading
(the tick ends at the front castor used by l-l control), their dashed safety
circles of radius ``D + d``, the paths so far, the followers' desired places,
the collision detections and switches so far, a clock, and per follower the
active mode with its leaders (from the latest ``switch-to-ll`` event).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.errors import install_line, installed
from formation.io import as_run
from formation.io.markers import check_replaceable, write_owned_files
from formation.plot import robot_colors
from formation.plot_obstacles import (
    CONTACT_COLOR,
    EDGE,
    FILL,
    draw_obstacles,
    move_circles,
    obstacle_points,
    obstacles_of,
)

if TYPE_CHECKING:
    from formation.run import Run

__all__ = ["MAX_FRAMES", "animate", "frame_indices", "mode_labels", "status_lines"]

#: Default cap on the number of frames (a 40 s run at 20 fps in real time).
MAX_FRAMES = 800


def mode_labels(run: Run) -> dict[str, str]:
    """Legend text of each mode of the run, by name (:attr:`formation.supervisor.Mode.label`)."""
    return {m.name: m.label for m in run.modes}


#: Face colour of the robot discs before the first frame is drawn.
_UNDRAWN_COLOR = "#dddddd"


def frame_indices(
    t: np.ndarray, fps: float, duration: float | None = None, max_frames: int = MAX_FRAMES
) -> np.ndarray:
    """Indices of the saved samples shown in each frame.

    Frames are evenly spaced in simulated time. With ``duration=None`` the
    animation plays in real time (``fps`` frames per simulated second);
    otherwise it lasts ``duration`` seconds of video. At most ``max_frames``
    frames, and never more than there are samples.

    Parameters
    ----------
    t : (S,) saved times
    fps : float
    duration : float, optional
        Length of the video [s].
    max_frames : int

    Returns
    -------
    (F,) int array, non-decreasing
    """
    t = np.asarray(t, dtype=float)
    if len(t) == 0:
        raise ValueError("the run has no samples to animate")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if max_frames < 1:
        raise ValueError(f"max_frames must be at least 1, got {max_frames}")
    span = float(t[-1] - t[0])
    length = span if duration is None else float(duration)
    if length < 0 or not math.isfinite(length):
        raise ValueError(f"duration must be a non-negative number, got {duration}")
    n = round(fps * length) + 1
    n = max(1, min(n, int(max_frames), len(t)))
    times = np.linspace(t[0], t[-1], n)
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    return np.where(np.abs(t[prev] - times) < np.abs(t[idx] - times), prev, idx)


def status_lines(run: Any, k: int) -> list[str]:
    """Per follower, its mode at sample ``k`` and, under l-l, a second line with its leaders.

    The case and leaders come from the robot's latest ``switch-to-ll`` event
    at or before ``t[k]``.
    """
    r = as_run(run)
    tk = float(r.t[k])
    out = []
    width = max(len(n) for n in r.names)
    for i, name in enumerate(r.names[1:], start=1):
        mode = r.modes[int(r.mode[k, i])]
        out.append(f"{name:<{width}}  {mode.label}")
        if not mode.ll:
            continue
        last = None
        for e in r.events:
            if e.get("robot") == name and e.get("event") == "switch-to-ll" and e["t"] <= tk + 1e-9:
                last = e
        if last is not None:
            leaders = ", ".join(x for x in (last.get("leader1"), last.get("leader2")) if x)
            if leaders:
                out.append(f"{'':<{width}}  leaders {leaders}")
    return out


def _pack(rgba: np.ndarray) -> np.ndarray:
    """RGBA uint8 pixels (..., 4) -> 24-bit colour codes ``R + G << 8 + B << 16``."""
    return np.ascontiguousarray(rgba, dtype=np.uint8).view(np.uint32)[..., 0] & 0xFFFFFF


class _GifSink:
    """Collects frames mapped to one fixed palette (fast, small, exact colours); saves a GIF.

    The palette holds the most frequent colours of a few sample frames, so
    flat colours (white background, fills, text) stay exact; other pixels
    (anti-aliased edges) take their nearest palette colour, found once per
    colour and kept in a lookup table.
    """

    _UNSET = 0xFFFF

    def __init__(self, path: Path, fps: float, samples: list[np.ndarray]) -> None:
        self.path, self.fps = path, fps
        self.frames: list[Any] = []
        packed = np.concatenate([_pack(s).ravel() for s in samples])
        colours, counts = np.unique(packed, return_counts=True)
        top = colours[np.argsort(counts, kind="stable")[::-1][:256]]
        self.pal = np.stack([top & 255, (top >> 8) & 255, (top >> 16) & 255], axis=-1).astype(
            np.int32
        )
        self.lut = np.full(1 << 24, self._UNSET, dtype=np.uint16)
        self.lut[top] = np.arange(len(top), dtype=np.uint16)
        flat = np.concatenate([self.pal, np.zeros((256 - len(self.pal), 3), dtype=np.int32)])
        self.palette_bytes = flat.astype(np.uint8).ravel().tolist()

    def add(self, rgba: np.ndarray) -> None:
        from PIL import Image

        h, w = rgba.shape[:2]
        packed = _pack(rgba).ravel()
        out = self.lut[packed]
        miss = out == self._UNSET
        if miss.any():
            u = np.unique(packed[miss])
            uc = np.stack([u & 255, (u >> 8) & 255, (u >> 16) & 255], axis=-1).astype(np.int32)
            d2 = ((uc[:, None, :] - self.pal[None, :, :]) ** 2).sum(axis=-1)
            self.lut[u] = np.argmin(d2, axis=1).astype(np.uint16)
            out = self.lut[packed]
        im = Image.frombytes("P", (w, h), out.astype(np.uint8).tobytes())
        im.putpalette(self.palette_bytes)
        self.frames.append(im)

    def close(self) -> None:
        if not self.frames:
            return
        self.frames[0].save(
            self.path, format="GIF", save_all=True, append_images=self.frames[1:],
            duration=max(round(1000.0 / self.fps), 10), loop=0, optimize=False,
        )

    def abort(self) -> None:
        self.frames.clear()


class _Mp4Sink:
    """Pipes raw RGBA frames to ffmpeg (from ``imageio-ffmpeg``), H.264 / yuv420p."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        import imageio_ffmpeg

        self.gen = imageio_ffmpeg.write_frames(
            str(path), size, pix_fmt_in="rgba", fps=fps, codec="libx264", quality=7,
            macro_block_size=2, ffmpeg_log_level="error",
        )
        self.gen.send(None)

    def add(self, rgba: np.ndarray) -> None:
        self.gen.send(np.ascontiguousarray(rgba).tobytes())

    def close(self) -> None:
        self.gen.close()

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.gen.close()


def _check_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".gif":
        return "gif"
    if suffix == ".mp4":
        if not installed("imageio_ffmpeg"):
            raise ValueError(f"{path}: writing MP4 needs imageio-ffmpeg, which is not installed: "
                             f"{install_line('video')} (or write a .gif)")
        return "mp4"
    raise ValueError(f"{path}: unsupported animation format {path.suffix!r}; use .gif or .mp4")


class _Scene:
    """The figure of an animation: static parts drawn once, robots updated per frame."""

    RIGHT = 2.5  # width of the legend / status column [in]

    def __init__(self, r: Run, dpi: int, width: float) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle, Patch

        self.r = r
        N = len(r.names)
        colors = robot_colors(N)
        self.face = [m.color for m in r.modes]  # by mode code
        self.pose = q = r.pose
        self.D = D = r.D if r.D is not None else 0.0
        d = r.d if r.d is not None else 0.0
        self.d = d
        self.place = place = r.desired_places()

        # Extent of everything that moves.
        pts = [q[..., :2].reshape(-1, 2)]
        if place is not None and N > 1:
            pts.append(place[:, 1:].reshape(-1, 2))
        self.obs = obstacles_of(r)
        if self.obs is not None:
            pts.append(obstacle_points(self.obs, float(r.t[-1])))
        allp = np.concatenate(pts)
        pad = D + d + 1.5
        xmin, ymin = np.nanmin(allp, axis=0) - pad
        xmax, ymax = np.nanmax(allp, axis=0) + pad
        ymax += 1.0  # room for the robot names

        # Layout in inches: [left | axes | right column]; even pixel sizes.
        left, bottom, top, gap = 0.75, 0.55, 0.4, 0.25
        aw = max(width - left - gap - self.RIGHT, 2.0)
        ah = float(np.clip(aw * (ymax - ymin) / max(xmax - xmin, 1e-9), 2.2, 8.0))
        height = max(ah + bottom + top, 3.6)
        wpx, hpx = 2 * round(width * dpi / 2), 2 * round(height * dpi / 2)
        fig = Figure(figsize=(wpx / dpi, hpx / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(fig)
        self.fig = fig
        W, H = wpx / dpi, hpx / dpi
        ax = fig.add_axes((left / W, (H - top - ah) / H, aw / W, ah / H))
        self.ax = ax
        # Equal scales: widen the tighter range so that metres per inch agree.
        scale = max((xmax - xmin) / aw, (ymax - ymin) / ah)
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        ax.set_xlim(cx - 0.5 * scale * aw, cx + 0.5 * scale * aw)
        ax.set_ylim(cy - 0.5 * scale * ah, cy + 0.5 * scale * ah)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, lw=0.4, alpha=0.4)
        title = " — ".join(
            p for p in (r.scenario_name, r.supervisor and f"{r.supervisor} supervisor") if p
        )
        ax.set_title(title, fontsize=11)

        dyn: list[Any] = []
        self.moving = [] if self.obs is None else draw_obstacles(ax, self.obs)
        self.paths, self.bodies, self.rings, self.ticks, self.labels, self.places = (
            [], [], [], [], [], []
        )
        for i, name in enumerate(r.names):
            (ln,) = ax.plot([], [], color=colors[i], lw=1.2, zorder=3)
            self.paths.append(ln)
            if r.D is not None:
                body = Circle((0, 0), D, facecolor=_UNDRAWN_COLOR, edgecolor=colors[i],
                              lw=1.6, zorder=5)
                ax.add_patch(body)
                self.bodies.append(body)
                if r.d is not None:
                    ring = Circle((0, 0), D + d, facecolor="none", edgecolor=colors[i], lw=0.8,
                                  ls=(0, (4, 3)), zorder=4)
                    ax.add_patch(ring)
                    self.rings.append(ring)
            (tk,) = ax.plot([], [], color="k", lw=1.2, zorder=6)
            self.ticks.append(tk)
            self.labels.append(ax.text(0, 0, name, ha="center", va="bottom", fontsize=8,
                                       color=colors[i], fontweight="bold", zorder=7))
            if place is not None and i > 0:
                (pm,) = ax.plot([], [], ls="none", marker="x", ms=7, mew=1.6, color=colors[i],
                                zorder=6)
                self.places.append(pm)
        ev = r.events
        self.ev_t = np.array([e["t"] for e in ev], dtype=float)
        self.ev_xy = np.array([[e["x"], e["y"]] for e in ev], dtype=float).reshape(-1, 2)
        kind = np.array([e.get("event", "") for e in ev], dtype=object)
        self.is_col = kind == "collision"
        self.is_sw = kind == "switch-to-ll"
        self.is_touch = kind == "obstacle-contact"
        self.touch_sc = ax.scatter(np.empty(0), np.empty(0), marker="X", s=50, c=CONTACT_COLOR, edgecolors="k",
                                   linewidths=0.6, zorder=8)
        self.col_sc = ax.scatter(np.empty(0), np.empty(0), s=60, facecolors="none",
                                 edgecolors="#d62728", linewidths=1.3, zorder=8)
        self.sw_sc = ax.scatter(np.empty(0), np.empty(0), marker="^", s=26, c="0.3",
                                edgecolors="k", linewidths=0.6, zorder=8)
        self.clock = ax.text(
            0.01, 0.98, "", transform=ax.transAxes, ha="left", va="top", fontsize=10,
            family="monospace", zorder=10,
            bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "0.7", "alpha": 0.9},
        )
        x_right = (left + aw + gap) / W
        self.status = fig.text(x_right, bottom / H, "", ha="left", va="bottom", fontsize=8,
                               family="monospace", linespacing=1.4)

        used = set(np.unique(r.mode).tolist())
        handles: list[Any] = [
            Patch(facecolor=m.color, edgecolor="0.3", label=m.label)
            for code, m in enumerate(r.modes) if code in used
        ]
        if place is not None:
            handles.append(Line2D([], [], ls="none", marker="x", color="0.3", mew=1.6,
                                  label="desired place"))
        if self.is_col.any():
            handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="#d62728",
                                  mew=1.3, ms=8, label="collision detected"))
        if self.is_sw.any():
            handles.append(Line2D([], [], ls="none", marker="^", mfc="0.3", mec="k", ms=6,
                                  label="switch to l-l"))
        if self.obs is not None:
            handles.append(Patch(facecolor=FILL, edgecolor=EDGE, label="obstacle"))
        if self.is_touch.any():
            handles.append(Line2D([], [], ls="none", marker="X", mfc=CONTACT_COLOR, mec="k", ms=7,
                                  label="obstacle contact"))
        if r.D is not None and r.d is not None:
            handles.append(Line2D([], [], ls=(0, (4, 3)), color="0.3", lw=0.8,
                                  label="safety circle D + d"))
        fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(x_right, (H - top) / H),
                   fontsize=8, frameon=False, borderaxespad=0.0)

        dyn = [*self.paths, *self.bodies, *self.rings, *self.ticks, *self.labels, *self.places,
               self.col_sc, self.sw_sc, self.touch_sc, self.clock, *self.moving]
        self.ax_dyn = sorted(dyn, key=lambda a: a.get_zorder())
        for a in [*dyn, self.status]:
            a.set_animated(True)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)

    @property
    def size(self) -> tuple[int, int]:
        """Frame size in pixels ``(width, height)``."""
        w, h = self.canvas.get_width_height(physical=True)
        return int(w), int(h)

    def frame(self, k: int) -> np.ndarray:
        """Draw sample ``k``; returns the RGBA pixels (H, W, 4), a copy."""
        r, q, D, d = self.r, self.pose, self.D, self.d
        tk = float(r.t[k])
        for i in range(len(r.names)):
            x, y, th = q[k, i]
            self.paths[i].set_data(q[: k + 1, i, 0], q[: k + 1, i, 1])
            if self.bodies:
                self.bodies[i].center = (x, y)
                self.bodies[i].set_facecolor(self.face[int(r.mode[k, i])])
            if self.rings:
                self.rings[i].center = (x, y)
            self.ticks[i].set_data([x, x + D * math.cos(th)], [y, y + D * math.sin(th)])
            self.labels[i].set_position((x, y + D + d + 0.3))
        if self.place is not None:
            for i, pm in enumerate(self.places, start=1):
                pm.set_data([self.place[k, i, 0]], [self.place[k, i, 1]])
        seen = self.ev_t <= tk + 1e-9
        self.col_sc.set_offsets(self.ev_xy[seen & self.is_col])
        self.sw_sc.set_offsets(self.ev_xy[seen & self.is_sw])
        self.touch_sc.set_offsets(self.ev_xy[seen & self.is_touch])
        if self.obs is not None:
            move_circles(self.moving, self.obs, tk)
        self.clock.set_text(f"t = {tk:.2f} s")
        self.status.set_text("\n".join(status_lines(r, k)))

        self.canvas.restore_region(self.background)
        for a in self.ax_dyn:
            self.ax.draw_artist(a)
        self.fig.draw_artist(self.status)
        return np.array(self.canvas.buffer_rgba(), copy=True)


def animate(
    run: Any,
    path: str | Path,
    fps: float = 20,
    duration: float | None = None,
    progress: bool = True,
    *,
    max_frames: int = MAX_FRAMES,
    dpi: int = 100,
    width: float = 9.0,
    progress_callback: Callable[[int, int], None] | None = None,
) -> Path:
    """Render a run to ``path`` (``.gif`` or ``.mp4``).

    Parameters
    ----------
    run : formation.run.Run, or the path of a saved run folder (read with :func:`formation.io.read_run`)
    path : str or Path
        Output file; ``.gif`` is written with Pillow, ``.mp4`` (H.264) with
        the ffmpeg of ``imageio-ffmpeg`` (the ``video`` extra).
    fps : float
        Frames per second of the video.
    duration : float, optional
        Length of the video [s]; default real time (one simulated second per
        second), capped by ``max_frames``.
    progress : bool
        Show a progress bar (rich) on the terminal.
    max_frames : int
        Largest number of frames.
    dpi : int
        Pixels per inch; frames are ``width * dpi`` pixels wide.
    width : float
        Frame width [in].
    progress_callback : callable, optional
        Called as ``progress_callback(frame, total)`` after each frame
        (as matplotlib's ``Animation.save``).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        For an unsupported suffix, an MP4 without ``imageio-ffmpeg``
        (``pip install 'formation-control[video]'``), or bad ``fps``/``duration``/``max_frames``.
    formation.io.OutputError
        When ``path`` exists and is not a file the tool wrote (one that the
        ``.formation.json`` marker of its folder lists): it is never replaced.

    Notes
    -----
    The static parts of the figure (axes, grid, legend) are drawn once; each
    frame restores them and redraws only the moving artists, whose data are
    updated in place.
    """
    r = as_run(run)
    path = Path(path)
    kind = _check_format(path)
    check_replaceable(path.parent, [path.name])  # before the work: a file the tool did not write stays
    frames = frame_indices(r.t, fps, duration, max_frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene = _Scene(r, dpi, width)
    total = len(frames)

    def render(tmp: str, tick: Callable[[int], None] | None) -> None:
        sink: _GifSink | _Mp4Sink
        if kind == "gif":
            picks = sorted({int(frames[0]), int(frames[len(frames) // 2]), int(frames[-1])})
            sink = _GifSink(Path(tmp), fps, [scene.frame(k) for k in picks])
        else:
            sink = _Mp4Sink(Path(tmp), fps, scene.size)
        try:
            for n, k in enumerate(frames):
                sink.add(scene.frame(int(k)))
                if tick is not None:
                    tick(n)
                if progress_callback is not None:
                    progress_callback(n, total)
        except BaseException:
            sink.abort()
            raise
        sink.close()  # only a complete animation is saved

    # Into a temporary file beside ``path``, renamed over it only when complete
    # (formation.io.files): an interrupted or failed render leaves the previous file.
    # An existing ``path`` is replaced only if the marker of its folder lists it, and
    # the name is recorded there (formation.io.markers).
    folder = path.parent
    if progress:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        with Progress(
            TextColumn(f"rendering {path.name}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), transient=False,
        ) as bar:
            task = bar.add_task("frames", total=total)
            write_owned_files(
                folder, {path.name: lambda tmp: render(tmp, lambda n: bar.update(task, completed=n + 1))},
                suffix=path.suffix,
            )
    else:
        write_owned_files(folder, {path.name: lambda tmp: render(tmp, None)}, suffix=path.suffix)
    return path
