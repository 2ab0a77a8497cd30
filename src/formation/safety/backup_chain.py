"""One step of the backup filter's priority chain (:func:`backup_inputs`), its candidates and their check.

For each follower in priority order the candidates' first steps (nominal,
:func:`slide_candidate`, the one-step filter's smooth candidate and
fallback arc) are each followed by a backup of the family, rolled out and
checked against the other robots' committed plans; the first accepted
becomes the follower's plan, else it keeps its committed backup.
:class:`~formation.safety.backup_filter.BackupFilter` calls it at every step
and keeps the counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.contract import BACKUP_BACKUP, BACKUP_FALLBACK, BACKUP_NOMINAL, BACKUP_SLIDE, BACKUP_SMOOTH
from formation.dynamics import Dynamics
from formation.kinematics import Array, BoolArray, IntArray
from formation.obstacles import Obstacles
from formation.plant import Plant
from formation.safety.backup import (
    DEFAULT_BACKUP,
    BackupParams,
    Family,
    clearance,
    family,
    model_rates,
    rollout,
    turn_limit,
)
from formation.safety.backup_obstacles import plan_obstacle_clearance
from formation.safety.backup_reference import future_path, reference_poses, turning
from formation.safety.discs import arc_to_point, nearest_outside
from formation.safety.filter import smooth_candidate
from formation.safety.params import FilterParams
from formation.safety.predict import endpoints, model_state
from formation.supervisor.geometry import Geometry

if TYPE_CHECKING:
    from formation.safety.backup_filter import BackupState

__all__ = ["BACKUP", "BACKUP_STAGES", "FALLBACK", "NOMINAL", "SLIDE", "SMOOTH", "backup_inputs", "slide_candidate"]

#: Codes of :attr:`~formation.safety.backup_filter.BackupState.stage` (0-2 as the one-step filter's, 3: the
#: committed backup, 4: slide).
BACKUP_STAGES = ("nominal", "smooth", "fallback", "backup", "slide")
NOMINAL, SMOOTH, FALLBACK, BACKUP, SLIDE = BACKUP_NOMINAL, BACKUP_SMOOTH, BACKUP_FALLBACK, BACKUP_BACKUP, BACKUP_SLIDE


#: The profiles' segments :func:`formation.safety.backup.antiderivative` adds: every one, also where all are of
#: length 0 (a zero added), so that a follower's plan does not depend on the other scenarios it is evaluated
#: with (the sign of a zero included) and the compiled engine, one scenario at a time, gives the same bits.
EVERY_SEGMENT = ((True,) * 4, (True,) * 3)


@dataclass(frozen=True, eq=False)
class _Chain:
    """What one step of the chain works on (internal)."""

    dyn: Dynamics
    dt: float
    K: int
    accel: float
    alpha: float
    W: Array
    v_max: Array
    omega_max: Array
    fam: Family
    params: BackupParams
    obstacles: Obstacles | None = None
    vel_ref: Array | None = None
    #: With a turning reference: the distance from points (b, ..., 2) of scenarios ``idx`` to its path after
    #: the plans' last step, for ever (``(points, idx) -> (b, ...)``); ``None`` for a straight one.
    beyond: Any = None


def backup_inputs(g: Geometry, u_nom: Array, plant: Plant, state: BackupState,
                  params: BackupParams = DEFAULT_BACKUP,
                  k: int = 0) -> tuple[Array, IntArray, BoolArray, dict[str, Any]]:
    """One step of the backup filter: commands, stages, misses and the committed plans for the next step.

    Parameters
    ----------
    g : Geometry
    u_nom : (B, N, 2) the inner supervisor's commands
    plant : Plant
    state : BackupState
        Its committed plans (aligned with this step) and barriers.
    params : BackupParams
    k : int
        The step (its index from the start): where a turning reference is along its schedule.

    Returns
    -------
    u : (B, N, 2)
        Filtered commands (``u_nom``'s rows where the nominal was kept).
    stage : int8 (B, N)
    unmet : bool (B, N)
        Diagnostic (0 under the certificate): the input's endpoint is not the
        plan's, or is closer than the barrier to another robot's endpoint.
    plans : dict
        ``barrier`` and ``plan_*`` fields of the next state (shifted by a step).

    Notes
    -----
    A Python loop over the followers (the priority chain) and over at most
    four candidate first steps; everything inside is vectorised over the
    scenarios that still need a decision.
    """
    dyn, dt = plant.dynamics, plant.dt
    accel, alpha = model_rates(dyn)
    B, N = u_nom.shape[:2]
    K = state.plan_u.shape[2]
    # One slot more than a plan: the plans of the next step are the view [1:] (no second copy).
    P_all = np.empty((B, N, K + 2, 2))
    P = P_all[:, :, : K + 1]
    P[...] = state.plan_p
    U_all = np.empty((B, N, K + 1, 2))
    U = U_all[:, :, :K]
    U[...] = state.plan_u
    VB, BK, VM, S = state.plan_vb.copy(), state.plan_b.copy(), state.plan_vm.copy(), state.barrier.copy()
    OB = state.obstacle_barrier.copy()
    vel_ref = plant.u_ref[:, 0, None] * g.e[:, 0]  # straight: p_ref(k + n) = p_ref(k) + n dt v_ref e(theta_r)
    turns = turning(plant.u_ref, plant.schedule)
    beyond = None
    if not turns:
        P[:, 0] = g.p[:, 0, None, :] + (dt * np.arange(K + 1))[None, :, None] * vel_ref[:, None, :]
    else:  # along its schedule, then its path for ever after the plans' last step
        ref = reference_poses(g.q[:, 0], plant.u_ref, plant.schedule, dt, k, K)
        P[:, 0] = ref[..., :2]
        beyond = _beyond(plant, ref[:, -1], k + K)
    obstacles = plant.obstacles if plant.K else None
    ch = _Chain(dyn=dyn, dt=dt, K=K, accel=accel, alpha=alpha, W=turn_limit(plant.omega_max, dt),
                v_max=plant.v_max, omega_max=plant.omega_max,
                fam=family(g.q[:, 0, 2], plant.u_ref[:, 0], plant.v_max, params,
                           stop=obstacles is not None or turns, matched=not turns),
                params=params, obstacles=obstacles, vel_ref=vel_ref, beyond=beyond)
    s = params.barrier(plant.D)
    so = params.obstacle_barrier(plant.D)
    x = model_state(dyn, g.q, g.u_prev)
    u = u_nom.copy()
    stage = np.zeros((B, N), dtype=np.int8)
    smooth_p = FilterParams(L=params.L, max_turn_change=math.inf, max_speed_change=math.inf)
    passes = [(NOMINAL, True), (NOMINAL, False), (SLIDE, True), (SLIDE, False)]
    if params.smooth:
        passes.append((SMOOTH, False))
    if params.fallback:
        passes.append((FALLBACK, False))
    for i in range(1, N):
        others = np.r_[0:i, i + 1:N]
        parked = state.parked[:, i]
        retry = (parked < params.retry_after) | (parked % params.retry_every == 0)
        todo = np.flatnonzero(retry)
        wait = np.flatnonzero(~retry)
        e_nom = _first_step(ch, np.arange(B), x[:, i], u_nom[:, i])[0]
        for st, current in passes:
            if todo.size == 0:
                break
            Q, vQ = P[todo[:, None], others[None, :]], VB[todo[:, None], others[None, :]]
            req = S[todo[:, None], i, others[None, :]]
            wQ = _tails(ch, todo, VM[todo[:, None], others[None, :]])
            oreq = OB[todo, i]
            q = g.q[todo, i]
            if st == NOMINAL:
                u1 = u_nom[todo, i]
            elif st == SLIDE:
                rho = g.rho[todo, i][:, others]
                need = 2.0 * (req + params.tol) + (ch.v_max[todo, None] + vQ) * dt - rho
                need = np.maximum(need, rho + params.push * dt * (req + params.buffer - rho))
                u1 = slide_candidate(g.q[todo, i], x[todo, i], u_nom[todo, i], Q[:, :, 1], need, dt, ch, todo)
            elif st == SMOOTH:
                u1 = smooth_candidate(q, u_nom[todo, i], Q[:, :, 1], req, dt, smooth_p)[0]
            else:
                target = nearest_outside(e_nom[todo, :2], Q[:, :, 1], req + params.tol, toward=q[:, :2])
                u1 = arc_to_point(q, target, dt)
            choice = BK[todo, i] if current else None
            ok, res = _evaluate(ch, todo, x[todo, i], q, u1, choice, Q, vQ, req + params.tol,
                                (wQ, oreq + params.tol))
            if ok.any():
                idx = todo[ok]
                P[idx, i], U[idx, i], VB[idx, i], BK[idx, i], VM[idx, i] = (r[ok] for r in res[:5])
                raised = np.maximum(req[ok], np.minimum(s[idx, None], res[5][ok] - params.tol))
                S[idx[:, None], i, others[None, :]] = raised
                S[idx[:, None], others[None, :], i] = raised
                if obstacles is not None:
                    OB[idx, i] = np.maximum(oreq[ok], np.minimum(so[idx, None], res[7][ok] - params.tol))
                u[idx, i] = u1[ok] if st == NOMINAL else res[6][ok]
                stage[idx, i] = st
                todo = todo[~ok]
        todo = np.concatenate([todo, wait])
        stage[todo, i] = BACKUP
        if plant.uncertainty is not None and todo.size:  # the plan rolled out again from the state seen
            _reanchor(ch, todo, i, x[todo, i], g.q[todo, i], U[todo, i, 0], S[todo[:, None], i, others[None, :]],
                      (P, U, VB, BK, VM), others, OB[todo, i])
        u[todo, i] = U[todo, i, 0]
    unmet = _misses(dyn, x, u, P, S, plant)
    if obstacles is None and not turns:
        P_all[:, :, K + 1] = P[:, :, K] + (vel_ref * dt)[:, None, :]  # every plan ends matched
    else:  # matched, or at rest (row 0, the reference, is set again at the next step)
        P_all[:, :, K + 1] = P[:, :, K] + _tails(ch, np.arange(B), VM) * dt
    P_next = P_all[:, :, 1:]
    U_all[:, :, K, 0] = VM
    U_all[:, :, K, 1] = 0.0
    U_next = U_all[:, :, 1:]
    plans: dict[str, Any] = {"barrier": S, "plan_p": P_next, "plan_u": U_next, "plan_vb": VB, "plan_b": BK,
                             "plan_vm": VM, "obstacle_barrier": OB}
    return u, stage, unmet, plans


def slide_candidate(q: Array, x: Array, u_nom: Array, nxt: Array, R: Array, dt: float, ch: _Chain,
                    idx: IntArray) -> Array:
    """The nominal turn rate with the speed nearest to the nominal's that keeps the next step's distances.

    Within the limits: the control point moves by about ``v dt e(theta)``
    over the step, and each distance to another robot's next position
    ``nxt`` (b, m, 2) is at least its projection on ``n_j``, the unit vector
    from ``nxt_j`` to the follower now: ``|p + v dt e - nxt_j| >= r_j + v dt
    (n_j . e)``, ``r_j = |p - nxt_j|``. Requiring that to be ``>= R_j``
    bounds the speed alone. The speed is the nominal's clipped to
    the interval these bounds leave (to its lower end if they cross), then
    to the limits (and, for ``unicycle-accel``, this step's ramp). The
    caller asks ``R_j = 2 (s_ij + tol) + (v_max + v_j) dt - rho_j``: what the
    plan's clearance (:func:`formation.safety.backup.clearance`) needs of
    the first step. Under limits this slides
    along the barrier where the point-ahead candidate cannot (a follower
    just ahead of the reference keeps its pace and turns away).
    """
    p = q[:, :2]
    e = np.stack([np.cos(q[:, 2]), np.sin(q[:, 2])], axis=-1)
    d = p[:, None, :] - nxt
    r = np.hypot(d[..., 0], d[..., 1])
    n = d / np.maximum(r, 1e-12)[..., None]
    a = np.einsum("bmk,bk->bm", n, e) * dt  # |p + v dt e - nxt_j| >= r_j + a_j v
    rhs = R - r
    pos, neg = a > 1e-12, a < -1e-12
    lo = np.where(pos, rhs / np.where(pos, a, 1.0), -np.inf).max(axis=1)
    hi = np.where(neg, rhs / np.where(neg, a, 1.0), np.inf).min(axis=1)
    v = np.clip(u_nom[:, 0], lo, np.maximum(lo, hi))  # lo wins if the bounds cross
    vm = ch.v_max[idx]
    v = np.clip(v, -vm, vm)
    if x.shape[-1] > 3 and math.isfinite(ch.accel):
        v = np.clip(v, x[:, 3] - ch.accel * dt * (1.0 - 1e-9), x[:, 3] + ch.accel * dt * (1.0 - 1e-9))
    return np.stack([v, u_nom[:, 1]], axis=-1)


def _first_step(ch: _Chain, idx: IntArray, x: Array, u1: Array) -> tuple[Array, Array, Array]:
    """One step of followers in scenarios ``idx`` from states ``x`` (b, S) under commands ``u1`` (b, 2).

    Returns the pose after it (b, 3), the velocity applied over it (b, 2)
    and the command within the limits (b, 2), as the simulator computes them.
    """
    X = np.stack([x, x], axis=1)
    Uc = ch.dyn.clip(np.stack([np.zeros_like(u1), u1], axis=1), ch.v_max[idx], ch.omega_max[idx])
    vel = ch.dyn.velocity(X, Uc, ch.dt)[:, 1]
    x1 = ch.dyn.step(X, Uc, ch.dt)[:, 1]
    return x1[:, :3], vel, Uc[:, 1]


def _evaluate(ch: _Chain, idx: IntArray, x: Array, q: Array, u1: Array, choice: IntArray | None, Q: Array,
              vQ: Array, req: Array, world: tuple[Array, Array]) -> tuple[BoolArray, tuple[Any, ...]]:
    """Plans "one step of ``u1``, then a backup" for followers in scenarios ``idx``, checked against ``Q``.

    ``choice`` (b,): only that backup of the family (``None``: all of them).
    ``Q`` (b, m, K + 1, 2), ``vQ`` (b, m): the other robots' plans and speed
    bounds; ``req`` (b, m) the clearance each pair needs. ``world``: the
    other plans' tail velocities (b, m, 2) and the clearance needed from each
    obstacle (b, K), used with obstacles only. A plan is accepted
    if its backup is valid and its clearance from every other plan (and
    obstacle) is at least what it needs; of the accepted backups the one
    with the largest smallest margin is taken.

    Returns
    -------
    ok : bool (b,)
    (p, u, vb, b, vm, lb, uc, ob) :
        Of the chosen plan: positions (b, K + 1, 2), commands (b, K, 2), speed
        bound, family index, matched speed, clearance to each other robot
        (b, m), the first command within the limits (b, 2), and its clearance
        to each obstacle (b, K; empty without).
    """
    p1, vel1, uc = _first_step(ch, idx, x, u1)
    b = len(idx)
    # The first step alone: if its part of the clearance already fails, every backup after it does.
    d0 = q[:, None, :2] - Q[:, :, 0]
    d1 = p1[:, None, :2] - Q[:, :, 1]
    with np.errstate(invalid="ignore"):  # inf - inf (an unbounded speed): NaN, which fails the test below, as it must
        first = 0.5 * (np.hypot(d0[..., 0], d0[..., 1]) + np.hypot(d1[..., 0], d1[..., 1])
                       - (np.abs(vel1[:, 0])[:, None] + vQ) * ch.dt)
    live = np.flatnonzero((first >= req).all(axis=1))
    if live.size == b:
        ok_all, res_all = _evaluate_rollouts(ch, idx, q, p1, vel1, choice, Q, vQ, req, world)
        return ok_all, (*res_all[:6], uc, res_all[6])
    ok = np.zeros(b, dtype=bool)
    K = ch.K
    out: tuple[Any, ...] = (np.zeros((b, K + 1, 2)), np.zeros((b, K, 2)), np.zeros(b), np.zeros(b, dtype=np.int64),
                            np.zeros(b), np.zeros(Q.shape[:2]), uc, np.zeros(world[1].shape))
    if live.size == 0:
        return ok, out
    sub = None if choice is None else choice[live]
    ok_l, res = _evaluate_rollouts(ch, idx[live], q[live], p1[live], vel1[live], sub, Q[live], vQ[live], req[live],
                                   (world[0][live], world[1][live]))
    ok[live] = ok_l
    for k in range(6):
        out[k][live] = res[k]
    out[7][live] = res[6]
    return ok, out


def _evaluate_rollouts(ch: _Chain, idx: IntArray, q: Array, p1: Array, vel1: Array, choice: IntArray | None,
                       Q: Array, vQ: Array, req: Array,
                       world: tuple[Array, Array]) -> tuple[BoolArray, tuple[Any, ...]]:
    """:func:`_evaluate` after the first step: roll out the backups and check their clearance."""
    fam, r, Pc, vb, lb, margin, oc = _scored(ch, idx, q, p1, vel1, choice, Q, vQ, req, world)
    b = len(idx)
    best = np.argmax(margin, axis=1)
    rows = np.arange(b)
    ok = margin[rows, best] >= 0.0
    Uc = np.empty((b, ch.K, 2))
    Uc[:, 0] = vel1
    Uc[:, 1:] = r.u[rows, best]
    index = best if choice is None else choice
    return ok, (Pc[rows, best], Uc, vb[rows, best], index, fam.v_match[rows, best], lb[rows, best], oc[rows, best])


def _scored(ch: _Chain, idx: IntArray, q: Array, p1: Array, vel1: Array, choice: IntArray | None, Q: Array,
            vQ: Array, req: Array, world: tuple[Array, Array]) -> tuple[Any, ...]:
    """The backups (``choice``, or the family) rolled out after the first step, scored against the other plans.

    Returns the family, the rollout, the plans' positions (b, c, K + 1, 2), speed bounds (b, c), clearances to
    each other robot (b, c, m), smallest margins to ``req`` (b, c; ``-inf`` for a backup not valid) and to
    the obstacles (``world``: :func:`_evaluate`), and the clearances to each obstacle (b, c, K; empty without).
    """
    fam = ch.fam.take(idx, choice)
    r = rollout(p1, vel1, fam, ch.K - 1, ch.dt, ch.W[idx], ch.v_max[idx], ch.accel, ch.alpha, EVERY_SEGMENT)
    b, c = fam.heading.shape
    Pc = np.empty((b, c, ch.K + 1, 2))
    Pc[:, :, 0] = q[:, None, :2]
    Pc[:, :, 1:] = r.p
    vb = np.maximum(r.vb, np.abs(vel1[:, 0])[:, None])
    if ch.obstacles is None and ch.beyond is None:
        lb = clearance(Pc, vb, Q, vQ, ch.dt)
        margin = np.where(r.valid, (lb - req[:, None, :]).min(axis=-1), -np.inf)
        return fam, r, Pc, vb, lb, margin, np.zeros((b, c, 0))
    wP = _tails(ch, idx, fam.v_match)
    if ch.beyond is None:
        lb = clearance(Pc, vb, Q, vQ, ch.dt, (wP, world[0]))
    else:  # every plan ends at rest; the reference (column 0) goes on along its path
        lb = clearance(Pc, vb, Q, vQ, ch.dt)
        lb[:, :, 0] = np.minimum(lb[:, :, 0], ch.beyond(Pc[:, :, -1], idx))
    if ch.obstacles is None:
        margin = np.where(r.valid, (lb - req[:, None, :]).min(axis=-1), -np.inf)
        return fam, r, Pc, vb, lb, margin, np.zeros((b, c, 0))
    oc = plan_obstacle_clearance(Pc, vb, wP, ch.obstacles, ch.dt)
    worst = np.minimum((lb - req[:, None, :]).min(axis=-1), (oc - world[1][:, None, :]).min(axis=-1))
    return fam, r, Pc, vb, lb, np.where(r.valid, worst, -np.inf), oc


def _beyond(plant: Plant, ref_end: Array, k_end: int) -> Any:
    """The distance to a turning reference's path from step ``k_end`` on (pose ``ref_end`` (B, 3) there):
    :attr:`_Chain.beyond`."""

    return future_path(ref_end, plant.u_ref, plant.schedule, plant.dt, k_end).distance


def _tails(ch: _Chain, idx: IntArray, v_match: Array) -> Array:
    """The velocity plans with matched speeds ``v_match`` (b, ...) keep after their last step (b, ..., 2).

    A matched plan (``v_match != 0``) moves with the reference, ``v_ref e(theta_r)``, whichever of the
    two headings it holds; a stop backup (``v_match = 0``) rests (so does everything when ``v_ref = 0``).
    """
    assert ch.vel_ref is not None
    vel = ch.vel_ref[idx].reshape((len(idx),) + (1,) * (v_match.ndim - 1) + (2,))
    return np.asarray(np.where((v_match != 0.0)[..., None], vel, 0.0))


def _reanchor(ch: _Chain, idx: IntArray, i: int, x: Array, q: Array, u1: Array, req: Array,
              plans: tuple[Array, Array, Array, IntArray, Array], others: IntArray, oreq: Array) -> None:
    """Follower ``i``'s committed plan in scenarios ``idx``, rolled out again from the state seen (in place).

    Without uncertainty a committed plan starts where the robot is; with noise, disturbances or delays the
    robot is where its last plan's commands took its true state, which the plan does not know: played
    open loop, a matched plan's heading error makes the robot drift from it for ever (it stays in
    contact once there). Its first command, then the backup of the family with the largest smallest
    margin to the barriers ``req`` rolled out from where that step ends as seen (the same backup every
    step would restart its turn, and its speed while turning, at each step's heading error): kept
    whatever its clearance, so that the plan the others check against is where the robot is seen to go.
    """
    P, U, VB, BK, VM = plans
    Q = P[idx[:, None], others[None, :]]
    vQ = VB[idx[:, None], others[None, :]]
    p1, vel1, _ = _first_step(ch, idx, x, u1)
    world = (_tails(ch, idx, VM[idx[:, None], others[None, :]]), oreq)
    fam, r, Pc, vb, _, margin, _ = _scored(ch, idx, q, p1, vel1, None, Q, vQ, req, world)
    best = np.argmax(margin, axis=1)
    rows = np.arange(len(idx))
    ok = np.isfinite(margin[rows, best])
    at, best, rows = idx[ok], best[ok], rows[ok]
    P[at, i] = Pc[rows, best]
    U[at, i, 0] = vel1[ok]
    U[at, i, 1:] = r.u[rows, best]
    VB[at, i], BK[at, i], VM[at, i] = vb[rows, best], best, fam.v_match[rows, best]


def _misses(dyn: Dynamics, x: Array, u: Array, P: Array, S: Array, plant: Plant) -> BoolArray:
    """Followers whose applied input ends away from their plan's next position (1e-6 m) or inside a barrier."""
    E = endpoints(dyn, x, u, plant.v_max, plant.omega_max, plant.dt)[..., :2]
    off = np.hypot(*np.moveaxis(E - P[:, :, 1], -1, 0)) > 1e-6
    d = E[:, :, None] - E[:, None]
    close = np.hypot(d[..., 0], d[..., 1]) < S - 1e-9
    lower = np.tril(np.ones(close.shape[1:], dtype=bool), -1)
    miss = off | (close & lower[None]).any(axis=2)
    miss[:, 0] = False
    return np.asarray(miss)
