"""l-l and l-psi control (Desai, Ostrowski and Kumar 1998; paper eq. 6).

The follower's front point ``p' = p + D e(theta)`` keeps lengths
``l_k = |p' - p_k|`` to two leaders ``k = 1, 2``. With
``n_k = (p' - p_k) / l_k``, ``gamma_k = atan2(n_k) - theta`` and

    b_k = a_k (l_k^d - l_k) + n_k . pdot_k

(``n_k . pdot_k = v_k cos psi_k3`` for a unicycle leader, and the same formula
serves virtual leaders that are not unicycles) the closed loop
``ldot_k = a_k (l_k^d - l_k)`` needs

    v cos g_k + D omega sin g_k = b_k,   k = 1, 2,

whose solution is eq. 6 inverted:

    omega = (b_1 cos g_2 - b_2 cos g_1) / (D sin(g_1 - g_2))
    v     = (b_2 sin g_1 - b_1 sin g_2) / sin(g_1 - g_2).

The law is singular where ``p'`` and the two leaders are collinear. Near that
line the 2x2 system is solved by damped least squares
(:class:`formation.params.LLParams`): never NaN or Inf, never unbounded.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, front_point, heading, normal
from formation.params import LLParams

__all__ = ["ll_control", "ll_lengths", "lpsi_control"]

_DEFAULT = LLParams()


def _unit_towards(p: Array, leader: Array, theta: Array, min_length: float) -> tuple[Array, Array]:
    """Length ``|p - leader|`` and unit vector ``(p - leader) / length``.

    A leader closer than ``min_length`` is taken as straight ahead of the robot
    (``n = -e(theta)``), so the direction is always defined.
    """
    d = p - leader
    length = np.hypot(d[..., 0], d[..., 1])
    ok = length > min_length
    n = np.where(ok[..., None], d / np.where(ok, length, 1.0)[..., None], -heading(theta))
    return length, n


def ll_lengths(q: ArrayLike, D: ArrayLike, p1: ArrayLike, p2: ArrayLike) -> tuple[Array, Array]:
    """Lengths ``l_1, l_2`` from the front point of ``q`` to two leader points."""
    q = np.asarray(q, dtype=float)
    pf = front_point(q, np.asarray(D, dtype=float))
    d1 = pf - np.asarray(p1, dtype=float)
    d2 = pf - np.asarray(p2, dtype=float)
    return np.hypot(d1[..., 0], d1[..., 1]), np.hypot(d2[..., 0], d2[..., 1])


def _solve2(m11, m12, m21, m22, b1, b2, params: LLParams) -> tuple[Array, Array]:
    """Solve ``[[m11, m12], [m21, m22]] x = b`` for rows of unit norm, damped near singularity."""
    det = m11 * m22 - m12 * m21  # = sin(g2 - g1) for unit rows
    s = np.abs(det)
    s0 = params.sing_threshold
    lam2 = np.where(s < s0, params.damping**2 * (1.0 - (s / s0) ** 2), 0.0)
    # Normal equations (M^T M + lam^2 I) x = M^T b, solved in closed form.
    a11 = m11 * m11 + m21 * m21 + lam2
    a12 = m11 * m12 + m21 * m22
    a22 = m12 * m12 + m22 * m22 + lam2
    r1 = m11 * b1 + m21 * b2
    r2 = m12 * b1 + m22 * b2
    den = a11 * a22 - a12 * a12  # = det^2 + lam2 (2 + lam2) > 0 whenever det != 0 or lam2 > 0
    den = np.where(den > 1e-300, den, 1.0)
    x1 = (a22 * r1 - a12 * r2) / den
    x2 = (a11 * r2 - a12 * r1) / den
    return x1, x2


def ll_control(
    q: ArrayLike,
    D: ArrayLike,
    p1: ArrayLike,
    pdot1: ArrayLike,
    p2: ArrayLike,
    pdot2: ArrayLike,
    l1d: ArrayLike,
    l2d: ArrayLike,
    gain: ArrayLike,
    params: LLParams = _DEFAULT,
) -> Array:
    """l-l control: keep lengths ``l1d``, ``l2d`` from the front point to two leaders.

    Parameters
    ----------
    q : array, shape (..., 3)
        Follower poses.
    D : array, shape (...)
        Front-point offset.
    p1, pdot1, p2, pdot2 : array, shape (..., 2)
        Positions and velocities of the two leaders (robots or virtual points).
    l1d, l2d : array, shape (...)
        Target lengths.
    gain : array, shape (..., 2)
        ``(a1, a2)``.
    params : LLParams
        Singularity handling.

    Returns
    -------
    u : array, shape (..., 2)
        ``(v, omega)``; exact eq. 6 inverse away from the singular line.
    """
    q = np.asarray(q, dtype=float)
    D = np.asarray(D, dtype=float)
    gain = np.asarray(gain, dtype=float)
    th = q[..., 2]
    pf = front_point(q, D)
    l1, n1 = _unit_towards(pf, np.asarray(p1, dtype=float), th, params.min_length)
    l2, n2 = _unit_towards(pf, np.asarray(p2, dtype=float), th, params.min_length)
    b1 = gain[..., 0] * (np.asarray(l1d, dtype=float) - l1) + np.sum(n1 * pdot1, axis=-1)
    b2 = gain[..., 1] * (np.asarray(l2d, dtype=float) - l2) + np.sum(n2 * pdot2, axis=-1)
    e, en = heading(th), normal(th)
    # Row k of M is (cos g_k, sin g_k) = (n_k . e, n_k . e_perp).
    c1, s1 = np.sum(n1 * e, axis=-1), np.sum(n1 * en, axis=-1)
    c2, s2 = np.sum(n2 * e, axis=-1), np.sum(n2 * en, axis=-1)
    v, dw = _solve2(c1, s1, c2, s2, b1, b2, params)
    return np.stack([v, dw / D], axis=-1)


def lpsi_control(
    q: ArrayLike,
    D: ArrayLike,
    p1: ArrayLike,
    pdot1: ArrayLike,
    theta1: ArrayLike,
    omega1: ArrayLike,
    ld: ArrayLike,
    psid: ArrayLike,
    gain: ArrayLike,
) -> Array:
    """l-psi control (Desai et al. 1998): keep length and bearing to one leader.

    The follower's front point is driven to
    ``p* = p1 + ld e(theta1 + psid)``, i.e. at length ``ld`` and bearing
    ``psid`` measured in the leader's frame, with
    ``pdot' = pdot* + K (p* - p')`` solved exactly for ``(v, omega)`` (the
    front-point map has determinant ``D``, so the law is never singular).
    Then ``l -> ld`` and ``psi -> psid`` exponentially.

    Parameters
    ----------
    q : array, shape (..., 3)
    D : array, shape (...)
    p1, pdot1 : array, shape (..., 2)
        Leader position and velocity.
    theta1, omega1 : array, shape (...)
        Leader heading and turn rate.
    ld, psid : array, shape (...)
        Target length and bearing.
    gain : array, shape (..., 2)
        ``(k1, k2)`` on the two components of the point error.
    """
    q = np.asarray(q, dtype=float)
    D = np.asarray(D, dtype=float)
    bearing = np.asarray(theta1, dtype=float) + np.asarray(psid, dtype=float)
    ld = np.asarray(ld, dtype=float)[..., None]
    target = np.asarray(p1, dtype=float) + ld * heading(bearing)
    target_dot = np.asarray(pdot1, dtype=float) + ld * np.asarray(omega1, dtype=float)[
        ..., None
    ] * normal(bearing)
    pf = front_point(q, D)
    w = target_dot + np.asarray(gain, dtype=float) * (target - pf)
    th = q[..., 2]
    v = np.sum(heading(th) * w, axis=-1)
    omega = np.sum(normal(th) * w, axis=-1) / D
    return np.stack([v, omega], axis=-1)
