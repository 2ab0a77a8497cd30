"""Real robots are not exact: measurement noise on what the robots see, disturbances on what they do.

Three tables of a scenario file, all off by default:

* ``[noise]``: every robot's pose as the supervisors and the safety filters see it is its true pose plus
  Gaussian noise, ``position`` [m] on each of x and y and ``heading`` [rad] on theta, drawn afresh at every
  step (``clip > 0``: each draw clipped at ``clip`` standard deviations, a bounded noise); the simulator
  keeps the true state, and every metric uses it. ``velocity`` [m/s, rad/s] adds noise to every robot's velocity
  ``(v, omega)`` as the others hear it (from a stream of its own).
* ``[disturbance]``: every follower's applied input is ``(gain + slip z) * u + w`` for its command
  ``u = (v, omega)``, ``gain`` a constant mismatch (a wheel radius 5 % small: ``gain = [0.95, 0.95]``; an axle 5 %
  long: ``gain = [1, 1 / 1.05]``), ``z`` standard normal drawn at every step on a stream of its own (wheel slip,
  standard deviations ``slip``) and ``w`` Gaussian with standard deviations ``additive`` drawn at every step (both
  clipped as above with the table's own ``clip``). The
  reference drives its input exactly (its path is known in advance: obstacles' checks, formation changes).
* ``[comm]``: every robot broadcasts its pose (as measured, with the noise above) and its velocity at every
  step, and the supervisors and filters act on what they hear: ``delay`` s old (the nearest whole steps; until
  the first broadcast is that old, the first: the starting poses, known to all), and with probability ``drop`` a
  robot's broadcast of a step is lost, each robot each step independently: its last pose heard stands. One
  shared channel: every robot hears the same (its own pose included: the delay is the loop's, from the
  measurement to the command). The reference's input is known to all (its path is planned in advance).
  ``summary.json`` and the sweep rows count the broadcasts lost (``messages_dropped``).

Randomness comes only from one :class:`numpy.random.Generator` per scenario,
``default_rng(SeedSequence([seed, STREAM]))``: ``[noise] seed`` for one run, each trial's own seed in a sweep
(so the noise does not depend on chunking or the executor, and a replayed trial has the same). At every step
a scenario draws its pose noise (N, 3), then its losses (N, uniform, after the delay), then its input noise
(N - 1, 2), in that order, each only when its standard deviations (or ``drop``) are not all zero.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, ClassVar, TypeAlias

import numpy as np
from pydantic import BeforeValidator, Field

from formation.kinematics import Array, IntArray
from formation.schema import Flag, NonNegative, NonNegativeOrInf, Params, integer, number, param, vector

__all__ = ["SLIP_STREAM", "STREAM", "VELOCITY_STREAM", "CommParams", "DisturbanceParams", "NoiseParams", "Streams",
           "Uncertainty", "comm_lag"]

#: The stream of a scenario's seed that its noise is drawn from (other uses of the seed draw other streams).
STREAM = 0x6E6F697365  # "noise"
#: The stream of the noise on the velocities heard (its own, so that adding it changes no other draw).
VELOCITY_STREAM = 0x76656C  # "vel"
#: The stream of the wheel slip (its own, as the velocities').
SLIP_STREAM = 0x736C6970  # "slip"

#: A seed: a non-negative 64-bit integer.
Seed: TypeAlias = Annotated[int, Field(ge=0, le=2**63 - 1), BeforeValidator(integer)]
#: ``(v, omega)`` standard deviations [m/s, rad/s].
InputSigma: TypeAlias = Annotated[tuple[NonNegative, NonNegative], vector(2, "standard deviations [v, omega]")]
#: A probability in [0, 1).
Probability: TypeAlias = Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False), BeforeValidator(number)]
#: ``(v, omega)`` gains.
InputGain: TypeAlias = Annotated[tuple[NonNegative, NonNegative], vector(2, "gains [v, omega]")]


class NoiseParams(Params):
    """Measurement noise on the poses the supervisors and filters see (module docstring)."""

    table: ClassVar[str] = "noise"

    position: NonNegative = param(0.0, "m", "Standard deviation of the noise on each of x and y of every pose seen.")
    heading: NonNegative = param(0.0, "rad", "Standard deviation of the noise on the heading of every pose seen.")
    velocity: InputSigma = param(
        (0.0, 0.0), "m/s, rad/s", "Standard deviations [v, omega] of the noise on every robot's velocity as it is "
        "broadcast and heard, its own included (drawn afresh at every step on a stream of its own, clipped as the "
        "poses' noise)."
    )
    clip: NonNegative = param(
        0.0, "", "Clip every draw at this many standard deviations (0: none, Gaussian): bounded noise, which the "
        "safety filter's region can cover (docs/safety.md, \"Under noise and delay\")."
    )
    seed: Seed = param(0, "", "The seed of one run's noise and disturbances, 0 to 2^63 - 1 (a sweep gives each "
                       "trial its own: the trial's seed; formation run --seed sets it).")

    @property
    def on(self) -> bool:
        """Whether any pose or velocity is noisy."""
        return self.position > 0.0 or self.heading > 0.0 or any(v > 0.0 for v in self.velocity)


class DisturbanceParams(Params):
    """Disturbances on the followers' applied inputs (module docstring)."""

    table: ClassVar[str] = "disturbance"

    additive: InputSigma = param(
        (0.0, 0.0), "m/s, rad/s", "Standard deviations [v, omega] of the Gaussian noise added to every follower's "
        "input at every step."
    )
    gain: InputGain = param(
        (1.0, 1.0), "", "Constant gains [v, omega] on every follower's input (actuator mismatch: 0.95 is 5 % short)."
    )
    slip: InputSigma = param(
        (0.0, 0.0), "", "Standard deviations [v, omega] of a gain drawn afresh at every step around gain (wheel "
        "slip: every follower's input is (gain + slip z) u + w, z standard normal on a stream of its own, clipped "
        "with clip)."
    )
    clip: NonNegative = param(
        0.0, "", "Clip every draw of additive and slip at this many standard deviations (0: none, Gaussian): a "
        "bounded disturbance."
    )

    @property
    def on(self) -> bool:
        """Whether any input is disturbed."""
        return any(s > 0.0 for s in (*self.additive, *self.slip)) or self.gain != (1.0, 1.0)


class CommParams(Params):
    """What the robots hear of each other: delayed and lost broadcasts (module docstring)."""

    table: ClassVar[str] = "comm"

    delay: NonNegative = param(
        0.0, "s", "Age of every pose and velocity the supervisors and filters act on (rounded to whole steps; "
        "until the first broadcast is that old, the first: the starting poses)."
    )
    drop: Probability = param(
        0.0, "", "Probability in [0, 1) that a robot's broadcast of a step is lost (each robot, each step, "
        "independently; its last pose heard stands)."
    )

    ranged: Flag = param(
        False, "", "Followers hear each other only within [robot] comm_range of each other (the reference is heard "
        "by all); every follower then acts on its own view of the group (docs/scenarios.md, \"Hearing within "
        "a range\")."
    )
    hold: NonNegativeOrInf = param(
        1.0, "s", "With ranged: how long after another follower left its range a follower keeps the last broadcast "
        "it heard of it (rounded to whole steps); after that it assumes the other at its place in the formation "
        "until it is in range again (inf: the last broadcast forever)."
    )

    predict: Flag = param(
        False, "", "Roll every pose heard forward over the delay before acting on it: one's own through one's own "
        "commands, another's with its velocity heard held (a Smith predictor; every follower then acts on its own "
        "view: docs/scenarios.md, \"Hearing within a range\")."
    )

    @property
    def on(self) -> bool:
        """Whether anything heard differs from what was sent."""
        return self.delay > 0.0 or self.drop > 0.0 or self.ranged or self.predict

    @property
    def own_views(self) -> bool:
        """Whether every follower acts on its own view (:mod:`formation.hearing`): ``ranged`` or ``predict``."""
        return self.ranged or self.predict


@dataclass(frozen=True)
class Uncertainty:
    """A scenario's noise, disturbances and communication (shared by a batch); build with :meth:`of` (``None``
    when all are off)."""

    noise: NoiseParams
    disturbance: DisturbanceParams
    comm: CommParams = field(default_factory=CommParams)

    @staticmethod
    def of(noise: NoiseParams, disturbance: DisturbanceParams, comm: CommParams | None = None) -> Uncertainty | None:
        """The tables, or ``None`` when none does anything (every output is then as without them); the
        seed is each scenario's own (:attr:`formation.plant.Plant.seeds`), left out here."""
        comm = CommParams() if comm is None else comm
        on = noise.on or disturbance.on or comm.on
        return Uncertainty(noise.replace(seed=0), disturbance, comm) if on else None


def comm_lag(delay: float, dt: float) -> int:
    """``[comm] delay`` in whole steps: the nearest (a half rounds up)."""
    return math.floor(delay / dt + 0.5)


def _clipped(z: Array, clip: float) -> Array:
    """Standard normal draws ``z`` clipped to ``[-clip, clip]`` (as drawn for ``clip = 0``)."""
    return np.clip(z, -clip, clip) if clip > 0.0 else z


class Streams:
    """One generator per scenario of a batch, drawing its noise step by step (module docstring)."""

    def __init__(self, uncertainty: Uncertainty, seeds: Sequence[int] | Array) -> None:
        self.u = uncertainty
        self.rngs = [np.random.default_rng(np.random.SeedSequence([int(s), STREAM])) for s in seeds]
        self.vel_sigma = np.asarray(uncertainty.noise.velocity, dtype=float)
        self.vel_rngs = ([np.random.default_rng(np.random.SeedSequence([int(s), VELOCITY_STREAM])) for s in seeds]
                         if self.vel_sigma.any() else [])
        self.slip = np.asarray(uncertainty.disturbance.slip, dtype=float)
        self.slip_rngs = ([np.random.default_rng(np.random.SeedSequence([int(s), SLIP_STREAM])) for s in seeds]
                          if self.slip.any() else [])
        n = uncertainty.noise
        self.pose_sigma = np.array([n.position, n.position, n.heading])
        self.input_sigma = np.asarray(uncertainty.disturbance.additive, dtype=float)
        self.gain = np.asarray(uncertainty.disturbance.gain, dtype=float)
        self.sent: deque[tuple[Array, Array]] = deque()
        self.dropped: IntArray = np.zeros((0, 0), dtype=np.int64)
        self.heard: tuple[Array, Array] = (np.zeros(0), np.zeros(0))

    def measure(self, pose: Array) -> Array:
        """The poses seen: ``pose`` (B, N, 3) plus this step's noise (the same array when there is none)."""
        if not self.pose_sigma.any():
            return pose
        N = pose.shape[1]
        noise = _clipped(np.stack([g.standard_normal((N, 3)) for g in self.rngs]), self.u.noise.clip)
        return pose + noise * self.pose_sigma

    def measure_velocity(self, vel: Array) -> Array:
        """The velocities heard: ``vel`` (B, N, 2) plus this step's noise from their own stream (the same array
        when there is none)."""
        if not self.vel_rngs:
            return vel
        N = vel.shape[1]
        noise = _clipped(np.stack([g.standard_normal((N, 2)) for g in self.vel_rngs]), self.u.noise.clip)
        return vel + noise * self.vel_sigma

    def hear(self, k: int, pose: Array, vel: Array, lag: int) -> tuple[Array, Array]:
        """What the supervisors act on at step ``k``: the broadcasts ``(pose, vel)`` (B, N, 3), (B, N, 2) of this
        step (measured) sent on, the one of ``lag`` steps ago received (until then the first, step 0's), each
        robot's lost with probability ``drop`` from step ``lag + 1`` on (its last one heard kept);
        :attr:`dropped` (B, N) counts the losses."""
        if not self.u.comm.on:
            self.receive(k, pose, vel, lag)
            return pose, vel
        (got_pose, got_vel), lost = self.receive(k, pose, vel, lag)
        if lost is not None:
            got_pose = np.where(lost[..., None], self.heard[0], got_pose)
            got_vel = np.where(lost[..., None], self.heard[1], got_vel)
        self.heard = (got_pose, got_vel)
        return got_pose, got_vel

    def receive(self, k: int, pose: Array, vel: Array, lag: int) -> tuple[tuple[Array, Array], np.ndarray | None]:
        """The broadcast arriving at step ``k`` (the one of ``lag`` steps ago; until then step 0's) and the robots
        (B, N) whose broadcast of it is lost (``None``: no losses drawn), as :meth:`hear` uses them."""
        c = self.u.comm
        if k == 0:
            self.sent = deque(maxlen=lag + 1)
            self.dropped = np.zeros(pose.shape[:2], dtype=np.int64)
            self.heard = (pose, vel)
        if not c.on:
            return (pose, vel), None
        self.sent.append((pose, vel))
        if not (c.drop > 0.0 and k > lag):  # until then the first broadcast, known to all, is what arrives
            return self.sent[0], None
        lost = np.stack([g.random(pose.shape[1]) for g in self.rngs]) < c.drop
        self.dropped += lost
        return self.sent[0], lost

    def disturb(self, u: Array) -> Array:
        """The inputs applied: every follower's ``(gain + slip z) * u + w`` (row 0, the reference's, as it is)."""
        if not self.u.disturbance.on:
            return u
        out = np.array(u, dtype=float, copy=True)
        if self.slip_rngs:  # (gain + slip z) u
            F = u.shape[1] - 1
            z = _clipped(np.stack([g.standard_normal((F, 2)) for g in self.slip_rngs]), self.u.disturbance.clip)
            out[:, 1:] *= self.gain + z * self.slip
        else:
            out[:, 1:] *= self.gain
        if self.input_sigma.any():
            F = u.shape[1] - 1
            w = _clipped(np.stack([g.standard_normal((F, 2)) for g in self.rngs]), self.u.disturbance.clip)
            out[:, 1:] += w * self.input_sigma
        return out
