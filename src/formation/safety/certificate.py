"""The certificate at the start: which starts the backup filter covers, at which barrier, and which it cannot.

:func:`certify_start` chooses, down the priority chain, a committed backup
(:mod:`formation.safety.backup`) for every follower from its start state and
gives the barrier each pair keeps (``docs/safety.md``, "At the start").
:func:`start_status` reduces it to one word per scenario, the
``start_certificate`` of ``summary.json`` and of a sweep's rows
(:data:`START_STATUSES`), for every run whatever its supervisor: a start that
no input within the limits can keep clear is reported, never re-drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.safety.backup import (
    DEFAULT_BACKUP,
    BackupParams,
    check_plant,
    clearance,
    family,
    model_rates,
    reference_plan,
    rollout,
    turn_limit,
)

__all__ = ["START_STATUSES", "StartCertificate", "certify_start", "start_status"]

#: What the certificate says of a start: ``certified`` (every pair's barrier is
#: ``s``), ``lowered`` (some pair's barrier is in ``[2D, s)``: it starts closer
#: than ``s``), ``infeasible`` (some pair's is below ``2D``: no backup within the
#: limits keeps that pair out of contact; the start is counted apart), ``none``
#: (not certified: a turning reference or a robot model the backups do not cover).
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
    """

    barrier: Array
    infeasible: BoolArray
    lowered: BoolArray
    plan_p: Array
    plan_u: Array
    plan_vb: Array
    plan_b: IntArray
    plan_vm: Array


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
        assume a straight one) or a robot model other than ``unicycle`` and
        ``unicycle-accel``.
    """
    check_plant(plant)
    dyn, dt = plant.dynamics, plant.dt
    accel, alpha = model_rates(dyn)
    B, N = plant.B, plant.N
    K = params.steps(plant)
    s = params.barrier(plant.D)
    W = turn_limit(plant.omega_max, dt)
    vel = plant.initial_velocity()
    q0 = plant.q0
    fam = family(q0[:, 0, 2], plant.u_ref[:, 0], plant.v_max, params)
    plan_p = np.zeros((B, N, K + 1, 2))
    plan_u = np.zeros((B, N, K, 2))
    plan_vb = np.zeros((B, N))
    plan_b = np.zeros((B, N), dtype=np.int64)
    plan_vm = np.zeros((B, N))
    plan_p[:, 0] = reference_plan(q0[:, 0], plant.u_ref, K, dt)
    plan_u[:, 0] = plant.u_ref[:, None, :]
    plan_vb[:, 0] = np.abs(plant.u_ref[:, 0])
    plan_vm[:, 0] = plant.u_ref[:, 0]
    barrier = np.full((B, N, N), np.inf)
    rows = np.arange(B)
    for i in range(1, N):
        r = rollout(q0[:, i], vel[:, i], fam, K, dt, W, plant.v_max, accel, alpha)
        vb = np.maximum(r.vb, np.abs(vel[:, i, 0])[:, None])
        lb = clearance(r.p, vb, plan_p[:, :i], plan_vb[:, :i], dt)  # (B, c, i)
        score = np.where(r.valid, (lb - s[:, None, None]).min(axis=-1), -np.inf)
        best = np.argmax(score, axis=1)
        if not np.isfinite(score[rows, best]).all():  # no valid backup at all: the least bad one
            best = np.where(np.isfinite(score[rows, best]), best,
                            np.argmax((lb - s[:, None, None]).min(axis=-1), axis=1))
        plan_p[:, i], plan_u[:, i] = r.p[rows, best], r.u[rows, best]
        plan_vb[:, i], plan_b[:, i] = vb[rows, best], best
        plan_vm[:, i] = fam.v_match[rows, best]
        got = np.where(r.valid[rows, best][:, None], lb[rows, best], -np.inf)  # (B, i)
        bar = np.clip(np.minimum(s[:, None], got - params.tol), 0.0, None)
        barrier[:, i, :i] = bar
        barrier[:, :i, i] = bar
    off = ~np.eye(N, dtype=bool)
    low = np.where(off[None], barrier, np.inf)
    infeasible = np.asarray((low < 2.0 * plant.D[:, None, None]).any(axis=(1, 2)), dtype=bool)
    lowered = np.asarray((low < s[:, None, None]).any(axis=(1, 2)), dtype=bool)
    return StartCertificate(barrier=barrier, infeasible=infeasible, lowered=lowered, plan_p=plan_p,
                            plan_u=plan_u, plan_vb=plan_vb, plan_b=plan_b, plan_vm=plan_vm)


def start_status(plant: Plant, params: BackupParams = DEFAULT_BACKUP) -> np.ndarray:
    """One of :data:`START_STATUSES` for each scenario of ``plant`` (B,), from :func:`certify_start`.

    ``none`` for every scenario of a plant the backups do not cover
    (:func:`~formation.safety.backup.check_plant`). With unbounded inputs the
    certificate holds for every start without contact; it matters under
    actuator and acceleration limits (``v_max``, ``omega_max``,
    ``unicycle-accel``).
    """
    try:
        check_plant(plant)
    except ValueError:
        return np.full(plant.B, "none", dtype=object)
    cert = certify_start(plant, params)
    word = np.where(cert.infeasible, "infeasible", np.where(cert.lowered, "lowered", "certified"))
    return np.asarray(word, dtype=object)
