"""The pairs of one scenario at one step: distances where a test can turn on them, the smallest lazily.

The numpy engine computes every pair's distance ``rho_ij = hypot(p_i - p_j)``
at every step (``Geometry.of``) and folds all of them into the tally's
smallest distance and its time (``Tally.observe``). A ``hypot`` costs about
ten times a squared distance ``d2 = dx * dx + dy * dy``, and the squared
distance alone decides most of what the loop does with a pair: it is far
above the conflict distance, or far above the pair's smallest distance so
far. :func:`observe_pairs` computes ``hypot`` only where ``d2`` cannot decide
(:func:`~formation.engine._scalar.beyond`, a relative slack of
:data:`~formation.engine._scalar.SLACK`), so every result is the numpy
engine's to the last bit:

* ``rho`` (N, N): the exact distance of every pair with the reference (row
  and column 0) and of every pair not surely farther than ``cut`` apart;
  ``+inf`` for the others (surely farther than ``cut``: conflicts and
  collisions compare ``rho`` with ``thr <= cut`` only; the filter and the
  supervisors compute the distance of such a pair themselves where they need
  it, :func:`distance`). ``cut = inf`` stores every distance. An entry is
  written only when it changes (most pairs stay ``inf``).
* The *near list* (``near``): the pairs not surely beyond ``cut``, grouped
  by robot (the larger index). Conflicts, collisions and the safety filter
  look at these pairs only (the filter, where every other pair is surely
  out of its reach). A pair that leaves the list gets the collision guard
  ``inf`` (what ``detect_events`` would keep for it: ``rho - thr > 0``).
* The tally: the smallest distance of a pair over the run is the smallest
  of its ``hypot`` values, and its time the first step that reaches it. A
  step whose ``d2`` is surely above the smallest so far cannot set either
  and is skipped. A step surely below it becomes the pair's *candidate*
  (its ``d2`` kept, no ``hypot``): the next step either replaces it (surely
  closer still: the candidate would have been overtaken), or settles it
  (folded in with ``hypot`` of the previous step's positions, kept in
  ``xy``, at the previous step's time: surely farther, or too close to call,
  when this step is folded in too). Folding is ``Tally.observe``'s rule
  (``t_min = t`` where ``rho < min_d``, then ``min_d = min(min_d, rho)``), in
  the order of the steps. :func:`settle_pairs` settles the candidates of the
  last step and copies the upper triangle to the lower one (``rho`` is
  symmetric to the last bit, and ``Tally.new`` starts both triangles alike).
  A pair closing in stores one float a step; one that keeps its distance or
  opens up, nothing.

The pass runs over the pairs ``i < j`` grouped by ``j`` (the lower
triangle's rows), ``p`` numbering them in that order, each row in two
loops: a branch-free one the compiler vectorises, then the few pairs it
marked (:func:`observe_pairs`).

That tally is the smallest distance *at the steps*
(``Tally.min_distance_at_steps``). The dips between the steps
(:mod:`formation.arc_tally`: a step's closest distance along the arcs more
than ``DIP`` below both its ends) are found by :func:`arc_pairs` after each
step, in two loops again: a branch-free one clears the pairs whose squared
distances at both ends are beyond their running minimum by half their
travel (then :func:`formation.arcs.ends_bound` clears them), with no square
root, and marks the others; those get, in turn,
:func:`formation.arcs.monotone` (a pair closing in or opening up), the
ends' bound and :func:`formation.arcs.taylor_bound` (robots in formation)
and, if none clears them, the arcs' law
(:func:`formation.engine._arcs.arc_min`). :func:`settle_arcs` folds the
dips into the minima at the steps. Which pairs reach the law does not
change the result (a pair a bound clears has no dip that could count), so
it may differ from the numpy engine's (whose running minimum lags behind
its queue).
"""

from __future__ import annotations

import math

from numba import njit

from formation import contract as ar  # the arcs' law's constants
from formation.engine._arcs import arc_min
from formation.engine._scalar import SLACK, TINY2

_inline = njit(inline="always", cache=True, error_model="numpy")

#: The lazy tally's scratch ``lz`` (N (N - 1) / 2,), one entry per pair i < j (grouped by j): the candidate's
#: squared distance (``> TINY2``: a candidate of the previous step), else ``-min_d ** 2`` (``<= 0``: none).
#: Its absolute value is the squared length to beat.
#: Rows of the pass's scratch ``xy`` (5, N): this step's x and y, the previous step's, and a row's marks.
X_NOW, Y_NOW, X_PREV, Y_PREV, WORK = 0, 1, 2, 3, 4
XY_ROWS = 5
#: Up to this many robots the pass takes every pair's ``hypot`` and folds it into the tally at once (``rho``
#: exact everywhere, no candidates): 3-8% faster than the lazy pass at N = 3 to 6, slower from 8 (measured).
DIRECT_UP_TO = 6
#: Rows of the arcs' scratch ``ct`` (11, N): the positions at the step's end, the headings at its start, and at
#: its start ``|v|``, the velocity ``v e(theta)``, its rate ``omega v e(theta)^perp``, ``|v omega|``, ``|v|
#: omega^2``; the marks of a row's pairs ``(i, j)`` (1: the branch-free test did not clear it).
X_END, Y_END, TH_START, SPEED, VX, VY, AX, AY, CURV, JERK, MARK = range(11)
CT_ROWS = 11


@_inline
def distance(x, i: int, j: int) -> float:
    """``rho_ij`` as ``Geometry.of`` computes it (``hypot(-a, -b)`` is ``hypot(a, b)``: either order)."""
    return math.hypot(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1])


@_inline
def start_pairs(b: int, min_d, rho, lz) -> None:
    """Set the scratch ``lz`` (N (N - 1) / 2,) from the tally's ``min_d[b]`` (no candidates), ``rho`` to ``inf``."""
    N = min_d.shape[1]
    p = 0
    for j in range(N):
        for i in range(N):
            rho[j, i] = math.inf
        for i in range(j):
            m = min_d[b, i, j]
            lz[p] = -(m * m)
            p += 1


@_inline
def _fold(b: int, i: int, j: int, r: float, t: float, min_d, t_min) -> None:
    """``Tally.observe`` of one pair (i, j) at distance ``r``."""
    if r < min_d[b, i, j]:
        t_min[b, i, j] = t
    min_d[b, i, j] = min(min_d[b, i, j], r)


@_inline
def _settle(b: int, i: int, j: int, p: int, t: float, X: int, Y: int, xy, steps, lz) -> None:
    """Fold in pair ``p``'s candidate, if any (positions in rows ``X``, ``Y`` of ``xy``, time ``t``), and drop it.

    ``steps`` is ``(min_d, t_min)``, the tally's minima at the steps and their times.
    """
    min_d, t_min = steps
    if lz[p] > 0.0:
        _fold(b, i, j, math.hypot(xy[X, i] - xy[X, j], xy[Y, i] - xy[Y, j]), t, min_d, t_min)
        m = min_d[b, i, j]
        lz[p] = -(m * m)


@_inline
def _pair(b: int, i: int, j: int, p: int, settle: bool, times, cut2: float, pw, steps, K: int) -> int:
    """The rest of pair ``(i, j)``'s step after the branch-free scan: ``rho``, the near list, the guard, a settle.

    ``times`` is ``(t, t_prev)``, ``pw`` the :class:`~formation.engine._frames.PairsWork`, ``steps`` the
    tally's ``(min_d, t_min)`` at the steps. Returns the near list's new length.
    """
    t, t_prev = times
    rho, guard, lz, xy, near = pw
    min_d, t_min = steps
    dx = xy[X_NOW, i] - xy[X_NOW, j]
    dy = xy[Y_NOW, i] - xy[Y_NOW, j]
    d2 = dx * dx + dy * dy
    close = not d2 > cut2
    if close:
        near[K] = i
        K += 1
    if i == 0 or close:
        r = math.hypot(dx, dy)
    else:
        r = math.inf
    if r != rho[j, i]:
        rho[j, i] = r
        rho[i, j] = r
        if not close:  # a pair of followers left the near list (rho became inf)
            guard[i, j] = math.inf
    if i == 0 and not close and guard[0, j] != math.inf:  # so did a pair with the reference
        guard[0, j] = math.inf
    if settle:  # settle the candidate; fold in a close call
        farther = d2 > abs(lz[p]) * (1.0 + SLACK) + TINY2
        _settle(b, i, j, p, t_prev, X_PREV, Y_PREV, xy, steps, lz)
        if not farther:
            _fold(b, i, j, r if r != math.inf else math.hypot(dx, dy), t, min_d, t_min)
            m = min_d[b, i, j]
            lz[p] = -(m * m)
    return K


@_inline
def observe_pairs(b: int, t: float, t_prev: float, x, cut: float, pw, tally) -> None:
    """``rho`` (N, N) of poses ``x`` (N, 3) and the pairs' part of ``Tally.observe`` at time ``t`` (module docstring).

    ``t_prev`` is the previous step's time (its candidates are settled at
    it). ``pw`` (:class:`formation.engine._frames.PairsWork`) holds ``rho``,
    ``guard`` (N, N), the collision guard of :func:`formation.engine._loop._events`
    (set to ``inf`` where a pair leaves the near list), ``lz`` (N (N - 1) / 2,)
    and ``xy`` (5, N), the pass's scratch, kept from step to step, and ``near``.
    ``tally`` is the tally's pack: of its ``min_distance_at_steps`` and
    ``t_min_distance_at_steps`` (B, N, N) only the diagonal and upper triangle
    are kept up to date (:func:`settle_pairs` completes them).

    Each row ``j`` is scanned twice: a branch-free loop (the compiler
    vectorises it) takes the common cases of the tally (skip, new
    candidate) and marks in ``xy[WORK]`` the pairs that need more (a
    candidate to settle or a close call, a pair within ``cut``, or one that
    just left it); then those, and the pair with the reference, get
    :func:`_pair`.

    ``near`` (N (N - 1) / 2 + N + 1,) gets the pairs not surely beyond
    ``cut`` (with the reference too), grouped by their larger index ``j``
    and in increasing ``i < j`` within a group: ``near[P + j]`` to
    ``near[P + j + 1]`` (``P = N (N - 1) / 2``) are the places in ``near``
    of robot ``j``'s near robots ``i < j``.
    """
    rho, guard, lz, xy, near = pw
    min_d, t_min = tally.min_distance_at_steps, tally.t_min_distance_at_steps
    steps = (min_d, t_min)
    times = (t, t_prev)
    N = x.shape[0]
    P = N * (N - 1) // 2
    cut2 = cut * cut * (1.0 + SLACK) + TINY2  # beyond(d2, cut), hoisted
    up = 1.0 + SLACK
    down = 1.0 - SLACK
    for i in range(N):
        rho[i, i] = 0.0
        _fold(b, i, i, 0.0, t, min_d, t_min)
        xy[X_PREV, i] = xy[X_NOW, i]
        xy[Y_PREV, i] = xy[Y_NOW, i]
        xy[X_NOW, i] = x[i, 0]
        xy[Y_NOW, i] = x[i, 1]
    xs = xy[X_NOW]
    ys = xy[Y_NOW]
    work = xy[WORK]
    p0 = 0
    K = 0
    if N <= DIRECT_UP_TO:  # a few robots: every pair's hypot, folded at once (measured faster there)
        for j in range(N):
            near[P + j] = K
            for i in range(j):
                dx = xs[i] - xs[j]
                dy = ys[i] - ys[j]
                r = math.hypot(dx, dy)
                rho[j, i] = r
                rho[i, j] = r
                if not dx * dx + dy * dy > cut2:
                    near[K] = i
                    K += 1
                elif guard[i, j] != math.inf:
                    guard[i, j] = math.inf
                _fold(b, i, j, r, t, min_d, t_min)
        near[P + N] = K
        return
    for j in range(N):
        near[P + j] = K
        xj = xs[j]
        yj = ys[j]
        rj = rho[j]
        todo = False
        for i in range(j):  # branch-free (an integer reduction: a float sum would not vectorise)
            dx = xs[i] - xj
            dy = ys[i] - yj
            d2 = dx * dx + dy * dy
            c = lz[p0 + i]
            lim2 = abs(c)
            farther = d2 > lim2 * up + TINY2  # surely farther than the smallest so far (or the candidate)
            closer = (d2 < lim2 * down - TINY2) & (d2 > TINY2)  # surely closer: the new candidate
            settle = (farther & (c > 0.0)) | (not (farther | closer))
            more = (not d2 > cut2) | (rj[i] != math.inf)
            w = (1.0 if settle else 0.0) + (2.0 if more else 0.0)
            work[i] = w
            todo = todo | (settle & (i > 0)) | (more & (i > 0))
            lz[p0 + i] = d2 if closer else c  # skipped, or the new candidate (the old one is overtaken)
        if j > 0:  # the pair with the reference (its rho is always exact)
            K = _pair(b, 0, j, p0, work[0] == 1.0 or work[0] == 3.0, times, cut2, pw, steps, K)
        if todo:
            for i in range(1, j):
                w = work[i]
                if w != 0.0:
                    K = _pair(b, i, j, p0 + i, w == 1.0 or w == 3.0, times, cut2, pw, steps, K)
        p0 += j
    near[P + N] = K


@_inline
def settle_pairs(b: int, t: float, min_d, t_min, lz, xy) -> None:
    """After the last pass (at time ``t``): fold in its candidates, copy the upper triangle of ``min_d[b]``,
    ``t_min[b]`` down."""
    N = min_d.shape[1]
    p = 0
    for j in range(N):
        for i in range(j):
            _settle(b, i, j, p, t, X_NOW, Y_NOW, xy, (min_d, t_min), lz)
            min_d[b, j, i] = min_d[b, i, j]
            t_min[b, j, i] = t_min[b, i, j]
            p += 1


@_inline
def start_arcs(x, mc, rk) -> None:
    """The arcs' pass before the first step: ``mc`` and ``rk`` (N (N - 1) / 2,), grouped by ``j`` as ``lz``.

    ``mc`` is a running minimum of each pair (at the steps, ``sqrt(d2)``, and
    its dips): at least its final ``min_distance`` (to the rounding the
    bounds' margin covers). ``rk`` is its ``d2`` at the next step's start.
    The dips themselves go into the tally's ``min_distance``,
    ``t_min_distance`` (``inf``, ``0`` from ``Tally.new``).
    """
    N = x.shape[0]
    p = 0
    for j in range(N):
        for i in range(j):
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            d2 = dx * dx + dy * dy
            mc[p] = math.sqrt(d2)
            rk[p] = d2
            p += 1


@njit(cache=True, error_model="numpy")
def _arc_min(qi, ui, qj, uj, dt, work):
    """:func:`formation.engine._arcs.arc_min` at the default tolerance, not inlined (one copy of the law).

    ``qi``, ``qj`` are the poses ``(x, y, theta)``, ``ui``, ``uj`` the inputs ``(v, omega)``.
    """
    return arc_min(qi, ui, qj, uj, dt, ar.TOL, work)


@_inline
def taylor_bound(d, dv, da, r0: float, w: float, curv: float, jerk: float, dt: float) -> float:
    """``formation.arcs.taylor_bound`` of one pair: ``d``, ``dv``, ``da`` the relative position, velocity and
    acceleration ``(x, y)``."""
    dx, dy = d
    dvx, dvy = dv
    dax, day = da
    d2 = dx * dx + dy * dy
    g2 = 2.0 * (dx * dvx + dy * dvy)
    h = (dvx * dvx + dvy * dvy) + (dx * dax + dy * day)
    low = min(d2, d2 + dt * (g2 + h * dt))
    if h > 0.0:
        ts = -0.5 * g2 / h
        if ts > 0.0 and ts < dt:
            low = min(low, d2 + ts * (g2 + h * ts))
    low = low - (3.0 * w * curv + (r0 + w * dt) * jerk) * (dt * dt * dt / 3.0)
    return math.sqrt(low) if low > 0.0 else 0.0


@_inline
def monotone(d, dv, da, r0: float, w: float, speed: float, curv: float, jerk: float, dt: float,
             scale: float) -> bool:
    """``formation.arcs.monotone`` of one pair: ``d``, ``dv``, ``da`` the relative position, velocity and
    acceleration ``(x, y)``."""
    dx, dy = d
    dvx, dvy = dv
    dax, day = da
    g = dx * dvx + dy * dvy
    g1 = (dvx * dvx + dvy * dvy) + (dx * dax + dy * day)
    reach = r0 + w * dt
    grow = (w * w + reach * curv) * dt
    bend = (3.0 * w * curv + reach * jerk) * (0.5 * dt * dt)
    margin = ar.SKIP_PAD * ((scale + r0) * (speed + curv * dt) + grow) + ar.TINY
    end = g + dt * g1
    falls = (g + grow < -margin) | ((g < -margin) & (end + bend < -margin))
    rises = (g - grow > margin) | ((g > margin) & (end - bend > margin))
    return falls | rises


@_inline
def _dip(b: int, i: int, j: int, p: int, st, paths, dips, mc, work) -> None:
    """The law on pair ``(i, j)``: a dip below both ends (``formation.arc_tally``) folded into ``min_c``, ``t_c``.

    ``st`` is ``(t, dt, pad, scale)``, ``paths`` ``(xs, ys, xe, ye, th, u)`` and ``dips`` ``(min_c, t_c)``
    (:func:`arc_pairs`).
    """
    t, dt, pad, _ = st
    xs, ys, xe, ye, th, u = paths
    min_c, t_c = dips
    d, tau, _, _ = _arc_min((xs[i], ys[i], th[i]), (u[i, 0], u[i, 1]), (xs[j], ys[j], th[j]), (u[j, 0], u[j, 1]), dt,
                            work)
    s0 = math.hypot(xs[i] - xs[j], ys[i] - ys[j])
    s1 = math.hypot(xe[i] - xe[j], ye[i] - ye[j])
    if d < min(s0, s1) - (ar.DIP + pad):
        when = t + tau
        if d < min_c[b, i, j] or (d == min_c[b, i, j] and when < t_c[b, i, j]):
            min_c[b, i, j] = d
            t_c[b, i, j] = when
        if d < mc[p]:
            mc[p] = d


@_inline
def _check(b: int, i: int, j: int, p: int, st, paths, ct, dips, mc, work) -> None:
    """A pair the squared test left: the running minimum, then :func:`monotone` (its first test alone, then
    in full), the ends' bound and :func:`taylor_bound`, then the law.

    ``st`` is ``(t, dt, pad, scale)``, ``paths`` ``(xs, ys, xe, ye, th, u)``, ``dips`` ``(min_c, t_c)``.
    """
    _, dt, pad, scale = st
    xs, ys, xe, ye, _, _ = paths
    dx = xe[i] - xe[j]
    dy = ye[i] - ye[j]
    r1 = math.sqrt(dx * dx + dy * dy)
    m = min(mc[p], r1)
    mc[p] = m
    dx0 = xs[i] - xs[j]
    dy0 = ys[i] - ys[j]
    dvx = ct[VX, i] - ct[VX, j]
    dvy = ct[VY, i] - ct[VY, j]
    s = ct[SPEED, i] + ct[SPEED, j]
    c = ct[CURV, i] + ct[CURV, j]
    g = dx0 * dvx + dy0 * dvy  # formation.arcs.monotone's first test, with |r| <= |dx| + |dy| and |r'| <= s
    reach = abs(dx0) + abs(dy0)
    grow = (s * s + (reach + s * dt) * c) * dt
    margin = ar.SKIP_PAD * ((scale + reach) * (s + c * dt) + grow) + ar.TINY
    if g + grow < -margin or g - grow > margin:
        return
    dax = ct[AX, i] - ct[AX, j]
    day = ct[AY, i] - ct[AY, j]
    jk = ct[JERK, i] + ct[JERK, j]
    r0 = math.sqrt(dx0 * dx0 + dy0 * dy0)
    w = min(s, math.sqrt(dvx * dvx + dvy * dvy) + c * dt)  # formation.arcs.relative_speed
    if monotone((dx0, dy0), (dvx, dvy), (dax, day), r0, w, s, c, jk, dt, scale):
        return
    lb = 0.5 * ((r0 + r1) - w * dt)  # formation.arcs.ends_bound
    if lb >= m + pad and lb < math.inf:
        return
    low = max(lb, taylor_bound((dx0, dy0), (dvx, dvy), (dax, day), r0, w, c, jk, dt))
    if (low >= m + pad and low < math.inf) or low >= min(r0, r1) - ar.DIP:  # above the minimum, or no dip
        return
    _dip(b, i, j, p, st, paths, dips, mc, work)


@_inline
def arc_pairs(b: int, t: float, dt: float, x, u, e, aw, tally) -> None:
    """The dips of every pair along the step from ``t`` (``ArcTally.add`` of one scenario, folded at once).

    ``x`` (N, 3) are the poses at the step's end, ``u`` (N, 2) the inputs
    held over it, ``e`` (N, 2) the headings' unit vectors at ``t``
    (``_geometry``). ``aw`` (:class:`formation.engine._frames.ArcsWork`):
    ``xy`` holds the positions at ``t`` (rows ``X_NOW``, ``Y_NOW`` of this
    step's :func:`observe_pairs`), ``ct[TH_START]`` the headings, ``mc``,
    ``rk`` as :func:`start_arcs` says, ``work`` is the law's scratch
    (:func:`formation.engine._arcs.scratch`). The tally's ``min_distance``,
    ``t_min_distance`` (B, N, N) get the dips (upper triangle).

    The branch-free loop clears a pair whose squared distances at both ends
    are at least ``(m + pad + speed dt / 2)^2`` (``m`` its running minimum,
    ``speed = |v_i| + |v_j|``: then :func:`formation.arcs.ends_bound` clears
    it), with no square root, for the many pairs far from theirs.
    """
    xy, ct, mc, rk, work = aw
    min_c, t_c = tally.min_distance, tally.t_min_distance
    N = x.shape[0]
    xs = xy[X_NOW]
    ys = xy[Y_NOW]
    xe = ct[X_END]
    ye = ct[Y_END]
    th = ct[TH_START]
    sp = ct[SPEED]
    mark = ct[MARK]
    cmax = 0.0
    vmax = 0.0
    for i in range(N):
        v = u[i, 0]
        w = u[i, 1]
        xe[i] = x[i, 0]
        ye[i] = x[i, 1]
        sp[i] = abs(v)
        vxi = v * e[i, 0]
        vyi = v * e[i, 1]
        ct[VX, i] = vxi
        ct[VY, i] = vyi
        ct[AX, i] = -w * vyi
        ct[AY, i] = w * vxi
        ct[CURV, i] = abs(v * w)
        ct[JERK, i] = abs(v) * w * w
        cmax = max(cmax, abs(xs[i]), abs(ys[i]))
        vmax = max(vmax, sp[i])
    scale = cmax + 2.0 * vmax * dt
    pad = ar.SKIP_PAD * scale + ar.TINY  # formation.arcs.skip_margin
    st = (t, dt, pad, scale)
    paths = (xs, ys, xe, ye, th, u)
    dips = (min_c, t_c)
    up = 1.0 + SLACK
    p0 = 0
    for j in range(N):
        xj = xe[j]
        yj = ye[j]
        sj = sp[j]
        todo = False
        for i in range(j):  # branch-free: both ends surely beyond the running minimum plus half the travel
            dx = xe[i] - xj
            dy = ye[i] - yj
            d2 = dx * dx + dy * dy
            d20 = rk[p0 + i]
            rk[p0 + i] = d2  # the next step's start
            half = (mc[p0 + i] + pad) + 0.5 * (sp[i] + sj) * dt
            h2 = half * half * up + TINY2
            need = not ((d20 >= h2) & (d2 >= h2))
            mark[i] = 1.0 if need else 0.0
            todo = todo | need
        if todo:
            for i in range(j):
                if mark[i] != 0.0:
                    _check(b, i, j, p0 + i, st, paths, ct, dips, mc, work)
        p0 += j


@_inline
def settle_arcs(b: int, tally) -> None:
    """After :func:`settle_pairs`: the tally's ``min_distance[b]``, ``t_min_distance[b]`` become the steps' minima
    (``min_distance_at_steps``) with the dips, in both triangles.

    The least distance, then the earliest time (``formation.arc_tally.ArcTally.finish``).
    """
    min_d, t_min = tally.min_distance_at_steps, tally.t_min_distance_at_steps
    min_c, t_c = tally.min_distance, tally.t_min_distance
    N = min_c.shape[1]
    for j in range(N):
        min_c[b, j, j] = min_d[b, j, j]
        t_c[b, j, j] = t_min[b, j, j]
        for i in range(j):
            d, t = min_d[b, i, j], t_min[b, i, j]
            dc, tc = min_c[b, i, j], t_c[b, i, j]
            if dc < d or (dc == d and tc < t):
                d, t = dc, tc
            min_c[b, i, j] = d
            t_c[b, i, j] = t
            min_c[b, j, i] = d
            t_c[b, j, i] = t
