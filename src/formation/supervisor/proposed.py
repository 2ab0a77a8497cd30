"""``proposed``: the paper's four-case reactive switching scheme (Section 3).

Every follower VR-tracks the reference until it is in collision
(``rho <= 2(D + d)``, eq. 9) with the reference or with a *higher-priority*
follower; then it switches to l-l control with leaders and target lengths
chosen by case. ``Lc = 2(D + d) + D + delta`` is the l-l safety length.

====  ===========================================  ===================  ==========================
case  when                                         leaders (1, 2)       target lengths
====  ===========================================  ===================  ==========================
1     collision with the reference only            reference, own VRR   Lc, |sqrt(r^2+l^2) - Lc + delta| + delta (10)
2     collision with follower j, rho_rj > 4(D+d),  j, own VRR           Lc, |rho_vrr,j - Lc + delta| + delta (11)
      or target on the same side of line (j, R)
3     collision with follower j, rho_rj <= 4(D+d)  j, P_x               Lc, delta (12)
      and target on the far side of line (j, R)
4     collision with the reference and follower j  reference, j         Lc, Lc (13)
====  ===========================================  ===================  ==========================

With obstacles (``[[obstacle]]``), the obstacle case (``LL-obstacle``, the
paper's Section 6: l-l control where one distance is to the obstacle) comes
first: within ``D + 2d`` of its nearest obstacle a follower takes leaders
(the closest obstacle point, P_o) with the lengths of eq. 12
(:mod:`formation.supervisor.obstacle_case`, docs/supervisors.md).

P_x (case 3) lies on the circle of radius ``Lc`` around follower j, with
``P_x - p_j`` perpendicular to ``p_i - p_j``, on the side away from the
reference; chasing it makes follower i revolve behind j. The direction
(clockwise or not) is fixed when case 3 starts.

Rules the paper leaves open (all in :class:`formation.params.SwitchParams`,
explained in ``docs/supervisors.md``):

* several conflicts: obstacle > case 4 > case 1 > case 3 > case 2; among followers the
  nearest one; a case keeps running while the conflicts it handles are the
  only ones, and is pre-empted when a conflict it does not handle appears
  (case 2 also yields to case 3 about the same follower);
* cases 1, 2 and 4 end when their robots are clear (``rho > 2(D + d)``,
  eq. 8), both lengths are within ``exit_tol`` of their targets (the
  follower reached P_x) and VR tracking would not bring it straight back
  (it opens the distance, or the robots are ``hysteresis`` farther apart
  than ``2(D + d)``); after ``max_dwell`` being clear is enough. Case 3 ends,
  as the paper says, when follower j is clear and the follower is on its
  target's side of line (j, R), with the same VR-tracking check;
* no switch within ``min_dwell`` of the last one;
* target circles that do not cross at two points are made to
  (:func:`formation.supervisor.switching.feasible_lengths`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import numpy as np

from formation.contract import CASE1, CASE2, CASE3, CASE4, OBSTACLE_CASE  # ``Proposed.modes[CASE1]``: ``LL-case1``
from formation.control.ll import ll_lengths
from formation.kinematics import Array, BoolArray, IntArray, norm, rot90, side_of_line
from formation.plant import Plant
from formation.supervisor.base import (
    MODE_REF,
    MODE_VR,
    NO_LEADER,
    OBSTACLE_LEADER,
    PX_LEADER,
    VR,
    VRR_LEADER,
    Mode,
    decide_where_busy,
    register,
)
from formation.supervisor.geometry import Geometry, gather, pair_values, select
from formation.supervisor.obstacle_case import boundary_point, guard, target_free
from formation.supervisor.obstacle_case import entry_side as around_side
from formation.supervisor.switching import LLState, commands, feasible_lengths, leader_points

__all__ = ["CASE1", "CASE2", "CASE3", "CASE4", "OBSTACLE_CASE", "Proposed", "rear_point"]

_CASE_COLORS = ("#fdae6b", "#a1d99b", "#fc9272", "#bcbddc")
#: The nearest obstacle's closest point, its normal and its velocity (B, N, 2) each.
_Near = tuple[Array, Array, Array]


def _unit(x: Array) -> Array:
    n = norm(x)[..., None]
    return np.where(n > 1e-12, x / np.where(n > 1e-12, n, 1.0), np.array([1.0, 0.0]))


def rear_point(p_i: Array, p_j: Array, radius: Array, side: Array) -> Array:
    """P_x of case 3: on the circle ``radius`` around ``p_j``, perpendicular to ``p_i - p_j``.

    ``side = +1`` puts it 90 degrees counter-clockwise of ``p_i`` (the follower
    then revolves counter-clockwise), ``-1`` clockwise.
    """
    return p_j + (radius * side)[..., None] * rot90(_unit(p_i - p_j))


@register("proposed")
class Proposed:
    """The paper's reactive four-case scheme, for any number of followers."""

    modes: ClassVar[tuple[Mode, ...]] = (
        MODE_REF,
        MODE_VR,
        *(
            Mode(f"LL-case{k}", f"l-l case {k}", color, f"l-l control, case {k}", case=k, ll=True)
            for k, color in enumerate(_CASE_COLORS, start=1)
        ),
        Mode("LL-obstacle", "l-l obstacle", "#c994c7", "l-l control around an obstacle", ll=True,
             short="ob"),
    )

    def init(self, plant: Plant) -> LLState:
        """All followers start under VR tracking."""
        return LLState.initial(plant)

    def _px(
        self, g: Geometry, other: IntArray, side: Array, plant: Plant, near: _Near | None = None,
        mode: IntArray | None = None,
    ) -> tuple[Array, Array]:
        """P_x of case 3, or P_o of the obstacle case where ``mode`` is it, and its velocity (zeros where neither).

        ``near``: the nearest obstacle's closest point, normal and its velocity (B, N, 2), with obstacles.
        """
        if not side.any():
            zero = np.zeros_like(g.p)
            return zero, zero
        p_o = gather(g.p, other)
        Lc = np.broadcast_to(plant.ll_clearance[:, None], side.shape)
        px = rear_point(g.p, p_o, Lc, side)
        vel = gather(g.vel, other)
        if near is not None and mode is not None:
            around = (mode == OBSTACLE_CASE)[..., None]
            D = np.broadcast_to(plant.D[:, None], side.shape)
            px = np.where(around, boundary_point(near[0], near[1], side, Lc, D), px)
            vel = np.where(around, near[2], vel)
        if plant.switch.px_velocity == "leader":
            return px, vel
        return px, np.zeros_like(px)

    @staticmethod
    def _obstacle_done(
        t: float, g: Geometry, plant: Plant, clearance: Array, near: _Near, timed_out: BoolArray
    ) -> BoolArray:
        """Where the obstacle case may end (B, N): clear, its target clear and on the free side, and VR tracking
        not bringing it straight back (opening the clearance, or ``hysteresis`` beyond ``guard``); or timed out."""
        g_o = guard(plant.D, plant.d)[:, None]
        out = clearance > g_o
        assert plant.obstacles is not None
        target_clear = plant.obstacles.signed_distance(g.vrr, t).min(axis=-1) > g_o
        opening = g.u_vr[..., 0] * np.sum(g.e * near[1], axis=-1) - np.sum(near[2] * near[1], axis=-1)
        ok = (clearance > g_o + plant.switch.hysteresis) | (opening >= 0.0)
        return np.asarray(out & ((target_free(near[1], g.p, g.vrr) & target_clear & ok) | timed_out))

    def step(self, t: float, g: Geometry, state: LLState, plant: Plant) -> tuple[Array, LLState]:
        """One supervisory decision and the commands for all robots.

        Only a scenario with a follower in l-l control or in collision can
        switch or needs more than VR tracking; the decision
        (:meth:`decide`) runs on those scenarios only
        (:func:`~formation.supervisor.base.decide_where_busy`).
        """
        with_ref, any_f, j = g.conflicts()
        rows = (state.mode >= CASE1) | with_ref | any_f
        if plant.obstacles is None or not len(plant.obstacles):
            busy = np.asarray(rows.any(axis=1))  # (B,)
            return decide_where_busy(busy, self.decide, t, g, state, plant, with_ref, any_f, j)
        near = plant.obstacles.nearest(g.p, t)
        hit = near.clearance <= guard(plant.D, plant.d)[:, None]
        hit[:, 0] = False  # the reference keeps its path (refused where it meets an obstacle)
        busy = np.asarray((rows | hit).any(axis=1))
        return decide_where_busy(busy, self.decide, t, g, state, plant, with_ref, any_f, j,
                                 hit, near.clearance, near.point, near.normal, near.velocity)

    def decide(
        self,
        t: float,
        g: Geometry,
        state: LLState,
        plant: Plant,
        with_ref: BoolArray,
        any_f: BoolArray,
        j: IntArray,
        *obstacle: Array,
    ) -> tuple[Array, LLState]:
        """The decision and commands of :meth:`step`; ``with_ref, any_f, j`` are ``g.conflicts()``.

        ``obstacle``, with obstacles only: which followers are in collision with one (B, N), their clearance,
        and the closest point, normal and velocity of their nearest obstacle (B, N, 2).
        """
        sw = plant.switch
        q = g.q
        thr = g.thr
        Lc = plant.ll_clearance[:, None]
        delta = plant.delta[:, None]
        p_r = g.p[:, 0:1]
        mode, other = state.mode, state.other

        # --- what the follower is in collision with now (guards of eq. 9) ---
        p_j = gather(g.p, j)
        rho_rj = gather(g.rho[:, :, 0], j)
        far_side = side_of_line(p_j, p_r, g.vrr) * side_of_line(p_j, p_r, g.p) < 0
        rear = any_f & (rho_rj <= 2.0 * thr) & far_side
        desired = select(
            [with_ref & any_f, with_ref, rear, any_f], [CASE4, CASE1, CASE3, CASE2], 0
        )
        near: _Near | None = None
        hit = clearance = np.zeros(0)
        if obstacle:
            hit, clearance, o_point, o_normal, o_vel = obstacle
            near = (o_point, o_normal, o_vel)
            desired = np.where(hit, OBSTACLE_CASE, desired)

        # --- does the case in force handle every current conflict? ---
        new_f = any_f & (j != other)
        uncovered = select(
            [mode == VR, mode == CASE1, mode == CASE2, mode == CASE3, mode == CASE4],
            [desired != 0, any_f, with_ref | new_f | (desired == CASE3), with_ref | new_f, new_f],
            False,
        )
        if near is not None:  # an obstacle pre-empts every case; a robot pre-empts the obstacle case once clear
            uncovered = np.where(mode == OBSTACLE_CASE, (hit == 0) & (desired != 0), uncovered | hit)

        # --- may the case in force end? ---
        p1, _, p2, _ = leader_points(
            g, state, *self._px(g, other, state.side, plant, near, mode), None if near is None else (near[0], near[2])
        )
        l1, l2 = ll_lengths(q, plant.D[:, None], p1, p2, e=g.e)
        reached = (np.abs(l1 - state.l1d) < sw.exit_tol) & (np.abs(l2 - state.l2d) < sw.exit_tol)
        timed_out = t - state.t_switch >= sw.max_dwell
        rho_ir = g.rho[:, :, 0]
        rho_io = pair_values(g.rho, other)
        # Clear (eq. 8), and VR tracking would not bring the robots straight back
        # together: it opens the distance, or they are hysteresis farther apart.
        far = thr + sw.hysteresis
        ok_r = (rho_ir > thr) & ((rho_ir > far) | (g.opening_speed(g.u_vr, np.zeros_like(other)) >= 0))
        ok_o = (rho_io > thr) & ((rho_io > far) | (g.opening_speed(g.u_vr, other) >= 0))
        clear_r = rho_ir > thr
        clear_o = rho_io > thr
        p_o = gather(g.p, other)
        same_side = side_of_line(p_o, p_r, g.vrr) * side_of_line(p_o, p_r, g.p) > 0
        can_end = select(
            [mode == CASE1, mode == CASE2, mode == CASE3, mode == CASE4],
            [
                clear_r & ((ok_r & reached) | timed_out),
                clear_o & ((ok_o & reached) | timed_out),
                clear_o & same_side & (ok_o | timed_out),
                clear_r & clear_o & ((ok_r & ok_o & reached) | timed_out),
            ],
            False,
        )
        if near is not None:
            can_end = np.where(mode == OBSTACLE_CASE, self._obstacle_done(t, g, plant, clearance, near, timed_out),
                               can_end)

        # --- transitions ---
        dwell_ok = t - state.t_switch >= sw.min_dwell
        # A new eq. 9 collision seen under VR tracking starts its case at once;
        # min_dwell only guards case-to-case changes and leaving l-l.
        go_case = uncovered & (dwell_ok | (mode == VR) | (desired == OBSTACLE_CASE))
        go_vr = ~uncovered & can_end & dwell_ok
        new_mode = np.where(go_case, desired, np.where(go_vr, VR, mode))
        new_other = np.where(go_case, np.where(desired == CASE1, 0, j), np.where(go_vr, -1, other))
        away = gather(g.p, new_other) - p_r  # from the reference through follower j
        ccw = np.sum(rot90(g.p - gather(g.p, new_other)) * away, axis=-1) >= 0
        entry_side = np.where(ccw, 1.0, -1.0)
        new_side = np.where(
            go_case & (desired == CASE3), entry_side, np.where(new_mode == CASE3, state.side, 0.0)
        )
        if near is not None:
            new_other = np.where(new_mode == OBSTACLE_CASE, -1, new_other)
            around = np.where(go_case, around_side(near[1], g.p, g.vrr), state.side)
            new_side = np.where(new_mode == OBSTACLE_CASE, around, new_side)
        switched = go_case | go_vr

        # --- leaders and target lengths of the new mode ---
        leader1 = select(
            [(new_mode == CASE1) | (new_mode == CASE4), (new_mode == CASE2) | (new_mode == CASE3),
             new_mode == OBSTACLE_CASE],
            [0, new_other, OBSTACLE_LEADER],
            NO_LEADER,
        )
        leader2 = select(
            [(new_mode == CASE1) | (new_mode == CASE2), (new_mode == CASE3) | (new_mode == OBSTACLE_CASE),
             new_mode == CASE4],
            [VRR_LEADER, PX_LEADER, new_other],
            NO_LEADER,
        )
        p_no = gather(g.p, new_other)
        base = Lc - delta  # 2(D + d) + D
        l2_case = select(
            [new_mode == CASE1, new_mode == CASE2, (new_mode == CASE3) | (new_mode == OBSTACLE_CASE),
             new_mode == CASE4],
            [
                np.abs(norm(g.vrr - p_r) - base) + delta,  # eq. 10
                np.abs(norm(g.vrr - p_no) - base) + delta,  # eq. 11
                delta,  # eq. 12 (and the obstacle case)
                Lc,  # eq. 13
            ],
            np.nan,
        )
        in_ll = new_mode >= CASE1
        l1d = np.where(in_ll, Lc, np.nan)
        new_state = LLState(
            mode=new_mode,
            leader1=leader1,
            leader2=leader2,
            other=new_other,
            side=new_side,
            t_switch=np.where(switched, t, state.t_switch),
            l1d=l1d,
            l2d=l2_case,
        )
        px, px_vel = self._px(g, new_other, new_side, plant, near, new_mode)
        p1, v1, p2, v2 = leader_points(g, new_state, px, px_vel, None if near is None else (near[0], near[2]))
        l2d = np.where(in_ll, feasible_lengths(norm(p1 - p2), l1d, l2_case, sw.circle_margin), np.nan)
        new_state = replace(new_state, l2d=l2d)
        return commands(g, new_state, plant, in_ll, p1, v1, p2, v2), new_state
