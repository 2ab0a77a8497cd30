"""Circular obstacles as robots above every follower for the safety filter: they move on straight lines and never
yield.

A circle of radius ``r`` centred at ``c + t v`` is, for the filter's tests,
a robot at its centre driving at ``|v|`` along ``v`` (standing still when
static): its pose now and at the end of the step and its velocity over it
are exact. Its barrier is ``s = D + r + margin + region`` between the follower's
control point and the centre (the body of radius ``D`` touches it at
``D + r``), its required distance ``R = s + (1 - kappa)(rho - s)`` and its
floor :func:`formation.safety.along.floors` with contact at ``D + r``: the
robots' rules with the contact distance ``2D`` replaced by ``D + r``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formation.kinematics import Array, ArrayLike, IntArray
from formation.obstacles import Obstacles
from formation.safety.along import floors
from formation.safety.params import FilterParams

__all__ = ["Circles", "circles_at"]


class Circles(NamedTuple):
    """The circles of a batch as robots above, at one step: poses now ``q`` and after it ``P`` (B, C, 3),
    velocities ``V`` (B, C, 2) ``(speed, 0)``, radii ``r`` (B, C)."""

    q: Array
    P: Array
    V: Array
    r: Array

    def take(self, rows: IntArray) -> Circles:
        """The rows ``rows`` of the batch."""
        return Circles(*(a[rows] for a in self))

    def constraints(self, p_i: Array, D: Array, params: FilterParams) -> tuple[Array, Array, Array]:
        """Follower control points ``p_i`` (B, 2) against every circle: distances now, ``R`` and floors (B, C)."""
        d = p_i[:, None, :] - self.q[..., :2]
        rho = np.hypot(d[..., 0], d[..., 1])
        touch = D[:, None] + self.r
        s = touch + params.obstacle_margin
        R = np.broadcast_to(s, rho.shape).copy() if params.kappa == 1.0 else s + (1.0 - params.kappa) * (rho - s)
        return rho, R, floors(rho, R, params.slack, touch)


def circles_at(obs: Obstacles | None, t: ArrayLike, dt: float, B: int) -> Circles | None:
    """The circles of ``obs`` at the step from ``t`` (a time, or one per scenario (B,)); ``None`` without any."""
    if obs is None or not len(obs.circles):
        return None
    C = len(obs.circles)
    t_ = np.broadcast_to(np.asarray(t, dtype=float), (B,))
    vel = obs.velocity
    centre, after = obs.centres(t_), obs.centres(t_ + dt)  # (B, C, 2)
    head = np.broadcast_to(np.arctan2(vel[:, 1], vel[:, 0])[:, None], (B, C, 1))  # 0 for a static circle
    speed = np.hypot(vel[:, 0], vel[:, 1])
    V = np.broadcast_to(np.stack([speed, np.zeros_like(speed)], axis=-1), (B, C, 2)).copy()
    r = np.broadcast_to(obs.circles[:, 2], (B, C)).copy()
    return Circles(np.concatenate([centre, head], axis=-1), np.concatenate([after, head], axis=-1), V, r)
