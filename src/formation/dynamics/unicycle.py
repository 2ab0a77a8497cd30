"""``unicycle``: the paper's kinematic unicycle (eq. 1), advanced exactly.

States ``(x, y, theta)``, inputs ``(v, omega)`` applied at once within
``|v| <= v_max``, ``|omega| <= omega_max``; a held input moves the robot
along an arc (:func:`formation.kinematics.step`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.dynamics.base import POSE_STATES, UNICYCLE_INPUTS, clip_velocity, register_dynamics
from formation.kinematics import Array, step
from formation.schema import Params

__all__ = ["Unicycle"]


@register_dynamics("unicycle")
class Unicycle(Params):
    """The kinematic unicycle; it has no parameters of its own."""

    table: ClassVar[str] = "dynamics"
    name: ClassVar[str]
    states: ClassVar[tuple[str, ...]] = POSE_STATES
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS
    #: Its pose moves along the arc of ``velocity(x, u, dt)`` over each step (:func:`moves_on_arcs`).
    arc_motion: ClassVar[bool] = True

    def initial(self, pose: Array, u_ref: Array) -> Array:
        """The poses themselves (a copy)."""
        return np.array(pose, dtype=float)

    def clip(self, u: Array, v_max: Array, omega_max: Array) -> Array:
        """Speeds and turn rates within the limits (:func:`clip_velocity`)."""
        return clip_velocity(u, v_max, omega_max)

    def velocity(self, x: Array, u: Array, dt: float) -> Array:
        """The input itself: a kinematic robot moves at its command."""
        return u

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """The exact arc step of eq. 1."""
        return step(x, u, dt)
