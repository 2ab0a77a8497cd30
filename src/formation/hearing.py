"""Hearing within a range: every follower acts on its own view of the group (``[comm] ranged = true``).

With ``[comm] ranged`` a follower hears another follower's broadcast of a step only when the two are within
``[robot] comm_range`` of each other when it is sent (their true positions); the reference's broadcasts reach every
follower (the group's leader, whose path is planned in advance). Each follower keeps the last broadcast it heard of
every other (a pose and a velocity, ``[comm] delay`` old when it arrives, lost with ``[comm] drop`` as without a
range); a follower out of range for longer than ``[comm] hold`` (counted from the last step the two were in range:
losses within range keep the last pose, as without a range) is assumed at its place in the formation (its VRR
as the listener sees the reference, with the reference's heading and velocity) until it is in range again.

Every follower then runs the whole supervisor on its own view, keeping its own copy of the supervisor's state,
and applies its own command: what it predicts of the others is its own computation. A batch of ``B`` scenarios
runs the supervisor on ``B * (N - 1)`` views (row ``b * (N - 1) + i - 1``: follower ``i``'s view of scenario
``b``), so ranged hearing costs ``N - 1`` times the supervisor's time. When every follower hears every other,
every view is the same and so is every command: the run is the one without the range, to the last bit.

With ``[comm] predict`` (with or without a range) every view is rolled forward over the delay before the
supervisor acts on it, a Smith predictor: a follower rolls its own pose through its own commands of the last
``delay`` steps (which it knows) and every other robot's with the velocity it heard of it held (:func:`predicted`);
a broadcast held longer than the delay (lost, or out of range) is rolled over the delay only.

The simulator's figures, events and modes are every robot's own row of its own copy (:func:`own_state`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, TypeVar

import numpy as np

from formation.collision import pairwise_distances
from formation.kinematics import Array, step, vrr_point
from formation.plant import Plant
from formation.supervisor.base import ModeState, Supervisor, take_state
from formation.supervisor.geometry import Geometry

__all__ = ["Hearing", "OwnViews", "hold_steps", "own_rows", "own_state", "own_views", "predicted"]

St = TypeVar("St", bound=ModeState)


def hold_steps(hold: float, dt: float) -> float:
    """``[comm] hold`` in whole steps (the nearest, a half up; ``inf`` stays ``inf``)."""
    return hold if math.isinf(hold) else float(math.floor(hold / dt + 0.5))


def own_rows(x: Array, B: int, L: int) -> Array:
    """Every robot's own row of the ``L = N - 1`` followers' copies ``x`` (B * L, N, ...): ``(B, N, ...)``,
    follower ``i``'s from its own copy, the reference's from the first follower's."""
    y = x.reshape(B, L, *x.shape[1:])
    out = np.empty((B, *x.shape[1:]), dtype=x.dtype)
    out[:, 0] = y[:, 0, 0]
    out[:, 1:] = y[:, np.arange(L), np.arange(1, L + 1)]
    return out


def own_state(state: St, B: int, L: int) -> St:
    """The state of the group from the followers' copies (B * L scenarios): every per-robot field (an array with
    the robot axis second) its robots' own rows (:func:`own_rows`), a per-scenario field (B * L,) the first
    follower's; a field that is itself a state (a filter's ``inner``) the same way."""
    out: dict[str, Any] = {}
    for f in fields(state):
        x = getattr(state, f.name)
        if isinstance(x, ModeState):
            out[f.name] = own_state(x, B, L)
        elif x.ndim == 1:
            out[f.name] = x.reshape(B, L)[:, 0]
        elif x.shape[1] != L + 1:
            raise ValueError(f"[comm] ranged: {type(state).__name__}.{f.name}: expected a field per robot (B, N, ...) "
                             f"or per scenario (B,), got shape (B, {', '.join(map(str, x.shape[1:]))}) with N = "
                             f"{L + 1}")
        else:
            out[f.name] = own_rows(x, B, L)
    return type(state)(**out)


class Hearing:
    """Each follower's view of every robot (module docstring), one step at a time.

    Parameters
    ----------
    comm_range : (B,) each scenario's ``[robot] comm_range`` [m]
    lag : the delay in whole steps
    hold : ``[comm] hold`` in whole steps (:func:`hold_steps`)
    """

    def __init__(self, comm_range: Array, lag: int, hold: float) -> None:
        self.R = np.asarray(comm_range, dtype=float)[:, None, None]
        self.lag, self.hold = lag, hold
        self.masks: deque[np.ndarray] = deque(maxlen=lag + 1)

    def _in_range(self, true_pose: Array) -> np.ndarray:
        """Who hears whom of this step's broadcasts (B, N, N): ``[b, i, j]`` listener ``i``, sender ``j``."""
        ok = pairwise_distances(true_pose[..., :2]) <= self.R
        ok[:, :, 0] = True  # the reference reaches everyone
        ok[:, 0, :] = True  # and hears everyone (it acts on no one's pose)
        idx = np.arange(ok.shape[1])
        ok[:, idx, idx] = True
        return ok

    def views(self, k: int, true_pose: Array, got: tuple[Array, Array], lost: np.ndarray | None, offset: Array
              ) -> tuple[Array, Array]:
        """Every robot's view at step ``k``: poses (B, N, N, 3) and velocities (B, N, N, 2), ``[b, i, j]`` robot
        ``j`` as robot ``i`` knows it.

        ``got`` is the broadcast arriving now (:meth:`formation.uncertainty.Streams.receive`), ``lost`` (B, N) the
        senders whose broadcast is lost (``None``: none), ``offset`` (B, N, 2) every follower's place.
        :attr:`unheard` (B, N) counts, for each listener, the followers' broadcasts out of its range.
        """
        pose, vel = got
        B, N = pose.shape[:2]
        if k == 0:
            self.q = np.broadcast_to(pose[:, None], (B, N, N, 3)).copy()
            self.v = np.broadcast_to(vel[:, None], (B, N, N, 2)).copy()
            self.age = np.zeros((B, N, N), dtype=np.int64)
            self.unheard = np.zeros((B, N), dtype=np.int64)
        self.masks.append(self._in_range(true_pose))
        if k > self.lag:  # until then the first broadcast, known to all, is what arrives
            ok = self.masks[0]
            self.unheard += (~ok).sum(axis=2)
        else:
            ok = np.ones((B, N, N), dtype=bool)
        heard = ok if lost is None else ok & ~lost[:, None, :]
        self.q = np.where(heard[..., None], pose[:, None], self.q)
        self.v = np.where(heard[..., None], vel[:, None], self.v)
        self.age = np.where(ok, 0, self.age + 1)  # steps since the two were last in range (losses do not age)
        stale = self.age > self.hold
        idx = np.arange(N)
        stale[:, idx, idx] = False  # one's own pose is never assumed (its loss keeps the last one)
        if not stale.any():
            return self.q, self.v
        ref, ref_v = self.q[:, :, 0:1], self.v[:, :, 0:1]  # (B, N, 1, ...): the reference as each one knows it
        place = np.empty_like(self.q)
        place[..., :2] = vrr_point(ref, offset[:, None])
        place[..., 2] = ref[..., 2]
        return (np.where(stale[..., None], place, self.q),
                np.where(stale[..., None], np.broadcast_to(ref_v, self.v.shape), self.v))


def predicted(q: Array, v: Array, own: Sequence[Array], dt: float) -> Array:
    """Every view rolled forward over the commands ``own`` (a list of (B, N, 2), oldest first, one a step of ``dt``):
    ``[b, i, j]`` with ``j``'s velocity heard ``v[b, i, j]`` held over as many steps (the unicycle's arc, exact for
    a held input), ``[b, i, i]`` through ``i``'s own commands step by step (``[comm] predict``)."""
    if not own:
        return q
    out = step(q, v, len(own) * dt)
    idx = np.arange(q.shape[1])
    mine = q[:, idx, idx]
    for u in own:
        mine = step(mine, u, dt)
    out[:, idx, idx] = mine
    return out


@dataclass
class OwnViews:
    """Every follower on its own view (``[comm] ranged`` or ``predict``): the views, the followers' copies of the
    plant and of the supervisor's state (B * (N - 1) scenarios), and with ``predict`` the commands of the last
    delay steps; build with :func:`own_views`."""

    hearing: Hearing
    plant: Plant
    state: ModeState
    B: int
    L: int
    ranged: bool
    own: deque[Array] | None

    def geometry(self, k: int, seen: Array, heard: Array) -> Geometry:
        """The followers' geometries of their own views (B, N, N, ...) of step ``k``."""
        p, B, L, N = self.plant, self.B, self.L, self.L + 1
        return Geometry.of(seen[:, 1:].reshape(B * L, N, 3), heard[:, 1:].reshape(B * L, N, 2), p,
                           p.reference_input(k), p.offset_at(k))

    def step(self, sup: Supervisor, t: float, g: Geometry) -> tuple[Array, ModeState]:
        """Every follower's supervisor on its own view: the robots' own commands and the group's state."""
        u, self.state = sup.step(t, g, self.state, self.plant)
        return own_rows(u, self.B, self.L), own_state(self.state, self.B, self.L)


def own_views(plant: Plant, state: ModeState, lag: int) -> OwnViews | None:
    """The followers' own views of a plant whose ``[comm]`` asks for them (``None`` otherwise); ``state`` the
    supervisor's initial state, ``lag`` the delay in whole steps."""
    u = plant.uncertainty
    if u is None or not u.comm.own_views:
        return None
    B, L, c = plant.B, plant.N - 1, u.comm
    reach = plant.comm_range if c.ranged else np.full(B, np.inf)
    hearing = Hearing(reach, lag, hold_steps(c.hold, plant.dt))
    own: deque[Array] | None = deque(maxlen=lag) if c.predict and lag > 0 else None
    copies = take_state(state, np.repeat(np.arange(B), L))  # copy b * L + i - 1: follower i's of scenario b
    return OwnViews(hearing, plant.repeat(L), copies, B, L, c.ranged, own)
