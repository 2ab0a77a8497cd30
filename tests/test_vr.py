"""Property tests of the Virtual Robot geometry (eq. 4-5) and of VR tracking.

Geometry: ``det B_v = l``, ``vr_velocity`` is the time derivative of
``vr_point`` along the unicycle flow, ``vr_inverse`` inverts ``B_v``, the VRR
point and velocity are consistent, and a follower whose VR sits on the
reference with the reference's heading is exactly at the VRR point.

Closed loop (exact step, inputs held over ``dt``): the VR error
``e = p_ref - p_v`` follows ``e(0) exp(-K t)`` componentwise to ``O(dt)``, and
once ``e = 0`` the heading obeys ``thetadot = (v_r / l) sin(theta_r - theta)``,
which converges to ``theta_r`` for ``l > 0`` and runs away from it for ``l < 0``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from _numdiff import ddt
from formation.control.vr import vr_tracking
from formation.kinematics import (
    heading,
    normal,
    step,
    vr_input_matrix,
    vr_inverse,
    vr_point,
    vr_velocity,
    vrr_point,
    vrr_velocity,
    wrap_angle,
)

Array = NDArray[np.float64]


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Bounded finite floats in ``[lo, hi]`` (no NaN, no infinity)."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)




poses = st.tuples(_floats(-50, 50), _floats(-50, 50), _floats(-10, 10)).map(np.array)
inputs = st.tuples(_floats(-5, 5), _floats(-20, 20)).map(np.array)
turning_inputs = st.tuples(
    _floats(-5, 5),
    st.one_of(_floats(0.1, 20), _floats(-20, -0.1)),
).map(np.array)
# (r, l): any r; l bounded away from zero where B_v must be inverted.
offsets_any = st.tuples(_floats(-10, 10), _floats(-10, 10)).map(np.array)
nonzero_l = st.one_of(_floats(0.1, 10), _floats(-10, -0.1))
offsets = st.tuples(_floats(-10, 10), nonzero_l).map(np.array)


def _fd_step(omega: float) -> float:
    """Difference step for :func:`ddt` that keeps its error near 1e-10 for ``|omega| <= 20``."""
    return 2e-3 / (1.0 + abs(omega))


# ---------------------------------------------------------------------------
# geometry, eq. 4-5
# ---------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(q=poses, off=offsets_any)
def test_vr_point_is_eq4(q: Array, off: Array) -> None:
    """vr_point written out as in the paper: x_v = x - r sin + l cos, y_v = y + r cos + l sin."""
    r, l = off
    x, y, th = q
    expected = [x - r * np.sin(th) + l * np.cos(th), y + r * np.cos(th) + l * np.sin(th)]
    np.testing.assert_allclose(vr_point(q, off), expected, rtol=0, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(q=poses, off=offsets_any)
def test_vr_input_matrix_is_eq5_and_det_is_l(q: Array, off: Array) -> None:
    """B_v has the entries of eq. 5 and det B_v = l for every pose and offset."""
    r, l = off
    c, s = np.cos(q[2]), np.sin(q[2])
    B = vr_input_matrix(q, off)
    assert B.shape == (2, 2)
    np.testing.assert_allclose(B, [[c, -r * c - l * s], [s, -r * s + l * c]], rtol=0, atol=1e-14)
    assert np.linalg.det(B) == pytest.approx(l, abs=1e-12)
    assert B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0] == pytest.approx(l, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs, off=offsets_any, t=_floats(0, 5))
def test_vr_velocity_is_derivative_of_vr_point(q: Array, u: Array, off: Array, t: float) -> None:
    """vr_velocity(q(t), u) = d/dt vr_point(q(t)) along the exact unicycle flow.

    Fourth-order differences with ``h = 2e-3 / (1 + |omega|)``: truncation and
    rounding stay below ~5e-10 for these bounds, hence ``1e-8``.
    """
    fd = ddt(lambda s: vr_point(step(q, u, s), off), t, _fd_step(u[1]))
    qt = step(q, u, t)
    np.testing.assert_allclose(vr_velocity(qt, u, off), fd, rtol=0, atol=1e-8)
    # and vr_velocity is B_v u
    np.testing.assert_allclose(vr_velocity(qt, u, off), vr_input_matrix(qt, off) @ u, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(q=poses, off=offsets, w=st.tuples(_floats(-10, 10), _floats(-10, 10)).map(np.array),
       u=inputs)
def test_vr_inverse_inverts_input_matrix(q: Array, off: Array, w: Array, u: Array) -> None:
    """B_v vr_inverse(w) = w and vr_inverse(B_v u) = u whenever l != 0 (|l| >= 0.1 here).

    The closed form divides by ``l`` once; with ``|l| >= 0.1`` and entries
    below 20 the rounding is ~1e-13, so ``1e-10`` absolute.
    """
    B = vr_input_matrix(q, off)
    x = vr_inverse(q, off, w)
    np.testing.assert_allclose(B @ x, w, rtol=0, atol=1e-10)
    np.testing.assert_allclose(vr_inverse(q, off, B @ u), u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(x, np.linalg.solve(B, w), rtol=1e-9, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(q_ref=poses, u_ref=turning_inputs, off=offsets_any, t=_floats(0, 5))
def test_vrr_velocity_is_derivative_of_vrr_point(
    q_ref: Array, u_ref: Array, off: Array, t: float
) -> None:
    """vrr_velocity = d/dt vrr_point along the reference's exact motion, omega_r != 0."""
    fd = ddt(lambda s: vrr_point(step(q_ref, u_ref, s), off), t, _fd_step(u_ref[1]))
    exact = vrr_velocity(step(q_ref, u_ref, t), u_ref, off)
    np.testing.assert_allclose(exact, fd, rtol=0, atol=1e-8)


@settings(max_examples=50, deadline=None)
@given(q_ref=poses, off=offsets_any, p=st.tuples(_floats(-50, 50), _floats(-50, 50)).map(np.array))
def test_follower_with_vr_on_reference_sits_at_vrr(q_ref: Array, off: Array, p: Array) -> None:
    """A follower with theta = theta_r whose VR point is p_r is exactly at vrr_point(q_r).

    Take an arbitrary follower with the reference's heading, translate it so
    that its VR point lands on the reference (the VR map is a translation for a
    fixed heading), and check it sits at the VRR; conversely the VR of a robot
    placed at the VRR is the reference point.
    """
    q_f = np.array([p[0], p[1], q_ref[2]])
    shift = q_ref[:2] - vr_point(q_f, off)
    q_f = q_f + np.array([shift[0], shift[1], 0.0])
    np.testing.assert_allclose(vr_point(q_f, off), q_ref[:2], rtol=0, atol=1e-11)
    np.testing.assert_allclose(q_f[:2], vrr_point(q_ref, off), rtol=0, atol=1e-11)
    at_vrr = np.array([*vrr_point(q_ref, off), q_ref[2]])
    np.testing.assert_allclose(vr_point(at_vrr, off), q_ref[:2], rtol=0, atol=1e-11)


# ---------------------------------------------------------------------------
# closed loop: exponential error decay
# ---------------------------------------------------------------------------

GAIN = np.array([1.0, 2.5])  # kx != ky: the x and y errors must decay at their own rates


def _simulate_vr_error(
    dt: float, T: float, u_ref: Array, offset: Array, n: int = 8, seed: int = 0
) -> tuple[Array, Array, Array]:
    """Closed-loop VR tracking of a unicycle reference with the exact step.

    Parameters
    ----------
    dt, T : float
        Step and horizon; inputs are held over each step.
    u_ref : ndarray, shape (2,)
        Held reference input (``omega = 0``: straight line, else a circle).
    offset : ndarray, shape (2,)
        ``(r, l)`` of all followers.
    n : int
        Number of followers, simulated as one batch.
    seed : int
        Seed of the random initial follower poses.

    Returns
    -------
    t : ndarray, shape (N + 1,)
    e : ndarray, shape (N + 1, n, 2)
        VR error ``p_ref - p_v`` at each step.
    theta : ndarray, shape (N + 1, n)
        Follower headings.
    """
    rng = np.random.default_rng(seed)
    q = np.column_stack(
        [rng.uniform(-10, 10, n), rng.uniform(-10, 10, n), rng.uniform(-np.pi, np.pi, n)]
    )
    q_ref = np.array([0.0, 0.0, 0.3])
    steps = round(T / dt)
    errs = np.empty((steps + 1, n, 2))
    for k in range(steps + 1):
        p_ref = q_ref[:2]
        pdot_ref = u_ref[0] * heading(q_ref[2])
        errs[k] = p_ref - vr_point(q, offset)
        u = vr_tracking(q, offset, p_ref, pdot_ref, GAIN)
        q = step(q, u, dt)
        q_ref = step(q_ref, u_ref, dt)
    return np.arange(steps + 1) * dt, errs, q[:, 2]


@pytest.mark.parametrize(
    "u_ref",
    [np.array([1.0, 0.0]), np.array([1.0, 0.5])],
    ids=["straight-line reference", "circular reference"],
)
def test_vr_error_decays_as_exp_minus_Kt(u_ref: Array) -> None:
    """e(t) = e(0) exp(-K t) componentwise, K = diag(1, 2.5), to O(dt).

    Tolerance: ``max_t |e_sim - e0 exp(-K t)| <= 2 k_max |e0|_inf dt``
    (measured ~0.6 k_max |e0|_inf dt: the zero-order hold of ``edot = -K e``
    alone contributes ``k dt |e0| / (2 e)``, the heading turning within a step
    the rest). The deviation must also halve when ``dt`` halves (first order),
    so it is discretisation and not a wrong rate: swapping ``kx`` and ``ky``
    or dropping the feed-forward gives an O(|e0|) error.
    """
    offset = np.array([1.0, 2.0])
    T = 4.0
    devs = {}
    for dt in (1e-3, 2e-3):
        t, e, _ = _simulate_vr_error(dt, T, u_ref, offset)
        model = e[0][None] * np.exp(-GAIN[None, None, :] * t[:, None, None])
        devs[dt] = np.max(np.abs(e - model))
        scale = np.max(np.abs(e[0]))
        assert scale > 5.0  # a real transient
        assert devs[dt] <= 2.0 * GAIN.max() * scale * dt, (dt, devs[dt])
    ratio = devs[2e-3] / devs[1e-3]
    assert 1.7 <= ratio <= 2.3, ratio


def _simulate_heading(
    dt: float, T: float, l: float, phi0: Array, v_r: float, r: float = 0.5
) -> tuple[Array, Array, Array]:
    """Closed-loop VR tracking started with zero VR error and heading errors ``phi0``.

    Parameters
    ----------
    dt, T : float
        Step and horizon.
    l : float
        Longitudinal clearance (sign matters).
    phi0 : ndarray, shape (n,)
        Initial ``theta - theta_r``.
    v_r : float
        Reference speed on a straight line (``theta_r`` constant).
    r : float
        Lateral clearance.

    Returns
    -------
    t : ndarray, shape (N + 1,)
    phi : ndarray, shape (N + 1, n)
        ``theta - theta_r`` along the run.
    e_max : ndarray, shape (N + 1,)
        Largest VR error norm at each step.
    """
    theta_r = 0.2
    offset = np.array([r, l])
    p_r = np.array([1.0, -2.0])
    th = theta_r + phi0
    q = np.column_stack([p_r - l * heading(th) - r * normal(th), th])  # VR on the reference
    q_ref = np.array([p_r[0], p_r[1], theta_r])
    u_ref = np.array([v_r, 0.0])
    steps = round(T / dt)
    phi = np.empty((steps + 1, phi0.size))
    e_max = np.empty(steps + 1)
    gain = np.array([2.0, 3.0])
    for k in range(steps + 1):
        phi[k] = q[:, 2] - theta_r
        e = q_ref[:2] - vr_point(q, offset)
        e_max[k] = np.max(np.hypot(e[:, 0], e[:, 1]))
        u = vr_tracking(q, offset, q_ref[:2], v_r * heading(theta_r), gain)
        q = step(q, u, dt)
        q_ref = step(q_ref, u_ref, dt)
    return np.arange(steps + 1) * dt, phi, e_max


@pytest.mark.parametrize("l", [1.5, -1.5], ids=["l>0 converges", "l<0 diverges"])
def test_heading_dynamics_once_error_is_zero(l: float) -> None:
    """thetadot = (v_r / l) sin(theta_r - theta) with e = 0; stable iff l > 0.

    For a straight reference the heading error ``phi = theta - theta_r`` has the
    closed form ``tan(phi / 2) = tan(phi0 / 2) exp(-v_r t / l)``. The simulated
    ``phi`` must match it within ``dt`` rad (measured <= 0.4 dt, first order)
    while the VR error stays ``O(dt)`` (below ``dt`` m; measured 0.25 dt). For ``l > 0`` every
    ``|phi|`` decreases to ~0; for ``l < 0`` every ``|phi|`` increases towards
    ``pi``: the follower turns away from the reference heading.
    """
    dt, T, v_r = 1e-3, 6.0, 1.5
    phi0 = np.array([0.1, 1.0, -2.0, 2.5, -0.5])
    t, phi, e_max = _simulate_heading(dt, T, l, phi0, v_r)
    exact = 2.0 * np.arctan(np.tan(phi0 / 2)[None, :] * np.exp(-v_r * t / l)[:, None])
    assert np.max(np.abs(wrap_angle(phi - exact))) <= dt
    assert np.max(e_max) <= dt
    mag = np.abs(wrap_angle(phi))
    if l > 0:
        assert np.all(np.diff(mag, axis=0) <= 1e-12)
        assert np.all(mag[-1] < 0.05)
    else:
        assert np.all(np.diff(mag, axis=0) >= -1e-12)
        assert np.all(mag[-1] > 2.9)  # from |phi0| <= 2.5 (and 0.1!) to near pi


# ---------------------------------------------------------------------------
# batching
# ---------------------------------------------------------------------------

_elems = _floats(-10, 10)


@settings(max_examples=50, deadline=None)
@given(
    q=hnp.arrays(np.float64, (7, 3, 3), elements=_elems),
    r=hnp.arrays(np.float64, (7, 3), elements=_floats(-5, 5)),
    l=hnp.arrays(np.float64, (7, 3), elements=_floats(0.5, 5)),
    sign=hnp.arrays(np.float64, (7, 3), elements=st.sampled_from([-1.0, 1.0])),
    p_ref=hnp.arrays(np.float64, (7, 3, 2), elements=_elems),
    pdot_ref=hnp.arrays(np.float64, (7, 3, 2), elements=_elems),
    gain=hnp.arrays(np.float64, (7, 3, 2), elements=_floats(0.1, 5)),
    u=hnp.arrays(np.float64, (7, 3, 2), elements=_elems),
)
def test_vr_batched_equals_loop(
    q: Array, r: Array, l: Array, sign: Array, p_ref: Array, pdot_ref: Array, gain: Array,
    u: Array,
) -> None:
    """vr_point, vr_velocity, vrr_point, vrr_velocity, vr_tracking on (7, 3) batches = loops."""
    off = np.stack([r, sign * l], axis=-1)
    b_point = vr_point(q, off)
    b_vel = vr_velocity(q, u, off)
    b_vrr = vrr_point(q, off)
    b_vrr_vel = vrr_velocity(q, u, off)
    b_track = vr_tracking(q, off, p_ref, pdot_ref, gain)
    for arr in (b_point, b_vel, b_vrr, b_vrr_vel, b_track):
        assert arr.shape == (7, 3, 2)
    for i in range(7):
        for j in range(3):
            qi, oi, ui = q[i, j], off[i, j], u[i, j]
            np.testing.assert_allclose(b_point[i, j], vr_point(qi, oi), rtol=0, atol=1e-12)
            np.testing.assert_allclose(b_vel[i, j], vr_velocity(qi, ui, oi), rtol=0, atol=1e-12)
            np.testing.assert_allclose(b_vrr[i, j], vrr_point(qi, oi), rtol=0, atol=1e-12)
            np.testing.assert_allclose(
                b_vrr_vel[i, j], vrr_velocity(qi, ui, oi), rtol=0, atol=1e-12
            )
            np.testing.assert_allclose(
                b_track[i, j],
                vr_tracking(qi, oi, p_ref[i, j], pdot_ref[i, j], gain[i, j]),
                rtol=0,
                atol=1e-12,
            )


def test_vr_tracking_broadcasts_shared_offset_and_gain() -> None:
    """A single (r, l) and gain broadcast over a batch of followers, as simulations use them."""
    rng = np.random.default_rng(3)
    q = rng.uniform(-5, 5, (6, 3))
    p_ref, pdot_ref = rng.uniform(-5, 5, (6, 2)), rng.uniform(-5, 5, (6, 2))
    off, gain = np.array([1.0, 2.0]), np.array([1.0, 2.5])
    batched = vr_tracking(q, off, p_ref, pdot_ref, gain)
    for i in range(6):
        np.testing.assert_allclose(
            batched[i], vr_tracking(q[i], off, p_ref[i], pdot_ref[i], gain), rtol=0, atol=1e-12
        )
