"""Figures of a run: paths with robot snapshots (Figure 10) and distances (Figure 11).

Every function takes a :class:`formation.run.Run`: what :func:`formation.simulate`
returns, or what :func:`formation.io.read_run` reads back from a saved run
folder. Functions return the matplotlib ``(figure, axes)`` and never call
``plt.show()``::

    import formation as fm
    from formation import plot
    from formation.io import read_run

    run = fm.simulate(fm.load_scenario("paper"))
    fig, ax = plot.trajectories(run)                 # or run.plot("trajectories")
    plot.save_figures(read_run("out/paper"), "out/paper")

Mode colours, legend labels, which modes are l-l modes and their case numbers
come from the run's own mode table (``run.modes``, :class:`formation.supervisor.Mode`).

Geometry follows the paper (Sec. 2.4): a robot is a disc of radius ``D``
around its control point, and its safety circle has radius ``D + d``, so two
safety circles touch exactly at the collision threshold ``rho = 2(D + d)``.

This module imports neither :mod:`formation.run` nor :mod:`formation.io` nor
:mod:`formation.sim` (but for type hints, and :mod:`formation.io.markers` when
:func:`save_figures` writes): :meth:`formation.run.Run.plot` and
:func:`formation.io.write_run` load it when they draw.
"""

from __future__ import annotations

import io
import math
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.kinematics import norm
from formation.plot_groups import draw_groups, groups_of
from formation.plot_obstacles import CONTACT_COLOR, EDGE, FILL, draw_obstacles, obstacle_points, obstacles_of
from formation.plot_style import (
    MAX_LABELS,
    MAX_PAIRS_DRAWN,
    MAX_ROBOTS_DETAILED,
    _check_run,
    _figure_of,
    _instant_indices,
    _ll_spans,
    _new_axes,
    _pair_distances,
    _title,
    case_label,
    is_ll,
    ll_intervals,
    mode_colors,
    robot_colors,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from formation.run import Run

__all__ = [
    "MAX_LABELS",
    "MAX_PAIRS_DRAWN",
    "MAX_ROBOTS_DETAILED",
    "case_label",
    "distances",
    "is_ll",
    "ll_intervals",
    "mode_colors",
    "robot_colors",
    "save_figures",
    "trajectories",
]


def trajectories(
    run: Run,
    ax: Axes | None = None,
    instants: Sequence[float] | None = None,
    *,
    legend: bool = True,
) -> tuple[Figure, Axes]:
    """Paths of all robots with snapshots of the robots (the paper's Figure 10).

    Draws each robot's control-point path (thicker where a follower is under
    l-l control), the robots at a few instants (disc of radius ``D`` with a
    heading tick, dashed safety circle of radius ``D + d``, labelled with the
    time), switch points labelled by case (``c1`` ... ``c4``, ``ll`` for the
    baseline, ``VR`` for a switch back), collision detections, and each
    follower's desired place at the end.

    Parameters
    ----------
    run : formation.run.Run
    ax : matplotlib Axes, optional
        Draw into these axes (a new figure otherwise).
    instants : sequence of float, optional
        Times [s] of the snapshots; default the start, the end and three
        evenly spaced times in between.
    legend : bool
        Add a legend.

    Returns
    -------
    (Figure, Axes)
        ``ax.lines`` holds exactly one line per robot (the paths), labelled
        with the robot names. Above :data:`MAX_ROBOTS_DETAILED` robots the
        snapshots and the per-robot legend entries are left out and the title
        says ``simplified: ...``.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch

    r = _check_run(run)
    fig, ax = _new_axes(r) if ax is None else (_figure_of(ax), ax)
    N = len(r.names)
    detailed = N <= MAX_ROBOTS_DETAILED
    colors = robot_colors(N)
    ll = is_ll(r)
    pose = r.pose
    xy = pose[..., :2]

    for i, name in enumerate(r.names):
        ax.plot(xy[:, i, 0], xy[:, i, 1], color=colors[i], lw=1.2, label=name, zorder=3)
        seg_mask = ll[:-1, i]
        if seg_mask.any():
            segs = np.stack([xy[:-1, i], xy[1:, i]], axis=1)[seg_mask]
            ax.add_collection(
                LineCollection(segs, colors=colors[i], linewidths=3.2, alpha=0.45,
                               capstyle="round", zorder=2)
            )

    # Snapshots at a few instants (not for a large team: MAX_ROBOTS_DETAILED).
    idx = _instant_indices(r.t, instants) if detailed else []
    D, d = r.D, r.d
    ticks = []
    for k in idx:
        for i in range(N):
            x, y, th = pose[k, i]
            if D is not None:
                ax.add_patch(Circle((x, y), D, facecolor=colors[i], alpha=0.18,
                                    edgecolor="none", zorder=1))
                ax.add_patch(Circle((x, y), D, facecolor="none", edgecolor=colors[i],
                                    lw=0.9, zorder=4))
                ticks.append([(x, y), (x + D * math.cos(th), y + D * math.sin(th))])
                if d is not None:
                    ax.add_patch(Circle((x, y), D + d, facecolor="none", edgecolor=colors[i],
                                        lw=0.7, ls=(0, (4, 3)), alpha=0.8, zorder=4))
        top = float(np.max(pose[k, :, 1])) + (D or 0.0) + (d or 0.0) + 0.8
        ax.text(float(np.mean(pose[k, :, 0])), top, f"t = {r.t[k]:.4g} s", ha="center",
                va="bottom", fontsize=8, color="0.25", zorder=6)
    if ticks:
        ax.add_collection(LineCollection(ticks, colors="k", linewidths=1.0, zorder=5))

    handles: list[Any] = []
    obs = obstacles_of(r)
    if obs is not None:
        draw_obstacles(ax, obs, t_end=float(r.t[-1]))
        handles.append(Patch(facecolor=FILL, edgecolor=EDGE, label="obstacle"))
    grouped = groups_of(r)
    if grouped is not None:
        handles.append(draw_groups(ax, r, *grouped))
    waypoints = r.scenario.reference.waypoints if r.scenario is not None else ()
    if waypoints:
        wp = np.asarray(waypoints, dtype=float)
        ax.scatter(wp[:, 0], wp[:, 1], marker="P", s=45, c="white", edgecolors="k", linewidths=0.9, zorder=6)
        handles.append(Line2D([], [], ls="none", marker="P", mfc="white", mec="k", ms=7,
                              label="waypoint (reference)"))
    # Desired places at the end.
    place = r.desired_places()
    if place is not None and N > 1:
        ax.scatter(place[-1, 1:, 0], place[-1, 1:, 1], marker="x", s=45 if detailed else 12,
                   c=colors[1:], linewidths=1.6 if detailed else 0.8, zorder=7)
        handles.append(Line2D([], [], ls="none", marker="x", color="0.3", mew=1.6,
                              label="desired place (end)"))

    # Events. A robot that switches more than MAX_LABELS times (chattering)
    # gets small markers and no labels, so the paths stay readable.
    index = {n: i for i, n in enumerate(r.names)}
    by_name = {m.name: m for m in r.modes}
    col = [e for e in r.events if e.get("event") == "collision"]
    to_ll = [e for e in r.events if e.get("event") == "switch-to-ll"]
    to_vr = [e for e in r.events if e.get("event") == "switch-to-vr"]
    by_robot: dict[str, list[dict[str, Any]]] = {}
    for e in to_ll + to_vr:
        by_robot.setdefault(e["robot"], []).append(e)
    n_switch = {n: len(by_robot.get(n, ())) for n in r.names}

    def sizes(evs: list[dict[str, Any]], big: float, small: float) -> list[float]:
        return [big if n_switch.get(e["robot"], 0) <= MAX_LABELS else small for e in evs]

    touch = [e for e in r.events if e.get("event") == "obstacle-contact"]
    if touch:
        ax.scatter([e["x"] for e in touch], [e["y"] for e in touch], marker="X", s=60, c=CONTACT_COLOR,
                   edgecolors="k", linewidths=0.6, zorder=8)
        handles.append(Line2D([], [], ls="none", marker="X", mfc=CONTACT_COLOR, mec="k", ms=8,
                              label="obstacle contact"))
    change = [e for e in r.events if e.get("event") == "formation-change"]
    if change:
        ax.scatter([e["x"] for e in change], [e["y"] for e in change], marker="D", s=55, c="#ffd92f",
                   edgecolors="k", linewidths=0.9, zorder=9)
        for e in change:
            ax.annotate(f"to {e['other']}", (e["x"], e["y"]), xytext=(0, -14), textcoords="offset points",
                        ha="center", fontsize=8, fontweight="bold", color="0.15", zorder=10)
        handles.append(Line2D([], [], ls="none", marker="D", mfc="#ffd92f", mec="k", ms=7,
                              label="formation change"))
    if col:
        ax.scatter([e["x"] for e in col], [e["y"] for e in col], s=sizes(col, 70, 12),
                   facecolors="none", edgecolors="#d62728", linewidths=1.2, zorder=8)
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="#d62728",
                              mew=1.4, ms=8, label="collision detected"))
    for evs, marker, label, tag in (
        (to_ll, "^", "switch to l-l (case)", None),
        (to_vr, "s", "switch to VR", "VR"),
    ):
        if not evs:
            continue
        ec = [colors[index.get(e["robot"], 0)] for e in evs]
        face = ec if tag is None else ["white"] * len(evs)
        ax.scatter([e["x"] for e in evs], [e["y"] for e in evs], marker=marker,
                   s=sizes(evs, 30, 5), c=face, edgecolors="k" if tag is None else ec,
                   linewidths=0.9 if tag is None else 0.7, zorder=9)
        handles.append(Line2D([], [], ls="none", marker=marker, mfc="0.5" if tag is None
                              else "white", mec="k" if tag is None else "0.3", ms=6, label=label))
    for name in r.names:
        if n_switch[name] > MAX_LABELS:
            continue
        for e in by_robot.get(name, ()):
            if e["event"] == "switch-to-vr":
                text = "VR"
            else:
                text = case_label(by_name.get(e.get("mode", "")), e.get("case"))
            ax.annotate(text, (e["x"], e["y"]), xytext=(4, 4), textcoords="offset points",
                        fontsize=8, fontweight="bold", color="0.15", zorder=10)
    if ll[:, 1:].any():
        handles.append(Line2D([], [], color="0.4", lw=3.2, alpha=0.45,
                              label="under l-l control"))
    if D is not None and idx:
        handles.append(Line2D([], [], ls="none", marker="o", mfc="0.85", mec="0.3", ms=8,
                              label="robot (radius D)"))
        if d is not None:
            handles.append(Line2D([], [], ls=(0, (4, 3)), color="0.3", lw=0.8,
                                  label="safety circle (D + d)"))

    # Limits: paths and circles, plus room above for the time labels.
    reach = (D or 0.0) + (d or 0.0) + 1.0
    pts = xy.reshape(-1, 2)
    if place is not None and N > 1:
        pts = np.concatenate([pts, place[-1, 1:]])
    if obs is not None:
        pts = np.concatenate([pts, obstacle_points(obs, float(r.t[-1]))])
    if grouped is not None:
        lead = xy[-1, [g[0] for g in grouped[0]]]
        pts = np.concatenate([pts, lead - grouped[1], lead + grouped[1]])
    lo, hi = np.nanmin(pts, axis=0) - reach, np.nanmax(pts, axis=0) + reach
    hi[1] += 3.0 if idx else 0.0
    ax.update_datalim([lo, hi])
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    note = "" if detailed else (
        f"simplified: paths only, no robot snapshots ({N} robots > {MAX_ROBOTS_DETAILED})")
    ax.set_title(_title(r, note), fontsize=11 if detailed else 10)
    ax.grid(True, lw=0.4, alpha=0.4)
    if legend:
        path_handles = list(ax.lines) if detailed else []
        ax.legend(handles=path_handles + handles, fontsize=8, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), frameon=False, borderaxespad=0.0)
    return fig, ax


# ---------------------------------------------------------------------------
# Figure 11: distances
# ---------------------------------------------------------------------------


def distances(run: Run, ax: Axes | None = None, *, legend: bool = True) -> tuple[Figure, Axes]:
    """Control-point distance of every pair over time (the paper's Figure 11).

    Draws one line per pair (labelled ``R-F2`` etc.), the collision threshold
    ``2(D + d)`` and the contact distance ``2D`` as horizontal lines, shaded
    intervals while each follower is under l-l control (labelled by case) and
    collision detections on the affected pair's curve.

    Parameters
    ----------
    run : formation.run.Run
    ax : matplotlib Axes, optional
    legend : bool

    Returns
    -------
    (Figure, Axes)
        ``ax.lines`` holds one line per pair, then the threshold line and the
        contact line (when ``D`` and ``d`` are known). Above
        :data:`MAX_PAIRS_DRAWN` pairs only the closest pairs are drawn, then a
        line for the minimum over all pairs; above :data:`MAX_ROBOTS_DETAILED`
        robots one band shades "a follower under l-l". The title then says
        ``simplified: ...``.
    """
    import matplotlib.pyplot as plt

    r = _check_run(run)
    N = len(r.names)
    if ax is None:
        # Room for the legend: up to MAX_PAIRS_DRAWN pairs plus a few lines.
        h = 4.0 if N * (N - 1) // 2 <= 12 else 6.0
        fig, ax = plt.subplots(figsize=(9.0, h), layout="constrained")
    else:
        fig = _figure_of(ax)
    colors = robot_colors(N)
    xy = r.pose[..., :2]
    pair_colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf", "#bcbd22"]
    all_pairs, pair_min, envelope = _pair_distances(xy)
    notes = []
    if len(all_pairs) > MAX_PAIRS_DRAWN:
        order = np.argsort(np.where(np.isnan(pair_min), np.inf, pair_min), kind="stable")
        pairs = [all_pairs[k] for k in sorted(order[:MAX_PAIRS_DRAWN])]
        notes.append(f"{MAX_PAIRS_DRAWN} closest of {len(all_pairs)} pairs + minimum over all")
    else:
        pairs = all_pairs
    rho = {}
    for k, (i, j) in enumerate(pairs):
        rho[i, j] = norm(xy[:, i] - xy[:, j])
        ax.plot(r.t, rho[i, j], color=pair_colors[k % len(pair_colors)], lw=1.4,
                label=f"{r.names[i]}-{r.names[j]}", zorder=3)
    if len(pairs) < len(all_pairs):
        ax.plot(r.t, envelope, color="k", lw=2.2, alpha=0.5, zorder=4,
                label=f"minimum over all {len(all_pairs)} pairs")
    if r.D is not None and r.d is not None:
        thr = 2.0 * (r.D + r.d)
        ax.axhline(thr, color="#d62728", ls="--", lw=1.1, zorder=2,
                   label=f"collision threshold 2(D+d) = {thr:g} m")
    if r.D is not None:
        ax.axhline(2.0 * r.D, color="k", ls=":", lw=1.1, zorder=2,
                   label=f"contact 2D = {2.0 * r.D:g} m")

    # l-l intervals per follower; one band for any follower in a large team.
    if N <= MAX_ROBOTS_DETAILED:
        for i in range(1, N):
            spans = _ll_spans(r, i)
            for n, (t0, t1, _mode) in enumerate(spans):
                ax.axvspan(t0, t1, color=colors[i], alpha=0.12, lw=0, zorder=0,
                           label=f"{r.names[i]} under l-l" if n == 0 else None)
            if 0 < len(spans) <= MAX_LABELS:
                for t0, t1, mode in spans:
                    ax.text(0.5 * (t0 + t1), 0.98, case_label(mode),
                            transform=ax.get_xaxis_transform(), ha="center", va="top",
                            fontsize=8, color=colors[i], fontweight="bold")
    else:
        notes.append(f"one l-l band ({N} robots > {MAX_ROBOTS_DETAILED})")
        any_ll = is_ll(r)[:, 1:].any(axis=1)
        if any_ll.any():
            ax.fill_between(r.t, 0, 1, where=any_ll, transform=ax.get_xaxis_transform(),
                            color="0.5", alpha=0.15, lw=0, zorder=0, step="post",
                            label="a follower under l-l")

    # Collision detections on the affected pair.
    index = {n: i for i, n in enumerate(r.names)}
    cx, cy = [], []
    for e in r.events:
        if e.get("event") != "collision":
            continue
        a, b = index.get(e.get("other", "")), index.get(e.get("robot", ""))
        if a is None or b is None or a == b:
            continue
        k = int(np.clip(np.searchsorted(r.t, e["t"]), 0, len(r.t) - 1))
        cx.append(e["t"])
        cy.append(float(np.hypot(*(xy[k, a] - xy[k, b]))))
    if cx:
        ax.scatter(cx, cy, s=40, facecolors="none", edgecolors="#d62728", linewidths=1.3,
                   zorder=5, label="collision detected")

    ax.set_xlim(float(r.t[0]), float(r.t[-1]))
    top = max((float(np.nanmax(v)) for v in rho.values()), default=1.0)
    ax.set_ylim(0.0, 1.1 * max(top, 2.0 * (r.D or 0.0) + 2.0 * (r.d or 0.0), 1.0))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(_title(r, "simplified: " + "; ".join(notes) if notes else ""), fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.4)
    if legend:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                  borderaxespad=0.0)
    return fig, ax


# ---------------------------------------------------------------------------
# Saving
# ---------------------------------------------------------------------------


def _writer(data: bytes) -> Callable[[str], None]:
    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    return write


#: The files :func:`save_figures` writes.
FIGURE_FILES = ("trajectories.png", "distances.png")


def save_figures(run: Run, out_dir: str | Path, *, dpi: int = 150) -> list[Path]:
    """Write ``trajectories.png`` and ``distances.png`` into ``out_dir``, atomically.

    Both figures are drawn in memory first; then each goes to a temporary
    file beside its target and both are renamed into place
    (:func:`formation.io.write_owned_files`): a failure (a full disk)
    or an interruption leaves the previous PNGs as they were. A PNG already
    in ``out_dir`` is replaced only if the folder's ``.formation.json``
    lists it (one the tool wrote), else :class:`formation.io.OutputError`
    is raised before anything is written; the names written are recorded
    in that marker.

    Parameters
    ----------
    run : formation.run.Run
    out_dir : str or Path
        Created if needed.
    dpi : int

    Returns
    -------
    list of Path
        The two files written, trajectories first.
    """
    import matplotlib.pyplot as plt

    r = _check_run(run)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if r.D is None or r.d is None:
        warnings.warn(
            "robot size D, d unknown for this run: robot discs, safety circles and thresholds "
            "are not drawn", stacklevel=2,
        )
    from formation.io.markers import check_replaceable, write_owned_files

    check_replaceable(out, FIGURE_FILES)  # before drawing
    pngs: dict[str, bytes] = {}
    for name, fn in zip(FIGURE_FILES, (trajectories, distances), strict=True):
        fig, _ = fn(r)
        try:
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=dpi)
            pngs[name] = buf.getvalue()
        finally:
            plt.close(fig)
    return write_owned_files(out, {name: _writer(data) for name, data in pngs.items()})
