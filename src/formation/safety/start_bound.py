"""Starts the certificate at ``t = 0`` certifies for sure, known without rolling out a backup.

:func:`formation.safety.certificate.start_status` asks :func:`surely_certified`
first and rolls out the backups (:func:`formation.safety.certificate.certify_start`)
only of the starts it does not settle. With unbounded inputs (the paper's
robots: every backup turns within two steps) it settles nearly every random
start, and the start certificate costs little against a run.

**The bound.** Let ``Lambda_i(n) = p_i(0) + n dt v_ref e(theta_r)`` be the
line of the matched motion from robot ``i``'s start (the reference's own
plan is on its line, to rounding). Take backup ``b`` of follower ``i`` as
:func:`~formation.safety.backup.rollout` computes it, and ``C`` the number
of its steps ``m < K`` that start before its turn and speed profiles end
(``t_m < T_end``). Any step moves the robot by ``|v_m sinc| dt <= max|Vv| dt``
(a step's command is the average of the piecewise-linear speed profile over
the step, ``|sinc| <= 1``) and the line by ``|v_ref| dt``. A step after
``T_end`` moves it by exactly ``v_match dt e(h)``, ``h = theta_i + Th`` the
heading the rollout has turned to: past the profiles' last breakpoint the
antiderivative adds the same terms at every time, so ``omega_m = 0`` and
the speed is the slope ``v_match`` (to rounding). So for any ``M`` in
``[C, K]``

    |p_ib(n) - Lambda_i(n)| <= E_ib = M (max|Vv| + |v_ref|) dt + (K - M) dt |v_match e(h) - v_ref e_r|

(the second term is 0 to rounding when the backup ends matched). Two lines
keep their start distance ``d_ij(0)``, so :func:`~formation.safety.backup.clearance`
of any plans of ``i`` and ``j`` is at least ``d_ij(0) - E_i - E_j - (vb_i +
vb_j) dt / 2``, ``E`` and ``vb`` the largest over the backups the chain may
commit: its valid ones, since it commits a valid one whenever a robot has
one. If that is at least ``s + tol`` for every pair, with an allowance for
rounding (``1e-11 (K + 1)`` times the scenario's length scale, a thousand
times the rounding of the rollouts), and every follower has a valid backup,
then every barrier of :func:`~formation.safety.certificate.certify_start` is
``s`` whichever backups the chain chooses: the start is ``certified``.

Two passes: a coarse one over every start (``M = K`` for every backup, and
the profiles of one backup per follower, to know that it has a valid one)
and the exact ``C`` and ``h`` of every backup for the starts the first
leaves open.
"""

from __future__ import annotations

import numpy as np

from formation.kinematics import Array, BoolArray, wrap_angle
from formation.plant import Plant
from formation.safety.backup import (
    DEFAULT_BACKUP,
    BackupParams,
    Family,
    antiderivative,
    family,
    is_valid,
    model_rates,
    speed_profile,
    turn_limit,
    turn_profile,
)
from formation.safety.backup_scope import check_plant

__all__ = ["surely_certified"]


def surely_certified(plant: Plant, params: BackupParams = DEFAULT_BACKUP, K: int | None = None) -> BoolArray:
    """Starts that :func:`~formation.safety.certificate.certify_start` certifies at ``s``, for sure (B,): a
    straight reference without a schedule and no obstacles (the module docstring's lines).

    ``True``: every pair keeps ``s`` whichever backups the chain commits
    (the module docstring's bound). ``False`` claims nothing (roll out).
    ``K``: the plans' steps (default :meth:`BackupParams.steps` of ``plant``;
    a part of a batch takes the batch's).

    Raises
    ------
    ValueError
        For what the backups do not cover (:func:`~formation.safety.backup_scope.check_plant`).
    """
    check_plant(plant)
    K = params.steps(plant) if K is None else K
    sure = _bound(plant, params, K, fine=False)
    rest = np.flatnonzero(~sure)
    if rest.size:
        sure[rest] = _bound(plant.take(rest), params, K, fine=True)
    return sure


def _bound(plant: Plant, params: BackupParams, K: int, fine: bool) -> BoolArray:
    """The bound of the module docstring; ``fine``: with every backup's profiles, else with backup 0's only.

    Every follower and backup at once: arrays (B, N - 1, c) for the backups'
    figures, (B, N, N) for the pairs.
    """
    dt, N = plant.dt, plant.N
    q0, v_ref = plant.q0, plant.u_ref[:, 0]
    rest = np.abs(plant.initial_velocity()[:, 1:, 0])[:, :, None]  # (B, F, 1)
    fam = family(q0[:, 0, 2], v_ref, plant.v_max, params)
    speed = np.abs(v_ref)
    cols = slice(None) if fine else slice(0, 1)
    E, fast, may = backup_stray(plant, fam, K, cols)  # (B, F, c) or (B, F, 1)
    ok: BoolArray = np.all(np.any(may, axis=2), axis=1)  # every follower has a valid backup (coarse: its backup 0)
    if not fine:  # the others with M = K; any of them may be committed
        fast_k = np.maximum(np.maximum(rest, np.abs(fam.v_turn[:, None, 1:])), np.abs(fam.v_match[:, None, 1:]))
        E = np.concatenate([E, K * dt * (fast_k + speed[:, None, None])], axis=2)
        fast = np.concatenate([fast, fast_k], axis=2)
        may = np.concatenate([may, np.ones(fast_k.shape, dtype=bool)], axis=2)
    # E_i and vb_i over the backups follower i may commit (-inf where none); the reference's own
    stray = np.concatenate([np.zeros((plant.B, 1)), np.where(may, E, -np.inf).max(axis=2)], axis=1)  # (B, N)
    vb = np.concatenate([speed[:, None], np.where(may, np.maximum(fast, rest), -np.inf).max(axis=2)], axis=1)
    top = np.maximum(speed, np.where(may, fast, -np.inf).max(axis=(1, 2)))  # the largest speed of any plan
    x, y = q0[:, :, 0], q0[:, :, 1]
    scale = 1.0 + np.maximum(np.abs(x).max(axis=1), np.abs(y).max(axis=1)) + K * dt * (top + speed)
    need = params.barrier(plant.D) + params.tol + 1e-11 * (K + 1) * scale
    i, j = np.tril_indices(N, -1)  # every pair i > j
    d0 = np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j])
    gap = d0 - stray[:, i] - stray[:, j] - 0.5 * (vb[:, i] + vb[:, j]) * dt
    return ok & (gap >= need[:, None]).all(axis=1)


def backup_stray(plant: Plant, fam: Family, K: int, cols: slice) -> tuple[Array, Array, BoolArray]:
    """``E_ib`` of the module docstring, ``max|Vv|`` and validity of the backups ``cols`` of every follower.

    Arrays (B, N - 1, c), c the backups in ``cols``. The profiles are
    :func:`~formation.safety.backup.rollout`'s for ``fam`` (``family`` of
    the plant), element by element the same formulas as the rollouts' (b, c) ones.
    """
    dt = plant.dt
    accel, alpha = model_rates(plant.dynamics)
    W = turn_limit(plant.omega_max, dt)[:, None, None]
    vel, q0, v_ref = plant.initial_velocity()[:, 1:, None, :], plant.q0, plant.u_ref[:, 0, None, None]
    head, vm, vt = fam.heading[:, None, cols], fam.v_match[:, None, cols], fam.v_turn[:, None, cols]
    shape = np.broadcast_shapes(vel.shape[:3], head.shape)
    head, vm, vt = (np.broadcast_to(a, shape) for a in (head, vm, vt))
    v0 = np.broadcast_to(vel[..., 0] * 1.0, shape)
    heading0 = q0[:, 1:, None, 2]
    Tw, Vw = turn_profile(np.clip(vel[..., 1], -W, W) * 1.0, wrap_angle(head - heading0), W, alpha)
    Tv, _ = speed_profile(v0, vt, vm, Tw[..., -1], accel)
    valid = is_valid(Tw, Tv, vm, K, dt, plant.v_max[:, None, None])
    fast = np.maximum(np.maximum(np.abs(v0), np.abs(vt)), np.abs(vm))  # max |Vv|
    tk = np.asarray(dt * np.arange(K + 1), dtype=np.float64)  # the rollouts' step times
    C = np.searchsorted(tk[:K], np.maximum(Tw[..., -1], Tv[..., -1]), side="left")  # the steps before the end
    h = heading0 + antiderivative(Tw, Vw, tk[K:])[..., 0]  # the heading after the turn
    th = q0[:, 0, 2, None, None]
    off = np.abs(vm * np.cos(h) - v_ref * np.cos(th)) + np.abs(vm * np.sin(h) - v_ref * np.sin(th))  # >= 2-norm
    E = C * dt * (fast + np.abs(v_ref)) + np.where(C < K, (K - C) * dt * off, 0.0)
    return E, fast, valid
