"""Property tests of l-l control (paper eq. 6) and l-psi control.

* Away from the singular line, ``ll_control`` is the exact inverse of eq. 6:
  the commanded motion gives ``ldot_k = a_k (l_k^d - l_k)`` instantaneously
  and, in closed loop with the exact step, the simulated lengths obey that
  ODE to ``O(dt)`` -- with unicycle leaders and with a virtual leader on a
  circle.
* Everywhere the solve is prioritised (:func:`reference_ll`):
  ``x = (v, D omega) = b_1 m_1 + alpha t``, so row 1 (the length to leader 1)
  holds exactly, also in the band ``|sin(gamma_1 - gamma_2)| < sing_threshold``
  and on the singular line; there ``alpha`` is damped and pushed by
  ``min(|N|, escape_speed) w`` (``N = b_1 cos(gamma_1 - gamma_2) - b_2``, the
  row-2 residual) in the direction that takes the front point off the line,
  ``sign(sd) sign(c / l_1 - c^2 / l_2)``.
* ``|alpha|`` is bounded (:func:`alpha_bound`), hence
  ``|x| <= sqrt(b_1^2 + alpha^2)``: along swept paths crossing the leader line,
  on the line (``|alpha| = min(|N|, escape_speed)``, both regimes) and along a
  closed-loop run forced through it; the command is continuous at the threshold.
* The push moves the front point around leader 1 and off the line while row 2
  is unmet, and is zero once both rows are met (``b = 0`` gives ``x = 0``).
* A follower started exactly on the singular line leaves it (its front point
  goes around leader 1) and the lengths then converge to their targets; a
  target inside the band (off the line, ``|sd| = 0.058``) is reached exactly,
  not short of it.
* :class:`LLParams` rejects non-finite and non-positive values.
* A leader on the front point (closer than ``min_length``) is treated as
  straight ahead.
* ``lpsi_control`` drives length and bearing to their targets.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from _numdiff import ddt
from formation.control.ll import ll_control, ll_lengths, lpsi_control
from formation.kinematics import front_point, front_velocity, heading, normal, step, wrap_angle
from formation.params import LLParams
from formation.scenario import ScenarioError

Array = NDArray[np.float64]

DEFAULT = LLParams()
PARAM_SETS = [
    DEFAULT,
    LLParams(sing_threshold=0.3, damping=0.5),
    LLParams(damping=0.02),
    LLParams(escape_speed=0.4),
]
PARAM_IDS = ["default", "wide", "light-damping", "slow-escape"]


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Bounded finite floats in ``[lo, hi]`` (no NaN, no infinity)."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _vec(lo: float, hi: float) -> st.SearchStrategy[Array]:
    """Planar vectors with both components in ``[lo, hi]``."""
    return st.tuples(_floats(lo, hi), _floats(lo, hi)).map(np.array)




# ---------------------------------------------------------------------------
# an independent reference of the law and of its bound
# ---------------------------------------------------------------------------


def _sign(x: float) -> float:
    """``sign(x)`` with ``sign(0) = +1``."""
    return 1.0 if x >= 0 else -1.0


def _reference_geometry(
    q: Array,
    D: float,
    p1: Array,
    pdot1: Array,
    p2: Array,
    pdot2: Array,
    l1d: float,
    l2d: float,
    gain: Array,
    params: LLParams = DEFAULT,
) -> tuple[float, float, float, float, float, float]:
    """``(gamma_1, gamma_2, l_1, l_2, b_1, b_2)`` from the paper's angles, for one follower.

    ``gamma_k = atan2(p' - p_k) - theta``; a leader within ``min_length`` of the
    front point is straight ahead (``gamma_k = pi``).
    """
    th = q[2]
    pf = q[:2] + D * np.array([np.cos(th), np.sin(th)])
    gam, lengths, b = [], [], []
    for p, pd, ld, a in ((p1, pdot1, l1d, gain[0]), (p2, pdot2, l2d, gain[1])):
        d = pf - p
        length = float(np.hypot(d[0], d[1]))
        n = d / length if length > params.min_length else -np.array([np.cos(th), np.sin(th)])
        gam.append(float(np.arctan2(n[1], n[0]) - th))
        lengths.append(length)
        b.append(float(a * (ld - length) + n @ pd))
    return gam[0], gam[1], lengths[0], lengths[1], b[0], b[1]


def _escape_rate(c12: float, l1: float, l2: float, params: LLParams) -> float:
    """``c / l_1 - c^2 / l_2`` (lengths below ``min_length`` count as ``min_length``).

    This is ``d sin(gamma_1 - gamma_2) / d alpha``: moving the front point
    along ``t`` at speed ``alpha`` turns ``n_1`` at ``alpha / l_1`` and ``n_2``
    at ``alpha c / l_2``, so ``d (gamma_1 - gamma_2) / dt = alpha (1 / l_1 - c / l_2)``
    and ``d sd / dt = c`` times that (checked by finite differences in
    :func:`test_ll_escape_push_moves_front_point_off_the_line`). On the line
    (``c^2 = 1``) it equals ``c / l_1 - 1 / l_2``.
    """
    return c12 / max(l1, params.min_length) - c12 * c12 / max(l2, params.min_length)


def reference_ll(
    q: Array,
    D: float,
    p1: Array,
    pdot1: Array,
    p2: Array,
    pdot2: Array,
    l1d: float,
    l2d: float,
    gain: Array,
    params: LLParams = DEFAULT,
    away: float | None = None,
) -> tuple[Array, Array, float]:
    """l-l law written from the paper's angles, for one follower.

    Parameters
    ----------
    q : ndarray, shape (3,)
        Follower pose.
    D : float
        Front-point offset.
    p1, pdot1, p2, pdot2 : ndarray, shape (2,)
        Leader positions and velocities.
    l1d, l2d : float
        Target lengths.
    gain : ndarray, shape (2,)
        ``(a1, a2)``.
    params : LLParams
        Singularity handling.
    away : float, optional
        Direction (+1 or -1) of the escape push, instead of
        ``sign(sd) sign(c / l_1 - c^2 / l_2)``; for inputs whose side of the
        line is set by rounding.

    Returns
    -------
    x : ndarray, shape (2,)
        ``(v, D omega)``. With ``sd = sin(gamma_1 - gamma_2)``,
        ``c = cos(gamma_1 - gamma_2)``: eq. 6 inverted when
        ``|sd| >= sing_threshold``; otherwise ``x = b_1 m_1 + alpha t``,
        ``m_1 = (cos g_1, sin g_1)``, ``t = (-sin g_1, cos g_1)``,
        ``alpha = N sd / (sd^2 + lam^2) + min(|N|, escape_speed) w away``,
        ``N = b_1 c - b_2``, ``w = 1 - (sd / sing_threshold)^2``,
        ``lam^2 = damping^2 w``.
    b : ndarray, shape (2,)
        ``b_k = a_k (l_k^d - l_k) + n_k . pdot_k``.
    s12 : float
        ``sin(gamma_1 - gamma_2)``.
    """
    g1, g2, l1, l2, b1, b2 = _reference_geometry(q, D, p1, pdot1, p2, pdot2, l1d, l2d, gain, params)
    s12 = float(np.sin(g1 - g2))
    c12 = float(np.cos(g1 - g2))
    if abs(s12) >= params.sing_threshold:
        v = (b2 * np.sin(g1) - b1 * np.sin(g2)) / s12
        dw = (b1 * np.cos(g2) - b2 * np.cos(g1)) / s12
        x = np.array([v, dw])
    else:
        w = 1.0 - (s12 / params.sing_threshold) ** 2
        lam2 = params.damping**2 * w
        if away is None:
            away = _sign(s12) * _sign(_escape_rate(c12, l1, l2, params))
        N = b1 * c12 - b2
        alpha = N * s12 / (s12 * s12 + lam2) + min(abs(N), params.escape_speed) * w * away
        x = b1 * np.array([np.cos(g1), np.sin(g1)]) + alpha * np.array([-np.sin(g1), np.cos(g1)])
    return x, np.array([b1, b2]), s12


def reference_candidates(cfg: dict, params: LLParams = DEFAULT) -> list[Array]:
    """``x`` of :func:`reference_ll`, or both pushes where its direction is set by rounding.

    The push direction flips across the singular line and where
    ``c / l_1 - c^2 / l_2`` changes sign; when ``|sd|`` or that rate is within
    ``1e-9`` (relative) of zero, the side seen by ``ll_control`` is rounding,
    so either direction is accepted.
    """
    x, _, s12 = reference_ll(**cfg, params=params)
    g1, g2, l1, l2, _, _ = _reference_geometry(**cfg, params=params)
    rate = _escape_rate(float(np.cos(g1 - g2)), l1, l2, params)
    rate_scale = 1.0 / max(l1, params.min_length) + 1.0 / max(l2, params.min_length)
    if abs(s12) < params.sing_threshold and (abs(s12) < 1e-9 or abs(rate) < 1e-9 * rate_scale):
        return [reference_ll(**cfg, params=params, away=a)[0] for a in (1.0, -1.0)]
    return [x]


def alpha_bound(sd: Array | float, N: Array | float, params: LLParams = DEFAULT) -> Array:
    """Pointwise bound on ``|alpha|``, with ``N = b_1 cos(gamma_1 - gamma_2) - b_2`` and ``sd = sin(...)``.

    Outside the band ``alpha = N / sd`` exactly, so the bound ``|N| / |sd|`` is
    an equality. In the band ``|sd| / (sd^2 + lam^2) <= min(1 / |sd|, 1 / (2 lam))``
    and the push is ``min(|N|, escape_speed) w``, hence
    ``|alpha| <= |N| min(1 / |sd|, 1 / (2 lam)) + min(|N|, escape_speed) w``
    (an equality on the line, ``sd = 0``), which is below the documented
    ``|N| / (2 lam) + escape_speed`` (:func:`documented_alpha_bound`).

    Returns
    -------
    ndarray
        The bound (the same shape as ``sd``).
    """
    s = np.abs(np.asarray(sd, dtype=float))
    w = np.clip(1.0 - (s / params.sing_threshold) ** 2, 0.0, None)
    lam = params.damping * np.sqrt(w)
    with np.errstate(divide="ignore", over="ignore"):
        inv_s = 1.0 / s
        inv_lam = np.where(lam > 0, 1.0 / (2.0 * np.where(lam > 0, lam, 1.0)), np.inf)
    return np.abs(N) * np.minimum(inv_s, inv_lam) + np.minimum(np.abs(N), params.escape_speed) * w


def documented_alpha_bound(sd: Array | float, N: Array | float, params: LLParams = DEFAULT) -> Array:
    """The documented bound: ``|N| / (2 lam) + escape_speed`` in the band, ``|N| / |sd|`` outside.

    As docs/control.md states it (the push counted at its cap); looser than
    :func:`alpha_bound`, which counts it as ``min(|N|, escape_speed) w``.
    """
    s = np.abs(np.asarray(sd, dtype=float))
    band = s < params.sing_threshold
    lam = params.damping * np.sqrt(np.clip(1.0 - (s / params.sing_threshold) ** 2, 0.0, None))
    with np.errstate(divide="ignore"):
        inside = np.abs(N) / (2.0 * np.where(band, lam, 1.0)) + params.escape_speed
        outside = np.abs(N) / np.where(band, 1.0, s)
    return np.where(band, inside, outside)


def alpha_gain_sup(params: LLParams = DEFAULT) -> float:
    """``sup_s min(1 / s, 1 / (2 lam(s))) = sqrt(1 / sing_threshold^2 + 1 / (4 damping^2))``.

    ``1 / s`` falls and ``1 / (2 lam(s))`` rises with ``s``; they cross at
    ``s^2 = 4 damping^2 / (1 + 4 damping^2 / sing_threshold^2) < sing_threshold^2``,
    and outside the band ``1 / s <= 1 / sing_threshold``. So everywhere
    ``|alpha| <= alpha_gain_sup |N| + min(|N|, escape_speed)`` (~11.2 |N| + min(|N|, 1)
    by default).
    """
    return float(np.sqrt(1.0 / params.sing_threshold**2 + 1.0 / (4.0 * params.damping**2)))


def _unit(q: Array, D: float, p: Array) -> Array:
    """``n = (p' - p) / |p' - p|`` for batched poses ``q`` of shape (..., 3)."""
    d = front_point(q, np.asarray(D)) - p
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _sin_gamma12(q: Array, D: float, p1: Array, p2: Array) -> Array:
    """``sin(gamma_1 - gamma_2) = cross(n_2, n_1)`` for batched poses ``q`` of shape (..., 3)."""
    pf = front_point(q, np.asarray(D))
    n1 = pf - p1
    n2 = pf - p2
    n1 = n1 / np.linalg.norm(n1, axis=-1, keepdims=True)
    n2 = n2 / np.linalg.norm(n2, axis=-1, keepdims=True)
    return n2[..., 0] * n1[..., 1] - n2[..., 1] * n1[..., 0]


def _b_vector(
    q: Array, D: float, p1: Array, pdot1: Array, p2: Array, pdot2: Array,
    l1d: float, l2d: float, gain: Array,
) -> Array:
    """``(b_1, b_2)`` for batched poses (leaders off the front point)."""
    pf = front_point(q, np.asarray(D))
    out = []
    for p, pd, ld, a in ((p1, pdot1, l1d, gain[0]), (p2, pdot2, l2d, gain[1])):
        d = pf - p
        length = np.linalg.norm(d, axis=-1)
        out.append(a * (ld - length) + np.sum(d * pd, axis=-1) / length)
    return np.stack(out, axis=-1)


def _split(q: Array, D: float, p1: Array, p2: Array, x: Array) -> tuple[Array, Array, Array, Array]:
    """Row 1, ``alpha``, ``sd`` and ``c`` of ``x = (v, D omega)`` for batched poses.

    Returns ``(m_1 . x, t . x, sin(gamma_1 - gamma_2), cos(gamma_1 - gamma_2))``
    with ``m_1 = (n_1 . e, n_1 . e_perp)`` and ``t = (-m_1[1], m_1[0])``.
    """
    n1, n2 = _unit(q, D, p1), _unit(q, D, p2)
    th = q[..., 2]
    c1, s1 = np.sum(n1 * heading(th), -1), np.sum(n1 * normal(th), -1)
    row1 = c1 * x[..., 0] + s1 * x[..., 1]
    alpha = -s1 * x[..., 0] + c1 * x[..., 1]
    sd = n2[..., 0] * n1[..., 1] - n2[..., 1] * n1[..., 0]
    c = np.sum(n1 * n2, -1)
    return row1, alpha, sd, c


# ---------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------


@st.composite
def ll_configs(draw: st.DrawFn) -> dict:
    """Follower, two leaders, velocities, targets, gains; often near the singular line.

    Half the draws put the front point near the line through the leaders
    (between them, beyond either, or exactly on it) so the damped branch is
    exercised; the other half anywhere.
    """
    p1 = draw(_vec(-20, 20))
    sep = draw(_vec(-15, 15))
    assume(np.hypot(*sep) > 2.0)
    p2 = p1 + sep
    D = draw(_floats(0.5, 5.0))
    theta = draw(_floats(-np.pi, np.pi))
    if draw(st.booleans()):
        tau = draw(st.one_of(_floats(-1.0, -0.1), _floats(0.1, 0.9), _floats(1.1, 2.0)))
        off = draw(st.one_of(st.just(0.0), _floats(-0.3, 0.3), _floats(-1.5, 1.5)))
        unit_n = np.array([-sep[1], sep[0]]) / np.hypot(*sep)
        pf = p1 + tau * sep + off * unit_n
    else:
        pf = draw(_vec(-25, 25))
    assume(np.hypot(*(pf - p1)) > 0.5 and np.hypot(*(pf - p2)) > 0.5)
    q = np.array([*(pf - D * np.array([np.cos(theta), np.sin(theta)])), theta])
    return {
        "q": q,
        "D": D,
        "p1": p1,
        "pdot1": draw(_vec(-3, 3)),
        "p2": p2,
        "pdot2": draw(_vec(-3, 3)),
        "l1d": draw(_floats(0.5, 20)),
        "l2d": draw(_floats(0.5, 20)),
        "gain": np.array([draw(_floats(0.1, 5)), draw(_floats(0.1, 5))]),
    }


# ---------------------------------------------------------------------------
# the law itself
# ---------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(cfg=ll_configs(), params=st.sampled_from(PARAM_SETS))
def test_ll_control_equals_reference(cfg: dict, params: LLParams) -> None:
    """ll_control = eq. 6 inverse (|s| >= threshold) or the prioritised damped solve with push (below).

    Tolerance ``1e-11 (1 + |b| + escape_speed) (1 / sing_threshold^2 + 1 / damping^2)``:
    the two sides differ by rounding in the geometry (``~1e-15``), amplified by
    the slope of ``alpha`` in ``sd``, at most ``~|b| / damping^2`` at the line
    and ``~|b| / sing_threshold^2`` at the threshold (measured <= 2e-12 with
    ``damping = 0.02``, 1e-4 of the tolerance). Where the side of the line is
    rounding (front point drawn exactly on it) either push direction is accepted
    (:func:`reference_candidates`); the exactly-on-line test pins ``sign(0) = +1``.
    """
    u = ll_control(**cfg, params=params)
    _, b, _ = reference_ll(**cfg, params=params)
    assert np.all(np.isfinite(u))
    x = np.array([u[0], cfg["D"] * u[1]])
    scale = (1.0 + np.linalg.norm(b) + params.escape_speed) * (1 / params.sing_threshold**2 + 1 / params.damping**2)
    err = min(float(np.max(np.abs(x - x_ref))) for x_ref in reference_candidates(cfg, params))
    assert err <= 1e-11 * scale, (err, x, reference_candidates(cfg, params))


@settings(max_examples=50, deadline=None)
@given(cfg=ll_configs())
def test_ll_control_gives_commanded_length_rates(cfg: dict) -> None:
    """Away from the singular line the commanded motion gives ldot_k = a_k (l_k^d - l_k).

    Checked two ways at the current instant: analytically
    (``ldot_k = n_k . (pdot' - pdot_k)`` with :func:`front_velocity`, to 1e-9
    relative) and by differentiating the lengths along the motion (follower on
    ``step(q, u, t)``, leaders on ``p_k + pdot_k t``; fourth-order differences, 1e-6).
    """
    q, D = cfg["q"], cfg["D"]
    _, _, s12 = reference_ll(**cfg)
    assume(abs(s12) >= DEFAULT.sing_threshold)
    u = ll_control(**cfg)
    l1, l2 = ll_lengths(q, D, cfg["p1"], cfg["p2"])
    want = cfg["gain"] * (np.array([cfg["l1d"], cfg["l2d"]]) - np.array([l1, l2]))
    pf = front_point(q, np.asarray(D))
    vf = front_velocity(q, u, np.asarray(D))
    rates = []
    for p, pd in ((cfg["p1"], cfg["pdot1"]), (cfg["p2"], cfg["pdot2"])):
        n = (pf - p) / np.linalg.norm(pf - p)
        rates.append(n @ (vf - pd))
    scale = 1.0 + np.linalg.norm(want) + np.linalg.norm(u) * (1 + D)
    np.testing.assert_allclose(rates, want, rtol=0, atol=1e-9 * scale)

    def lengths(t: float) -> Array:
        qt = step(q, u, t)
        p1t, p2t = cfg["p1"] + t * cfg["pdot1"], cfg["p2"] + t * cfg["pdot2"]
        return np.array(ll_lengths(qt, D, p1t, p2t))

    h = 1e-3 / (1.0 + abs(u[1]) + abs(u[0]))
    np.testing.assert_allclose(ddt(lengths, 0.0, h), want, rtol=0, atol=1e-6 * scale)


# ---------------------------------------------------------------------------
# closed loop away from the singular line
# ---------------------------------------------------------------------------

LL_GAIN = np.array([1.0, 2.0])  # a1 != a2
L1D, L2D = 8.0, 9.0
D_FRONT = 3.0


def _circle_intersections(p1: Array, p2: Array, r1: float, r2: float) -> tuple[Array, Array]:
    """The two points at distances ``r1`` from ``p1`` and ``r2`` from ``p2``."""
    d = p2 - p1
    s = float(np.hypot(*d))
    ex = d / s
    ey = np.array([-ex[1], ex[0]])
    x = (s * s + r1 * r1 - r2 * r2) / (2 * s)
    y = np.sqrt(r1 * r1 - x * x)
    return p1 + x * ex + y * ey, p1 + x * ex - y * ey


def _run_ll(dt: float, T: float, scenario: str) -> tuple[Array, Array, Array]:
    """Closed-loop l-l with the exact step.

    Parameters
    ----------
    dt, T : float
        Step and horizon.
    scenario : {"unicycles", "virtual"}
        ``"unicycles"``: two unicycle leaders with different inputs (their
        distance changes), both integrated with :func:`step`.
        ``"virtual"``: leader 1 a virtual point on a circle of radius 8 with
        analytic velocity, leader 2 a unicycle.

    Returns
    -------
    t : ndarray, shape (N + 1,)
    lengths : ndarray, shape (N + 1, 2)
    s12 : ndarray, shape (N + 1,)
        ``sin(gamma_1 - gamma_2)`` along the run.
    """
    steps = round(T / dt)
    radius, rate = 8.0, 0.2
    if scenario == "unicycles":
        q1, u1 = np.array([0.0, 5.0, 0.0]), np.array([1.0, 0.1])
        q2, u2 = np.array([0.0, -5.0, 0.0]), np.array([1.2, 0.05])
        q = np.array([-7.0, 2.0, 0.3])
    else:
        alpha = -1.2
        q1, u1 = None, None
        q2 = np.array([12 * np.cos(alpha), 12 * np.sin(alpha), alpha + np.pi / 2])
        u2 = np.array([12 * rate, rate])
        targets = _circle_intersections(np.array([radius, 0.0]), q2[:2], L1D, L2D)
        pf0 = max(targets, key=np.linalg.norm) + np.array([2.0, -1.5])
        q = np.array([*(pf0 - D_FRONT * heading(0.5)), 0.5])
    lengths = np.empty((steps + 1, 2))
    s12 = np.empty(steps + 1)
    for k in range(steps + 1):
        t = k * dt
        if q1 is not None:
            p1, pd1 = q1[:2], u1[0] * heading(q1[2])
        else:
            p1 = radius * heading(rate * t)
            pd1 = radius * rate * normal(rate * t)
        p2, pd2 = q2[:2], u2[0] * heading(q2[2])
        lengths[k] = ll_lengths(q, D_FRONT, p1, p2)
        s12[k] = _sin_gamma12(q, D_FRONT, p1, p2)
        u = ll_control(q, D_FRONT, p1, pd1, p2, pd2, L1D, L2D, LL_GAIN)
        q = step(q, u, dt)
        q2 = step(q2, u2, dt)
        if q1 is not None:
            q1 = step(q1, u1, dt)
    return np.arange(steps + 1) * dt, lengths, s12


@pytest.mark.parametrize("scenario", ["unicycles", "virtual"])
def test_ll_closed_loop_length_dynamics(scenario: str) -> None:
    """Simulated lengths obey ldot_k = a_k (l_k^d - l_k), a = (1, 2), to O(dt).

    * forward differences ``(l_{n+1} - l_n) / dt`` vs ``a (l^d - l_n)``:
      ``<= 4 dt`` [m/s] (measured <= 1.8 dt);
    * lengths vs the exact ``l^d + (l(0) - l^d) exp(-a t)``: ``<= 2 dt`` [m]
      (measured <= 0.8 dt);
    * both deviations halve when ``dt`` halves (first order, i.e. only the
      zero-order hold), and the run stays away from the singular line
      (``|sin(gamma_1 - gamma_2)| > 2 sing_threshold``) so the exact law is used.
    """
    T = 5.0
    target = np.array([L1D, L2D])
    fd_dev, exp_dev = {}, {}
    for dt in (1e-3, 2e-3):
        t, L, s12 = _run_ll(dt, T, scenario)
        assert np.min(np.abs(s12)) > 2 * DEFAULT.sing_threshold
        assert np.max(np.abs(L[0] - target)) > 1.0  # a real transient
        fd = np.diff(L, axis=0) / dt
        fd_dev[dt] = np.max(np.abs(fd - LL_GAIN * (target - L[:-1])))
        exact = target + (L[0] - target) * np.exp(-LL_GAIN * t[:, None])
        exp_dev[dt] = np.max(np.abs(L - exact))
        assert fd_dev[dt] <= 4 * dt, (dt, fd_dev[dt])
        assert exp_dev[dt] <= 2 * dt, (dt, exp_dev[dt])
    assert 1.7 <= fd_dev[2e-3] / fd_dev[1e-3] <= 2.3
    assert 1.7 <= exp_dev[2e-3] / exp_dev[1e-3] <= 2.3


# ---------------------------------------------------------------------------
# the singular line
# ---------------------------------------------------------------------------

SING_P1, SING_P2 = np.array([0.0, 0.0]), np.array([10.0, 0.0])
SING_PD1, SING_PD2 = np.array([0.5, 1.0]), np.array([-0.3, 0.8])


def test_alpha_gain_sup_value() -> None:
    """``alpha_gain_sup`` is the sup of ``min(1 / s, 1 / (2 lam(s)))`` (~11.18 by default).

    On the line the pointwise bound is ``|N| / (2 damping) + min(|N|, escape_speed)``
    (the push is ``|N|`` below the cap, ``escape_speed`` above it) and the
    documented one ``|N| / (2 damping) + escape_speed``; with ``N = 0`` the
    bound is zero everywhere (no push once both rows are met).
    """
    for params in PARAM_SETS:
        s = np.unique(np.concatenate([np.linspace(1e-9, 1.0, 400001), [params.sing_threshold]]))
        push = min(1.0, params.escape_speed) * np.clip(1.0 - (s / params.sing_threshold) ** 2, 0.0, None)
        grid = float(np.max(alpha_bound(s, 1.0, params) - push))
        assert grid == pytest.approx(alpha_gain_sup(params), rel=1e-4)
        assert grid <= alpha_gain_sup(params) * (1 + 1e-12)
        assert np.all(alpha_bound(s, 0.0, params) == 0.0)
        for N in (0.3 * params.escape_speed, 3.0 * params.escape_speed):
            on_line = N / (2 * params.damping)
            assert float(alpha_bound(0.0, N, params)) == pytest.approx(on_line + min(N, params.escape_speed))
            assert float(documented_alpha_bound(0.0, N, params)) == pytest.approx(on_line + params.escape_speed)
    assert alpha_gain_sup(DEFAULT) == pytest.approx(np.sqrt(125.0))
    assert float(alpha_bound(0.0, 0.5)) == pytest.approx(0.5 / (2 * DEFAULT.damping) + 0.5)
    assert float(alpha_bound(0.0, 2.0)) == pytest.approx(2.0 / (2 * DEFAULT.damping) + DEFAULT.escape_speed)


@settings(max_examples=50, deadline=None)
@given(cfg=ll_configs(), params=st.sampled_from(PARAM_SETS))
def test_ll_row1_exact_and_alpha_bounded_everywhere(cfg: dict, params: LLParams) -> None:
    """Row 1 holds exactly everywhere; ``alpha`` obeys its bound (the band and the line included).

    * ``v cos g1 + D omega sin g1 = b1`` to ``1e-12`` relative to the size
      of the terms, ``|b1| + |x| + a1 (l1 + l1d) + |pdot1|`` (measured 3e-16),
      hence ``ldot_1 = a1 (l1d - l1)`` at the current instant: checked
      through :func:`front_velocity` as ``n_1 . (pdot' - pdot_1)``;
    * ``|alpha| <= alpha_bound`` (``|N| min(1 / |sd|, 1 / (2 lam)) + min(|N|, escape_speed) w``)
      and, in the band, the documented ``|N| / (2 lam) + escape_speed``;
      outside the band ``|alpha| = |N| / |sd|``;
    * ``|x| <= sqrt(b1^2 + alpha_bound^2)`` and
      ``<= sqrt(b1^2 + (alpha_gain_sup |N| + min(|N|, escape_speed))^2)``.

    Bounds get ``1e-9`` relative plus ``1e-12 |x|`` (rounding of ``t . x``).
    """
    q, D = cfg["q"], cfg["D"]
    u = ll_control(**cfg, params=params)
    assert np.all(np.isfinite(u))
    x = np.array([u[0], D * u[1]])
    _, b, _ = reference_ll(**cfg, params=params)
    row1, alpha, sd, c = _split(q, D, cfg["p1"], cfg["p2"], x)
    xn = float(np.linalg.norm(x))
    l1 = ll_lengths(q, D, cfg["p1"], cfg["p2"])[0]
    scale1 = abs(b[0]) + xn + cfg["gain"][0] * (l1 + cfg["l1d"]) + np.linalg.norm(cfg["pdot1"])
    assert abs(row1 - b[0]) <= 1e-12 * scale1, (row1, b[0])
    n1 = _unit(q, D, cfg["p1"])
    ldot1 = n1 @ (front_velocity(q, u, np.asarray(D)) - cfg["pdot1"])
    want = cfg["gain"][0] * (cfg["l1d"] - l1)
    assert abs(ldot1 - want) <= 1e-12 * scale1, (ldot1, want)
    N = b[0] * c - b[1]
    bound = float(alpha_bound(sd, N, params))
    slack = 1e-12 * (1.0 + xn)
    assert abs(alpha) <= bound * (1 + 1e-9) + slack, (alpha, bound, sd)
    assert abs(alpha) <= float(documented_alpha_bound(sd, N, params)) * (1 + 1e-9) + slack
    if abs(sd) >= params.sing_threshold * (1 + 1e-9):
        assert abs(alpha) == pytest.approx(bound, rel=1e-9, abs=slack)
    assert xn <= np.hypot(b[0], bound) * (1 + 1e-9) + slack
    sup_alpha = alpha_gain_sup(params) * abs(N) + min(abs(N), params.escape_speed)
    assert xn <= np.hypot(b[0], sup_alpha) * (1 + 1e-9) + slack


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
@pytest.mark.parametrize(
    ("center", "direction"),
    [
        ((5.0, 0.0), (0.0, 1.0)),  # between the leaders: gamma_1 - gamma_2 = pi on the line
        ((14.0, 0.0), (0.0, 1.0)),  # beyond leader 2: gamma_1 = gamma_2 on the line
        ((-3.0, 0.0), (0.0, 1.0)),  # beyond leader 1
        ((3.0, 0.0), (1.0, 1.5)),  # oblique crossing between the leaders
    ],
    ids=["between", "beyond-2", "beyond-1", "oblique"],
)
@pytest.mark.parametrize("theta", [0.0, 0.4, np.pi / 2, 2.5])
@pytest.mark.parametrize("regime", ["capped", "small-N"])
def test_ll_sweep_through_singular_line_is_bounded(
    center: tuple[float, float], direction: tuple[float, float], theta: float, regime: str, params: LLParams
) -> None:
    """Sweep the front point straight across the leader line; the law stays finite and bounded.

    The front point runs 3 m either side of ``center`` (on the leader line)
    along ``direction``; the sweep really crosses the line
    (``sin(gamma_1 - gamma_2)`` changes sign) and passes through the band and
    out of it. Targets ``(6, 7)`` (``"capped"``: ``|N| > escape_speed`` in the
    band, the push at its cap) or ``(6, l2d)`` with ``l2d`` making ``N = 0``
    where the sweep crosses the line (``"small-N"``: the push ``|N| w``, below
    the cap, near the crossing). At every point:

    * row 1 exact: ``|m_1 . x - b_1| <= 1e-12 (|b_1| + |x|)`` (measured 5e-16);
    * ``|alpha| <= alpha_bound`` (``|N| min(1 / |sd|, 1 / (2 lam)) + min(|N|, escape_speed) w``),
      in the band ``<=`` the documented ``|N| / (2 lam) + escape_speed``, outside
      ``= |N| / |sd|``; so ``|x| <= sqrt(b_1^2 + alpha_bound^2)`` and
      ``|x| <= sqrt(b_1^2 + (alpha_gain_sup |N| + min(|N|, escape_speed))^2)``. Relative
      ``1e-9`` (the test's geometry differs from the law's by rounding; the
      measured excess over the bound, where it is tight, is <= 5e-13 relative)
      plus ``1e-12 |x|`` (rounding of ``t . x``, which matters when
      ``|alpha| << |x|``);
    * away from the band both rows hold (exact eq. 6 inverse), to
      ``1e-12 (|b| + |x|) / sing_threshold``;
    * every 20th point equals :func:`reference_ll` (tolerance of
      :func:`test_ll_control_equals_reference`);

    and the output is continuous across the damping threshold (bisection).
    """
    D = 3.0
    unit = np.array(direction) / np.hypot(*direction)

    def pose_at(m: Array | float) -> Array:
        pf = np.array(center) + 3.0 * np.asarray(m, dtype=float)[..., None] * unit
        th = np.full(pf.shape[:-1], theta)
        return np.concatenate([pf - D * heading(th), th[..., None]], axis=-1)

    tau = np.linspace(-1.0, 1.0, 2001)
    q = pose_at(tau)
    args = (SING_P1, SING_PD1, SING_P2, SING_PD2, 6.0, 7.0, LL_GAIN)
    if regime == "small-N":
        # N is affine in l2d with slope -a_2: cancel it where the sweep crosses the line
        i0 = int(np.argmin(np.abs(_sin_gamma12(q, D, SING_P1, SING_P2))))
        b0 = _b_vector(q[i0], D, *args)
        c0 = float(_split(q[i0], D, SING_P1, SING_P2, np.zeros(2))[3])
        args = (*args[:5], 7.0 + (b0[0] * c0 - b0[1]) / LL_GAIN[1], LL_GAIN)
    u = ll_control(q, D, *args, params=params)
    assert np.all(np.isfinite(u))
    x = np.column_stack([u[:, 0], D * u[:, 1]])
    s12 = _sin_gamma12(q, D, SING_P1, SING_P2)
    assert np.min(s12) < 0 < np.max(s12)  # crosses the singular line
    b = _b_vector(q, D, *args)
    bnorm = np.linalg.norm(b, axis=-1)
    xnorm = np.linalg.norm(x, axis=-1)
    row1, alpha, sd, c = _split(q, D, SING_P1, SING_P2, x)
    band = np.abs(sd) < params.sing_threshold
    assert band.any() and not band.all()
    # row 1 (the length to leader 1) everywhere, band and line included
    res1 = np.abs(row1 - b[:, 0])
    assert np.all(res1 <= 1e-12 * (np.abs(b[:, 0]) + xnorm)), float(np.max(res1 / (np.abs(b[:, 0]) + xnorm)))
    N = b[:, 0] * c - b[:, 1]
    if regime == "capped":
        assert np.all(np.abs(N[band]) > params.escape_speed)
    else:
        assert np.any(np.abs(N[band]) < 0.5 * params.escape_speed)
    bound = alpha_bound(sd, N, params)
    slack = 1e-12 * (1.0 + xnorm)
    assert np.all(np.abs(alpha) <= bound * (1 + 1e-9) + slack)
    assert np.all(np.abs(alpha) <= documented_alpha_bound(sd, N, params) * (1 + 1e-9) + slack)
    np.testing.assert_allclose(np.abs(alpha[~band]), bound[~band], rtol=1e-9, atol=1e-12 * (1 + xnorm.max()))
    assert np.all(xnorm <= np.hypot(b[:, 0], bound) * (1 + 1e-9) + slack)
    sup_bound = np.hypot(b[:, 0], alpha_gain_sup(params) * np.abs(N) + np.minimum(np.abs(N), params.escape_speed))
    assert np.all(xnorm <= sup_bound * (1 + 1e-9) + slack)
    # away from the band: the exact solution of v cos g_k + D omega sin g_k = b_k
    far = np.abs(s12) >= params.sing_threshold * (1 + 1e-9)
    pf_chk = front_point(q, np.asarray(D))
    for k, p in enumerate((SING_P1, SING_P2)):
        n = (pf_chk - p) / np.linalg.norm(pf_chk - p, axis=-1, keepdims=True)
        lhs = x[:, 0] * np.sum(n * heading(theta), -1) + x[:, 1] * np.sum(n * normal(theta), -1)
        tol = 1e-12 * (bnorm[far] + xnorm[far]) / params.sing_threshold
        assert np.all(np.abs(lhs[far] - b[far, k]) <= tol), float(np.max(np.abs(lhs[far] - b[far, k]) / tol))
    # the reference, every 20th point
    ref_scale = (1 / params.sing_threshold**2 + 1 / params.damping**2) * 1e-11
    for i in range(0, tau.size, 20):
        cfg = dict(zip(("p1", "pdot1", "p2", "pdot2", "l1d", "l2d", "gain"), args, strict=True))
        cfg.update(q=q[i], D=D)
        err = min(float(np.max(np.abs(x[i] - x_ref))) for x_ref in reference_candidates(cfg, params))
        assert err <= ref_scale * (1 + bnorm[i] + params.escape_speed), (i, err)
    # continuity across |s| = threshold: bisect the crossing on the first half of the sweep
    lo, hi = tau[0], tau[int(np.argmin(np.abs(s12)))]
    assert abs(_sin_gamma12(pose_at(lo), D, SING_P1, SING_P2)) > params.sing_threshold
    assert abs(_sin_gamma12(pose_at(hi), D, SING_P1, SING_P2)) < params.sing_threshold
    while hi - lo > 1e-12:  # stop 3e-12 m apart: distinct points, branch not set by rounding
        mid = 0.5 * (lo + hi)
        if abs(_sin_gamma12(pose_at(mid), D, SING_P1, SING_P2)) > params.sing_threshold:
            lo = mid
        else:
            hi = mid
    u_out = ll_control(pose_at(lo), D, *args, params=params)  # exact branch
    u_in = ll_control(pose_at(hi), D, *args, params=params)  # damped branch
    np.testing.assert_allclose(u_out, u_in, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
@pytest.mark.parametrize("regime", ["capped", "below-cap"])
@pytest.mark.parametrize(
    ("q", "where", "push"),
    [
        (np.array([5.0, -3.0, np.pi / 2]), "between, heading across", -1.0),
        (np.array([2.0, 0.0, 0.0]), "between, heading along", -1.0),
        (np.array([12.0, 0.0, 0.0]), "beyond leader 2", -1.0),
        (np.array([-6.0, 3.0, -np.pi / 2]), "beyond leader 1", 1.0),
    ],
)
def test_ll_follower_exactly_on_singular_line(
    q: Array, where: str, push: float, regime: str, params: LLParams
) -> None:
    """Front point exactly collinear with the leaders: finite, row 1 kept, ``alpha = push min(|N|, escape_speed)``.

    On the line ``sd = 0`` (the unit vectors to both leaders are exactly
    horizontal, so their cross product is exactly zero) and ``sign(0) = +1``:
    the damped term vanishes and
    ``alpha = min(|N|, escape_speed) sign(c / l_1 - c^2 / l_2)``, ``N = b_1 c - b_2``,
    i.e. negative between the leaders (``c = -1``) and beyond leader 2
    (``l_2 < l_1``), positive beyond leader 1. Two regimes: ``"capped"``
    (targets 6, 7: ``|N| >= 3.7 > escape_speed``, ``|alpha| = escape_speed``)
    and ``"below-cap"`` (``l2d`` chosen so that ``|N| = escape_speed / 2``,
    ``|alpha| = |N|``). So ``|x| = sqrt(b_1^2 + min(|N|, escape_speed)^2)``
    exactly (``1e-12`` relative, also within the documented
    ``sqrt(b_1^2 + escape_speed^2)``) and ``x`` equals :func:`reference_ll`
    with that push.
    """
    D = 3.0
    pf = front_point(q, np.asarray(D))
    assert pf[1] == 0.0, where  # exactly on the leader line y = 0
    args = (SING_P1, SING_PD1, SING_P2, SING_PD2, 6.0, 7.0, LL_GAIN)
    g1, g2, l1, l2, b1, b2 = _reference_geometry(q, D, *args, params=params)
    c12 = float(np.cos(g1 - g2))
    if regime == "below-cap":
        # N is affine in l2d with slope -a_2: aim at |N| = escape_speed / 2, keeping the sign of N
        N7 = b1 * c12 - b2
        l2d = 7.0 + (N7 - 0.5 * params.escape_speed * _sign(N7)) / LL_GAIN[1]
        args = (*args[:5], l2d, LL_GAIN)
    u = ll_control(q, D, *args, params=params)
    assert np.all(np.isfinite(u))
    x = np.array([u[0], D * u[1]])
    assert _sign(0.0) * _sign(_escape_rate(c12, l1, l2, params)) == push
    x_ref, b, s12 = reference_ll(q, D, *args, params=params, away=push)
    assert abs(s12) < 1e-15  # sin(pi) in floating point
    bn = np.linalg.norm(b)
    assert bn > 0.1  # the leaders do push
    N = b[0] * c12 - b[1]
    if regime == "capped":
        assert abs(N) > 3 * params.escape_speed  # row 2 is far from met: the push is at its cap
    else:
        assert abs(N) == pytest.approx(0.5 * params.escape_speed, rel=1e-12)  # below the cap
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * (1 + bn))
    row1, alpha, sd, _ = _split(q, D, SING_P1, SING_P2, x)
    assert sd == 0.0
    xn = float(np.linalg.norm(x))
    assert abs(row1 - b[0]) <= 1e-12 * (abs(b[0]) + xn)
    size = min(abs(N), params.escape_speed)
    assert alpha == pytest.approx(push * size, rel=1e-12, abs=1e-12 * xn)
    assert abs(alpha) == pytest.approx(float(alpha_bound(0.0, N, params)) - abs(N) / (2 * params.damping), rel=1e-12)
    assert xn == pytest.approx(np.hypot(b[0], size), rel=1e-12)
    assert xn <= np.hypot(b[0], params.escape_speed) * (1 + 1e-12)


# Front points for the push test (static leaders SING_P1, SING_P2): near the line, and far out on the
# perpendicular bisector, where the leaders are 0.067 rad apart (sd = -+0.067) and the true rate
# c / l_1 - c^2 / l_2 = c (1 - c) / l is positive while c / l_1 - 1 / l_2 = (c - 1) / l is negative.
PUSH_POINTS = {
    "between": [(4.0, y) for y in (0.0, 0.05, -0.05, 0.2, -0.2)],
    "beyond-1": [(-4.0, y) for y in (0.0, 0.05, -0.05, 0.2, -0.2)],
    "beyond-2": [(14.0, y) for y in (0.0, 0.05, -0.05, 0.2, -0.2)],
    "far-bisector": [(5.0, 150.0), (5.0, -150.0), (5.5, 150.0)],
}


@pytest.mark.parametrize("params", PARAM_SETS, ids=PARAM_IDS)
@pytest.mark.parametrize("points", list(PUSH_POINTS.values()), ids=list(PUSH_POINTS))
def test_ll_escape_push_moves_front_point_off_the_line(points: list[tuple[float, float]], params: LLParams) -> None:
    """While row 2 is unmet the push moves the front point off the line; with both rows met there is none.

    Static leaders at ``(0, 0)``, ``(10, 0)``, front point on the line or in
    the band on either side (:data:`PUSH_POINTS`), two headings, gains
    ``a = (1, 2)``.

    * Both targets met (``b = 0``): ``x = 0`` exactly -- no push, the follower rests.
    * Leader 1's target met, leader 2's off by ``delta`` (``b = (0, a_2 delta)``,
      ``N = -a_2 delta``; ``delta = 0.15`` below the cap of every parameter
      set, ``-1.5`` above it): ``x = alpha t`` (row 1 holds, ``ldot_1 = 0``).
      The push, ``alpha`` minus the damped term ``N sd / (sd^2 + lam^2)``, has
      size ``min(|N|, escape_speed) w`` (1e-9 relative) and the direction that
      makes ``|sd|`` grow: ``sign(sd) push (c / l_1 - c^2 / l_2) > 0``, where
      ``d sd / dt = alpha (c / l_1 - c^2 / l_2)`` along the held motion is
      checked by fourth-order differences (1e-9 relative or 1e-12 absolute;
      measured <= 4e-11 absolute, and <= 3.2e-12 relative wherever the error
      exceeds 1e-12; the far points, rate ~1.5e-5, are within 5e-13).
      On the line (``sd = 0``, ``sign(0) = +1``) the damped term is zero and
      the front point goes to ``sd > 0``. At the far bisector points the line
      rate ``c / l_1 - 1 / l_2`` has the other sign: pushing by it would take
      the front point towards the line.
    """
    D = 3.0
    zero = np.zeros(2)
    for pf_xy in points:
        for theta in (0.0, 2.5):
            pf = np.array(pf_xy)
            q = np.array([*(pf - D * heading(theta)), theta])
            l1, l2 = ll_lengths(q, D, SING_P1, SING_P2)
            sd0 = float(_sin_gamma12(q, D, SING_P1, SING_P2))
            assert abs(sd0) < params.sing_threshold
            rest = ll_control(q, D, SING_P1, zero, SING_P2, zero, l1, l2, LL_GAIN, params=params)
            assert np.all(rest == 0.0), (pf_xy, theta, rest)  # b = 0: no push
            for delta in (0.15, -1.5):
                u = ll_control(q, D, SING_P1, zero, SING_P2, zero, l1, l2 + delta, LL_GAIN, params=params)
                assert np.all(np.isfinite(u))
                x = np.array([u[0], D * u[1]])
                b = _b_vector(q, D, SING_P1, zero, SING_P2, zero, l1, l2 + delta, LL_GAIN)
                assert b[0] == 0.0 and b[1] == pytest.approx(LL_GAIN[1] * delta, rel=1e-12)
                row1, alpha, sd, c = _split(q, D, SING_P1, SING_P2, x)
                assert abs(row1) <= 1e-12 * (1 + np.linalg.norm(x))
                N = b[0] * c - b[1]
                w = 1.0 - (sd / params.sing_threshold) ** 2
                lam2 = params.damping**2 * w
                push = alpha - N * sd / (sd * sd + lam2)
                size = min(abs(N), params.escape_speed)
                assert (abs(N) < params.escape_speed) == (delta > 0)  # both regimes
                assert abs(push) == pytest.approx(size * w, rel=1e-9), (pf_xy, theta, delta, push)
                rate = c / l1 - c * c / l2
                assert _sign(sd) * push * rate > 0, (pf_xy, theta, delta, push, rate)
                if sd0 == 0.0:
                    assert alpha == pytest.approx(push, rel=1e-12) and alpha * rate > 0

                def sd_along(t: float, q: Array = q, u: Array = u) -> Array:
                    return np.asarray(_sin_gamma12(step(q, u, t), D, SING_P1, SING_P2))

                fd = float(ddt(sd_along, 0.0, 1e-3 / (1.0 + np.abs(u).max())))
                assert fd == pytest.approx(alpha * rate, rel=1e-9, abs=1e-12), (pf_xy, theta, delta)


def test_ll_closed_loop_forced_through_singular_line() -> None:
    """A virtual leader passes by and drags the follower through the singular configuration.

    Leader 1 rests at the origin, leader 2 moves along ``x = 10`` at 2 m/s;
    targets ``l1d = 5``, ``l2d = 20`` are reachable only while the leaders are
    at least 15 m apart, so mid-run the best the follower can do is to sit on
    the leader line. Over the whole run (dt = 5 ms) states and inputs stay
    finite and, at every step, row 1 holds (``1e-12`` relative) and
    ``|alpha| <= alpha_bound`` (so ``|x| <= sqrt(b_1^2 + alpha_bound^2)``);
    ``sin(gamma_1 - gamma_2)`` changes sign (the follower went through the
    line) and gets within 1e-2 of zero. Row 1 holding, the length to leader 1
    follows ``5 + (l_1(0) - 5) exp(-t)`` throughout, to ``O(dt)``: within
    ``2.5 dt`` (measured 1.59 dt at dt = 10, 5 and 2.5 ms: first order).
    """
    dt, T, D = 5e-3, 20.0, 3.0
    q = np.array([-4.0, -3.0, 0.0])
    p1, pd1, pd2 = np.zeros(2), np.zeros(2), np.array([0.0, 2.0])
    gain = np.array([1.0, 1.0])
    steps = round(T / dt)
    s_hist = np.empty(steps + 1)
    l1_hist = np.empty(steps + 1)
    for k in range(steps + 1):
        p2 = np.array([10.0, -20.0 + 2.0 * k * dt])
        u = ll_control(q, D, p1, pd1, p2, pd2, 5.0, 20.0, gain)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(q))
        b = _b_vector(q, D, p1, pd1, p2, pd2, 5.0, 20.0, gain)
        x = np.array([u[0], D * u[1]])
        row1, alpha, s12, c = _split(q, D, p1, p2, x)
        xn = float(np.linalg.norm(x))
        assert abs(row1 - b[0]) <= 1e-12 * (abs(b[0]) + xn)
        bound = float(alpha_bound(s12, b[0] * c - b[1]))
        assert abs(alpha) <= bound * (1 + 1e-9) + 1e-12 * (1 + xn)
        assert xn <= np.hypot(b[0], bound) * (1 + 1e-9) + 1e-12 * (1 + xn)
        s_hist[k] = s12
        l1_hist[k] = ll_lengths(q, D, p1, p2)[0]
        q = step(q, u, dt)
    assert np.min(s_hist) < 0 < np.max(s_hist)
    assert np.min(np.abs(s_hist)) < 1e-2
    t = np.arange(steps + 1) * dt
    assert np.max(np.abs(l1_hist - (5.0 + (l1_hist[0] - 5.0) * np.exp(-t)))) <= 2.5 * dt


# Front point exactly on the leader line (the x-axis), heading along it; targets off the line. In the
# last two, leader 1's length is already at its target and leader 2's 0.4 m short: on the line
# N = -0.8, below the default push cap.
ESCAPE_CASES = {
    "between, towards leader 2": ((4.0, 0.0), 0.0, 6.0, 7.0),
    "between, towards leader 1": ((4.0, 0.0), np.pi, 6.0, 7.0),
    "beyond, leader 1 nearer, outwards": ((-4.0, 0.0), np.pi, 5.0, 12.0),
    "beyond, leader 1 nearer, inwards": ((-4.0, 0.0), 0.0, 5.0, 12.0),
    "beyond, leader 2 nearer, outwards": ((14.0, 0.0), 0.0, 12.0, 5.0),
    "beyond, leader 2 nearer, inwards": ((14.0, 0.0), np.pi, 12.0, 5.0),
    "between, near targets, towards leader 2": ((4.0, 0.0), 0.0, 4.0, 6.4),
    "between, near targets, towards leader 1": ((4.0, 0.0), np.pi, 4.0, 6.4),
}


def _run_static(
    pf0: Array, th0: Array, l1d: Array, l2d: Array, params: LLParams, dt: float, T: float
) -> tuple[Array, Array, Array]:
    """Closed-loop l-l (exact step, batched) with static leaders at ``SING_P1``, ``SING_P2``, gains ``LL_GAIN``.

    Parameters
    ----------
    pf0 : ndarray, shape (K, 2)
        Initial front points (``D = 3``).
    th0, l1d, l2d : ndarray, shape (K,)
        Initial headings and target lengths.
    params : LLParams
    dt, T : float
        Step and horizon.

    Returns
    -------
    t : ndarray, shape (N + 1,)
    lengths : ndarray, shape (N + 1, K, 2)
    s12 : ndarray, shape (N + 1, K)
    """
    D = 3.0
    q = np.column_stack([pf0 - D * heading(th0), th0])
    zero = np.zeros(2)
    steps = round(T / dt)
    lengths = np.empty((steps + 1, len(th0), 2))
    s12 = np.empty((steps + 1, len(th0)))
    for k in range(steps + 1):
        lengths[k] = np.stack(ll_lengths(q, D, SING_P1, SING_P2), axis=-1)
        s12[k] = _sin_gamma12(q, D, SING_P1, SING_P2)
        u = ll_control(q, D, SING_P1, zero, SING_P2, zero, l1d, l2d, LL_GAIN, params=params)
        assert np.all(np.isfinite(u))
        q = step(q, u, dt)
    return np.arange(steps + 1) * dt, lengths, s12


def _run_escape(params: LLParams, dt: float, T: float) -> tuple[Array, Array, Array]:
    """All :data:`ESCAPE_CASES` at once (:func:`_run_static`)."""
    cases = list(ESCAPE_CASES.values())
    pf0 = np.array([c[0] for c in cases])
    th0 = np.array([c[1] for c in cases])
    l1d, l2d = np.array([c[2] for c in cases]), np.array([c[3] for c in cases])
    return _run_static(pf0, th0, l1d, l2d, params, dt, T)


@pytest.mark.parametrize(
    ("params", "exit_time"),
    [
        pytest.param(DEFAULT, 0.15, id="default"),
        pytest.param(LLParams(sing_threshold=0.3, damping=0.5), 1.0, id="wide"),
        pytest.param(LLParams(damping=0.02), 0.05, id="light-damping"),
    ],
)
def test_ll_closed_loop_escapes_singular_line(params: LLParams, exit_time: float) -> None:
    """A follower started exactly on the singular line leaves it, then reaches its targets (no stall).

    Two static leaders at ``(0, 0)`` and ``(10, 0)``, gains ``a = (1, 2)``, the
    front point on the x-axis (``sd = 0`` exactly) between the leaders or
    beyond both (either leader nearer), heading along the axis either way
    (:data:`ESCAPE_CASES`); the targets are off the line (outside the band),
    row 2 is unmet on the line, with the push at its cap or below it
    (``|N| = 0.8``). Exact step, 8 s at dt = 2 ms (and the first 1.5 s again
    at 1 ms):

    * ``|sd|`` exceeds ``sing_threshold`` within ``exit_time`` (0.15 s default,
      1 s wide band, 0.05 s light damping; measured 0.078, 0.67, 0.024 s) and
      never comes back into the band;
    * row 1 holds all along, so ``l_1`` follows ``l1d + (l_1(0) - l1d) exp(-a_1 t)``
      from ``t = 0`` -- on the line, in the band and after it -- within
      ``40 dt`` (measured <= 22 dt, light damping, heading towards the
      leaders), and first order: the deviation halves with ``dt`` (ratio in
      ``[1.8, 2.2]``, measured 1.96-2.06);
    * after the exit the exact law makes ``l_2`` follow its exponential from
      the exit, within ``15 dt`` (measured <= 7 dt);
    * at 8 s both lengths are within 2e-3 m of their targets (measured 7e-4,
      i.e. ``2 exp(-8)``).
    """
    dt, T, T_fine = 2e-3, 8.0, 1.5
    s0 = params.sing_threshold
    a1, a2 = LL_GAIN
    targets = np.array([[c[2], c[3]] for c in ESCAPE_CASES.values()])
    t, L, S = _run_escape(params, dt, T)
    assert np.all(S[0] == 0.0)  # exactly on the line
    out = np.abs(S) > s0
    for j, name in enumerate(ESCAPE_CASES):
        assert out[:, j].any(), name
        k_exit = int(np.argmax(out[:, j]))
        assert t[k_exit] <= exit_time, (name, t[k_exit])
        assert np.all(out[k_exit:, j]), (name, "back in the band")
        l1d, l2d = targets[j]
        dev1 = float(np.max(np.abs(L[:, j, 0] - (l1d + (L[0, j, 0] - l1d) * np.exp(-a1 * t)))))
        assert dev1 <= 40 * dt, (name, dev1 / dt)
        te = t[k_exit:] - t[k_exit]
        dev2 = float(np.max(np.abs(L[k_exit:, j, 1] - (l2d + (L[k_exit, j, 1] - l2d) * np.exp(-a2 * te)))))
        assert dev2 <= 15 * dt, (name, dev2 / dt)
        assert np.max(np.abs(L[-1, j] - targets[j])) <= 2e-3, (name, L[-1, j])
    # first order in dt: the l_1 deviation over the first 1.5 s (where it peaks) halves with dt
    t_f, L_f, _ = _run_escape(params, dt / 2, T_fine)
    k_f = round(T_fine / dt)

    def l1_deviation(t: Array, L: Array) -> Array:
        return np.max(np.abs(L[..., 0] - targets[:, 0] - (L[0, :, 0] - targets[:, 0]) * np.exp(-a1 * t[:, None])), 0)

    coarse = l1_deviation(t[: k_f + 1], L[: k_f + 1])
    fine = l1_deviation(t_f, L_f)
    ratio = coarse / fine
    assert np.all((1.8 <= ratio) & (ratio <= 2.2)), ratio


# Leaders SING_P1, SING_P2; targets l1d = 20, l2d = 29.9: the places lie just off the line beyond
# leader 1, at sd = -+10 y / (l1d l2d) = -+0.0577 (inside the default band). Starts: beyond the
# target (farther from the line, both sides), between it and the line, exactly on the line, and
# outside the band.
BAND_TARGET = (20.0, 29.9)
BAND_STARTS = [
    ((-18.0, 6.0), 0.0),
    ((-15.0, -12.0), 2.0),
    ((-10.0, 17.0), 0.0),
    ((-22.0, 1.0), 1.0),
    ((-19.0, -2.0), -2.0),
    ((-20.5, 0.0), np.pi / 2),
]


@pytest.mark.parametrize("params", [DEFAULT, LLParams(damping=0.02)], ids=["default", "light-damping"])
def test_ll_closed_loop_reaches_target_inside_band(params: LLParams) -> None:
    """A target inside the band but off the line is reached exactly, from either side of it.

    :data:`BAND_TARGET` (``sd = -+0.0577`` at the target, threshold 0.1) from
    the :data:`BAND_STARTS` (``|sd(0)|`` from 0 to 0.33; static leaders, exact
    step, dt = 10 ms, 30 s): both lengths end within ``1e-6`` m of their
    targets (measured <= 1.3e-8), with the front point at the target's
    ``sd``, inside the band. The push, ``min(|N|, escape_speed) w``, vanishes
    with the row-2 residual; a push of constant size ``escape_speed w`` held
    ``l_2`` short of ``l2d`` at a false rest, by 3.9 cm here (2.0 cm with light
    damping; 6.3 cm with gains ``(1, 1)``).

    Not with ``sing_threshold = 0.3, damping = 0.5``: below the push cap the
    push outweighs the damped term wherever ``w > |sd| / (sd^2 + lam^2)``
    (there ``|sd| < ~0.15``; ``< ~0.01`` by default), and a follower coming
    from beyond this target rests at ``|sd| = 0.146``, 0.55 m short of ``l2d``.
    """
    l1d, l2d = BAND_TARGET
    x = (100.0 + l1d**2 - l2d**2) / 20.0  # the target (x, +-y) from the two circles
    y = np.sqrt(l1d**2 - x * x)
    sd_target = 10.0 * y / (l1d * l2d)
    assert 0.05 < sd_target < params.sing_threshold  # inside the band, off the line
    pf0 = np.array([s[0] for s in BAND_STARTS])
    th0 = np.array([s[1] for s in BAND_STARTS])
    k = len(BAND_STARTS)
    _, L, S = _run_static(pf0, th0, np.full(k, l1d), np.full(k, l2d), params, 1e-2, 30.0)
    s_start = np.abs(S[0])
    assert s_start.min() == 0.0 and np.any(s_start > sd_target) and np.any((0 < s_start) & (s_start < sd_target))
    assert s_start.max() > params.sing_threshold
    err = np.max(np.abs(L[-1] - [l1d, l2d]), axis=-1)
    assert np.all(err <= 1e-6), err
    np.testing.assert_allclose(np.abs(S[-1]), sd_target, rtol=1e-5)


@pytest.mark.parametrize("name", ["sing_threshold", "damping", "min_length", "escape_speed"])
@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (float("inf"), "expected a finite number, got inf"),
        (float("-inf"), "expected a finite number, got -inf"),
        (float("nan"), "expected a finite number, got nan"),
        (0.0, "expected a value > 0, got 0"),
        (-1.0, "expected a value > 0, got -1"),
    ],
)
def test_llparams_rejects_non_finite_and_non_positive(name: str, value: float, expected: str) -> None:
    """Every ``LLParams`` field must be finite and > 0 (an infinite ``escape_speed`` would push unboundedly)."""
    with pytest.raises(ValueError, match=re.escape(f"ll.{name}: {expected}")) as err:
        LLParams(**{name: value})
    assert isinstance(err.value, ScenarioError) and (err.value.key, err.value.message) == (f"ll.{name}", expected)
    assert getattr(LLParams(**{name: 0.5}), name) == 0.5


@pytest.mark.parametrize("gap", [0.0, 1e-7], ids=["coincident", "within-min-length"])
def test_ll_leader_on_front_point_is_straight_ahead(gap: float) -> None:
    """A leader on (or within min_length of) the front point counts as straight ahead.

    Its unit vector is ``-e(theta)`` (``gamma_1 = pi``), so the output is finite,
    equals the law with that direction, and matches a leader genuinely ahead at
    ``2 min_length`` (continuity). With the other leader off the heading line
    the exact branch holds: ``-v = b_1``.
    """
    D, theta = 2.0, 0.7
    q = np.array([1.0, -1.0, theta])
    pf = front_point(q, np.asarray(D))
    e = heading(theta)
    p2, pd1, pd2 = pf + np.array([-6.0, 4.0]), np.array([0.4, -0.2]), np.array([0.3, 0.9])
    l1d, l2d = 4.0, 5.0
    p1 = pf + gap * normal(theta)  # off-axis but closer than min_length
    u = ll_control(q, D, p1, pd1, p2, pd2, l1d, l2d, LL_GAIN)
    assert np.all(np.isfinite(u))
    x_ref, _, s12 = reference_ll(q, D, p1, pd1, p2, pd2, l1d, l2d, LL_GAIN)
    assert abs(s12) >= DEFAULT.sing_threshold
    np.testing.assert_allclose([u[0], D * u[1]], x_ref, rtol=0, atol=1e-12)
    # n_1 = -e(theta): b_1 = a_1 (l1d - l_1) - e . pdot_1 and the first row of M is (-1, 0)
    l1 = np.hypot(*(pf - p1))
    assert -u[0] == pytest.approx(LL_GAIN[0] * (l1d - l1) - e @ pd1, abs=1e-12)
    ahead = ll_control(q, D, pf + 2 * DEFAULT.min_length * e, pd1, p2, pd2, l1d, l2d, LL_GAIN)
    np.testing.assert_allclose(u, ahead, rtol=0, atol=1e-5)


def test_ll_both_leaders_on_front_point_is_finite() -> None:
    """Both leaders on the front point: both rows ``(-1, 0)``, fully singular, still finite.

    No floating-point exception is raised (lengths are floored at
    ``min_length``, also in the push direction). Row 1 holds (``-v = b_1``)
    and ``|alpha| = min(|N|, escape_speed)``
    (``sd = 0``, ``c = 1``, ``N = b_1 - b_2 = l_1^d - cos 0.3 - 10 + sin 0.3``: 6.66
    and 0.66 for ``l_1^d = 4``, 10, above and below the cap), so ``|x| = sqrt(b_1^2 + min(|N|, escape_speed)^2)``.
    ``c / l_1 - c^2 / l_2`` is zero up to rounding here, so either push
    direction is accepted.
    """
    D = 3.0
    q = np.array([0.0, 0.0, 0.3])
    pf = front_point(q, np.asarray(D))
    for l1d, capped in ((4.0, True), (10.0, False)):
        with np.errstate(divide="raise", invalid="raise", over="raise"):
            u = ll_control(q, D, pf, np.array([1.0, 0.0]), pf, np.array([0.0, 1.0]), l1d, 5.0, LL_GAIN)
        assert np.all(np.isfinite(u))
        cfg = {
            "q": q, "D": D, "p1": pf, "pdot1": np.array([1.0, 0.0]), "p2": pf, "pdot2": np.array([0.0, 1.0]),
            "l1d": l1d, "l2d": 5.0, "gain": LL_GAIN,
        }
        _, b, _ = reference_ll(**cfg)
        assert b[0] - b[1] == pytest.approx(l1d - np.cos(0.3) - 10.0 + np.sin(0.3), abs=1e-12)
        assert (abs(b[0] - b[1]) > DEFAULT.escape_speed) == capped
        cands = reference_candidates(cfg)
        assert len(cands) == 2
        x = np.array([u[0], D * u[1]])
        assert min(float(np.max(np.abs(x - c))) for c in cands) <= 1e-12
        assert -u[0] == pytest.approx(b[0], abs=1e-12)
        size = min(abs(b[0] - b[1]), DEFAULT.escape_speed)
        assert np.linalg.norm(x) == pytest.approx(np.hypot(b[0], size), rel=1e-12)


# ---------------------------------------------------------------------------
# l-psi
# ---------------------------------------------------------------------------


def test_lpsi_converges_for_moving_turning_leader() -> None:
    """Length and bearing converge to (ld, psid) behind a leader on a circle.

    The point error ``p* - p'`` (``p* = p1 + ld e(theta1 + psid)``) follows
    ``e0 exp(-K t)``, K = diag(1.5, 2), within ``k_max |e0|_inf dt`` (O(dt),
    measured 0.22 k_max |e0| dt); after 6 s the length is within 2e-3 m of
    ``ld`` and the bearing within 1e-3 rad (measured 5e-4 m and 2e-4 rad).
    """
    dt, T, D = 1e-3, 6.0, 1.0
    ld, psid = 5.0, 2.5
    gain = np.array([1.5, 2.0])
    q1, u1 = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.3])
    q = np.array([6.0, -5.0, 2.0])
    steps = round(T / dt)
    errs = np.empty((steps + 1, 2))
    for k in range(steps + 1):
        pd1 = u1[0] * heading(q1[2])
        target = q1[:2] + ld * heading(q1[2] + psid)
        errs[k] = target - front_point(q, np.asarray(D))
        u = lpsi_control(q, D, q1[:2], pd1, q1[2], u1[1], ld, psid, gain)
        if k < steps:
            q = step(q, u, dt)
            q1 = step(q1, u1, dt)
    t = np.arange(steps + 1) * dt
    model = errs[0] * np.exp(-gain * t[:, None])
    assert np.max(np.abs(errs[0])) > 3.0
    assert np.max(np.abs(errs - model)) <= gain.max() * np.max(np.abs(errs[0])) * dt
    rel = front_point(q, np.asarray(D)) - q1[:2]
    length = np.hypot(*rel)
    psi = np.arctan2(rel[1], rel[0]) - q1[2]
    assert length == pytest.approx(ld, abs=2e-3)
    assert abs(wrap_angle(psi - psid)) < 1e-3


@settings(max_examples=50, deadline=None)
@given(
    q=st.tuples(_floats(-20, 20), _floats(-20, 20), _floats(-np.pi, np.pi)).map(np.array),
    q1=st.tuples(_floats(-20, 20), _floats(-20, 20), _floats(-np.pi, np.pi)).map(np.array),
    u1=st.tuples(_floats(-3, 3), _floats(-2, 2)).map(np.array),
    D=_floats(0.5, 4),
    ld=_floats(0.5, 15),
    psid=_floats(-np.pi, np.pi),
    gain=st.tuples(_floats(0.1, 5), _floats(0.1, 5)).map(np.array),
)
def test_lpsi_point_error_rate_is_minus_K_e(
    q: Array, q1: Array, u1: Array, D: float, ld: float, psid: float, gain: Array
) -> None:
    """d/dt (p* - p') = -K (p* - p') at the current instant, leader on its exact motion."""
    u = lpsi_control(q, D, q1[:2], u1[0] * heading(q1[2]), q1[2], u1[1], ld, psid, gain)

    def err(t: float) -> Array:
        qt, q1t = step(q, u, t), step(q1, u1, t)
        return q1t[:2] + ld * heading(q1t[2] + psid) - front_point(qt, np.asarray(D))

    h = 1e-3 / (1.0 + abs(u[1]) + abs(u1[1]))
    e0 = err(0.0)
    scale = 1.0 + np.linalg.norm(u) * (1 + D) + np.linalg.norm(gain * e0)
    np.testing.assert_allclose(ddt(err, 0.0, h), -gain * e0, rtol=0, atol=1e-7 * scale)


# ---------------------------------------------------------------------------
# batching
# ---------------------------------------------------------------------------

_e = _floats(-10, 10)


@settings(max_examples=50, deadline=None)
@given(
    q=hnp.arrays(np.float64, (7, 3, 3), elements=_e),
    D=hnp.arrays(np.float64, (7, 3), elements=_floats(0.5, 4)),
    p1=hnp.arrays(np.float64, (7, 3, 2), elements=_e),
    pd1=hnp.arrays(np.float64, (7, 3, 2), elements=_e),
    p2=hnp.arrays(np.float64, (7, 3, 2), elements=_e),
    pd2=hnp.arrays(np.float64, (7, 3, 2), elements=_e),
    l1d=hnp.arrays(np.float64, (7, 3), elements=_floats(0.5, 10)),
    l2d=hnp.arrays(np.float64, (7, 3), elements=_floats(0.5, 10)),
    gain=hnp.arrays(np.float64, (7, 3, 2), elements=_floats(0.1, 5)),
)
def test_ll_batched_equals_loop(
    q: Array, D: Array, p1: Array, pd1: Array, p2: Array, pd2: Array,
    l1d: Array, l2d: Array, gain: Array,
) -> None:
    """ll_control and lpsi_control on (7, 3) batches equal 21 single calls to 1e-12.

    Two entries are forced singular (front point between the leaders, on their
    line) and one has leader 1 on the front point, so every branch is batched.
    """
    pf = front_point(q, D)
    p1, p2 = p1.copy(), p2.copy()
    p1[0, 0], p2[0, 0] = pf[0, 0] - [3.0, 0.0], pf[0, 0] + [4.0, 0.0]
    p1[1, 1] = pf[1, 1]
    p1[2, 2], p2[2, 2] = pf[2, 2] + [0.0, 2.0], pf[2, 2] + [0.0, 5.0]
    u = ll_control(q, D, p1, pd1, p2, pd2, l1d, l2d, gain)
    w = lpsi_control(q, D, p1, pd1, q[..., 2] + 1.0, gain[..., 0] - 1.0, l1d, l2d, gain)
    assert u.shape == (7, 3, 2) and w.shape == (7, 3, 2)
    assert np.all(np.isfinite(u))
    for i in range(7):
        for j in range(3):
            one = ll_control(
                q[i, j], D[i, j], p1[i, j], pd1[i, j], p2[i, j], pd2[i, j],
                l1d[i, j], l2d[i, j], gain[i, j],
            )
            np.testing.assert_allclose(u[i, j], one, rtol=1e-12, atol=1e-12)
            one = lpsi_control(
                q[i, j], D[i, j], p1[i, j], pd1[i, j], q[i, j, 2] + 1.0, gain[i, j, 0] - 1.0,
                l1d[i, j], l2d[i, j], gain[i, j],
            )
            np.testing.assert_allclose(w[i, j], one, rtol=1e-12, atol=1e-12)
