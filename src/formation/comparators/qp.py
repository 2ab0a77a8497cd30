"""The QPs of ``cbf``: barrier certificates as linear constraints and the batched box-QP solver.

Re-exported by :mod:`formation.comparators.cbf`, whose docstring states the
QP; :mod:`formation.comparators.variants` solves the same QPs per follower.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.kinematics import Array, BoolArray, IntArray

if TYPE_CHECKING:
    from formation.plant import Plant

__all__ = ["QPInfo", "barrier_constraints", "circle_constraints", "circles_at", "joint_constraints",
           "segment_constraints", "segments_of", "solve_box_qp",
           "solve_box_qp_qpsolvers"]


def _pairs(N: int) -> tuple[IntArray, IntArray]:
    i, j = np.triu_indices(N, k=1)
    return i, j


def barrier_constraints(
    p: Array, w_ref: Array, s: Array, gamma: float, class_k: str = "linear"
) -> tuple[Array, Array, Array]:
    """Certificates of all pairs as normalised linear constraints ``A w >= b``.

    Parameters
    ----------
    p : (B, N, 2)
        Points ahead (row 0 the reference).
    w_ref : (B, 2)
        The reference point's velocity (a constant: it does not cooperate).
    s : (B,)
        Safety distance.

    Returns
    -------
    A : (B, M, 2(N-1))
        One row per pair ``i < j`` (``M = N(N-1)/2``), acting on the stacked
        follower velocities ``(w_1x, w_1y, w_2x, ...)``; rows are
        ``2 (p_i - p_j) . (w_i - w_j) >= -alpha(h)`` divided by
        ``2 |p_i - p_j|`` (unit normals).
    b : (B, M)
    h : (B, M)
        ``|p_i - p_j|^2 - s^2``.
    """
    B, N = p.shape[:2]
    I, J = _pairs(N)
    e = p[:, I] - p[:, J]  # (B, M, 2)
    r = np.hypot(e[..., 0], e[..., 1])
    h = r * r - (s * s)[:, None]
    tiny = 1e-12
    n = np.where((r > tiny)[..., None], e / np.maximum(r, tiny)[..., None], np.array([1.0, 0.0]))
    alpha = gamma * h if class_k == "linear" else gamma * h**3
    M = len(I)
    full = np.zeros((B, M, N, 2))
    m = np.arange(M)
    full[:, m, I] = n
    full[:, m, J] = -n
    b = -alpha / (2.0 * np.maximum(r, tiny))
    # The reference's velocity is known: its part moves to the right-hand side.
    b = b - np.sum(full[:, :, 0] * w_ref[:, None, :], axis=-1)
    A = full[:, :, 1:].reshape(B, M, 2 * (N - 1))
    return A, b, h


def _point_rows(e: Array, velocity: Array, s: Array, gamma: float, class_k: str) -> tuple[Array, Array]:
    """Rows ``A w >= b`` of followers against points that do not cooperate: ``e`` (B, F, C, 2) each follower's
    point ahead less each point, ``velocity`` (..., C, 2) the points' velocities, ``s`` (B, C) the distances."""
    B, F, C = e.shape[:3]
    r = np.hypot(e[..., 0], e[..., 1])
    h = r * r - (s * s)[:, None]
    tiny = 1e-12
    n = np.where((r > tiny)[..., None], e / np.maximum(r, tiny)[..., None], np.array([1.0, 0.0]))
    alpha = gamma * h if class_k == "linear" else gamma * h**3
    b = -alpha / (2.0 * np.maximum(r, tiny)) + np.sum(n * velocity, axis=-1)  # the point's part: known
    A = np.zeros((B, F, C, F, 2))
    f = np.arange(F)
    A[:, f, :, f] = n.transpose(1, 0, 2, 3)  # (F, B, C, 2): row (i, c) acts on follower i
    return A.reshape(B, F * C, 2 * F), b.reshape(B, F * C)


def circle_constraints(p: Array, circles: Array, velocity: Array, s: Array, gamma: float,
                       class_k: str = "linear") -> tuple[Array, Array]:
    """Certificates of every follower against every circle, as rows ``A w >= b`` of the same QP.

    Parameters
    ----------
    p : (B, N, 2)
        Points ahead (row 0 the reference: no rows of its own).
    circles : (B, C, 2)
        The circles' centres now; ``velocity`` (C, 2) their constant velocities (they do not cooperate).
    s : (B, C)
        Safety distance of each follower's point ahead to each centre.

    Returns
    -------
    A : (B, (N-1) C, 2(N-1))
        Row ``(i, c)``: ``2 (p_i - c) . (w_i - v_c) >= -alpha(h)``, ``h = |p_i - c|^2 - s^2``, divided by
        ``2 |p_i - c|``, on follower ``i``'s velocity only.
    b : (B, (N-1) C)
    """
    return _point_rows(p[:, 1:, None, :] - circles[:, None], velocity, s, gamma, class_k)


def segment_constraints(p: Array, segments: Array, s: Array, gamma: float,
                        class_k: str = "linear") -> tuple[Array, Array]:
    """Certificates of every follower against every segment (walls, polygon edges), as rows ``A w >= b``.

    ``segments`` (S, 4) ``(x0, y0, x1, y1)``, standing still; ``s`` (B,) the distance each point ahead keeps.
    Row ``(i, k)`` is :func:`circle_constraints`' row for a still point at the segment's point closest to
    ``p_i``: ``h = dist(p_i, segment)^2 - s^2``, whose gradient in ``p_i`` is ``2 (p_i - c)`` (the squared
    distance to a convex set), so the row keeps ``h >= 0`` as the circle's row does. Returns
    ``A`` (B, (N-1) S, 2(N-1)) and ``b`` (B, (N-1) S).
    """
    a, d = segments[:, :2], segments[:, 2:] - segments[:, :2]
    dd = np.sum(d * d, axis=-1)
    w = p[:, 1:, None, :] - a  # (B, F, S, 2)
    tau = np.clip(np.sum(w * d, axis=-1) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    e = w - tau[..., None] * d
    S = len(segments)
    return _point_rows(e, np.zeros((S, 2)), np.broadcast_to(np.asarray(s, dtype=float)[:, None], (len(p), S)),
                       gamma, class_k)


def circles_at(plant: Plant, prm: Any, t: float) -> tuple[Array, Array, Array] | None:
    """The plant's circles for :func:`circle_constraints` at time ``t``: centres (B, C, 2), velocities (C, 2) and
    safety distances ``prm.circle_distance(D, d, r)`` (B, C); ``None`` without circles."""
    obs = plant.obstacles
    if obs is None or not len(obs.circles):
        return None
    centre = np.broadcast_to(obs.centres(t), (plant.B, len(obs.circles), 2))
    return centre, obs.velocity, prm.circle_distance(plant.D, plant.d, obs.circles[:, 2])


def segments_of(plant: Plant, prm: Any) -> tuple[Array, Array] | None:
    """The plant's walls and polygon edges for :func:`segment_constraints`: (S, 4) and the distance
    ``prm.circle_distance(D, d, 0)`` (B,); ``None`` without any."""
    obs = plant.obstacles
    if obs is None:
        return None
    seg, _ = obs.segments()
    if not len(seg):
        return None
    return seg, prm.circle_distance(plant.D, plant.d, np.zeros(1))[:, 0]


def joint_constraints(p: Array, w_ref: Array, s: Array, gamma: float, class_k: str,
                      circles: tuple[Array, Array, Array] | None = None,
                      segments: tuple[Array, Array] | None = None) -> tuple[Array, Array]:
    """The joint QP's rows ``A w >= b``: every pair (:func:`barrier_constraints`), then every follower against
    every circle (:func:`circle_constraints`; ``circles`` from :func:`circles_at`) and every segment
    (:func:`segment_constraints`; ``segments`` from :func:`segments_of`)."""
    A, b, _ = barrier_constraints(p, w_ref, s, gamma, class_k)
    parts_A, parts_b = [A], [b]
    if circles is not None:
        A_c, b_c = circle_constraints(p, circles[0], circles[1], circles[2], gamma, class_k)
        parts_A.append(A_c)
        parts_b.append(b_c)
    if segments is not None:
        A_s, b_s = segment_constraints(p, segments[0], segments[1], gamma, class_k)
        parts_A.append(A_s)
        parts_b.append(b_s)
    if len(parts_A) == 1:
        return A, b
    return np.concatenate(parts_A, axis=1), np.concatenate(parts_b, axis=1)


@dataclass(frozen=True, eq=False)
class QPInfo:
    """Diagnostics of a batched solve.

    ``active``: scenarios whose nominal violated a constraint (solved);
    ``iterations``: iterations of the active-set loop;
    ``converged``: per scenario, the KKT conditions hold to ``tol``.
    """

    active: BoolArray
    iterations: int
    converged: BoolArray = field(repr=False)


def _nnqp(G: Array, c: Array, max_iter: int, tol: float) -> tuple[Array, BoolArray, int]:
    """``min 1/2 lam' G lam - c' lam`` over ``lam >= 0``, batched (Lawson-Hanson).

    ``G`` (n, M, M) is positive semidefinite (``A A'``), ``c`` (n, M). The
    passive set grows by the most violated constraint (largest ``c - G lam``)
    and shrinks by interpolation steps that keep ``lam >= 0``. Each iteration
    is one batched linear solve; finished problems are frozen.
    """
    n, M = c.shape
    lam = np.zeros((n, M))
    P = np.zeros((n, M), dtype=bool)
    done = np.zeros(n, dtype=bool)
    eye = np.eye(M)
    ridge = 1e-13 * np.maximum(np.max(np.diagonal(G, axis1=1, axis2=2), axis=1), 1.0)
    it = 0
    for it in range(1, max_iter + 1):
        a = np.nonzero(~done)[0]
        if a.size == 0:
            it -= 1
            break
        Ga, ca, Pa, la = G[a], c[a], P[a], lam[a]
        both = Pa[:, :, None] & Pa[:, None, :]
        Gm = np.where(both, Ga, 0.0) + eye * np.where(Pa, ridge[a, None], 1.0)[:, None, :]
        s = np.linalg.solve(Gm, np.where(Pa, ca, 0.0)[..., None])[..., 0]
        s = np.where(Pa, s, 0.0)
        pos = np.all(~Pa | (s > 0.0), axis=1)
        # positive: accept, then add the most violated constraint or stop
        w = ca - np.einsum("nij,nj->ni", Ga, s)
        w_out = np.where(Pa, -np.inf, w)
        k = np.argmax(w_out, axis=1)
        wk = w_out[np.arange(a.size), k]
        add = pos & (wk > tol)
        fin = pos & ~(wk > tol)
        # not positive: step back towards lam until a passive entry hits 0
        blocked = Pa & (s <= 0.0)
        den = la - s
        ratio = np.where(blocked, la / np.where(den > 0, den, 1.0), np.inf)
        jmin = np.argmin(ratio, axis=1)
        alpha = np.where(pos, 1.0, ratio[np.arange(a.size), jmin])
        l_step = la + alpha[:, None] * (s - la)
        P_step = Pa & (l_step > 0.0)
        P_step[np.arange(a.size), jmin] = False
        l_new = np.where(pos[:, None], s, np.where(P_step, l_step, 0.0))
        P_new = np.where(pos[:, None], Pa, P_step)
        P_new[np.arange(a.size)[add], k[add]] = True
        lam[a] = l_new
        P[a] = P_new
        done[a[fin]] = True
    return lam, done, it


def _feasible(w: Array, A: Array, b: Array, bound: Array, tol: float) -> BoolArray:
    """``A w >= b`` and ``|w| <= bound`` to ``tol`` (relative to the data), per scenario."""
    scale = 1.0 + np.maximum(np.max(np.abs(b), axis=1), bound)
    gap = np.max(b - np.einsum("bmv,bv->bm", A, w), axis=1)
    over = np.max(np.abs(w), axis=1) - bound
    return np.isfinite(w).all(axis=1) & (gap <= tol * scale) & (over <= tol * scale)


def _active_set(w0: Array, A: Array, b: Array, max_iter: int, tol: float) -> tuple[Array, BoolArray, int]:
    """Batched active-set solve of ``min |w - w0|^2`` s.t. ``A w >= b``: (w, converged, iterations)."""
    c = b - np.einsum("bmv,bv->bm", A, w0)
    G = np.einsum("nmv,nkv->nmk", A, A)
    lam, done, it = _nnqp(G, c, max_iter, tol)
    return w0 + np.einsum("nmv,nm->nv", A, lam), done, it


def _with_box(A: Array, b: Array, bound: Array) -> tuple[Array, Array]:
    """``A``, ``b`` with the rows of ``-bound <= w_k <= bound`` appended."""
    n, _, V = A.shape
    eye = np.broadcast_to(np.eye(V), (n, V, V))
    lo = np.broadcast_to(-bound[:, None], (n, V))
    return np.concatenate([A, eye, -eye], axis=1), np.concatenate([b, lo, lo], axis=1)


def solve_box_qp(
    w0: Array, A: Array, b: Array, bound: Array, *, max_iter: int = 100, tol: float = 1e-9
) -> tuple[Array, QPInfo]:
    """Batched ``min |w - w0|^2`` s.t. ``A w >= b``, ``|w_k| <= bound`` (componentwise).

    Parameters
    ----------
    w0 : (B, V)
        Nominal; it must lie inside the box.
    A : (B, M, V), b : (B, M)
    bound : (B,)

    Scenarios whose nominal satisfies every constraint to ``tol`` return it
    unchanged (no solve). The others are solved without the box first; where
    that solution leaves the box, again with the box rows (the same QP
    either way: a box that does not bind changes nothing, and leaving its
    rows out keeps the linear solves small). A scenario whose QP is
    infeasible (only possible with the box: without it the certificates can
    always be met, see ``docs/supervisors.md``) is solved without the box and
    its solution clipped to it: the certificates win over the speed bound,
    which the actuator limits then enforce.

    Every scenario's arithmetic depends on its own data only, so a batch gives
    the same numbers as each scenario alone.

    Returns the solutions (B, V) and :class:`QPInfo`.
    """
    c = b - np.einsum("bmv,bv->bm", A, w0)
    need = (c > tol).any(axis=1)
    out = w0.copy()
    converged = np.ones(w0.shape[0], dtype=bool)
    it = 0
    if not need.any():
        return out, QPInfo(active=need, iterations=0, converged=converged)
    idx = np.nonzero(need)[0]
    free, done, it = _active_set(w0[idx], A[idx], b[idx], max_iter, tol)
    out[idx], converged[idx] = free, done
    over = np.max(np.abs(free), axis=1) > bound[idx] * (1.0 + tol)
    if over.any():
        j = idx[over]
        Ab, bb = _with_box(A[j], b[j], bound[j])
        boxed, done_b, it_b = _active_set(w0[j], Ab, bb, max_iter, tol)
        it = max(it, it_b)
        ok = done_b & _feasible(boxed, A[j], b[j], bound[j], 1e3 * tol)
        # infeasible with the box: the certificates first, then clip (else: rounding only)
        out[j] = np.clip(np.where(ok[:, None], boxed, free[over]), -bound[j, None], bound[j, None])
        converged[j] = np.where(ok, done_b, done[over])
    return out, QPInfo(active=need, iterations=it, converged=converged)


def solve_box_qp_qpsolvers(w0: Array, A: Array, b: Array, bound: Array, solver: str = "osqp") -> Array:
    """The same QPs, one :func:`qpsolvers.solve_qp` call per scenario (the reference).

    An infeasible QP is solved again without the box and the solution clipped
    to the box, as in :func:`solve_box_qp`; a scenario that still fails keeps
    its nominal ``w0``.
    """
    import warnings

    import qpsolvers  # lazy: an optional dependency (``formation-control[reference]``)
    from scipy import sparse

    B, V = w0.shape
    P = sparse.eye(V, format="csc")
    opts = _QP_OPTIONS.get(solver, {})
    out = w0.copy()
    for k in range(B):
        G = sparse.csc_matrix(-A[k])
        for ub in (np.full(V, float(bound[k])), None):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                lb = None if ub is None else -ub
                x = qpsolvers.solve_qp(P, -w0[k], G, -b[k], lb=lb, ub=ub, solver=solver, **opts)
            if x is not None:
                out[k] = np.clip(x, -bound[k], bound[k])
                break
    return out


#: Tight tolerances for the reference solvers (their defaults stop near 1e-4 on these QPs).
_QP_OPTIONS: dict[str, dict] = {
    "osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": False, "max_iter": 200000},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
}
