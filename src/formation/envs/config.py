"""What an environment of :mod:`formation.envs` is made of: :class:`EnvConfig`, checked once into a :class:`Setup`.

Every environment (single learner, vector, PettingZoo) takes the same
keyword arguments, the fields of :class:`EnvConfig`; ``docs/envs.md`` explains
each. Nothing here imports Gymnasium.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation.kinematics import Array
from formation.plant import Plant
from formation.safety.params import DEFAULT_FILTER, FilterParams
from formation.safety.predict import check_model
from formation.safety.robust import resolve_region
from formation.scenario import Scenario, load_scenario
from formation.supervisor.base import Supervisor, is_supervisor_name, supervisor_problem, unknown_supervisor
from formation.sweep.spec import Draw

__all__ = ["DEFAULT_LIMITS", "EnvConfig", "RewardWeights", "Setup", "setup"]

#: The learner's command range ``(v, omega)`` [m/s, rad/s] when the scenario sets no actuator limits: twice the
#: paper reference's speed and 2 rad/s (the limits of the built-in scenario ``paper-limits``).
DEFAULT_LIMITS = (5.0, 2.0)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the three terms of the reward (``docs/envs.md``, "Rewards").

    The reward of a step is ``-(error * e dt + contact * c + effort * (v^2 + omega^2) dt)``:
    ``e`` the learner's formation error after the step [m], ``c`` 1 if it is
    then in contact with a robot (closer than ``2D``), ``(v, omega)`` the
    command it applied over the step.

    Attributes
    ----------
    error : float
        Per metre of formation error and second [1/(m s)].
    contact : float
        Per step in contact.
    effort : float
        Per ``(m/s)^2 + (rad/s)^2`` and second.
    """

    error: float = 1.0
    contact: float = 100.0
    effort: float = 0.01

    def __post_init__(self) -> None:
        for key in ("error", "contact", "effort"):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, numbers.Real) or not (math.isfinite(x) and float(x) >= 0):
                raise ValueError(f"formation.envs: reward.{key}: expected a finite number >= 0, got {x!r}")


@dataclass(frozen=True)
class EnvConfig:
    """The options of every environment of :mod:`formation.envs` (their keyword arguments).

    Attributes
    ----------
    scenario : Scenario or str
        The robots, gains, reference and time grid (a built-in name or a
        file, :func:`formation.load_scenario`). Default ``paper``.
    supervisor : str or Supervisor
        What drives the robots that do not learn, and gives every learner's
        ``supervisor_action`` in ``info``: any registered name
        (``proposed+filter`` too), built with the scenario's parameter
        tables, or an instance.
    learner : str, optional
        The follower that learns (single-learner environments): a follower's
        name; default the last (lowest-priority) follower.
    starts : "scenario", "random" or Draw
        The scenario's own starts at every reset, or starts drawn as a sweep
        draws them (:class:`formation.Draw`; ``"random"`` is ``Draw()``).
    duration, dt : float, optional
        Override the scenario's ``[sim]`` values: an episode is truncated after
        ``duration / dt`` steps.
    limits : (float, float), optional
        The learner's command range ``(v_max, omega_max)``: actions are clipped
        to ``[-v_max, v_max] x [-omega_max, omega_max]``. Default: the
        scenario's actuator limits where finite, else :data:`DEFAULT_LIMITS`.
        The robots' own limits (the scenario's) still apply to every command.
    normalize : bool
        Actions in ``[-1, 1]^2``, scaled by ``limits`` (default); ``False``:
        actions are ``(v, omega)`` in m/s and rad/s (then ``limits`` may be infinite).
    radius : float, optional
        Neighbours farther than this are not observed (default: the
        scenario's ``comm_range``, infinite unless set).
    neighbours : int, optional
        Neighbour slots of an observation (default: every other robot).
    reward : RewardWeights
    terminate_on_contact : bool
        End the episode (``terminated``) when a learner is in contact.
    shield : bool or FilterParams
        Pass each learner's command through the priority safety filter
        (:func:`formation.safety.filter_inputs`), with these parameters
        (``True``: :data:`formation.safety.DEFAULT_FILTER`).
    backend : {"numpy", "auto"}
        The environments step the numpy engine; ``numba`` is refused.
    """

    scenario: Scenario | str = "paper"
    supervisor: str | Supervisor = "proposed"
    learner: str | None = None
    starts: str | Draw = "scenario"
    duration: float | None = None
    dt: float | None = None
    limits: tuple[float, float] | None = None
    normalize: bool = True
    radius: float | None = None
    neighbours: int | None = None
    reward: RewardWeights = RewardWeights()
    terminate_on_contact: bool = False
    shield: bool | FilterParams = False
    backend: str = "numpy"


@dataclass(frozen=True, eq=False)
class Setup:
    """An :class:`EnvConfig` checked and resolved: what the environments compute with.

    Attributes
    ----------
    config : EnvConfig
    scenario : Scenario
        With ``duration`` and ``dt`` applied.
    plant : Plant
        The scenario as a batch of one.
    supervisor : Supervisor
    learners : tuple of int
        Robot indices of the learners (followers, priority order).
    draw : Draw or None
        How starts are drawn (``None``: the scenario's own).
    scale : (2,) array
        The learner's command range ``(v_max, omega_max)``.
    radius : float
    slots : int
        Neighbour slots of an observation.
    shield : FilterParams or None
    """

    config: EnvConfig
    scenario: Scenario
    plant: Plant
    supervisor: Supervisor
    learners: tuple[int, ...]
    draw: Draw | None
    scale: Array
    radius: float
    slots: int
    shield: FilterParams | None

    @property
    def names(self) -> tuple[str, ...]:
        """The learners' names."""
        return tuple(self.plant.names[i] for i in self.learners)

    @property
    def bounds(self) -> tuple[Array, Array]:
        """``(low, high)`` of one learner's action: ``[-1, 1]^2``, or ``[-limits, limits]`` without ``normalize``."""
        high = np.ones(2) if self.config.normalize else self.scale.copy()
        return -high, high

    def command(self, action: Any) -> Array:
        """The command ``(v, omega)`` of actions (..., 2): clipped to the action space, then scaled.

        Raises
        ------
        ValueError
            For actions that are not finite numbers, or not of shape (..., 2).
        """
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise _fail("action", "numbers (v, omega)", action) from None
        if a.shape[-1:] != (2,) or not np.isfinite(a).all():
            raise _fail("action", "finite numbers (v, omega), shape (..., 2)", action)
        low, high = self.bounds
        a = np.clip(a, low, high)
        return a * self.scale if self.config.normalize else a

    def action(self, command: Array) -> Array:
        """Commands ``(v, omega)`` (..., 2) in action units (not clipped: a command beyond ``limits`` lies outside)."""
        return command / self.scale if self.config.normalize else command.copy()


def _fail(key: str, expected: str, got: Any) -> ValueError:
    return ValueError(f"formation.envs: {key}: expected {expected}, got {got!r}")


def setup(config: EnvConfig, *, every_follower: bool = False) -> Setup:
    """Check ``config`` and resolve it (``every_follower``: all followers learn, as in the PettingZoo environment).

    Raises
    ------
    ValueError
        One line naming the option and what was expected
        (:class:`formation.ScenarioError` for a scenario that cannot be read,
        :class:`formation.sim.BackendError` for ``backend="numba"``).
    """
    from formation.sim import BackendError

    if config.backend not in ("numpy", "auto"):
        if config.backend == "numba":
            raise BackendError("formation.envs: backend 'numba': the environments step one decision at a time on "
                               "the numpy engine; use backend 'numpy'")
        raise _fail("backend", "'numpy' or 'auto'", config.backend)
    sc = config.scenario if isinstance(config.scenario, Scenario) else load_scenario(config.scenario)
    sc = sc.with_options(dt=config.dt, duration=config.duration)
    plant = sc.to_plant()
    if plant.uncertainty is not None:
        raise ValueError("formation.envs: scenario: the environments do not run [noise], [disturbance] or [comm] yet "
                         "(formation.simulate does); expected a scenario without them")
    sup = _supervisor(config.supervisor, sc, plant)
    followers = tuple(f.name for f in sc.followers)
    if every_follower:
        learners = tuple(range(1, plant.N))
    else:
        name = followers[-1] if config.learner is None else config.learner
        if name not in followers:
            raise _fail("learner", f"a follower's name ({', '.join(followers)})", name)
        learners = (1 + followers.index(name),)
    shield = _shield(config)
    if shield is not None:
        try:
            check_model(plant.dynamics)
            shield = resolve_region(shield, plant)  # region = "auto": the plant's bound
        except ValueError as err:
            raise ValueError(f"formation.envs: shield: {err}") from None
    return Setup(
        config=config, scenario=sc, plant=plant, supervisor=sup, learners=learners, draw=_draw(config.starts),
        scale=_scale(config, sc), radius=_radius(config, sc), slots=_slots(config, plant.N), shield=shield,
    )


def _supervisor(name: Any, sc: Scenario, plant: Plant) -> Supervisor:
    """The supervisor ``name`` with the scenario's parameter tables, or an instance as given."""
    if not isinstance(name, str):
        if not all(hasattr(name, a) for a in ("modes", "init", "step")):
            raise _fail("supervisor", "a registered name or a supervisor (modes, init, step)", name)
        return name
    if not is_supervisor_name(name):
        raise ValueError(f"formation.envs: supervisor: {unknown_supervisor(name)}")
    problem = supervisor_problem(name, dict(sc.supervisor_params), plant)
    if problem is not None:
        raise ValueError(f"formation.envs: supervisor {name!r}: {problem[1]}")
    return sc.make_supervisor(name)


def _draw(starts: Any) -> Draw | None:
    if isinstance(starts, Draw):
        if starts.levels:
            raise _fail("starts", "a formation.Draw without levels (levels are a sweep's: an environment takes its "
                        "noise and control from the scenario)", starts.levels)
        return starts
    if starts == "scenario":
        return None
    if starts == "random":
        return Draw()
    raise _fail("starts", "'scenario', 'random' or a formation.Draw", starts)


def _scale(config: EnvConfig, sc: Scenario) -> Array:
    limits: tuple[float, ...]
    if config.limits is None:
        own = (sc.robot.v_max, sc.robot.omega_max)
        limits = own if all(math.isfinite(x) for x in own) else DEFAULT_LIMITS
    else:
        try:
            limits = tuple(float(x) for x in config.limits)
        except (TypeError, ValueError):
            raise _fail("limits", "(v_max, omega_max)", config.limits) from None
        if len(limits) != 2 or not all(x > 0 for x in limits):
            raise _fail("limits", "(v_max, omega_max), both > 0", config.limits)
    if config.normalize and not all(math.isfinite(x) for x in limits):
        raise _fail("limits", "finite limits with normalize=True (or normalize=False)", config.limits)
    return np.array(limits, dtype=float)


def _radius(config: EnvConfig, sc: Scenario) -> float:
    r = sc.robot.comm_range if config.radius is None else config.radius
    if isinstance(r, bool) or not isinstance(r, numbers.Real) or not r > 0:
        raise _fail("radius", "a number > 0 (inf: every robot)", r)
    return float(r)


def _slots(config: EnvConfig, N: int) -> int:
    k = N - 1 if config.neighbours is None else config.neighbours
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or k < 0:
        raise _fail("neighbours", "an integer >= 0", k)
    return int(k)


def _shield(config: EnvConfig) -> FilterParams | None:
    s = config.shield
    if isinstance(s, FilterParams):
        return s
    if s is True:
        return DEFAULT_FILTER
    if s is False or s is None:
        return None
    raise _fail("shield", "True, False or a formation.safety.FilterParams", s)
