"""Property tests of collision detection (paper eq. 7-9).

``rho_ij = |p_i - p_j|`` (eq. 7); safe when ``rho_ij > 2(D + d)`` (eq. 8),
collision when ``rho_ij <= 2(D + d)`` (eq. 9, equality included); switching
events are safe -> triggered sign changes of guards.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from formation.collision import collision_matrix, crossings, pair_indices, pairwise_distances

Array = NDArray[np.float64]


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Bounded finite floats in ``[lo, hi]`` (no NaN, no infinity)."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


points = st.integers(1, 9).flatmap(
    lambda n: hnp.arrays(np.float64, (n, 2), elements=_floats(-100, 100))
)
poses = st.integers(1, 9).flatmap(
    lambda n: hnp.arrays(np.float64, (n, 3), elements=_floats(-100, 100))
)
# Integer coordinates on a coarse grid make exact ties rho == 2(D + d) common.
grid_points = st.integers(2, 9).flatmap(
    lambda n: hnp.arrays(np.float64, (n, 2), elements=st.integers(-6, 6).map(float))
)


@settings(max_examples=50, deadline=None)
@given(p=st.one_of(points, poses))
def test_pairwise_distances_eq7(p: Array) -> None:
    """rho is symmetric, exactly zero on the diagonal and equals hypot of each pair."""
    rho = pairwise_distances(p)
    n = p.shape[0]
    assert rho.shape == (n, n)
    np.testing.assert_array_equal(rho, rho.T)
    np.testing.assert_array_equal(np.diag(rho), np.zeros(n))
    assert np.all(rho >= 0)
    for i in range(n):
        for j in range(n):
            expected = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
            assert rho[i, j] == pytest.approx(expected, rel=1e-15, abs=0)


@settings(max_examples=50, deadline=None)
@given(q=poses, theta=hnp.arrays(np.float64, 9, elements=_floats(-10, 10)))
def test_pairwise_distances_ignore_heading(q: Array, theta: Array) -> None:
    """Poses (N, 3) give the same distances as their positions; the heading is ignored."""
    q2 = q.copy()
    q2[:, 2] = theta[: q.shape[0]]
    np.testing.assert_array_equal(pairwise_distances(q), pairwise_distances(q[:, :2]))
    np.testing.assert_array_equal(pairwise_distances(q2), pairwise_distances(q))


@settings(max_examples=50, deadline=None)
@given(p=hnp.arrays(np.float64, (7, 3, 5, 2), elements=_floats(-100, 100)))
def test_pairwise_distances_batched_equals_loop(p: Array) -> None:
    """A (7, 3) batch of 5-robot formations equals 21 single calls to 1e-12."""
    rho = pairwise_distances(p)
    assert rho.shape == (7, 3, 5, 5)
    for i in range(7):
        for j in range(3):
            np.testing.assert_allclose(rho[i, j], pairwise_distances(p[i, j]), rtol=0, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    p=st.one_of(points, grid_points),
    D=st.one_of(st.sampled_from([1.0, 1.5, 2.0, 3.0]), _floats(0.0, 30.0)),
    d=st.one_of(st.sampled_from([0.0, 0.5, 1.0]), _floats(0.0, 10.0)),
)
def test_collision_matrix_eq9(p: Array, D: float, d: float) -> None:
    """collision[i, j] <=> i != j and rho_ij <= 2(D + d), equality included (eq. 8-9)."""
    hit = collision_matrix(p, D, d)
    n = p.shape[0]
    assert hit.dtype == bool and hit.shape == (n, n)
    thr = 2.0 * (D + d)
    for i in range(n):
        for j in range(n):
            rho = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
            assert hit[i, j] == (i != j and rho <= thr), (i, j, rho, thr)


@pytest.mark.parametrize(
    ("D", "d", "other", "expected"),
    [
        (3.0, 1.0, (8.0, 0.0), True),  # rho == 8 == 2(D + d): collision (eq. 9)
        (3.0, 1.0, (0.0, -8.0), True),
        (3.0, 1.0, (np.nextafter(8.0, 9.0), 0.0), False),  # one ulp farther: safe (eq. 8)
        (3.0, 1.0, (np.nextafter(8.0, 7.0), 0.0), True),
        (1.5, 1.0, (3.0, 4.0), True),  # 3-4-5 triangle: rho == 5 exactly
        (1.5, 1.0, (3.0, np.nextafter(4.0, 5.0)), False),
        (3.0, 1.0, (0.0, 0.0), True),  # coincident robots
    ],
)
def test_collision_matrix_threshold_is_inclusive(
    D: float, d: float, other: tuple[float, float], expected: bool
) -> None:
    """Exactly at rho = 2(D + d) the pair is in collision; one ulp beyond it is safe."""
    p = np.array([[0.0, 0.0], other])
    hit = collision_matrix(p, D, d)
    assert hit[0, 1] == expected and hit[1, 0] == expected
    assert not hit[0, 0] and not hit[1, 1]


def test_collision_matrix_broadcasts_D_and_d_over_batch() -> None:
    """Per-batch D, d of shape (B,) apply to their own formation only."""
    p = np.array([[[0.0, 0.0], [5.0, 0.0]], [[0.0, 0.0], [5.0, 0.0]], [[0.0, 0.0], [5.0, 0.0]]])
    D = np.array([2.0, 2.5, 1.0])
    d = np.array([0.0, 0.0, 0.4])  # thresholds 4, 5 (tie), 2.8
    hit = collision_matrix(p, D, d)
    assert hit.shape == (3, 2, 2)
    np.testing.assert_array_equal(hit[:, 0, 1], [False, True, False])
    np.testing.assert_array_equal(hit[:, 0, 1], hit[:, 1, 0])
    assert not hit[:, [0, 1], [0, 1]].any()


@pytest.mark.parametrize(
    ("prev", "now", "expected"),
    [
        (1.0, -1.0, True),  # safe -> collision
        (1.0, 0.0, True),  # safe -> exactly on the threshold (eq. 9 is inclusive)
        (1e-300, -1e-300, True),
        (0.0, -1.0, False),  # already triggered
        (-1.0, -2.0, False),
        (-1.0, 1.0, False),  # collision -> safe is not an event
        (0.0, 1.0, False),
        (1.0, 2.0, False),  # stays safe
        (2.0, 1.0, False),
    ],
)
def test_crossings_cases(prev: float, now: float, expected: bool) -> None:
    """Only a positive -> non-positive change of the guard is a crossing."""
    assert bool(crossings(prev, now)) is expected


@settings(max_examples=50, deadline=None)
@given(
    g=hnp.arrays(
        np.float64, (2, 12), elements=st.one_of(st.just(0.0), _floats(-5, 5))
    )
)
def test_crossings_elementwise(g: Array) -> None:
    """crossings(g0, g1)[k] <=> g0[k] > 0 >= g1[k], elementwise and batched."""
    out = crossings(g[0], g[1])
    assert out.shape == (12,) and out.dtype == bool
    for k in range(12):
        assert out[k] == (g[0, k] > 0 and g[1, k] <= 0)


@settings(max_examples=50, deadline=None)
@given(
    p0=hnp.arrays(np.float64, (5, 2), elements=st.integers(-8, 8).map(float)),
    dp=hnp.arrays(np.float64, (5, 2), elements=st.integers(-3, 3).map(float)),
)
def test_crossings_of_collision_guard_are_new_collisions(p0: Array, dp: Array) -> None:
    """With guard rho - 2(D + d), crossings mark exactly the pairs that become colliding."""
    D, d = 1.5, 1.0
    p1 = p0 + dp
    thr = 2.0 * (D + d)
    g0 = pairwise_distances(p0) - thr
    g1 = pairwise_distances(p1) - thr
    new = collision_matrix(p1, D, d) & ~collision_matrix(p0, D, d)
    np.testing.assert_array_equal(crossings(g0, g1), new)
    cleared = collision_matrix(p0, D, d) & ~collision_matrix(p1, D, d)
    np.testing.assert_array_equal(crossings(g1, g0), cleared)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_pair_indices(n: int) -> None:
    """All pairs i < j, each once."""
    i, j = pair_indices(n)
    assert len(i) == n * (n - 1) // 2
    assert np.all(i < j)
    assert {(int(a), int(b)) for a, b in zip(i, j, strict=True)} == {
        (a, b) for a in range(n) for b in range(a + 1, n)
    }
