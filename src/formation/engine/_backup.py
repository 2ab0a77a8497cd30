"""The backup filter of one scenario at one step (:class:`formation.safety.BackupFilter`).

:func:`backup_step` mirrors ``BackupFilter.step`` and
:func:`formation.safety.backup_chain.backup_inputs` follower by follower,
down the priority chain: the escape rule, the candidates' first steps
(nominal, slide, the one-step filter's smooth candidate and fallback arc, in
``backup_inputs``' passes), each followed by the backups of the family
rolled out from where it ends (``backup.profiles``, ``backup.antiderivative``
with every segment added, ``backup.rollout``), checked against the other
robots' committed plans (``backup.clearance``); the first accepted becomes
the follower's plan, else it keeps its committed backup. Every value is
computed with the numpy code's operations in its order (``argmax`` is "the
first of the largest, a NaN first"), so the plans and commands are the numpy
filter's to the last bit.

The committed plans are the scenario's :class:`~formation.engine._frames.BackupWork`
(from the start certificate, :func:`formation.safety.certificate.certify_start`,
computed on the numpy side); ``bp`` is its :class:`~formation.safety.backup.BackupParams`
pack (:data:`formation.engine.layout.BackupPack`: ``barrier`` ``2D + margin``,
``turn`` the backups' turn-rate limit, ``offsets``).
"""

from __future__ import annotations

import math

from numba import njit

from formation.contract import (
    BACKUP_BACKUP,
    BACKUP_FALLBACK,
    BACKUP_NOMINAL,
    BACKUP_SHY,
    BACKUP_SLIDE,
    BACKUP_SMOOTH,
)
from formation.engine._discs import nearest_outside
from formation.engine._filter import arc_to_point, smooth_candidate
from formation.engine._pairs import distance
from formation.engine._scalar import arc_step, clip, maximum, minimum

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Rows of ``BackupWork.ints``: the stage, steps parked on the backup, stalled, since the last improvement,
#: escape steps left.
STAGE, PARKED, STALLED, SINCE, ESCAPE = range(5)
#: The robot model code whose velocity ramps (``engine._loop.MODEL_UNICYCLE_ACCEL``).
_RAMPS = 1


@_inline
def wrap_angle(a: float) -> float:
    """``formation.kinematics.wrap_angle``: ``(a + pi) % 2 pi - pi``, ``+pi`` to ``-pi`` (numba's float ``%`` is
    Python's, which is numpy's ``remainder``: ``fmod``, then the divisor's sign)."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return w - 2.0 * math.pi if w >= math.pi else w


@_inline
def _turn(w0: float, delta: float, W: float, alpha: float):
    """``backup.turn_profile`` of one backup: its times ``T`` and rates ``V`` (5 each)."""
    sigma = 1.0 if delta >= 0.0 else -1.0
    D = abs(delta)
    a = sigma * w0
    if math.isinf(alpha):
        P = W if D > 0.0 else 0.0
        t_pl = D / (W if D > 0.0 else 1.0) if D > 0.0 else 0.0
        return (0.0, 0.0, 0.0, t_pl, t_pl), (a * sigma, a * sigma, P * sigma, P * sigma, 0.0 * sigma)
    a_ = alpha * BACKUP_SHY
    stop_area = a * abs(a) / (2.0 * a_)
    direct = a >= 0.0 and stop_area <= D
    w_s = a if direct else 0.0
    t_s = 0.0 if direct else abs(a) / a_
    rest = D if direct else D - stop_area
    s2 = 1.0 if rest >= 0.0 else -1.0
    R = abs(rest)
    P = minimum(W, math.sqrt(a_ * R + 0.5 * w_s * w_s))
    P = maximum(P, w_s)
    t_up = (P - w_s) / a_
    t_dn = P / a_
    ramps = (2.0 * P * P - w_s * w_s) / (2.0 * a_)
    t_pl = maximum(R - ramps, 0.0) / (P if P > 0.0 else 1.0) if P > 0.0 else 0.0
    T1 = 0.0 + t_s
    T2 = T1 + t_up
    T3 = T2 + t_pl
    return (0.0, T1, T2, T3, T3 + t_dn), (a * sigma, w_s * sigma, s2 * P * sigma, s2 * P * sigma, 0.0 * sigma)


@_inline
def _speed(v0: float, v_turn: float, v_match: float, t_turn: float, accel: float):
    """``backup.speed_profile`` of one backup: times ``T`` and speeds ``V`` (4 each)."""
    a_ = accel * BACKUP_SHY
    t_a = abs(v_turn - v0) / a_
    t_hold = maximum(t_a, t_turn)
    t_b = t_hold + abs(v_match - v_turn) / a_
    return (0.0, t_a, t_hold, t_b), (v0, v_turn, v_turn, v_match)


@_inline
def _integral(T, V, t: float) -> float:
    """``backup.antiderivative`` at ``t`` with every segment added (``backup_chain.EVERY_SEGMENT``)."""
    n = len(T)
    out = maximum(t - T[n - 1], 0.0) * V[n - 1]
    for s in range(n - 1):
        L = T[s + 1] - T[s]
        half_slope = 0.5 * (V[s + 1] - V[s]) / (L if L > 0.0 else 1.0) if L > 0.0 else 0.0
        tau = minimum(maximum(t - T[s], 0.0), L)
        out += tau * (V[s] + half_slope * tau)
    return out


@njit(cache=True, error_model="numpy")
def _rollout(c: int, pose: tuple[float, float, float], vel: tuple[float, float], fam: tuple[float, float, float],
             lim: tuple[float, float, float, float, float], bw) -> tuple[bool, float]:
    """Backup ``fam = (heading, v_match, v_turn)`` from ``pose`` at ``vel``, after the first step, into slot ``c``.

    ``backup.rollout`` over ``K - 1`` steps: positions into ``bw.cp[c, 1:]`` (the start, ``pose``, at 1),
    commands into ``bw.cu[c, 1:]``. ``lim`` is ``(W, v_max, accel, alpha, dt)``. Returns ``Rollout.valid``
    and ``Rollout.vb``.
    """
    W, vmax, accel, alpha, dt = lim
    heading, v_match, v_turn = fam
    cp, cu = bw.cp, bw.cu
    K = cu.shape[1]
    n = K - 1
    px, py, pth = pose
    w0 = clip(vel[1], -W, W) * 1.0
    Tw, Vw = _turn(w0, wrap_angle(heading - pth), W, alpha)
    Tv, Vv = _speed(vel[0] * 1.0, v_turn, v_match, Tw[4], accel)
    cp[c, 1, 0] = px
    cp[c, 1, 1] = py
    th0 = _integral(Tw, Vw, 0.0)
    s0 = _integral(Tv, Vv, 0.0)
    ax = 0.0
    ay = 0.0
    for k in range(n):
        th1 = _integral(Tw, Vw, dt * (k + 1))
        s1 = _integral(Tv, Vv, dt * (k + 1))
        om = (th1 - th0) / dt
        v = (s1 - s0) / dt
        half = 0.5 * om * dt
        f = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
        ds = v * dt * f
        mid = pth + th0 + half
        if k == 0:
            ax = ds * math.cos(mid)
            ay = ds * math.sin(mid)
        else:
            ax += ds * math.cos(mid)
            ay += ds * math.sin(mid)
        cp[c, k + 2, 0] = ax + px
        cp[c, k + 2, 1] = ay + py
        cu[c, k + 1, 0] = v
        cu[c, k + 1, 1] = om
        th0, s0 = th1, s1
    end = maximum(Tw[4], Tv[3])
    valid = end <= (n - 1) * dt + 1e-12 and abs(v_match) <= vmax
    vb = abs(Vv[0])
    for k in range(1, 4):
        vb = maximum(vb, abs(Vv[k]))
    return valid, vb


@_inline
def _family(bp, c: int, theta_ref: float, v_ref: float, vmax: float) -> tuple[float, float, float]:
    """Backup ``c`` of ``backup.family``: ``(heading, v_match, v_turn)``."""
    m = bp.offsets.shape[0]
    if c < m:
        h, vm = theta_ref, 1.0 * v_ref
    else:
        h, vm = theta_ref + math.pi, -1.0 * v_ref
    return h, vm, clip(vm + bp.offsets[c % m] * v_ref, -vmax, vmax)


@_inline
def _first_step(x, vel_prev, i: int, u1: tuple[float, float], sc, dt: float):
    """``backup_chain._first_step``: the pose after one step of ``u1``, the velocity held, the clipped command."""
    vc = clip(u1[0], -sc.v_max, sc.v_max)
    wc = clip(u1[1], -sc.omega_max, sc.omega_max)
    v, w = vc, wc
    if sc.model == _RAMPS:
        dv, dw = sc.accel * dt, sc.alpha * dt
        v = vel_prev[i, 0] + clip(vc - vel_prev[i, 0], -dv, dv)
        w = vel_prev[i, 1] + clip(wc - vel_prev[i, 1], -dw, dw)
    return arc_step(x[i, 0], x[i, 1], x[i, 2], v, w, dt), (v, w), (vc, wc)


@njit(cache=True, error_model="numpy")
def _evaluate(i: int, x, vel_prev, u1: tuple[float, float], choice: int, ctx, sc, bp, bw) -> tuple[bool, int]:
    """``backup_chain._evaluate``: "one step of ``u1``, then a backup" for follower ``i``, checked against the
    other robots' plans; ``choice`` the backup (``-1``: the whole family). Returns whether a plan is accepted and
    its slot in ``bw.cp``, ``bw.cu``, ``bw.cb`` (its commands' first row the clipped ``u1``; ``bw.cl[slot]`` its
    clearance to each other robot). ``ctx`` is ``(theta_ref, v_ref, W, dt)``.
    """
    theta_ref, v_ref, W, dt = ctx
    P, VB, oi, req = bw.P, bw.VB, bw.oi, bw.req
    m = x.shape[0] - 1
    pose1, vel1, _ = _first_step(x, vel_prev, i, u1, sc, dt)
    sp1 = abs(vel1[0])
    for k in range(m):
        j = oi[k]
        h0 = math.hypot(x[i, 0] - P[j, 0, 0], x[i, 1] - P[j, 0, 1])
        h1 = math.hypot(pose1[0] - P[j, 1, 0], pose1[1] - P[j, 1, 1])
        first = 0.5 * (h0 + h1 - (sp1 + VB[j]) * dt)
        if not first >= req[k]:
            return False, 0
    cp, cu, cb, cl = bw.cp, bw.cu, bw.cb, bw.cl
    K = cu.shape[1]
    lim = (W, sc.v_max, sc.accel, sc.alpha, dt)
    count = 2 * bp.offsets.shape[0] if choice < 0 else 1
    best, best_m = 0, -math.inf
    for slot in range(count):
        c = slot if choice < 0 else choice
        fam = _family(bp, c, theta_ref, v_ref, sc.v_max)
        cp[slot, 0, 0] = x[i, 0]
        cp[slot, 0, 1] = x[i, 1]
        cu[slot, 0, 0] = vel1[0]
        cu[slot, 0, 1] = vel1[1]
        valid, vb = _rollout(slot, pose1, vel1, fam, lim, bw)
        vb = maximum(vb, sp1)
        cb[slot] = vb
        margin = math.inf
        for k in range(m):
            j = oi[k]
            near = math.inf
            d0 = math.hypot(cp[slot, 0, 0] - P[j, 0, 0], cp[slot, 0, 1] - P[j, 0, 1])
            for n in range(1, K + 1):
                d1 = math.hypot(cp[slot, n, 0] - P[j, n, 0], cp[slot, n, 1] - P[j, n, 1])
                near = minimum(near, d0 + d1) if n > 1 else d0 + d1
                d0 = d1
            lb = 0.5 * (near - (vb + VB[j]) * dt)
            cl[slot, k] = lb
            margin = minimum(margin, lb - req[k]) if k > 0 else lb - req[k]
        if not valid:
            margin = -math.inf
        if best_m != best_m:
            continue
        if margin != margin or slot == 0 or margin > best_m:
            best, best_m = slot, margin
    return best_m >= 0.0, best


@_inline
def _slide(i: int, x, vel_prev, u0: tuple[float, float], sc, bp, bw, dt: float) -> tuple[float, float]:
    """``backup_chain.slide_candidate`` against the other robots' next plan positions, with its required
    distances ``need`` (``backup_inputs``' ``SLIDE`` pass)."""
    P, VB, oi, req, g_rho = bw.P, bw.VB, bw.oi, bw.req, bw.rho
    m = x.shape[0] - 1
    qx, qy = x[i, 0], x[i, 1]
    ex, ey = math.cos(x[i, 2]), math.sin(x[i, 2])
    lo, hi = -math.inf, math.inf
    for k in range(m):
        j = oi[k]
        rho = g_rho[k]
        need = 2.0 * (req[k] + bp.tol) + (sc.v_max + VB[j]) * dt - rho
        need = maximum(need, rho + bp.push * dt * (req[k] + bp.buffer - rho))
        dx = qx - P[j, 1, 0]
        dy = qy - P[j, 1, 1]
        r = math.hypot(dx, dy)
        rr = maximum(r, 1e-12)
        a = (dx / rr * ex + dy / rr * ey) * dt
        rhs = need - r
        lo_k = rhs / a if a > 1e-12 else -math.inf
        hi_k = rhs / a if a < -1e-12 else math.inf
        lo = lo_k if k == 0 else maximum(lo, lo_k)
        hi = hi_k if k == 0 else minimum(hi, hi_k)
    v = clip(u0[0], lo, maximum(lo, hi))
    v = clip(v, -sc.v_max, sc.v_max)
    if sc.model == _RAMPS and math.isfinite(sc.accel):
        step = sc.accel * dt * (1.0 - 1e-9)
        v = clip(v, vel_prev[i, 0] - step, vel_prev[i, 0] + step)
    return v, u0[1]


@_inline
def _accept(i: int, slot: int, choice: int, bp, bw, bk: float, s: float) -> None:
    """The accepted plan in slot ``slot`` becomes follower ``i``'s; its barriers raised as far as it allows."""
    P, U, S, oi, req = bw.P, bw.U, bw.S, bw.oi, bw.req
    K = U.shape[1]
    for n in range(K + 1):
        P[i, n, 0] = bw.cp[slot, n, 0]
        P[i, n, 1] = bw.cp[slot, n, 1]
    for n in range(K):
        U[i, n, 0] = bw.cu[slot, n, 0]
        U[i, n, 1] = bw.cu[slot, n, 1]
    bw.VB[i] = bw.cb[slot]
    bw.BK[i] = slot if choice < 0 else choice
    bw.VM[i] = bk
    for k in range(oi.shape[0] - 1):  # the N - 1 others
        j = oi[k]
        raised = maximum(req[k], minimum(s, bw.cl[slot, k] - bp.tol))
        S[i, j] = raised
        S[j, i] = raised


@_inline
def _others(i: int, x, rho, bw) -> None:
    """The robots other than ``i`` in order (``bw.oi``), their barriers to ``i`` (``bw.req``) and distances."""
    k = 0
    for j in range(x.shape[0]):
        if j != i:
            bw.oi[k] = j
            bw.req[k] = bw.S[i, j]
            r = rho[i, j]
            bw.rho[k] = r if r != math.inf else distance(x, i, j)
            k += 1


@njit(cache=True, error_model="numpy")
def _follower(i: int, x, rho, vel_prev, u, sc, bp, bw, fw, ctx) -> int:
    """``backup_inputs`` of follower ``i``: its stage; its command into ``u[i]``, its plan into ``bw`` if accepted.

    ``ctx`` is ``(theta_ref, v_ref, W, dt)``; ``fw`` the one-step filter's scratch (its ``C``, ``CR``, ``b``, ``A``,
    ``q`` for the smooth candidate and the fallback's discs).
    """
    theta_ref, v_ref, _, dt = ctx
    ints = bw.ints
    parked = ints[PARKED, i]
    _others(i, x, rho, bw)
    if not (parked < bp.retry_after or parked % int(bp.retry_every) == 0):
        u[i, 0], u[i, 1] = bw.U[i, 0, 0], bw.U[i, 0, 1]
        return BACKUP_BACKUP
    m = x.shape[0] - 1
    for k in range(m):
        j = bw.oi[k]
        fw.C[k, 0] = bw.P[j, 1, 0]
        fw.C[k, 1] = bw.P[j, 1, 1]
        fw.CR[k] = bw.req[k]
    u0 = (u[i, 0], u[i, 1])
    e_nom = _first_step(x, vel_prev, i, u0, sc, dt)[0]
    s = bp.barrier
    for p in range(6):
        st = BACKUP_NOMINAL if p < 2 else (BACKUP_SLIDE if p < 4 else (BACKUP_SMOOTH if p == 4 else BACKUP_FALLBACK))
        if (st == BACKUP_SMOOTH and not bp.smooth) or (st == BACKUP_FALLBACK and not bp.fallback):
            continue
        current = p == 0 or p == 2
        if st == BACKUP_NOMINAL:
            u1 = u0
        elif st == BACKUP_SLIDE:
            u1 = _slide(i, x, vel_prev, u0, sc, bp, bw, dt)
        elif st == BACKUP_SMOOTH:
            v, om, _ = smooth_candidate((x[i, 0], x[i, 1], x[i, 2]), u0, m, dt, (bp.L, math.inf, math.inf), fw)
            u1 = (v, om)
        else:
            for k in range(m):  # the discs' radii (smooth_candidate uses fw.b as scratch)
                fw.b[k] = bw.req[k] + bp.tol
            tx, ty = nearest_outside(e_nom[0], e_nom[1], fw.C, fw.b, m, x[i, 0], x[i, 1], fw.q)
            u1 = arc_to_point(x[i, 0], x[i, 1], x[i, 2], tx, ty, dt)
        choice = bw.BK[i] if current else -1
        for k in range(m):
            bw.req[k] = bw.S[i, bw.oi[k]] + bp.tol
        ok, slot = _evaluate(i, x, vel_prev, u1, choice, ctx, sc, bp, bw)
        for k in range(m):
            bw.req[k] = bw.S[i, bw.oi[k]]
        if ok:
            c = slot if choice < 0 else choice
            vm = _family(bp, c, theta_ref, v_ref, sc.v_max)[1]
            _accept(i, slot, choice, bp, bw, vm, s)
            if st == BACKUP_NOMINAL:
                u[i, 0], u[i, 1] = u1
            else:
                u[i, 0] = clip(u1[0], -sc.v_max, sc.v_max)
                u[i, 1] = clip(u1[1], -sc.omega_max, sc.omega_max)
            return st
    u[i, 0], u[i, 1] = bw.U[i, 0, 0], bw.U[i, 0, 1]
    return BACKUP_BACKUP


@_inline
def _escape_rule(g, u, bp, bw, dt: float) -> None:
    """``BackupFilter.step`` before the chain: progress, the escape rule's start, VR tracking for escaping followers.

    ``bw.err`` gets each robot's distance to its place, ``bw.flags`` (better, start) per robot.
    """
    x, vrr, u_vr = g.x, g.vrr, g.u_vr
    ints, best, err, fl = bw.ints, bw.best, bw.err, bw.flags
    after = bp.escape_after / dt - 1e-9
    n_for = 2**62 if math.isinf(bp.escape_for) else math.ceil(bp.escape_for / dt - 1e-9)
    for i in range(x.shape[0]):
        e = math.hypot(x[i, 0] - vrr[i, 0], x[i, 1] - vrr[i, 1])
        err[i] = e
        better = e < best[i] - 0.1
        if better:
            best[i] = e
            ints[SINCE, i] = 0
        else:
            ints[SINCE, i] += 1
        stuck = ints[SINCE, i] >= after and ints[STALLED, i] > 0 and e > 0.5
        start = (ints[STALLED, i] >= after or stuck) and ints[ESCAPE, i] == 0
        if start:
            ints[ESCAPE, i] = n_for
        fl[0, i] = better
        fl[1, i] = start
        if i > 0 and ints[ESCAPE, i] > 0:
            u[i, 0] = u_vr[i, 0]
            u[i, 1] = u_vr[i, 1]


@_inline
def _counters(bw, active) -> None:
    """``BackupFilter.step`` after the chain: the counters of the new state (``stage`` in ``ints[STAGE]``)."""
    ints, best, err, fl = bw.ints, bw.best, bw.err, bw.flags
    for i in range(ints.shape[1]):
        stage = ints[STAGE, i]
        act = stage != BACKUP_NOMINAL
        active[i] = act
        better, start = fl[0, i], fl[1, i]
        escaping = i > 0 and ints[ESCAPE, i] > 0
        if act:
            ints[STALLED, i] += 1
        elif better or start:
            ints[STALLED, i] = 0
        if escaping:
            ints[STALLED, i] = 0
        ints[ESCAPE, i] = max(ints[ESCAPE, i] - 1, 0)
        if start:
            best[i] = err[i]
        if start or escaping:
            ints[SINCE, i] = 0
        ints[PARKED, i] = ints[PARKED, i] + 1 if stage == BACKUP_BACKUP else 0


@_inline
def _shift(x, e, sc, bw, dt: float) -> None:
    """The committed plans as of the next step: one step on, each ending matched (``backup_inputs``' end)."""
    P, U = bw.P, bw.U
    K = U.shape[1]
    vx, vy = sc.u_ref[0] * e[0, 0], sc.u_ref[0] * e[0, 1]
    for i in range(x.shape[0]):
        lx = P[i, K, 0] + vx * dt
        ly = P[i, K, 1] + vy * dt
        for n in range(K):
            P[i, n, 0] = P[i, n + 1, 0]
            P[i, n, 1] = P[i, n + 1, 1]
        P[i, K, 0] = lx
        P[i, K, 1] = ly
        for n in range(K - 1):
            U[i, n, 0] = U[i, n + 1, 0]
            U[i, n, 1] = U[i, n + 1, 1]
        U[i, K - 1, 0] = bw.VM[i]
        U[i, K - 1, 1] = 0.0


@njit(cache=True, error_model="numpy")
def backup_step(g, u, vel_prev, sc, dt: float, bp, bw, fw, active) -> None:
    """``BackupFilter.step`` of one scenario: filter the inner supervisor's commands ``u`` (N, 2) in place.

    ``g`` the step's geometry (``x``, ``e``, ``rho``: ``inf`` where not stored, ``vrr``, ``u_vr``), ``vel_prev``
    (N, 2) the velocities held over the last step (``Geometry.u_prev``), ``sc`` the scenario's plant values;
    ``bw`` (:class:`~formation.engine._frames.BackupWork`) the committed plans and counters, updated; ``fw`` the
    one-step filter's scratch; ``active[i]``: follower ``i``'s command was changed (any stage but nominal).
    A call, not inlined into the time loop (it would add about 100 s to the engine's cold compile).
    """
    x, e = g.x, g.e
    P, K = bw.P, bw.U.shape[1]
    _escape_rule(g, u, bp, bw, dt)
    vx, vy = sc.u_ref[0] * e[0, 0], sc.u_ref[0] * e[0, 1]
    for n in range(K + 1):  # the reference: p_ref(k + n) = p_ref(k) + n dt v_ref e(theta_r)
        P[0, n, 0] = x[0, 0] + (dt * n) * vx
        P[0, n, 1] = x[0, 1] + (dt * n) * vy
    ctx = (x[0, 2], sc.u_ref[0], minimum(sc.omega_max, 0.5 * math.pi / dt), dt)
    bw.ints[STAGE, 0] = BACKUP_NOMINAL
    for i in range(1, x.shape[0]):
        bw.ints[STAGE, i] = _follower(i, x, g.rho, vel_prev, u, sc, bp, bw, fw, ctx)
    _counters(bw, active)
    _shift(x, e, sc, bw, dt)
