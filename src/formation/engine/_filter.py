"""The priority safety filter of one scenario at one step (:class:`formation.safety.SafetyFilter`).

:func:`filter_step` mirrors :func:`formation.safety.filter.filter_inputs` for
the ``unicycle`` robot by robot, down the priority chain: the nominal
endpoints (``endpoints``), the required distances (``FilterParams.required``),
the smooth candidate (:func:`smooth_candidate`: ``smooth_candidate`` and
``solve_qp2``, :mod:`formation.engine._qp`) and the exact
fallback (:func:`~formation.engine._discs.nearest_outside`, :func:`arc_to_point`:
:mod:`formation.safety.discs`). Every candidate is evaluated with the numpy
code's operations in its order, and ``argmin`` is "the first of the
smallest", so the chosen inputs are the numpy filter's to the last bit.

``fp`` is the scenario's :class:`~formation.safety.FilterParams` pack
(:data:`formation.engine.layout.FilterPack`, its ``barrier`` ``2D + margin + 2 region``, the region resolved
on the numpy side);
``prediction`` is :data:`FILTERED` or :data:`PREVIOUS`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, objmode

from formation import contract as ar  # the arcs' law's constants
from formation.engine._along import below_floor, below_required, clears, clears_below, far_off, floor_of
from formation.engine._arcs import arc_min
from formation.engine._discs import nearest_outside
from formation.engine._far import FILTERED, PREVIOUS, far_apart
from formation.engine._frames import FilterWork, Geo
from formation.engine._pairs import distance
from formation.engine._qp import solve_qp2
from formation.engine._scalar import arc_step, beyond, clip, maximum, sinc

_inline = njit(inline="always", cache=True, error_model="numpy")

#: The rescues of ``candidates.RESCUES``: the turn on the spot, the escape, 7 shortened inputs, 10 dashes.
N_RESCUES = 19



@njit(cache=True, error_model="numpy")
def arctan2(y: float, x: float) -> float:
    """``np.arctan2`` itself: numpy's loop (SIMD on some machines) differs from libm's ``atan2`` in the last bit."""
    with objmode(a="float64"):
        a = float(np.arctan2(np.float64(y), np.float64(x)))
    return a


@_inline
def endpoint(x: float, y: float, th: float, v: float, w: float, vmax: float, wmax: float,
             dt: float) -> tuple[float, float, float]:
    """``predict.endpoint_one`` of a follower: the actuator clip, then the exact arc."""
    return arc_step(x, y, th, clip(v, -vmax, vmax), clip(w, -wmax, wmax), dt)


@_inline
def misses(ex: float, ey: float, P, R, m: int) -> bool:
    """``candidates.misses``: the endpoint is closer than ``R[j]`` to some robot ``j < m`` at ``P[j]``.

    ``hypot`` only where the squared distance cannot tell (:func:`~formation.engine._scalar.beyond`).
    """
    for j in range(m):
        dx = ex - P[j, 0]
        dy = ey - P[j, 1]
        if not beyond(dx * dx + dy * dy, R[j]) and math.hypot(dx, dy) < R[j]:
            return True
    return False


@njit(cache=True, error_model="numpy")
def smooth_candidate(pose: tuple[float, float, float], vel0: tuple[float, float], m: int, dt: float,
                     guard: tuple[float, float, float], fw) -> tuple[float, float, bool]:
    """``formation.safety.candidates.smooth_candidate`` of one follower against the ``m`` discs ``(C, CR)``.

    ``pose`` the follower's ``(x, y, theta)``, ``vel0`` its nominal ``(v, omega)``,
    ``guard`` ``(L, max_speed_change, max_turn_change)`` (``FilterParams``');
    ``fw`` the :class:`~formation.engine._frames.FilterWork` (the ``m`` discs ``C``, ``CR``
    of :func:`discs`; ``A``, ``b``, ``q`` are scratch). Returns the candidate ``(v, omega)`` and
    whether it is accepted before its endpoint check.
    """
    qx, qy, th = pose
    v0, om0 = vel0
    P, R, A, b, q = fw.C, fw.CR, fw.A, fw.b, fw.q
    L, max_speed_change, max_turn_change = guard
    c = math.cos(th)
    s = math.sin(th)
    Lw = L * om0
    w0x = v0 * c + Lw * -s  # uni_to_si
    w0y = v0 * s + Lw * c
    hx = qx + L * c  # point_ahead
    hy = qy + L * s
    for k in range(m):
        dx = hx - P[k, 0]
        dy = hy - P[k, 1]
        dist = math.hypot(dx, dy)
        if dist > 1e-12:
            d = max(dist, 1e-12)
            A[k, 0] = dx / d
            A[k, 1] = dy / d
        else:
            A[k, 0] = c
            A[k, 1] = s
        b[k] = (R[k] + L - dist) / dt
    wx, wy, feasible = solve_qp2(w0x, w0y, A, b, q, m)
    if not feasible:
        return v0, om0, False
    v = c * wx + s * wy  # si_to_uni
    om = (c * wy - s * wx) / L
    ok = (abs(v - v0) * dt <= max_speed_change) and (abs(om - om0) * dt <= max_turn_change)
    return v, om, ok


@njit(cache=True, error_model="numpy")
def arc_to_point(qx: float, qy: float, th: float, px: float, py: float, dt: float) -> tuple[float, float]:
    """``formation.safety.discs.arc_to_point``: the ``(v, omega)`` whose one-step arc from ``q`` ends at ``p``."""
    c = math.cos(th)
    s = math.sin(th)
    d0 = px - qx
    d1 = py - qy
    dx = c * d0 + s * d1
    dy = c * d1 - s * d0
    ahead = dx >= 0.0
    a = arctan2(dy if ahead else -dy, abs(dx))
    chord = math.hypot(dx, dy) * (1.0 if ahead else -1.0)
    return chord / (dt * sinc(a)), 2.0 * a / dt


@_inline
def _moved(px: float, py: float, x, i: int) -> float:
    """An upper bound on ``|p - p_i|`` (its L1 norm, rounded up): how far robot ``i`` ends from where it is."""
    return (abs(px - x[i, 0]) + abs(py - x[i, 1])) * (1.0 + 1e-12)


@_inline
def misses_near(e: tuple[float, float], P, R, i: int, near, x, rho, reach: tuple[float, float],
                sk: tuple[float, float, bool], PR) -> bool:
    """:func:`misses` of follower ``i``'s endpoint ``e``, looking at its near list only where that is exact.

    A robot ``j < i`` off the list is farther than ``cut`` now; its endpoint
    ``P[j]`` is within ``up_to`` of it (the largest :func:`_moved` of the
    robots above), and ``e`` within :func:`_moved` of robot ``i``. Where
    ``cut`` less both exceeds ``R_j = s`` (``kappa = 1``, margins ``1e-12``,
    ``1e-9``), ``|e - P[j]| < R_j`` cannot hold for such a robot, nor for a robot
    below standing still off the list. ``e`` is ``(ex, ey)``, ``reach`` ``(cut, up_to)``,
    ``sk`` ``(s, kappa, below)``: ``below`` adds the followers below with ``PR[j] != 0``.
    """
    ex, ey = e
    cut, up_to = reach
    s, kappa, below = sk
    if kappa == 1.0 and cut * (1.0 - 1e-12) - _moved(ex, ey, x, i) - up_to > s * (1.0 + 1e-9) + 1e-300:
        P0 = x.shape[0] * (x.shape[0] - 1) // 2
        for k in range(near[P0 + i], near[P0 + i + 1]):
            j = near[k]
            dx = ex - P[j, 0]
            dy = ey - P[j, 1]
            if not beyond(dx * dx + dy * dy, R[j]) and math.hypot(dx, dy) < R[j]:
                return True
        return below and misses_below(e, x, rho, i, (s, kappa), True, PR)
    return misses(ex, ey, P, R, i) or (below and misses_below(e, x, rho, i, (s, kappa), False, PR))


@_inline
def misses_below(e: tuple[float, float], x, rho, i: int, sk: tuple[float, float], far: bool, PR) -> bool:
    """``candidates.misses`` against the followers below follower ``i`` that the chain keeps clear of
    (``PR[j] != 0``), standing still, at ``min(rho_ij, R_ij)``; with ``far`` only those nearer than the cut now
    (the others are farther than ``s`` from ``e``: :func:`misses_near`)."""
    ex, ey = e
    for j in range(i + 1, x.shape[0]):
        if PR[j] == 0.0 or (far and rho[i, j] == math.inf):
            continue
        Rj = below_required(x, rho, i, j, sk)
        dx = ex - x[j, 0]
        dy = ey - x[j, 1]
        if not beyond(dx * dx + dy * dy, Rj) and math.hypot(dx, dy) < Rj:
            return True
    return False


@_inline
def _velocity(u, i: int, vmax: float, wmax: float, out) -> None:
    """``predict.velocities`` of robot ``i`` (a unicycle holds its command: clipped, the reference's not)."""
    if i == 0:
        out[0, 0], out[0, 1] = u[0, 0], u[0, 1]
    else:
        out[i, 0], out[i, 1] = clip(u[i, 0], -vmax, vmax), clip(u[i, 1], -wmax, wmax)


@_inline
def _passes(x, i: int, e: tuple[float, float], vel: tuple[float, float], lim: tuple[float, float, float], fw, rho,
            near, ctx: tuple[float, float, float, float, float, float, bool], far: bool) -> bool:
    """``candidates.Above.passes``: the endpoint keeps every ``R_ij``, the arc every floor along the step.

    ``e`` the endpoint ``(ex, ey)``, ``vel`` the input ``(v, omega)``, ``lim``
    ``(vmax, wmax, dt)``, ``fw`` the :class:`~formation.engine._frames.FilterWork`,
    ``ctx`` ``(cut, up_to, s, kappa, slack, contact, below)`` (``below``: the followers below with
    ``fw.PR[j] != 0`` standing still too).
    """
    v, om = vel
    vmax, wmax, dt = lim
    cut, up_to, s, kappa, slack, contact, below = ctx
    if misses_near(e, fw.P, fw.R, i, near, x, rho, (cut, up_to), (s, kappa, below), fw.PR):
        return False
    held = (clip(v, -vmax, vmax), clip(om, -wmax, wmax))
    if not clears(x, i, e, held, fw, rho, (slack, contact), dt, near, far):
        return False
    return not below or clears_below(x, i, e, held, rho, (s, kappa), (slack, contact), dt, fw, far)


@_inline
def _fastest(V, i: int) -> float:
    """numpy's ``max_j |V_j|`` over the robots above (a maximum is exact in any order; a NaN wins)."""
    fastest = abs(V[0, 0])
    for j in range(1, i):
        fastest = maximum(fastest, abs(V[j, 0]))
    return fastest


@_inline
def discs(x, rho, i: int, fw, sk: tuple[float, float, bool]) -> int:
    """The discs follower ``i`` keeps out of at the end of the step, into ``fw.C``, ``fw.CR``; returns how many.

    The robots above (``P``, ``R``), then, with ``below`` (``sk`` ``(s, kappa, below)``), the followers below
    with ``fw.PR[j] != 0`` standing still at ``min(rho_ij, R_ij)``: ``filter._with_below``'s order.
    """
    s, kappa, below = sk
    P, R, C, CR, PR = fw.P, fw.R, fw.C, fw.CR, fw.PR
    for j in range(i):
        C[j, 0], C[j, 1], CR[j] = P[j, 0], P[j, 1], R[j]
    if not below:
        return i
    m = i
    for j in range(i + 1, x.shape[0]):
        if PR[j] != 0.0:
            C[m, 0], C[m, 1], CR[m] = x[j, 0], x[j, 1], below_required(x, rho, i, j, (s, kappa))
            m += 1
    return m


@_inline
def _candidate(c: int, x, i: int, vel0: tuple[float, float], fastest: float, fw, dt: float,
               m: int) -> tuple[float, float]:
    """Rescue ``c`` of ``RESCUES``: 0 turn, 1 escape, 2-8 short, 9-18 dash (+-1, 2, 4, 8, 16 times ``fastest``).

    ``vel0`` the nominal ``(v, omega)``; ``fw`` the :class:`~formation.engine._frames.FilterWork` (its
    ``m`` discs ``C``, radii ``b``: :func:`discs`, ``tol`` added).
    """
    v0, om0 = vel0
    E, C, b, q = fw.E, fw.C, fw.b, fw.q
    if c == 0:  # TURN: the nominal turn on the spot
        return 0.0, om0
    if c == 1:  # ESCAPE
        tx, ty = nearest_outside(x[i, 0], x[i, 1], C, b, m, E[i, 0], E[i, 1], q)
        return arc_to_point(x[i, 0], x[i, 1], x[i, 2], tx, ty, dt)
    if c < 9:  # SHORT
        frac = 0.5 ** (c - 1) if c < 8 else 0.0
        return v0 * frac, om0 * frac
    k = 2.0 ** ((c - 9) // 2)
    return (k if c % 2 == 1 else -k) * fastest, 0.0


@_inline
def _worst_margin(x, i: int, vel: tuple[float, float], fw, rho, floors: tuple[float, float], dt: float,
                  low: tuple[float, float, bool]) -> float:
    """``candidates.Above.worst_margin``: ``min_j (lower_ij - F_ij)`` over every robot above (and below, standing
    still, with ``low`` ``(s, kappa, below)``'s ``below``), NaN as ``-inf``.

    ``vel`` the held ``(v, omega)``, ``fw`` the :class:`~formation.engine._frames.FilterWork` (the followers
    below with ``PR[j] != 0``), ``floors`` ``(slack, contact)``.
    """
    v, om = vel
    V, R, work = fw.V, fw.R, fw.work
    slack, contact = floors
    s, kappa, below = low
    worst = math.inf
    for j in range(x.shape[0] if below else i):
        if j == i or (j > i and fw.PR[j] == 0.0):
            continue
        if j < i:
            _, _, lower, _ = arc_min((x[i, 0], x[i, 1], x[i, 2]), (v, om), (x[j, 0], x[j, 1], x[j, 2]),
                                     (V[j, 0], V[j, 1]), dt, ar.TOL, work)
            g = lower - floor_of(x, rho, R, i, j, slack, contact)
        else:
            _, _, lower, _ = arc_min((x[i, 0], x[i, 1], x[i, 2]), (v, om), (x[j, 0], x[j, 1], x[j, 2]), (0.0, 0.0),
                                     dt, ar.TOL, work)
            g = lower - below_floor(x, rho, i, j, (s, kappa), floors)
        if g != g:
            g = -math.inf
        if g < worst:
            worst = g
    return worst


@njit(cache=True, error_model="numpy")
def _best_effort(x, i: int, velf: tuple[float, float], vel0: tuple[float, float], lim: tuple[float, float, float],
                 fw, rho, floors: tuple[float, float, float, float, bool], m: int) -> tuple[float, float]:
    """When no candidate passes: of the fallback ``velf = (vf, omf)`` and the rescues keeping every ``R_ij`` at the
    end, the one whose arc comes least below its floors (the fallback if none of them does).

    ``vel0`` the nominal ``(v, omega)``, ``lim`` ``(vmax, wmax, dt)``, ``fw`` the
    :class:`~formation.engine._frames.FilterWork` (its ``m`` discs: :func:`discs`), ``floors``
    ``(slack, contact, s, kappa, below)``.
    """
    vf, omf = velf
    vmax, wmax, dt = lim
    slack, contact, s, kappa, below = floors
    low = (s, kappa, below)
    P, R = fw.P, fw.R
    fastest = _fastest(fw.V, i)
    best_v, best_om = vf, omf
    ex, ey, _ = endpoint(x[i, 0], x[i, 1], x[i, 2], vf, omf, vmax, wmax, dt)
    best = -math.inf
    if not (misses(ex, ey, P, R, i) or (below and misses_below((ex, ey), x, rho, i, (s, kappa), False, fw.PR))):
        best = _worst_margin(x, i, (clip(vf, -vmax, vmax), clip(omf, -wmax, wmax)), fw, rho, (slack, contact), dt,
                             low)
    for c in range(N_RESCUES):
        v, om = _candidate(c, x, i, vel0, fastest, fw, dt, m)
        ex, ey, _ = endpoint(x[i, 0], x[i, 1], x[i, 2], v, om, vmax, wmax, dt)
        if misses(ex, ey, P, R, i) or (below and misses_below((ex, ey), x, rho, i, (s, kappa), False, fw.PR)):
            continue  # only those keeping every R_ij at the end
        g = _worst_margin(x, i, (clip(v, -vmax, vmax), clip(om, -wmax, wmax)), fw, rho, (slack, contact), dt, low)
        if g > best:
            best, best_v, best_om = g, v, om
    return best_v, best_om


@njit(cache=True, error_model="numpy")
def _rescue(x, i: int, vel0: tuple[float, float], lim: tuple[float, float, float], fw, rho, near,
            ctx: tuple[float, float, float, float, float, float, bool], far: bool,
            m: int) -> tuple[float, float, bool]:
    """``candidates.correct``'s rescues (``RESCUES``) in order: the first input that passes, and whether one did.

    ``fastest`` (:func:`_fastest`) is numpy's ``max_j |V_j|`` over the robots above, as ``candidates._rescue``
    takes it for the dash: a maximum is exact in any order.
    ``vel0`` the nominal ``(v, omega)``; ``lim``, ``fw``, ``ctx`` as :func:`_passes` takes them, ``m`` the
    number of discs (:func:`discs`).
    """
    v0, om0 = vel0
    vmax, wmax, dt = lim
    V = fw.V
    fastest = _fastest(V, i)
    for c in range(N_RESCUES):
        v, om = _candidate(c, x, i, vel0, fastest, fw, dt, m)
        ex, ey, _ = endpoint(x[i, 0], x[i, 1], x[i, 2], v, om, vmax, wmax, dt)
        if _passes(x, i, (ex, ey), (v, om), lim, fw, rho, near, ctx, far):
            return v, om, True
    return v0, om0, False


@_inline
def filter_step(g, u, vel_prev, sc, dt: float, prediction: int, fp, fw, active, cut: float) -> None:
    """``filter_inputs`` of one scenario: filter the nominal commands ``u`` (N, 2) in place.

    ``g`` the step's geometry: ``x`` (N, 3) poses, ``rho`` (N, N) distances
    (``inf`` where not stored) and ``near`` the near list of the pairs within
    ``cut`` (:mod:`formation.engine._pairs`); ``vel_prev`` (N, 2) last step's
    velocities (``Geometry.u_prev``), ``sc`` the scenario's plant values.
    ``fw`` (:class:`formation.engine._frames.FilterWork`) is scratch;
    ``active[i]`` says whether follower ``i``'s
    command was changed (any stage but nominal). Inlined into the time
    loop (a compiled call with array arguments costs reference-count
    atomics); the passes down the chain (:func:`_pass`, one compiled copy for this and :func:`_promote`) and the
    rarely needed stages are calls.

    ``FilterParams.clear_below``: ``"always"`` keeps every follower below in every test (``fw.PR`` all 1);
    ``"cornered"`` starts with none and, while a pass leaves a follower not yet kept clear of with no passing
    input (``fw.UM``), adds it and filters the nominal commands (``fw.U0``) again: ``filter_inputs``' passes.
    """
    x, rho, near = g.x, g.rho, g.near
    N = x.shape[0]
    s, kappa = fp.barrier, fp.kappa  # FilterParams.barrier: 2D + margin + 2 region
    if far_apart(x, u, vel_prev, rho, (sc.v_max, dt, prediction, fp.below_always), (s, kappa), cut, near):
        for i in range(N):
            active[i] = False
        return
    below = fp.below_always
    for i in range(N):
        fw.PR[i] = 1.0 if below else 0.0
        fw.U0[i, 0], fw.U0[i, 1] = u[i, 0], u[i, 1]
    while True:
        _pass(g, u, vel_prev, sc, (dt, cut), prediction, fp, fw, active, below)
        if not fp.below_cornered:
            break
        more = False
        for i in range(1, N):
            if fw.UM[i] != 0.0 and fw.PR[i] == 0.0:
                fw.PR[i] = 1.0
                more = True
        if not more:
            break
        below = True
        for i in range(N):
            u[i, 0], u[i, 1] = fw.U0[i, 0], fw.U0[i, 1]
    if below:
        for i in range(1, N):
            if fw.UM[i] != 0.0 and fw.PR[i] != 0.0:
                _promote(g, u, vel_prev, sc, dt, prediction, fp, fw, active)
                return


@njit(cache=True, error_model="numpy")
def _promote(g, u, vel_prev, sc, dt: float, prediction: int, fp, fw, active) -> None:
    """``filter._promote``: the followers still cornered while every robot above keeps clear of them standing
    (``fw.UM`` and ``fw.PR``) are filtered first, right below the reference, then the others in priority order.

    One pass on the robots renumbered in that order (``fw.O``: new place -> robot; poses, distances, commands,
    ``PR`` copied into ``fw.XP``, ``RP``, ``UP``, ``PRP``), every pair checked in full (no near list), then the
    commands put back if no follower is left without a passing input.
    """
    x, N = g.x, g.x.shape[0]
    O = fw.O
    O[0] = 0
    k = 1
    for i in range(1, N):
        if fw.UM[i] != 0.0 and fw.PR[i] != 0.0:
            O[k] = i
            k += 1
    for i in range(1, N):
        if not (fw.UM[i] != 0.0 and fw.PR[i] != 0.0):
            O[k] = i
            k += 1
    XP, RP = fw.XP, fw.RP
    for a in range(N):
        o = O[a]
        XP[a, 0], XP[a, 1], XP[a, 2] = x[o, 0], x[o, 1], x[o, 2]
        fw.UP[a, 0], fw.UP[a, 1] = fw.U0[o, 0], fw.U0[o, 1]
        fw.VP[a, 0], fw.VP[a, 1] = vel_prev[o, 0], vel_prev[o, 1]
        fw.PRP[a] = fw.PR[o]
    for a in range(N):
        RP[a, a] = 0.0
        for c in range(a):
            RP[a, c] = distance(XP, a, c)
            RP[c, a] = RP[a, c]
    gp = Geo(XP, g.e, g.en, g.vel, RP, g.vrr, g.vrr_vel, g.u_vr, g.near)
    fwp = FilterWork(fw.E, fw.P, fw.V, fw.R, fw.A, fw.b, fw.q, fw.work, fw.C, fw.CR, fw.PRP, fw.UMP, fw.UP, O, XP, RP,
                     fw.UP, fw.U0P, fw.VP, fw.PRP, fw.UMP, fw.AP)
    up = fw.U0P
    for a in range(N):
        up[a, 0], up[a, 1] = fw.UP[a, 0], fw.UP[a, 1]
    _pass(gp, up, fw.VP, sc, (dt, 0.0), prediction, fp, fwp, fw.AP, True)
    for a in range(N):
        if fw.UMP[a] != 0.0:
            return  # kept only if every follower has a passing input
    for a in range(N):
        o = O[a]
        u[o, 0], u[o, 1] = up[a, 0], up[a, 1]
        active[o] = fw.AP[a]
        fw.UM[o] = fw.UMP[a]


@njit(cache=True, error_model="numpy")
def _pass(g, u, vel_prev, sc, step: tuple[float, float], prediction: int, fp, fw, active, below: bool) -> None:
    """One pass of :func:`filter_step` down the chain (``filter._pass``): the followers below with
    ``fw.PR[j] != 0`` stand still in every test when ``below``; ``fw.UM[i]`` says which followers had no passing
    input. ``step`` is ``(dt, cut)``."""
    dt, cut = step
    x, rho, near = g.x, g.rho, g.near
    D, vmax, wmax = sc.D, sc.v_max, sc.omega_max
    E, P, V, R, b, q = fw.E, fw.P, fw.V, fw.R, fw.b, fw.q
    lim = (vmax, wmax, dt)
    N = x.shape[0]
    s = fp.barrier
    contact = 2.0 * D
    kappa = fp.kappa
    for i in range(N):  # the nominal endpoints (the reference's input unclipped)
        if i == 0:
            E[0, 0], E[0, 1], E[0, 2] = arc_step(x[0, 0], x[0, 1], x[0, 2], u[0, 0], u[0, 1], dt)
        else:
            E[i, 0], E[i, 1], E[i, 2] = endpoint(x[i, 0], x[i, 1], x[i, 2], u[i, 0], u[i, 1], vmax, wmax, dt)
        active[i] = False
        fw.UM[i] = 0.0
    ext = 0.0
    for i in range(N):
        if prediction == PREVIOUS and i > 0:
            P[i, 0], P[i, 1], P[i, 2] = endpoint(x[i, 0], x[i, 1], x[i, 2], vel_prev[i, 0], vel_prev[i, 1],
                                                 vmax, wmax, dt)
            _velocity(vel_prev, i, vmax, wmax, V)
        else:
            P[i, 0], P[i, 1], P[i, 2] = E[i, 0], E[i, 1], E[i, 2]
            _velocity(u, i, vmax, wmax, V)
        if kappa == 1.0:  # FilterParams.required
            R[i] = s
        ext = maximum(ext, abs(x[i, 0]) + abs(x[i, 1]))
    up_to = _moved(P[0, 0], P[0, 1], x, 0)  # the largest move of the robots above i (their P final)
    up_sp = abs(V[0, 0]) * dt  # and the longest arc
    for i in range(1, N):
        if kappa != 1.0:
            for j in range(i):
                r = rho[i, j]
                R[j] = s + (1.0 - kappa) * ((r if r != math.inf else distance(x, i, j)) - s)
        qx, qy, th = x[i, 0], x[i, 1], x[i, 2]
        v0, om0 = u[i, 0], u[i, 1]
        far = far_off(cut, abs(clip(v0, -vmax, vmax)) * dt + up_sp, s, ext, kappa)
        ctx = (cut, up_to, s, kappa, fp.slack, contact, below)
        if not _passes(x, i, (E[i, 0], E[i, 1]), (v0, om0), lim, fw, rho, near, ctx, far):
            m = discs(x, rho, i, fw, (s, kappa, below))
            v, om, ok = smooth_candidate((qx, qy, th), (v0, om0), m, dt,
                                         (fp.L, fp.max_speed_change, fp.max_turn_change), fw)
            if ok:
                ex, ey, _ = endpoint(qx, qy, th, v, om, vmax, wmax, dt)
                far = far_off(cut, abs(clip(v, -vmax, vmax)) * dt + up_sp, s, ext, kappa)
                ok = _passes(x, i, (ex, ey), (v, om), lim, fw, rho, near, ctx, far)
            if not ok:  # the exact fallback, aiming tol outside the discs
                for j in range(m):
                    b[j] = fw.CR[j] + fp.tol
                tx, ty = nearest_outside(E[i, 0], E[i, 1], fw.C, b, m, qx, qy, q)
                v, om = arc_to_point(qx, qy, th, tx, ty, dt)
                ex, ey, _ = endpoint(qx, qy, th, v, om, vmax, wmax, dt)
                far = far_off(cut, abs(clip(v, -vmax, vmax)) * dt + up_sp, s, ext, kappa)
                if not _passes(x, i, (ex, ey), (v, om), lim, fw, rho, near, ctx, far):
                    v1, om1, rescued = _rescue(x, i, (v0, om0), lim, fw, rho, near, ctx, False, m)
                    if rescued:
                        v, om = v1, om1
                    else:  # the best effort
                        v, om = _best_effort(x, i, (v, om), (v0, om0), lim, fw, rho,
                                             (fp.slack, contact, s, kappa, below), m)
                        fw.UM[i] = 1.0
            u[i, 0] = v
            u[i, 1] = om
            active[i] = True
            if prediction == FILTERED:
                P[i, 0], P[i, 1], P[i, 2] = endpoint(qx, qy, th, v, om, vmax, wmax, dt)
                _velocity(u, i, vmax, wmax, V)
        up_to = maximum(up_to, _moved(P[i, 0], P[i, 1], x, i))
        up_sp = maximum(up_sp, abs(V[i, 0]) * dt)
