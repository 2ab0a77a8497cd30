"""Exact geometry of the fallback: the nearest point outside a set of discs, and the arc that reaches it.

Both are batched over a leading axis ``b`` (the scenarios a follower is
corrected in) and exact up to rounding:

* :func:`nearest_outside`: the point of ``{y : |y - c_k| >= r_k for all k}``
  nearest to ``x``. The set is closed, and its nearest point to an ``x``
  inside the union of the discs lies on the union's boundary, made of arcs
  of the circles and the points where two circles cross. On an arc of circle
  ``k`` the point nearest to ``x`` is the radial projection of ``x`` onto
  circle ``k`` or an end of the arc (a crossing point). So the answer is the
  nearest *admissible* candidate among ``x`` itself, the ``m`` radial
  projections and the ``2 m (m - 1) / 2`` crossing points. With bounded
  discs the set is never empty, so an admissible candidate always exists.
* :func:`arc_to_point`: the unicycle input ``(v, omega)`` whose exact
  one-step arc (:func:`formation.kinematics.step`) from pose ``q`` ends at a
  given point. Any point is reachable in one step when the inputs are
  unbounded: the chord from ``p`` to the point makes an angle ``a`` with the
  heading (``|a| <= pi/2``, driving backwards when the point is behind), and
  ``omega = 2a / dt``, ``v dt sinc(a) = +-|chord|``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from formation.contract import DISCS_TINY
from formation.kinematics import Array

__all__ = ["arc_to_point", "circle_crossings", "nearest_outside"]

_TINY = DISCS_TINY


def circle_crossings(c1: Array, r1: Array, c2: Array, r2: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    """The two points where circles ``(c1, r1)`` and ``(c2, r2)`` cross.

    Parameters
    ----------
    c1, c2 : (..., 2) centres
    r1, r2 : (...) radii

    Returns
    -------
    p, q : (..., 2)
        The crossing points (equal when the circles touch; NaN where they do not meet).
    ok : bool (...)
        The circles meet (distinct centres, ``|r1 - r2| <= |c1 - c2| <= r1 + r2``).
    """
    d = c2 - c1
    dist = np.hypot(d[..., 0], d[..., 1])
    ok = (dist > _TINY) & (dist <= r1 + r2) & (dist >= np.abs(r1 - r2))
    safe = np.where(ok, dist, 1.0)
    a = (r1 * r1 - r2 * r2 + safe * safe) / (2.0 * safe)
    h = np.sqrt(np.maximum(r1 * r1 - a * a, 0.0))
    u = d / safe[..., None]
    perp = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    mid = c1 + a[..., None] * u
    p = np.where(ok[..., None], mid + h[..., None] * perp, np.nan)
    q = np.where(ok[..., None], mid - h[..., None] * perp, np.nan)
    return p, q, ok


def nearest_outside(x: Array, centres: Array, radii: Array, toward: Array | None = None) -> Array:
    """The point nearest to ``x`` outside every disc ``(centres[k], radii[k])``.

    Parameters
    ----------
    x : (b, 2)
        The point to move (the nominal endpoint of the step).
    centres : (b, m, 2)
    radii : (b, m)
        Discs, ``m >= 1``, radii ``>= 0``.
    toward : (b, 2), optional
        Where to project ``x`` when it is exactly at a centre (the direction
        from that centre to ``toward``; default the ``+x`` axis).

    Returns
    -------
    y : (b, 2)
        With ``|y - c_k| >= r_k`` for all ``k`` to rounding (``1e-9``
        relative), and no such point nearer to ``x``.
    """
    b, m = radii.shape
    d = x[:, None, :] - centres
    dist = np.hypot(d[..., 0], d[..., 1])
    if toward is None:
        alt = np.broadcast_to(np.array([1.0, 0.0]), d.shape)
    else:
        t = toward[:, None, :] - centres
        tn = np.hypot(t[..., 0], t[..., 1])
        alt = np.where((tn > _TINY)[..., None], t / np.maximum(tn, _TINY)[..., None], np.array([1.0, 0.0]))
    unit = np.where((dist > _TINY)[..., None], d / np.maximum(dist, _TINY)[..., None], alt)
    cands = [x[:, None, :], centres + radii[..., None] * unit]
    if m >= 2:
        I, J = np.triu_indices(m, k=1)
        p, q, _ok = circle_crossings(centres[:, I], radii[:, I], centres[:, J], radii[:, J])
        cands += [p, q]
    Y = np.concatenate(cands, axis=1)  # (b, K, 2)
    gap = Y[:, :, None, :] - centres[:, None, :, :]
    slack = 1e-9 * np.maximum(1.0, radii)[:, None, :]
    inside = np.hypot(gap[..., 0], gap[..., 1]) < radii[:, None, :] - slack
    admissible = ~inside.any(axis=-1) & np.isfinite(Y).all(axis=-1)
    cost = np.where(admissible, np.sum((Y - x[:, None, :]) ** 2, axis=-1), np.inf)
    k = np.argmin(cost, axis=1)
    return np.asarray(Y[np.arange(b), k])


def _sinc(a: Array) -> Array:
    """``sin(a)/a`` as :func:`formation.kinematics.step` evaluates it."""
    small = np.abs(a) < 1e-4
    safe = np.where(small, 1.0, a)
    return np.where(small, 1.0 - a * a / 6.0, np.sin(safe) / safe)


def arc_to_point(q: Array, target: Array, dt: float) -> Array:
    """The input ``(v, omega)`` whose one-step arc from pose ``q`` ends at ``target``.

    Parameters
    ----------
    q : (..., 3) poses
    target : (..., 2) points
    dt : float
        The step [s].

    Returns
    -------
    u : (..., 2)
        ``step(q, u, dt)[..., :2] == target`` to rounding; the heading turns
        by ``2a`` with ``|a| <= pi/2`` (forwards when the point is ahead of
        the wheel axis, backwards when behind), ``u = 0`` when the target is ``p``.
    """
    th = q[..., 2]
    c, s = np.cos(th), np.sin(th)
    d = target - q[..., :2]
    dx = c * d[..., 0] + s * d[..., 1]  # along the heading
    dy = c * d[..., 1] - s * d[..., 0]  # to the left
    ahead = dx >= 0.0
    a = np.arctan2(np.where(ahead, dy, -dy), np.abs(dx))  # |dx|, not dx: -0.0 would give a = pi
    chord = np.hypot(dx, dy) * np.where(ahead, 1.0, -1.0)
    v = chord / (dt * _sinc(a))
    omega = 2.0 * a / dt
    return np.stack([v, omega], axis=-1)
