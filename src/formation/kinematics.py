"""Unicycle kinematics and Virtual Robot (VR) geometry.

Every function is pure and works on arrays with any number of leading batch
axes: a pose ``q`` has shape ``(..., 3)`` holding ``(x, y, theta)``, an input
``u`` has shape ``(..., 2)`` holding ``(v, omega)``, a point has shape
``(..., 2)``.

Equations refer to the paper (``docs/paper.md``):

* eq. 1 -- the unicycle ``qdot = [v cos theta, v sin theta, omega]``;
* eq. 2-3 -- non-slipping and pure-rolling constraints, which the exact step
  :func:`step` satisfies to rounding because it moves along the arc (or line)
  that the held input traces;
* eq. 4 -- the VR point ``p_v = p + l e(theta) + r e_perp(theta)``;
* eq. 5 -- its input matrix ``B_v`` with ``det B_v = l``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: A float array (poses, inputs, points, lengths, times): what most functions take and return.
Array = NDArray[np.float64]
#: A boolean array (masks, guards that fired).
BoolArray = NDArray[np.bool_]
#: An integer array of any width (mode codes, leader codes, robot and batch indices).
IntArray = NDArray[np.integer[Any]]

__all__ = [
    "Array",
    "BoolArray",
    "IntArray",
    "angle_between",
    "front_point",
    "front_velocity",
    "heading",
    "norm",
    "normal",
    "rot90",
    "side_of_line",
    "step",
    "unicycle_rhs",
    "vr_input_matrix",
    "vr_inverse",
    "vr_point",
    "vr_velocity",
    "vrr_point",
    "vrr_velocity",
    "wrap_angle",
]


def wrap_angle(a: ArrayLike) -> Array:
    """Wrap angles to ``[-pi, pi)``."""
    a = np.asarray(a, dtype=float)
    w = (a + np.pi) % (2.0 * np.pi) - np.pi
    return np.where(w >= np.pi, w - 2.0 * np.pi, w)  # rounding can give +pi just below -pi


def angle_between(a: ArrayLike, b: ArrayLike) -> Array:
    """``a - b`` wrapped to ``[-pi, pi)``: how far heading ``b`` must turn to face ``a``."""
    return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def norm(p: ArrayLike) -> Array:
    """Euclidean length of planar vectors, shape ``(...)`` for ``p`` of shape ``(..., 2)``."""
    p = np.asarray(p, dtype=float)
    return np.hypot(p[..., 0], p[..., 1])


def heading(theta: ArrayLike) -> Array:
    """Unit heading vector ``e(theta) = (cos theta, sin theta)``, shape ``(..., 2)``."""
    theta = np.asarray(theta, dtype=float)
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def normal(theta: ArrayLike) -> Array:
    """Unit normal ``e_perp(theta) = (-sin theta, cos theta)`` (along the wheel axis, left)."""
    theta = np.asarray(theta, dtype=float)
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def rot90(p: ArrayLike) -> Array:
    """Rotate planar vectors by +90 degrees: ``(x, y) -> (-y, x)``."""
    p = np.asarray(p, dtype=float)
    return np.stack([-p[..., 1], p[..., 0]], axis=-1)


def unicycle_rhs(q: ArrayLike, u: ArrayLike) -> Array:
    """Right-hand side of eq. 1: ``qdot = B(theta) u``."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    v, w = u[..., 0], u[..., 1]
    th = q[..., 2]
    return np.stack([v * np.cos(th), v * np.sin(th), w], axis=-1)


def _sinc(a: Array) -> Array:
    """``sin(a)/a`` with the series used for tiny ``|a|`` (the straight-line limit)."""
    small = np.abs(a) < 1e-4
    safe = np.where(small, 1.0, a)
    return np.where(small, 1.0 - a * a / 6.0, np.sin(safe) / safe)


def step(q: ArrayLike, u: ArrayLike, dt: ArrayLike) -> Array:
    """Advance unicycles exactly over ``dt`` with the input held constant.

    With ``a = omega dt / 2`` the robot moves along a circular arc (a line when
    ``omega = 0``)::

        p(t + dt) = p + v dt sinc(a) e(theta + a),   theta(t + dt) = theta + 2a

    which is the closed-form flow of eq. 1, so eq. 2-3 hold along the motion.
    The heading is not wrapped (it is a continuous state); use
    :func:`wrap_angle` when comparing headings.
    """
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    dt = np.asarray(dt, dtype=float)
    v, w = u[..., 0], u[..., 1]
    th = q[..., 2]
    half = 0.5 * w * dt
    ds = v * dt * _sinc(half)
    mid = th + half
    return np.stack(
        [q[..., 0] + ds * np.cos(mid), q[..., 1] + ds * np.sin(mid), th + 2.0 * half], axis=-1
    )


def front_point(q: ArrayLike, D: ArrayLike, *, e: Array | None = None) -> Array:
    """Front castor point ``p' = p + D e(theta)`` used by l-l control.

    ``e``, if given, is ``heading(q[..., 2])`` already computed.
    """
    q = np.asarray(q, dtype=float)
    D = np.asarray(D, dtype=float)
    return q[..., :2] + D[..., None] * (heading(q[..., 2]) if e is None else e)


def front_velocity(q: ArrayLike, u: ArrayLike, D: ArrayLike) -> Array:
    """Velocity of the front point: ``v e(theta) + D omega e_perp(theta)``."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    D = np.asarray(D, dtype=float)
    th = q[..., 2]
    return u[..., 0:1] * heading(th) + (D * u[..., 1])[..., None] * normal(th)


def vr_point(q: ArrayLike, offset: ArrayLike, *, e: Array | None = None, en: Array | None = None) -> Array:
    """VR point of eq. 4: ``p + l e(theta) + r e_perp(theta)``; ``offset = (r, l)``.

    ``e``, ``en``, if given, are ``heading`` and ``normal`` of ``q[..., 2]`` already computed.
    """
    q = np.asarray(q, dtype=float)
    off = np.asarray(offset, dtype=float)
    r, l = off[..., 0:1], off[..., 1:2]
    th = q[..., 2]
    e = heading(th) if e is None else e
    en = normal(th) if en is None else en
    return q[..., :2] + l * e + r * en


def vr_input_matrix(q: ArrayLike, offset: ArrayLike) -> Array:
    """``B_v`` of eq. 5, shape ``(..., 2, 2)``: ``pdot_v = B_v u`` and ``det B_v = l``."""
    q = np.asarray(q, dtype=float)
    off = np.asarray(offset, dtype=float)
    r, l = off[..., 0], off[..., 1]
    c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
    col0 = np.stack([c, s], axis=-1)
    col1 = np.stack([-r * c - l * s, -r * s + l * c], axis=-1)
    return np.stack([col0, col1], axis=-1)


def vr_velocity(q: ArrayLike, u: ArrayLike, offset: ArrayLike) -> Array:
    """Velocity of the VR point: ``v e + omega (l e_perp - r e)``."""
    B = vr_input_matrix(q, offset)
    return np.einsum("...ij,...j->...i", B, np.asarray(u, dtype=float))


def vr_inverse(
    q: ArrayLike, offset: ArrayLike, w: ArrayLike, *, e: Array | None = None, en: Array | None = None
) -> Array:
    """Solve ``B_v u = w`` in closed form (needs ``l != 0``).

    ``omega = (e_perp . w) / l`` and ``v = e . w + r omega``. ``e``, ``en``, if
    given, are ``heading`` and ``normal`` of ``q[..., 2]`` already computed.
    """
    q = np.asarray(q, dtype=float)
    off = np.asarray(offset, dtype=float)
    w = np.asarray(w, dtype=float)
    r, l = off[..., 0], off[..., 1]
    th = q[..., 2]
    e = heading(th) if e is None else e
    n = normal(th) if en is None else en
    omega = np.sum(n * w, axis=-1) / l
    v = np.sum(e * w, axis=-1) + r * omega
    return np.stack([v, omega], axis=-1)


def vrr_point(q_ref: ArrayLike, offset: ArrayLike, *, e: Array | None = None, en: Array | None = None) -> Array:
    """VR of the reference (VRR): ``p_r - l e(theta_r) - r e_perp(theta_r)``.

    This is where a follower with clearances ``(r, l)`` belongs in the formation.
    ``e``, ``en``, if given, are ``heading`` and ``normal`` of ``theta_r`` already computed.
    """
    q_ref = np.asarray(q_ref, dtype=float)
    off = np.asarray(offset, dtype=float)
    r, l = off[..., 0:1], off[..., 1:2]
    th = q_ref[..., 2]
    e = heading(th) if e is None else e
    en = normal(th) if en is None else en
    return q_ref[..., :2] - l * e - r * en


def vrr_velocity(
    q_ref: ArrayLike, u_ref: ArrayLike, offset: ArrayLike, *, e: Array | None = None, en: Array | None = None
) -> Array:
    """Velocity of the VRR: ``(v_r + r omega_r) e(theta_r) - l omega_r e_perp(theta_r)``.

    ``e``, ``en``, if given, are ``heading`` and ``normal`` of ``theta_r`` already computed.
    """
    q_ref = np.asarray(q_ref, dtype=float)
    u_ref = np.asarray(u_ref, dtype=float)
    off = np.asarray(offset, dtype=float)
    r, l = off[..., 0], off[..., 1]
    th = q_ref[..., 2]
    v, w = u_ref[..., 0], u_ref[..., 1]
    e = heading(th) if e is None else e
    en = normal(th) if en is None else en
    return (v + r * w)[..., None] * e - (l * w)[..., None] * en


def side_of_line(a: ArrayLike, b: ArrayLike, p: ArrayLike) -> Array:
    """Signed area ``cross(b - a, p - a)``: positive when ``p`` is left of ``a -> b``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    p = np.asarray(p, dtype=float)
    ab = b - a
    ap = p - a
    return ab[..., 0] * ap[..., 1] - ab[..., 1] * ap[..., 0]
