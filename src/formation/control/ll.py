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

The law is singular where ``p'`` and the two leaders are collinear. The
system is solved with leader 1 (the safety length) first, and near that line
the second row is damped and the front point is pushed off the line
(:class:`Singularity`, declared and checked as ``[ll]``,
:class:`formation.params.LLParams`): never NaN or Inf, never unbounded, and
the safety length keeps its rate even on the line.

A law imports no parameter module: it reads what it needs of its parameters
through :class:`Singularity`; the defaults are :data:`DEFAULT_SINGULARITY`
(``LLParams`` takes its defaults from it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, front_point, heading, norm, normal

__all__ = ["DEFAULT_SINGULARITY", "Singularity", "SingularityValues", "ll_control", "ll_lengths", "lpsi_control"]


class Singularity(Protocol):
    """What the l-l law reads of its handling of the singular line (:class:`formation.params.LLParams` has it).

    Attributes
    ----------
    sing_threshold : float
        ``|sin(gamma_1 - gamma_2)|`` below which damping starts.
    damping : float
        Largest damping ``lam``.
    min_length : float
        A leader closer than this to the front point lies straight ahead (m).
    escape_speed : float
        Largest push of the front point around leader 1 off the line (m/s).
    """

    @property
    def sing_threshold(self) -> float: ...

    @property
    def damping(self) -> float: ...

    @property
    def min_length(self) -> float: ...

    @property
    def escape_speed(self) -> float: ...


@dataclass(frozen=True)
class SingularityValues:
    """A plain :class:`Singularity`: the law's defaults (unchecked; scenarios give a checked ``LLParams``)."""

    sing_threshold: float = 0.1
    damping: float = 0.1
    min_length: float = 1e-6
    escape_speed: float = 1.0


#: The defaults of the l-l law's singularity handling: those of ``[ll]`` (:class:`formation.params.LLParams`).
DEFAULT_SINGULARITY = SingularityValues()


def _unit_towards(p: Array, leader: Array, e: Array, min_length: float) -> tuple[Array, Array]:
    """Length ``|p - leader|`` and unit vector ``(p - leader) / length``.

    A leader closer than ``min_length`` is taken as straight ahead of the robot
    (``n = -e``, ``e`` its heading), so the direction is always defined.
    """
    d = p - leader
    length = norm(d)
    ok = length > min_length
    n = np.where(ok[..., None], d / np.where(ok, length, 1.0)[..., None], -e)
    return length, n


def ll_lengths(
    q: ArrayLike, D: ArrayLike, p1: ArrayLike, p2: ArrayLike, *, e: Array | None = None
) -> tuple[Array, Array]:
    """Lengths ``l_1, l_2`` from the front point of ``q`` to two leader points.

    ``e``, if given, is ``heading(q[..., 2])`` already computed.
    """
    q = np.asarray(q, dtype=float)
    pf = front_point(q, np.asarray(D, dtype=float), e=e)
    return norm(pf - np.asarray(p1, dtype=float)), norm(pf - np.asarray(p2, dtype=float))


def _solve_prioritised(
    c1: Array, s1: Array, c2: Array, s2: Array, b1: Array, b2: Array, l1: Array, l2: Array, params: Singularity
) -> tuple[Array, Array]:
    """Solve the l-l rows ``(c_k, s_k) . x = b_k`` for ``x = (v, D omega)``, leader 1 first.

    Write ``x = b1 m1 + alpha t`` with ``m1 = (c1, s1)`` and ``t = (-s1, c1)``:
    the first row (the safety length to leader 1) holds exactly for every
    ``alpha``, and ``t`` moves the front point tangentially around leader 1.
    The second row fixes ``alpha = (b1 c - b2) / sd`` with
    ``sd = sin(g1 - g2)``, ``c = cos(g1 - g2)``: the exact inverse of eq. 6.

    Near the singular line (``|sd| < sing_threshold``) ``alpha`` is damped,
    ``alpha = (b1 c - b2) sd / (sd^2 + lam^2)``, and a push along ``t`` in the
    direction that moves the front point off the line is added, of size
    ``min(|b1 c - b2|, escape_speed)`` weighted by ``lam^2 / damping^2`` (1 on
    the line, 0 at the threshold): the law never rests on the line while row 2
    is unmet, and adds nothing once both rows are met.
    """
    sd = s1 * c2 - c1 * s2
    c = c1 * c2 + s1 * s2
    s0, lam_max = params.sing_threshold, params.damping
    w = np.clip(1.0 - (sd / s0) ** 2, 0.0, None)  # lam^2 / damping^2
    lam2 = lam_max**2 * w
    den = sd * sd + lam2
    alpha = (b1 * c - b2) * sd / np.where(den > 0, den, 1.0)
    # d sd / d alpha = c / l1 - c^2 / l2 near the line: push so that |sd| grows.
    rate = c / np.maximum(l1, params.min_length) - c * c / np.maximum(l2, params.min_length)
    away = np.where(sd >= 0, 1.0, -1.0) * np.where(rate >= 0, 1.0, -1.0)
    push = np.minimum(np.abs(b1 * c - b2), params.escape_speed)
    alpha = alpha + push * w * away
    return b1 * c1 - alpha * s1, b1 * s1 + alpha * c1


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
    params: Singularity = DEFAULT_SINGULARITY,
    *,
    e: Array | None = None,
    en: Array | None = None,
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
    params : Singularity
        Singularity handling (an :class:`formation.params.LLParams`; default
        :data:`DEFAULT_SINGULARITY`).
    e, en : array, shape (..., 2), optional
        ``heading`` and ``normal`` of ``q[..., 2]``, if already computed.

    Returns
    -------
    u : array, shape (..., 2)
        ``(v, omega)``; exact eq. 6 inverse away from the singular line.
    """
    q = np.asarray(q, dtype=float)
    D = np.asarray(D, dtype=float)
    gain = np.asarray(gain, dtype=float)
    th = q[..., 2]
    e = heading(th) if e is None else e
    en = normal(th) if en is None else en
    pf = front_point(q, D, e=e)
    l1, n1 = _unit_towards(pf, np.asarray(p1, dtype=float), e, params.min_length)
    l2, n2 = _unit_towards(pf, np.asarray(p2, dtype=float), e, params.min_length)
    b1 = gain[..., 0] * (np.asarray(l1d, dtype=float) - l1) + np.sum(n1 * np.asarray(pdot1, dtype=float), axis=-1)
    b2 = gain[..., 1] * (np.asarray(l2d, dtype=float) - l2) + np.sum(n2 * np.asarray(pdot2, dtype=float), axis=-1)
    # Row k of M is (cos g_k, sin g_k) = (n_k . e, n_k . e_perp).
    c1, s1 = np.sum(n1 * e, axis=-1), np.sum(n1 * en, axis=-1)
    c2, s2 = np.sum(n2 * e, axis=-1), np.sum(n2 * en, axis=-1)
    v, dw = _solve_prioritised(c1, s1, c2, s2, b1, b2, l1, l2, params)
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
