"""Collision detection (paper eq. 7-9), batched over all pairs.

``rho_ij = |p_i - p_j|`` between control points (eq. 7); a pair is *safe*
when ``rho_ij > 2(D + d)`` (eq. 8) and *in collision* when
``rho_ij <= 2(D + d)`` (eq. 9). Bodies touch (contact) when ``rho_ij < 2D``.

Switching events are sign changes of scalar *guards*; :func:`crossings`
is the one function that detects them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, BoolArray, IntArray, norm

__all__ = ["collision_matrix", "crossings", "pair_indices", "pairwise_distances"]


def pairwise_distances(p: ArrayLike) -> Array:
    """Distances between all robots, eq. 7.

    Parameters
    ----------
    p : array, shape (..., N, 2) or (..., N, 3)
        Control points (a pose's heading is ignored).

    Returns
    -------
    rho : array, shape (..., N, N)
        Symmetric, zero on the diagonal.
    """
    p = np.asarray(p, dtype=float)[..., :2]
    diff = p[..., :, None, :] - p[..., None, :, :]
    return norm(diff)


def collision_matrix(p: ArrayLike, D: ArrayLike, d: ArrayLike) -> BoolArray:
    """``rho_ij <= 2(D + d)`` for ``i != j`` (eq. 9); ``D``, ``d`` broadcast over ``...``."""
    rho = pairwise_distances(p)
    thr = 2.0 * (np.asarray(D, dtype=float) + np.asarray(d, dtype=float))
    hit = rho <= np.asarray(thr)[..., None, None]
    n = rho.shape[-1]
    return hit & ~np.eye(n, dtype=bool)


def crossings(g_prev: ArrayLike, g_now: ArrayLike) -> BoolArray:
    """Where a guard went from positive (safe) to non-positive (triggered)."""
    return (np.asarray(g_prev) > 0) & (np.asarray(g_now) <= 0)


def pair_indices(n: int) -> tuple[IntArray, IntArray]:
    """Index arrays ``(i, j)`` of all pairs ``i < j`` of ``n`` robots."""
    i, j = np.triu_indices(n, k=1)
    return i, j

