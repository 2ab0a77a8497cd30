"""The candidate inputs of the priority safety filter for followers whose nominal input fails.

:func:`correct` tries, in order, the smooth candidate (:func:`smooth_candidate`), the exact
fallback (:func:`formation.safety.discs.nearest_outside`, :func:`~formation.safety.discs.arc_to_point`)
and the rescues of :data:`RESCUES`, each tested against :class:`Above` (the robots a follower keeps
clear of); when none passes, the best effort. :mod:`formation.safety.filter` goes down the chain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.arcs import arc_min_bounds
from formation.comparators.projection import point_ahead, si_to_uni, uni_to_si
from formation.dynamics import Dynamics
from formation.kinematics import Array, BoolArray, IntArray
from formation.safety.along import clears_along
from formation.safety.discs import arc_to_point, nearest_outside
from formation.safety.params import DEFAULT_FILTER, FilterParams
from formation.safety.predict import endpoint_one, velocity_one
from formation.safety.qp import solve_qp2
from formation.safety.walls import Walls

__all__ = ["DASH", "ESCAPE", "FALLBACK", "NOMINAL", "RESCUES", "SHORT", "SMOOTH", "STAGES", "TURN", "Above",
           "correct", "misses", "smooth_candidate"]

#: Codes of :attr:`FilterState.stage`.
NOMINAL, SMOOTH, FALLBACK, ESCAPE, SHORT, DASH, TURN = 0, 1, 2, 3, 4, 5, 6
STAGES = ("nominal", "smooth", "fallback", "escape", "short", "dash", "turn")
#: The rescues tried in order when the fallback's arc comes too close inside the step: the nominal turn on the
#: spot (``v = 0``, stage ``turn``: standing still's path, so it passes where standing still does, and the
#: follower faces a new way next step), the escape (the arc to the nearest point outside the discs to where the
#: follower is), the nominal input shortened to half, a quarter, ..., 1/64 of it, then standing still (stage
#: ``short``), then straight ahead and straight back at 1, 2, 4, 8 and 16 times the fastest robot above (stage
#: ``dash``: a unicycle moves only along its heading, so against a robot coming at it sideways only a run at a
#: few times its speed clears).
RESCUES = ((TURN, 0.0), (ESCAPE, 1.0), *((SHORT, 0.5**k) for k in range(1, 7)), (SHORT, 0.0),
           *((DASH, sign * 2.0**k) for k in range(5) for sign in (1.0, -1.0)))


@dataclass(frozen=True)
class Above:
    """The robots above the followers being corrected (b of them, m robots above each).

    ``q`` (b, m, 3) poses now, ``P`` (b, m, 3) endpoints, ``V`` (b, m, 2)
    velocities over the step, ``R`` (b, m) required distances at the end,
    ``F`` (b, m) floors along the step; ``walls`` the walls and polygon edges
    they keep clear of (:mod:`formation.safety.walls`), if any.
    """

    q: Array
    P: Array
    V: Array
    R: Array
    F: Array
    walls: Walls | None = None

    def take(self, idx: IntArray) -> Above:
        """The rows ``idx``."""
        return Above(self.q[idx], self.P[idx], self.V[idx], self.R[idx], self.F[idx],
                     None if self.walls is None else self.walls.take(idx))

    def misses(self, e: Array) -> BoolArray:
        """Endpoints ``e`` (b, 3) closer than ``R`` to some robot above or some wall."""
        out = misses(e, self.P, self.R)
        return out if self.walls is None else out | self.walls.misses(e)

    def worst_margin(self, q: Array, w: Array, e: Array, dt: float) -> Array:
        """``min_j (lower_ij - F_ij)`` (b,) of followers at ``q`` holding ``w`` to ``e``: the law's bound on every
        pair (and every wall).

        NaN counts as ``-inf``.
        """
        m = self.F.shape[1]
        _, _, lower = arc_min_bounds(np.repeat(q[:, None], m, axis=1), np.repeat(w[:, None], m, axis=1), self.q,
                                     self.V, dt)
        g = np.where(np.isnan(lower - self.F), -np.inf, lower - self.F).min(axis=1)
        return np.asarray(g if self.walls is None else np.minimum(g, self.walls.worst_margin(q, w, e, dt)))

    def passes(self, q: Array, w: Array, e: Array, dt: float) -> BoolArray:
        """Followers at ``q`` (b, 3) holding ``w`` (b, 2) to ``e`` (b, 3): ``R_ij`` at the end, floors along."""
        ok = ~self.misses(e)
        idx = np.flatnonzero(ok)
        if idx.size:
            ok[idx] = clears_along(q[idx], w[idx], e[idx], self.q[idx], self.V[idx], self.P[idx], self.F[idx], dt)
        if self.walls is not None and (idx := np.flatnonzero(ok)).size:
            ok[idx] = self.walls.take(idx).clears(q[idx], w[idx], e[idx], dt)
        return ok


def misses(e: Array, above: Array, R: Array) -> BoolArray:
    """Endpoints ``e`` (b, 3) closer than ``R`` (b, m) to some robot above (b, m, 3)."""
    d = e[:, None, :2] - above[..., :2]
    return np.asarray((np.hypot(d[..., 0], d[..., 1]) < R).any(axis=1))


def correct(dyn: Dynamics, dt: float, params: FilterParams, q: Array, x: Array, u_nom: Array, e_nom: Array,
             above: Above, v_max: Array, omega_max: Array
             ) -> tuple[Array, Array, Array, IntArray, BoolArray]:
    """Inputs, endpoints, velocities, stages and misses of followers whose nominal input fails (b of them)."""
    u_s, ok = smooth_candidate(q, u_nom, above.P, above.R, dt, params)
    e = np.empty_like(e_nom)
    u = np.empty_like(u_nom)
    w = np.empty_like(u_nom)
    idx = np.flatnonzero(ok)
    if idx.size:
        e_s = endpoint_one(dyn, x[idx], u_s[idx], v_max[idx], omega_max[idx], dt)
        w_s = velocity_one(dyn, x[idx], u_s[idx], v_max[idx], omega_max[idx], dt)
        passed = above.take(idx).passes(q[idx], w_s, e_s, dt)
        ok[idx[~passed]] = False
        idx = idx[passed]
        u[idx], e[idx], w[idx] = u_s[idx], e_s[passed], w_s[passed]
    fb = np.flatnonzero(~ok)
    miss = np.zeros(len(q), dtype=bool)
    if fb.size:
        target = nearest_outside(e_nom[fb, :2], above.P[fb, :, :2], above.R[fb] + params.tol, toward=q[fb, :2])
        u[fb] = arc_to_point(q[fb], target, dt)
        e[fb] = endpoint_one(dyn, x[fb], u[fb], v_max[fb], omega_max[fb], dt)
        w[fb] = velocity_one(dyn, x[fb], u[fb], v_max[fb], omega_max[fb], dt)
        miss[fb] = ~above.take(fb).passes(q[fb], w[fb], e[fb], dt)
    stage = np.where(ok, SMOOTH, FALLBACK).astype(np.int8)
    rest = np.flatnonzero(miss)
    tried = [(FALLBACK, u[rest], e[rest], w[rest])]  # for the best effort, when nothing passes
    for kind, frac in RESCUES:  # the fallback's arc comes too close inside the step
        if rest.size == 0:
            break
        u_c = _rescue(kind, frac, q[rest], u_nom[rest], e_nom[rest], above.take(rest), params.tol, dt)
        e_c = endpoint_one(dyn, x[rest], u_c, v_max[rest], omega_max[rest], dt)
        w_c = velocity_one(dyn, x[rest], u_c, v_max[rest], omega_max[rest], dt)
        passed = above.take(rest).passes(q[rest], w_c, e_c, dt)
        won = rest[passed]
        u[won], e[won], w[won], stage[won], miss[won] = u_c[passed], e_c[passed], w_c[passed], kind, False
        tried = [(k, uu[~passed], ee[~passed], ww[~passed]) for k, uu, ee, ww in tried]
        tried.append((kind, u_c[~passed], e_c[~passed], w_c[~passed]))
        rest = rest[~passed]
    if rest.size:  # none passes: of those keeping every R_ij at the end, the one whose arc comes least below
        near = above.take(rest)  # its floors (still unmet; the fallback always keeps them without limits)
        best = np.full(rest.size, -np.inf)
        for kind, u_c, e_c, w_c in tried:
            margin = np.full(rest.size, -np.inf)
            keep = np.flatnonzero(~near.misses(e_c))  # the law only for those keeping every R_ij at the end
            if keep.size:
                margin[keep] = near.take(keep).worst_margin(q[rest[keep]], w_c[keep], e_c[keep], dt)
            better = margin > best
            k = rest[better]
            u[k], e[k], w[k], stage[k] = u_c[better], e_c[better], w_c[better], kind
            best[better] = margin[better]
    return u, e, w, stage, miss


def _rescue(kind: int, frac: float, q: Array, u_nom: Array, e_nom: Array, above: Above, tol: float,
            dt: float) -> Array:
    """The input of one rescue of :data:`RESCUES` for followers at ``q`` (b, 3)."""
    if kind == ESCAPE:  # the nearest point outside the discs to where the follower is
        target = nearest_outside(q[:, :2], above.P[..., :2], above.R + tol, toward=e_nom[:, :2])
        return arc_to_point(q, target, dt)
    if kind == SHORT:  # the nominal input, shortened (0: stand still)
        return u_nom * frac
    if kind == TURN:  # the nominal turn on the spot
        u_c = np.zeros_like(u_nom)
        u_c[:, 1] = u_nom[:, 1]
        return u_c
    u_c = np.zeros_like(u_nom)  # DASH: straight, frac times the fastest speed in play
    u_c[:, 0] = frac * np.abs(above.V[..., 0]).max(axis=1)
    return u_c


def smooth_candidate(q: Array, u_nom: Array, above: Array, R: Array, dt: float,
                     params: FilterParams = DEFAULT_FILTER) -> tuple[Array, BoolArray]:
    """The smooth candidate of followers at poses ``q`` (b, 3) against robots above at ``above`` (b, m, 3).

    The point ``p~ = p + L e(theta)`` moves as a single integrator with
    velocity ``w`` (:mod:`formation.comparators.projection`). The control
    point is within ``L`` of it, so a point ahead outside the disc
    ``(p_j+, R_j + L)`` around robot ``j``'s predicted control point puts the
    control point outside ``(p_j+, R_j)``. That distance after the step is
    linearised at ``p~``: with ``n_j = (p~ - p_j+) / |p~ - p_j+|``,
    ``n_j . (p~ + w dt - p_j+) >= R_j + L``, a half-plane outside the disc.
    The QP ``min |w - w_nom|^2`` over these half-planes
    (:func:`formation.safety.qp.solve_qp2`) gives ``w``, mapped back to
    ``(v, omega)``. (Against the robots' points ahead with ``R_j`` instead,
    the candidate's exact endpoint failed twice as often: a pair whose
    control points are ``2L`` apart from where the points ahead say.)

    Returns
    -------
    u : (b, 2)
        The candidate (``u_nom`` where the QP is infeasible).
    ok : bool (b,)
        The QP is feasible and the candidate is within ``max_turn_change``
        and ``max_speed_change`` of ``u_nom``. (Its exact endpoint is checked
        by the caller.)
    """
    L = params.L
    w0 = uni_to_si(q, u_nom, L)
    here = point_ahead(q, L)
    diff = here[:, None, :] - above[..., :2]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    e = np.stack([np.cos(q[:, 2]), np.sin(q[:, 2])], axis=-1)
    n = np.where((dist > 1e-12)[..., None], diff / np.maximum(dist, 1e-12)[..., None], e[:, None, :])
    w, feasible = solve_qp2(w0, n, (R + L - dist) / dt)
    u = np.where(feasible[:, None], si_to_uni(q, np.where(feasible[:, None], w, w0), L), u_nom)
    change = np.abs(u - u_nom) * dt
    ok = feasible & (change[:, 0] <= params.max_speed_change) & (change[:, 1] <= params.max_turn_change)
    return u, ok

