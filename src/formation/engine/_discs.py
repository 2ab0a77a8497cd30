"""The safety filter's fallback point for one follower (``formation.safety.discs.nearest_outside``).

numpy's ``nearest_outside`` takes the nearest *admissible* candidate (outside
every disc, to a ``1e-9`` slack) among ``e`` itself, the radial projections
of ``e`` onto each circle and every pair's two crossing points: ``argmin``
of the squared distances (``inf`` where not admissible), the first index of
the smallest. :func:`nearest_outside` keeps that rule as "the smallest
(cost, index)" and so may look at the candidates in any order, and skips
those that cannot win:

* the radial projections onto the :data:`NEAR` circles nearest to ``e``
  first (the answer, or close to it: the best cost is small from then on);
* a radial projection whose circle is surely too far (its distance from
  ``e`` is ``| |e - c_k| - r_k |``, bounded from the squared distance, no
  ``hypot``), a crossing point of two circles that cannot meet (squared
  distance), or of a circle too far from ``e`` (:func:`_gap`), and any
  candidate no closer than the best, whose admissibility is then not
  checked.

Candidate indices are numpy's: 0 for ``e``, ``1 + k`` for the projection onto
circle ``k``, ``1 + m + p`` and ``1 + m + P + p`` for the first and second
crossing of the ``p``-th pair (``np.triu_indices`` order, ``P`` pairs).
"""

from __future__ import annotations

import math

from numba import njit

from formation.contract import DISCS_TINY as TINY
from formation.engine._scalar import beyond, keep_nearest, maximum, out_of_reach, wins

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Circles whose radial projections are looked at first.
NEAR = 4
#: Rows of the scratch ``q`` (4, N) used here: each circle's :func:`_gap`, the bound on its radial candidate's
#: distance, and the nearest circles' indices.
Q_GAP, Q_RADIAL, Q_NEAR = 1, 2, 3


@_inline
def _admissible(yx: float, yy: float, C, r, m: int) -> bool:
    """``nearest_outside``'s ``admissible``: finite and not inside any disc (beyond the ``1e-9`` slack)."""
    if not (math.isfinite(yx) and math.isfinite(yy)):
        return False
    for k in range(m):
        dx = yx - C[k, 0]
        dy = yy - C[k, 1]
        lim = r[k] - 1e-9 * maximum(1.0, r[k])
        if not beyond(dx * dx + dy * dy, lim) and math.hypot(dx, dy) < lim:
            return False
    return True


@_inline
def crossing(c1x: float, c1y: float, r1: float, c2x: float, c2y: float, r2: float,
             sign: float) -> tuple[float, float]:
    """``discs.circle_crossings``: its ``p`` (``sign = 1``) or ``q`` (``sign = -1``); NaN if they do not meet."""
    dx = c2x - c1x
    dy = c2y - c1y
    if beyond(dx * dx + dy * dy, r1 + r2):  # hypot > r1 + r2: apart (most pairs)
        return math.nan, math.nan
    dist = math.hypot(dx, dy)
    ok = (dist > TINY) and (dist <= r1 + r2) and (dist >= abs(r1 - r2))
    if not ok:
        return math.nan, math.nan
    a = (r1 * r1 - r2 * r2 + dist * dist) / (2.0 * dist)
    h = math.sqrt(maximum(r1 * r1 - a * a, 0.0))
    ux = dx / dist
    uy = dy / dist
    mx = c1x + a * ux
    my = c1y + a * uy
    if sign > 0:
        return mx + h * -uy, my + h * ux
    return mx - h * -uy, my - h * ux


@_inline
def _gap(dist: float, r: float, spread: float, cx: float, cy: float) -> float:
    """A lower bound on how far every computed crossing point of circle ``(c, r)`` is from ``e`` (``dist = |e - c|``).

    A computed crossing point of circles ``i`` and ``j`` lies within
    ``r_k + 1.8e-3 r_max^2`` of both centres (the rounding of ``a``, at worst
    ``3 u (r_i + r_j)^2 / |c_i - c_j|`` with ``|c_i - c_j| > 1e-12``;
    ``spread = 4e-3 r_max^2`` is used), less a ``1e-9`` relative margin
    (which also covers ``dist`` taken as ``sqrt(d2)``).
    """
    reach = r + spread
    return dist - reach - 1e-9 * (1.0 + dist + reach + abs(cx) + abs(cy))


@_inline
def _unit(dx: float, dy: float) -> tuple[float, float, bool]:
    """``(dx, dy) / max(|.|, TINY)`` and whether ``|.| > TINY`` (numpy's normalisation in ``safety.discs``)."""
    n = math.hypot(dx, dy)
    d = max(n, TINY)
    return dx / d, dy / d, n > TINY


@_inline
def _radial(ex: float, ey: float, cx: float, cy: float, r: float, tx: float, ty: float) -> tuple[float, float, float]:
    """Candidate ``1 + k``: ``e`` projected radially onto circle ``(c, r)`` (toward ``t`` from the centre), its cost."""
    ux, uy, ok = _unit(ex - cx, ey - cy)
    if not ok:
        ux, uy, ok = _unit(tx - cx, ty - cy)
        if not ok:
            ux, uy = 1.0, 0.0
    yx = cx + r * ux
    yy = cy + r * uy
    gx = yx - ex
    gy = yy - ey
    return yx, yy, gx * gx + gy * gy


@njit(cache=True, error_model="numpy")
def nearest_outside(ex: float, ey: float, C, r, m: int, tx: float, ty: float, q) -> tuple[float, float]:
    """``formation.safety.discs.nearest_outside`` of one point ``e`` and ``m`` discs ``(C[k], r[k])``, toward ``t``.

    The module docstring says how; ``q`` (4, N) is scratch (rows
    :data:`Q_GAP`, :data:`Q_RADIAL`, :data:`Q_NEAR`). ``e`` itself when no
    candidate is admissible.
    """
    best_x, best_y = ex, ey
    best_c = 0.0 if _admissible(ex, ey, C, r, m) else math.inf
    best_i = 0
    r_max = 0.0
    for k in range(m):
        r_max = maximum(r_max, abs(r[k]))
    spread = 4e-3 * r_max * r_max
    K = 0
    worst = math.inf
    for k in range(m):  # the bounds, and the NEAR circles nearest to e (insertion into q[Q_NEAR])
        dx = ex - C[k, 0]
        dy = ey - C[k, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        q[Q_GAP, k] = _gap(dist, r[k], spread, C[k, 0], C[k, 1])
        # |y - e| = | |e - c| - r | for the radial candidate, to rounding (1e-9 of the sizes)
        lb = abs(dist - r[k]) - 1e-9 * (1.0 + dist + abs(r[k]) + abs(C[k, 0]) + abs(C[k, 1]) + abs(ex) + abs(ey))
        q[Q_RADIAL, k] = lb
        if K < NEAR or lb < worst:
            K, worst = keep_nearest(q, Q_RADIAL, Q_NEAR, NEAR, K, k, lb)
    for a in range(K + m):  # the radial projections: the nearest circles first, then all in numpy's order
        k = int(q[Q_NEAR, a]) if a < K else a - K
        if a >= K and out_of_reach(q[Q_RADIAL, k], best_c):
            continue
        yx, yy, c = _radial(ex, ey, C[k, 0], C[k, 1], r[k], tx, ty)
        if wins(c, 1 + k, best_c, best_i) and _admissible(yx, yy, C, r, m):
            best_c, best_i, best_x, best_y = c, 1 + k, yx, yy
    P = m * (m - 1) // 2
    for s, sign in enumerate((1.0, -1.0)):  # the crossing points, in numpy's order
        base = 1 + m + s * P
        for i in range(m):
            if out_of_reach(q[Q_GAP, i], best_c):
                continue
            for j in range(i + 1, m):
                if out_of_reach(q[Q_GAP, j], best_c):
                    continue
                yx, yy = crossing(C[i, 0], C[i, 1], r[i], C[j, 0], C[j, 1], r[j], sign)
                gx = yx - ex
                gy = yy - ey
                c = gx * gx + gy * gy
                idx = base + i * m - i * (i + 1) // 2 + (j - i - 1)
                if wins(c, idx, best_c, best_i) and _admissible(yx, yy, C, r, m):
                    best_c, best_i, best_x, best_y = c, idx, yx, yy
    return best_x, best_y
