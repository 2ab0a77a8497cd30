"""Whether a follower's arc keeps every floor along the step (:mod:`formation.safety.along`), one follower.

:func:`clears` mirrors :func:`formation.safety.along.clears_along` pair by
pair with the same operations (the ends' bound, then the certified law of
:mod:`formation.engine._arcs` where the bound cannot tell), so it decides as
the numpy filter does, to the last bit.
"""

from __future__ import annotations

import math

from numba import njit

from formation import contract as ar  # the arcs' law's constants
from formation.engine._arcs import arc_min
from formation.engine._pairs import distance
from formation.engine._scalar import maximum, minimum

_inline = njit(inline="always", cache=True, error_model="numpy")


@_inline
def pair_clears(x, i: int, j: int, e: tuple[float, float], vel: tuple[float, float], P, V, floor: float, dt: float,
                work) -> bool:
    """Follower ``i`` from ``x[i]`` to ``e = (ex, ey)`` holding ``vel = (vi, wi)`` stays at or above ``floor`` from
    robot ``j`` (from ``x[j]`` to ``P[j]`` holding ``V[j]``) over the whole step."""
    return _clears(x, i, j, e, vel, (P[j, 0], P[j, 1]), (V[j, 0], V[j, 1]), floor, dt, work)


@_inline
def _clears(x, i: int, j: int, e: tuple[float, float], vel: tuple[float, float], e_j: tuple[float, float],
            vel_j: tuple[float, float], floor: float, dt: float, work) -> bool:
    """:func:`pair_clears` with robot ``j``'s endpoint ``e_j`` and velocity ``vel_j`` given."""
    ex, ey = e
    vi, wi = vel
    r0 = math.hypot(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1])
    r1 = math.hypot(ex - e_j[0], ey - e_j[1])
    speed = abs(vi) + abs(vel_j[0])
    if 0.5 * ((r0 + r1) - speed * dt) >= floor:  # arcs.ends_bound
        return True
    _, _, lower, _ = arc_min((x[i, 0], x[i, 1], x[i, 2]), (vi, wi), (x[j, 0], x[j, 1], x[j, 2]), vel_j, dt, ar.TOL,
                             work)
    return lower >= floor


@_inline
def floor_of(x, rho, R, i: int, j: int, slack: float, contact: float) -> float:
    """``along.floors`` of the pair ``j < i`` (``rho`` ``inf`` where not stored)."""
    r = rho[i, j]
    if r == math.inf:
        r = distance(x, i, j)
    m = minimum(r, R[j])
    return m - minimum(maximum(0.5 * (m - contact), 0.0), slack)


@njit(cache=True, error_model="numpy")
def clears(x, i: int, e: tuple[float, float], vel: tuple[float, float], fw, rho, floors: tuple[float, float],
           dt: float, near, far: bool) -> bool:
    """``clears_along`` of follower ``i``: every robot ``j < i``, or only those of its near list when ``far``
    says the others surely clear (:func:`far_off`).

    ``e`` the endpoint ``(ex, ey)``, ``vel`` the held ``(v, omega)``, ``fw``
    the filter's :class:`~formation.engine._frames.FilterWork` (its ``P``,
    ``V``, ``R``, ``work``), ``floors`` ``(slack, contact)``.
    """
    P, V, R, work = fw.P, fw.V, fw.R, fw.work
    slack, contact = floors
    if far:
        P0 = x.shape[0] * (x.shape[0] - 1) // 2
        for k in range(near[P0 + i], near[P0 + i + 1]):
            j = near[k]
            if not pair_clears(x, i, j, e, vel, P, V, floor_of(x, rho, R, i, j, slack, contact), dt, work):
                return False
        return True
    for j in range(i):
        if not pair_clears(x, i, j, e, vel, P, V, floor_of(x, rho, R, i, j, slack, contact), dt, work):
            return False
    return True


@_inline
def below_required(x, rho, i: int, j: int, sk: tuple[float, float]) -> float:
    """``min(rho_ij, R_ij)`` of follower ``i`` and a robot ``j`` below it (``filter._with_below``); ``sk`` is
    ``(s, kappa)``."""
    s, kappa = sk
    r = rho[i, j]
    if r == math.inf:
        r = distance(x, i, j)
    return minimum(r, s if kappa == 1.0 else s + (1.0 - kappa) * (r - s))


@_inline
def still_clears(x, i: int, j: int, e: tuple[float, float], vel: tuple[float, float], floor: float, dt: float,
                 work) -> bool:
    """:func:`pair_clears` against robot ``j`` standing still at ``x[j]``."""
    return _clears(x, i, j, e, vel, (x[j, 0], x[j, 1]), (0.0, 0.0), floor, dt, work)


@_inline
def below_floor(x, rho, i: int, j: int, sk: tuple[float, float], floors: tuple[float, float]) -> float:
    """``along.floors`` of follower ``i`` and a robot ``j`` below it, at ``min(rho_ij, R_ij)`` (``floors``
    ``(slack, contact)``)."""
    slack, contact = floors
    m = below_required(x, rho, i, j, sk)  # min(rho, min(rho, R)) is min(rho, R)
    return m - minimum(maximum(0.5 * (m - contact), 0.0), slack)


@njit(cache=True, error_model="numpy")
def clears_below(x, i: int, e: tuple[float, float], vel: tuple[float, float], rho, low: tuple[float, float],
                 floors: tuple[float, float], dt: float, fw, far: bool) -> bool:
    """``clears_along`` of follower ``i`` against the followers below it that the chain keeps clear of
    (``fw.PR[j] != 0``), standing still (``filter._with_below``); with ``far`` (:func:`far_off`) only those nearer
    than the cut now (``rho`` finite). ``low`` ``(s, kappa)``."""
    PR, work = fw.PR, fw.work
    for j in range(i + 1, x.shape[0]):
        if PR[j] == 0.0 or (far and rho[i, j] == math.inf):
            continue
        if not still_clears(x, i, j, e, vel, below_floor(x, rho, i, j, low, floors), dt, work):
            return False
    return True


@_inline
def far_off(cut: float, move: float, s: float, ext: float, kappa: float) -> bool:
    """Whether every robot off a follower's near list (farther than ``cut`` now) surely clears its floor.

    ``move`` bounds the two robots' arc lengths over the step (``|v_i| dt``
    plus the largest ``|v_j| dt`` above), ``ext`` the coordinates' size.
    Over the step such a pair stays above ``cut - move``; the ends' bound
    :func:`pair_clears` computes is then above ``s >= R_ij >= floor``
    (``kappa = 1``), rounding covered by ``1e-9`` of the sizes.
    """
    return kappa == 1.0 and cut * (1.0 - 1e-12) - move * (1.0 + 1e-12) > s + 1e-9 * (1.0 + abs(s) + ext + move)
