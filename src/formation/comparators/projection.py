"""The point ahead: how a unicycle is driven as a single integrator.

Both baselines (``cbf``, ``orca``) reason about single-integrator velocities.
A unicycle at pose ``q = (x, y, theta)`` with input ``(v, omega)`` moves the
point ``p~ = p + L e(theta)``, a distance ``L > 0`` ahead of its control point,
with velocity::

    w = v e(theta) + L omega e_perp(theta)                     (uni_to_si)

and any planar velocity ``w`` of that point is produced by exactly one input::

    v = e . w,   omega = (e_perp . w) / L                      (si_to_uni)

(the Robotarium's ``create_si_to_uni_mapping`` with projection distance
``L``). The two maps are inverse to rounding, so a safety filter that leaves
``w`` alone leaves ``(v, omega)`` alone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, heading, normal

__all__ = ["point_ahead", "si_to_uni", "uni_to_si"]


def point_ahead(q: ArrayLike, L: float) -> Array:
    """``p + L e(theta)`` of poses ``q`` (..., 3), shape (..., 2)."""
    q = np.asarray(q, dtype=float)
    return q[..., :2] + L * heading(q[..., 2])


def uni_to_si(q: ArrayLike, u: ArrayLike, L: float) -> Array:
    """Velocity of the point ahead for unicycle inputs ``u = (v, omega)``, shape (..., 2)."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    th = q[..., 2]
    return u[..., 0:1] * heading(th) + (L * u[..., 1])[..., None] * normal(th)


def si_to_uni(q: ArrayLike, w: ArrayLike, L: float) -> Array:
    """The unicycle input ``(v, omega)`` that gives the point ahead velocity ``w``."""
    q = np.asarray(q, dtype=float)
    w = np.asarray(w, dtype=float)
    th = q[..., 2]
    c, s = np.cos(th), np.sin(th)
    v = c * w[..., 0] + s * w[..., 1]
    omega = (c * w[..., 1] - s * w[..., 0]) / L
    return np.stack([v, omega], axis=-1)
