"""The closest distance of two unicycles over one step on their exact arcs: :mod:`formation.arcs`, one pair.

:func:`arc_min` is the branch and bound of :func:`formation.arcs.arc_min_bounds`
for one pair, with the same operations in the same order (a ``np.where``
is the same comparison in an ``if``, ``np.hypot`` is ``math.hypot``), so
the two agree to the last bit; the intervals of a level are visited in the
numpy law's order, the first of equal candidates kept. The mirrored numpy
function is named in each docstring. :func:`arc_min_batch` runs it over
arrays (tests, benchmarks); the loop is to inline :func:`arc_min` with a
scratch array of :func:`scratch`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from formation import contract as ar  # the arcs' law's constants
from formation.engine._scalar import maximum, minimum, sinc

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Rows of the scratch (:func:`scratch`): two levels' interval ends, this level's centres and lower bounds, and
#: the pair's constants (the first 28 entries, the columns of ``formation.arcs._constants``).
A0, B0, A1, B1, MID, LOW, KROW = range(7)


@njit(cache=True)
def scratch():
    """A scratch array for :func:`arc_min` (7, MAX_LIVE)."""
    return np.empty((7, ar.MAX_LIVE))


@_inline
def pick(x: float, bound: float) -> float:
    """``formation.arcs._pick``: ``x`` below ``bound``, else ``bound``."""
    return x if x < bound else bound


@_inline
def position(x: float, y: float, th: float, v: float, w: float, t: float) -> tuple[float, float]:
    """``formation.arcs._position``: ``formation.kinematics.step``'s point at ``tau = t``."""
    half = 0.5 * w * t
    ds = v * t * sinc(half)
    mid = th + half
    return x + ds * math.cos(mid), y + ds * math.sin(mid)


@_inline
def distance(k, t: float) -> float:
    """``formation.arcs._distance`` of the pair's constants ``k``."""
    xi, yi = position(k[ar.XI], k[ar.YI], k[ar.THI], k[ar.VI], k[ar.WI], t)
    xj, yj = position(k[ar.XJ], k[ar.YJ], k[ar.THJ], k[ar.VJ], k[ar.WJ], t)
    return math.hypot(xi - xj, yi - yj)


@_inline
def poly(f0: float, c1: float, c2: float, c3: float, s: float) -> float:
    """``formation.arcs._poly``."""
    return f0 + s * (c1 + s * (c2 + s * c3))


@_inline
def cubic_min(f0: float, c1: float, c2: float, c3: float, sl: float, sr: float) -> tuple[float, float]:
    """``formation.arcs._cubic_min``."""
    pmin = poly(f0, c1, c2, c3, sl)
    s = sl
    p = poly(f0, c1, c2, c3, sr)
    if p < pmin:
        pmin = p
        s = sr
    qa = 3.0 * c3
    qb = 2.0 * c2
    r1 = math.nan
    r2 = math.nan
    if qa != 0.0:
        disc = qb * qb - 4.0 * qa * c1
        if disc >= 0.0:
            q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
            r1 = q / qa
            r2 = c1 / q
    else:
        r1 = -c1 / qb
    for r in (r1, r2):
        p = poly(f0, c1, c2, c3, r)
        if sl < r and r < sr and p < pmin:
            pmin = p
            s = r
    return pmin, s


@_inline
def norm(x: float, y: float) -> float:
    """``formation.arcs._norm``."""
    return math.sqrt(x * x + y * y)


@_inline
def evaluate(k, a: float, b: float) -> tuple[float, float, float, float]:
    """``formation.arcs._evaluate`` of one interval: ``(m, d(m), ts, lower bound)``."""
    m = 0.5 * (a + b)
    sl = a - m
    sr = b - m
    hb = sr if sr >= -sl else -sl
    xi, yi = position(k[ar.XI], k[ar.YI], k[ar.THI], k[ar.VI], k[ar.WI], m)
    xj, yj = position(k[ar.XJ], k[ar.YJ], k[ar.THJ], k[ar.VJ], k[ar.WJ], m)
    rx = xi - xj
    ry = yi - yj
    f0 = rx * rx + ry * ry
    dm = math.hypot(rx, ry)
    phi = k[ar.THI] + k[ar.WI] * m
    ci = math.cos(phi)
    si = math.sin(phi)
    phj = k[ar.THJ] + k[ar.WJ] * m
    cj = math.cos(phj)
    sj = math.sin(phj)
    r1x = k[ar.VI] * ci - k[ar.VJ] * cj
    r1y = k[ar.VI] * si - k[ar.VJ] * sj
    r2x = k[ar.K1J] * sj - k[ar.K1I] * si
    r2y = k[ar.K1I] * ci - k[ar.K1J] * cj
    r3x = k[ar.K2J] * cj - k[ar.K2I] * ci
    r3y = k[ar.K2J] * sj - k[ar.K2I] * si
    r4x = k[ar.K3I] * si - k[ar.K3J] * sj
    r4y = k[ar.K3J] * cj - k[ar.K3I] * ci
    r5x = k[ar.K4I] * ci - k[ar.K4J] * cj
    r5y = k[ar.K4I] * si - k[ar.K4J] * sj
    t6 = pick(norm(k[ar.K5I] * ci - k[ar.K5J] * cj, k[ar.K5I] * si - k[ar.K5J] * sj) + k[ar.S7] * hb, k[ar.S6])
    t5 = pick(norm(r5x, r5y) + t6 * hb, k[ar.S5])
    t4 = pick(norm(r4x, r4y) + t5 * hb, k[ar.S4])
    n3 = norm(r3x, r3y)
    t3 = pick(n3 + t4 * hb, k[ar.S3])
    n2 = norm(r2x, r2y)
    t2 = pick(n2 + t3 * hb, k[ar.S2])
    n1 = norm(r1x, r1y)
    t1 = pick(n1 + t2 * hb, k[ar.S1])
    t0 = dm + t1 * hb
    b4 = 2.0 * (t0 * t4 + 4.0 * t1 * t3 + 3.0 * t2 * t2)
    b5 = 2.0 * (t0 * t5 + 5.0 * t1 * t4 + 10.0 * t2 * t3)
    b6 = 2.0 * (t0 * t6 + 6.0 * t1 * t5 + 15.0 * t2 * t4 + 10.0 * t3 * t3)
    f4 = 2.0 * ((rx * r4x + ry * r4y) + 4.0 * (r1x * r3x + r1y * r3y) + 3.0 * (r2x * r2x + r2y * r2y))
    f5 = 2.0 * ((rx * r5x + ry * r5y) + 5.0 * (r1x * r4x + r1y * r4y) + 10.0 * (r2x * r3x + r2y * r3y))
    g5 = pick(abs(f5) + ar.MARGIN * b5 + b6 * hb, b5)
    g4 = pick(abs(f4) + ar.MARGIN * b4 + g5 * hb, b4)
    h2 = hb * hb
    rem = g4 * (h2 * h2) * ar.REM
    c1 = 2.0 * (rx * r1x + ry * r1y)
    c2 = (r1x * r1x + r1y * r1y) + (rx * r2x + ry * r2y)
    c3 = (r1x * r2x + r1y * r2y) + (rx * r3x + ry * r3y) / 3.0
    pmin, s = cubic_min(f0, c1, c2, c3, sl, sr)
    slack = ar.MARGIN * (f0 + 2.0 * dm * n1 * hb + (n1 * n1 + dm * n2) * h2 + (n1 * n2 + dm * n3) * (h2 * hb))
    lbf = pmin - rem - slack
    lb = math.sqrt(lbf if lbf >= 0.0 else 0.0) - k[ar.DR]  # a NaN bound (overflow) is no bound: 0
    ts = minimum(maximum(m + s, a), b)
    return m, dm, ts, lb


@_inline
def constants(k, qi, ui, qj, uj, dt: float, tol: float) -> float:
    """``formation.arcs._constants`` of one pair into ``k`` (28,); returns its tolerance (``_solve_flat``).

    ``qi``, ``qj`` are the poses ``(x, y, theta)``, ``ui``, ``uj`` the inputs ``(v, omega)``.
    """
    xi, yi, thi = qi
    vi, wi = ui
    xj, yj, thj = qj
    vj, wj = uj
    k[ar.XI], k[ar.YI], k[ar.THI], k[ar.VI], k[ar.WI] = xi, yi, thi, vi, wi
    k[ar.XJ], k[ar.YJ], k[ar.THJ], k[ar.VJ], k[ar.WJ] = xj, yj, thj, vj, wj
    ki = vi
    kj = vj
    k[ar.S1] = abs(ki) + abs(kj)
    for n in range(6):  # v omega^(n + 1)
        ki = ki * wi
        kj = kj * wj
        if n < 5:
            k[ar.K1I + n] = ki
            k[ar.K1J + n] = kj
        k[ar.S2 + n] = abs(ki) + abs(kj)
    ax = max(max(max(abs(xi), abs(yi)), abs(xj)), abs(yj))
    scale = ax + k[ar.S1] * dt
    k[ar.DR] = ar.ROUND * scale + ar.TINY
    rel = ar.REL_TOL * scale
    return rel if rel > tol else tol


@_inline
def arc_min(qi, ui, qj, uj, dt: float, tol: float, work) -> tuple[float, float, float, int]:
    """``formation.arcs._solve`` of one pair: ``(dmin, tau, lower, intervals evaluated)``.

    ``qi``, ``qj`` are the poses ``(x, y, theta)`` at the step's start, ``ui``, ``uj`` the inputs ``(v, omega)``
    held over it; ``work`` is a scratch array of :func:`scratch`.
    """
    xi, yi, thi = qi
    vi, wi = ui
    xj, yj, thj = qj
    vj, wj = uj
    ok = (math.isfinite(xi) and math.isfinite(yi) and math.isfinite(thi) and math.isfinite(vi)
          and math.isfinite(wi) and math.isfinite(xj) and math.isfinite(yj) and math.isfinite(thj)
          and math.isfinite(vj) and math.isfinite(wj) and math.isfinite(dt) and dt >= 0.0)
    if not ok:
        return math.nan, math.nan, math.nan, 0
    k = work[KROW]
    tol_eff = constants(k, (xi, yi, thi), (vi, wi), (xj, yj, thj), (vj, wj), dt, tol)
    best = math.hypot(xi - xj, yi - yj)
    tau = 0.0
    d1 = distance(k, dt)
    if d1 < best:
        best = d1
        tau = dt
    lower = math.inf
    evals = 0
    cur, nxt = A0, A1
    work[cur, 0] = 0.0
    work[cur + 1, 0] = dt
    n = 1
    for level in range(ar.MAX_DEPTH):
        if n == 0:
            break
        lvl = math.inf
        lvl_tau = 0.0
        open_below = best - tol_eff
        for i in range(n):
            m, dm, ts, lb = evaluate(k, work[cur, i], work[cur + 1, i])
            work[MID, i] = m
            work[LOW, i] = lb
            if dm < lvl:
                lvl = dm
                lvl_tau = m
            dstar = distance(k, ts) if lb < open_below else math.inf
            if dstar < lvl:
                lvl = dstar
                lvl_tau = ts
        evals += n
        if lvl < best:
            best = lvl
            tau = lvl_tau
        thr = best - tol_eff
        kept = 0
        for i in range(n):
            if work[LOW, i] < thr:
                kept += 1
        stop = 2 * kept > ar.MAX_LIVE or level == ar.MAX_DEPTH - 1
        n2 = 0
        for i in range(n):
            a = work[cur, i]
            b = work[cur + 1, i]
            m = work[MID, i]
            lb = work[LOW, i]
            if lb < thr and not stop and m != a and m != b:
                work[nxt, n2] = a
                work[nxt + 1, n2] = m
                work[nxt, n2 + 1] = m
                work[nxt + 1, n2 + 1] = b
                n2 += 2
            else:
                lower = minimum(lower, lb)
        cur, nxt = nxt, cur
        n = n2
    lower = minimum(lower, best)
    if lower < 0.0:
        lower = 0.0
    return best, tau, lower, evals


@njit(cache=True, error_model="numpy")
def arc_min_batch(qi, ui, qj, uj, dt, tol: float):
    """:func:`arc_min` over arrays (n, 3), (n, 2), (n, 3), (n, 2), (n,): ``(dmin, tau, lower, evals)`` (n,) each."""
    n = dt.shape[0]
    out = np.empty((3, n))
    evals = np.zeros(n, dtype=np.int64)
    work = scratch()
    for p in range(n):
        d, t, lo, ev = arc_min((qi[p, 0], qi[p, 1], qi[p, 2]), (ui[p, 0], ui[p, 1]),
                               (qj[p, 0], qj[p, 1], qj[p, 2]), (uj[p, 0], uj[p, 1]), dt[p], tol, work)
        out[0, p] = d
        out[1, p] = t
        out[2, p] = lo
        evals[p] = ev
    return out[0], out[1], out[2], evals
