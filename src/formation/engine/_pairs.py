"""The pairs of one scenario at one step: distances where a test can turn on them, the smallest lazily.

The numpy engine computes every pair's distance ``rho_ij = hypot(p_i - p_j)``
at every step (``Geometry.of``) and folds all of them into the tally's
smallest distance and its time (``Tally.observe``). A ``hypot`` costs about
ten times a squared distance ``d2 = dx * dx + dy * dy``, and the squared
distance alone decides most of what the loop does with a pair: it is far
above the conflict distance, or far above the pair's smallest distance so
far. :func:`observe_pairs` computes ``hypot`` only where ``d2`` cannot decide
(:func:`~formation.engine._scalar.beyond`: a relative slack of ``1e-9``), so
every result is the numpy engine's to the last bit:

* ``rho`` (N, N): the exact distance of every pair with the reference (row
  and column 0) and of every pair not surely farther than ``cut`` apart;
  ``+inf`` for the others (surely farther than ``cut``: conflicts and
  collisions compare ``rho`` with ``thr <= cut`` only; the filter and the
  supervisors compute the distance of such a pair themselves where they need
  it, :func:`distance`). ``cut = inf`` stores every distance.
* The tally: the smallest distance of a pair over the run is the smallest
  of its ``hypot`` values, and its time the first step that reaches it. A
  step whose ``d2`` is surely above the smallest so far cannot set either
  and is skipped. A step surely below it becomes the pair's *candidate*
  (``d2``, ``dx``, ``dy``, ``t`` kept, no ``hypot``): a later step surely
  below the candidate replaces it (the candidate would have been overtaken),
  a later step surely above it is skipped, and anything closer to call
  settles the candidate and the step with ``hypot`` in order
  (``Tally.observe``'s rule: ``t_min = t`` where ``rho < min_d``, then
  ``min_d = min(min_d, rho)``). :func:`settle_pairs` settles the candidates
  left at the end and copies the upper triangle to the lower one (``rho`` is
  symmetric to the last bit, and ``Tally.new`` starts both triangles alike).
"""

from __future__ import annotations

import math

from numba import njit

from formation.engine._scalar import SLACK, TINY2, beyond, short_of

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Rows of the lazy tally's scratch ``lz`` (4, N (N - 1) / 2), one column per pair i < j in row order:
#: the squared length to beat (the candidate's ``d2``, else ``min_d ** 2``), the candidate's ``dx``, ``dy``
#: and time (``NONE``: no candidate).
LIM2, CDX, CDY, CT = 0, 1, 2, 3
NONE = -1.0


@_inline
def distance(x, i: int, j: int) -> float:
    """``rho_ij`` as ``Geometry.of`` computes it (``hypot(-a, -b)`` is ``hypot(a, b)``: either order)."""
    return math.hypot(x[i, 0] - x[j, 0], x[i, 1] - x[j, 1])


@_inline
def start_pairs(b: int, min_d, lz) -> None:
    """Set the scratch ``lz`` (4, N (N - 1) / 2) from the tally's ``min_d[b]``: no candidates yet."""
    N = min_d.shape[1]
    p = 0
    for i in range(N):
        for j in range(i + 1, N):
            m = min_d[b, i, j]
            lz[LIM2, p] = m * m
            lz[CT, p] = NONE
            p += 1


@_inline
def _fold(b: int, i: int, j: int, r: float, t: float, min_d, t_min) -> None:
    """``Tally.observe`` of one pair (i, j) at distance ``r``."""
    if r < min_d[b, i, j]:
        t_min[b, i, j] = t
    min_d[b, i, j] = min(min_d[b, i, j], r)


@_inline
def _settle(b: int, i: int, j: int, p: int, min_d, t_min, lz) -> None:
    """Fold in pair ``p``'s candidate, if any, and drop it; the squared length to beat is then ``min_d ** 2``."""
    if lz[CT, p] != NONE:
        _fold(b, i, j, math.hypot(lz[CDX, p], lz[CDY, p]), lz[CT, p], min_d, t_min)
        lz[CT, p] = NONE
    m = min_d[b, i, j]
    lz[LIM2, p] = m * m


@_inline
def observe_pairs(b: int, t: float, x, cut: float, rho, min_d, t_min, lz) -> None:
    """``rho`` (N, N) of poses ``x`` (N, 3) and the pairs' part of ``Tally.observe`` at time ``t`` (module docstring).

    ``min_d``, ``t_min`` (B, N, N) are the tally's; only their diagonal and
    upper triangle are kept up to date (:func:`settle_pairs` completes them).
    """
    N = x.shape[0]
    for i in range(N):
        rho[i, i] = 0.0
        _fold(b, i, i, 0.0, t, min_d, t_min)
    p = 0
    for i in range(N):
        xi = x[i, 0]
        yi = x[i, 1]
        for j in range(i + 1, N):
            dx = xi - x[j, 0]
            dy = yi - x[j, 1]
            d2 = dx * dx + dy * dy
            if i == 0 or not beyond(d2, cut):
                r = math.hypot(dx, dy)
            else:
                r = math.inf
            rho[i, j] = r
            rho[j, i] = r
            lim2 = lz[LIM2, p]
            if not d2 > lim2 * (1.0 + SLACK) + TINY2:  # else surely farther than the smallest so far: skipped
                if short_of(d2, lim2):  # surely closer: the new candidate
                    lz[LIM2, p] = d2
                    lz[CDX, p] = dx
                    lz[CDY, p] = dy
                    lz[CT, p] = t
                else:  # too close to call: settle the candidate, then this step
                    _settle(b, i, j, p, min_d, t_min, lz)
                    _fold(b, i, j, r if r != math.inf else math.hypot(dx, dy), t, min_d, t_min)
                    m = min_d[b, i, j]
                    lz[LIM2, p] = m * m
            p += 1


@_inline
def settle_pairs(b: int, min_d, t_min, lz) -> None:
    """The end of the run: fold in the candidates left, copy the upper triangle of ``min_d[b]``, ``t_min[b]`` down."""
    N = min_d.shape[1]
    p = 0
    for i in range(N):
        for j in range(i + 1, N):
            _settle(b, i, j, p, min_d, t_min, lz)
            min_d[b, j, i] = min_d[b, i, j]
            t_min[b, j, i] = t_min[b, i, j]
            p += 1
