"""The supervisor interface: explicit mode state in, inputs and new state out.

A supervisor decides, for every follower of every scenario in a batch, which
control law runs (VR tracking or l-l control with some leaders and target
lengths) and computes the inputs. It keeps no state of its own: everything it
remembers between steps is in :class:`SupervisorState`, which goes in and
comes out of :meth:`Supervisor.step`::

    state = sup.init(plant)
    for k in range(plant.steps):
        u, state = sup.step(k * plant.dt, q, state, plant)

Supervisors are registered by name (:func:`register`) and looked up with
:func:`get_supervisor`; scenario files and the CLI use only the names.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import ClassVar, Protocol, TypeVar

import numpy as np

from formation.collision import pairwise_distances
from formation.control.ll import ll_control
from formation.control.vr import vr_tracking
from formation.kinematics import Array, norm, vrr_point, vrr_velocity
from formation.plant import Plant

__all__ = [
    "BASELINE",
    "CASE1",
    "CASE2",
    "CASE3",
    "CASE4",
    "MODE_NAMES",
    "NO_LEADER",
    "PX_LEADER",
    "REF",
    "VR",
    "VRR_LEADER",
    "Geometry",
    "Supervisor",
    "SupervisorState",
    "get_supervisor",
    "leader_label",
    "limit_inputs",
    "register",
    "supervisor_names",
    "takes_geometry",
    "vr_inputs",
]

# Mode codes; MODE_NAMES[code] is what trajectory.csv shows.
REF, VR, CASE1, CASE2, CASE3, CASE4, BASELINE = range(7)
MODE_NAMES = ("REF", "VR", "LL-case1", "LL-case2", "LL-case3", "LL-case4", "LL-baseline")

# Leader codes: a robot index (>= 0) or one of these virtual leaders.
NO_LEADER = -1
VRR_LEADER = -2  # the follower's own VRR (its desired place)
PX_LEADER = -3  # the virtual point P_x of case 3


def leader_label(code: int, robot: str, names: tuple[str, ...]) -> str:
    """Human-readable name of a leader code for follower ``robot``."""
    if code >= 0:
        return names[code]
    if code == VRR_LEADER:
        return f"VRR-{robot}"
    if code == PX_LEADER:
        return f"Px-{robot}"
    return ""


@dataclass(frozen=True, eq=False)
class SupervisorState:
    """Everything a supervisor remembers between steps; arrays of shape (B, N).

    Attributes
    ----------
    mode : int array
        Mode code per robot (``REF``, ``VR``, ``CASE1`` ... ``CASE4``, ``BASELINE``).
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
    u_prev : float array (B, N, 2)
        Inputs of the previous step: how robots learn their leaders' velocities.
    """

    mode: Array
    leader1: Array
    leader2: Array
    other: Array
    side: Array
    t_switch: Array
    l1d: Array
    l2d: Array
    u_prev: Array

    @staticmethod
    def initial(plant: Plant) -> SupervisorState:
        """All followers under VR tracking, the reference under ``REF``."""
        B, N = plant.B, plant.N
        mode = np.full((B, N), VR, dtype=np.int64)
        mode[:, 0] = REF
        u_prev = np.zeros((B, N, 2))
        u_prev[:, 0] = plant.u_ref
        return SupervisorState(
            mode=mode,
            leader1=np.full((B, N), NO_LEADER, dtype=np.int64),
            leader2=np.full((B, N), NO_LEADER, dtype=np.int64),
            other=np.full((B, N), -1, dtype=np.int64),
            side=np.zeros((B, N)),
            t_switch=np.full((B, N), -np.inf),
            l1d=np.full((B, N), np.nan),
            l2d=np.full((B, N), np.nan),
            u_prev=u_prev,
        )

    def take(self, index: Array) -> SupervisorState:
        """The state of the scenarios ``index`` (an integer array over the batch axis)."""
        return SupervisorState(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def merge(self, index: Array, sub: SupervisorState) -> SupervisorState:
        """A copy of this state with the scenarios ``index`` replaced by ``sub`` (as from :meth:`take`)."""
        out = {}
        for f in fields(self):
            x = getattr(self, f.name).copy()
            x[index] = getattr(sub, f.name)
            out[f.name] = x
        return SupervisorState(**out)


@dataclass(frozen=True, eq=False)
class Geometry:
    """Quantities every supervisor needs at one step, computed once (shapes (B, N, ...)).

    Attributes
    ----------
    q : (B, N, 3) poses
    p : (B, N, 2) control points
    vel : (B, N, 2) control-point velocities (reference exact, others from
        the previous step's inputs)
    rho : (B, N, N) distances (eq. 7)
    thr : (B, 1) collision threshold ``2(D + d)``
    vrr, vrr_vel : (B, N, 2) each follower's VRR and its velocity
    u_vr : (B, N, 2) the VR-tracking input of every follower (row 0: the
        reference's own input)
    e, en : (B, N, 2) heading ``e(theta)`` and normal ``e_perp(theta)`` of
        every robot (the step's only evaluation of ``cos theta``, ``sin theta``)
    """

    q: Array
    p: Array
    vel: Array
    rho: Array
    thr: Array
    vrr: Array
    vrr_vel: Array
    u_vr: Array
    e: Array
    en: Array

    @staticmethod
    def of(q: Array, state: SupervisorState, plant: Plant) -> Geometry:
        """Compute the geometry of poses ``q`` (B, N, 3)."""
        q_ref = q[:, 0]
        cos, sin = np.cos(q[..., 2]), np.sin(q[..., 2])
        e = np.stack([cos, sin], axis=-1)  # heading(theta)
        en = np.stack([-sin, cos], axis=-1)  # normal(theta)
        e_ref, en_ref = e[:, 0:1], en[:, 0:1]
        vel = state.u_prev[..., 0:1] * e
        vel[:, 0] = plant.u_ref[:, 0:1] * e[:, 0]  # plant.reference_velocity(q_ref)
        vrr = vrr_point(q_ref[:, None, :], plant.offset, e=e_ref, en=en_ref)
        vrr_vel = vrr_velocity(q_ref[:, None, :], plant.u_ref[:, None, :], plant.offset, e=e_ref, en=en_ref)
        u_vr = np.empty((*q.shape[:2], 2))
        u_vr[:, 0] = plant.u_ref
        u_vr[:, 1:] = vr_tracking(
            q[:, 1:], plant.offset[:, 1:], q_ref[:, None, :2], vel[:, 0:1], plant.k_vr[:, None, :],
            e=e[:, 1:], en=en[:, 1:],
        )
        return Geometry(
            q=q,
            p=q[..., :2],
            vel=vel,
            rho=pairwise_distances(q),
            thr=plant.safety[:, None],
            vrr=vrr,
            vrr_vel=vrr_vel,
            u_vr=u_vr,
            e=e,
            en=en,
        )

    def take(self, index: Array) -> Geometry:
        """The geometry of the scenarios ``index`` (an integer array over the batch axis)."""
        return Geometry(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def conflicts(self) -> tuple[Array, Array, Array]:
        """Collisions each follower must react to (eq. 9).

        Returns
        -------
        with_ref : bool (B, N)
            Follower ``i`` is in collision with the reference.
        any_follower : bool (B, N)
            Follower ``i`` is in collision with a higher-priority follower.
        nearest : int (B, N)
            The nearest such follower (``-1`` if none).
        """
        _B, N = self.p.shape[:2]
        idx = np.arange(N)
        higher = (idx[None, :] < idx[:, None]) & (idx[None, :] >= 1)  # j < i, j a follower
        hit = (self.rho <= self.thr[..., None]) & higher[None]
        with_ref = self.rho[:, :, 0] <= self.thr
        with_ref[:, 0] = False
        masked = np.where(hit, self.rho, np.inf)
        nearest = np.argmin(masked, axis=-1)
        any_follower = hit.any(axis=-1)
        return with_ref, any_follower, np.where(any_follower, nearest, -1)

    def opening_speed(self, u: Array, other: Array) -> Array:
        """``d rho_i,other / dt`` if each robot ``i`` applied input ``u[:, i]``, shape (B, N).

        The other robot moves with its current velocity. Positive: moving apart.
        """
        p_o = gather(self.p, other)
        d = self.p - p_o
        n = d / np.maximum(norm(d), 1e-12)[..., None]
        vel_i = u[..., 0:1] * self.e
        return np.sum(n * (vel_i - gather(self.vel, other)), axis=-1)


def gather(x: Array, index: Array) -> Array:
    """``x[b, index[b, i]]`` for ``x`` of shape (B, N, ...) and ``index`` (B, N).

    Negative indices (no robot) read row 0; callers mask those entries.
    """
    B, N = index.shape
    flat = (np.arange(0, B * x.shape[1], x.shape[1])[:, None] + np.maximum(index, 0)).ravel()
    return np.take(x.reshape(B * x.shape[1], *x.shape[2:]), flat, axis=0).reshape(B, N, *x.shape[2:])


def select(conditions: list[Array], choices: list, default) -> Array:
    """``np.select`` for a few conditions, without its broadcasting overhead (first match wins)."""
    out = np.where(conditions[-1], choices[-1], default)
    for cond, choice in zip(conditions[-2::-1], choices[-2::-1], strict=True):
        out = np.where(cond, choice, out)
    return out


def pair_values(m: Array, index: Array) -> Array:
    """``m[b, i, index[b, i]]`` for a pair matrix ``m`` (B, N, N), e.g. distances."""
    B, N = index.shape
    return m[np.arange(B)[:, None], np.arange(N)[None, :], np.maximum(index, 0)]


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


class Supervisor(Protocol):
    """What the simulator needs of a supervisor.

    A supervisor whose ``step`` has a ``geometry`` keyword (all built-in
    ones do) is given ``step(..., geometry=g)`` with
    ``g = Geometry.of(q, state, plant)``: the simulator then computes the
    step's geometry once and uses its distances and VRRs for the metrics too
    (:func:`takes_geometry`).
    """

    name: ClassVar[str]

    def init(self, plant: Plant) -> SupervisorState:
        """Initial state for a batch."""
        ...

    def step(
        self, t: float, q: Array, state: SupervisorState, plant: Plant
    ) -> tuple[Array, SupervisorState]:
        """Inputs ``u`` (B, N, 2) for poses ``q`` at time ``t`` and the new state."""
        ...


def takes_geometry(sup: Supervisor) -> bool:
    """Whether ``sup.step`` accepts the step's :class:`Geometry` as ``geometry=``."""
    try:
        return "geometry" in inspect.signature(sup.step).parameters
    except (TypeError, ValueError):
        return False


def commands(
    g: Geometry,
    state: SupervisorState,
    plant: Plant,
    p1: Array,
    v1: Array,
    p2: Array,
    v2: Array,
) -> Array:
    """Inputs of all robots: reference input, VR tracking or l-l by ``state.mode``.

    ``p1``, ``v1``, ``p2``, ``v2`` (B, N, 2) are the leader points and
    velocities of robots under l-l control (ignored elsewhere). Actuator
    limits are applied to the followers.
    """
    ll_rows = state.mode >= CASE1
    if not ll_rows.any():
        return vr_inputs(g, plant)
    u = g.u_vr.copy()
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
    return limit_inputs(u, plant)


def limit_inputs(u: Array, plant: Plant) -> Array:
    """Apply the actuator limits to the followers' inputs of ``u`` (B, N, 2) in place; returns ``u``.

    The reference's motion is given, so row 0 is left alone.
    """
    u[:, 1:, 0] = np.clip(u[:, 1:, 0], -plant.v_max[:, None], plant.v_max[:, None])
    u[:, 1:, 1] = np.clip(u[:, 1:, 1], -plant.omega_max[:, None], plant.omega_max[:, None])
    return u


def vr_inputs(g: Geometry, plant: Plant) -> Array:
    """Inputs of all robots when every follower VR-tracks: ``g.u_vr`` within the actuator limits."""
    return limit_inputs(g.u_vr.copy(), plant)


def leader_points(g: Geometry, state: SupervisorState, px: Array, px_vel: Array):
    """Positions and velocities of each robot's two leaders from the leader codes."""

    def resolve(code: Array) -> tuple[Array, Array]:
        p = gather(g.p, code)
        v = gather(g.vel, code)
        is_vrr = (code == VRR_LEADER)[..., None]
        is_px = (code == PX_LEADER)[..., None]
        p = np.where(is_vrr, g.vrr, np.where(is_px, px, p))
        v = np.where(is_vrr, g.vrr_vel, np.where(is_px, px_vel, v))
        return p, v

    p1, v1 = resolve(state.leader1)
    p2, v2 = resolve(state.leader2)
    return p1, v1, p2, v2


def with_inputs(state: SupervisorState, u: Array) -> SupervisorState:
    """``state`` with ``u_prev`` set to ``u``."""
    return replace(state, u_prev=u)


_REGISTRY: dict[str, Callable[[], Supervisor]] = {}
S = TypeVar("S")


def register(name: str) -> Callable[[type[S]], type[S]]:
    """Class decorator: make a supervisor available under ``name``."""

    def deco(cls: type[S]) -> type[S]:
        if name in _REGISTRY:
            raise ValueError(f"supervisor {name!r} is already registered")
        cls.name = name  # type: ignore[attr-defined]
        _REGISTRY[name] = cls  # type: ignore[assignment]
        return cls

    return deco


def supervisor_names() -> tuple[str, ...]:
    """Names of all registered supervisors."""
    return tuple(_REGISTRY)


def get_supervisor(name: str) -> Supervisor:
    """A new instance of the supervisor registered as ``name``."""
    try:
        return _REGISTRY[name]()
    except KeyError:
        known = ", ".join(sorted(_REGISTRY))
        raise KeyError(f"unknown supervisor {name!r}; known: {known}") from None
