"""The backup filter's plans against static obstacles: a lower bound on the clearance at every instant, for ever.

A committed plan (:mod:`formation.safety.backup`) is ``K`` steps of positions
and then a *tail*: uniform motion for ever at the velocity it ends with
(the reference's for a matched backup, 0 for a stop backup). Its clearance
from an obstacle is the smallest signed distance of its control point to it
over all that time:

* **over the steps**: the signed distance to a fixed set changes no faster
  than the point moves (it is 1-Lipschitz), and over step ``n`` the point
  moves at most ``vb dt`` along its arc, so the clearance over the step is
  at least ``(d_n + d_n+1 - vb dt) / 2``, ``d_n`` the signed distances at
  the steps;
* **along the tail**: the exact distance from the ray ``p_K + t w``,
  ``t >= 0``, to the obstacle: to a circle's centre less its radius, to each
  wall and polygon edge (0 where the ray crosses it; a ray that enters a
  polygon crosses an edge). A tail at rest (``w = 0``) keeps ``d_K``.

A positive value is a lower bound on the signed distance at every instant; 0 or less says the plan
may meet the obstacle (a tail that enters a polygon gets 0, not how deep it goes), and the filter
refuses every plan below its barrier ``D + margin`` anyway.

Only static obstacles: a moving circle is refused by the backup filter
(``docs/safety.md``, "Obstacles under the backup filter").
"""

from __future__ import annotations

import numpy as np

from formation.kinematics import Array
from formation.obstacles import Obstacles, segment_distance
from formation.safety.backup import tail_distance

__all__ = ["plan_obstacle_clearance", "ray_clearance", "ray_segment_distance"]


def plan_obstacle_clearance(P: Array, vb: Array, w: Array, obstacles: Obstacles, dt: float) -> Array:
    """Lower bound on the signed distance to every obstacle, at every instant for ever, of plans ``P``.

    Parameters
    ----------
    P : (..., n + 1, 2)
        The plans' positions at the steps.
    vb : (...)
        A bound on the speed along each plan's steps.
    w : (..., 2)
        The velocity each plan keeps after its last step.
    obstacles : Obstacles
        Static ones (their circles' velocities 0).
    dt : float

    Returns
    -------
    (..., K) in the obstacles' declared order.
    """
    sd = obstacles.signed_distance(P)  # (..., n + 1, K)
    steps = 0.5 * ((sd[..., :-1, :] + sd[..., 1:, :]).min(axis=-2) - np.asarray(vb)[..., None] * dt)
    return np.asarray(np.minimum(steps, ray_clearance(P[..., -1, :], w, obstacles)))


def ray_clearance(o: Array, w: Array, obstacles: Obstacles) -> Array:
    """The smallest distance of rays ``o + t w``, ``t >= 0`` (``o``, ``w`` (..., 2)) to every obstacle (..., K).

    Exact: to a circle ``|.| - r`` of the closest approach to its centre; to a wall or a polygon the
    smallest distance to its segments (0 where the ray crosses one). Negative only for a ray that
    starts inside a circle; a ray starting inside a polygon gets its distance to the polygon's edges,
    which the plan's positions (:func:`plan_obstacle_clearance`) already show as negative.
    """
    o = np.asarray(o, dtype=float)
    w = np.asarray(w, dtype=float)
    out = np.empty((*o.shape[:-1], len(obstacles)))
    if len(obstacles.circles):
        rel = o[..., None, :] - obstacles.circles[:, :2]
        out[..., obstacles.circle_owner()] = (tail_distance(rel, np.broadcast_to(w[..., None, :], rel.shape))
                                              - obstacles.circles[:, 2])
    seg, owner = obstacles.segments()
    if len(seg):
        dist = ray_segment_distance(o, w, seg[:, :2], seg[:, 2:])  # (..., S)
        first = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])  # each obstacle's segments are contiguous
        out[..., owner[first]] = np.minimum.reduceat(dist, first, axis=-1)
    return out


def ray_segment_distance(o: Array, w: Array, a: Array, b: Array) -> Array:
    """Distance from rays ``o + t w``, ``t >= 0`` (``o``, ``w`` (..., 2)) to segments ``a``-``b`` (S, 2): (..., S).

    0 where they cross; else the smallest of the origin's distance to the segment and each end's
    distance to the ray (the closest pair of points of a ray and a segment that do not meet has one
    of them at an end). ``w = 0``: the origin's distance to the segment.
    """
    o_ = np.asarray(o, dtype=float)[..., None, :]
    w_ = np.asarray(w, dtype=float)[..., None, :]
    d = b - a
    wb = np.broadcast_to(w_, (*o_.shape[:-2], len(a), 2))
    near = np.minimum(tail_distance(o_ - a, wb), tail_distance(o_ - b, wb))
    near = np.minimum(near, segment_distance(o, a, b))
    denom = w_[..., 0] * d[:, 1] - w_[..., 1] * d[:, 0]
    ao = a - o_
    safe = np.where(denom != 0.0, denom, 1.0)
    t = (ao[..., 0] * d[:, 1] - ao[..., 1] * d[:, 0]) / safe
    s = (ao[..., 0] * w_[..., 1] - ao[..., 1] * w_[..., 0]) / safe
    cross = (denom != 0.0) & (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
    return np.asarray(np.where(cross, 0.0, near))
