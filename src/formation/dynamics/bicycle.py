"""``bicycle``: a car-like robot (kinematic bicycle) that cannot turn on the spot.

The control point is the middle of the rear axle; the front wheel, a
``wheelbase`` ahead, steers by at most ``steer_max``. Its motion is the
unicycle's with ``omega = v tan(phi) / wheelbase``, so a commanded turn rate
is realised within the curvature bound::

    |omega| <= |v| tan(steer_max) / wheelbase      (minimum turning radius wheelbase / tan(steer_max))

after the speed and turn-rate limits; the steering angle is taken to follow
its command within a step. States ``(x, y, theta)``, commands ``(v, omega)``
(the steering command is ``phi = atan(omega wheelbase / v)``).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar

import numpy as np
from pydantic import BeforeValidator, Field

from formation.dynamics.base import POSE_STATES, UNICYCLE_INPUTS, clip_velocity, register_dynamics
from formation.kinematics import Array, step
from formation.schema import MinLength, Params, Says, number, param

__all__ = ["Bicycle"]


@register_dynamics("bicycle")
class Bicycle(Params):
    """A kinematic bicycle.

    Parameters
    ----------
    wheelbase : float
        Distance from the rear axle (the control point) to the front axle [m].
    steer_max : float
        Largest steering angle, in ``(0, pi/2)`` [rad].
    """

    table: ClassVar[str] = "dynamics"
    wheelbase: MinLength = param(
        2.5, "m", "bicycle: distance from the rear axle (the control point) to the front axle.", says=Says("a length")
    )
    steer_max: Annotated[float, Field(gt=0, lt=math.pi / 2, allow_inf_nan=False), BeforeValidator(number)] = param(
        0.6, "rad", "bicycle: largest steering angle, below pi/2.", says=Says("an angle")
    )
    name: ClassVar[str]
    states: ClassVar[tuple[str, ...]] = POSE_STATES
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS
    #: Its pose moves along the arc of ``velocity(x, u, dt)`` over each step (:func:`moves_on_arcs`).
    arc_motion: ClassVar[bool] = True

    @property
    def curvature_max(self) -> float:
        """Largest path curvature ``tan(steer_max) / wheelbase`` [1/m]."""
        return math.tan(self.steer_max) / self.wheelbase

    def initial(self, pose: Array, u_ref: Array) -> Array:
        """The poses themselves (a copy)."""
        return np.array(pose, dtype=float)

    def clip(self, u: Array, v_max: Array, omega_max: Array) -> Array:
        """Speed and turn-rate limits, then the curvature bound (followers only)."""
        out = clip_velocity(u, v_max, omega_max)
        bound = np.abs(out[:, 1:, 0]) * self.curvature_max
        out[:, 1:, 1] = np.clip(out[:, 1:, 1], -bound, bound)
        return out

    def velocity(self, x: Array, u: Array, dt: float) -> Array:
        """The (clipped) command itself: steering follows within the step."""
        return u

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """The exact arc of the held speed and turn rate."""
        return step(x, u, dt)
