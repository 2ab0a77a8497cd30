"""``unicycle-accel``: a unicycle whose speed and turn rate are states with bounded rates.

States ``(x, y, theta, v, omega)``, commands ``(v, omega)``. Over a step of
``dt`` the velocity moves towards the command by at most ``accel dt`` and
``alpha dt`` (then within ``v_max``, ``omega_max``), and the new velocity is
held over the step along the exact arc::

    v+     = v + clip(v_cmd - v, -accel dt, accel dt)
    omega+ = omega + clip(omega_cmd - omega, -alpha dt, alpha dt)
    pose+  = arc(pose, (v+, omega+), dt)

so the velocity applied over step ``k`` is known before the step (what a
safety filter needs to predict exactly) and changes by at most
``(accel dt, alpha dt)`` from step to step. The reference starts at its own
input and keeps it (its motion is given).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.dynamics.base import POSE_STATES, UNICYCLE_INPUTS, clip_velocity, register_dynamics
from formation.kinematics import Array, step
from formation.schema import Params, PositiveOrInf, Says, param

__all__ = ["UnicycleAccel"]


@register_dynamics("unicycle-accel")
class UnicycleAccel(Params):
    """A unicycle with bounded linear and angular acceleration.

    Parameters
    ----------
    accel : float
        Largest change of speed per second [m/s^2] (``inf``: none).
    alpha : float
        Largest change of turn rate per second [rad/s^2] (``inf``: none).
    """

    table: ClassVar[str] = "dynamics"
    accel: PositiveOrInf = param(
        2.0, "m/s^2", "unicycle-accel: largest change of speed per second (inf: none).", says=Says("a limit")
    )
    alpha: PositiveOrInf = param(
        4.0, "rad/s^2", "unicycle-accel: largest change of turn rate per second (inf: none).", says=Says("a limit")
    )
    name: ClassVar[str]
    states: ClassVar[tuple[str, ...]] = (*POSE_STATES, "v", "omega")
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS
    #: Its pose moves along the arc of ``velocity(x, u, dt)`` over each step (:func:`moves_on_arcs`).
    arc_motion: ClassVar[bool] = True

    def initial(self, pose: Array, u_ref: Array) -> Array:
        """Poses with zero velocity; the reference at its input ``u_ref``."""
        B, N = pose.shape[:2]
        x = np.zeros((B, N, 5))
        x[..., :3] = pose
        x[:, 0, 3:] = u_ref
        return x

    def clip(self, u: Array, v_max: Array, omega_max: Array) -> Array:
        """Commands within the speed and turn-rate limits (:func:`clip_velocity`)."""
        return clip_velocity(u, v_max, omega_max)

    def velocity(self, x: Array, u: Array, dt: float) -> Array:
        """The velocity after this step's ramp towards ``u`` (row 0, the reference: ``u``)."""
        now = x[..., 3:5]
        limit = np.array([self.accel * dt, self.alpha * dt])
        new = now + np.clip(u - now, -limit, limit)
        new[:, 0] = u[:, 0]
        return new

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """Ramp the velocity, then move along the arc of the new velocity."""
        vel = self.velocity(x, u, dt)
        out = np.empty_like(x)
        out[..., :3] = step(x[..., :3], vel, dt)
        out[..., 3:5] = vel
        return out
