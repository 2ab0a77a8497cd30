"""Obstacles in the figures and the animation: polygons and circles filled, walls as thick segments.

A moving circle is drawn where it is at the time shown (the animation moves
it, :func:`move_circles`); the trajectory figure draws it at the start
(dashed), at the end (solid) and its track between them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formation.kinematics import Array
from formation.obstacles import Obstacles

__all__ = ["CONTACT_COLOR", "EDGE", "FILL", "draw_obstacles", "move_circles", "obstacle_points", "obstacles_of"]

#: Fill and edge of the obstacles.
FILL, EDGE = "0.72", "0.25"
#: The marker colour of an obstacle contact.
CONTACT_COLOR = "#9467bd"


def obstacles_of(run: Any) -> Obstacles | None:
    """The obstacles of a run's scenario (``None`` without a scenario or obstacles)."""
    sc = getattr(run, "scenario", None)
    return None if sc is None else sc.obstacle_set()


def draw_obstacles(ax: Any, obs: Obstacles, t_end: float | None = None) -> list[Any]:
    """Draw ``obs`` into ``ax``; returns the moving circles' patches and name labels, in pairs (at ``t = 0``).

    ``t_end``: also draw each moving circle's track to its place at
    ``t_end`` (dashed at the start, solid at the end: the trajectory
    figure); ``None`` (the animation) draws it at the start only, to be moved.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle, Polygon

    for k in range(len(obs.starts) - 1):
        ax.add_patch(Polygon(obs.vertices[obs.starts[k]:obs.starts[k + 1]], closed=True, facecolor=FILL,
                             edgecolor=EDGE, lw=1.0, zorder=1.5))
    if len(obs.walls):  # collections, not lines: ax.lines holds the robots' paths only
        ax.add_collection(LineCollection(list(obs.walls.reshape(-1, 2, 2)), colors=EDGE, linewidths=3.0,
                                         capstyle="round", zorder=1.5))
    moving: list[Any] = []
    for (cx, cy, rad), (vx, vy) in zip(obs.circles, obs.velocity, strict=True):
        still = vx == 0.0 and vy == 0.0
        patch = Circle((cx, cy), rad, facecolor=FILL, edgecolor=EDGE, lw=1.0, zorder=1.5,
                       ls="-" if still or t_end is None else (0, (3, 2)), alpha=1.0 if still else 0.6)
        ax.add_patch(patch)
        if still:
            continue
        moving.append(patch)
        if t_end is not None:
            ex, ey = cx + t_end * vx, cy + t_end * vy
            ax.add_collection(LineCollection([[(cx, cy), (ex, ey)]], colors=EDGE, linewidths=0.8,
                                             linestyles=[(0, (1, 2))], zorder=1.5))
            ax.add_patch(Circle((ex, ey), rad, facecolor=FILL, edgecolor=EDGE, lw=1.0, zorder=1.5))
    labels = [ax.annotate(n, _anchor(obs, k), ha="center", va="center", fontsize=7, color="0.15", zorder=1.6)
              for k, n in enumerate(obs.names)]
    still = (obs.velocity == 0.0).all(axis=1)
    moving_labels = [labels[k] for k in obs.circle_owner()[~still]]
    return [a for pair in zip(moving, moving_labels, strict=True) for a in pair]


def move_circles(artists: list[Any], obs: Obstacles, t: float) -> None:
    """Put the moving circles' patches and labels (from :func:`draw_obstacles`) where they are at ``t``."""
    still = (obs.velocity == 0.0).all(axis=1)
    for patch, label, (cx, cy, _), (vx, vy) in zip(artists[::2], artists[1::2], obs.circles[~still],
                                                   obs.velocity[~still], strict=True):
        patch.center = label.xy = label.xyann = (cx + t * vx, cy + t * vy)


def obstacle_points(obs: Obstacles, t_end: float) -> Array:
    """Points that every obstacle's drawing stays within over ``[0, t_end]`` (M, 2): the figures' limits."""
    c, v, r = obs.circles[:, :2], obs.velocity, obs.circles[:, 2:3]
    pts = [c - r, c + r, c + t_end * v - r, c + t_end * v + r, obs.walls[:, :2], obs.walls[:, 2:], obs.vertices]
    return np.concatenate([p.reshape(-1, 2) for p in pts])


def _anchor(obs: Obstacles, k: int) -> tuple[float, float]:
    """Where obstacle ``k``'s name goes: a circle's centre (at the start), a wall's middle, a polygon's mean vertex."""
    j = int(obs.index[k])
    kind = int(obs.kind[k])
    if kind == 0:
        return float(obs.circles[j, 0]), float(obs.circles[j, 1])
    if kind == 1:
        w = obs.walls[j]
        return float(0.5 * (w[0] + w[2])), float(0.5 * (w[1] + w[3]))
    v = obs.vertices[obs.starts[j]:obs.starts[j + 1]]
    return float(v[:, 0].mean()), float(v[:, 1].mean())
