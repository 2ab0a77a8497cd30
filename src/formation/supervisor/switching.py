"""What the two l-l switching supervisors (``proposed``, ``baseline``) share.

Their state (:class:`LLState`), the leaders of an l-l law from leader codes,
the commands of a batch (VR tracking or l-l control by mode) and the
adjustment that keeps two target circles crossing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.control.ll import ll_control
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.supervisor.base import NO_LEADER, OBSTACLE_LEADER, PX_LEADER, VRR_LEADER, ModeState
from formation.supervisor.geometry import Geometry, gather

__all__ = ["LLState", "commands", "feasible_lengths", "leader_points"]


@dataclass(frozen=True, eq=False)
class LLState(ModeState):
    """State of a supervisor that switches followers to l-l control; arrays of shape (B, N).

    Attributes
    ----------
    mode : int array
        Mode code per robot (into the supervisor's ``modes``).
    leader1, leader2 : int array
        Leaders of the l-l law (robot index or ``VRR_LEADER`` / ``PX_LEADER``).
    other : int array
        The robot a case is about: the higher-priority follower (cases 2-4,
        baseline) or the reference (``0``, case 1); ``-1`` under VR tracking.
    side : float array
        Case 3: ``+1`` to revolve counter-clockwise, ``-1`` clockwise.
    t_switch : float array
        Time of the robot's last switch (``-inf`` before the first).
    l1d, l2d : float array
        Target lengths of the l-l law in force (``nan`` under VR tracking).
    """

    leader1: IntArray
    leader2: IntArray
    other: IntArray
    side: Array
    t_switch: Array
    l1d: Array
    l2d: Array

    @classmethod
    def initial(cls, plant: Plant) -> LLState:
        """All followers under VR tracking, the reference under ``REF``."""
        B, N = plant.B, plant.N
        return cls(
            mode=cls.initial_modes(plant),
            leader1=np.full((B, N), NO_LEADER, dtype=np.int64),
            leader2=np.full((B, N), NO_LEADER, dtype=np.int64),
            other=np.full((B, N), -1, dtype=np.int64),
            side=np.zeros((B, N)),
            t_switch=np.full((B, N), -np.inf),
            l1d=np.full((B, N), np.nan),
            l2d=np.full((B, N), np.nan),
        )

    def details(self, b: IntArray, i: IntArray) -> tuple[IntArray, IntArray, Array, Array, IntArray]:
        """Leaders, target lengths and the other robot of robots ``(b, i)``."""
        return self.leader1[b, i], self.leader2[b, i], self.l1d[b, i], self.l2d[b, i], self.other[b, i]


def feasible_lengths(s: Array, l1: Array, l2: Array, margin: float) -> Array:
    """Second target length adjusted so both target circles cross at two points.

    Circles of radii ``l1`` and ``l2`` around points ``s`` apart cross at two
    points iff ``|s - l1| < l2 < s + l1``. ``l2`` is moved into
    ``[|s - l1| + margin, s + l1 - margin]`` (``l1``, the safety length, is
    kept). Where the leaders coincide (``s`` tiny) ``l2`` is left alone.
    """
    lo = np.abs(s - l1) + margin
    hi = np.maximum(s + l1 - margin, lo)
    return np.where(s > margin, np.clip(l2, lo, hi), l2)


def commands(
    g: Geometry,
    state: LLState,
    plant: Plant,
    ll_rows: BoolArray,
    p1: Array,
    v1: Array,
    p2: Array,
    v2: Array,
) -> Array:
    """Commands of all robots: the reference's input, VR tracking, or l-l control where ``ll_rows``.

    ``p1``, ``v1``, ``p2``, ``v2`` (B, N, 2) are the leader points and
    velocities of robots under l-l control (ignored elsewhere).
    """
    u = g.u_vr.copy()
    if not ll_rows.any():
        return u
    # l-l control only where it runs (the reference is never in an l-l mode).
    b, i = np.nonzero(ll_rows)
    u[b, i] = ll_control(
        g.q[b, i],
        plant.D[b],
        p1[b, i],
        v1[b, i],
        p2[b, i],
        v2[b, i],
        np.nan_to_num(state.l1d[b, i]),
        np.nan_to_num(state.l2d[b, i]),
        plant.k_ll[b],
        plant.ll,
        e=g.e[b, i],
        en=g.en[b, i],
    )
    return u


def leader_points(
    g: Geometry, state: LLState, px: Array, px_vel: Array, obstacle: tuple[Array, Array] | None = None
) -> tuple[Array, Array, Array, Array]:
    """Positions and velocities of each robot's two leaders from the leader codes.

    ``obstacle``: the position and velocity (B, N, 2) of each robot's ``OBSTACLE_LEADER`` (its nearest
    obstacle's closest point), where some robot has that leader.
    """

    def resolve(code: IntArray) -> tuple[Array, Array]:
        p = gather(g.p, code)
        v = gather(g.vel, code)
        is_vrr = (code == VRR_LEADER)[..., None]
        is_px = (code == PX_LEADER)[..., None]
        p = np.where(is_vrr, g.vrr, np.where(is_px, px, p))
        v = np.where(is_vrr, g.vrr_vel, np.where(is_px, px_vel, v))
        if obstacle is not None:
            is_ob = (code == OBSTACLE_LEADER)[..., None]
            p, v = np.where(is_ob, obstacle[0], p), np.where(is_ob, obstacle[1], v)
        return p, v

    p1, v1 = resolve(state.leader1)
    p2, v2 = resolve(state.leader2)
    return p1, v1, p2, v2
