"""Robot models, one module each, registered by name (see :mod:`formation.dynamics.base`).

``unicycle``: the paper's kinematic unicycle (eq. 1);
``unicycle-accel``: speed and turn rate as states with bounded rates of change;
``bicycle``: a car-like robot whose turn rate is bounded by its steering angle.
"""

from formation.dynamics import bicycle, unicycle, unicycle_accel  # noqa: F401  (registration)
from formation.dynamics.base import (
    POSE_STATES,
    UNICYCLE_INPUTS,
    Dynamics,
    clip_velocity,
    dynamics_names,
    get_dynamics,
    get_dynamics_class,
    moves_on_arcs,
    register_dynamics,
)
from formation.dynamics.bicycle import Bicycle
from formation.dynamics.unicycle import Unicycle
from formation.dynamics.unicycle_accel import UnicycleAccel

__all__ = [
    "POSE_STATES",
    "UNICYCLE_INPUTS",
    "Bicycle",
    "Dynamics",
    "Unicycle",
    "UnicycleAccel",
    "clip_velocity",
    "dynamics_names",
    "get_dynamics",
    "get_dynamics_class",
    "moves_on_arcs",
    "register_dynamics",
]
