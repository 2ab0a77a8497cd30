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
"""

from __future__ import annotations

import math

from numba import njit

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
def _settle(b: int, i: int, j: int, p: int, t: float, X: int, Y: int, xy, min_d, t_min, lz) -> None:
    """Fold in pair ``p``'s candidate, if any (positions in rows ``X``, ``Y`` of ``xy``, time ``t``), and drop it."""
    if lz[p] > 0.0:
        _fold(b, i, j, math.hypot(xy[X, i] - xy[X, j], xy[Y, i] - xy[Y, j]), t, min_d, t_min)
        m = min_d[b, i, j]
        lz[p] = -(m * m)


@_inline
def _pair(b: int, i: int, j: int, p: int, settle: bool, t: float, t_prev: float, xy, cut2: float, rho, guard,
          min_d, t_min, lz, near, K: int) -> int:
    """The rest of pair ``(i, j)``'s step after the branch-free scan: ``rho``, the near list, the guard, a settle.

    Returns the near list's new length.
    """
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
        _settle(b, i, j, p, t_prev, X_PREV, Y_PREV, xy, min_d, t_min, lz)
        if not farther:
            _fold(b, i, j, r if r != math.inf else math.hypot(dx, dy), t, min_d, t_min)
            m = min_d[b, i, j]
            lz[p] = -(m * m)
    return K


@_inline
def observe_pairs(b: int, t: float, t_prev: float, x, cut: float, rho, guard, min_d, t_min, lz, xy, near) -> None:
    """``rho`` (N, N) of poses ``x`` (N, 3) and the pairs' part of ``Tally.observe`` at time ``t`` (module docstring).

    ``t_prev`` is the previous step's time (its candidates are settled at
    it). ``guard`` (N, N) is the collision guard of
    :func:`formation.engine._loop._events` (set to ``inf`` where a pair
    leaves the near list). ``min_d``, ``t_min`` (B, N, N) are the tally's;
    only their diagonal and upper triangle are kept up to date
    (:func:`settle_pairs` completes them). ``lz`` (N (N - 1) / 2,) and
    ``xy`` (5, N) are the pass's scratch, kept from step to step.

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
            K = _pair(b, 0, j, p0, work[0] == 1.0 or work[0] == 3.0, t, t_prev, xy, cut2, rho, guard, min_d, t_min,
                      lz, near, K)
        if todo:
            for i in range(1, j):
                w = work[i]
                if w != 0.0:
                    K = _pair(b, i, j, p0 + i, w == 1.0 or w == 3.0, t, t_prev, xy, cut2, rho, guard, min_d, t_min,
                              lz, near, K)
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
            _settle(b, i, j, p, t, X_NOW, Y_NOW, xy, min_d, t_min, lz)
            min_d[b, j, i] = min_d[b, i, j]
            t_min[b, j, i] = t_min[b, i, j]
            p += 1
