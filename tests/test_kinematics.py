"""Property tests of the unicycle kinematics (paper eq. 1-3).

The exact step :func:`formation.kinematics.step` is checked three ways:

* its flow ``t -> step(q, u, t)`` is differentiated numerically (fourth-order
  central differences) and the derivative must satisfy the non-slipping and
  pure-rolling constraints (eq. 2-3) and ``thetadot = omega`` to ``1e-9``;
* it must agree with ``scipy.integrate.solve_ivp`` on eq. 1 with the input
  held, including ``omega = 0``, tiny ``omega`` (straight-line limit), large
  ``omega`` and negative ``v``;
* it must be a flow: ``step(step(q, u, a), u, b) == step(q, u, a + b)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from _numdiff import ddt
from formation.kinematics import (
    front_point,
    front_velocity,
    heading,
    normal,
    rot90,
    side_of_line,
    step,
    unicycle_rhs,
    wrap_angle,
)

Array = NDArray[np.float64]

# Constraint residual tolerance required by the issue (eq. 2-3).
CONSTRAINT_TOL = 1e-9


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Bounded finite floats.

    Parameters
    ----------
    lo, hi : float
        Closed bounds.

    Returns
    -------
    SearchStrategy
        Floats in ``[lo, hi]``, never NaN or infinite.
    """
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


poses = st.tuples(_floats(-50, 50), _floats(-50, 50), _floats(-10, 10)).map(np.array)
# Turn rates: the special straight-line values and the sinc-branch boundary
# (|omega dt / 2| = 1e-4 at dt = 1) are drawn often, the rest uniformly.
turn_rates = st.one_of(
    st.sampled_from([0.0, 1e-9, -1e-9, 1e-6, 2e-4, -2e-4]),
    _floats(-20, 20),
)
inputs = st.tuples(_floats(-5, 5), turn_rates).map(np.array)
durations = _floats(0, 10)




def _fd_step(omega: float) -> float:
    """Difference step that keeps truncation and rounding of :func:`ddt` below 1e-9.

    Truncation is ``h^4 |v| omega^4 / 30`` and rounding ``~ 1.5 eps |x| / h``; with
    ``|v| <= 5``, ``|x| <= 150`` and ``h = 2e-3 / (1 + |omega|)`` both stay below
    ``4e-10`` for ``|omega| <= 20``.
    """
    return 2e-3 / (1.0 + abs(omega))


def _ivp(q: Array, u: Array, t: float) -> Array:
    """Integrate eq. 1 with the input held, written out independently of the library.

    Parameters
    ----------
    q : ndarray, shape (3,)
        Initial pose.
    u : ndarray, shape (2,)
        Held ``(v, omega)``.
    t : float
        Duration (may be zero).

    Returns
    -------
    ndarray, shape (3,)
        Pose at ``t`` from DOP853 with ``rtol=1e-10``, ``atol=1e-12``.
    """
    if t == 0.0:
        return np.array(q, dtype=float)
    v, w = float(u[0]), float(u[1])

    def rhs(_t: float, y: Array) -> list[float]:
        return [v * np.cos(y[2]), v * np.sin(y[2]), w]

    sol = solve_ivp(rhs, (0.0, t), np.asarray(q, dtype=float), method="DOP853",
                    rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


# ---------------------------------------------------------------------------
# eq. 2-3 along the exact flow
# ---------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs, ts=st.lists(durations, min_size=1, max_size=4))
def test_step_flow_satisfies_constraints(q: Array, u: Array, ts: list[float]) -> None:
    """d/dt step(q, u, t) satisfies eq. 2 (non-slipping), eq. 3 (pure rolling), thetadot = w."""
    h = _fd_step(u[1])
    for t in [0.0, *ts]:
        qdot = ddt(lambda s: step(q, u, s), t, h)
        th = step(q, u, t)[2]
        non_slip = qdot[0] * np.sin(th) - qdot[1] * np.cos(th)
        rolling = qdot[0] * np.cos(th) + qdot[1] * np.sin(th)
        assert abs(non_slip) <= CONSTRAINT_TOL, (t, non_slip)
        assert abs(rolling - u[0]) <= CONSTRAINT_TOL, (t, rolling, u[0])
        assert abs(qdot[2] - u[1]) <= CONSTRAINT_TOL, (t, qdot[2], u[1])


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs, t=durations)
def test_unicycle_rhs_is_eq1(q: Array, u: Array, t: float) -> None:
    """unicycle_rhs is eq. 1 and is the derivative of the exact flow."""
    qt = step(q, u, t)
    expected = np.array([u[0] * np.cos(qt[2]), u[0] * np.sin(qt[2]), u[1]])
    np.testing.assert_allclose(unicycle_rhs(qt, u), expected, rtol=0, atol=1e-14)
    qdot = ddt(lambda s: step(q, u, s), t, _fd_step(u[1]))
    np.testing.assert_allclose(qdot, expected, rtol=0, atol=CONSTRAINT_TOL)


# ---------------------------------------------------------------------------
# agreement with a numerical integrator
# ---------------------------------------------------------------------------

# DOP853 at rtol 1e-10 / atol 1e-12 lands within ~1e-11 of the exact arc over
# these horizons (measured, even at omega = 60 rad/s); 1e-9 leaves a 100x margin
# for the integrator and nothing else (a wrong arc is off by O(v t) or
# O(v omega t^2), a wrong sinc branch by O(v omega^2 t^3)).
IVP_RTOL = 1e-9
IVP_ATOL = 1e-9


@pytest.mark.parametrize(
    ("v", "omega", "t"),
    [
        (1.5, 0.0, 7.0),  # straight line
        (-2.0, 0.0, 3.0),  # straight line backwards
        (1.0, 1e-9, 10.0),  # straight-line limit (sinc series branch)
        (-3.0, -1e-9, 10.0),
        (2.0, 2e-4 * (1 - 1e-9), 1.0),  # |omega t / 2| just below the sinc switch
        (2.0, 2e-4 * (1 + 1e-9), 1.0),  # ... and just above
        (1.0, 0.7, 5.0),  # ordinary arc
        (-1.2, 0.9, 4.0),  # negative v, turning left
        (-0.8, -2.5, 3.0),  # negative v, turning right
        (2.0, 40.0, 2.0),  # large omega: ~13 turns
        (-1.0, -60.0, 1.5),  # large omega, negative v
        (0.0, 3.0, 2.0),  # turning on the spot
    ],
)
def test_step_matches_solve_ivp_cases(v: float, omega: float, t: float) -> None:
    """The closed-form step equals the numerically integrated eq. 1 (held input)."""
    q = np.array([3.0, -4.0, 0.7])
    u = np.array([v, omega])
    np.testing.assert_allclose(step(q, u, t), _ivp(q, u, t), rtol=IVP_RTOL, atol=IVP_ATOL)


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs, t=_floats(0, 5))
def test_step_matches_solve_ivp_random(q: Array, u: Array, t: float) -> None:
    """Random poses, inputs and durations: step equals solve_ivp."""
    np.testing.assert_allclose(step(q, u, t), _ivp(q, u, t), rtol=IVP_RTOL, atol=IVP_ATOL)


# ---------------------------------------------------------------------------
# flow property
# ---------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs, a=_floats(-10, 10), b=_floats(-10, 10))
def test_step_is_a_flow(q: Array, u: Array, a: float, b: float) -> None:
    """step(step(q, u, a), u, b) == step(q, u, a + b), also for negative times.

    Rounding only: positions stay below ~200 and angles below ~450 rad, so
    ``1e-10`` absolute is a few hundred ulps.
    """
    np.testing.assert_allclose(
        step(step(q, u, a), u, b), step(q, u, a + b), rtol=0, atol=1e-10
    )


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs)
def test_step_zero_time_is_identity(q: Array, u: Array) -> None:
    """step(q, u, 0) == q exactly."""
    np.testing.assert_array_equal(step(q, u, 0.0), q)


def test_step_heading_not_wrapped() -> None:
    """The heading is a continuous state: 3 turns leave theta = theta0 + 6 pi."""
    q = np.array([0.0, 0.0, 0.25])
    out = step(q, np.array([1.0, 2 * np.pi]), 3.0)
    assert out[2] == pytest.approx(0.25 + 6 * np.pi, abs=1e-12)
    np.testing.assert_allclose(out[:2], [0.0, 0.0], atol=1e-12)  # full circles


# ---------------------------------------------------------------------------
# batching
# ---------------------------------------------------------------------------

batch_elems = _floats(-10, 10)


@settings(max_examples=50, deadline=None)
@given(
    q=hnp.arrays(np.float64, (7, 3, 3), elements=batch_elems),
    u=hnp.arrays(np.float64, (7, 3, 2), elements=batch_elems),
    dt=hnp.arrays(np.float64, (7, 3), elements=_floats(-2, 2)),
)
def test_step_batched_equals_loop(q: Array, u: Array, dt: Array) -> None:
    """A (7, 3) batch of steps equals 21 single steps to 1e-12."""
    batched = step(q, u, dt)
    assert batched.shape == (7, 3, 3)
    for i in range(7):
        for j in range(3):
            np.testing.assert_allclose(
                batched[i, j], step(q[i, j], u[i, j], dt[i, j]), rtol=0, atol=1e-12
            )


# ---------------------------------------------------------------------------
# helpers used by the control laws
# ---------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(q=poses, u=inputs, D=_floats(0.1, 5), t=durations)
def test_front_velocity_is_derivative_of_front_point(
    q: Array, u: Array, D: float, t: float
) -> None:
    """front_velocity = d/dt front_point(step(q, u, t), D) (used by l-l control)."""
    fd = ddt(lambda s: front_point(step(q, u, s), np.asarray(D)), t, _fd_step(u[1]))
    exact = front_velocity(step(q, u, t), u, np.asarray(D))
    np.testing.assert_allclose(fd, exact, rtol=0, atol=1e-8)


@settings(max_examples=50, deadline=None)
@given(theta=_floats(-20, 20))
def test_heading_normal_frame(theta: float) -> None:
    """e(theta), e_perp(theta) form a right-handed orthonormal frame; rot90 maps e to e_perp."""
    e, n = heading(theta), normal(theta)
    np.testing.assert_allclose(e, [np.cos(theta), np.sin(theta)], atol=1e-15)
    assert np.dot(e, n) == pytest.approx(0.0, abs=1e-15)
    assert e[0] * n[1] - e[1] * n[0] == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(rot90(e), n, atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(a=_floats(-1e3, 1e3))
def test_wrap_angle_range_and_congruence(a: float) -> None:
    """wrap_angle lands in [-pi, pi) and differs from the input by a multiple of 2 pi."""
    w = float(wrap_angle(a))
    assert -np.pi <= w < np.pi
    k = (a - w) / (2 * np.pi)
    assert k == pytest.approx(round(k), abs=1e-9)


def test_wrap_angle_boundaries() -> None:
    """pi and -pi both map to -pi (half-open interval)."""
    np.testing.assert_allclose(
        wrap_angle([np.pi, -np.pi, 0.0, 3 * np.pi]), [-np.pi, -np.pi, 0.0, -np.pi]
    )


def test_side_of_line_sign() -> None:
    """side_of_line is positive on the left of a -> b, negative on the right, zero on it."""
    a, b = np.array([0.0, 0.0]), np.array([2.0, 0.0])
    assert side_of_line(a, b, np.array([1.0, 3.0])) == pytest.approx(6.0)
    assert side_of_line(a, b, np.array([1.0, -3.0])) == pytest.approx(-6.0)
    assert side_of_line(a, b, np.array([5.0, 0.0])) == 0.0
