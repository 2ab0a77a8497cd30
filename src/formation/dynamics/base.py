"""The dynamics seam: robot models as pure batched functions, registered by name.

A model advances the state ``x`` of every robot of a batch, shape
``(B, N, S)``, under inputs ``u`` of shape ``(B, N, U)`` held over a step.
Its first three states are always the pose ``(x, y, theta)`` of the control
point, so geometry, metrics and figures read ``x[..., :3]`` whatever the
model. Robot 0 is the reference: its input is given (``Plant.u_ref``) and no
model limits it.

Controllers (supervisors) command :data:`UNICYCLE_INPUTS`, ``(v, omega)``; a
model that accepts those commands lists them as its ``inputs`` (the
supervisor declares the inputs it produces and the simulator checks the two
agree, as diffrax checks a term's structure). How the commands become motion
is the model's business: the unicycle applies them within its limits at once,
``unicycle-accel`` ramps its velocity states towards them, ``bicycle``
realises the yaw rate through a bounded steering angle.

A model whose pose moves over every step along the arc of the velocity
``velocity(x, u, dt)`` held over the step (:func:`formation.kinematics.step`),
as all three built-in models do, says so with the class attribute
``arc_motion = True`` (:func:`moves_on_arcs`): the run metrics then include
the closest distance of every pair along the arcs, not only at the steps.

Register a model with :func:`register_dynamics` and look it up with
:func:`get_dynamics`; scenario files (``[dynamics] model = "..."``) and the CLI
use only the names.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np

from formation.kinematics import Array

__all__ = [
    "POSE_STATES",
    "UNICYCLE_INPUTS",
    "Dynamics",
    "clip_velocity",
    "dynamics_names",
    "get_dynamics",
    "get_dynamics_class",
    "moves_on_arcs",
    "register_dynamics",
]

#: The first three states of every model.
POSE_STATES = ("x", "y", "theta")
#: The commands every built-in supervisor produces: speed [m/s] and turn rate [rad/s].
UNICYCLE_INPUTS = ("v", "omega")


@runtime_checkable
class Dynamics(Protocol):
    """A robot model (see the module docstring).

    Attributes
    ----------
    name : str
        The registered name.
    states : tuple of str
        State names, starting with :data:`POSE_STATES`; ``trajectory.csv``
        has one column per state.
    inputs : tuple of str
        Names of the commands the model takes (what a supervisor outputs).
    """

    name: ClassVar[str]
    states: ClassVar[tuple[str, ...]]
    inputs: ClassVar[tuple[str, ...]]

    def initial(self, pose: Array, u_ref: Array) -> Array:
        """Initial states ``(B, N, S)`` of robots at ``pose`` ``(B, N, 3)``.

        ``u_ref`` ``(B, 2)`` is the reference's (robot 0's) input: a model
        with velocity states starts the reference at it.
        """
        ...

    def clip(self, u: Array, v_max: Array, omega_max: Array) -> Array:
        """The commands ``u`` (B, N, U) the actuators can take (a new array; row 0 untouched).

        ``v_max`` and ``omega_max`` (B,) are the scenario's limits.
        """
        ...

    def velocity(self, x: Array, u: Array, dt: float) -> Array:
        """Body velocity ``(v, omega)`` (B, N, 2) held over the step from ``x`` under ``u``."""
        ...

    def step(self, x: Array, u: Array, dt: float) -> Array:
        """States after ``dt`` from ``x`` under commands ``u`` held over the step."""
        ...

    def as_dict(self) -> dict[str, Any]:
        """The model's parameters and their values (``[dynamics]`` of ``scenario.toml``)."""
        ...


def clip_velocity(u: Array, v_max: Array, omega_max: Array) -> Array:
    """``u`` (B, N, 2) with the followers' ``v`` and ``omega`` clipped to ``[-max, max]`` (a copy).

    Row 0, the reference, is given and left alone.
    """
    out = u.copy()
    out[:, 1:, 0] = np.clip(u[:, 1:, 0], -v_max[:, None], v_max[:, None])
    out[:, 1:, 1] = np.clip(u[:, 1:, 1], -omega_max[:, None], omega_max[:, None])
    return out


def moves_on_arcs(dyn: object) -> bool:
    """Whether robot model ``dyn`` moves its pose over a step exactly along the arc of its held velocity.

    That is ``step(x, u, dt)[..., :3] == kinematics.step(x[..., :3], velocity(x, u, dt), dt)``,
    declared by the model's class attribute ``arc_motion = True``; a model
    that does not declare it is not assumed to (its metrics are then at the
    steps only).
    """
    return getattr(dyn, "arc_motion", False) is True


_REGISTRY: dict[str, Callable[..., Dynamics]] = {}
T = TypeVar("T")


def register_dynamics(name: str) -> Callable[[type[T]], type[T]]:
    """Class decorator: make a robot model available under ``name``."""

    def deco(cls: type[T]) -> type[T]:
        if name in _REGISTRY:
            raise ValueError(f"dynamics model {name!r} is already registered")
        cls.name = name  # type: ignore[attr-defined]
        _REGISTRY[name] = cls  # type: ignore[assignment]
        return cls

    return deco


def dynamics_names() -> tuple[str, ...]:
    """Names of all registered robot models."""
    return tuple(_REGISTRY)


def get_dynamics_class(name: str) -> type:
    """The class registered as ``name``.

    Raises
    ------
    KeyError
        For an unknown name (the message lists the known ones).
    """
    try:
        return _REGISTRY[name]  # type: ignore[return-value]
    except (KeyError, TypeError):
        raise KeyError(f"unknown dynamics model {name!r}; known: {', '.join(sorted(_REGISTRY))}") from None


def get_dynamics(name: str, params: Mapping[str, Any] | None = None) -> Dynamics:
    """A new instance of the model registered as ``name``, built with ``params``.

    Raises
    ------
    KeyError
        For an unknown name (the message lists the known ones).
    TypeError, ValueError
        For parameters the model does not take or rejects.
    """
    cls = get_dynamics_class(name)
    dyn: Dynamics = cls(**dict(params or {}))
    return dyn
