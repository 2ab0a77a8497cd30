"""Backup manoeuvres within the limits: their family, their exact rollout, and the clearance between plans.

The pieces of the backup filter (:mod:`formation.safety.backup_filter`,
``docs/safety.md``, "Under actuator and acceleration limits"), all batched:

* :class:`BackupParams`: the filter's parameters (:data:`DEFAULT_BACKUP`).
* :func:`family`: the backups of every scenario. A backup turns to a
  *matched* heading (the reference's, ``theta_r``, or its opposite) at a
  constant speed ``v_turn`` and ends at ``v_match`` (``+v_ref`` or
  ``-v_ref``) with ``omega = 0``: a matched robot moves with the velocity
  ``v_ref e(theta_r)`` of a straight-moving reference, so the distances
  between matched robots (and to the reference) stay constant for ever.
  ``v_turn = v_match + k v_ref`` for ``k`` in :attr:`BackupParams.offsets`.
* :func:`rollout`: the commands and positions of backups from a state,
  step by step as the simulator will compute them. The turn rate and speed
  follow continuous piecewise-linear profiles ``omega(t)``, ``v(t)`` with
  ``|omega| <= omega_max``, ``|d omega/dt| <= alpha``, ``|v| <= v_max``,
  ``|dv/dt| <= accel``; the command of each step is the profile's average
  over the step (from the profile's exact antiderivative), so consecutive
  commands differ by at most ``alpha dt`` and ``accel dt`` and
  ``unicycle-accel`` realises them exactly, and the heading turns by exactly
  the profile's area (the matched heading, to rounding).
* :func:`clearance`: a lower bound on the distance between two plans at
  *every* instant (not only at steps): with ``d_n`` the distances at steps
  and ``V`` a bound on the two speeds, ``rho(t) >= (d_n + d_n+1 - V dt) / 2``
  on step ``n`` (each point moves at most ``|v| dt`` along its arc). After
  the horizon both plans are matched and the distance is constant.
* what the backups cover, and the one line a scenario is refused with, is in
  :mod:`formation.safety.backup_scope`.

The certificate at ``t = 0`` that uses them is in
:mod:`formation.safety.certificate`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from formation.contract import BACKUP_SHY
from formation.dynamics import Dynamics, Unicycle, UnicycleAccel
from formation.errors import count_text
from formation.kinematics import Array, BoolArray, IntArray, step, wrap_angle
from formation.plant import Plant
from formation.schema import Count, Flag, Floats, NonNegative, Params, Positive, PositiveOrInf, Says, param

__all__ = [
    "DEFAULT_BACKUP",
    "MAX_PLAN_STEPS",
    "BackupParams",
    "Family",
    "Rollout",
    "antiderivative",
    "clearance",
    "family",
    "is_valid",
    "model_rates",
    "profiles",
    "reference_plan",
    "rollout",
    "segments",
    "speed_profile",
    "tail_distance",
    "too_long",
    "turn_limit",
    "turn_profile",
]

#: Profiles are designed with rates this much below the limits, so rounding never exceeds them.
_SHY = BACKUP_SHY

#: Most steps ``K`` of a backup plan (the horizon over ``dt``). Every plan, and the start certificate of
#: every run, is rolled out over ``K`` steps: about 1 kB of memory per step for three robots while a
#: start is rolled out (100 MB and 0.4 s at the limit), 32 bytes per step and robot for the committed
#: plans of each scenario of a batch. The paper's robots need 173 (``dt = 0.01``); tiny
#: ``omega_max`` or ``alpha``, a tiny ``dt`` or a long ``horizon`` need more. Change it from Python if
#: you have the memory.
MAX_PLAN_STEPS = 100_000


class BackupParams(Params):
    """Parameters of :class:`formation.safety.BackupFilter` (``[supervisor.backup]``; defaults :data:`DEFAULT_BACKUP`).

    ``docs/safety.md`` ("Under actuator and acceleration limits") gives the
    design; each field's text is in the parameter tables of
    ``docs/scenarios.md``.
    """

    table: ClassVar[str] = "supervisor.backup"

    margin: NonNegative = param(
        1.0, "m", "The barrier is s = 2D + margin between control points (7 m for the paper's robots, as the "
        "one-step filter's), and D + margin from a control point to an obstacle (4 m).", says=Says("a margin"),
    )
    horizon: Positive | None = param(
        None, "s", "Length of every committed plan. Omitted: pi / omega_max + 3 omega_max / alpha + 0.15 s, enough "
        "to stop turning and turn by pi (1.72 s for omega_max = 2 without an acceleration limit, 3.22 s with "
        "alpha = 4). Backups not matched by the end of the horizon are not accepted. At most 100,000 steps "
        "(horizon / sim.dt, formation.safety.backup.MAX_PLAN_STEPS): a +backup scenario with longer plans is refused.",
    )
    offsets: Floats = param(
        (0.0, 1.0, -1.0), "", "Speeds while turning, v_turn = v_match + k v_ref for each k (clipped to v_max): with "
        "the two matched headings the family has 2 len(offsets) backups (turning in place, at the matched speed, "
        "at twice it or backwards).",
    )
    smooth: Flag = param(
        True, "", "Also try the one-step filter's smooth candidate as the first step when the nominal one has no "
        "safe backup (accepted only with a backup, like the nominal).",
    )
    fallback: Flag = param(
        True, "", "Also try the one-step filter's exact fallback arc (clipped to the limits) as the first step "
        "when the nominal one has no safe backup (accepted only with a backup).",
    )
    L: Positive = param(0.5, "m", "Point ahead of the smooth candidate.")
    push: NonNegative = param(
        1.0, "1/s", "The slide candidate asks each distance within buffer of its barrier to grow at push (s_ij + "
        "buffer - rho) over the step, so that a follower resting at the barrier moves out to where a turn can be "
        "certified (0 turns it off).",
    )
    buffer: NonNegative = param(1.0, "m", "Distance from the barrier within which the slide candidate pushes out.")
    escape_after: PositiveOrInf = param(
        2.0, "s", "The escape rule: a follower filtered this long in a row, or filtered at all while its distance "
        "to its place has not shrunk by 0.1 m for this long (and is above 0.5 m), takes VR tracking towards its "
        "place as its nominal for escape_for seconds, instead of the inner supervisor's command. Safety does not "
        "depend on the nominal; inf turns the rule off.",
    )
    escape_for: PositiveOrInf = param(6.0, "s", "How long the escape rule's VR-tracking nominal lasts.")
    retry_after: Count = param(
        20, "", "A follower on its committed backup this many steps in a row tries its candidates again only every "
        "retry_every steps (cost only: the committed plan is always safe).",
    )
    retry_every: Count = param(5, "", "See retry_after.")
    tol: Positive = param(
        1e-6, "m", "Plans must clear the barrier by this much, so that the rounding of a rollout against the "
        "simulator's own step never matters.",
    )

    def barrier(self, D: Array) -> Array:
        """``s = 2D + margin`` [m] for body radii ``D`` (B,)."""
        return 2.0 * np.asarray(D, dtype=float) + self.margin

    def obstacle_barrier(self, D: Array) -> Array:
        """``D + margin`` [m]: the clearance the plans keep from every obstacle (4 m for the paper's robots)."""
        return np.asarray(D, dtype=float) + self.margin

    def horizon_of(self, plant: Plant) -> float:
        """The plans' length [s] for ``plant``: :attr:`horizon`, or the default of its text (the largest of the batch).

        ``inf`` or ``nan`` when it overflows (``omega_max = 5e-324``).
        """
        if self.horizon is not None:
            return float(self.horizon)
        _accel, alpha = model_rates(plant.dynamics)
        W = turn_limit(plant.omega_max, plant.dt)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            return float(np.max(math.pi / W + 3.0 * W / alpha)) + 0.15

    def steps(self, plant: Plant) -> int:
        """Steps ``K`` of every plan of ``plant`` (the horizon over ``dt``, rounded up).

        Raises
        ------
        ValueError
            For more than :data:`MAX_PLAN_STEPS` steps (:func:`~formation.safety.backup_scope.plant_problem`'s message).
        """
        ratio = self.horizon_of(plant) / plant.dt  # inf when it overflows
        if not ratio <= MAX_PLAN_STEPS + 1e-9:
            raise ValueError(f"backup filter: {too_long(self, plant, ratio)}")
        return max(2, math.ceil(ratio - 1e-9))


#: The documented defaults; ``get_supervisor("proposed+backup")`` uses them.
DEFAULT_BACKUP = BackupParams()


def model_rates(dyn: Dynamics) -> tuple[float, float]:
    """``(accel, alpha)`` of a robot model the backups are built for (``inf`` for the kinematic unicycle).

    Raises
    ------
    ValueError
        For other models (``bicycle``: its turn rate is bounded by its speed,
        which the backups do not model).
    """
    if isinstance(dyn, UnicycleAccel):
        return dyn.accel, dyn.alpha
    if isinstance(dyn, Unicycle):
        return math.inf, math.inf
    raise ValueError(f"backup filter: robot model {dyn.name!r} is not supported; "
                     f"its backups are built for 'unicycle' and 'unicycle-accel'")


def turn_limit(omega_max: Array, dt: float) -> Array:
    """The turn rate backups use: ``omega_max``, or ``pi / (2 dt)`` (a half turn in 2 steps) if larger."""
    return np.minimum(np.asarray(omega_max, dtype=float), 0.5 * math.pi / dt)


# -- profiles ------------------------------------------------------------------------------------


def turn_profile(w0: Array, delta: Array, W: Array, alpha: float) -> tuple[Array, Array]:
    """Breakpoints of a turn rate ``omega(t)`` from ``w0`` that turns by ``delta`` and ends at 0.

    The profile is continuous and piecewise linear, ``|omega| <= W``,
    ``|d omega / dt| <= alpha``, with area ``delta`` exactly: stop first if
    ``w0`` turns the wrong way or would overshoot, then a trapezoid (a
    triangle for small turns) at the largest rate allowed.

    Parameters
    ----------
    w0, delta : (...) start rates [rad/s], signed turns [rad]
    W : (...) largest rate (>= |w0|)
    alpha : float
        Largest change of rate [rad/s^2] (``inf`` allowed).

    Returns
    -------
    T, V : (..., 5)
        Times (non-decreasing, ``T[..., 0] = 0``) and values; ``omega = 0`` after ``T[..., 4]``.
    """
    sigma = np.where(delta >= 0.0, 1.0, -1.0)
    D = np.abs(delta)
    a = sigma * w0  # the start rate, positive along the turn
    if math.isinf(alpha):  # jumps: the plateau alone
        P = np.where(D > 0.0, W, 0.0)
        t_pl = np.where(D > 0.0, D / np.where(D > 0.0, W, 1.0), 0.0)
        z = np.zeros_like(P)
        T = np.stack([z, z, z, t_pl, t_pl], axis=-1)
        V = np.stack([a, a, P, P, z], axis=-1) * sigma[..., None]
        return T, V
    a_ = alpha * _SHY
    stop_area = a * np.abs(a) / (2.0 * a_)
    direct = (a >= 0.0) & (stop_area <= D)
    w_s = np.where(direct, a, 0.0)
    t_s = np.where(direct, 0.0, np.abs(a) / a_)
    rest = np.where(direct, D, D - stop_area)
    s2 = np.where(rest >= 0.0, 1.0, -1.0)
    R = np.abs(rest)
    P = np.minimum(W, np.sqrt(a_ * R + 0.5 * w_s * w_s))
    P = np.maximum(P, w_s)
    t_up = (P - w_s) / a_
    t_dn = P / a_
    ramps = (2.0 * P * P - w_s * w_s) / (2.0 * a_)
    t_pl = np.where(P > 0.0, np.maximum(R - ramps, 0.0) / np.where(P > 0.0, P, 1.0), 0.0)
    T = np.cumsum(np.stack([np.zeros_like(t_s), t_s, t_up, t_pl, t_dn], axis=-1), axis=-1)
    V = np.stack([a, w_s, s2 * P, s2 * P, np.zeros_like(P)], axis=-1) * sigma[..., None]
    return T, V


def speed_profile(v0: Array, v_turn: Array, v_match: Array, t_turn: Array, accel: float) -> tuple[Array, Array]:
    """Breakpoints of a speed ``v(t)``: to ``v_turn``, held until the turn ends (``t_turn``), then to ``v_match``.

    Continuous, piecewise linear, ``|dv/dt| <= accel``; ``v = v_match`` after ``T[..., 3]``.

    Returns
    -------
    T, V : (..., 4)
    """
    a_ = accel * _SHY
    t_a = np.abs(v_turn - v0) / a_  # 0 for an unbounded accel: a jump
    t_hold = np.maximum(t_a, t_turn)
    t_b = t_hold + np.abs(v_match - v_turn) / a_
    T = np.stack([np.zeros_like(t_a), t_a, t_hold, t_b], axis=-1)
    V = np.stack([v0, v_turn, v_turn, v_match], axis=-1)
    return T, V


def segments(T: Array) -> tuple[bool, ...]:
    """Which segments of the profiles ``T`` (..., k) have some positive length: those :func:`antiderivative` adds."""
    return tuple(bool((T[..., s + 1] - T[..., s]).any()) for s in range(T.shape[-1] - 1))


def antiderivative(T: Array, V: Array, t: Array, used: Sequence[bool] | None = None) -> Array:
    """``int_0^t f`` of the piecewise-linear ``f`` through ``(T, V)`` (constant ``V[..., -1]`` after).

    ``T``, ``V`` (..., k); ``t`` (n,) query times; returns (..., n). A
    segment of length 0 everywhere adds nothing and is skipped; ``used``
    (:func:`segments` of a larger batch that ``T`` is part of) makes the
    same choice as for that batch, so that a part gives the batch's values
    to the last bit (the sign of a zero included).
    """
    t = np.asarray(t, dtype=float)
    out = np.maximum(t - T[..., -1, None], 0.0)
    out *= V[..., -1, None]
    tau = np.empty_like(out)
    for s in range(T.shape[-1] - 1):
        L = T[..., s + 1] - T[..., s]
        if not (L.any() if used is None else used[s]):
            continue
        half_slope = np.where(L > 0.0, 0.5 * (V[..., s + 1] - V[..., s]) / np.where(L > 0.0, L, 1.0), 0.0)
        np.subtract(t, T[..., s, None], out=tau)
        np.maximum(tau, 0.0, out=tau)
        np.minimum(tau, L[..., None], out=tau)
        out += tau * (V[..., s, None] + half_slope[..., None] * tau)
    return out


# -- the family and its rollout ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Family:
    """The backups of each scenario: target heading, matched end speed, speed while turning (b, c).

    ``stop`` (b, c) marks the *stop* backups (``None``: none), which brake to rest and stay there: their
    ``heading`` is not used (the turn rate only ramps to 0) and ``v_match = v_turn = 0``.
    """

    heading: Array
    v_match: Array
    v_turn: Array
    stop: BoolArray | None = None

    def take(self, index: IntArray, choice: IntArray | None = None) -> Family:
        """Scenarios ``index``, and of them the backups ``choice`` ((b,) or (b, c'); all if None)."""
        h, vm, vt = self.heading[index], self.v_match[index], self.v_turn[index]
        st = None if self.stop is None else self.stop[index]
        if choice is None:
            return Family(h, vm, vt, st)
        ch = choice if choice.ndim == 2 else choice[:, None]
        r = np.arange(len(index))[:, None]
        return Family(h[r, ch], vm[r, ch], vt[r, ch], None if st is None else st[r, ch])


def family(theta_ref: Array, v_ref: Array, v_max: Array, params: BackupParams, stop: bool = False,
           matched: bool = True) -> Family:
    """The ``2 len(offsets)`` backups of each scenario (module docstring); (B,) inputs, (B, c) outputs.

    Order: heading ``theta_r`` with each offset, then ``theta_r + pi`` with each offset; with ``stop``
    (a plant with obstacles, ``docs/safety.md``), one stop backup last. ``matched=False`` (a turning
    reference, :mod:`formation.safety.backup_reference`): the stop backup alone.
    """
    k = np.asarray(params.offsets, dtype=float)
    heads: list[Array] = []
    matches: list[Array] = []
    turns: list[Array] = []
    for h, sign in ((theta_ref, 1.0), (theta_ref + math.pi, -1.0)) if matched else ():
        vm = sign * v_ref
        heads.append(np.broadcast_to(h[:, None], (h.size, k.size)))
        matches.append(np.broadcast_to(vm[:, None], (h.size, k.size)))
        turns.append(np.clip(vm[:, None] + k[None, :] * v_ref[:, None], -v_max[:, None], v_max[:, None]))
    if not stop and matched:
        return Family(np.concatenate(heads, 1), np.concatenate(matches, 1), np.concatenate(turns, 1))
    zero = np.zeros((theta_ref.size, 1))
    heads.append(theta_ref[:, None])
    matches.append(zero)
    turns.append(zero)
    flags = np.zeros((theta_ref.size, sum(h.shape[1] for h in heads)), dtype=bool)
    flags[:, -1] = True
    return Family(np.concatenate(heads, 1), np.concatenate(matches, 1), np.concatenate(turns, 1), flags)


@dataclass(frozen=True, eq=False)
class Rollout:
    """Backups rolled out from a state over ``n`` steps (b scenarios, c backups each).

    Attributes
    ----------
    p : (b, c, n + 1, 2) positions at the steps, ``p[:, :, 0]`` the start
    u : (b, c, n, 2) the command of each step (= the velocity applied over it)
    vb : (b, c) largest speed ``|v|`` of the backup (start included)
    valid : bool (b, c)
        Matched (``omega = 0``, ``v = v_match``) from the last step on and
        ``|v_match| <= v_max``: the plan can be continued for ever.
    """

    p: Array
    u: Array
    vb: Array
    valid: BoolArray


def profiles(q: Array, vel: Array, fam: Family, W: Array, accel: float, alpha: float) -> tuple[Array, ...]:
    """The turn-rate and speed profiles of the backups ``fam`` (b, c) from ``q``, ``vel``: ``(Tw, Vw, Tv, Vv)``.

    :func:`turn_profile` (b, c, 5) and :func:`speed_profile` (b, c, 4), as
    :func:`rollout` computes them.
    """
    c = fam.heading.shape[1]
    w0 = np.clip(vel[:, 1], -W, W)[:, None] * np.ones((1, c))
    v0 = vel[:, 0][:, None] * np.ones((1, c))
    delta = wrap_angle(fam.heading - q[:, 2, None])
    if fam.stop is not None and fam.stop.any():  # a stop backup turns by the area of its rate's ramp to 0
        ramp = np.zeros_like(w0) if math.isinf(alpha) else w0 * np.abs(w0) / (2.0 * (alpha * _SHY))
        delta = np.where(fam.stop, ramp, delta)
    Tw, Vw = turn_profile(w0, delta, W[:, None], alpha)
    Tv, Vv = speed_profile(v0, fam.v_turn, fam.v_match, Tw[..., -1], accel)
    return Tw, Vw, Tv, Vv


def is_valid(Tw: Array, Tv: Array, v_match: Array, n: int, dt: float, v_max: Array) -> BoolArray:
    """:attr:`Rollout.valid` of backups with profiles ``Tw``, ``Tv`` (..., k) over ``n`` steps.

    ``v_match`` (...) and ``v_max`` (broadcast to it): the backups' matched speeds and the speed limits.
    """
    end = np.maximum(Tw[..., -1], Tv[..., -1])
    return np.asarray((end <= (n - 1) * dt + 1e-12) & (np.abs(v_match) <= v_max), dtype=bool)


def rollout(q: Array, vel: Array, fam: Family, n: int, dt: float, W: Array, v_max: Array,
            accel: float, alpha: float, used: tuple[Sequence[bool], Sequence[bool]] | None = None) -> Rollout:
    """The backups ``fam`` (b, c) from poses ``q`` (b, 3) at velocities ``vel`` (b, 2), over ``n`` steps.

    ``W``, ``v_max`` (b,): turn rate and speed limits; ``accel``, ``alpha``: the
    model's rates (``inf`` for the kinematic unicycle, whose ``vel`` is then
    irrelevant). Positions are advanced step by step along the exact arc of
    each step's command (:func:`formation.kinematics.step`'s formula).
    ``used``: the :func:`segments` of the turn and speed profiles of a
    larger batch these scenarios are part of (:func:`antiderivative`).
    """
    b, c = fam.heading.shape
    Tw, Vw, Tv, Vv = profiles(q, vel, fam, W, accel, alpha)
    tk = np.asarray(dt * np.arange(n + 1), dtype=np.float64)
    Th = antiderivative(Tw, Vw, tk, None if used is None else used[0])  # heading change at the steps (b, c, n + 1)
    S = antiderivative(Tv, Vv, tk, None if used is None else used[1])
    omega = np.diff(Th, axis=-1) / dt
    v = np.diff(S, axis=-1) / dt
    half = 0.5 * omega * dt
    small = np.abs(half) < 1e-4
    safe = np.where(small, 1.0, half)
    ds = v * dt * np.where(small, 1.0 - half * half / 6.0, np.sin(safe) / safe)
    mid = q[:, 2, None, None] + Th[..., :-1] + half
    p = np.empty((b, c, n + 1, 2))
    p[:, :, 0] = q[:, None, :2]
    for k, e in ((0, np.cos(mid)), (1, np.sin(mid))):  # contiguous (b, c, n) arrays, then into p
        walk = np.cumsum(ds * e, axis=-1)
        walk += q[:, k, None, None]
        p[:, :, 1:, k] = walk
    valid = is_valid(Tw, Tv, fam.v_match, n, dt, v_max[:, None])
    vb = np.max(np.abs(Vv), axis=-1)
    return Rollout(p=p, u=np.stack([v, omega], axis=-1), vb=vb, valid=valid)


def reference_plan(q_ref: Array, u_ref: Array, n: int, dt: float) -> Array:
    """The reference's positions at the next ``n`` steps and now, (B, n + 1, 2) (its closed form)."""
    tk = dt * np.arange(n + 1)
    return np.asarray(step(q_ref[:, None, :], u_ref[:, None, :], tk[None, :])[..., :2])


#: Largest array (values) :func:`clearance` builds at once: a few MB, and one numpy call for many plans.
_CLEARANCE_BLOCK = 1 << 18


def clearance(P: Array, vP: Array, Q: Array, vQ: Array, dt: float, tails: tuple[Array, Array] | None = None) -> Array:
    """Lower bound on the distance at every instant between plans ``P`` (b, c, n+1, 2) and ``Q`` (b, m, n+1, 2).

    ``vP`` (b, c), ``vQ`` (b, m) bound the speeds along them. On each step
    both points move at most ``(vP + vQ) dt`` apart from where they were, so
    the distance is at least ``(d_n + d_n+1 - (vP + vQ) dt) / 2`` on step
    ``n``; after the last step both plans are matched and the distance
    stays ``d_n``. ``tails``: the velocities ``(wP (b, c, 2), wQ (b, m, 2))``
    the plans keep after their last step, when they may differ (a stop
    backup rests, a matched one moves with the reference): then the
    distance after it is the closest approach of two points in uniform
    motion (:func:`tail_distance`). Returns (b, c, m).
    """
    b, c, m = P.shape[0], P.shape[1], Q.shape[1]
    near = np.empty((b, c, m))
    # Plans of Q a block at a time: (b, c, block, n + 1) arrays of about _CLEARANCE_BLOCK values at most.
    block = max(1, _CLEARANCE_BLOCK // (b * c * P.shape[2]))
    Px, Py = P[:, :, None, :, 0], P[:, :, None, :, 1]
    for lo in range(0, m, block):
        hi = min(lo + block, m)
        dist = np.hypot(Px - Q[:, None, lo:hi, :, 0], Py - Q[:, None, lo:hi, :, 1])
        near[:, :, lo:hi] = (dist[..., :-1] + dist[..., 1:]).min(axis=-1)
    out = np.asarray(0.5 * (near - (vP[:, :, None] + vQ[:, None, :]) * dt))
    if tails is not None:
        rel = P[:, :, None, -1] - Q[:, None, :, -1]
        out = np.minimum(out, tail_distance(rel, tails[0][:, :, None] - tails[1][:, None, :]))
    return out


def tail_distance(rel: Array, w: Array) -> Array:
    """``min over t >= 0 of |rel + t w|``: the closest approach from offset ``rel`` (..., 2) at velocity ``w``."""
    ww = np.sum(w * w, axis=-1)
    t = np.where(ww > 0.0, np.maximum(-np.sum(rel * w, axis=-1), 0.0) / np.where(ww > 0.0, ww, 1.0), 0.0)
    return np.asarray(np.hypot(rel[..., 0] + t * w[..., 0], rel[..., 1] + t * w[..., 1]))


def too_long(params: BackupParams, plant: Plant, ratio: float) -> str:
    """The message for backup plans of ``ratio`` steps, more than :data:`MAX_PLAN_STEPS`."""
    T = params.horizon_of(plant)
    value = f"{T:.3g} s" if math.isfinite(T) else "not finite"
    if params.horizon is not None:
        what, fix = f"horizon {value}", "set a shorter [supervisor.backup] horizon or raise sim.dt"
    else:
        what = f"horizon pi / omega_max + 3 omega_max / alpha + 0.15 s = {value}"
        fix = "raise robot.omega_max (or dynamics.alpha) or sim.dt, or set a shorter [supervisor.backup] horizon"
    steps = count_text(math.ceil(ratio - 1e-9) if ratio < 1e18 else ratio)
    return (f"backup plans too long: {steps} steps ({what}, over sim.dt = {plant.dt:.3g} s) exceed the limit of "
            f"{MAX_PLAN_STEPS:,} (formation.safety.backup.MAX_PLAN_STEPS); {fix}")
