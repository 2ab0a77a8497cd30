"""The certificate at the start: which starts the backup filter covers, at which barrier, and which it cannot.

:func:`certify_start` chooses, down the priority chain, a committed backup
(:mod:`formation.safety.backup`) for every follower from its start state and
gives the barrier each pair keeps (``docs/safety.md``, "At the start").
:func:`start_status` reduces it to one word per scenario, the
``start_certificate`` of ``summary.json`` and of a sweep's rows
(:data:`START_STATUSES`), for every run whatever its supervisor: a start that
the backups' family cannot keep clear is reported, never re-drawn
(``infeasible`` says that this family fails, not that every input would: with
obstacles or a turning reference the stop backup, which cannot turn aside, is
often the only plan a follower ahead of the reference has).

The backups are rolled out a few scenarios at a time (the same values as
all at once, to the last bit). :func:`start_status` first sets apart the
starts whose every pair keeps ``s`` whichever backups are chosen, a bound
known without rolling out (:func:`formation.safety.start_bound.surely_certified`): with unbounded inputs
(the paper's robots) that is nearly every start, and only the others are
rolled out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.safety.backup import (
    DEFAULT_BACKUP,
    BackupParams,
    Family,
    clearance,
    family,
    model_rates,
    profiles,
    reference_plan,
    rollout,
    segments,
    turn_limit,
)
from formation.safety.backup_obstacles import plan_obstacle_clearance
from formation.safety.backup_reference import future_distance, reference_poses, turning
from formation.safety.backup_scope import check_plant, plant_problem
from formation.safety.start_bound import surely_certified

__all__ = ["START_STATUSES", "StartCertificate", "certify_start", "start_status", "status_words"]

#: What the certificate says of a start: ``certified`` (every pair's barrier is
#: ``s``), ``lowered`` (some pair's barrier is in ``[2D, s)``: it starts closer
#: than ``s``), ``infeasible`` (some pair's is below ``2D``: no backup within the
#: limits keeps that pair out of contact; the start is counted apart), ``none``
#: (not certified: a turning reference, a robot model the backups do not cover, or backup plans longer
#: than :data:`~formation.safety.backup.MAX_PLAN_STEPS` steps).
START_STATUSES = ("certified", "lowered", "infeasible", "none")


@dataclass(frozen=True, eq=False)
class StartCertificate:
    """What :func:`certify_start` found for each scenario of a plant.

    Attributes
    ----------
    barrier : (B, N, N)
        The barrier of each pair, ``s_ij(0) = min(s, bound)`` where ``bound``
        is the clearance of the committed backups chosen at the start
        (symmetric; the diagonal is ``inf``). ``s`` for every pair whose
        backups keep ``s``; lower for a pair that starts closer than ``s``
        (or cannot be kept at ``s`` within the limits): the shrinking
        barrier. The filter keeps ``rho_ij(t) >= s_ij(0)`` at every instant.
    infeasible : bool (B,)
        Some pair's barrier is below ``2D``: the certificate cannot exclude a
        contact (no backup of some follower, given the backups of the robots
        above it, keeps it ``2D`` from them). Counted apart, never re-drawn.
    lowered : bool (B,)
        Some pair's barrier is below ``s`` (but not below ``2D`` unless
        infeasible).
    plan_p, plan_u, plan_vb, plan_b, plan_vm :
        The committed backups: positions (B, N, K + 1, 2), commands
        (B, N, K, 2), speed bounds (B, N), family index (B, N), matched
        speeds (B, N); row 0 is the reference's motion.
    obstacle_barrier : (B, N, K)
        The clearance each follower's backup keeps from each obstacle,
        ``min(D + margin, clearance - tol)`` (row 0 ``inf``); below ``D``
        makes the start infeasible. (B, N, 0) without obstacles.
    """

    barrier: Array
    infeasible: BoolArray
    lowered: BoolArray
    plan_p: Array
    plan_u: Array
    plan_vb: Array
    plan_b: IntArray
    plan_vm: Array
    obstacle_barrier: Array


#: Scenarios rolled out at once: about this many values in each (b, c, K + 1) array, so that they stay in
#: the processor's cache (a few times faster than the whole batch at once, for the same values).
_CHUNK_VALUES = 1 << 17


def certify_start(plant: Plant, params: BackupParams = DEFAULT_BACKUP) -> StartCertificate:
    """The certificate at ``t = 0``: committed backups for every follower, and the barrier each pair keeps.

    Down the priority chain, follower ``i`` takes, of its backups from its
    start state, the one with the largest clearance (:func:`clearance`) from
    the reference's motion and the backups already chosen by the followers
    above it; its barrier to each of them is ``min(s, clearance - tol)``.
    A scenario whose barriers are all ``s`` is certified at ``s``; one with
    some barrier in ``[2D, s)`` is certified at the lowered barrier; one with
    some barrier below ``2D`` is *infeasible*: the certificate cannot exclude
    a contact from this start. This is conservative (a larger family, or
    other choices above, might save such a start), but never optimistic:
    whatever it certifies, the filter keeps.

    Raises
    ------
    ValueError
        For a turning reference (``u_ref[:, 1] != 0``: matched backups
        assume a straight one), a robot model other than ``unicycle`` and
        ``unicycle-accel``, or plans longer than
        :data:`~formation.safety.backup.MAX_PLAN_STEPS` steps.
    """
    check_plant(plant)
    B, N, K = plant.B, plant.N, params.steps(plant)
    plans = (np.zeros((B, N, K + 1, 2)), np.zeros((B, N, K, 2)), np.zeros((B, N)), np.zeros((B, N), dtype=np.int64),
             np.zeros((B, N)))
    barrier, obstacle = _chain(plant, params, K, plans)
    infeasible, lowered = _flags(barrier, plant.D, params.barrier(plant.D), obstacle, params.obstacle_barrier(plant.D))
    plan_p, plan_u, plan_vb, plan_b, plan_vm = plans
    return StartCertificate(barrier=barrier, infeasible=infeasible, lowered=lowered, plan_p=plan_p,
                            plan_u=plan_u, plan_vb=plan_vb, plan_b=plan_b, plan_vm=plan_vm, obstacle_barrier=obstacle)


def _chain(plant: Plant, params: BackupParams, K: int, plans: tuple[np.ndarray, ...] | None,
           chunk: int | None = None) -> tuple[Array, Array]:
    """The barriers (B, N, N) and obstacle barriers (B, N, K) of :func:`certify_start` with ``K``-step plans,
    ``chunk`` scenarios at a time.

    With obstacles the family has its stop backup too, and a backup is scored by its smallest margin to
    the pairs' barrier ``s`` and to the obstacle barrier ``D + margin``
    (:func:`~formation.safety.backup_obstacles.plan_obstacle_clearance`).

    ``plans`` (``plan_p``, ``plan_u``, ``plan_vb``, ``plan_b``, ``plan_vm``,
    zeros) receive the committed backups, or ``None`` where only the
    barriers are needed. Every scenario's values are those of the whole
    batch at once: the operations are per scenario, and the profiles'
    segments are chosen for the whole batch (:func:`~formation.safety.backup.segments`).
    """
    dt = plant.dt
    accel, alpha = model_rates(plant.dynamics)
    B, N = plant.B, plant.N
    s = params.barrier(plant.D)
    so = params.obstacle_barrier(plant.D)
    obstacles = plant.obstacles if plant.K else None
    W = turn_limit(plant.omega_max, dt)
    vel, q0, u_ref, v_max = plant.initial_velocity(), plant.q0, plant.u_ref, plant.v_max
    turns = turning(u_ref, plant.schedule)
    fam = family(q0[:, 0, 2], u_ref[:, 0], v_max, params, stop=obstacles is not None or turns, matched=not turns)
    vel_ref = u_ref[:, 0, None] * np.stack([np.cos(q0[:, 0, 2]), np.sin(q0[:, 0, 2])], axis=-1)
    used: list[tuple[tuple[bool, ...], tuple[bool, ...]] | None] = [None]
    for i in range(1, N):
        Tw, _, Tv, _ = profiles(q0[:, i], vel[:, i], fam, W, accel, alpha)
        used.append((segments(Tw), segments(Tv)))
    if chunk is None:
        chunk = max(1, _CHUNK_VALUES // (fam.heading.shape[1] * (K + 1)))
    barrier = np.full((B, N, N), np.inf)
    obstacle = np.full((B, N, plant.K if obstacles is not None else 0), np.inf)
    for lo in range(0, B, chunk):
        sl = slice(lo, min(lo + chunk, B))
        b = sl.stop - sl.start
        rows = np.arange(b)
        f = Family(fam.heading[sl], fam.v_match[sl], fam.v_turn[sl], None if fam.stop is None else fam.stop[sl])
        tails = np.zeros((b, N, 2))
        tails[:, 0] = vel_ref[sl]
        if plans is None:
            plan_p, plan_vb = np.zeros((b, N, K + 1, 2)), np.zeros((b, N))
        else:
            plan_p, plan_u, plan_vb, plan_b, plan_vm = (a[sl] for a in plans)
            plan_u[:, 0] = u_ref[sl, None, :]
            plan_vm[:, 0] = u_ref[sl, 0]
        beyond = None
        if not turns:
            plan_p[:, 0] = reference_plan(q0[sl, 0], u_ref[sl], K, dt)
            plan_vb[:, 0] = np.abs(u_ref[sl, 0])
        else:  # along its schedule; every follower's plan ends at rest, checked against its path for ever after
            ref = reference_poses(q0[sl, 0], u_ref[sl], plant.schedule, dt, 0, K)
            plan_p[:, 0] = ref[..., :2]
            plan_vb[:, 0] = reference_speed(u_ref[sl], plant.schedule)
            beyond = (ref[:, -1], u_ref[sl])
        s_ = s[sl, None, None]
        for i in range(1, N):
            r = rollout(q0[sl, i], vel[sl, i], f, K, dt, W[sl], v_max[sl], accel, alpha, used[i])
            vb = np.maximum(r.vb, np.abs(vel[sl, i, 0])[:, None])
            w = np.where((f.v_match != 0.0)[..., None], vel_ref[sl, None, :], 0.0)  # matched or at rest
            if obstacles is None and beyond is None:
                lb = clearance(r.p, vb, plan_p[:, :i], plan_vb[:, :i], dt)  # (b, c, i)
            elif beyond is None:
                lb = clearance(r.p, vb, plan_p[:, :i], plan_vb[:, :i], dt, (w, tails[:, :i]))
            else:  # at rest for ever after, against the reference's path for ever after
                lb = clearance(r.p, vb, plan_p[:, :i], plan_vb[:, :i], dt)
                lb[:, :, 0] = np.minimum(lb[:, :, 0], future_distance(r.p[:, :, -1], beyond[0], beyond[1],
                                                                      plant.schedule, dt, K))
            worst = (lb - s_).min(axis=-1)
            if obstacles is not None:
                oc = plan_obstacle_clearance(r.p, vb, w, obstacles, dt)  # (b, c, K)
                worst = np.minimum(worst, (oc - so[sl, None, None]).min(axis=-1))
            score = np.where(r.valid, worst, -np.inf)
            best = np.argmax(score, axis=1)
            if not np.isfinite(score[rows, best]).all():  # no valid backup at all: the least bad one
                best = np.where(np.isfinite(score[rows, best]), best, np.argmax(worst, axis=1))
            plan_p[:, i], plan_vb[:, i] = r.p[rows, best], vb[rows, best]
            if plans is not None:
                plan_u[:, i], plan_b[:, i], plan_vm[:, i] = r.u[rows, best], best, f.v_match[rows, best]
            valid = r.valid[rows, best][:, None]
            got = np.where(valid, lb[rows, best], -np.inf)  # (b, i)
            bar = np.clip(np.minimum(s_[:, 0], got - params.tol), 0.0, None)
            barrier[sl, i, :i] = bar
            barrier[sl, :i, i] = bar
            if obstacles is not None:
                tails[:, i] = w[rows, best]
                obstacle[sl, i] = np.clip(np.minimum(so[sl, None], np.where(valid, oc[rows, best], -np.inf)
                                                     - params.tol), 0.0, None)
    return barrier, obstacle


def reference_speed(u_ref: Array, schedule: Array | None) -> Array:
    """The reference's largest speed ``|v|`` (B,) over its input and every change of its schedule."""
    v = np.abs(np.asarray(u_ref)[:, 0])
    if schedule is not None and len(schedule):
        v = np.maximum(v, float(np.max(np.abs(schedule[:, 1]))))
    return np.asarray(v)


def _flags(barrier: Array, D: Array, s: Array, obstacle: Array, so: Array) -> tuple[BoolArray, BoolArray]:
    """``infeasible`` and ``lowered`` (B,) of the barriers (B, N, N): some pair's below ``2D``, below ``s``; or
    some obstacle barrier (B, N, K) below ``D``, below ``so = D + margin``."""
    N = barrier.shape[1]
    off = ~np.eye(N, dtype=bool)
    low = np.where(off[None], barrier, np.inf)
    infeasible = (low < 2.0 * D[:, None, None]).any(axis=(1, 2))
    lowered = (low < s[:, None, None]).any(axis=(1, 2))
    if obstacle.size:
        infeasible |= (obstacle < D[:, None, None]).any(axis=(1, 2))
        lowered |= (obstacle < so[:, None, None]).any(axis=(1, 2))
    return np.asarray(infeasible, dtype=bool), np.asarray(lowered, dtype=bool)


def status_words(infeasible: BoolArray, lowered: BoolArray) -> np.ndarray:
    """The :data:`START_STATUSES` word of each scenario (object array) from a :class:`StartCertificate`'s flags."""
    word = np.where(infeasible, "infeasible", np.where(lowered, "lowered", "certified"))
    return np.asarray(word, dtype=object)


def start_status(plant: Plant, params: BackupParams = DEFAULT_BACKUP) -> np.ndarray:
    """One of :data:`START_STATUSES` for each scenario of ``plant`` (B,), from :func:`certify_start`.

    ``none`` for every scenario of a plant the backups do not cover, or
    whose plans would be longer than
    :data:`~formation.safety.backup.MAX_PLAN_STEPS` steps
    (:func:`~formation.safety.backup_scope.plant_problem`: the certificate is not
    computed; a backup filter refuses such a plant). With unbounded inputs, no obstacle
    and a straight reference the certificate holds for every start without
    contact; it matters under actuator and acceleration limits (``v_max``,
    ``omega_max``, ``unicycle-accel``), among obstacles and behind a turning
    reference, where a start may be ``infeasible`` for the family of backups
    alone (a follower ahead of the reference, in its lane).

    The words are :func:`certify_start`'s; the starts that
    :func:`~formation.safety.start_bound.surely_certified` settles are ``certified`` without rolling out
    their backups, the others are rolled out (barriers only, with the whole
    batch's horizon).
    """
    if plant_problem(plant, params) is not None:  # not covered, or plans longer than MAX_PLAN_STEPS
        return np.full(plant.B, "none", dtype=object)
    K = params.steps(plant)
    word = np.full(plant.B, "certified", dtype=object)
    # The bound knows no obstacles and no turning reference: with them every start is rolled out.
    plain = not plant.K and not turning(plant.u_ref, plant.schedule)
    rest = np.flatnonzero(~surely_certified(plant, params, K)) if plain else np.arange(plant.B)
    if rest.size:
        sub = plant.take(rest)
        barrier, obstacle = _chain(sub, params, K, None)
        word[rest] = status_words(*_flags(barrier, sub.D, params.barrier(sub.D), obstacle,
                                          params.obstacle_barrier(sub.D)))
    return word

