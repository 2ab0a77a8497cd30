"""``proposed``'s obstacle case: l-l control with the closest obstacle point as a leader.

The paper (Section 6): "To incorporate obstacle avoidance, we can use similar
strategy found in [Desai et al., 1998] using l-l control, where one of the
distances is the distance to the obstacle." Our reading, in the form of the
paper's case 3 (the rear route around a follower):

* a follower is **in collision with an obstacle** when its control point is
  within ``guard = 2(D + d) - D = D + 2d`` of the nearest obstacle's
  boundary: its body ``2d`` from it, as two robots' bodies are ``2d`` apart
  at eq. 9's ``rho = 2(D + d)``;
* it then runs l-l control with leader 1 the closest point ``o`` of that
  obstacle and leader 2 a point ``P_o`` on the circle of radius ``Lc``
  around ``o``, ``h = Lc - 2D = D + 2d + delta`` out from the boundary
  along its normal ``n`` and ``sqrt(Lc^2 - h^2)`` ahead along it, and the
  lengths of eq. 12 (``Lc``, ``delta``). Chasing ``P_o`` while ``o`` slides
  with the follower makes it follow the boundary ``h`` out, keeping the
  obstacle on one hand;
* the direction is the side of ``n`` the follower's target (its VRR) is on
  when the case starts, and is kept;
* the case ends when the follower is clear (clearance ``> guard``) and its
  target is on the free side of the boundary (``(vrr - p) . n >= 0``), or
  ``max_dwell`` after it started, clear;
* an obstacle never yields, like the reference: the case starts at once
  from any mode (no ``min_dwell``) and no other case pre-empts it while
  the follower is in collision with the obstacle.

The laws here are pure functions over ``(B, N, ...)`` arrays.
"""

from __future__ import annotations

import numpy as np

from formation.kinematics import Array, BoolArray, rot90

__all__ = ["boundary_point", "entry_side", "guard", "target_free"]


def guard(D: Array, d: Array) -> Array:
    """The clearance of a control point at which a follower is in collision with an obstacle: ``D + 2d``."""
    return np.asarray(D + 2.0 * d)


def boundary_point(point: Array, normal: Array, side: Array, Lc: Array, D: Array) -> Array:
    """``P_o``: on the circle of radius ``Lc`` around the closest point, ``h = Lc - 2D`` out along ``normal``.

    It is ``sqrt(Lc^2 - h^2)`` ahead along ``rot90(normal)`` for ``side = +1``
    (the follower goes round the obstacle counter-clockwise, the obstacle on
    its left), along ``-rot90(normal)`` for ``-1``: ahead on the line ``h``
    out of a straight boundary, and farther out round a corner or a small
    circle, which keeps the follower wide of it. ``point``, ``normal``
    (..., 2); ``side``, ``Lc``, ``D`` broadcast to ``(...)``.
    """
    h = Lc - 2.0 * D
    ahead = np.sqrt(np.maximum(Lc * Lc - h * h, 0.0))
    return np.asarray(point + h[..., None] * normal + (side * ahead)[..., None] * rot90(normal))


def entry_side(normal: Array, p: Array, target: Array) -> Array:
    """``+1`` where the target is counter-clockwise of the normal seen from ``p`` (or straight ahead), else ``-1``."""
    return np.where(np.sum(rot90(normal) * (target - p), axis=-1) >= 0.0, 1.0, -1.0)


def target_free(normal: Array, p: Array, target: Array) -> BoolArray:
    """The target is on the free side of the boundary at the closest point: ``(target - p) . normal >= 0``."""
    return np.asarray(np.sum(normal * (target - p), axis=-1) >= 0.0)
