"""The l-l supervisors' shared stages and ``proposed``'s decision, for one scenario at one step.

:func:`conflicts` and :func:`keep_state` serve every l-l supervisor (``baseline``'s
step is :mod:`formation.engine._baseline`). Each step mirrors the ``step``/``decide``
of its numpy class robot by robot (the
same tests in the same order) on one scenario's arrays. The state is one
scenario's :class:`formation.supervisor.switching.LLState`, a named tuple of
its fields ((N,) each, :data:`formation.engine.layout.LLStatePack`): a step
reads the old state ``s`` and writes the new one into ``ns`` and the commands
into ``u``. ``g`` is the step's geometry (:class:`formation.engine._frames.Geo`):
``g.rho`` holds ``inf`` for follower pairs surely beyond the conflict
distance ``sc.safety``, and ``g.near`` lists the others
(:mod:`formation.engine._pairs`). ``sc`` is the scenario's plant values,
``sup`` the supervisor's pack (``sup.switch``: :class:`formation.params.SwitchParams`,
``sup.ll`` the l-l ones, :func:`_scalar.ll_control`).
"""

from __future__ import annotations

import math

from numba import njit

from formation.contract import CASE1, CASE2, CASE3, CASE4, NO_LEADER, PX_LEADER, VR, VRR_LEADER
from formation.engine._pairs import distance
from formation.engine._scalar import (
    feasible_length,
    leader,
    ll_control,
    opening_speed,
    rear_point,
    side_of_line,
)
from formation.engine._tuples import copy_at


@njit(inline="always", cache=True, error_model="numpy")
def conflicts(rho, thr: float, near, cf) -> None:
    """``Geometry.conflicts`` of one scenario, into ``cf`` (:class:`formation.engine._frames.Conflicts`).

    Follower ``i``'s candidates are its near list (robots ``j < i`` within
    the conflict distance, :mod:`formation.engine._pairs`; every other
    ``rho[i, j]`` exceeds ``thr``), in increasing ``j`` as numpy's loop.
    """
    N = rho.shape[0]
    P0 = N * (N - 1) // 2
    with_ref, any_f, nearest = cf.with_ref, cf.any_f, cf.nearest
    with_ref[0] = False
    any_f[0] = False
    nearest[0] = -1
    for i in range(1, N):
        with_ref[i] = rho[i, 0] <= thr
        best = math.inf
        jb = -1
        for k in range(near[P0 + i], near[P0 + i + 1]):
            j = near[k]
            r = rho[i, j]
            if j > 0 and r <= thr and (jb < 0 or r < best):
                best = r
                jb = j
        any_f[i] = jb >= 0
        nearest[i] = jb


@njit(inline="always", cache=True, error_model="numpy")
def keep_state(s, ns, u_vr, u) -> None:
    """The state unchanged and VR tracking for every robot (a scenario with nothing to decide)."""
    for i in range(u.shape[0]):
        copy_at(s, ns, i)
        u[i, 0] = u_vr[i, 0]
        u[i, 1] = u_vr[i, 1]


@njit(inline="always", cache=True, error_model="numpy")
def proposed_step(t, g, sc, sup, s, ns, u, cf) -> None:
    """``Proposed.step`` of one scenario (decide where busy, VR tracking elsewhere)."""
    x, e, en, vel, rho, vrr, vrr_vel, u_vr = g.x, g.e, g.en, g.vel, g.rho, g.vrr, g.vrr_vel, g.u_vr
    thr, D, Lc, delta, a1, a2 = sc.safety, sc.D, sc.ll_clearance, sc.delta, sc.k_ll[0], sc.k_ll[1]
    sw, llp = sup.switch, sup.ll
    with_ref, any_f, nearest = cf.with_ref, cf.any_f, cf.nearest
    N = x.shape[0]
    conflicts(rho, thr, g.near, cf)
    busy = False
    for i in range(N):
        busy = busy or s.mode[i] >= CASE1 or with_ref[i] or any_f[i]
    if not busy:
        keep_state(s, ns, u_vr, u)
        return
    min_dwell, hysteresis, exit_tol, max_dwell, circle_margin = (sw.min_dwell, sw.hysteresis, sw.exit_tol,
                                                                   sw.max_dwell, sw.circle_margin)
    px_zero = sw.px_zero
    prx, pry = x[0, 0], x[0, 1]
    base = Lc - delta
    copy_at(s, ns, 0)
    u[0, 0] = u_vr[0, 0]
    u[0, 1] = u_vr[0, 1]
    for i in range(1, N):
        pix, piy = x[i, 0], x[i, 1]
        vx, vy = vrr[i, 0], vrr[i, 1]
        wr, af, j = with_ref[i], any_f[i], nearest[i]
        mode, other = s.mode[i], s.other[i]
        side, t_switch, l1d, l2d = s.side[i], s.t_switch[i], s.l1d[i], s.l2d[i]
        # --- what the follower is in collision with now ---
        jj = max(j, 0)
        pjx, pjy = x[jj, 0], x[jj, 1]
        far_side = side_of_line(pjx, pjy, prx, pry, vx, vy) * side_of_line(pjx, pjy, prx, pry, pix, piy) < 0
        rear = af and rho[jj, 0] <= 2.0 * thr and far_side
        if wr and af:
            desired = CASE4
        elif wr:
            desired = CASE1
        elif rear:
            desired = CASE3
        elif af:
            desired = CASE2
        else:
            desired = 0
        # --- does the case in force handle every current conflict? ---
        new_f = af and j != other
        if mode == VR:
            uncovered = desired != 0
        elif mode == CASE1:
            uncovered = af
        elif mode == CASE2:
            uncovered = wr or new_f or desired == CASE3
        elif mode == CASE3:
            uncovered = wr or new_f
        elif mode == CASE4:
            uncovered = new_f
        else:
            uncovered = False
        # --- may the case in force end? ---
        can_end = False  # VR tracking: nothing to end (numpy computes the tests below for every follower;
        if CASE1 <= mode <= CASE4:  # they feed can_end alone, so VR followers skip them)
            oo = max(other, 0)
            pox, poy = x[oo, 0], x[oo, 1]
            pxx, pxy, pvx, pvy = 0.0, 0.0, 0.0, 0.0
            if s.leader2[i] == PX_LEADER:  # side != 0 there: numpy's _px computed P_x
                pxx, pxy = rear_point(pix, piy, pox, poy, Lc, side)
                if not px_zero:
                    pvx, pvy = vel[oo, 0], vel[oo, 1]
            p1x, p1y, _, _ = leader(s.leader1[i], i, x, vel, vrr, vrr_vel, pxx, pxy, pvx, pvy)
            p2x, p2y, _, _ = leader(s.leader2[i], i, x, vel, vrr, vrr_vel, pxx, pxy, pvx, pvy)
            pfx = pix + D * e[i, 0]
            pfy = piy + D * e[i, 1]
            l1 = math.hypot(pfx - p1x, pfy - p1y)
            l2 = math.hypot(pfx - p2x, pfy - p2y)
            reached = (abs(l1 - l1d) < exit_tol) and (abs(l2 - l2d) < exit_tol)
            timed_out = t - t_switch >= max_dwell
            rho_ir = rho[i, 0]
            rho_io = rho[i, oo]
            if rho_io == math.inf:  # beyond the conflict distance: not stored (engine/_pairs.py)
                rho_io = distance(x, i, oo)
            far = thr + hysteresis
            ok_r = (rho_ir > thr) and (
                (rho_ir > far)
                or opening_speed(pix, piy, x[0, 0], x[0, 1], u_vr[i, 0], e[i, 0], e[i, 1], vel[0, 0], vel[0, 1]) >= 0
            )
            ok_o = (rho_io > thr) and (
                (rho_io > far)
                or opening_speed(pix, piy, pox, poy, u_vr[i, 0], e[i, 0], e[i, 1], vel[oo, 0], vel[oo, 1]) >= 0
            )
            clear_r = rho_ir > thr
            clear_o = rho_io > thr
            if mode == CASE1:
                can_end = clear_r and ((ok_r and reached) or timed_out)
            elif mode == CASE2:
                can_end = clear_o and ((ok_o and reached) or timed_out)
            elif mode == CASE3:
                same_side = side_of_line(pox, poy, prx, pry, vx, vy) * side_of_line(pox, poy, prx, pry, pix, piy) > 0
                can_end = clear_o and same_side and (ok_o or timed_out)
            else:
                can_end = clear_r and clear_o and ((ok_r and ok_o and reached) or timed_out)
        # --- transitions ---
        dwell_ok = t - t_switch >= min_dwell
        go_case = uncovered and (dwell_ok or mode == VR)
        go_vr = (not uncovered) and can_end and dwell_ok
        if go_case:
            new_mode = desired
            new_other = 0 if desired == CASE1 else j
        elif go_vr:
            new_mode = VR
            new_other = -1
        else:
            new_mode = mode
            new_other = other
        no = max(new_other, 0)
        pnx, pny = x[no, 0], x[no, 1]
        awx = pnx - prx
        awy = pny - pry
        dx = pix - pnx
        dy = piy - pny
        ccw = -dy * awx + dx * awy >= 0
        if go_case and desired == CASE3:
            new_side = 1.0 if ccw else -1.0
        elif new_mode == CASE3:
            new_side = side
        else:
            new_side = 0.0
        # --- leaders and target lengths of the new mode ---
        if new_mode == CASE1 or new_mode == CASE4:
            leader1 = 0
        elif new_mode == CASE2 or new_mode == CASE3:
            leader1 = new_other
        else:
            leader1 = NO_LEADER
        if new_mode == CASE1 or new_mode == CASE2:
            leader2 = VRR_LEADER
        elif new_mode == CASE3:
            leader2 = PX_LEADER
        elif new_mode == CASE4:
            leader2 = new_other
        else:
            leader2 = NO_LEADER
        if new_mode == CASE1:
            l2_case = abs(math.hypot(vx - prx, vy - pry) - base) + delta
        elif new_mode == CASE2:
            l2_case = abs(math.hypot(vx - pnx, vy - pny) - base) + delta
        elif new_mode == CASE3:
            l2_case = delta
        elif new_mode == CASE4:
            l2_case = Lc
        else:
            l2_case = math.nan
        in_ll = new_mode >= CASE1
        new_l1d = Lc if in_ll else math.nan
        ns.mode[i] = new_mode
        ns.leader1[i] = leader1
        ns.leader2[i] = leader2
        ns.other[i] = new_other
        ns.side[i] = new_side
        ns.t_switch[i] = t if (go_case or go_vr) else t_switch
        ns.l1d[i] = new_l1d
        if not in_ll:
            ns.l2d[i] = math.nan
            u[i, 0] = u_vr[i, 0]
            u[i, 1] = u_vr[i, 1]
            continue
        pxx, pxy, pvx, pvy = 0.0, 0.0, 0.0, 0.0
        if leader2 == PX_LEADER:  # new_side != 0 there
            pxx, pxy = rear_point(pix, piy, pnx, pny, Lc, new_side)
            if not px_zero:
                pvx, pvy = vel[no, 0], vel[no, 1]
        p1x, p1y, v1x, v1y = leader(leader1, i, x, vel, vrr, vrr_vel, pxx, pxy, pvx, pvy)
        p2x, p2y, v2x, v2y = leader(leader2, i, x, vel, vrr, vrr_vel, pxx, pxy, pvx, pvy)
        new_l2d = feasible_length(math.hypot(p1x - p2x, p1y - p2y), new_l1d, l2_case, circle_margin)
        ns.l2d[i] = new_l2d
        u[i, 0], u[i, 1] = ll_control(
            (pix, piy, e[i, 0], e[i, 1], en[i, 0], en[i, 1]), D, (p1x, p1y, v1x, v1y), (p2x, p2y, v2x, v2y),
            (new_l1d, new_l2d), (a1, a2), llp,
        )
