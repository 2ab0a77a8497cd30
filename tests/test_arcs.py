"""The closest distance of two unicycles along a step (:mod:`formation.arcs`) against dense sampling.

The law's ``dmin`` is a distance it sampled on the exact arcs, so it can be
checked from both sides with no knowledge of the method: it must be at
most the smallest of 4,001 evenly spaced distances (and of a local
refinement of the best of them, ``scipy``'s bounded minimiser) plus the
tolerance, and at least that smallest sample minus what sampling can miss,
``(|v_i| + |v_j|) spacing / 2``; its certified ``lower`` must lie below
every sample. The arcs are drawn slow and fast (to 10^4 m/s and 10^3
rad/s, many turns a step), nearly straight (``|omega| ~ 1e-12``), straight,
and made to pass close to each other inside the step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from formation.arcs import REL_TOL, TOL, _constants, _evaluate, arc_min_bounds, arc_min_distance
from formation.kinematics import step

Array = NDArray[np.float64]
SAMPLES = 4001


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Finite floats in ``[lo, hi]``."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


speeds = st.one_of(_floats(-5, 5), _floats(-1e4, 1e4), st.sampled_from([0.0, 3100.0, -1e4]))
turns = st.one_of(
    _floats(-2, 2),
    _floats(-1e3, 1e3),
    st.sampled_from([0.0, 1e-12, -1e-12, 3e-12, 1e-5, -2e-4]),
    _floats(-1e-11, 1e-11),
)
poses = st.tuples(_floats(-50, 50), _floats(-50, 50), _floats(-10, 10)).map(np.array)
inputs = st.tuples(speeds, turns).map(np.array)
steps = st.one_of(st.sampled_from([0.0, 0.01, 0.05, 0.1]), _floats(0, 0.1))


@st.composite
def pairs(draw: st.DrawFn) -> tuple[Array, Array, Array, Array, float]:
    """Two arcs over one step; half of them made to pass within a few cm to m of each other inside it."""
    qi, ui, uj, dt = draw(poses), draw(inputs), draw(inputs), draw(steps)
    if draw(st.booleans()):
        # j's arc goes through a point near where i is at tm: start j there and run its arc backwards by tm.
        tm = draw(_floats(0, 1)) * dt
        near = step(qi, ui, tm)[:2] + np.array([draw(_floats(-1, 1)), draw(_floats(-1, 1))]) * draw(
            st.sampled_from([0.0, 1e-6, 0.01, 1.0])
        )
        back = step(np.r_[near, draw(_floats(-10, 10))], -uj, tm)
        qj = back
    else:
        qj = draw(poses)
    return qi, ui, qj, uj, dt


def _dense(qi: Array, ui: Array, qj: Array, uj: Array, dt: float, n: int = SAMPLES) -> tuple[Array, Array]:
    """Distances of the two arcs at ``n`` evenly spaced times (:func:`formation.kinematics.step`) and the times."""
    t = np.linspace(0.0, dt, n)
    pi = step(np.broadcast_to(qi, (n, 3)), np.broadcast_to(ui, (n, 2)), t)
    pj = step(np.broadcast_to(qj, (n, 3)), np.broadcast_to(uj, (n, 2)), t)
    return np.hypot(pi[:, 0] - pj[:, 0], pi[:, 1] - pj[:, 1]), t


def _at(qi: Array, ui: Array, qj: Array, uj: Array, tau: float) -> float:
    """The distance of the two arcs at ``tau`` as :func:`formation.kinematics.step` places them."""
    pi, pj = step(qi, ui, tau), step(qj, uj, tau)
    return float(np.hypot(pi[0] - pj[0], pi[1] - pj[1]))


def _refined(qi: Array, ui: Array, qj: Array, uj: Array, d: Array, t: Array) -> float:
    """The smallest sample, improved by a bounded minimiser between its two neighbours (a distance on the arcs)."""
    k = int(np.argmin(d))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, len(t) - 1)]
    if hi <= lo:
        return float(d[k])
    res = minimize_scalar(lambda s: _at(qi, ui, qj, uj, s), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-15 * max(hi, 1e-300)})
    return min(float(d[k]), float(res.fun))


def _scale(qi: Array, ui: Array, qj: Array, uj: Array, dt: float) -> float:
    """The pair's coordinate scale: its largest start coordinate plus both path lengths."""
    return float(max(abs(qi[0]), abs(qi[1]), abs(qj[0]), abs(qj[1])) + (abs(ui[0]) + abs(uj[0])) * dt)


@settings(max_examples=300, deadline=None)
@given(pair=pairs())
def test_closest_distance_brackets_the_dense_minimum(pair: tuple[Array, Array, Array, Array, float]) -> None:
    """lower <= every sample; dmin <= the smallest sample + tol and >= it minus the sampling error; dmin at tau."""
    qi, ui, qj, uj, dt = pair
    dmin, tau, lower = (float(x) for x in arc_min_bounds(qi, ui, qj, uj, dt))
    d, t = _dense(qi, ui, qj, uj, dt)
    sampled = float(d.min())
    scale = _scale(qi, ui, qj, uj, dt)
    tol = max(TOL, REL_TOL * scale)  # the certificate's tolerance of this pair
    spacing = dt / (SAMPLES - 1)
    assert 0.0 <= tau <= dt
    assert _at(qi, ui, qj, uj, tau) == dmin  # a distance of the arcs as the package integrates them
    assert 0.0 <= lower <= dmin <= lower + tol
    refined = _refined(qi, ui, qj, uj, d, t)
    assert lower <= min(sampled, refined)
    assert dmin <= refined + tol
    assert dmin >= sampled - (abs(ui[0]) + abs(uj[0])) * spacing / 2 - REL_TOL * scale  # + rounding


@settings(max_examples=200, deadline=None)
@given(pair=pairs(), ends=st.tuples(_floats(0, 1), _floats(0, 1)))
def test_interval_bound_is_below_the_interval(pair: tuple[Array, Array, Array, Array, float], ends) -> None:
    """The bound of one interval [a, b] of the step (the certificate's brick) is below every sample in it."""
    qi, ui, qj, uj, dt = pair
    a, b = sorted(ends)
    a, b = a * dt, b * dt
    c, _ = _constants(qi[None], ui[None], qj[None], uj[None], np.array([dt]))
    with np.errstate(all="ignore"):
        m, dm, ts, lb = (float(x[0]) for x in _evaluate(c, np.array([a]), np.array([b])))
    t = np.linspace(a, b, SAMPLES)
    pi = step(np.broadcast_to(qi, (SAMPLES, 3)), np.broadcast_to(ui, (SAMPLES, 2)), t)
    pj = step(np.broadcast_to(qj, (SAMPLES, 3)), np.broadcast_to(uj, (SAMPLES, 2)), t)
    d = np.hypot(pi[:, 0] - pj[:, 0], pi[:, 1] - pj[:, 1])
    assert a <= m <= b and a <= ts <= b
    assert dm == _at(qi, ui, qj, uj, m)
    assert lb <= min(float(d.min()), dm, _at(qi, ui, qj, uj, ts))


def test_interval_bounds_on_wide_fast_intervals():
    """Whole steps of 0.5 to 4 rad of turn at up to 1e4 m/s, where the remainder of the cubic matters most."""
    rng = np.random.default_rng(5)
    n, samples = 20000, 129
    v, w = 10 ** rng.uniform(0, 4, n), 10 ** rng.uniform(0, 3, n)
    qi = np.c_[rng.uniform(-10, 10, (n, 2)), rng.uniform(-4, 4, n)]
    qj = np.c_[rng.uniform(-10, 10, (n, 2)), rng.uniform(-4, 4, n)]
    ui = np.c_[rng.uniform(-1, 1, n) * v, rng.uniform(-1, 1, n) * w]
    uj = np.c_[rng.uniform(-1, 1, n) * v, rng.uniform(-1, 1, n) * w]
    dt = rng.uniform(0.5, 4, n) / w
    c, _ = _constants(qi, ui, qj, uj, dt)
    with np.errstate(all="ignore"):
        lb = _evaluate(c, np.zeros(n), dt)[3]
    t = dt[:, None] * np.linspace(0, 1, samples)[None]
    pi = step(np.broadcast_to(qi[:, None], (n, samples, 3)), np.broadcast_to(ui[:, None], (n, samples, 2)), t)
    pj = step(np.broadcast_to(qj[:, None], (n, samples, 3)), np.broadcast_to(uj[:, None], (n, samples, 2)), t)
    d = np.hypot(pi[..., 0] - pj[..., 0], pi[..., 1] - pj[..., 1]).min(1)
    assert (lb <= d).all(), np.flatnonzero(lb > d)


@settings(max_examples=100, deadline=None)
@given(qi=poses, qj=poses, vi=speeds, vj=speeds, dt=steps)
def test_two_straight_segments_give_the_quadratic_minimum(qi: Array, qj: Array, vi: float, vj: float, dt: float):
    """With omega = 0 the squared distance is a quadratic in tau: its minimum over [0, dt] in closed form."""
    ui, uj = np.array([vi, 0.0]), np.array([vj, 0.0])
    dmin = float(arc_min_distance(qi, ui, qj, uj, dt)[0])
    r0 = qi[:2] - qj[:2]
    dv = vi * np.array([math.cos(qi[2]), math.sin(qi[2])]) - vj * np.array([math.cos(qj[2]), math.sin(qj[2])])
    dv2 = float(dv @ dv)
    ts = min(max(-float(r0 @ dv) / dv2, 0.0), dt) if dv2 > 0 else 0.0
    exact = float(np.hypot(*(r0 + ts * dv)))
    scale = float(np.abs(r0).max() + math.sqrt(dv2) * dt)
    assert abs(dmin - exact) <= TOL + 1e-14 * scale


@settings(max_examples=50, deadline=None)
@given(pair=pairs())
def test_ends_are_the_steps_ends(pair: tuple[Array, Array, Array, Array, float]) -> None:
    """dmin is at most the distance of kinematics.step's end poses (to the bit) and of the start poses."""
    qi, ui, qj, uj, dt = pair
    dmin, tau = (float(x) for x in arc_min_distance(qi, ui, qj, uj, dt))
    end = _at(qi, ui, qj, uj, dt)
    start = float(np.hypot(*(qi[:2] - qj[:2])))
    assert dmin <= min(start, end)
    if tau == dt:
        assert dmin == end
    if tau == 0.0:
        assert dmin == start


@settings(max_examples=30, deadline=None)
@given(batch=st.lists(pairs(), min_size=1, max_size=12))
def test_batched_equals_one_by_one(batch: list[tuple[Array, Array, Array, Array, float]]) -> None:
    """A batch gives each pair's answer alone, to the last bit (pairs never share work)."""
    qi, ui, qj, uj, dt = (np.array([p[k] for p in batch]) for k in range(5))
    together = arc_min_bounds(qi, ui, qj, uj, dt)
    for n, p in enumerate(batch):
        alone = arc_min_bounds(*p)
        for a, b in zip(together, alone, strict=True):
            assert a[n] == b


def test_passing_through_each_other_inside_a_step():
    """Ends far apart, the bodies met in between: the endpoint check sees 20 m, the law 0."""
    # Head on: 10 m to either side of the origin, 200 m/s for 0.1 s: they swap places through the origin.
    qi, ui = np.array([-10.0, 0.0, 0.0]), np.array([200.0, 0.0])
    qj, uj = np.array([10.0, 0.0, math.pi]), np.array([200.0, 0.0])
    dmin, tau = arc_min_distance(qi, ui, qj, uj, 0.1)
    assert min(_at(qi, ui, qj, uj, 0.0), _at(qi, ui, qj, uj, 0.1)) > 19.0
    assert dmin <= TOL and abs(tau - 0.05) < 1e-9
    # A follower swinging about 20 m in one step at 3,100 m/s on a turn, through a robot standing on its arc.
    qi, ui, dt = np.array([0.0, 0.0, 0.3]), np.array([3100.0, 150.0]), 0.01
    qj, uj = np.r_[step(qi, ui, 0.37 * dt)[:2], 1.0], np.array([0.0, 0.0])
    dmin, tau = arc_min_distance(qi, ui, qj, uj, dt)
    assert min(_at(qi, ui, qj, uj, 0.0), _at(qi, ui, qj, uj, dt)) > 10.0
    assert dmin <= TOL and abs(tau - 0.37 * dt) < 1e-9
    # Many turns in a step (1e3 rad/s for 0.05 s: 8 turns), the standing robot on the circle.
    qi, ui, dt = np.array([5.0, -3.0, 2.0]), np.array([1e4, 1e3]), 0.05
    qj, uj = np.r_[step(qi, ui, 0.0111)[:2], 0.0], np.array([0.0, 0.0])
    dmin, tau, lower = arc_min_bounds(qi, ui, qj, uj, dt)
    assert dmin <= TOL and lower == 0.0


def test_degenerate_steps():
    """dt = 0, coincident starts, equal motions, straight and nearly straight arcs; bad input gives NaN."""
    q, u = np.array([1.0, 2.0, 0.5]), np.array([3.0, 0.7])
    far = np.array([4.0, 6.0, -1.0])
    assert arc_min_distance(q, u, far, u, 0.0) == (5.0, 0.0)
    assert arc_min_distance(q, u, q, np.array([-3.0, 9.0]), 0.05) == (0.0, 0.0)
    # Same input, start 5 m apart: the distance stays 5 m (a rigid motion), to the rounding.
    same = np.array([far[0], far[1], q[2]])
    dmin, _, lower = arc_min_bounds(q, u, same, u, 0.1)
    assert lower <= 5.0 + 1e-12 and abs(dmin - 5.0) < 1e-12
    for bad in (np.array([np.nan, 0.0, 0.0]), np.array([np.inf, 0.0, 0.0])):
        assert all(np.isnan(x) for x in arc_min_bounds(bad, u, far, u, 0.05))
    assert all(np.isnan(x) for x in arc_min_bounds(q, u, far, u, -0.05))
    with pytest.raises(ValueError, match="tol"):
        arc_min_distance(q, u, far, u, 0.05, tol=0.0)
    with pytest.raises(ValueError, match="poses"):
        arc_min_distance(q[:2], u, far, u, 0.05)


def test_overflowing_bounds_are_no_bound_not_nan():
    """Finite inputs whose derivative bounds overflow (1e200 m/s): ``lower`` is a number below ``dmin``, never
    NaN, and the law still returns the start's distance as a sampled value."""
    qi, ui = np.array([0.0, 0.0, 0.0]), np.array([1e200, 1e30])
    qj, uj = np.array([5.0, 0.0, 0.0]), np.array([1e200, -1e30])
    dmin, _, lower = arc_min_bounds(qi, ui, qj, uj, 0.01)
    assert not np.isnan(lower) and lower <= dmin <= 5.0


def test_concentric_turns_at_any_speed_terminate_with_a_true_bound():
    """Two robots turning about one centre at the same rate stay exactly 1 m apart: a flat distance, the hard
    case of any bound; at 1e4 m/s and 1e3 rad/s the work is capped and ``lower`` still bounds the truth."""
    for v, w in ((5.0, 1.0), (1e4, 1e3)):
        r = v / w
        qi, ui = np.array([0.0, -r, 0.0]), np.array([v, w])
        qj, uj = np.array([0.0, -(r - 1.0), 0.0]), np.array([v - w, w])  # radius r - 1, same turn rate
        dmin, _, lower = arc_min_bounds(qi, ui, qj, uj, 0.05)
        assert lower <= 1.0 + 1e-12 and abs(dmin - 1.0) < 1e-9


def test_batch_shapes_broadcast():
    """Leading batch axes of any shape, a scalar or per-pair dt."""
    rng = np.random.default_rng(1)
    qi, qj = rng.normal(size=(2, 3, 3)) * 10, rng.normal(size=(2, 3, 3)) * 10
    ui, uj = rng.normal(size=(2, 3, 2)), rng.normal(size=(2, 3, 2))
    dmin, tau = arc_min_distance(qi, ui, qj, uj, 0.05)
    assert dmin.shape == tau.shape == (2, 3)
    one, _ = arc_min_distance(qi[1, 2], ui[1, 2], qj[1, 2], uj[1, 2], 0.05)
    assert one == dmin[1, 2]
    dts = np.full((2, 3), 0.05)
    assert np.array_equal(arc_min_distance(qi, ui, qj, uj, dts)[0], dmin)
    assert arc_min_distance(qi[0], ui[0], qj[0], uj[0], 0.05)[0].shape == (3,)


# ---------------------------------------------------------------------------
# The compiled mirror (numba): the numpy law's results to the last bit
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arc_kernels():
    """:mod:`formation.engine._arcs`, compiled (or loaded from the cache)."""
    pytest.importorskip("numba")
    from formation.engine import arc_kernels

    return arc_kernels()


def _assert_bitwise(numpy_out: tuple[Array, ...], numba_out: tuple[Array, ...]) -> None:
    """Every output equal to the last bit, NaN where NaN, signs of zeros included."""
    for a, b in zip(numpy_out, numba_out, strict=True):
        assert a.shape == b.shape
        same = (a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))
        assert same.all(), (np.flatnonzero(~same)[:5], a[~same][:5], b[~same][:5])


def _numba(kernels, qi: Array, ui: Array, qj: Array, uj: Array, dt: Array) -> tuple[Array, Array, Array]:
    """The compiled law on flat arrays (without its evaluation count)."""
    d, t, lo, _ = kernels.arc_min_batch(qi, ui, qj, uj, dt, TOL)
    return d, t, lo


def test_numba_mirror_on_random_batches(arc_kernels):
    """Slow, fast, nearly straight and straight arcs, zero and negative steps and NaNs: the same bits."""
    rng = np.random.default_rng(7)
    n = 400
    for v, w in ((5.0, 1.0), (1e4, 1e3), (1e3, 1e-12), (100.0, 0.0), (3100.0, 300.0), (1e200, 1e30)):
        qi = np.c_[rng.uniform(-30, 30, (n, 2)), rng.uniform(-4, 4, n)]
        qj = np.c_[rng.uniform(-30, 30, (n, 2)), rng.uniform(-4, 4, n)]
        ui = np.c_[rng.uniform(-v, v, n), rng.uniform(-w, w, n)]
        uj = np.c_[rng.uniform(-v, v, n), rng.uniform(-w, w, n)]
        dt = rng.choice([0.0, 0.01, 0.05, 0.1, -0.01], n)
        qi[::97, 0] = np.nan
        _assert_bitwise(arc_min_bounds(qi, ui, qj, uj, dt), _numba(arc_kernels, qi, ui, qj, uj, dt))


@settings(max_examples=100, deadline=None)
@given(batch=st.lists(pairs(), min_size=1, max_size=8))
def test_numba_mirror_bit_for_bit(arc_kernels, batch: list[tuple[Array, Array, Array, Array, float]]) -> None:
    """The drawn arcs (near passes included): the compiled law gives numpy's dmin, tau and lower to the bit."""
    qi, ui, qj, uj, dt = (np.array([p[k] for p in batch], dtype=float) for k in range(5))
    _assert_bitwise(arc_min_bounds(qi, ui, qj, uj, dt), _numba(arc_kernels, qi, ui, qj, uj, dt))
