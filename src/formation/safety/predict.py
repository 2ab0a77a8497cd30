"""Where robots are after the step: the simulator's own computation, done ahead of it.

The simulator applies ``plant.dynamics.clip(u, v_max, omega_max)`` to the
supervisor's commands and advances the model's state with
``plant.dynamics.step``. The filter makes the same two calls on the same
numbers, so for the ``unicycle`` (whose step is
:func:`formation.kinematics.step`, the exact arc) a predicted endpoint is the
endpoint the simulator will compute.

A supervisor sees poses and the velocities applied over the previous step
(:class:`~formation.supervisor.geometry.Geometry`), not the model's state.
:func:`model_state` rebuilds it for the models whose states are the pose
(``unicycle``, ``bicycle``) or the pose and the velocity
(``unicycle-accel``: its velocity states are exactly the velocity applied
over the previous step); other models are refused.
"""

from __future__ import annotations

import numpy as np

from formation.dynamics import POSE_STATES, Dynamics
from formation.kinematics import Array

__all__ = ["check_model", "endpoint_one", "endpoints", "model_state", "velocities", "velocity_one"]

_VELOCITY_STATES = (*POSE_STATES, "v", "omega")


def check_model(dyn: Dynamics) -> None:
    """Raise ``ValueError`` for a robot model whose state the filter cannot rebuild."""
    if tuple(dyn.states) not in (POSE_STATES, _VELOCITY_STATES):
        raise ValueError(
            f"safety filter: robot model {dyn.name!r} has states ({', '.join(dyn.states)}); "
            f"the filter predicts models with states ({', '.join(POSE_STATES)}) or "
            f"({', '.join(_VELOCITY_STATES)}) only"
        )


def model_state(dyn: Dynamics, q: Array, u_prev: Array) -> Array:
    """The model's state ``(..., S)`` from poses ``q`` and last step's velocities ``u_prev``."""
    if tuple(dyn.states) == POSE_STATES:
        return q
    return np.concatenate([q, u_prev], axis=-1)


def endpoints(dyn: Dynamics, x: Array, u: Array, v_max: Array, omega_max: Array, dt: float) -> Array:
    """Poses after the step of every robot, (B, N, 3), for commands ``u`` (B, N, 2).

    ``x`` (B, N, S) model states (row 0 the reference), ``v_max``,
    ``omega_max`` (B,) the limits: exactly what the simulator computes.
    """
    return np.asarray(dyn.step(x, dyn.clip(u, v_max, omega_max), dt)[..., :3])


def endpoint_one(dyn: Dynamics, x: Array, u: Array, v_max: Array, omega_max: Array, dt: float) -> Array:
    """Poses after the step of one follower per scenario, (b, 3).

    ``x`` (b, S) its states, ``u`` (b, 2) its commands. The model's functions
    treat row 0 of a batch as the reference, so the follower is put in row 1
    beside a dummy row 0.
    """
    X = np.stack([x, x], axis=1)
    U = np.stack([np.zeros_like(u), u], axis=1)
    return np.asarray(dyn.step(X, dyn.clip(U, v_max, omega_max), dt)[:, 1, :3])


def velocities(dyn: Dynamics, x: Array, u: Array, v_max: Array, omega_max: Array, dt: float) -> Array:
    """The velocities ``(v, omega)`` (B, N, 2) every robot holds over the step under commands ``u``.

    The arcs :func:`endpoints` ends (robot models that move on arcs,
    :func:`formation.dynamics.moves_on_arcs`).
    """
    return np.asarray(dyn.velocity(x, dyn.clip(u, v_max, omega_max), dt))


def velocity_one(dyn: Dynamics, x: Array, u: Array, v_max: Array, omega_max: Array, dt: float) -> Array:
    """:func:`velocities` of one follower per scenario, (b, 2) (as :func:`endpoint_one`)."""
    X = np.stack([x, x], axis=1)
    U = np.stack([np.zeros_like(u), u], axis=1)
    return np.asarray(dyn.velocity(X, dyn.clip(U, v_max, omega_max), dt)[:, 1])
