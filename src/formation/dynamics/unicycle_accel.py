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

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from formation.dynamics.base import POSE_STATES, UNICYCLE_INPUTS, clip_velocity, register_dynamics
from formation.kinematics import Array, step

__all__ = ["UnicycleAccel"]


@register_dynamics("unicycle-accel")
@dataclass(frozen=True)
class UnicycleAccel:
    """A unicycle with bounded linear and angular acceleration.

    Parameters
    ----------
    accel : float
        Largest change of speed per second [m/s^2] (``inf`` = the unicycle).
    alpha : float
        Largest change of turn rate per second [rad/s^2].
    """

    accel: float = 2.0
    alpha: float = 4.0
    name: ClassVar[str]
    states: ClassVar[tuple[str, ...]] = (*POSE_STATES, "v", "omega")
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS

    def __post_init__(self) -> None:
        for key in ("accel", "alpha"):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, int | float) or math.isnan(x) or x <= 0:
                raise ValueError(f"{key}: expected a number > 0 (inf allowed), got {x!r}")
            object.__setattr__(self, key, float(x))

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
