"""The compiled simulation loop: one scenario per ``prange`` iteration, the time loop inside.

:func:`run_batch` is the numba twin of :func:`formation.sim.simulate_batch`
for the ``unicycle`` model: per step the geometry (``Geometry.of``), the
tally (``Tally.observe``), the supervisor (:data:`VR_ONLY`, :data:`PROPOSED`,
:data:`BASELINE_SUP`, :data:`CBF_SUP`, :data:`ORCA_SUP`), the actuator clip, the finiteness check, the event
rows (``detect_events``), the saved sample, the arc step and the pairs'
dips along it (``ArcTally``), in the numpy loop's order. Outputs are
written into arrays the caller allocates (:mod:`formation.engine.batch`
builds the ``BatchResult`` from them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from formation.contract import FORMATION_TOL, INTERVENTION, NO_LEADER
from formation.engine._arcs import scratch as arc_scratch
from formation.engine._cbf import cbf_step, scratch
from formation.engine._filter import filter_step
from formation.engine._memory import keep_alive, unmanaged
from formation.engine._orca import orca_step
from formation.engine._pairs import (
    CT_ROWS,
    TH_START,
    XY_ROWS,
    arc_pairs,
    observe_pairs,
    settle_arcs,
    settle_pairs,
    start_arcs,
    start_pairs,
)
from formation.engine._scalar import arc_step, clip
from formation.engine._stop import stopped
from formation.engine._supervisors import (
    L1D,
    L2D,
    LEADER1,
    LEADER2,
    MODE,
    OTHER,
    SW_FIELDS,
    baseline_step,
    keep_state,
    proposed_step,
)

#: Supervisor codes.
VR_ONLY, PROPOSED, BASELINE_SUP = 0, 1, 2
CBF_SUP = 3  # engine/_cbf.py
ORCA_SUP = 4  # engine/_orca.py
#: Columns of the integer event rows ``ev_i`` (and ``ev_f``: l1d, l2d, x, y).
EV_K, EV_KIND, EV_CASE, EV_MODE, EV_LEADER1, EV_LEADER2, EV_ROBOT, EV_OTHER = range(8)
#: Columns of ``bad`` (a scenario that went non-finite): step, robot, 0 state / 1 input, mode.
BAD_K, BAD_ROBOT, BAD_INPUT, BAD_MODE = range(4)


@njit(inline="always", cache=True, error_model="numpy")
def _geometry(x, vel_prev, u_ref, offset, k_vr, e, en, vel, vrr, vrr_vel, u_vr) -> None:
    """``Geometry.of`` of one scenario but ``rho``, into ``e, en, vel, vrr, vrr_vel, u_vr`` (N, 2)."""
    N = x.shape[0]
    for i in range(N):
        c = math.cos(x[i, 2])
        s = math.sin(x[i, 2])
        e[i, 0] = c
        e[i, 1] = s
        en[i, 0] = -s
        en[i, 1] = c
    vel[0, 0] = u_ref[0] * e[0, 0]
    vel[0, 1] = u_ref[0] * e[0, 1]
    for i in range(1, N):
        vel[i, 0] = vel_prev[i, 0] * e[i, 0]
        vel[i, 1] = vel_prev[i, 0] * e[i, 1]
    qx, qy = x[0, 0], x[0, 1]
    er0, er1, enr0, enr1 = e[0, 0], e[0, 1], en[0, 0], en[0, 1]
    vr_, wr_ = u_ref[0], u_ref[1]
    for i in range(N):
        r, l = offset[i, 0], offset[i, 1]
        vrr[i, 0] = qx - l * er0 - r * enr0
        vrr[i, 1] = qy - l * er1 - r * enr1
        a = vr_ + r * wr_
        b = l * wr_
        vrr_vel[i, 0] = a * er0 - b * enr0
        vrr_vel[i, 1] = a * er1 - b * enr1
    u_vr[0, 0] = u_ref[0]
    u_vr[0, 1] = u_ref[1]
    for i in range(1, N):  # formation.control.vr.vr_tracking
        r, l = offset[i, 0], offset[i, 1]
        px = x[i, 0] + l * e[i, 0] + r * en[i, 0]
        py = x[i, 1] + l * e[i, 1] + r * en[i, 1]
        w0 = vel[0, 0] + k_vr[0] * (qx - px)
        w1 = vel[0, 1] + k_vr[1] * (qy - py)
        omega = (en[i, 0] * w0 + en[i, 1] * w1) / l
        u_vr[i, 0] = (e[i, 0] * w0 + e[i, 1] * w1) + r * omega
        u_vr[i, 1] = omega


@njit(inline="always", cache=True, error_model="numpy")
def _sort_collisions(ev_i, ev_f, lo, hi) -> None:
    """Rows ``lo:hi`` (this step's collisions) in ``detect_events``' order: by (other, robot), i.e. (i, j)."""
    for a in range(lo + 1, hi):
        c = a
        while c > lo and (ev_i[c, EV_OTHER], ev_i[c, EV_ROBOT]) < (ev_i[c - 1, EV_OTHER], ev_i[c - 1, EV_ROBOT]):
            for f in range(ev_i.shape[1]):
                ev_i[c, f], ev_i[c - 1, f] = ev_i[c - 1, f], ev_i[c, f]
            for f in range(ev_f.shape[1]):
                ev_f[c, f], ev_f[c - 1, f] = ev_f[c - 1, f], ev_f[c, f]
            c -= 1


@njit(inline="always", cache=True, error_model="numpy")
def _events(k, x, rho, thr, guard, near, si, ni, sf, nf, mode_ll, mode_case, ev_i, ev_f, n):
    """``detect_events`` of one scenario: collision rows (i < j), then switch rows; the new row count.

    Only pairs on the near list can collide (every other pair is beyond
    ``thr`` and its guard is ``inf``, engine/_pairs.py); the list runs by
    ``j``, so the step's collision rows are then sorted by ``(i, j)``.
    """
    N = x.shape[0]
    cap = ev_i.shape[0]
    P0 = N * (N - 1) // 2
    n0 = n
    for j in range(N):
        for q in range(near[P0 + j], near[P0 + j + 1]):
            i = near[q]
            g = rho[i, j] - thr
            if guard[i, j] > 0 and g <= 0:
                if n < cap:
                    ev_i[n, EV_K] = k
                    ev_i[n, EV_KIND] = 0
                    ev_i[n, EV_CASE] = 0
                    ev_i[n, EV_MODE] = ni[MODE, j]
                    ev_i[n, EV_LEADER1] = NO_LEADER
                    ev_i[n, EV_LEADER2] = NO_LEADER
                    ev_i[n, EV_ROBOT] = j
                    ev_i[n, EV_OTHER] = i
                    ev_f[n, 0] = math.nan
                    ev_f[n, 1] = math.nan
                    ev_f[n, 2] = x[j, 0]
                    ev_f[n, 3] = x[j, 1]
                n += 1
            guard[i, j] = g
    _sort_collisions(ev_i, ev_f, n0, min(n, cap))
    for r in range(N):
        m = ni[MODE, r]
        if m != si[MODE, r]:
            if n < cap:
                to_ll = mode_ll[m] != 0
                ev_i[n, EV_K] = k
                ev_i[n, EV_KIND] = 1 if to_ll else 2
                ev_i[n, EV_CASE] = mode_case[m]
                ev_i[n, EV_MODE] = m
                ev_i[n, EV_LEADER1] = ni[LEADER1, r]
                ev_i[n, EV_LEADER2] = ni[LEADER2, r]
                ev_i[n, EV_ROBOT] = r
                ev_i[n, EV_OTHER] = ni[OTHER, r] if to_ll else si[OTHER, r]
                ev_f[n, 0] = nf[L1D, r]
                ev_f[n, 1] = nf[L2D, r]
                ev_f[n, 2] = x[r, 0]
                ev_f[n, 3] = x[r, 1]
            n += 1
    return n


@njit(inline="always", cache=True, error_model="numpy")
def _interventions(b, k, x, ni, active, flagged, interventions, episodes, ev_i, ev_f, n):
    """The numpy loop's ``flags``/``started``: tally the filtered robots, an ``intervention`` row per start."""
    cap = ev_i.shape[0]
    for r in range(x.shape[0]):
        started = active[r] and not flagged[r]
        flagged[r] = active[r]
        if active[r]:
            interventions[b, r] += 1
        if started:
            episodes[b, r] += 1
            if n < cap:
                ev_i[n, EV_K] = k
                ev_i[n, EV_KIND] = INTERVENTION
                ev_i[n, EV_CASE] = 0
                ev_i[n, EV_MODE] = ni[MODE, r]
                ev_i[n, EV_LEADER1] = -1
                ev_i[n, EV_LEADER2] = -1
                ev_i[n, EV_ROBOT] = r
                ev_i[n, EV_OTHER] = -1
                ev_f[n, 0] = math.nan
                ev_f[n, 1] = math.nan
                ev_f[n, 2] = x[r, 0]
                ev_f[n, 3] = x[r, 1]
            n += 1
    return n


@njit(cache=True, error_model="numpy")
def run_scenario(
    b, sup, q0, offset, u_ref, D, thr, Lc, delta, v_max, omega_max, k_vr, k_ll, dt, steps, every, llp, swp,
    px_zero, record, mode_ll, mode_case, si0, sf0, prediction, fp, op, cp,
    min_c, t_c, min_d, t_min, max_ref, last_out, final_err, switches, interventions, episodes, path, effort,
    saved_q, saved_u, saved_m, ev_i, ev_f, ev_n, bad, bad_vals, stop,
) -> None:
    """Simulate scenario ``b`` of the batch (see :func:`run_batch`)."""
    N = q0.shape[1]
    # owned arrays, and unmanaged views of them (and of the arguments) for the loop: no refcount atomics
    x_o = q0[b].copy()
    vel_prev_o = np.zeros((N, 2))
    f2 = np.empty((9, N, 2))  # e, en, vel, vrr, vrr_vel, u_vr, u, fA, fV
    f3 = np.empty((2, N, 3))  # fE, fP
    fNN = np.empty((2, N, N))  # rho, guard
    f1 = np.empty((6, N))  # fR, fb, fq (4 rows)
    state_o = np.empty((2, si0.shape[0], N), dtype=np.int64)
    fstate_o = np.empty((2, sf0.shape[0], N))
    flags_o = np.zeros((4, N), dtype=np.bool_)  # with_ref, any_f, active, flagged
    nearest_o = np.zeros(N, dtype=np.int64)
    no = N if sup == ORCA_SUP else 0  # orca's scratch (engine/_orca.py) and parameters
    orca_f, orca_1, orca_i = np.empty((9, no, 2)), np.empty((2, no)), np.zeros((4, no), dtype=np.int64)
    of, o1, oi, opb = unmanaged(orca_f), unmanaged(orca_1), unmanaged(orca_i), unmanaged(op[b])
    cbf_o = scratch(N if sup == CBF_SUP else 2)  # the cbf QP's scratch (engine/_cbf.py)
    lz_o = np.empty(N * (N - 1) // 2)  # engine/_pairs.py: the lazy tally's candidates,
    xy_o = np.empty((XY_ROWS, N))  # positions and marks,
    near_o = np.empty(N * (N - 1) // 2 + N + 1, dtype=np.int64)  # the near list
    arc_o = np.empty((2, N * (N - 1) // 2))  # the arcs' pass (engine/_pairs.py): running minima and distances,
    ct_o = np.empty((CT_ROWS, N))  # positions, headings, speeds and marks,
    aw_o = arc_scratch()  # the arcs' law's scratch
    x = unmanaged(x_o)
    vel_prev = unmanaged(vel_prev_o)
    vel_prev[0, 0] = u_ref[b, 0]
    vel_prev[0, 1] = u_ref[b, 1]
    e, en, vel, vrr = unmanaged(f2[0]), unmanaged(f2[1]), unmanaged(f2[2]), unmanaged(f2[3])
    vrr_vel, u_vr, u, fA = unmanaged(f2[4]), unmanaged(f2[5]), unmanaged(f2[6]), unmanaged(f2[7])
    fV = unmanaged(f2[8])
    fE, fP = unmanaged(f3[0]), unmanaged(f3[1])  # the safety filter's scratch
    rho, guard = unmanaged(fNN[0]), unmanaged(fNN[1])
    guard[:, :] = np.inf
    fR, fb, fq = unmanaged(f1[0]), unmanaged(f1[1]), unmanaged(f1[2:])
    si, ni = unmanaged(state_o[0]), unmanaged(state_o[1])
    sf, nf = unmanaged(fstate_o[0]), unmanaged(fstate_o[1])
    si[:, :] = si0
    ni[:, :] = si0
    sf[:, :] = sf0
    nf[:, :] = sf0
    with_ref, any_f = unmanaged(flags_o[0]), unmanaged(flags_o[1])
    active, flagged = unmanaged(flags_o[2]), unmanaged(flags_o[3])  # robots the filter changed (now, last step)
    nearest = unmanaged(nearest_o)
    cA, cG, cLU, cvec = unmanaged(cbf_o[0]), unmanaged(cbf_o[1]), unmanaged(cbf_o[2]), unmanaged(cbf_o[3])
    cpiv, cflags, cp = unmanaged(cbf_o[4]), unmanaged(cbf_o[5]), unmanaged(cp)
    lz, xy, near = unmanaged(lz_o), unmanaged(xy_o), unmanaged(near_o)
    mc, rk, ct, aw = unmanaged(arc_o[0]), unmanaged(arc_o[1]), unmanaged(ct_o), unmanaged(aw_o)
    th0 = ct[TH_START]
    ub, offb, kvb = unmanaged(u_ref[b]), unmanaged(offset[b]), unmanaged(k_vr[b])
    thr_b, D_b, Lc_b, delta_b = thr[b], D[b], Lc[b], delta[b]
    a1, a2 = k_ll[b, 0], k_ll[b, 1]
    vmax, wmax = v_max[b], omega_max[b]
    ev_ib, ev_fb = unmanaged(ev_i[b]), unmanaged(ev_f[b])
    llp, swp, fp = unmanaged(llp), unmanaged(swp), unmanaged(fp)
    mode_ll, mode_case = unmanaged(mode_ll), unmanaged(mode_case)
    min_d, t_min, max_ref, last_out = unmanaged(min_d), unmanaged(t_min), unmanaged(max_ref), unmanaged(last_out)
    min_c, t_c = unmanaged(min_c), unmanaged(t_c)
    final_err, switches, path, effort = unmanaged(final_err), unmanaged(switches), unmanaged(path), unmanaged(effort)
    interventions, episodes = unmanaged(interventions), unmanaged(episodes)
    start_pairs(b, min_d, rho, lz)
    start_arcs(x, mc, rk)
    cut = thr_b if sup <= BASELINE_SUP else math.inf  # rho beyond thr is not needed by these supervisors
    n = 0
    s = 0
    for k in range(steps + 1):
        if stopped(stop):  # the caller was interrupted (engine/_stop.py): the outputs are not used
            keep_alive(x_o, vel_prev_o, f2, f3, fNN, f1, state_o, fstate_o, flags_o, nearest_o, lz_o, xy_o, near_o)
            keep_alive(orca_f, orca_1, orca_i, cbf_o)
            return
        t = k * dt
        _geometry(x, vel_prev, ub, offb, kvb, e, en, vel, vrr, vrr_vel, u_vr)
        observe_pairs(b, t, (k - 1) * dt, x, cut, rho, guard, min_d, t_min, lz, xy, near)  # rho, Tally.observe's pairs
        # the rest of Tally.observe
        for i in range(N):
            max_ref[b, i] = max(max_ref[b, i], rho[i, 0])
            err = 0.0 if i == 0 else math.hypot(x[i, 0] - vrr[i, 0], x[i, 1] - vrr[i, 1])
            if err >= FORMATION_TOL:
                last_out[b, i] = t
            final_err[b, i] = err
        # the supervisor
        if sup == PROPOSED:
            proposed_step(t, x, e, en, vel, rho, vrr, vrr_vel, u_vr, thr_b, D_b, Lc_b, delta_b, a1, a2, llp, swp,
                          px_zero, si, sf, ni, nf, u, with_ref, any_f, nearest, near)
        elif sup == BASELINE_SUP:
            baseline_step(t, x, e, en, vel, rho, vrr, vrr_vel, u_vr, thr_b, D_b, Lc_b, delta_b, a1, a2, llp, swp,
                          px_zero, si, sf, ni, nf, u, with_ref, any_f, nearest, near)
        elif sup == ORCA_SUP:
            orca_step(x, e, u_vr, vel_prev, si, sf, ni, nf, vmax, wmax, dt, opb, of, o1, oi, u)
        else:
            keep_state(si, sf, ni, nf, u_vr, u)
            if sup == CBF_SUP:  # CBF.step: the followers' certified inputs
                cbf_step(x, e, u_vr, thr_b, vmax, wmax, cp, cA, cG, cLU, cvec, cpiv, cflags, u)
        if prediction != 0:  # SafetyFilter.step: the inner supervisor's commands, filtered
            filter_step(x, u, vel_prev, rho, D_b, vmax, wmax, dt, prediction, fp, fE, fP, fV, fR, fA, fb, fq, active,
                        cut, near, aw)
        # Unicycle.clip (row 0, the reference, untouched)
        for i in range(1, N):
            u[i, 0] = clip(u[i, 0], -vmax, vmax)
            u[i, 1] = clip(u[i, 1], -wmax, wmax)
        # _check_finite
        for i in range(N):
            ok_q = math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])
            ok_u = math.isfinite(u[i, 0]) and math.isfinite(u[i, 1])
            if not (ok_q and ok_u):
                bad[b, BAD_K] = k
                bad[b, BAD_ROBOT] = i
                bad[b, BAD_INPUT] = 0 if not ok_q else 1
                bad[b, BAD_MODE] = ni[MODE, i]
                for c in range(3):
                    bad_vals[b, c] = x[i, c] if not ok_q else (u[i, c] if c < 2 else math.nan)
                ev_n[b] = n
                settle_pairs(b, t, min_d, t_min, lz, xy)
                settle_arcs(b, min_d, t_min, min_c, t_c)
                keep_alive(x_o, vel_prev_o, f2, f3, fNN, f1, state_o, fstate_o, flags_o, nearest_o, lz_o, xy_o, near_o)
                keep_alive(orca_f, orca_1, orca_i, cbf_o, arc_o, ct_o, aw_o)
                return
        n = _events(k, x, rho, thr_b, guard, near, si, ni, sf, nf, mode_ll, mode_case, ev_ib, ev_fb, n)
        if prediction != 0:  # WrappedState.intervened: the tally, and a row for each intervention that starts
            n = _interventions(b, k, x, ni, active, flagged, interventions, episodes, ev_ib, ev_fb, n)
        if record and (k % every == 0 or k == steps):
            for i in range(N):
                saved_q[s, b, i, 0] = x[i, 0]
                saved_q[s, b, i, 1] = x[i, 1]
                saved_q[s, b, i, 2] = x[i, 2]
                saved_u[s, b, i, 0] = u[i, 0]
                saved_u[s, b, i, 1] = u[i, 1]
                saved_m[s, b, i] = ni[MODE, i]
            s += 1
        for i in range(N):
            if ni[MODE, i] != si[MODE, i]:
                switches[b, i] += 1
        si, ni = ni, si
        sf, nf = nf, sf
        if k < steps:
            for i in range(N):
                v, w = u[i, 0], u[i, 1]
                path[b, i] += abs(v) * dt
                effort[b, i] += (v * v + w * w) * dt
                th0[i] = x[i, 2]
                x[i, 0], x[i, 1], x[i, 2] = arc_step(x[i, 0], x[i, 1], x[i, 2], v, w, dt)
                vel_prev[i, 0] = v
                vel_prev[i, 1] = w
            arc_pairs(b, t, dt, xy, e, ct, x, u, min_c, t_c, mc, rk, aw)  # ArcTally: the step's arcs
    ev_n[b] = n
    settle_pairs(b, steps * dt, min_d, t_min, lz, xy)
    settle_arcs(b, min_d, t_min, min_c, t_c)
    keep_alive(x_o, vel_prev_o, f2, f3, fNN, f1, state_o, fstate_o, flags_o, nearest_o, lz_o, xy_o, near_o)
    keep_alive(orca_f, orca_1, orca_i, cbf_o, arc_o, ct_o, aw_o)


@njit(parallel=True, cache=True, error_model="numpy", nogil=True)
def run_batch(
    sup, q0, offset, u_ref, D, thr, Lc, delta, v_max, omega_max, k_vr, k_ll, dt, steps, every, llp, swp,
    px_zero, record, mode_ll, mode_case, si0, sf0, prediction, fp, op, cp,
    min_c, t_c, min_d, t_min, max_ref, last_out, final_err, switches, interventions, episodes, path, effort,
    saved_q, saved_u, saved_m, ev_i, ev_f, ev_n, bad, bad_vals, stop,
) -> None:
    """Simulate every scenario of a batch, ``prange`` over scenarios.

    Inputs are the plant's arrays (``thr`` its ``safety``, ``Lc`` its
    ``ll_clearance``), the supervisor code ``sup``, the initial packed state
    ``si0`` (4, N), ``sf0`` (4, N), each mode's l-l flag and case, the safety
    filter's ``prediction`` code and values ``fp`` (:mod:`formation.engine._filter`),
    orca's ``op`` (B, ``OP_FIELDS``: engine/_orca.py) and the cbf values ``cp``
    (:data:`formation.engine._cbf.CP_FIELDS`). Outputs,
    filled in place: the :class:`~formation.metrics.Tally` arrays (initialised
    by the caller as ``Tally.new`` does, in its order: ``min_c``, ``t_c`` the
    continuous minima, ``min_d``, ``t_min`` those at the steps), the saved samples (``record``), the
    event rows ``ev_i`` (B, cap, 8), ``ev_f`` (B, cap, 4) and their count
    ``ev_n`` (B,) (a count above ``cap``: rows were dropped, run again with
    more room), and ``bad`` (B, 4) with ``bad_vals`` (B, 3) for a scenario
    that went non-finite (``bad[b, 0] = -1`` otherwise). ``stop`` (1,) int64
    is the caller's stop flag (:mod:`formation.engine._stop`): once set, every
    scenario returns at its next step. The kernel releases the GIL (``nogil``),
    so it can run in a helper thread (:func:`formation.engine.runtime.call`).
    The scenario index is passed as ``int64``, as :func:`run_batch_serial`'s
    (``prange`` counts in ``uint64``): one compiled ``run_scenario`` for both.
    """
    for b in prange(q0.shape[0]):
        run_scenario(
            np.int64(b), sup, q0, offset, u_ref, D, thr, Lc, delta, v_max, omega_max, k_vr, k_ll, dt, steps, every,
            llp, swp,
            px_zero, record, mode_ll, mode_case, si0, sf0, prediction, fp, op, cp,
            min_c, t_c, min_d, t_min, max_ref, last_out, final_err, switches, interventions, episodes, path, effort,
            saved_q, saved_u, saved_m, ev_i, ev_f, ev_n, bad, bad_vals, stop,
        )


@njit(cache=True, error_model="numpy", nogil=True)
def run_batch_serial(
    sup, q0, offset, u_ref, D, thr, Lc, delta, v_max, omega_max, k_vr, k_ll, dt, steps, every, llp, swp,
    px_zero, record, mode_ll, mode_case, si0, sf0, prediction, fp, op, cp,
    min_c, t_c, min_d, t_min, max_ref, last_out, final_err, switches, interventions, episodes, path, effort,
    saved_q, saved_u, saved_m, ev_i, ev_f, ev_n, bad, bad_vals, stop,
) -> None:
    """:func:`run_batch` in this thread: for a batch too small to share out (no thread start-up and join)."""
    for b in range(q0.shape[0]):
        run_scenario(
            b, sup, q0, offset, u_ref, D, thr, Lc, delta, v_max, omega_max, k_vr, k_ll, dt, steps, every, llp, swp,
            px_zero, record, mode_ll, mode_case, si0, sf0, prediction, fp, op, cp,
            min_c, t_c, min_d, t_min, max_ref, last_out, final_err, switches, interventions, episodes, path, effort,
            saved_q, saved_u, saved_m, ev_i, ev_f, ev_n, bad, bad_vals, stop,
        )


__all__ = [
    "BASELINE_SUP", "CBF_SUP", "ORCA_SUP", "PROPOSED", "SW_FIELDS", "VR_ONLY", "run_batch", "run_batch_serial",
    "run_scenario",
]
