"""Priority and deadlock-breaking variants of the comparators (``cbf``, ``orca``).

Both are parameters of :class:`~formation.comparators.cbf.CBFParams` and
:class:`~formation.comparators.orca.ORCAParams`; their defaults (``"none"``)
are the plain methods, computed by the same code as before they existed.

**Priority** (``priority = "ordered"``). Followers are in priority order
(F1 first). In a follower-follower pair only the lower-priority robot (the
higher index) is constrained; the higher one treats the lower as absent. The
reference is never constrained (it never is: it does not cooperate).

* cbf: one QP per follower, in priority order. Follower ``k``'s QP has the
  certificates of its pairs with the reference and with F1..F(k-1), whose
  certified velocities are then known constants (as the reference's is):
  :func:`cbf_ordered`.
* orca: responsibility 1 for the lower robot, 0 for the higher. ORCA with
  responsibility 0 would still draw a half-plane through the robot's current
  velocity; here "0" means what it says: the higher robot has no ORCA line
  for the lower one (:func:`formation.comparators.orca.orca_velocities`,
  ``priority=True``).

**Deadlock breaking** (``deadlock = "right-hand"``). Reactive filters
(barrier certificates, ORCA) stop robots short of their goals where the
constraints balance the nominal command: Wang, Ames & Egerstedt (2017, *Safety
barrier certificates for collisions-free multirobot systems*, IEEE T-RO
33(3)) point out these deadlocks and that a small perturbation of the nominal
command moves the robots out of them; Grover, Liu & Sycara (2020, *Deadlock
analysis and resolution for multi-robot systems*, WAFR) characterise them as
standstills on the boundary of the safe set, short of the goal (a force
equilibrium), and give a decentralised algorithm that moves the robots out of
that set. RVO2's own examples
perturb every preferred velocity a little "to avoid deadlocks due to perfect
symmetry" (``examples/Blocks.cc``: a random vector of length below 1e-4);
velocity-obstacle planners that must break symmetry deterministically use the
right-hand rule (Kuwata et al. 2014, *Safe maritime autonomous navigation
with COLREGS, using velocity obstacles*, IEEE J. Oceanic Eng. 39(1)).

The rule here, the same for both comparators, is stated in the reference's
frame, because the followers' goals (their places) move with the reference:

1. a follower is *stuck* when its certified velocity, relative to the
   reference's, keeps less than the fraction ``deadlock_ratio`` of its
   nominal one's speed while that is faster than ``deadlock_far`` (under VR
   tracking the nominal's relative velocity grows with the distance to the
   place: the robot is far from it) (:func:`stuck`). A fraction, not a speed
   as in Wang et al.'s static goals: VR tracking's nominal reaches 100 m/s
   far from the place, and a follower pinned behind the reference then still
   keeps 0.1-0.2 m/s of it;
2. the nominal (cbf) or preferred (orca) velocity of every stuck follower
   gets a push of ``deadlock_push`` to the right of its direction relative
   to the reference (:func:`push_right`), and the scenario is solved again
   with it (:func:`break_deadlocks`). A push, not a turn: turning a 100-m/s
   nominal by 45 degrees adds 70 m/s sideways, and the sampled-data filter
   then lets the robots collide (tried on trial 0 of ``paper-10k``: F2 came
   within 2.38 m of the reference; ``docs/evaluation.md``).

The rule has no memory and no random numbers: a run is as reproducible, and
a batch as independent of its other scenarios, as without it. Where no
follower is stuck nothing is solved again and the commands are unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from pydantic import BeforeValidator, Field

from formation.comparators.projection import point_ahead, uni_to_si
from formation.comparators.qp import circles_at, joint_constraints, segments_of, solve_box_qp
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.schema import Says, number, param, string

if TYPE_CHECKING:
    from formation.comparators.cbf import CBFParams

__all__ = [
    "VARIANT_FIELDS",
    "DeadlockRule",
    "Fraction",
    "Priority",
    "break_deadlocks",
    "cbf_ordered",
    "cbf_velocities",
    "deadlock_far_param",
    "deadlock_param",
    "deadlock_push_param",
    "deadlock_ratio_param",
    "priority_param",
    "push_right",
    "stuck",
]

#: ``priority``: ``"none"`` (every pair shares the burden) or ``"ordered"`` (only the lower robot of a pair).
Priority = Annotated[Literal["none", "ordered"], BeforeValidator(string)]
#: ``deadlock``: ``"none"`` or ``"right-hand"`` (the module docstring).
DeadlockRule = Annotated[Literal["none", "right-hand"], BeforeValidator(string)]
#: The fields of the variants in both parameter classes (their defaults: the plain method).
VARIANT_FIELDS = ("priority", "deadlock", "deadlock_ratio", "deadlock_far", "deadlock_push")
#: A fraction in (0, 1).
Fraction = Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False), BeforeValidator(number)]


def priority_param() -> Any:
    """The declaration of ``priority`` (the same in both comparators)."""
    return param(
        "none", "", "none: every follower-follower pair constrains both robots; ordered: only the lower-priority "
        "robot (higher index), the other treats it as absent (formation.comparators.variants)."
    )


def deadlock_param() -> Any:
    """The declaration of ``deadlock``."""
    return param(
        "none", "", "Deadlock breaking: none, or right-hand (a stuck follower's nominal velocity is pushed to "
        "its right by deadlock_push; Wang, Ames & Egerstedt 2017; Grover et al. 2020)."
    )


def deadlock_ratio_param(default: float) -> Any:
    """The declaration of ``deadlock_ratio``."""
    return param(
        default, "", "Stuck: the certified velocity relative to the reference's is slower than this fraction of "
        "the nominal one ...", says=Says("a fraction"),
    )


def deadlock_far_param(default: float) -> Any:
    """The declaration of ``deadlock_far``."""
    return param(
        default, "m/s", "... while the nominal one is faster than this (far from the place).", says=Says("a speed")
    )


def deadlock_push_param(default: float) -> Any:
    """The declaration of ``deadlock_push``."""
    return param(
        default, "m/s", "Push added to a stuck follower's nominal velocity, to the right of its direction relative "
        "to the reference.", says=Says("a speed"),
    )


def stuck(w: Array, w_nom: Array, w_ref: Array, ratio: float, far: float) -> BoolArray:
    """Stuck followers (step 1 of the rule), (B, F).

    Parameters
    ----------
    w, w_nom : (B, F, 2)
        Certified and nominal velocities of the followers' points ahead.
    w_ref : (B, 2)
        The reference point's velocity.
    ratio, far : float
        ``deadlock_ratio`` and ``deadlock_far`` [m/s].
    """
    rel = w - w_ref[:, None]
    rel_nom = w_nom - w_ref[:, None]
    nominal = np.hypot(rel_nom[..., 0], rel_nom[..., 1])
    return (np.hypot(rel[..., 0], rel[..., 1]) < ratio * nominal) & (nominal > far)


def push_right(w_nom: Array, w_ref: Array, push: float, mask: BoolArray) -> Array:
    """``w_nom`` with ``push`` added to the rows of ``mask``, to the right of ``w_nom - w_ref`` (step 2), (B, F, 2)."""
    rel = w_nom - w_ref[:, None]
    n = np.hypot(rel[..., 0], rel[..., 1])
    right = np.stack([rel[..., 1], -rel[..., 0]], axis=-1) / np.where(n > 0.0, n, 1.0)[..., None]
    return np.where(mask[..., None], w_nom + push * right, w_nom)


def break_deadlocks(
    w: Array,
    w_nom: Array,
    w_ref: Array,
    *,
    ratio: float,
    far: float,
    push: float,
    solve: Callable[[IntArray, Array], Array],
) -> Array:
    """The rule of the module docstring on certified velocities ``w`` (B, F, 2).

    ``solve(idx, w_nom_idx)`` solves scenarios ``idx`` again with the nominal
    velocities ``w_nom_idx`` (len(idx), F, 2) and returns their certified
    velocities; it is called once, for the scenarios with a stuck follower
    (not at all when there are none), whose whole solution it replaces.
    """
    st = stuck(w, w_nom, w_ref, ratio, far)
    idx = np.nonzero(st.any(axis=1))[0]
    if idx.size == 0:
        return w
    out = w.copy()
    out[idx] = solve(idx, push_right(w_nom[idx], w_ref[idx], push, st[idx]))
    return out


# -- cbf ------------------------------------------------------------------------


def cbf_ordered(p: Array, w_ref: Array, w0: Array, s: Array, bound: Array, prm: CBFParams) -> Array:
    """Certified velocities (B, F, 2) with priorities: one QP per follower, F1 first.

    Follower ``k`` keeps ``h_jk >= 0`` against the reference and F1..F(k-1)
    (``j < k``), whose velocities (the reference's, and the ones just
    certified) are constants: the row of pair ``(j, k)`` is
    ``-n . w_k >= -alpha(h) / (2 r) - n . w_j`` with ``n = (p_j - p_k) / r``
    (:func:`formation.comparators.cbf.barrier_constraints`, for one robot).
    With ``deadlock = "right-hand"`` each follower's QP is solved again with
    the turned nominal when that follower is stuck.

    Parameters
    ----------
    p : (B, N, 2)
        Points ahead (row 0 the reference).
    w_ref : (B, 2)
    w0 : (B, F, 2)
        Nominal velocities, inside the box.
    s, bound : (B,)
        Safety distance and box bound.
    """
    B, N = p.shape[:2]
    known = np.concatenate([w_ref[:, None], np.zeros_like(w0)], axis=1)  # (B, N, 2): filled in order
    tiny = 1e-12
    for k in range(1, N):
        e = p[:, :k] - p[:, k, None]  # (B, k, 2): p_j - p_k
        r = np.hypot(e[..., 0], e[..., 1])
        h = r * r - (s * s)[:, None]
        n = np.where((r > tiny)[..., None], e / np.maximum(r, tiny)[..., None], np.array([1.0, 0.0]))
        alpha = prm.gamma * h if prm.class_k == "linear" else prm.gamma * h**3
        A = -n
        b = -alpha / (2.0 * np.maximum(r, tiny)) - np.sum(n * known[:, :k], axis=-1)

        def qp(idx: IntArray, nominal: Array, A: Array = A, b: Array = b) -> Array:
            wk, _ = solve_box_qp(nominal[:, 0], A[idx], b[idx], bound[idx], max_iter=prm.max_iter, tol=prm.tol)
            return wk[:, None]

        every = np.arange(B)
        wk = qp(every, w0[:, k - 1, None])
        if prm.deadlock == "right-hand":
            wk = break_deadlocks(wk, w0[:, k - 1, None], w_ref, ratio=prm.deadlock_ratio, far=prm.deadlock_far,
                                 push=prm.deadlock_push, solve=qp)
        known[:, k] = wk[:, 0]
    return known[:, 1:]


def cbf_velocities(q: Array, u_nom: Array, plant: Plant, prm: CBFParams, t: float = 0.0) -> Array:
    """Certified velocities (B, F, 2) of the followers' points ahead under ``priority`` and ``deadlock``.

    The batched solver only (:class:`~formation.comparators.cbf.CBFParams`
    refuses ``qpsolvers`` with a variant). With ``priority = "none"`` the
    joint QP of :meth:`formation.comparators.cbf.CBF.qp` is solved, and with
    the deadlock rule solved again for the scenarios with a stuck follower.
    """
    L = prm.L
    B, N = plant.B, plant.N
    w = uni_to_si(q, u_nom, L)
    bound = np.where(np.isfinite(plant.v_max), plant.v_max, prm.big_speed)
    w0 = np.clip(w[:, 1:], -bound[:, None, None], bound[:, None, None])
    w_ref = w[:, 0]
    p = point_ahead(q, L)
    s = prm.safety_distance(plant.D, plant.d)
    if prm.priority == "ordered":
        return cbf_ordered(p, w_ref, w0, s, bound, prm)
    A, b = joint_constraints(p, w_ref, s, prm.gamma, prm.class_k, circles_at(plant, prm, t), segments_of(plant, prm))

    def joint(idx: IntArray, nominal: Array) -> Array:
        ws, _ = solve_box_qp(nominal.reshape(idx.size, 2 * (N - 1)), A[idx], b[idx], bound[idx],
                             max_iter=prm.max_iter, tol=prm.tol)
        return ws.reshape(idx.size, N - 1, 2)

    ws = joint(np.arange(B), w0)
    if prm.deadlock == "right-hand":
        ws = break_deadlocks(ws, w0, w_ref, ratio=prm.deadlock_ratio, far=prm.deadlock_far,
                             push=prm.deadlock_push, solve=joint)
    return ws
