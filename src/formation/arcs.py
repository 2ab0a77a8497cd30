"""The closest distance of two unicycles over one step, both on their exact arcs, certified.

Over a step of length ``dt`` each robot holds its input ``(v, omega)`` and
its control point (the pose's ``(x, y)``, the point the tally's
``min_distance`` compares) moves on the arc :func:`formation.kinematics.step`
integrates::

    p(tau) = p + v tau sinc(omega tau / 2) e(theta + omega tau / 2),   0 <= tau <= dt

(a straight segment when ``omega = 0``). :func:`arc_min_distance` returns,
for every pair of such arcs, the smallest distance ``|p_i(tau) - p_j(tau)|``
over the step and the ``tau`` where it occurs; :func:`arc_min_bounds` also
returns a certified lower bound.

Method: branch and bound on ``[0, dt]`` over ``f(tau) = |r(tau)|^2``,
``r = p_i - p_j``. On an interval with centre ``m`` and half-width ``h``,
``f`` is its cubic Taylor polynomial at ``m`` plus a remainder at most
``G h^4 / 24``. The derivatives of ``r`` are exact (``r' = v_i e_i - v_j
e_j``, ``r'' = v_i omega_i e_i^perp - ...``, up to ``r^(6)``), and so are
those of ``f`` (``f^(k) = sum_j C(k, j) r^(j).r^(k-j)``). ``G`` bounds
``|f^(4)|`` over the interval: by ``|f^(4)(m)| + h sup |f^(5)|`` (``sup
|f^(5)|`` likewise through ``|f^(5)(m)|`` and a bound on ``f^(6)``), or by
the sum of the bounds of the terms, whichever is smaller; those come from
``|r^(k)| <= |r^(k)(m)| + h sup |r^(k+1)|``, chained from ``k = 6`` down,
never above ``|v_i| |omega_i|^(k-1) + |v_j| |omega_j|^(k-1)``. The cubic's
minimum over the interval (its ends and the roots of its derivative) minus
the remainder and a rounding margin is a lower bound of ``f`` there; the
distances at the centre and at the cubic's minimiser are sampled. An
interval whose lower bound is within the tolerance of the best sample is
closed, the others are halved (level by level, every pair at once). Two
straight segments need one interval (``f`` is their exact quadratic); the
remainder falls as ``h^4`` or faster (much faster where both robots move
alike, as in a formation, where ``f`` is nearly constant), so only the
intervals near the minimum are refined.

The guarantee: ``lower <= min_tau |r(tau)| <= dmin`` and ``dmin - lower <=
tol`` with ``tol = max(tol, 2**-44 * scale)`` (``scale`` the largest start
coordinate plus both path lengths; ``2**-44 * scale < 1e-9`` m below 17 km),
where ``dmin`` is the distance of the two positions :func:`formation.kinematics.step`
gives at ``tau`` (to the last bit) and the lower bound's margins cover the
rounding of the positions and of the polynomial. Work is bounded: at most
``MAX_DEPTH`` halvings and ``MAX_LIVE`` open intervals a pair; a pair that
reaches either closes its open intervals with their lower bounds, and
``lower`` then tells the gap left (only exotic pairs come near: two robots
turning about one centre at 1e3 rad/s take about 2,000 intervals).
:mod:`formation.engine._arcs` is the compiled mirror, identical to the last
bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from formation.contract import (
    DIP,
    DR,
    K1I,
    K1J,
    K2I,
    K2J,
    K3I,
    K3J,
    K4I,
    K4J,
    K5I,
    K5J,
    MARGIN,
    MAX_DEPTH,
    MAX_LIVE,
    NCOL,
    REL_TOL,
    REM,
    ROUND,
    S1,
    S2,
    S3,
    S4,
    S5,
    S6,
    S7,
    SKIP_PAD,
    THI,
    THJ,
    TINY,
    TOL,
    VI,
    VJ,
    WI,
    WJ,
    XI,
    XJ,
    YI,
    YJ,
)
from formation.kinematics import Array, BoolArray, IntArray, _sinc

__all__ = [
    "DIP", "MAX_DEPTH", "MAX_LIVE", "REL_TOL", "SKIP_PAD", "TOL", "arc_min_bounds", "arc_min_distance",
    "cannot_lower", "ends_bound", "monotone", "relative_speed", "skip_margin", "taylor_bound",
]

#: Pairs solved together by the numpy law (bounds its memory).
CHUNK = 1024


def _pick(x: Array, bound: Array) -> Array:
    """``x`` where it is below ``bound``, else ``bound`` (``bound`` where ``x`` is NaN)."""
    return np.where(x < bound, x, bound)


def _constants(qi: Array, ui: Array, qj: Array, uj: Array, dt: Array) -> tuple[Array, Array]:
    """The pairs' constants (NCOL, n) and their tolerance scale (n,): powers ``v omega^k``, bounds ``S_k``."""
    c = np.empty((NCOL, len(dt)))
    for col, q, u in ((XI, qi, ui), (XJ, qj, uj)):
        c[col], c[col + 1], c[col + 2] = q[:, 0], q[:, 1], q[:, 2]
        c[col + 3], c[col + 4] = u[:, 0], u[:, 1]
    ki, kj = [c[VI]], [c[VJ]]
    for n in range(6):
        ki.append(ki[n] * c[WI])
        kj.append(kj[n] * c[WJ])
    for n in range(5):
        c[K1I + n], c[K1J + n] = ki[n + 1], kj[n + 1]
    for n in range(7):
        c[S1 + n] = np.abs(ki[n]) + np.abs(kj[n])
    ax = np.maximum(np.maximum(np.maximum(np.abs(c[XI]), np.abs(c[YI])), np.abs(c[XJ])), np.abs(c[YJ]))
    scale = ax + c[S1] * dt
    c[DR] = ROUND * scale + TINY
    return c, scale


def _position(c: Array, col: int, t: Array) -> tuple[Array, Array]:
    """Robot ``col`` (XI or XJ) of each row at ``tau = t``: :func:`formation.kinematics.step`'s operations."""
    half = 0.5 * c[col + 4] * t
    ds = c[col + 3] * t * _sinc(half)
    mid = c[col + 2] + half
    return c[col] + ds * np.cos(mid), c[col + 1] + ds * np.sin(mid)


def _distance(c: Array, t: Array) -> Array:
    """``|p_i(t) - p_j(t)|`` of each row."""
    xi, yi = _position(c, XI, t)
    xj, yj = _position(c, XJ, t)
    return np.hypot(xi - xj, yi - yj)


def _poly(f0: Array, c1: Array, c2: Array, c3: Array, s: Array) -> Array:
    """``f0 + c1 s + c2 s^2 + c3 s^3`` (Horner)."""
    return f0 + s * (c1 + s * (c2 + s * c3))


def _cubic_min(f0: Array, c1: Array, c2: Array, c3: Array, sl: Array, sr: Array) -> tuple[Array, Array]:
    """Smallest value of the cubic over ``[sl, sr]`` and where: the ends, then the roots of its derivative."""
    pmin = _poly(f0, c1, c2, c3, sl)
    s = sl
    p = _poly(f0, c1, c2, c3, sr)
    upd = p < pmin
    pmin = np.where(upd, p, pmin)
    s = np.where(upd, sr, s)
    qa = 3.0 * c3
    qb = 2.0 * c2
    quad = qa != 0.0
    disc = qb * qb - 4.0 * qa * c1
    sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    q = -0.5 * (qb + np.copysign(sq, qb))
    r1 = np.where(quad, q / qa, -c1 / qb)
    r2 = np.where(quad, c1 / q, np.nan)
    for r in (r1, r2):
        p = _poly(f0, c1, c2, c3, r)
        upd = (sl < r) & (r < sr) & (p < pmin)
        pmin = np.where(upd, p, pmin)
        s = np.where(upd, r, s)
    return pmin, s


def _norm(x: Array, y: Array) -> Array:
    """``sqrt(x^2 + y^2)`` (for bounds: no ``hypot``)."""
    return np.sqrt(x * x + y * y)


def _evaluate(c: Array, a: Array, b: Array) -> tuple[Array, Array, Array, Array]:
    """One interval ``[a, b]`` per row: its centre, the distance there, the cubic's minimiser and the lower bound."""
    m = 0.5 * (a + b)
    sl = a - m
    sr = b - m
    hb = np.where(sr >= -sl, sr, -sl)
    xi, yi = _position(c, XI, m)
    xj, yj = _position(c, XJ, m)
    rx = xi - xj
    ry = yi - yj
    f0 = rx * rx + ry * ry
    dm = np.hypot(rx, ry)
    phi = c[THI] + c[WI] * m
    ci, si = np.cos(phi), np.sin(phi)
    phj = c[THJ] + c[WJ] * m
    cj, sj = np.cos(phj), np.sin(phj)
    r1x = c[VI] * ci - c[VJ] * cj
    r1y = c[VI] * si - c[VJ] * sj
    r2x = c[K1J] * sj - c[K1I] * si
    r2y = c[K1I] * ci - c[K1J] * cj
    r3x = c[K2J] * cj - c[K2I] * ci
    r3y = c[K2J] * sj - c[K2I] * si
    r4x = c[K3I] * si - c[K3J] * sj
    r4y = c[K3J] * cj - c[K3I] * ci
    r5x = c[K4I] * ci - c[K4J] * cj
    r5y = c[K4I] * si - c[K4J] * sj
    # Bounds t_k >= |r^(k)| over the interval, chained down from k = 6.
    t6 = _pick(_norm(c[K5I] * ci - c[K5J] * cj, c[K5I] * si - c[K5J] * sj) + c[S7] * hb, c[S6])
    t5 = _pick(_norm(r5x, r5y) + t6 * hb, c[S5])
    t4 = _pick(_norm(r4x, r4y) + t5 * hb, c[S4])
    n3 = _norm(r3x, r3y)
    t3 = _pick(n3 + t4 * hb, c[S3])
    n2 = _norm(r2x, r2y)
    t2 = _pick(n2 + t3 * hb, c[S2])
    n1 = _norm(r1x, r1y)
    t1 = _pick(n1 + t2 * hb, c[S1])
    t0 = dm + t1 * hb
    # f^(k) = sum_j C(k, j) r^(j).r^(k-j): bounds b_k from the t_k; |f^(4)| over the interval is at most b4 and
    # at most |f^(4)(m)| + hb sup |f^(5)|, sup |f^(5)| likewise from b6 (small where the robots move alike).
    b4 = 2.0 * (t0 * t4 + 4.0 * t1 * t3 + 3.0 * t2 * t2)
    b5 = 2.0 * (t0 * t5 + 5.0 * t1 * t4 + 10.0 * t2 * t3)
    b6 = 2.0 * (t0 * t6 + 6.0 * t1 * t5 + 15.0 * t2 * t4 + 10.0 * t3 * t3)
    f4 = 2.0 * ((rx * r4x + ry * r4y) + 4.0 * (r1x * r3x + r1y * r3y) + 3.0 * (r2x * r2x + r2y * r2y))
    f5 = 2.0 * ((rx * r5x + ry * r5y) + 5.0 * (r1x * r4x + r1y * r4y) + 10.0 * (r2x * r3x + r2y * r3y))
    g5 = _pick(np.abs(f5) + MARGIN * b5 + b6 * hb, b5)
    g4 = _pick(np.abs(f4) + MARGIN * b4 + g5 * hb, b4)
    h2 = hb * hb
    rem = g4 * (h2 * h2) * REM
    c1 = 2.0 * (rx * r1x + ry * r1y)
    c2 = (r1x * r1x + r1y * r1y) + (rx * r2x + ry * r2y)
    c3 = (r1x * r2x + r1y * r2y) + (rx * r3x + ry * r3y) / 3.0
    pmin, s = _cubic_min(f0, c1, c2, c3, sl, sr)
    slack = MARGIN * (f0 + 2.0 * dm * n1 * hb + (n1 * n1 + dm * n2) * h2 + (n1 * n2 + dm * n3) * (h2 * hb))
    lbf = pmin - rem - slack
    lb = np.sqrt(np.where(lbf >= 0.0, lbf, 0.0)) - c[DR]  # a NaN bound (overflow) is no bound: 0
    ts = np.minimum(np.maximum(m + s, a), b)
    return m, dm, ts, lb


def _fold(best: Array, tau: Array, idx: IntArray, cand: Array, ctau: Array) -> None:
    """Lower ``best`` and ``tau`` of each pair to its smallest candidate (the first of equals).

    ``idx`` (the pair of each candidate) is sorted: candidates are grouped by pair, in the intervals' order.
    """
    n = len(best)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    seg = np.full(n, np.inf)
    seg[idx[starts]] = np.fmin.reduceat(cand, starts)
    hit = np.flatnonzero(cand == seg[idx])
    first = hit[np.r_[True, idx[hit][1:] != idx[hit][:-1]]] if hit.size else hit
    p = idx[first]
    upd = seg[p] < best[p]
    best[p[upd]] = seg[p[upd]]
    tau[p[upd]] = ctau[first[upd]]


def _solve(c: Array, dt: Array, tol: Array, valid: BoolArray) -> tuple[Array, Array, Array, IntArray]:
    """Branch and bound of every valid row, level by level: ``(dmin, tau, lower, intervals evaluated)``."""
    n = len(dt)
    best = np.hypot(c[XI] - c[XJ], c[YI] - c[YJ])  # the start: _distance(c, 0) to the bit
    tau = np.zeros(n)
    d1 = _distance(c, dt)
    upd = d1 < best
    best[upd] = d1[upd]
    tau[upd] = dt[upd]
    lower = np.full(n, np.inf)
    evals = np.zeros(n, dtype=np.int64)
    idx = np.flatnonzero(valid)
    a = np.zeros(len(idx))
    b = dt[idx]
    for level in range(MAX_DEPTH):
        if idx.size == 0:
            break
        rows = c[:, idx]
        m, dm, ts, lb = _evaluate(rows, a, b)
        # The minimiser is sampled on the intervals that stay open: on the others it improves on best by < tol.
        need = lb < (best - tol)[idx]
        dstar = np.full(len(idx), np.inf)
        dstar[need] = _distance(rows[:, need], ts[need])
        evals += np.bincount(idx, minlength=n)
        _fold(best, tau, np.repeat(idx, 2), np.stack([dm, dstar], 1).ravel(), np.stack([m, ts], 1).ravel())
        thr = best - tol
        keep = lb < thr[idx]
        stop = 2 * np.bincount(idx[keep], minlength=n) > MAX_LIVE
        if level == MAX_DEPTH - 1:
            stop[:] = True
        split = keep & ~stop[idx] & (m != a) & (m != b)
        leaf = ~split
        np.minimum.at(lower, idx[leaf], lb[leaf])
        a, b = np.stack([a[split], m[split]], 1).ravel(), np.stack([m[split], b[split]], 1).ravel()
        idx = np.repeat(idx[split], 2)
    lower = np.minimum(lower, best)
    lower = np.where(lower < 0.0, 0.0, lower)
    bad = ~valid
    best[bad] = tau[bad] = lower[bad] = np.nan
    return best, tau, lower, evals


def _prepare(
    q_i: ArrayLike, u_i: ArrayLike, q_j: ArrayLike, u_j: ArrayLike, dt: ArrayLike
) -> tuple[tuple[int, ...], Array, Array, Array, Array, Array]:
    """Broadcast the inputs to one batch shape and flatten them: ``(shape, qi, ui, qj, uj, dt)``."""
    qi, ui = np.asarray(q_i, dtype=float), np.asarray(u_i, dtype=float)
    qj, uj = np.asarray(q_j, dtype=float), np.asarray(u_j, dtype=float)
    if qi.shape[-1:] != (3,) or qj.shape[-1:] != (3,) or ui.shape[-1:] != (2,) or uj.shape[-1:] != (2,):
        raise ValueError("arc_min_distance: poses must end in 3 (x, y, theta) and inputs in 2 (v, omega)")
    d = np.asarray(dt, dtype=float)
    shape = np.broadcast_shapes(qi.shape[:-1], ui.shape[:-1], qj.shape[:-1], uj.shape[:-1], d.shape)
    flat = [np.broadcast_to(x, (*shape, k)).reshape(-1, k) for x, k in ((qi, 3), (ui, 2), (qj, 3), (uj, 2))]
    return shape, flat[0], flat[1], flat[2], flat[3], np.broadcast_to(d, shape).reshape(-1)


def arc_min_bounds(
    q_i: ArrayLike, u_i: ArrayLike, q_j: ArrayLike, u_j: ArrayLike, dt: ArrayLike, *, tol: float = TOL
) -> tuple[Array, Array, Array]:
    """Closest distance of robots i and j over a step, where, and a certified lower bound.

    Parameters
    ----------
    q_i, q_j : array, shape (..., 3)
        Poses ``(x, y, theta)`` at the start of the step.
    u_i, u_j : array, shape (..., 2)
        Inputs ``(v, omega)`` held over the step.
    dt : float or array, shape (...)
        Step length, ``>= 0``.
    tol : float
        Absolute tolerance [m] of the certificate (raised to ``REL_TOL`` times the pair's scale).

    Returns
    -------
    dmin : array, shape (...)
        The distance of the control points at ``tau``, as :func:`formation.kinematics.step` places them.
    tau : array, shape (...)
        The time in ``[0, dt]`` of ``dmin`` (``0`` or ``dt`` at an end; the first found of equal values).
    lower : array, shape (...)
        ``0 <= lower <= min over the step <= dmin``, ``dmin - lower <= tol`` unless a pair hit the work bounds.

    A pair with a non-finite entry or a negative or non-finite ``dt`` gives NaN in all three.
    """
    if not (tol > 0.0 and np.isfinite(tol)):
        raise ValueError(f"arc_min_distance: tol must be a positive finite number, got {tol!r}")
    shape, qi, ui, qj, uj, d = _prepare(q_i, u_i, q_j, u_j, dt)
    out = np.empty((3, d.size))
    with np.errstate(all="ignore"):
        for s in range(0, d.size, CHUNK):
            sl = slice(s, s + CHUNK)
            dmin, tau, lower, _ = _solve_flat(qi[sl], ui[sl], qj[sl], uj[sl], d[sl], tol)
            out[0, sl], out[1, sl], out[2, sl] = dmin, tau, lower
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)


def _solve_flat(
    qi: Array, ui: Array, qj: Array, uj: Array, dt: Array, tol: float
) -> tuple[Array, Array, Array, IntArray]:
    """:func:`_solve` of flat inputs (n, 3), (n, 2), (n, 3), (n, 2), (n,); also the intervals evaluated."""
    finite = np.isfinite(qi).all(1) & np.isfinite(ui).all(1) & np.isfinite(qj).all(1) & np.isfinite(uj).all(1)
    valid = finite & np.isfinite(dt) & (dt >= 0.0)
    c, scale = _constants(qi, ui, qj, uj, dt)
    rel = REL_TOL * scale
    return _solve(c, dt, np.where(rel > tol, rel, tol), valid)


def arc_min_distance(
    q_i: ArrayLike, u_i: ArrayLike, q_j: ArrayLike, u_j: ArrayLike, dt: ArrayLike, *, tol: float = TOL
) -> tuple[Array, Array]:
    """Closest distance of robots i and j over a step and when: :func:`arc_min_bounds` without the bound."""
    dmin, tau, _ = arc_min_bounds(q_i, u_i, q_j, u_j, dt, tol=tol)
    return dmin, tau


def skip_margin(scale: ArrayLike) -> Array:
    """The rounding margin of the cheap bounds for a step's coordinate ``scale``: the largest ``|x|, |y|`` at the
    step's start plus twice the largest ``|v| dt`` (:data:`SKIP_PAD` of it)."""
    return SKIP_PAD * np.asarray(scale, dtype=float) + TINY


def ends_bound(r0: ArrayLike, r1: ArrayLike, w: ArrayLike, dt: float) -> Array:
    """A lower bound of a pair's distance over the step from its ends: ``(r0 + r1 - w dt) / 2``.

    ``r0``, ``r1`` are its distances at the start and the end of the step
    (``sqrt(dx * dx + dy * dy)``), ``w`` a bound of its relative speed
    ``|r'|`` over the step (:func:`relative_speed`): at ``tau`` the distance
    is at least ``max(r0 - w tau, r1 - w (dt - tau))``.
    """
    return 0.5 * ((np.asarray(r0) + r1) - np.multiply(w, dt))


def relative_speed(dvx: ArrayLike, dvy: ArrayLike, speed: ArrayLike, curv: ArrayLike, dt: float) -> Array:
    """A bound of a pair's relative speed ``|r'|`` over the step: ``min(speed, |r'(0)| + curv dt)``.

    ``(dvx, dvy) = r'(0) = v_i e_i - v_j e_j`` at the start, ``speed = |v_i| +
    |v_j|`` and ``curv = |v_i omega_i| + |v_j omega_j|``, which bounds the
    second derivative along the arcs. Small for robots moving alike.
    """
    dvx, dvy = np.asarray(dvx, dtype=float), np.asarray(dvy, dtype=float)
    return np.minimum(speed, np.sqrt(dvx * dvx + dvy * dvy) + np.multiply(curv, dt))


def monotone(
    dx: ArrayLike, dy: ArrayLike, dvx: ArrayLike, dvy: ArrayLike, dax: ArrayLike, day: ArrayLike, r0: ArrayLike,
    w: ArrayLike, speed: ArrayLike, curv: ArrayLike, jerk: ArrayLike, dt: float, scale: ArrayLike,
) -> BoolArray:
    """Pairs whose distance surely only falls, or only rises, over the step: its minimum is at an end.

    ``(dx, dy) = r = p_i - p_j``, ``(dvx, dvy) = r'`` and ``(dax, day) =
    r''`` at the start (:func:`taylor_bound`), ``r0 >= |r|``, ``w`` a bound
    of ``|r'|`` over the step (:func:`relative_speed`, or ``speed``),
    ``speed``, ``curv`` and ``jerk`` the bounds of ``|r'|``, ``|r''|`` and
    ``|r'''|`` along the arcs. ``g = r . r'`` is half the rate of ``|r|^2``;
    it keeps its sign over the step when ``g(0) +- G dt`` does, ``G = w^2 +
    (r0 + w dt) curv`` bounding ``|g'|``, or when ``g(0)`` and ``g(0) + dt g'(0) +- dt^2 H / 2``
    do, ``H = 3 w curv + (r0 + w dt) jerk`` bounding ``|g''|``. The margin
    covers the rounding for the coordinate ``scale`` of :func:`skip_margin`.
    """
    dx, dy, dvx, dvy, dax, day, r0, w = (np.asarray(a, dtype=float) for a in (dx, dy, dvx, dvy, dax, day, r0, w))
    g = dx * dvx + dy * dvy
    g1 = (dvx * dvx + dvy * dvy) + (dx * dax + dy * day)
    reach = r0 + w * dt
    grow = (w * w + reach * curv) * dt
    bend = (3.0 * w * curv + reach * jerk) * (0.5 * dt * dt)
    margin = SKIP_PAD * ((np.asarray(scale) + r0) * (np.asarray(speed) + np.multiply(curv, dt)) + grow) + TINY
    end = g + dt * g1
    falls = (g + grow < -margin) | ((g < -margin) & (end + bend < -margin))
    rises = (g - grow > margin) | ((g > margin) & (end - bend > margin))
    return np.asarray(falls | rises)


def taylor_bound(
    dx: ArrayLike, dy: ArrayLike, dvx: ArrayLike, dvy: ArrayLike, dax: ArrayLike, day: ArrayLike, r0: ArrayLike,
    w: ArrayLike, curv: ArrayLike, jerk: ArrayLike, dt: float,
) -> Array:
    """A lower bound of a pair's distance over the step from the Taylor polynomial of ``|r|^2`` at its start.

    ``(dx, dy) = r``, ``(dvx, dvy) = r'`` and ``(dax, day) = a`` at the start
    (``a = omega_i v_i e_i^perp - omega_j v_j e_j^perp``, the second
    derivative), ``r0 >= |r|``, ``w``, ``curv`` and ``jerk`` bounds of the
    first three derivatives' lengths over the step (:func:`relative_speed`,
    :func:`monotone`): ``|r(tau)|^2 >= |r|^2 + 2 tau r . r' + tau^2 (|r'|^2
    + r . a) - (3 w curv + (r0 + w dt) jerk) tau^3 / 3``, whose least value
    over the step is in closed form. For robots moving alike (a formation)
    it is within about ``1e-12`` m of the distance at ``dt = 0.01``, dips
    between the steps included.
    """
    dx, dy, dvx, dvy, dax, day = (np.asarray(a, dtype=float) for a in (dx, dy, dvx, dvy, dax, day))
    d2 = dx * dx + dy * dy
    g2 = 2.0 * (dx * dvx + dy * dvy)
    h = (dvx * dvx + dvy * dvy) + (dx * dax + dy * day)
    low = np.minimum(d2, d2 + dt * (g2 + h * dt))
    ts = -0.5 * g2 / np.where(h > 0.0, h, 1.0)
    vertex = (h > 0.0) & (ts > 0.0) & (ts < dt)
    low = np.where(vertex, np.minimum(low, d2 + ts * (g2 + h * ts)), low)
    w = np.asarray(w, dtype=float)
    rem = (3.0 * w * curv + (np.asarray(r0) + w * dt) * jerk) * (dt * dt * dt / 3.0)
    low = low - rem
    return np.sqrt(np.where(low > 0.0, low, 0.0))


def cannot_lower(lb: ArrayLike, m: ArrayLike, pad: ArrayLike) -> BoolArray:
    """Pairs whose closest distance along the step is surely above ``m``: ``lb >= m + pad``.

    ``lb`` is a lower bound of the pair's distance over the step
    (:func:`ends_bound`, :func:`taylor_bound`), ``pad`` the rounding
    margin (:func:`skip_margin`: it covers the rounding of the distances
    and of the law's positions), so every distance :func:`arc_min_distance`
    could return there is above ``m``. An overflowed (infinite) bound is not
    trusted.
    """
    lb = np.asarray(lb)
    return np.asarray((lb >= np.add(m, pad)) & (lb < np.inf))
