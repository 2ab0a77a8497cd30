"""``baseline``: the Jongusuk-Mita (2001) scheme as the paper describes it (Sec. 2.4-2.5).

Every follower VR-tracks the reference. When a follower is in collision
(``rho <= 2(D + d)``) with a higher-priority follower ``j``, it switches to
l-l control with leaders (reference, ``j``) and target lengths that put its
front point at a point P_x of its *accessible area*: the half-plane on its own
side of the line through its two leaders (shrunk by ``line_margin``), outside
both safety discs of radius ``Lc = 2(D + d) + D + delta``. When its target
(its VRR) is inside that area, P_x is the target; otherwise P_x is the
admissible point nearest to it (paper Figure 5). The lengths are fixed when
the switch happens. It returns to VR tracking when the collision is cleared.

There is deliberately no handling of a follower meeting the reference: that
is the first weakness the paper points out (Figure 6). The second: when the
target lies near the line from the reference to the other follower's target,
P_x cannot be on the far side, so the follower meets the other one again and
again.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import numpy as np

from formation.contract import BASELINE  # ``Baseline.modes[BASELINE]`` is ``LL-baseline``
from formation.kinematics import Array, BoolArray, IntArray, front_point, norm, rot90
from formation.plant import Plant
from formation.supervisor.base import MODE_REF, MODE_VR, NO_LEADER, VR, Mode, decide_where_busy, register
from formation.supervisor.geometry import Geometry, pair_values
from formation.supervisor.switching import LLState, commands, feasible_lengths, leader_points

__all__ = ["BASELINE", "Baseline", "accessible_point"]



def accessible_point(
    p_a: Array, p_b: Array, own: Array, target: Array, radius: Array, margin: float
) -> Array:
    """Nearest point to ``target`` in the accessible area of Figure 5.

    The area is ``{x : x on the side of line (p_a, p_b) where ``own`` is, at
    least margin from the line, |x - p_a| >= radius, |x - p_b| >= radius}``.
    The nearest point of this closed set is the target itself or lies on one
    of the three boundary pieces or their corners; all those candidates are
    computed and the nearest admissible one is kept.

    Parameters
    ----------
    p_a, p_b : array (..., 2)
        The two leaders (they must not coincide).
    own : array (..., 2)
        A point on the follower's side (its front point).
    target : array (..., 2)
        The follower's target.
    radius : array (...)
        Radius of both safety discs.
    margin : float
        Distance kept from the line.
    """
    ab = p_b - p_a
    s = norm(ab)
    t_hat = ab / np.where(s > 1e-12, s, 1.0)[..., None]
    n_hat = rot90(t_hat)
    sign = np.where(np.sum((own - p_a) * n_hat, axis=-1) >= 0, 1.0, -1.0)
    n_hat = n_hat * sign[..., None]
    R = np.asarray(radius, dtype=float)[..., None]
    m = float(margin)
    chord = np.sqrt(np.maximum(R**2 - m * m, 0.0))
    half = np.sqrt(np.maximum(R[..., 0] ** 2 - (s / 2) ** 2, 0.0))[..., None]

    def radial(c: Array) -> Array:
        d = target - c
        n = norm(d)[..., None]
        return c + R * np.where(n > 1e-12, d / np.where(n > 1e-12, n, 1.0), n_hat)

    candidates = np.stack(
        [
            target,
            p_a + m * n_hat + np.sum((target - p_a) * t_hat, axis=-1)[..., None] * t_hat,
            radial(p_a),
            radial(p_b),
            p_a + m * n_hat + chord * t_hat,
            p_a + m * n_hat - chord * t_hat,
            p_b + m * n_hat + chord * t_hat,
            p_b + m * n_hat - chord * t_hat,
            0.5 * (p_a + p_b) + half * n_hat,
        ],
        axis=-2,
    )
    tol = 1e-9
    ok = (
        (np.sum((candidates - p_a[..., None, :]) * n_hat[..., None, :], axis=-1) >= m - tol)
        & (norm(candidates - p_a[..., None, :]) >= R - tol)
        & (norm(candidates - p_b[..., None, :]) >= R - tol)
    )
    dist = np.where(ok, norm(candidates - target[..., None, :]), np.inf)
    best = np.argmin(dist, axis=-1)
    return np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]


@register("baseline")
class Baseline:
    """Jongusuk and Mita's VR tracking with l-l avoidance between followers only."""

    modes: ClassVar[tuple[Mode, ...]] = (
        MODE_REF,
        MODE_VR,
        Mode("LL-baseline", "l-l (baseline)", "#fdd0a2", "the baseline's l-l control", ll=True),
    )

    def init(self, plant: Plant) -> LLState:
        """All followers start under VR tracking."""
        return LLState.initial(plant)

    def step(self, t: float, g: Geometry, state: LLState, plant: Plant) -> tuple[Array, LLState]:
        """One supervisory decision and the commands for all robots.

        Only a scenario with a follower in l-l control or in collision with a
        follower can switch or needs more than VR tracking; the decision
        (:meth:`decide`) runs on those scenarios only
        (:func:`~formation.supervisor.base.decide_where_busy`).
        """
        _, any_f, j = g.conflicts()  # the reference is not looked at
        busy = ((state.mode == BASELINE) | any_f).any(axis=1)
        return decide_where_busy(busy, self.decide, t, g, state, plant, any_f, j)

    def decide(
        self, t: float, g: Geometry, state: LLState, plant: Plant, any_f: BoolArray, j: IntArray
    ) -> tuple[Array, LLState]:
        """The decision and inputs of :meth:`step`; ``any_f``, ``j`` from ``g.conflicts()``."""
        sw = plant.switch
        q = g.q
        mode, other = state.mode, state.other
        dwell_ok = t - state.t_switch >= sw.min_dwell
        # A collision seen under VR tracking starts l-l at once; min_dwell only
        # guards a change of the other follower and leaving l-l.
        go_ll = any_f & ((mode == VR) | (dwell_ok & (mode == BASELINE) & (j != other)))
        rho_io = pair_values(g.rho, other)
        go_vr = (mode == BASELINE) & ~go_ll & dwell_ok & (rho_io > g.thr)  # cleared, eq. 8

        new_mode = np.where(go_ll, BASELINE, np.where(go_vr, VR, mode))
        new_other = np.where(go_ll, j, np.where(go_vr, -1, other))
        in_ll = new_mode == BASELINE

        # Target lengths are designed at the switch (P_x in the accessible area),
        # so only for the followers that switch now.
        l1d = np.where(in_ll, state.l1d, np.nan)
        l2d = np.where(in_ll, state.l2d, np.nan)
        if go_ll.any():
            b, i = np.nonzero(go_ll)
            p_r = g.p[b, 0]
            p_j = g.p[b, j[b, i]]
            front = front_point(q[b, i], plant.D[b], e=g.e[b, i])
            px = accessible_point(p_r, p_j, front, g.vrr[b, i], plant.ll_clearance[b], sw.line_margin)
            l1d[b, i] = norm(px - p_r)
            l2d[b, i] = norm(px - p_j)

        new_state = replace(
            state,
            mode=new_mode,
            leader1=np.where(in_ll, 0, NO_LEADER),
            leader2=np.where(in_ll, new_other, NO_LEADER),
            other=new_other,
            t_switch=np.where(go_ll | go_vr, t, state.t_switch),
            l1d=l1d,
            l2d=l2d,
        )
        p1, v1, p2, v2 = leader_points(g, new_state, g.p, g.vel)
        # Leaders move after the design; keep the two circles crossing.
        l2d = np.where(in_ll, feasible_lengths(norm(p1 - p2), l1d, l2d, sw.circle_margin), np.nan)
        new_state = replace(new_state, l2d=l2d)
        return commands(g, new_state, plant, in_ll, p1, v1, p2, v2), new_state
