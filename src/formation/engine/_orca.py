"""The ``orca`` supervisor of one scenario at one step (:class:`formation.comparators.orca.ORCA`).

:func:`orca_step` mirrors ``ORCA.step`` robot by robot: VR tracking's inputs
clipped to the actuator limits, the points ahead and their preferred and
current velocities (:mod:`formation.comparators.projection`), the speed
circles, one ORCA problem per follower (:func:`solve_follower`:
``orca_velocities`` with ``orca_lines``, ``_lp2`` and ``_lp3`` of
:mod:`formation.comparators.orca`), the right-hand deadlock rule
(:func:`formation.comparators.variants.break_deadlocks`) and back to
``(v, omega)`` (``si_to_uni``). The batched numpy code evaluates every
branch and selects with ``np.where``; here only the selected branch is
computed, with the same operations in the same order. Its neighbour order
(``np.argsort(kind="stable")`` of the squared distances, the invalid ones
last) is an insertion sort that keeps equal keys in index order, and its
masked ``np.min``/``np.max`` are NaN-propagating running minima and maxima.
The helpers (:func:`orca_line`, :func:`lp1`, ...) are ``inline="always"``; the stages (:func:`orca_step`,
:func:`solve_follower`, :func:`lp2`, :func:`lp3`) are compiled calls, so the
time loop of :mod:`formation.engine._loop` compiles no larger than it must
(their arrays are the loop's unmanaged views: no reference-count atomics).

``op`` is one scenario's :class:`~formation.comparators.orca.ORCAParams`
pack (:data:`formation.engine.layout.ORCAPack`, its ``radius`` the agent
radius ``D + d + L`` of the scenario).
"""

from __future__ import annotations

import math

from numba import njit

from formation.contract import RVO_EPSILON
from formation.engine._filter import maximum
from formation.engine._scalar import clip, minimum
from formation.engine._supervisors import keep_state

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Rows of the scratch arrays: ``of`` (9, N, 2), ``o1`` (2, N), ``oi`` (4, N) int64.
POS, VEL, PREF, OPT, W, PT, DR, PP, PD = range(9)
MAX_SPEED, KEY = range(2)
ORDER, VALID, PVALID, STUCK = range(4)
#: ``np.nan_to_num``'s replacement of an infinity.
_BIG = 1.7976931348623157e308


@_inline
def _safe(x: float) -> float:
    """``orca._safe``: ``x``, or 1 where ``x == 0``."""
    return x if x != 0.0 else 1.0


@_inline
def nan_to_num(t: float) -> float:
    """``np.nan_to_num`` of one float."""
    if t != t:
        return 0.0
    if t == math.inf:
        return _BIG
    if t == -math.inf:
        return -_BIG
    return t


@_inline
def orca_line(rpx: float, rpy: float, rvx: float, rvy: float, vx: float, vy: float, R: float, inv_tau: float,
              inv_dt: float, resp: float) -> tuple[float, float, float, float]:
    """``orca_lines`` of one agent and neighbour: ``(point, direction)``, the branch ``np.where`` selects."""
    distSq = rpx * rpx + rpy * rpy
    RSq = R * R
    if distSq <= RSq:  # collision: project on the cut-off circle of time dt
        w2x = rvx - inv_dt * rpx
        w2y = rvy - inv_dt * rpy
        w2Len = math.hypot(w2x, w2y)
        n = _safe(w2Len)
        ux = w2x / n
        uy = w2y / n
        c = R * inv_dt - w2Len
        return vx + resp * (c * ux), vy + resp * (c * uy), uy, -ux
    wx = rvx - inv_tau * rpx
    wy = rvy - inv_tau * rpy
    wLenSq = wx * wx + wy * wy
    dotp = wx * rpx + wy * rpy
    if (dotp < 0.0) and (dotp * dotp > RSq * wLenSq):  # the cut-off circle
        wLen = math.sqrt(wLenSq)
        n = _safe(wLen)
        ux = wx / n
        uy = wy / n
        c = R * inv_tau - wLen
        return vx + resp * (c * ux), vy + resp * (c * uy), uy, -ux
    leg = math.sqrt(maximum(distSq - RSq, 0.0))  # a leg of the cone
    dsq = _safe(distSq)
    if rpx * wy - rpy * wx > 0.0:
        dx = (rpx * leg - rpy * R) / dsq
        dy = (rpx * R + rpy * leg) / dsq
    else:
        dx = -(rpx * leg + rpy * R) / dsq
        dy = -(-rpx * R + rpy * leg) / dsq
    d = rvx * dx + rvy * dy
    return vx + resp * (d * dx - rvx), vy + resp * (d * dy - rvy), dx, dy


@_inline
def lp1(pt, dr, valid, i: int, radius: float, optx: float, opty: float,
        direction_opt: bool) -> tuple[bool, float, float]:
    """``orca._lp1`` (RVO2's ``linearProgram1``) on line ``i``: (ok, result)."""
    pix, piy, dix, diy = pt[i, 0], pt[i, 1], dr[i, 0], dr[i, 1]
    dotp = pix * dix + piy * diy
    disc = dotp * dotp + radius * radius - (pix * pix + piy * piy)
    ok = disc >= 0.0
    sq = math.sqrt(maximum(disc, 0.0))
    tL = -dotp - sq
    tR = -dotp + sq
    if i > 0:
        mR = math.inf
        mL = -math.inf
        for j in range(i):
            if valid[j] == 0:
                continue
            djx, djy = dr[j, 0], dr[j, 1]
            den = dix * djy - diy * djx
            num = djx * (piy - pt[j, 1]) - djy * (pix - pt[j, 0])
            par = abs(den) <= RVO_EPSILON
            if par:
                if num < 0.0:
                    ok = False
            elif den >= 0.0:
                mR = minimum(mR, num / den)
            elif den < 0.0:
                mL = maximum(mL, num / den)
        tR = minimum(tR, mR)
        tL = maximum(tL, mL)
        ok = ok and not (tL > tR)
    if direction_opt:
        t = tR if optx * dix + opty * diy > 0.0 else tL
    else:
        t = dix * (optx - pix) + diy * (opty - piy)
        t = tL if t < tL else (tR if t > tR else t)
    t = nan_to_num(t)
    return ok, pix + t * dix, piy + t * diy


@njit(cache=True, error_model="numpy")
def lp2(pt, dr, valid, K: int, radius: float, optx: float, opty: float,
        direction_opt: bool) -> tuple[float, float, int]:
    """``orca._lp2`` (``linearProgram2``) on lines ``0..K-1``: result and the first failing line (-1: none)."""
    if direction_opt:
        rx = optx * radius
        ry = opty * radius
    elif optx * optx + opty * opty > radius * radius:
        n = _safe(math.hypot(optx, opty))
        rx = (optx / n) * radius
        ry = (opty / n) * radius
    else:
        rx, ry = optx, opty
    for i in range(K):
        if valid[i] != 0 and dr[i, 0] * (pt[i, 1] - ry) - dr[i, 1] * (pt[i, 0] - rx) > 0.0:
            ok, nx, ny = lp1(pt, dr, valid, i, radius, optx, opty, direction_opt)
            if not ok:
                return rx, ry, i
            rx, ry = nx, ny
    return rx, ry, -1


@njit(cache=True, error_model="numpy")
def lp3(pt, dr, valid, K: int, begin: int, radius: float, start, pp, pd, pv) -> tuple[float, float]:
    """``orca._lp3`` (``linearProgram3``, no obstacles) from line ``begin`` and result ``start = (x, y)``;
    ``pp``, ``pd``, ``pv`` scratch."""
    rx, ry = start
    distance = 0.0
    for i in range(begin, K):
        pix, piy, dix, diy = pt[i, 0], pt[i, 1], dr[i, 0], dr[i, 1]
        if valid[i] == 0 or not (dix * (piy - ry) - diy * (pix - rx) > distance):
            continue
        for j in range(i):
            pjx, pjy, djx, djy = pt[j, 0], pt[j, 1], dr[j, 0], dr[j, 1]
            detm = dix * djy - diy * djx
            par = abs(detm) <= RVO_EPSILON
            same = par and (dix * djx + diy * djy > 0.0)
            if par:
                pp[j, 0] = 0.5 * (pix + pjx)
                pp[j, 1] = 0.5 * (piy + pjy)
            else:
                coef = (djx * (piy - pjy) - djy * (pix - pjx)) / detm
                pp[j, 0] = pix + coef * dix
                pp[j, 1] = piy + coef * diy
            ddx = djx - dix
            ddy = djy - diy
            n = _safe(math.hypot(ddx, ddy))
            pd[j, 0] = ddx / n
            pd[j, 1] = ddy / n
            pv[j] = 1 if (valid[j] != 0 and not same) else 0
        nx, ny, fail = lp2(pp, pd, pv, i, radius, -diy, dix, True)
        if fail < 0:
            rx, ry = nx, ny
        distance = dix * (piy - ry) - diy * (pix - rx)
    return rx, ry


@njit(cache=True, error_model="numpy")
def solve_follower(i: int, pos, vel, opt, radius: float, op, rates, of, o1, oi) -> tuple[float, float]:
    """``orca_velocities`` of follower ``i``: its new velocity for preferred velocity ``opt = (x, y)``.

    ``pos``, ``vel`` (N, 2): every agent's point ahead and current velocity;
    ``radius`` its speed circle; ``rates`` is ``(inv_tau, inv_dt)``. The rest
    is scratch (:class:`~formation.engine._frames.OrcaWork`'s ``of``, ``o1``,
    ``oi``): ``pt``, ``dr``, ``pp``, ``pd`` (N, 2), ``key`` (N,), ``order``,
    ``valid``, ``pv`` (N,) int64.
    """
    optx, opty = opt
    inv_tau, inv_dt = rates
    pt, dr, pp, pd = of[PT], of[DR], of[PP], of[PD]
    key = o1[KEY]
    order, valid, pv = oi[ORDER], oi[VALID], oi[PVALID]
    N = pos.shape[0]
    K = N - 1
    nd = op.neighbor_dist
    nd2 = nd * nd
    priority = op.ordered
    c = 0
    for j in range(N):  # every other agent in index order, then a stable sort by squared distance
        if j == i:
            continue
        rpx = pos[j, 0] - pos[i, 0]
        rpy = pos[j, 1] - pos[i, 1]
        dsq = rpx * rpx + rpy * rpy
        ok = dsq < nd2 and (j < i or not priority)
        k = dsq if ok else math.inf
        a = c
        while a > 0 and key[a - 1] > k:
            key[a] = key[a - 1]
            order[a] = order[a - 1]
            valid[a] = valid[a - 1]
            a -= 1
        key[a] = k
        order[a] = j
        valid[a] = 1 if ok else 0
        c += 1
    mn = int(op.max_neighbors)
    if 0 <= mn < K:
        for a in range(mn, K):
            valid[a] = 0
    R = 2.0 * op.radius
    resp_f = 1.0 if priority else 0.5
    for a in range(K):
        j = order[a]
        pt[a, 0], pt[a, 1], dr[a, 0], dr[a, 1] = orca_line(
            pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1],
            vel[i, 0], vel[i, 1], R, inv_tau, inv_dt, op.ref_responsibility if j == 0 else resp_f,
        )
    rx, ry, fail = lp2(pt, dr, valid, K, radius, optx, opty, False)
    if fail >= 0:
        rx, ry = lp3(pt, dr, valid, K, fail, radius, (rx, ry), pp, pd, pv)
    return rx, ry


@_inline
def _solve_all(pos, vel, opt, ms, op, inv_tau: float, inv_dt: float, of, o1, oi) -> None:
    """Every follower's ORCA velocity for preferred velocities ``opt`` (N, 2), into ``of[W]``."""
    w = of[W]
    for i in range(1, pos.shape[0]):
        w[i, 0], w[i, 1] = solve_follower(i, pos, vel, (opt[i, 0], opt[i, 1]), ms[i], op, (inv_tau, inv_dt), of, o1,
                                          oi)


@njit(cache=True, error_model="numpy")
def orca_step(g, vel_prev, s, ns, sc, op, ow, u) -> None:
    """``ORCA.step`` of one scenario: the state unchanged, the commands into ``u`` (N, 2).

    ``g`` the step's geometry (poses, headings, VR tracking's inputs), ``vel_prev``
    last step's ``(v, omega)`` (``Geometry.u_prev``), ``sc`` the scenario's plant
    values, ``op`` its :class:`~formation.comparators.orca.ORCAParams` pack
    (:data:`formation.engine.layout.ORCAPack`); ``ow`` the scratch ``of`` (9, N, 2),
    ``o1`` (2, N) and ``oi`` (4, N) int64 (their rows: :data:`POS` ...,
    :data:`MAX_SPEED` ..., :data:`ORDER` ...).
    """
    x, e, u_vr = g.x, g.e, g.u_vr
    vmax, wmax, dt = sc.v_max, sc.omega_max, sc.dt
    of, o1, oi = ow
    N = x.shape[0]
    keep_state(s, ns, u_vr, u)
    L = op.L
    pos, vel, pref, w, ms = of[POS], of[VEL], of[PREF], of[W], o1[MAX_SPEED]
    finite = math.isfinite(vmax)
    for i in range(N):  # point_ahead, uni_to_si of the clipped VR inputs and of u_prev, the speed circles
        c, s = e[i, 0], e[i, 1]
        pos[i, 0] = x[i, 0] + L * c
        pos[i, 1] = x[i, 1] + L * s
        if i == 0:
            v, om = u_vr[0, 0], u_vr[0, 1]
        else:
            v, om = clip(u_vr[i, 0], -vmax, vmax), clip(u_vr[i, 1], -wmax, wmax)
        Lw = L * om
        pref[i, 0] = v * c + Lw * -s
        pref[i, 1] = v * s + Lw * c
        speed = math.hypot(pref[i, 0], pref[i, 1])
        if i == 0:
            vel[0, 0], vel[0, 1] = pref[0, 0], pref[0, 1]
            ms[0] = maximum(speed, 1e-9)
        else:
            Lw = L * vel_prev[i, 1]
            vel[i, 0] = vel_prev[i, 0] * c + Lw * -s
            vel[i, 1] = vel_prev[i, 0] * s + Lw * c
            ms[i] = vmax if finite else maximum(op.max_speed, speed)
    inv_tau = 1.0 / op.time_horizon
    inv_dt = 1.0 / dt
    _solve_all(pos, vel, pref, ms, op, inv_tau, inv_dt, of, o1, oi)
    if op.right_hand:  # break_deadlocks: stuck, push_right, the scenario solved again
        stuck = oi[STUCK]
        wrx, wry = pref[0, 0], pref[0, 1]
        ratio, far, push = op.deadlock_ratio, op.deadlock_far, op.deadlock_push
        any_stuck = False
        for i in range(1, N):
            nominal = math.hypot(pref[i, 0] - wrx, pref[i, 1] - wry)
            st = (math.hypot(w[i, 0] - wrx, w[i, 1] - wry) < ratio * nominal) and (nominal > far)
            stuck[i] = 1 if st else 0
            any_stuck = any_stuck or st
        if any_stuck:
            opt = of[OPT]
            opt[0, 0], opt[0, 1] = pref[0, 0], pref[0, 1]
            for i in range(1, N):
                if stuck[i] != 0:
                    rx = pref[i, 0] - wrx
                    ry = pref[i, 1] - wry
                    n = math.hypot(rx, ry)
                    n = n if n > 0.0 else 1.0
                    opt[i, 0] = pref[i, 0] + push * (ry / n)
                    opt[i, 1] = pref[i, 1] + push * (-rx / n)
                else:
                    opt[i, 0], opt[i, 1] = pref[i, 0], pref[i, 1]
            _solve_all(pos, vel, opt, ms, op, inv_tau, inv_dt, of, o1, oi)
    for i in range(1, N):  # si_to_uni
        c, s = e[i, 0], e[i, 1]
        u[i, 0] = c * w[i, 0] + s * w[i, 1]
        u[i, 1] = (c * w[i, 1] - s * w[i, 0]) / L
