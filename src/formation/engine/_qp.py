"""The smooth candidate's QP in two variables for one follower (``formation.safety.qp.solve_qp2``).

numpy's ``solve_qp2`` evaluates every candidate of the active-set
enumeration, ``w0``, the ``m`` projections of ``w0`` onto the constraints'
lines and the ``m (m - 1) / 2`` vertices, and takes ``argmin`` of the costs
(``inf`` where infeasible): the smallest cost, the first index among equal
ones. That rule does not depend on the order the candidates are looked at
when it is kept as "the smallest (cost, index)", so :func:`solve_qp2`
gives the same candidate (and the same ``feasible``) while evaluating few:

* first the projections onto the :data:`NEAR` lines nearest to ``w0`` and
  their vertices (the answer, nearly always: the best cost is then small);
* then every candidate in numpy's order, each skipped where it cannot win:
  its cost above the best (or equal, with a larger index) once some
  candidate was feasible (``any_ok`` is then already true); a vertex
  ``(i, j)`` whose lines are both too far from ``w0`` without computing it
  (:func:`_reach`), and whole rows of vertices;
* a candidate's feasibility tries the constraints that rejected the latest
  candidates first (:func:`_failing`; an infeasible QP must reject all).

On the QPs of the benchmark's 100-robot lattice (3000 steps, ``m`` = 47
robots above on average) this took a QP from about 26 us to about 3 us
(docs/performance.md, "Many robots").
"""

from __future__ import annotations

import math

from numba import njit

from formation.engine._scalar import keep_nearest, maximum, out_of_reach, wins

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Lines looked at first (their projections and vertices).
NEAR = 8
#: Rows of the scratch ``q`` (4, N): ``|A_k|^2``, the distance of ``w0`` to line ``k``, the bound
#: :func:`_reach` and the indices of the :data:`NEAR` nearest lines.
Q_N2, Q_DIST, Q_REACH, Q_NEAR = 0, 1, 2, 3


@_inline
def _holds(wx: float, wy: float, A, b, k: int, tol: float) -> bool:
    """Constraint ``k`` at ``w``: ``A_k . w - b_k >= -tol`` (numpy's ``slack >= -tol``)."""
    return (wx * A[k, 0] + wy * A[k, 1]) - b[k] >= -tol


@_inline
def _failing(wx: float, wy: float, A, b, m: int, tol: float, h0: int, h1: int, h2: int) -> int:
    """``solve_qp2``'s ``feas`` of one candidate: -1 if feasible, else a constraint it breaks (``m``: not finite).

    The answer does not depend on the order, so the hints ``h0, h1, h2``
    (the constraints that rejected the latest candidates, -1: none) are
    tried first: where the QP is infeasible, every candidate must be
    rejected, and a few constraints whose half-planes do not meet reject
    nearly all of them.
    """
    if not (math.isfinite(wx) and math.isfinite(wy)):
        return m
    if h0 >= 0 and not _holds(wx, wy, A, b, h0, tol):
        return h0
    if h1 >= 0 and not _holds(wx, wy, A, b, h1, tol):
        return h1
    if h2 >= 0 and not _holds(wx, wy, A, b, h2, tol):
        return h2
    for k in range(m):
        if not _holds(wx, wy, A, b, k, tol):
            return k
    return -1


@_inline
def _reach(dist: float, w0n: float) -> float:
    """A lower bound on ``|w - w0|`` for every computed vertex ``w`` on a line ``dist`` from ``w0`` (``|w0| = w0n``).

    A vertex that passes ``good`` (``|det| > 1e-12 |A_i| |A_j|``) is
    computed within ``5.4e-4 (beta_i + beta_j)`` of both its lines
    (``beta = |b| / |A|``: the rounding of its numerators and of ``det``,
    over ``|det|``), and ``beta <= dist + |w0|``; so it is at least
    ``max(dist_i, dist_j) (1 - 1.08e-3) - 1.08e-3 |w0|`` from ``w0``. The
    ``2e-3`` here also covers the rounding of ``dist`` and of this bound.
    """
    return dist * (1.0 - 2e-3) - 2e-3 * (1.0 + w0n)


@_inline
def _projection(w0x: float, w0y: float, a0: float, a1: float, bk: float, n2: float) -> tuple[float, float, float]:
    """``w0`` projected onto the line ``a . w = bk`` (``n2 = |a|^2``), and its cost.

    (Scalars, not the arrays: an array bound to an inlined function's
    parameter costs a reference-count call in the loop.)
    """
    if n2 > 0.0:
        step = (bk - (a0 * w0x + a1 * w0y)) / n2
    else:
        step = math.nan
    wx = w0x + step * a0
    wy = w0y + step * a1
    dx = wx - w0x
    dy = wy - w0y
    return wx, wy, dx * dx + dy * dy


@_inline
def _vertex(w0x: float, w0y: float, ai0: float, ai1: float, bi: float, n2i: float, aj0: float, aj1: float, bj: float,
            n2j: float) -> tuple[float, float, float]:
    """The vertex of lines ``i < j`` (NaN where ``det`` is too small), and its cost (scalars: :func:`_projection`)."""
    det = ai0 * aj1 - ai1 * aj0
    good = abs(det) > 1e-12 * math.sqrt(n2i * n2j)
    inv = 1.0 / det if good else math.nan
    wx = (bi * aj1 - bj * ai1) * inv
    wy = (ai0 * bj - aj0 * bi) * inv
    dx = wx - w0x
    dy = wy - w0y
    return wx, wy, dx * dx + dy * dy


State = tuple[bool, float, int, float, float, int, int, int]


@_inline
def _after(kv: int, m: int, wx: float, wy: float, c: float, idx: int, st: State) -> State:
    """The state ``(any_ok, best_c, best_i, best_x, best_y, h0, h1, h2)`` after candidate ``idx``.

    ``kv`` is the candidate's :func:`_failing`.

    :func:`_failing` is called by the caller: inlined into another inlined
    function returning a tuple, its loop compiled five times slower.
    """
    any_ok, best_c, best_i, best_x, best_y, h0, h1, h2 = st
    if kv < 0:
        if wins(c, idx, best_c, best_i):
            return True, c, idx, wx, wy, h0, h1, h2
        return True, best_c, best_i, best_x, best_y, h0, h1, h2
    if kv < m and kv != h0:  # the new first hint
        return any_ok, best_c, best_i, best_x, best_y, kv, h0, h1 if kv != h1 else h2
    return st


@njit(cache=True, error_model="numpy")
def solve_qp2(w0x: float, w0y: float, A, b, q, m: int) -> tuple[float, float, bool]:
    """``formation.safety.qp.solve_qp2`` of one QP with ``m`` constraints (rows of ``A``, ``b``; module docstring).

    ``q`` (4, N) is scratch (:data:`Q_N2` ...). Candidate indices are
    numpy's: 0 for ``w0``, ``1 + k`` for the projection onto line ``k``,
    ``1 + m + p`` for the ``p``-th vertex in ``np.triu_indices`` order.
    Returns the solution and whether the QP is feasible (NaN, False if not).
    """
    mb = 0.0
    for k in range(m):
        mb = maximum(mb, abs(b[k]))
    w0n = math.hypot(w0x, w0y)
    scale = maximum(1.0, maximum(mb, w0n))
    tol = 1e-9 * scale
    for k in range(m):
        n2 = A[k, 0] * A[k, 0] + A[k, 1] * A[k, 1]
        q[Q_N2, k] = n2
        q[Q_DIST, k] = abs(b[k] - (A[k, 0] * w0x + A[k, 1] * w0y)) / math.sqrt(n2)
        q[Q_REACH, k] = _reach(q[Q_DIST, k], w0n)
    # the NEAR lines nearest to w0, by insertion into q[Q_NEAR] (sorted by distance)
    K = 0
    worst = math.inf
    for k in range(m):
        d = q[Q_DIST, k]
        if K < NEAR or d < worst:
            K, worst = keep_nearest(q, Q_DIST, Q_NEAR, NEAR, K, k, d)
    ok = _failing(w0x, w0y, A, b, m, tol, -1, -1, -1) < 0  # candidate 0: w0
    st = (ok, 0.0 if ok else math.inf, 0, w0x, w0y, -1, -1, -1)
    for a in range(K + m):  # the projections onto the nearest lines first, then all in numpy's order
        k = int(q[Q_NEAR, a]) if a < K else a - K
        wx, wy, c = _projection(w0x, w0y, A[k, 0], A[k, 1], b[k], q[Q_N2, k])
        if not st[0] or wins(c, 1 + k, st[1], st[2]):
            kv = _failing(wx, wy, A, b, m, tol, st[5], st[6], st[7])
            st = _after(kv, m, wx, wy, c, 1 + k, st)
    for a in range(K):  # the vertices of the nearest lines first
        for a2 in range(a + 1, K):
            i = min(int(q[Q_NEAR, a]), int(q[Q_NEAR, a2]))
            j = max(int(q[Q_NEAR, a]), int(q[Q_NEAR, a2]))
            wx, wy, c = _vertex(w0x, w0y, A[i, 0], A[i, 1], b[i], q[Q_N2, i], A[j, 0], A[j, 1], b[j], q[Q_N2, j])
            idx = 1 + m + i * m - i * (i + 1) // 2 + (j - i - 1)
            if not st[0] or wins(c, idx, st[1], st[2]):
                kv = _failing(wx, wy, A, b, m, tol, st[5], st[6], st[7])
                st = _after(kv, m, wx, wy, c, idx, st)
    idx = 1 + m
    for i in range(m):  # then all, in numpy's order, skipping what cannot win
        if st[0] and out_of_reach(q[Q_REACH, i], st[1]):
            idx += m - 1 - i
            continue
        ai0, ai1, bi, n2i = A[i, 0], A[i, 1], b[i], q[Q_N2, i]
        for j in range(i + 1, m):
            if not (st[0] and out_of_reach(q[Q_REACH, j], st[1])):
                wx, wy, c = _vertex(w0x, w0y, ai0, ai1, bi, n2i, A[j, 0], A[j, 1], b[j], q[Q_N2, j])
                if not st[0] or wins(c, idx, st[1], st[2]):
                    kv = _failing(wx, wy, A, b, m, tol, st[5], st[6], st[7])
                    st = _after(kv, m, wx, wy, c, idx, st)
            idx += 1
    any_ok, _, _, best_x, best_y, _, _, _ = st
    if not any_ok:
        return math.nan, math.nan, False
    return best_x, best_y, True
