"""Walls and polygons for the safety filter: static segments every follower keeps its floor from along every step.

A wall is a segment; a polygon is its edges. Against each segment a follower's
control point has the barrier ``s = D + margin + region`` (its body of radius ``D``
touches the segment at ``D``), the required distance
``R = min(rho, s + (1 - kappa)(rho - s))`` after the step (``rho`` the
distance now: inside the barrier a follower must not come closer, as against
a follower below standing still) and the floor
:func:`formation.safety.along.floors` with contact at ``D``: the robots'
rules with the contact distance ``2D`` replaced by ``D`` and the robot above
standing still for good.

A candidate passes when its endpoint is ``R`` or more from every segment and
its arc keeps every floor all along the step: the ends' bound
(``(d0 + d1 - |v| dt) / 2``, the distance to a fixed set being 1-Lipschitz
along a path of length ``|v| dt``) clears most segments, and the rest go to
the arc's closest approach (:func:`formation.obstacles.arc_segment_min`,
exact up to its bisection), less :data:`SEGMENT_TOL`. An arc that keeps a
positive floor from every edge of a polygon it starts outside never enters it.

Standing still passes every segment (``R <= rho`` and the floor ``<= rho``),
so the filter's rescue ``short`` (``v = 0``) always has an answer against
walls and polygons, inside the barrier too.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formation.arcs import ends_bound
from formation.kinematics import Array, BoolArray, IntArray
from formation.obstacles import Obstacles, arc_segment_min, segment_distance
from formation.safety.along import floors
from formation.safety.params import FilterParams

__all__ = ["SEGMENT_TOL", "Walls", "walls_at", "walls_of"]

#: Taken off the closest approach an arc's law finds before comparing it with a floor [m]: the law is exact only
#: up to its bisection.
SEGMENT_TOL = 1e-9


class Walls(NamedTuple):
    """The segments ``seg`` (S, 4) ``(x0, y0, x1, y1)`` and, for one follower in each of b rows, the distances it
    must keep after the step ``R`` (b, S) and its floors along the step ``F`` (b, S)."""

    seg: Array
    R: Array
    F: Array

    def take(self, rows: IntArray) -> Walls:
        """The rows ``rows``."""
        return Walls(self.seg, self.R[rows], self.F[rows])

    def misses(self, e: Array) -> BoolArray:
        """Endpoints ``e`` (b, 3) closer than ``R`` to some segment (b,)."""
        return np.asarray((segment_distance(e[:, :2], self.seg[:, :2], self.seg[:, 2:]) < self.R).any(axis=1))

    def lower(self, q: Array, w: Array, e: Array, dt: float) -> Array:
        """A lower bound (b, S) of each arc's distance to each segment over the step: from ``q`` (b, 3) holding
        ``w`` (b, 2) to ``e`` (b, 3).

        The ends' bound where it is at or above the floor ``F``, the arcs' law less :data:`SEGMENT_TOL`
        elsewhere.
        """
        a, b = self.seg[:, :2], self.seg[:, 2:]
        d0 = segment_distance(q[:, :2], a, b)
        d1 = segment_distance(e[:, :2], a, b)
        low = ends_bound(d0, d1, np.abs(w[:, 0])[:, None], dt)
        rows, k = np.nonzero(low < self.F)
        if rows.size:
            d, _ = arc_segment_min(q[rows], w[rows], dt, a[k], b[k])
            low[rows, k] = d - SEGMENT_TOL
        return np.asarray(low)

    def clears(self, q: Array, w: Array, e: Array, dt: float) -> BoolArray:
        """Arcs (b,) that keep every segment's floor all along the step."""
        return np.asarray((self.lower(q, w, e, dt) >= self.F).all(axis=1))

    def passes(self, q: Array, w: Array, e: Array, dt: float) -> BoolArray:
        """Arcs (b,) ending ``R`` or more from every segment and keeping every floor along the step."""
        ok = ~self.misses(e)
        idx = np.flatnonzero(ok)
        if idx.size:
            ok[idx] = self.take(idx).clears(q[idx], w[idx], e[idx], dt)
        return ok

    def worst_margin(self, q: Array, w: Array, e: Array, dt: float) -> Array:
        """``min_s (lower_s - F_s)`` (b,): the arcs' law where the ends' bound is below the floor, the bound
        elsewhere (a lower bound of the margin either way)."""
        return np.asarray((self.lower(q, w, e, dt) - self.F).min(axis=1))


def walls_of(obs: Obstacles | None) -> Array | None:
    """Every wall and polygon edge of ``obs`` (S, 4); ``None`` without any."""
    if obs is None:
        return None
    seg, _ = obs.segments()
    return seg if len(seg) else None


def walls_at(seg: Array, p_i: Array, D: Array, params: FilterParams) -> Walls:
    """Follower control points ``p_i`` (b, 2) against the segments ``seg``: ``R`` and floors (b, S)."""
    rho = segment_distance(p_i, seg[:, :2], seg[:, 2:])
    s = D + params.obstacle_margin
    R = np.minimum(rho, params.required(rho, s))
    return Walls(seg, R, floors(rho, R, params.slack, D[:, None]))
