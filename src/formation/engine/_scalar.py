"""Scalar kernels shared by the supervisors: one robot, floats in, floats out.

Each function mirrors a vectorised one of the numpy engine with the same
operations in the same order (numpy's ``np.sum`` over a pair is ``a0 + a1``,
``x ** 2`` is ``x * x``, ``np.clip`` is ``minimum(maximum(x, lo), hi)``), so the two
engines agree to the last bit. The mirrored function is named in each
docstring. All are ``inline="always"``: the loops of
:mod:`formation.engine._loop` and :mod:`formation.engine._supervisors` inline them.
"""

from __future__ import annotations

import math

from numba import njit

from formation.contract import PX_LEADER, VRR_LEADER

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Relative and absolute slack of :func:`beyond` and of the lazy tally (:mod:`formation.engine._pairs`): far
#: above the rounding of a squared distance (3 ulp) and of libm's ``hypot`` (under 1 ulp; 1e-12 is about 4500
#: ulp); the absolute term keeps both off subnormals.
SLACK, TINY2 = 1e-12, 1e-290


@_inline
def side_of_line(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    """``formation.kinematics.side_of_line``: ``cross(b - a, p - a)``."""
    abx = bx - ax
    aby = by - ay
    apx = px - ax
    apy = py - ay
    return abx * apy - aby * apx


@_inline
def beyond(d2: float, r: float) -> bool:
    """Whether ``math.hypot(dx, dy) > |r|`` for sure, from ``d2 = dx * dx + dy * dy`` alone (no ``hypot``).

    ``False`` means "not sure": the caller then computes ``hypot``. A
    comparison ``hypot(dx, dy) < r`` (or ``<= r``) is false when this is
    true, so a test that skips ``hypot`` on it gives the same result to the
    last bit. NaN gives ``False``; an infinite ``r`` gives ``False``.
    """
    return d2 > r * r * (1.0 + SLACK) + TINY2


@_inline
def minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats (a NaN wins; of two equal ones, ``b``: ``np.minimum(-0.0, 0.0)`` is ``0.0``)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a < b else b


@_inline
def maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (a NaN wins; of two equal ones, ``b``: ``np.maximum(0.0, -0.0)`` is ``-0.0``)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a > b else b


@_inline
def out_of_reach(lb: float, best_c: float) -> bool:
    """Whether a candidate at least ``lb`` (a bound with its own margin) from the target costs more than ``best_c``.

    The computed cost ``dx * dx + dy * dy`` of a point at least ``lb`` away
    is at least ``lb^2 (1 - 5 ulp)``; ``1e-9`` covers that and the rounding
    of ``lb^2`` here.
    """
    return lb > 0.0 and lb * lb * (1.0 - 1e-9) > best_c


@_inline
def sinc(a: float) -> float:
    """``formation.kinematics._sinc``."""
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


@_inline
def arc_step(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """``formation.kinematics.step`` of one unicycle: the exact arc under ``(v, w)`` held over ``dt``."""
    half = 0.5 * w * dt
    ds = v * dt * sinc(half)
    mid = th + half
    return x + ds * math.cos(mid), y + ds * math.sin(mid), th + 2.0 * half


@_inline
def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float (``lo <= hi``), as numpy's loop: ``m = x if isnan(x) or x > lo else lo``, then
    ``m if isnan(m) or m < hi else hi`` (a NaN stays; of equal values, the bound: ``clip(-0.0, 0.0, 1.0)`` is
    ``0.0``)."""
    m = x if (x != x or x > lo) else lo
    return m if (m != m or m < hi) else hi


@_inline
def unit_or_x(dx: float, dy: float) -> tuple[float, float]:
    """``formation.supervisor.proposed._unit``: ``d / |d|``, ``(1, 0)`` for a tiny ``d``."""
    n = math.hypot(dx, dy)
    if n > 1e-12:
        return dx / n, dy / n
    return 1.0, 0.0


@_inline
def rear_point(pix: float, piy: float, pjx: float, pjy: float, radius: float, side: float) -> tuple[float, float]:
    """``formation.supervisor.proposed.rear_point``: P_x of case 3."""
    ux, uy = unit_or_x(pix - pjx, piy - pjy)
    rs = radius * side
    return pjx + rs * -uy, pjy + rs * ux


@_inline
def feasible_length(s: float, l1: float, l2: float, margin: float) -> float:
    """``formation.supervisor.switching.feasible_lengths`` of one follower."""
    lo = abs(s - l1) + margin
    hi = max(s + l1 - margin, lo)
    if s > margin:
        return clip(l2, lo, hi)
    return l2


@_inline
def opening_speed(
    pix: float, piy: float, pox: float, poy: float, v_i: float, e0: float, e1: float, vox: float, voy: float
) -> float:
    """``Geometry.opening_speed``: ``d rho / dt`` of robot i at speed ``v_i`` and the other robot."""
    dx = pix - pox
    dy = piy - poy
    n = max(math.hypot(dx, dy), 1e-12)
    nx = dx / n
    ny = dy / n
    vix = v_i * e0
    viy = v_i * e1
    return nx * (vix - vox) + ny * (viy - voy)


@_inline
def leader(
    code: int, i: int, x, vel, vrr, vrr_vel, pxx: float, pxy: float, pvx: float, pvy: float
) -> tuple[float, float, float, float]:
    """``formation.supervisor.switching.leader_points`` of one code: position and velocity.

    A robot index reads its row (``NO_LEADER`` reads row 0, as ``gather``
    does), ``VRR_LEADER`` robot i's VRR, ``PX_LEADER`` the given P_x.
    """
    if code == VRR_LEADER:
        return vrr[i, 0], vrr[i, 1], vrr_vel[i, 0], vrr_vel[i, 1]
    if code == PX_LEADER:
        return pxx, pxy, pvx, pvy
    k = max(code, 0)
    return x[k, 0], x[k, 1], vel[k, 0], vel[k, 1]


@_inline
def unit_towards(
    px: float, py: float, lx: float, ly: float, e0: float, e1: float, min_length: float
) -> tuple[float, float, float]:
    """``formation.control.ll._unit_towards``: length and unit vector from ``leader`` to ``p``."""
    dx = px - lx
    dy = py - ly
    length = math.hypot(dx, dy)
    if length > min_length:
        return length, dx / length, dy / length
    return length, -e0, -e1


@_inline
def ll_control(me, D: float, lead1, lead2, lengths, gains, llp) -> tuple[float, float]:
    """``formation.control.ll.ll_control`` of one follower; ``llp`` is the :class:`LLParams` pack.

    (:data:`formation.engine.layout.LLPack`, with ``damping2 = damping ** 2``). ``me`` is the follower's
    ``(x, y, e0, e1, en0, en1)`` (position, heading and normal), ``lead1``, ``lead2`` each leader's
    ``(px, py, vx, vy)``, ``lengths`` the targets ``(l1d, l2d)``, ``gains`` ``(a1, a2)``.
    """
    x, y, e0, e1, en0, en1 = me
    p1x, p1y, v1x, v1y = lead1
    p2x, p2y, v2x, v2y = lead2
    l1d, l2d = lengths
    a1, a2 = gains
    s0 = llp.sing_threshold
    lam2_max = llp.damping2
    min_length = llp.min_length
    escape = llp.escape_speed
    pfx = x + D * e0
    pfy = y + D * e1
    l1, n1x, n1y = unit_towards(pfx, pfy, p1x, p1y, e0, e1, min_length)
    l2, n2x, n2y = unit_towards(pfx, pfy, p2x, p2y, e0, e1, min_length)
    b1 = a1 * (l1d - l1) + (n1x * v1x + n1y * v1y)
    b2 = a2 * (l2d - l2) + (n2x * v2x + n2y * v2y)
    c1 = n1x * e0 + n1y * e1
    s1 = n1x * en0 + n1y * en1
    c2 = n2x * e0 + n2y * e1
    s2 = n2x * en0 + n2y * en1
    # _solve_prioritised
    sd = s1 * c2 - c1 * s2
    c = c1 * c2 + s1 * s2
    r = sd / s0
    w = max(1.0 - r * r, 0.0)
    lam2 = lam2_max * w
    den = sd * sd + lam2
    alpha = (b1 * c - b2) * sd / (den if den > 0 else 1.0)
    rate = c / max(l1, min_length) - c * c / max(l2, min_length)
    away = (1.0 if sd >= 0 else -1.0) * (1.0 if rate >= 0 else -1.0)
    push = min(abs(b1 * c - b2), escape)
    alpha = alpha + push * w * away
    v = b1 * c1 - alpha * s1
    dw = b1 * s1 + alpha * c1
    return v, dw / D


@_inline
def _admissible(c, pa, pb, n, m: float, R: float, tol: float) -> bool:
    """Candidate ``c`` against ``pa``, ``pb`` and normal ``n`` (points ``(x, y)``; ``accessible_point``)."""
    cx, cy = c
    pax, pay = pa
    pbx, pby = pb
    nx, ny = n
    return (
        ((cx - pax) * nx + (cy - pay) * ny >= m - tol)
        & (math.hypot(cx - pax, cy - pay) >= R - tol)
        & (math.hypot(cx - pbx, cy - pby) >= R - tol)
    )


@_inline
def _radial(cx: float, cy: float, tx: float, ty: float, R: float, nx: float, ny: float) -> tuple[float, float]:
    dx = tx - cx
    dy = ty - cy
    n = math.hypot(dx, dy)
    if n > 1e-12:
        return cx + R * (dx / n), cy + R * (dy / n)
    return cx + R * nx, cy + R * ny


@njit(cache=True, error_model="numpy")
def accessible_point(
    pax: float, pay: float, pbx: float, pby: float, ox: float, oy: float,
    tx: float, ty: float, R: float, m: float,
) -> tuple[float, float]:
    """``formation.supervisor.baseline.accessible_point`` of one follower (the same nine candidates)."""
    abx = pbx - pax
    aby = pby - pay
    s = math.hypot(abx, aby)
    sd = s if s > 1e-12 else 1.0
    t0 = abx / sd
    t1 = aby / sd
    n0 = -t1
    n1 = t0
    sign = 1.0 if (ox - pax) * n0 + (oy - pay) * n1 >= 0 else -1.0
    n0 = n0 * sign
    n1 = n1 * sign
    chord = math.sqrt(max(R * R - m * m, 0.0))
    hs = s / 2
    half = math.sqrt(max(R * R - hs * hs, 0.0))
    dot = (tx - pax) * t0 + (ty - pay) * t1
    amx = pax + m * n0
    amy = pay + m * n1
    bmx = pbx + m * n0
    bmy = pby + m * n1
    ra = _radial(pax, pay, tx, ty, R, n0, n1)
    rb = _radial(pbx, pby, tx, ty, R, n0, n1)
    cx = (tx, amx + dot * t0, ra[0], rb[0], amx + chord * t0, amx - chord * t0,
          bmx + chord * t0, bmx - chord * t0, 0.5 * (pax + pbx) + half * n0)
    cy = (ty, amy + dot * t1, ra[1], rb[1], amy + chord * t1, amy - chord * t1,
          bmy + chord * t1, bmy - chord * t1, 0.5 * (pay + pby) + half * n1)
    tol = 1e-9
    best = 0
    best_d = math.inf
    for k in range(9):
        if _admissible((cx[k], cy[k]), (pax, pay), (pbx, pby), (n0, n1), m, R, tol):
            dk = math.hypot(cx[k] - tx, cy[k] - ty)
            if dk < best_d:
                best_d = dk
                best = k
    return cx[best], cy[best]


@_inline
def wins(c: float, idx: int, best_c: float, best_i: int) -> bool:
    """``np.argmin``'s order of candidates: a smaller cost, or the same cost at a smaller index.

    Keeping "the smallest (cost, index)" lets the filter's QP (engine/_qp.py)
    and fallback (engine/_discs.py) look at their candidates in any order.
    """
    return c < best_c or (c == best_c and idx < best_i)


@_inline
def keep_nearest(q, key: int, out: int, cap: int, K: int, k: int, d: float) -> tuple[int, float]:
    """Candidate ``k``, of key ``d``, into ``q[out, :K]``: the indices of the ``cap`` smallest keys ``q[key]`` so far.

    Kept sorted by key (an equal key after the earlier index). Call it only
    when ``K < cap`` or ``d`` is below the largest kept key (the check
    stays in the caller's loop, without binding ``q``); returns the new ``K``
    and that largest key.
    """
    pos = min(K, cap - 1)
    while pos > 0 and q[key, int(q[out, pos - 1])] > d:
        q[out, pos] = q[out, pos - 1]
        pos -= 1
    q[out, pos] = k
    K = min(K + 1, cap)
    return K, q[key, int(q[out, K - 1])]
