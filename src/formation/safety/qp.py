"""The smooth candidate's QP in two variables, solved exactly by enumerating active sets.

::

    minimise   |w - w0|^2      over w in R^2
    subject to A_k . w >= b_k,  k = 1..m

The objective is strictly convex, so a feasible QP has one solution, the
projection of ``w0`` onto a convex polygon: ``w0`` itself, the projection of
``w0`` onto one constraint's line (the solution on an edge), or the point
where two constraints' lines cross (a vertex). In the plane no more than two
constraints are needed to pin a point, so the solution is among these
``1 + m + m(m - 1)/2`` candidates, and since every feasible candidate costs at
least as much as the solution, the cheapest feasible candidate *is* the
solution: no multipliers to check, no iterations. Everything is vectorised
over a leading batch axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from formation.kinematics import Array

__all__ = ["solve_qp2"]


def solve_qp2(w0: Array, A: Array, b: Array, *, rtol: float = 1e-9) -> tuple[Array, NDArray[np.bool_]]:
    """Solve ``min |w - w0|^2 s.t. A w >= b`` for a batch of 2-variable QPs.

    Parameters
    ----------
    w0 : (n, 2)
        Nominal velocities.
    A : (n, m, 2)
        Constraint normals (any length; rows of zeros are constraints
        ``0 >= b_k``).
    b : (n, m)
        Right-hand sides.
    rtol : float
        Feasibility tolerance, relative to ``max(1, |b|, |w0|)`` of each QP.

    Returns
    -------
    w : (n, 2)
        The solutions (NaN where infeasible).
    feasible : bool (n,)
    """
    n, m = b.shape
    scale = np.maximum(1.0, np.maximum(np.abs(b).max(axis=1, initial=0.0), np.hypot(w0[:, 0], w0[:, 1])))
    tol = rtol * scale
    norm2 = np.sum(A * A, axis=-1)  # (n, m)
    ok_row = norm2 > 0.0
    resid = b - np.einsum("nmk,nk->nm", A, w0)
    step = np.where(ok_row, resid / np.where(ok_row, norm2, 1.0), np.nan)
    cands = [w0[:, None, :], w0[:, None, :] + step[..., None] * A]
    if m >= 2:
        I, J = np.triu_indices(m, k=1)
        a1, a2, b1, b2 = A[:, I], A[:, J], b[:, I], b[:, J]
        det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
        good = np.abs(det) > 1e-12 * np.sqrt(norm2[:, I] * norm2[:, J])
        inv = np.where(good, 1.0 / np.where(good, det, 1.0), np.nan)
        vx = (b1 * a2[..., 1] - b2 * a1[..., 1]) * inv
        vy = (a1[..., 0] * b2 - a2[..., 0] * b1) * inv
        cands.append(np.stack([vx, vy], axis=-1))
    W = np.concatenate(cands, axis=1)  # (n, K, 2)
    slack = np.einsum("nkj,nmj->nkm", W, A) - b[:, None, :]
    feas = np.isfinite(W).all(axis=-1) & (slack >= -tol[:, None, None]).all(axis=-1)
    cost = np.where(feas, np.sum((W - w0[:, None, :]) ** 2, axis=-1), np.inf)
    k = np.argmin(cost, axis=1)
    feasible = feas.any(axis=1)
    w = np.where(feasible[:, None], W[np.arange(n), k], np.nan)
    return w, feasible
