"""The compiled simulation loop: one scenario per ``prange`` iteration, the time loop inside.

:func:`run_batch` is the numba twin of :func:`formation.sim.simulate_batch`
for the ``unicycle`` model: per step the geometry (``Geometry.of``), the
tally (``Tally.observe``), the supervisor (its code, :mod:`formation.engine.registry`),
the actuator clip, the finiteness check, the event rows (``detect_events``),
the saved sample, the arc step and the pairs' dips along it (``ArcTally``),
in the numpy loop's order. Its arguments are the named tuples of
:mod:`formation.engine.layout`; outputs are written into arrays the caller
allocates (:mod:`formation.engine.batch` builds the ``BatchResult`` from them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from formation.contract import FORMATION_TOL, INTERVENTION, NO_LEADER
from formation.engine._arcs import scratch as arc_scratch
from formation.engine._backup import backup_step
from formation.engine._baseline import baseline_step
from formation.engine._cbf import cbf_step, scratch
from formation.engine._filter import filter_step
from formation.engine._frames import (
    ArcsWork,
    BackupWork,
    CbfWork,
    Conflicts,
    Events,
    FilterWork,
    Geo,
    OrcaWork,
    PairsWork,
)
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
from formation.engine._supervisors import keep_state, proposed_step
from formation.engine._tuples import at, fresh, nest, unmanaged_all

#: Supervisor codes (the registry's, :mod:`formation.engine.registry`).
VR_ONLY, PROPOSED, BASELINE_SUP, CBF_SUP, ORCA_SUP = 0, 1, 2, 3, 4
#: Robot model codes (the registry's ``compiled_model``): the plant pack's ``model``.
MODEL_UNICYCLE, MODEL_UNICYCLE_ACCEL, MODEL_BICYCLE = 0, 1, 2
#: Columns of the integer event rows ``ev_i``.
EV_K, EV_KIND, EV_CASE, EV_MODE, EV_LEADER1, EV_LEADER2, EV_ROBOT, EV_OTHER = range(8)
EV_INTS = 8
#: Columns of the float event rows ``ev_f``.
EV_L1D, EV_L2D, EV_X, EV_Y = range(4)
EV_FLOATS = 4
#: Columns of ``bad`` (a scenario that went non-finite): step, robot, 0 state / 1 input, mode.
BAD_K, BAD_ROBOT, BAD_INPUT, BAD_MODE = range(4)
BAD_COLUMNS = 4


@njit(inline="always", cache=True, error_model="numpy")
def _geometry(x, vel_prev, sc, g) -> None:
    """``Geometry.of`` of one scenario but ``rho``, into ``g``'s ``e, en, vel, vrr, vrr_vel, u_vr`` (N, 2)."""
    N = x.shape[0]
    e, en, vel, vrr, vrr_vel, u_vr = g.e, g.en, g.vel, g.vrr, g.vrr_vel, g.u_vr
    u_ref, offset, k_vr = sc.u_ref, sc.offset, sc.k_vr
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
def _swap_rows(ev, a, c) -> None:
    """Exchange event rows ``a`` and ``c``."""
    for f in range(EV_INTS):
        ev.ev_i[a, f], ev.ev_i[c, f] = ev.ev_i[c, f], ev.ev_i[a, f]
    for f in range(EV_FLOATS):
        ev.ev_f[a, f], ev.ev_f[c, f] = ev.ev_f[c, f], ev.ev_f[a, f]


@njit(inline="always", cache=True, error_model="numpy")
def _sort_collisions(ev, lo, hi) -> None:
    """Rows ``lo:hi`` (this step's collisions) in ``detect_events``' order: by (other, robot), i.e. (i, j)."""
    ev_i = ev.ev_i
    for a in range(lo + 1, hi):
        c = a
        while c > lo and (ev_i[c, EV_OTHER], ev_i[c, EV_ROBOT]) < (ev_i[c - 1, EV_OTHER], ev_i[c - 1, EV_ROBOT]):
            _swap_rows(ev, c, c - 1)
            c -= 1


@njit(inline="always", cache=True, error_model="numpy")
def _row(ev, n, k, kind, r, mode, case, leader1, leader2, other) -> int:
    """The integer columns of event row ``n`` (if there is room): step ``k``, ``kind``, robot ``r``..."""
    if n < ev.ev_i.shape[0]:
        ev_i = ev.ev_i
        ev_i[n, EV_K] = k
        ev_i[n, EV_KIND] = kind
        ev_i[n, EV_CASE] = case
        ev_i[n, EV_MODE] = mode
        ev_i[n, EV_LEADER1] = leader1
        ev_i[n, EV_LEADER2] = leader2
        ev_i[n, EV_ROBOT] = r
        ev_i[n, EV_OTHER] = other
    return n + 1


@njit(inline="always", cache=True, error_model="numpy")
def _row_at(ev, n, l1d, l2d, px, py) -> None:
    """The float columns of event row ``n - 1`` (the row :func:`_row` just counted), if there was room."""
    if n - 1 < ev.ev_f.shape[0]:
        ev_f = ev.ev_f
        ev_f[n - 1, EV_L1D] = l1d
        ev_f[n - 1, EV_L2D] = l2d
        ev_f[n - 1, EV_X] = px
        ev_f[n - 1, EV_Y] = py


@njit(inline="always", cache=True, error_model="numpy")
def _events(k, g, thr, guard, s, ns, sup, ev, n) -> int:
    """``detect_events`` of one scenario: collision rows (i < j), then switch rows; the new row count.

    Only pairs on the near list can collide (every other pair is beyond
    ``thr`` and its guard is ``inf``, engine/_pairs.py); the list runs by
    ``j``, so the step's collision rows are then sorted by ``(i, j)``.
    """
    x, rho, near = g.x, g.rho, g.near
    N = x.shape[0]
    P0 = N * (N - 1) // 2
    n0 = n
    for j in range(N):
        for q in range(near[P0 + j], near[P0 + j + 1]):
            i = near[q]
            gap = rho[i, j] - thr
            if guard[i, j] > 0 and gap <= 0:
                n = _row(ev, n, k, 0, j, ns.mode[j], 0, NO_LEADER, NO_LEADER, i)
                _row_at(ev, n, math.nan, math.nan, x[j, 0], x[j, 1])
            guard[i, j] = gap
    _sort_collisions(ev, n0, min(n, ev.ev_i.shape[0]))
    for r in range(N):
        m = ns.mode[r]
        if m != s.mode[r]:
            to_ll = sup.mode_ll[m] != 0
            other = ns.other[r] if to_ll else s.other[r]
            n = _row(ev, n, k, 1 if to_ll else 2, r, m, sup.mode_case[m], ns.leader1[r], ns.leader2[r], other)
            _row_at(ev, n, ns.l1d[r], ns.l2d[r], x[r, 0], x[r, 1])
    return n


@njit(inline="always", cache=True, error_model="numpy")
def _interventions(b, k, x, ns, flags, tally, ev, n) -> int:
    """The numpy loop's ``flags``/``started``: tally the filtered robots, an ``intervention`` row per start.

    ``flags`` is (active, flagged): the robots the filter changed now and at the last step.
    """
    active, flagged = flags
    for r in range(x.shape[0]):
        started = active[r] and not flagged[r]
        flagged[r] = active[r]
        if active[r]:
            tally.interventions[b, r] += 1
        if started:
            tally.intervention_episodes[b, r] += 1
            n = _row(ev, n, k, INTERVENTION, r, ns.mode[r], 0, -1, -1, -1)
            _row_at(ev, n, math.nan, math.nan, x[r, 0], x[r, 1])
    return n


@njit(inline="always", cache=True, error_model="numpy")
def _observe(b, t, g, sc, tally) -> None:
    """The rest of ``Tally.observe`` (the pairs' part is :func:`formation.engine._pairs.observe_pairs`)."""
    x, rho, vrr = g.x, g.rho, g.vrr
    for i in range(x.shape[0]):
        tally.max_ref_distance[b, i] = max(tally.max_ref_distance[b, i], rho[i, 0])
        if rho[i, 0] > sc.comm_range:
            tally.out_of_range_steps[b, i] += 1
        err = 0.0 if i == 0 else math.hypot(x[i, 0] - vrr[i, 0], x[i, 1] - vrr[i, 1])
        if err >= FORMATION_TOL:
            tally.last_out[b, i] = t
        tally.final_error[b, i] = err


@njit(inline="always", cache=True, error_model="numpy")
def _decide(t, g, vel_prev, sc, sup, s, ns, u, work) -> None:
    """The supervisor of code ``sup.code``: the commands into ``u``, the new state into ``ns``.

    ``work`` is (conflicts, orca's, cbf's scratch; the orca and cbf packs of this scenario).
    """
    cf, ow, cw, op, cp = work
    code = sup.code
    if code == PROPOSED:
        proposed_step(t, g, sc, sup, s, ns, u, cf)
    elif code == BASELINE_SUP:
        baseline_step(t, g, sc, sup, s, ns, u, cf)
    elif code == ORCA_SUP:
        orca_step(g, vel_prev, s, ns, sc, op, ow, u)
    else:
        keep_state(s, ns, g.u_vr, u)
        if code == CBF_SUP:  # CBF.step: the followers' certified inputs
            cbf_step(g, sc, cp, cw, u)


@njit(inline="always", cache=True, error_model="numpy")
def _nonfinite(b, k, x, vel, u, ns, out) -> bool:
    """``_check_finite``: the first robot with a non-finite state or input into ``out.bad`` (True if any).

    The state is the pose, and for ``unicycle-accel`` the velocity ``vel`` it holds (finite where the inputs
    were: :func:`_advance`); ``out.bad_vals`` gets the pose and ``vel`` (the caller shows the model's states).
    """
    for i in range(x.shape[0]):
        ok_q = math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])
        ok_u = math.isfinite(u[i, 0]) and math.isfinite(u[i, 1])
        if not (ok_q and ok_u):
            out.bad[b, BAD_K] = k
            out.bad[b, BAD_ROBOT] = i
            out.bad[b, BAD_INPUT] = 0 if not ok_q else 1
            out.bad[b, BAD_MODE] = ns.mode[i]
            for c in range(5):
                if not ok_q:
                    out.bad_vals[b, c] = x[i, c] if c < 3 else vel[i, c - 3]
                else:
                    out.bad_vals[b, c] = u[i, c] if c < 2 else math.nan
            return True
    return False


@njit(inline="always", cache=True, error_model="numpy")
def _save(b, s, x, vel, u, ns, out) -> None:
    """Saved sample ``s`` of scenario ``b``: the model's states (the pose, then ``unicycle-accel``'s velocity)."""
    held = out.saved_q.shape[3] == 5
    for i in range(x.shape[0]):
        out.saved_q[s, b, i, 0] = x[i, 0]
        out.saved_q[s, b, i, 1] = x[i, 1]
        out.saved_q[s, b, i, 2] = x[i, 2]
        if held:
            out.saved_q[s, b, i, 3] = vel[i, 0]
            out.saved_q[s, b, i, 4] = vel[i, 1]
        out.saved_u[s, b, i, 0] = u[i, 0]
        out.saved_u[s, b, i, 1] = u[i, 1]
        out.saved_m[s, b, i] = ns.mode[i]


@njit(inline="always", cache=True, error_model="numpy")
def _clip(u, sc) -> None:
    """``Dynamics.clip`` of the followers' commands (row 0, the reference, untouched): the speed and turn-rate
    limits, then for ``bicycle`` the curvature bound ``|omega| <= |v| tan(steer_max) / wheelbase``."""
    for i in range(1, u.shape[0]):
        u[i, 0] = clip(u[i, 0], -sc.v_max, sc.v_max)
        u[i, 1] = clip(u[i, 1], -sc.omega_max, sc.omega_max)
        if sc.model == MODEL_BICYCLE:
            bound = abs(u[i, 0]) * sc.curvature
            u[i, 1] = clip(u[i, 1], -bound, bound)


@njit(inline="always", cache=True, error_model="numpy")
def _advance(b, dt, x, u, vel_prev, th0, tally, sc) -> None:
    """The step of every robot along the arc of the velocity it holds, its path length and control effort.

    The velocity is the command (``Dynamics.velocity``), for ``unicycle-accel``'s followers the held velocity
    ``vel_prev`` moved towards it by at most ``accel dt`` and ``alpha dt``; it becomes ``vel_prev``.
    """
    ramp = sc.model == MODEL_UNICYCLE_ACCEL
    for i in range(x.shape[0]):
        v, w = u[i, 0], u[i, 1]
        if ramp and i > 0:
            dv, dw = sc.accel * dt, sc.alpha * dt
            v = vel_prev[i, 0] + clip(v - vel_prev[i, 0], -dv, dv)
            w = vel_prev[i, 1] + clip(w - vel_prev[i, 1], -dw, dw)
        tally.path_length[b, i] += abs(v) * dt
        tally.effort[b, i] += (v * v + w * w) * dt
        th0[i] = x[i, 2]
        x[i, 0], x[i, 1], x[i, 2] = arc_step(x[i, 0], x[i, 1], x[i, 2], v, w, dt)
        vel_prev[i, 0] = v
        vel_prev[i, 1] = w


@njit(cache=True, error_model="numpy")
def _backup_work(plans, b, N: int, C: int):
    """Scenario ``b``'s :class:`~formation.engine._frames.BackupWork` (owned arrays): its committed plans and
    barriers from ``plans``, the counters as ``BackupFilter.init`` sets them, scratch for ``C`` candidates."""
    K = plans.plan_u.shape[2]
    return BackupWork(
        plans.plan_p[b].copy(), plans.plan_u[b].copy(), plans.plan_vb[b].copy(), plans.plan_b[b].copy(),
        plans.plan_vm[b].copy(), plans.barrier[b].copy(), np.zeros((5, N), dtype=np.int64), np.full(N, np.inf),
        np.empty(N), np.zeros((2, N), dtype=np.bool_), np.zeros(N, dtype=np.int64), np.empty(N), np.empty(N),
        np.empty((C, K + 1, 2)), np.empty((C, K, 2)), np.empty(C), np.empty((C, N)),
    )


@njit(cache=True, error_model="numpy")
def run_scenario(b, plant, head, params, init, plans, tally, out, record, stop) -> None:
    """Simulate scenario ``b`` of the batch (see :func:`run_batch`)."""
    sup = nest(head, params)
    N = plant.q0.shape[1]
    # owned arrays, and unmanaged views of them (and of the arguments) for the loop: no refcount atomics
    sc = unmanaged_all(at(plant, b))
    x_o = plant.q0[b].copy()
    vel_prev_o = np.zeros((N, 2))
    f2 = np.empty((13, N, 2))  # e, en, vel, vrr, vrr_vel, u_vr, u, fA, fV, fU0, fUP, fU0P, fVP
    f3 = np.empty((4, N, 3))  # fE, fP, fC, fXP
    fNN = np.empty((3, N, N))  # rho, guard, fRP
    f1 = np.empty((11, N))  # fR, fb, fq (4 rows), fCR, fPR, fUM, fPRP, fUMP
    order_o = np.empty(N, dtype=np.int64)  # the filter's new order (engine/_filter._promote)
    s_o, ns_o = fresh(init, b), fresh(init, b)
    flags_o = np.zeros((5, N), dtype=np.bool_)  # with_ref, any_f, active, flagged, the filter's AP
    nearest_o = np.zeros(N, dtype=np.int64)
    no = N if sup.code == ORCA_SUP else 0  # orca's scratch (engine/_orca.py)
    orca_o = (np.empty((9, no, 2)), np.empty((2, no)), np.zeros((4, no), dtype=np.int64))
    cbf_o = scratch(N if sup.code == CBF_SUP else 2)  # the cbf QP's scratch (engine/_cbf.py)
    lz_o = np.empty(N * (N - 1) // 2)  # engine/_pairs.py: the lazy tally's candidates,
    xy_o = np.empty((XY_ROWS, N))  # positions and marks,
    near_o = np.empty(N * (N - 1) // 2 + N + 1, dtype=np.int64)  # the near list
    arc_o = np.empty((2, N * (N - 1) // 2))  # the arcs' pass (engine/_pairs.py): running minima and distances,
    ct_o = np.empty((CT_ROWS, N))  # positions, headings, speeds and marks,
    aw_o = arc_scratch()  # the arcs' law's scratch
    bp = at(sup.backup, b)
    bw_o = _backup_work(plans, b, N, 2 * bp.offsets.shape[0] if sup.backed != 0 else 1)  # engine/_backup.py
    bw = unmanaged_all(bw_o)
    x = unmanaged(x_o)
    vel_prev = unmanaged(vel_prev_o)
    vel_prev[0, 0] = sc.u_ref[0]
    vel_prev[0, 1] = sc.u_ref[1]
    rho, guard = unmanaged(fNN[0]), unmanaged(fNN[1])
    guard[:, :] = np.inf
    near, u, xy = unmanaged(near_o), unmanaged(f2[6]), unmanaged(xy_o)
    g = Geo(x, unmanaged(f2[0]), unmanaged(f2[1]), unmanaged(f2[2]), rho, unmanaged(f2[3]), unmanaged(f2[4]),
            unmanaged(f2[5]), near)
    s, ns = unmanaged_all(s_o), unmanaged_all(ns_o)
    cf = Conflicts(unmanaged(flags_o[0]), unmanaged(flags_o[1]), unmanaged(nearest_o))
    flags = (unmanaged(flags_o[2]), unmanaged(flags_o[3]))  # robots the filter changed (now, last step)
    fw = FilterWork(unmanaged(f3[0]), unmanaged(f3[1]), unmanaged(f2[8]), unmanaged(f1[0]), unmanaged(f2[7]),
                    unmanaged(f1[1]), unmanaged(f1[2:6]), unmanaged(aw_o), unmanaged(f3[2]), unmanaged(f1[6]),
                    unmanaged(f1[7]), unmanaged(f1[8]), unmanaged(f2[9]), unmanaged(order_o), unmanaged(f3[3]),
                    unmanaged(fNN[2]), unmanaged(f2[10]), unmanaged(f2[11]), unmanaged(f2[12]), unmanaged(f1[9]),
                    unmanaged(f1[10]), unmanaged(flags_o[4]))
    work = (cf, unmanaged_all(OrcaWork(*orca_o)), unmanaged_all(CbfWork(*cbf_o)), unmanaged_all(at(sup.orca, b)),
            at(sup.cbf, b))
    fp = at(sup.filter, b)
    pw = PairsWork(rho, guard, unmanaged(lz_o), xy, near)
    aw = ArcsWork(xy, unmanaged(ct_o), unmanaged(arc_o[0]), unmanaged(arc_o[1]), unmanaged(aw_o))
    ev = Events(unmanaged(out.ev_i[b]), unmanaged(out.ev_f[b]))
    tl = unmanaged_all(tally)
    th0 = aw.ct[TH_START]
    start_pairs(b, tl.min_distance_at_steps, rho, pw.lz)
    start_arcs(x, aw.mc, aw.rk)
    cut = sc.safety if sup.code <= BASELINE_SUP else math.inf  # rho beyond thr is not needed by these supervisors
    n = 0
    k_saved = 0
    dt, steps, every = plant.dt, plant.steps, plant.save_every
    for k in range(steps + 1):
        if stopped(stop):  # the caller was interrupted (engine/_stop.py): the outputs are not used
            break
        t = k * dt
        _geometry(x, vel_prev, sc, g)
        observe_pairs(b, t, (k - 1) * dt, x, cut, pw, tl)  # rho, Tally.observe's pairs
        _observe(b, t, g, sc, tl)
        _decide(t, g, vel_prev, sc, sup, s, ns, u, work)
        if sup.prediction != 0:  # SafetyFilter.step: the inner supervisor's commands, filtered
            filter_step(g, u, vel_prev, sc, dt, sup.prediction, fp, fw, flags[0], cut)
        elif sup.backed != 0:  # BackupFilter.step
            backup_step(g, u, vel_prev, sc, dt, bp, bw, fw, flags[0])
        _clip(u, sc)
        if _nonfinite(b, k, x, vel_prev, u, ns, out):
            out.ev_n[b] = n
            settle_pairs(b, t, tl.min_distance_at_steps, tl.t_min_distance_at_steps, pw.lz, xy)
            settle_arcs(b, tl)
            break
        n = _events(k, g, sc.safety, guard, s, ns, sup, ev, n)
        if sup.prediction != 0 or sup.backed != 0:  # WrappedState.intervened: the tally, a row per start
            n = _interventions(b, k, x, ns, flags, tl, ev, n)
        if record and (k % every == 0 or k == steps):
            _save(b, k_saved, x, vel_prev, u, ns, out)
            k_saved += 1
        for i in range(N):
            if ns.mode[i] != s.mode[i]:
                tl.switches[b, i] += 1
        s, ns = ns, s
        if k < steps:
            _advance(b, dt, x, u, vel_prev, th0, tl, sc)
            arc_pairs(b, t, dt, x, vel_prev, g.e, aw, tl)  # ArcTally: the step's arcs, of the velocities held
        else:
            out.ev_n[b] = n
            settle_pairs(b, steps * dt, tl.min_distance_at_steps, tl.t_min_distance_at_steps, pw.lz, xy)
            settle_arcs(b, tl)
    keep_alive(x_o, vel_prev_o, f2, f3, fNN, f1, flags_o, nearest_o, lz_o, xy_o, near_o, arc_o, ct_o, aw_o,
               order_o)
    keep_alive(s_o, ns_o, orca_o, cbf_o, bw_o)


@njit(parallel=True, cache=True, error_model="numpy", nogil=True)
def run_batch(plant, head, params, init, plans, tally, out, record, stop) -> None:
    """Simulate every scenario of a batch, ``prange`` over scenarios.

    The arguments are the named tuples of :mod:`formation.engine.layout`:
    ``plant`` (:data:`~formation.engine.layout.PlantPack`), ``head`` and
    ``params`` (the supervisor's :data:`~formation.engine._frames.SupervisorPack`
    made flat, ``layout.flat``: its code, the filter's prediction code, its
    modes, and its parameter packs' values; ``prange`` takes flat tuples only), ``init``
    (the initial :data:`~formation.engine.layout.LLStatePack`, (B, N) each), ``plans``
    (:data:`~formation.engine.layout.PlansPack`: the backup filter's committed plans at the start),
    ``tally`` (:data:`~formation.engine.layout.TallyPack`, initialised by the
    caller as ``Tally.new`` does, filled in place) and ``out``
    (:data:`~formation.engine.layout.OutputPack`): the saved samples
    (``record``), the event rows ``ev_i`` (B, cap, :data:`EV_INTS`), ``ev_f``
    (B, cap, :data:`EV_FLOATS`) and their count ``ev_n`` (B,) (a count above
    ``cap``: rows were dropped, run again with more room), and ``bad`` (B,
    :data:`BAD_COLUMNS`) with ``bad_vals`` (B, 3) for a scenario that went
    non-finite (``bad[b, 0] = -1`` otherwise). ``stop`` (1,) int64 is the
    caller's stop flag (:mod:`formation.engine._stop`): once set, every
    scenario returns at its next step. The kernel releases the GIL
    (``nogil``), so it can run in a helper thread
    (:func:`formation.engine.runtime.call`). The scenario index is passed as
    ``int64``, as :func:`run_batch_serial`'s (``prange`` counts in
    ``uint64``): one compiled ``run_scenario`` for both.
    """
    for b in prange(plant.q0.shape[0]):
        run_scenario(np.int64(b), plant, head, params, init, plans, tally, out, record, stop)


@njit(cache=True, error_model="numpy", nogil=True)
def run_batch_serial(plant, head, params, init, plans, tally, out, record, stop) -> None:
    """:func:`run_batch` in this thread: for a batch too small to share out (no thread start-up and join)."""
    for b in range(plant.q0.shape[0]):
        run_scenario(b, plant, head, params, init, plans, tally, out, record, stop)


__all__ = [
    "BAD_COLUMNS", "BASELINE_SUP", "CBF_SUP", "EV_FLOATS", "EV_INTS", "ORCA_SUP", "PROPOSED", "VR_ONLY", "run_batch",
    "run_batch_serial", "run_scenario",
]
