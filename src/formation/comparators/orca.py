"""``orca``: VR tracking's preferred velocities through ORCA (RVO2).

Every follower drives the point ``L`` ahead of its control point as a single
integrator (:mod:`formation.comparators.projection`):

* preferred velocity: the velocity of that point under VR tracking's
  ``(v, omega)`` (:attr:`formation.supervisor.base.Geometry.u_vr`, clipped to
  the actuator limits);
* current velocity (ORCA's ``velocity_``): the point's velocity under the
  inputs applied at the previous step;
* ORCA (van den Berg et al. 2011, the RVO2 library) turns both into a new
  velocity: one half-plane per neighbour, then RVO2's incremental 2-D linear
  programs (``linearProgram2``, and ``linearProgram3`` when infeasible);
* back to ``(v, omega)``: ``v = e . w``, ``omega = (e_perp . w) / L``, then the
  actuator limits.

Agents are discs of radius ``radius`` (default ``D + d + L``) around the
points ahead, so the ORCA distance ``2 radius = 2(D + d + L)`` between points
ahead keeps the control points at ``rho >= 2(D + d)`` (they are at most ``2L``
closer than the points ahead).

**The reference does not cooperate.** It is an agent with ``max_neighbors = 0``
(it computes no ORCA lines), preferred velocity = its true velocity; its ORCA
output is discarded (it follows its closed form). RVO2 has no per-pair
responsibility: each follower takes ORCA's half (``line.point = v + u/2``)
against the reference as against everyone. As the follower re-plans every
step from its *actual* velocity while the reference keeps its own, the half it
takes each step halves what is left: after ``k`` steps ``2^-k`` of the
required change is missing (10 steps, 0.1 s at ``dt = 0.01``, leave 0.1 %),
so in effect the follower takes it all, with a lag of a few steps. The numpy
solver can instead give the follower the full responsibility in one step
(``ref_responsibility = 1.0``); RVO2 (``solver = "pyrvo"``) cannot.

Two variants, off by default (:mod:`formation.comparators.variants`):
``priority = "ordered"`` (responsibility 1 for the lower robot of a
follower-follower pair, none for the higher: it has no line for the lower)
and ``deadlock = "right-hand"`` (a stuck follower's preferred velocity is
pushed to its right; RVO2's examples perturb it at random instead).

Two solvers (``ORCAParams.solver``): ``"numpy"`` (default) re-implements
RVO2's ``Agent::computeNewVelocity`` and linear programs for all followers of
all scenarios at once (loops over neighbours only); ``"pyrvo"`` builds one
:class:`pyrvo.RVOSimulator` per scenario and step (the reference: single
precision, a Python loop over the batch; faster than numpy on one scenario,
slower on large batches).
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal, overload

import numpy as np
from pydantic import BeforeValidator, Field, field_validator, model_validator

from formation.comparators.orca_obstacles import Chain, _det, _dot, obstacle_chain, obstacle_lines
from formation.comparators.projection import point_ahead, si_to_uni, uni_to_si
from formation.comparators.rvo2 import orca_velocities_pyrvo
from formation.comparators.variants import (
    VARIANT_FIELDS,
    DeadlockRule,
    Fraction,
    Priority,
    break_deadlocks,
    deadlock_far_param,
    deadlock_param,
    deadlock_push_param,
    deadlock_ratio_param,
    priority_param,
)
from formation.contract import RVO_EPSILON
from formation.errors import install_line, installed
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.schema import Count, Params, Positive, PositiveOrInf, Says, invalid, number, param, string
from formation.supervisor.base import MODE_REF, MODE_VR, Mode, ModeState, register
from formation.supervisor.geometry import Geometry

__all__ = [
    "DEFAULT_ORCA",
    "ORCA",
    "RVO_EPSILON",
    "ORCAParams",
    "orca_lines",
    "orca_velocities",
    "orca_velocities_pyrvo",
]



def _pyrvo_share(p: ORCAParams) -> ORCAParams:
    if p.solver == "pyrvo" and p.ref_responsibility != 0.5:
        raise invalid("solver 'pyrvo' (RVO2) supports only ref_responsibility = 0.5")
    if p.solver == "pyrvo" and p.priority != "none":
        raise invalid("solver 'pyrvo' (RVO2) supports only priority = 'none'")
    return p


class ORCAParams(Params):
    """Parameters of the orca supervisor: ORCA on the points ahead of the followers.

    Defaults in :data:`DEFAULT_ORCA`; ``[supervisor.orca]`` in a scenario file.

    A follower's speed circle is never smaller than its preferred speed, so
    ORCA never slows VR tracking down for want of neighbours; with a finite
    ``v_max`` the circle is ``v_max`` (then ``|v| <= v_max``). A
    follower-follower pair always shares a conflict (0.5).
    """

    table: ClassVar[str] = "supervisor.orca"

    L: Positive = param(0.5, "m", "Projection distance of the point ahead (as cbf).")
    radius: Positive | None = param(None, "m", "Agent radius; omitted: D + d + L (the module docstring).")
    time_horizon: Positive = param(2.0, "s", "ORCA's tau: velocities are safe for at least this long (from "
                                   "the robots, and from walls and polygons: RVO2's timeHorizonObst).")
    neighbor_dist: PositiveOrInf = param(
        math.inf, "m", "Only robots whose points ahead are closer than this are neighbours (inf: all).",
        says=Says("a distance"),
    )
    max_neighbors: Count | None = param(None, "", "At most this many (nearest) neighbours; omitted: all.")
    max_speed: Positive = param(
        5.0, "m/s", "Radius of ORCA's speed circle when the plant has no v_max.", says=Says("a speed")
    )
    ref_responsibility: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False), BeforeValidator(number)] = param(
        0.5, "", "Share of a follower-reference conflict the follower resolves in one step: 0.5 is RVO2 (the only "
        "value pyrvo supports), 1.0 the full burden."
    )
    solver: Annotated[Literal["numpy", "pyrvo"], BeforeValidator(string)] = param(
        "numpy", "", "numpy (batched) or pyrvo (RVO2, one simulator per scenario)."
    )
    #: Written to scenario.toml only when not at their defaults (formation.io.toml).
    quiet_defaults: ClassVar[tuple[str, ...]] = VARIANT_FIELDS
    priority: Priority = priority_param()
    deadlock: DeadlockRule = deadlock_param()
    deadlock_ratio: Fraction = deadlock_ratio_param(0.1)
    deadlock_far: Positive = deadlock_far_param(0.5)
    deadlock_push: Positive = deadlock_push_param(1.0)

    @field_validator("solver")
    @classmethod
    def _pyrvo_installed(cls, value: str) -> str:
        if value == "pyrvo" and not installed("pyrvo"):
            raise invalid(f"solver 'pyrvo' needs the pyrvo package ({install_line('reference')}), "
                          "which is not installed; use solver 'numpy'")
        return value

    @model_validator(mode="after")
    def _solver_share(self) -> ORCAParams:
        return _pyrvo_share(self)

    def agent_radius(self, D: Array, d: Array) -> Array:
        """Radius of every agent [m]: ``radius`` or ``D + d + L``."""
        D = np.asarray(D, dtype=float)
        if self.radius is not None:
            return np.full(D.shape, float(self.radius))
        return D + np.asarray(d, dtype=float) + self.L


#: The documented defaults; ``get_supervisor("orca")`` uses them.
DEFAULT_ORCA = ORCAParams()


# -- 2-D helpers (arrays of shape (..., 2)) --------------------------------------


def _safe(x: Array) -> Array:
    return np.where(x != 0.0, x, 1.0)


def _normalize(a: Array) -> Array:
    n = np.hypot(a[..., 0], a[..., 1])
    return a / _safe(n)[..., None]


# -- ORCA half-planes (RVO2 Agent::computeNewVelocity) ------------------------------


def orca_lines(
    rel_pos: Array, rel_vel: Array, vel: Array, R: Array, tau: float, dt: float, resp: Array
) -> tuple[Array, Array]:
    """ORCA lines of agents against neighbours, RVO2's construction.

    Parameters (all broadcast together; ``(..., 2)`` for vectors)
    ----------
    rel_pos : other position - own position
    rel_vel : own velocity - other velocity
    vel : own current velocity
    R : combined radius
    tau, dt : time horizon and time step [s]
    resp : share of the avoidance taken by the agent (RVO2: 0.5)

    Returns
    -------
    point, direction : (..., 2)
        The admissible half-plane is left of ``direction`` through ``point``.
    """
    R = np.asarray(R, dtype=float)
    distSq = _dot(rel_pos, rel_pos)
    RSq = R * R
    inv_tau = 1.0 / tau
    # no collision
    w = rel_vel - inv_tau * rel_pos
    wLenSq = _dot(w, w)
    dotp = _dot(w, rel_pos)
    cutoff = (dotp < 0.0) & (dotp * dotp > RSq * wLenSq)
    wLen = np.sqrt(wLenSq)
    unitW = w / _safe(wLen)[..., None]
    dir_c = np.stack([unitW[..., 1], -unitW[..., 0]], axis=-1)
    u_c = (R * inv_tau - wLen)[..., None] * unitW
    leg = np.sqrt(np.maximum(distSq - RSq, 0.0))
    rx, ry = rel_pos[..., 0], rel_pos[..., 1]
    left = _det(rel_pos, w) > 0.0
    dsq = _safe(distSq)
    dir_left = np.stack([rx * leg - ry * R, rx * R + ry * leg], axis=-1) / dsq[..., None]
    dir_right = -np.stack([rx * leg + ry * R, -rx * R + ry * leg], axis=-1) / dsq[..., None]
    dir_l = np.where(left[..., None], dir_left, dir_right)
    u_l = _dot(rel_vel, dir_l)[..., None] * dir_l - rel_vel
    # collision: project on the cut-off circle of time dt
    inv_dt = 1.0 / dt
    w2 = rel_vel - inv_dt * rel_pos
    w2Len = np.hypot(w2[..., 0], w2[..., 1])
    unitW2 = w2 / _safe(w2Len)[..., None]
    dir_x = np.stack([unitW2[..., 1], -unitW2[..., 0]], axis=-1)
    u_x = (R * inv_dt - w2Len)[..., None] * unitW2
    collide = (distSq <= RSq)[..., None]
    cut = cutoff[..., None]
    direction = np.where(collide, dir_x, np.where(cut, dir_c, dir_l))
    u = np.where(collide, u_x, np.where(cut, u_c, u_l))
    return vel + np.asarray(resp)[..., None] * u, direction


# -- RVO2's incremental linear programs, batched over problems -------------------


def _lp1(
    pt: Array, dr: Array, valid: BoolArray, i: int, radius: Array, opt: Array, direction_opt: bool
) -> tuple[BoolArray, Array]:
    """``linearProgram1`` on line ``i`` of every problem: (ok, result)."""
    pi, di = pt[:, i], dr[:, i]
    dotp = _dot(pi, di)
    disc = dotp * dotp + radius * radius - _dot(pi, pi)
    ok = disc >= 0.0
    sq = np.sqrt(np.maximum(disc, 0.0))
    tL, tR = -dotp - sq, -dotp + sq
    if i > 0:
        pj, dj, vj = pt[:, :i], dr[:, :i], valid[:, :i]
        den = _det(di[:, None], dj)
        num = _det(dj, pi[:, None] - pj)
        par = np.abs(den) <= RVO_EPSILON
        ok &= ~np.any(vj & par & (num < 0.0), axis=1)
        t = num / np.where(par, 1.0, den)
        right = vj & ~par & (den >= 0.0)
        leftb = vj & ~par & (den < 0.0)
        tR = np.minimum(tR, np.min(np.where(right, t, np.inf), axis=1))
        tL = np.maximum(tL, np.max(np.where(leftb, t, -np.inf), axis=1))
        ok &= ~(tL > tR)
    if direction_opt:
        t = np.where(_dot(opt, di) > 0.0, tR, tL)
    else:
        t = _dot(di, opt - pi)
        t = np.where(t < tL, tL, np.where(t > tR, tR, t))
    return ok, pi + np.nan_to_num(t)[:, None] * di


def _lp2(
    pt: Array, dr: Array, valid: BoolArray, radius: Array, opt: Array, direction_opt: bool
) -> tuple[Array, IntArray]:
    """``linearProgram2``: (result, index of the first failing line or -1)."""
    P, K = valid.shape
    if direction_opt:
        result = opt * radius[:, None]
    else:
        n2 = _dot(opt, opt)
        out = n2 > radius * radius
        result = np.where(out[:, None], _normalize(opt) * radius[:, None], opt)
    fail = np.full(P, -1)
    alive = np.ones(P, dtype=bool)
    for i in range(K):
        viol = alive & valid[:, i] & (_det(dr[:, i], pt[:, i] - result) > 0.0)
        if not viol.any():
            continue
        ok, new = _lp1(pt, dr, valid, i, radius, opt, direction_opt)
        result = np.where((viol & ok)[:, None], new, result)
        failed = viol & ~ok
        fail = np.where(failed, i, fail)
        alive &= ~failed
    return result, fail


def _lp3(pt: Array, dr: Array, valid: BoolArray, begin: IntArray, radius: Array, result: Array, n_fixed: int = 0
         ) -> Array:
    """``linearProgram3``: least-penetrating velocity; the first ``n_fixed`` lines (obstacles') stay hard."""
    P, K = valid.shape
    distance = np.zeros(P)
    for i in range(K):
        act = (begin >= 0) & (i >= begin) & valid[:, i] & (_det(dr[:, i], pt[:, i] - result) > distance)
        if not act.any():
            continue
        pi, di = pt[:, i], dr[:, i]
        if i > n_fixed:
            pj, dj = pt[:, n_fixed:i], dr[:, n_fixed:i]
            detm = _det(di[:, None], dj)
            par = np.abs(detm) <= RVO_EPSILON
            same = par & (_dot(di[:, None], dj) > 0.0)
            coef = _det(dj, pi[:, None] - pj) / np.where(par, 1.0, detm)
            p_proj = np.where(par[..., None], 0.5 * (pi[:, None] + pj), pi[:, None] + coef[..., None] * di[:, None])
            d_proj = _normalize(dj - di[:, None])
            v_proj = valid[:, n_fixed:i] & ~same
        else:
            p_proj = np.zeros((P, 0, 2))
            d_proj = np.zeros((P, 0, 2))
            v_proj = np.zeros((P, 0), dtype=bool)
        if n_fixed:  # the obstacle lines as they are, first
            p_proj = np.concatenate([pt[:, :n_fixed], p_proj], axis=1)
            d_proj = np.concatenate([dr[:, :n_fixed], d_proj], axis=1)
            v_proj = np.concatenate([valid[:, :n_fixed], v_proj], axis=1)
        opt = np.stack([-di[:, 1], di[:, 0]], axis=-1)
        new, fail = _lp2(p_proj, d_proj, v_proj, radius, opt, True)
        result = np.where((act & (fail < 0))[:, None], new, result)
        distance = np.where(act, _det(di, pi - result), distance)
    return result


@overload
def orca_velocities(
    pos: Array,
    vel: Array,
    pref: Array,
    radius: Array,
    max_speed: Array,
    *,
    tau: float,
    dt: float,
    neighbor_dist: float = ...,
    max_neighbors: int | None = ...,
    ref_responsibility: float = ...,
    priority: bool = ...,
    return_infeasible: Literal[False] = ...,
    circles: tuple[Array, Array, Array] | None = ...,
    chain: Chain | None = ...,
    tau_obst: float = ...,
) -> Array: ...


@overload
def orca_velocities(
    pos: Array,
    vel: Array,
    pref: Array,
    radius: Array,
    max_speed: Array,
    *,
    tau: float,
    dt: float,
    neighbor_dist: float = ...,
    max_neighbors: int | None = ...,
    ref_responsibility: float = ...,
    priority: bool = ...,
    return_infeasible: Literal[True],
    circles: tuple[Array, Array, Array] | None = ...,
    chain: Chain | None = ...,
    tau_obst: float = ...,
) -> tuple[Array, BoolArray]: ...


def orca_velocities(
    pos: Array,
    vel: Array,
    pref: Array,
    radius: Array,
    max_speed: Array,
    *,
    tau: float,
    dt: float,
    neighbor_dist: float = math.inf,
    max_neighbors: int | None = None,
    ref_responsibility: float = 0.5,
    priority: bool = False,
    return_infeasible: bool = False,
    circles: tuple[Array, Array, Array] | None = None,
    chain: Chain | None = None,
    tau_obst: float = 2.0,
) -> Array | tuple[Array, BoolArray]:
    """New velocities of the followers, RVO2's ``computeNewVelocity`` batched.

    Parameters
    ----------
    pos, vel, pref : (B, N, 2)
        Positions, current and preferred velocities of all agents (row 0 the
        reference, which computes nothing).
    radius : (B,)
        Radius of every agent.
    max_speed : (B, N)
        Speed-circle radius of each agent.

    priority : bool
        A follower has no line for the followers after it and takes the whole
        of each conflict with those before it (responsibility 1).
    circles : (positions (B, C, 2), velocities (B, C, 2), radii (B, C)), optional
        Circular obstacles as agents that compute nothing: each follower takes
        the whole of each conflict with one (responsibility 1), with the
        combined radius ``radius + r``.
    chain : Chain, optional
        Walls and polygons as RVO2's obstacle vertices
        (:func:`formation.comparators.orca_obstacles.obstacle_chain`): their
        hard lines of time horizon ``tau_obst`` come first.

    Returns
    -------
    (B, N - 1, 2) new velocities of the followers; with ``return_infeasible``
    also (B, N - 1) bool: the 2-D linear program was infeasible and
    ``linearProgram3`` chose the least-penetrating velocity.
    """
    B, N = pos.shape[:2]
    size = np.broadcast_to(np.asarray(radius, dtype=float)[:, None], (B, N))  # every agent's radius
    if circles is not None:  # agents N.. : the circles
        pos, vel = np.concatenate([pos, circles[0]], axis=1), np.concatenate([vel, circles[1]], axis=1)
        size = np.concatenate([size, circles[2]], axis=1)
    A = pos.shape[1]
    F, K = N - 1, A - 1
    # neighbours of follower i (1..N-1): every other agent, nearest first
    others = np.array([[j for j in range(A) if j != i] for i in range(1, N)], dtype=np.int64)  # (F, K)
    own = np.arange(1, N)
    p_o = pos[:, others]  # (B, F, K, 2)
    rel_pos = p_o - pos[:, own, None]
    rel_vel = vel[:, own, None] - vel[:, others]
    distSq = _dot(rel_pos, rel_pos)
    valid = distSq < neighbor_dist * neighbor_dist
    if priority:
        valid &= (others < own[:, None]) | (others >= N)  # the lower-priority followers are absent
    key = np.where(valid, distSq, np.inf)
    order = np.argsort(key, axis=-1, kind="stable")
    take = lambda x: np.take_along_axis(x, order[..., None] if x.ndim == 4 else order, axis=2)  # noqa: E731
    rel_pos, rel_vel, valid = take(rel_pos), take(rel_vel), take(valid)
    is_ref = np.take_along_axis(np.broadcast_to(others == 0, (B, F, K)), order, axis=2)
    if max_neighbors is not None and max_neighbors < K:
        valid &= np.arange(K) < max_neighbors
    resp = np.where(is_ref, ref_responsibility, 1.0 if priority else 0.5)
    if circles is None:
        R = 2.0 * radius[:, None, None]
    else:
        circle = np.take_along_axis(np.broadcast_to(others >= N, (B, F, K)), order, axis=2)
        resp = np.where(circle, 1.0, resp)
        R = radius[:, None, None] + np.take_along_axis(size[:, others], order, axis=2)
    point, direction = orca_lines(rel_pos, rel_vel, vel[:, own, None], R, tau, dt, resp)
    # flatten problems: (B * F, K, ...)
    Pn = B * F
    pt = point.reshape(Pn, K, 2)
    dr = direction.reshape(Pn, K, 2)
    vd = valid.reshape(Pn, K)
    rad = max_speed[:, 1:].reshape(Pn)
    opt = pref[:, 1:].reshape(Pn, 2)
    n_fixed = 0
    if chain is not None and len(chain):
        o_pt, o_dr, o_ok = obstacle_lines(chain, pos[:, own].reshape(Pn, 2), vel[:, own].reshape(Pn, 2),
                                          np.repeat(np.asarray(radius, dtype=float), F), rad, tau_obst)
        pt, dr, vd = np.concatenate([o_pt, pt], axis=1), np.concatenate([o_dr, dr], axis=1), np.concatenate(
            [o_ok, vd], axis=1)
        n_fixed = len(chain)
    result, fail = _lp2(pt, dr, vd, rad, opt, False)
    if (fail >= 0).any():
        result = _lp3(pt, dr, vd, fail, rad, result, n_fixed)
    if return_infeasible:
        return result.reshape(B, F, 2), (fail >= 0).reshape(B, F)
    return result.reshape(B, F, 2)


@register("orca")
class ORCA:
    """VR tracking's preferred velocities through ORCA (see the module docstring)."""

    def __init__(self, params: ORCAParams = DEFAULT_ORCA) -> None:
        self.params = params

    modes: ClassVar[tuple[Mode, ...]] = (MODE_REF, MODE_VR)
    params_type: ClassVar[type] = ORCAParams

    def init(self, plant: Plant) -> ModeState:
        """All followers under VR tracking (the mode never changes)."""
        return ModeState.initial(plant)

    @staticmethod
    def refuses(plant: Plant, params: ORCAParams | None = None) -> tuple[str, str] | None:
        """``(key, message)`` for circles under ``solver = "pyrvo"`` (RVO2 is given robots only), else None."""
        if params is not None and params.solver == "pyrvo" and plant.obstacles is not None \
                and len(plant.obstacles.circles):
            return ("supervisor.orca.solver", "solver 'pyrvo' does not take circular obstacles; use solver 'numpy'")
        return None

    def velocities(self, q: Array, u_nom: Array, u_prev: Array, plant: Plant, t: float = 0.0) -> Array:
        """ORCA's new velocities of the points ahead of the followers, (B, N - 1, 2); circular obstacles (where
        they are at ``t``) are agents that compute nothing, with radius ``r``; walls and polygons give RVO2's
        obstacle lines (:mod:`formation.comparators.orca_obstacles`)."""
        prm = self.params
        L = prm.L
        pos = point_ahead(q, L)
        pref = uni_to_si(q, u_nom, L)
        vel = uni_to_si(q, u_prev, L)
        vel[:, 0] = pref[:, 0]  # the reference: its exact velocity
        speed = np.hypot(pref[..., 0], pref[..., 1])
        vmax = plant.v_max[:, None]
        max_speed = np.where(np.isfinite(vmax), vmax, np.maximum(prm.max_speed, speed))
        max_speed[:, 0] = np.maximum(speed[:, 0], 1e-9)  # the reference keeps its velocity
        radius = prm.agent_radius(plant.D, plant.d)
        obs = plant.obstacles
        chain = obstacle_chain(obs)
        circles = None
        if obs is not None and len(obs.circles):
            C = len(obs.circles)
            circles = (np.broadcast_to(obs.centres(t), (plant.B, C, 2)),
                       np.broadcast_to(obs.velocity, (plant.B, C, 2)), np.broadcast_to(obs.circles[:, 2], (plant.B, C)))

        def solve(idx: IntArray, pref_f: Array) -> Array:
            pr = np.concatenate([pref[idx, :1], pref_f], axis=1)
            tau, nd, mn = prm.time_horizon, prm.neighbor_dist, prm.max_neighbors
            if prm.solver == "numpy":
                return orca_velocities(
                    pos[idx], vel[idx], pr, radius[idx], max_speed[idx], tau=tau, dt=plant.dt, neighbor_dist=nd,
                    max_neighbors=mn, ref_responsibility=prm.ref_responsibility, priority=prm.priority == "ordered",
                    circles=None if circles is None else (circles[0][idx], circles[1][idx], circles[2][idx]),
                    chain=chain, tau_obst=tau,
                )
            return orca_velocities_pyrvo(
                pos[idx], vel[idx], pr, radius[idx], max_speed[idx], tau=tau, dt=plant.dt, neighbor_dist=nd,
                max_neighbors=mn, obstacles=obs, tau_obst=tau,
            )

        w = solve(np.arange(plant.B), pref[:, 1:])
        if prm.deadlock == "right-hand":
            w = break_deadlocks(w, pref[:, 1:], pref[:, 0], ratio=prm.deadlock_ratio, far=prm.deadlock_far,
                                push=prm.deadlock_push, solve=solve)
        return w

    def step(self, t: float, g: Geometry, state: ModeState, plant: Plant) -> tuple[Array, ModeState]:
        """ORCA inputs (the simulator applies the actuator limits); the state never changes."""
        u = g.u_vr.copy()
        vmax, wmax = plant.v_max[:, None], plant.omega_max[:, None]
        u[:, 1:, 0] = np.clip(u[:, 1:, 0], -vmax, vmax)
        u[:, 1:, 1] = np.clip(u[:, 1:, 1], -wmax, wmax)
        w = self.velocities(g.q, u, g.u_prev, plant, t)
        u[:, 1:] = si_to_uni(g.q[:, 1:], w, self.params.L)
        return u, state
