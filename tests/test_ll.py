"""Property tests of l-l control (paper eq. 6) and l-psi control.

* Away from the singular line, ``ll_control`` is the exact inverse of eq. 6:
  the commanded motion gives ``ldot_k = a_k (l_k^d - l_k)`` instantaneously
  and, in closed loop with the exact step, the simulated lengths obey that
  ODE to ``O(dt)`` -- with unicycle leaders and with a virtual leader on a
  circle.
* Near and on the singular line ``sin(gamma_1 - gamma_2) = 0`` the output is
  finite and bounded by ``beta(s) |b|`` with ``beta`` derived from
  :class:`formation.params.LLParams` (see :func:`dls_gain_bound`), along swept
  paths crossing the leader line and along a closed-loop run forced through it.
* A leader on the front point (closer than ``min_length``) is treated as
  straight ahead.
* ``lpsi_control`` drives length and bearing to their targets.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from formation.control.ll import ll_control, ll_lengths, lpsi_control
from formation.kinematics import front_point, front_velocity, heading, normal, step, wrap_angle
from formation.params import LLParams

Array = NDArray[np.float64]

DEFAULT = LLParams()


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Bounded finite floats in ``[lo, hi]`` (no NaN, no infinity)."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _vec(lo: float, hi: float) -> st.SearchStrategy[Array]:
    """Planar vectors with both components in ``[lo, hi]``."""
    return st.tuples(_floats(lo, hi), _floats(lo, hi)).map(np.array)


def ddt(f: Callable[[float], Array], t: float, h: float) -> Array:
    """Fourth-order central difference ``f'(t)`` (truncation ``h**4 f^(5) / 30``).

    Parameters
    ----------
    f : callable
        Function of one scalar returning an array.
    t : float
        Where to differentiate.
    h : float
        Difference step.

    Returns
    -------
    ndarray
        Approximate derivative, same shape as ``f(t)``.
    """
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


# ---------------------------------------------------------------------------
# an independent reference of the law and of its bound
# ---------------------------------------------------------------------------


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

    Returns
    -------
    x : ndarray, shape (2,)
        ``(v, D omega)``: eq. 6 inverted with ``gamma_k = atan2(p' - p_k) - theta``
        when ``|sin(gamma_1 - gamma_2)| >= sing_threshold``; otherwise damped
        least squares with ``lam^2 = damping^2 (1 - (s / sing_threshold)^2)``.
    b : ndarray, shape (2,)
        ``b_k = a_k (l_k^d - l_k) + n_k . pdot_k``.
    s12 : float
        ``sin(gamma_1 - gamma_2)``.
    """
    th = q[2]
    pf = q[:2] + D * np.array([np.cos(th), np.sin(th)])
    gam, b = [], []
    for p, pd, ld, a in ((p1, pdot1, l1d, gain[0]), (p2, pdot2, l2d, gain[1])):
        d = pf - p
        length = float(np.hypot(d[0], d[1]))
        n = d / length if length > params.min_length else -np.array([np.cos(th), np.sin(th)])
        gam.append(np.arctan2(n[1], n[0]) - th)
        b.append(a * (ld - length) + float(n @ pd))
    g1, g2 = gam
    b1, b2 = b
    s12 = float(np.sin(g1 - g2))
    if abs(s12) >= params.sing_threshold:
        v = (b2 * np.sin(g1) - b1 * np.sin(g2)) / s12
        dw = (b1 * np.cos(g2) - b2 * np.cos(g1)) / s12
        x = np.array([v, dw])
    else:
        M = np.array([[np.cos(g1), np.sin(g1)], [np.cos(g2), np.sin(g2)]])
        lam2 = params.damping**2 * (1.0 - (abs(s12) / params.sing_threshold) ** 2)
        x = np.linalg.solve(M.T @ M + lam2 * np.eye(2), M.T @ np.array(b))
    return x, np.array(b), s12


def dls_gain_bound(s: Array | float, params: LLParams = DEFAULT) -> Array:
    """Bound ``beta(s)`` with ``|x|_2 <= beta(s) |b|_2`` for the l-l solve.

    ``M`` has unit rows, so its singular values satisfy
    ``sigma^2 = 1 -+ sqrt(1 - s^2)`` with ``s = |sin(gamma_1 - gamma_2)|``.
    The damped solution is ``x = sum_i sigma_i / (sigma_i^2 + lam^2) (u_i . b) v_i``
    and ``sigma / (sigma^2 + lam^2) <= min(1 / sigma, 1 / (2 lam))``; the larger
    singular value is ``>= 1``. Hence
    ``beta(s) = max(1, min(1 / sigma_min(s), 1 / (2 lam(s))))``, which on the line
    (``s = 0``) is the docstring's ``1 / (2 damping)``.

    Parameters
    ----------
    s : float or ndarray
        ``|sin(gamma_1 - gamma_2)|``.
    params : LLParams
        ``sing_threshold`` and ``damping``.

    Returns
    -------
    ndarray
        ``beta(s)``.
    """
    s = np.abs(np.asarray(s, dtype=float))
    s0, lam_max = params.sing_threshold, params.damping
    sig_min = np.sqrt(s * s / (1.0 + np.sqrt(np.clip(1.0 - s * s, 0.0, 1.0))))
    lam = lam_max * np.sqrt(np.clip(1.0 - (s / s0) ** 2, 0.0, 1.0))
    with np.errstate(divide="ignore"):
        inv_sig = np.where(sig_min > 0, 1.0 / np.where(sig_min > 0, sig_min, 1.0), np.inf)
        inv_lam = np.where(lam > 0, 1.0 / (2.0 * np.where(lam > 0, lam, 1.0)), np.inf)
    return np.maximum(1.0, np.minimum(inv_sig, inv_lam))


def dls_gain_sup(params: LLParams = DEFAULT) -> float:
    """``sup_s beta(s)``: one number bounding ``|x| / |b|`` everywhere (~15.0 by default)."""
    s = np.unique(np.concatenate([np.linspace(0.0, 1.0, 200001), [params.sing_threshold]]))
    return float(np.max(dls_gain_bound(s, params)))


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
@given(cfg=ll_configs())
def test_ll_control_equals_reference(cfg: dict) -> None:
    """ll_control = eq. 6 inverse (|s| >= threshold) or the documented DLS (below).

    Tolerance ``1e-9 beta(s) (1 + |b|)``: both sides are a 2x2 solve whose
    condition number is at most ~400 (normal equations at the threshold).
    """
    u = ll_control(**cfg)
    x_ref, b, s12 = reference_ll(**cfg)
    assert np.all(np.isfinite(u))
    x = np.array([u[0], cfg["D"] * u[1]])
    tol = 1e-9 * float(dls_gain_bound(s12)) * (1.0 + np.linalg.norm(b))
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=tol)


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
PARAM_SETS = [DEFAULT, LLParams(sing_threshold=0.3, damping=0.5), LLParams(damping=0.02)]


def test_dls_gain_sup_default_value() -> None:
    """The bound for the default LLParams is ~15.0 (set by 1 / sigma_min near the threshold)."""
    assert 13.0 < dls_gain_sup(DEFAULT) < 16.0
    assert float(dls_gain_bound(0.0)) == pytest.approx(1.0 / (2 * DEFAULT.damping))


@pytest.mark.parametrize("params", PARAM_SETS, ids=["default", "wide", "light-damping"])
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
def test_ll_sweep_through_singular_line_is_bounded(
    center: tuple[float, float], direction: tuple[float, float], theta: float, params: LLParams
) -> None:
    """Sweep the front point straight across the leader line; the law stays finite and bounded.

    The front point runs 3 m either side of ``center`` (on the leader line)
    along ``direction``.

    At every point: ``|(v, D omega)|_2 <= beta(s) |b|_2`` (pointwise bound of
    :func:`dls_gain_bound`), hence ``|v|, |D omega| <= sup beta |b|``; away from
    the band it is the exact eq. 6 inverse. The sweep really crosses the line
    (``sin(gamma_1 - gamma_2)`` changes sign) and the output is continuous
    across the damping threshold.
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
    u = ll_control(q, D, *args, params=params)
    assert np.all(np.isfinite(u))
    x = np.column_stack([u[:, 0], D * u[:, 1]])
    s12 = _sin_gamma12(q, D, SING_P1, SING_P2)
    assert np.min(s12) < 0 < np.max(s12)  # crosses the singular line
    b = _b_vector(q, D, *args)
    bnorm = np.linalg.norm(b, axis=-1)
    xnorm = np.linalg.norm(x, axis=-1)
    assert np.all(xnorm <= dls_gain_bound(s12, params) * bnorm * (1 + 1e-9) + 1e-12)
    sup = dls_gain_sup(params)
    assert np.all(np.abs(x) <= sup * bnorm[:, None] * (1 + 1e-9) + 1e-12)
    # away from the band: the exact solution of v cos g_k + D omega sin g_k = b_k
    far = np.abs(s12) >= params.sing_threshold * (1 + 1e-9)
    pf_chk = front_point(q, np.asarray(D))
    for k, p in enumerate((SING_P1, SING_P2)):
        n = (pf_chk - p) / np.linalg.norm(pf_chk - p, axis=-1, keepdims=True)
        lhs = x[:, 0] * np.sum(n * heading(theta), -1) + x[:, 1] * np.sum(n * normal(theta), -1)
        np.testing.assert_allclose(lhs[far], b[far, k], rtol=0, atol=1e-9 * (1 + bnorm[far].max()))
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


@pytest.mark.parametrize("params", PARAM_SETS, ids=["default", "wide", "light-damping"])
@pytest.mark.parametrize(
    ("q", "where"),
    [
        (np.array([5.0, -3.0, np.pi / 2]), "between, heading across"),
        (np.array([2.0, 0.0, 0.0]), "between, heading along"),
        (np.array([12.0, 0.0, 0.0]), "beyond leader 2"),
        (np.array([-6.0, 3.0, -np.pi / 2]), "beyond leader 1"),
    ],
)
def test_ll_follower_exactly_on_singular_line(q: Array, where: str, params: LLParams) -> None:
    """Front point exactly collinear with the leaders: finite, = full DLS, |x| <= |b| / (2 damping).

    On the line ``M`` has rank one (singular values ``sqrt 2`` and 0), so the
    damped solution is ``sqrt(2) / (2 + damping^2) (u_1 . b) v_1``: its norm is
    at most ``|b| sqrt 2 / (2 + damping^2)``, below the docstring's ``|b| / (2 damping)``.
    """
    D = 3.0
    pf = front_point(q, np.asarray(D))
    assert pf[1] == 0.0, where  # exactly on the leader line y = 0
    args = (SING_P1, SING_PD1, SING_P2, SING_PD2, 6.0, 7.0, LL_GAIN)
    u = ll_control(q, D, *args, params=params)
    assert np.all(np.isfinite(u))
    x = np.array([u[0], D * u[1]])
    x_ref, b, s12 = reference_ll(q, D, *args, params=params)
    assert abs(s12) < 1e-15  # sin(pi) in floating point
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * (1 + np.linalg.norm(b)))
    bn = np.linalg.norm(b)
    assert bn > 0.1  # the leaders do push
    assert np.linalg.norm(x) <= bn / (2 * params.damping) + 1e-12
    assert np.linalg.norm(x) <= bn * np.sqrt(2) / (2 + params.damping**2) + 1e-12


def test_ll_closed_loop_forced_through_singular_line() -> None:
    """A virtual leader passes by and drags the follower through the singular configuration.

    Leader 1 rests at the origin, leader 2 moves along ``x = 10`` at 2 m/s;
    targets ``l1d = 5``, ``l2d = 20`` are reachable only while the leaders are
    at least 15 m apart, so mid-run the best the follower can do is to sit on
    the leader line. Over the whole run (dt = 5 ms) states and inputs stay
    finite, ``|(v, D omega)| <= beta(s) |b|`` at every step, ``sin(gamma_1 -
    gamma_2)`` changes sign (the follower went through the line) and gets
    within 1e-2 of zero.
    """
    dt, T, D = 5e-3, 20.0, 3.0
    q = np.array([-4.0, -3.0, 0.0])
    p1, pd1, pd2 = np.zeros(2), np.zeros(2), np.array([0.0, 2.0])
    gain = np.array([1.0, 1.0])
    steps = round(T / dt)
    s_hist = np.empty(steps + 1)
    for k in range(steps + 1):
        p2 = np.array([10.0, -20.0 + 2.0 * k * dt])
        u = ll_control(q, D, p1, pd1, p2, pd2, 5.0, 20.0, gain)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(q))
        s12 = float(_sin_gamma12(q, D, p1, p2))
        b = _b_vector(q, D, p1, pd1, p2, pd2, 5.0, 20.0, gain)
        x = np.array([u[0], D * u[1]])
        assert np.linalg.norm(x) <= float(dls_gain_bound(s12)) * np.linalg.norm(b) * (1 + 1e-9)
        s_hist[k] = s12
        q = step(q, u, dt)
    assert np.min(s_hist) < 0 < np.max(s_hist)
    assert np.min(np.abs(s_hist)) < 1e-2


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
    """Both leaders on the front point: both rows ``(-1, 0)``, fully singular, still finite."""
    D = 3.0
    q = np.array([0.0, 0.0, 0.3])
    pf = front_point(q, np.asarray(D))
    u = ll_control(q, D, pf, np.array([1.0, 0.0]), pf, np.array([0.0, 1.0]), 4.0, 5.0, LL_GAIN)
    assert np.all(np.isfinite(u))
    x_ref, b, _ = reference_ll(
        q, D, pf, np.array([1.0, 0.0]), pf, np.array([0.0, 1.0]), 4.0, 5.0, LL_GAIN
    )
    np.testing.assert_allclose([u[0], D * u[1]], x_ref, rtol=0, atol=1e-12)
    assert np.linalg.norm([u[0], D * u[1]]) <= np.linalg.norm(b) / (2 * DEFAULT.damping)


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
