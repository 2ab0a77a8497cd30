"""``baseline`` (Jongusuk-Mita) for one scenario at one step: ``Baseline.step``'s decision.

It mirrors the numpy class robot by robot (the same tests in the same order)
on one scenario's arrays, as :mod:`formation.engine._supervisors` says of
``proposed``: it reads the old state ``s`` (one scenario's
:class:`formation.supervisor.switching.LLState`) and writes the new one into
``ns`` and the commands into ``u``; ``g`` is the step's geometry, ``sc`` the
scenario's plant values, ``sup`` the supervisor's pack.
"""

from __future__ import annotations

import math

from numba import njit

from formation.contract import BASELINE, NO_LEADER, VR
from formation.engine._scalar import accessible_point, feasible_length, leader, ll_control
from formation.engine._supervisors import conflicts, keep_state
from formation.engine._tuples import copy_at


@njit(inline="always", cache=True, error_model="numpy")
def baseline_step(t, g, sc, sup, s, ns, u, cf) -> None:
    """``Baseline.step`` of one scenario (decide where busy, VR tracking elsewhere)."""
    x, e, en, vel, rho, vrr, vrr_vel, u_vr = g.x, g.e, g.en, g.vel, g.rho, g.vrr, g.vrr_vel, g.u_vr
    thr, D, Lc, a1, a2 = sc.safety, sc.D, sc.ll_clearance, sc.k_ll[0], sc.k_ll[1]
    sw, llp = sup.switch, sup.ll
    any_f, nearest = cf.any_f, cf.nearest
    N = x.shape[0]
    conflicts(rho, thr, g.near, cf)
    busy = False
    for i in range(N):
        busy = busy or s.mode[i] == BASELINE or any_f[i]
    if not busy:
        keep_state(s, ns, u_vr, u)
        return
    min_dwell, circle_margin, line_margin = sw.min_dwell, sw.circle_margin, sw.line_margin
    copy_at(s, ns, 0)
    u[0, 0] = u_vr[0, 0]
    u[0, 1] = u_vr[0, 1]
    for i in range(1, N):
        af, j = any_f[i], nearest[i]
        mode, other = s.mode[i], s.other[i]
        t_switch = s.t_switch[i]
        dwell_ok = t - t_switch >= min_dwell
        go_ll = af and ((mode == VR) or (dwell_ok and mode == BASELINE and j != other))
        rho_io = rho[i, max(other, 0)]  # inf beyond thr (engine/_pairs.py): compared with thr only
        go_vr = mode == BASELINE and (not go_ll) and dwell_ok and rho_io > thr
        if go_ll:
            new_mode, new_other = BASELINE, j
        elif go_vr:
            new_mode, new_other = VR, -1
        else:
            new_mode, new_other = mode, other
        in_ll = new_mode == BASELINE
        l1d = s.l1d[i] if in_ll else math.nan
        l2d = s.l2d[i] if in_ll else math.nan
        if go_ll:
            prx, pry = x[0, 0], x[0, 1]
            pjx, pjy = x[j, 0], x[j, 1]
            fx = x[i, 0] + D * e[i, 0]
            fy = x[i, 1] + D * e[i, 1]
            px, py = accessible_point(prx, pry, pjx, pjy, fx, fy, vrr[i, 0], vrr[i, 1], Lc, line_margin)
            l1d = math.hypot(px - prx, py - pry)
            l2d = math.hypot(px - pjx, py - pjy)
        leader1 = 0 if in_ll else NO_LEADER
        leader2 = new_other if in_ll else NO_LEADER
        ns.mode[i] = new_mode
        ns.leader1[i] = leader1
        ns.leader2[i] = leader2
        ns.other[i] = new_other
        ns.side[i] = s.side[i]
        ns.t_switch[i] = t if (go_ll or go_vr) else t_switch
        ns.l1d[i] = l1d
        if not in_ll:
            ns.l2d[i] = math.nan
            u[i, 0] = u_vr[i, 0]
            u[i, 1] = u_vr[i, 1]
            continue
        # leader_points(g, state, g.p, g.vel): codes here are robots (0 and the other follower)
        p1x, p1y, v1x, v1y = leader(leader1, i, x, vel, vrr, vrr_vel, x[i, 0], x[i, 1], vel[i, 0], vel[i, 1])
        p2x, p2y, v2x, v2y = leader(leader2, i, x, vel, vrr, vrr_vel, x[i, 0], x[i, 1], vel[i, 0], vel[i, 1])
        new_l2d = feasible_length(math.hypot(p1x - p2x, p1y - p2y), l1d, l2d, circle_margin)
        ns.l2d[i] = new_l2d
        u[i, 0], u[i, 1] = ll_control(
            (x[i, 0], x[i, 1], e[i, 0], e[i, 1], en[i, 0], en[i, 1]), D, (p1x, p1y, v1x, v1y), (p2x, p2y, v2x, v2y),
            (l1d, new_l2d), (a1, a2), llp,
        )
