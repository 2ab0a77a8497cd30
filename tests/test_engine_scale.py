"""The numba engine's shortcuts for many robots give the numpy engine's results to the last bit.

* The pairs' pass (``engine/_pairs.py``): the lazy tally against
  :meth:`formation.metrics.Tally.observe` itself on trajectories made to hit
  every branch (pairs closing in, opening, at a constant distance, meeting,
  jittering at the rounding level, at the cut), ``rho`` and the near list
  against all pairs;
* the QP (``engine/_qp.py``) and the fallback's nearest point
  (``engine/_discs.py``) against :func:`formation.safety.qp.solve_qp2` and
  :func:`formation.safety.discs.nearest_outside` on random problems with
  ties, degenerate rows, infeasible QPs and many constraints;
* a 30-robot lattice under ``proposed+filter`` through both engines.
"""

from __future__ import annotations

import collections
import functools
import math

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from numba import njit  # noqa: E402

from formation.engine import kernels  # noqa: E402
from formation.metrics import Tally  # noqa: E402
from formation.safety.discs import nearest_outside as np_nearest_outside  # noqa: E402
from formation.safety.qp import solve_qp2 as np_solve_qp2  # noqa: E402
from formation.sampling import random_starts  # noqa: E402
from test_engine import both, filter_stages, lattice  # noqa: E402

DT = 0.01


def _pairs_module():
    kernels()  # imports the kernel modules with the engine's cache folder
    from formation.engine import _pairs

    return _pairs


def trajectory(N: int, steps: int, seed: int) -> np.ndarray:
    """Poses (steps, N, 3): robots on random arcs, and pairs made to hit every branch of the lazy tally."""
    rng = np.random.default_rng(seed)
    q = np.zeros((steps, N, 3))
    p0 = rng.uniform(-30.0, 30.0, (N, 2))
    v = rng.uniform(-8.0, 8.0, (N, 2))
    w = rng.uniform(-0.5, 0.5, N)
    for k in range(steps):
        t = k * DT
        q[k, :, 0] = p0[:, 0] + v[:, 0] * np.sin(w * t + 1.0) * 3.0
        q[k, :, 1] = p0[:, 1] + v[:, 1] * t
    if N < 10:  # a few robots: the pass folds every pair at once (engine/_pairs.DIRECT_UP_TO)
        q[:, 1, :2] = q[0, 1, :2]
        q[::3, 2, :2] = q[::3, 3, :2]
        return q
    q[:, 1, :2] = q[0, 1, :2]  # robots 1 and 2 parked: the same distance at every step (too close to call)
    q[:, 2, :2] = q[0, 1, :2] + np.array([4.0, 3.0])
    q[:, 3, :2] = q[:, 0, :2] + np.array([7.9, 0.0])  # with the reference: inside the cut, rigidly
    q[::3, 4, :2] = q[::3, 5, :2]  # robot 4 on top of robot 5 every third step (distance 0)
    q[:, 6, 0] = q[0, 6, 0] + 1e-13 * (np.arange(steps) % 3)  # jitter at the rounding level
    q[:, 7, :2] = q[:, 6, :2] + np.array([8.0, 0.0])  # exactly at the cut from robot 6
    s = np.linspace(-1.0, 1.0, steps)
    q[:, 8, :2] = np.stack([20.0 * s, np.full(steps, 0.5)], axis=1)  # 8 and 9 pass each other: closing, then opening
    q[:, 9, :2] = np.stack([-20.0 * s, np.full(steps, -0.5)], axis=1)
    return q


#: The two tally arrays the pairs' pass keeps (``observe_pairs`` reads them by name).
Minima = collections.namedtuple("Minima", ["min_distance_at_steps", "t_min_distance_at_steps"])


@functools.cache
def _run_pairs():
    """The time loop's use of the pass, compiled: start, ``observe_pairs`` each step, guards as the events set them,
    settle; and a count of the steps' disagreements with all pairs (near list, ``rho``, guards)."""
    from formation.engine._frames import PairsWork

    pairs = _pairs_module()
    observe_pairs, settle_pairs, start_pairs = pairs.observe_pairs, pairs.settle_pairs, pairs.start_pairs
    rows, direct = pairs.XY_ROWS, pairs.DIRECT_UP_TO

    @njit(error_model="numpy")
    def run(q, cut, steps, dt, thr):
        N = q.shape[1]
        P = N * (N - 1) // 2
        lazy = N > direct  # else rho is exact for every pair
        min_d = np.full((1, N, N), np.inf)
        t_min = np.zeros((1, N, N))
        rho = np.empty((N, N))
        guard = np.full((N, N), np.inf)
        lz = np.empty(P)
        xy = np.empty((rows, N))
        near = np.empty(P + N + 1, dtype=np.int64)
        bad = 0
        start_pairs(0, min_d, rho, lz)
        for k in range(steps):
            observe_pairs(0, k * dt, (k - 1) * dt, q[k], cut, PairsWork(rho, guard, lz, xy, near),
                          Minima(min_d, t_min))
            for j in range(N):
                listed = np.zeros(N, dtype=np.bool_)
                for m in range(near[P + j], near[P + j + 1]):
                    i = near[m]
                    listed[i] = True
                    guard[i, j] = rho[i, j] - thr  # as _events leaves it
                for i in range(j):
                    r = math.hypot(q[k, i, 0] - q[k, j, 0], q[k, i, 1] - q[k, j, 1])
                    if r <= cut and not listed[i]:
                        bad += 1  # a pair within the cut left off the list
                    if (listed[i] or i == 0 or not lazy) and not (rho[i, j] == r and rho[j, i] == r):
                        bad += 1  # a listed pair (or one with the reference) without its exact distance
                    if lazy and not listed[i] and i > 0 and rho[i, j] != math.inf:
                        bad += 1
                    if not listed[i] and guard[i, j] != math.inf:
                        bad += 1  # off the list, the guard must say "no collision"
        settle_pairs(0, (steps - 1) * dt, min_d, t_min, lz, xy)
        return min_d, t_min, bad

    return run


@pytest.mark.parametrize(("N", "cut"), [(12, 8.0), (40, 8.0), (12, math.inf), (12, 0.0), (5, 8.0)])
def test_lazy_tally_is_tally_observe(N, cut):
    run = _run_pairs()
    for steps in (1, 2, 157, 400):
        q = trajectory(N, steps, seed=N + steps)
        min_d, t_min, bad = run(q, cut, steps, DT, 8.0)
        tally = Tally.new(1, N)
        for k in range(steps):
            tally.observe(k * DT, q[None, k], np.zeros((1, N, 2)))
        assert bad == 0
        np.testing.assert_array_equal(min_d, tally.min_distance, strict=True)
        np.testing.assert_array_equal(t_min, tally.t_min_distance, strict=True)


def _random_qp(rng: np.random.Generator, kind: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One QP ``min |w - w0|^2, A w >= b`` of a kind that exercises one path of ``engine/_qp.py``."""
    m = int(rng.integers(1, 12)) if kind < 4 else int(rng.integers(20, 60))
    if kind == 0:
        A = rng.normal(size=(m, 2))
        b = rng.normal(size=m) * 3.0
    elif kind == 1:  # regular normals, equal b: exact ties between candidates
        ang = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False) + rng.integers(0, 4) * np.pi / 2.0
        A = np.stack([np.cos(ang), np.sin(ang)], axis=1).round(3)
        b = np.full(m, float(rng.integers(-2, 3)))
    elif kind == 2:  # a zero row, near-parallel rows, b over seven decades
        A = rng.normal(size=(m, 2))
        A[rng.integers(0, m)] = 0.0
        if m > 1:
            A[1] = A[0] * (1.0 + 1e-13)
        b = -rng.normal(size=m) * 10.0 ** rng.uniform(-2.0, 5.0, size=m)
    elif kind == 3:  # small integers: many exact ties
        A = rng.integers(-2, 3, size=(m, 2)).astype(float)
        b = rng.integers(-3, 4, size=m).astype(float)
    else:  # the smooth candidate's shape: unit normals, a few near robots and many far ones (often infeasible)
        ang = rng.uniform(0.0, 2.0 * np.pi, m)
        A = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        dist = np.concatenate([rng.uniform(6.0, 9.0, 4), rng.uniform(9.0, 200.0, m - 4)])
        b = (7.5 - dist) / 0.01
    w0 = rng.normal(size=2) * (0.0 if kind == 3 else 2.0) * (100.0 if kind == 4 else 1.0)
    return w0, A, b


def test_qp_is_numpy_solve_qp2():
    kernels()
    from formation.engine._qp import solve_qp2

    rng = np.random.default_rng(11)
    q = np.empty((4, 64))
    infeasible = 0
    for trial in range(3000):
        w0, A, b = _random_qp(rng, trial % 5)
        W, F = np_solve_qp2(w0[None], A[None], b[None])
        x, y, ok = solve_qp2(w0[0], w0[1], np.ascontiguousarray(A), np.ascontiguousarray(b), q, len(b))
        assert ok == F[0], (trial, w0, A, b)
        np.testing.assert_array_equal([x, y], W[0], err_msg=f"trial {trial}", strict=True)
        infeasible += not ok
    assert 100 < infeasible < 2900  # both outcomes occur


def test_nearest_outside_is_numpy():
    kernels()
    from formation.engine._discs import nearest_outside

    rng = np.random.default_rng(12)
    q = np.empty((4, 64))
    for trial in range(2000):
        m = int(rng.integers(1, 8)) if trial % 2 else int(rng.integers(20, 60))
        C = rng.uniform(-12.0, 12.0, (m, 2)) * (1.0 if trial % 2 else 8.0)
        r = np.full(m, 7.0 + 1e-6) if trial % 3 else rng.uniform(0.5, 8.0, m)
        if m > 1 and trial % 5 == 0:  # tangent discs, and a pair 1e-11 apart
            C[1] = C[0] + np.array([r[0] + r[1], 0.0])
            if m > 2:
                C[2] = C[0] + 1e-11
        e = C[0] + rng.normal(size=2) * 2.0 if trial % 7 else C[0].copy()  # at a centre: toward decides
        toward = e + rng.normal(size=2)
        Y = np_nearest_outside(e[None], C[None], r[None], toward=toward[None])
        y = nearest_outside(e[0], e[1], np.ascontiguousarray(C), r, m, toward[0], toward[1], q)
        np.testing.assert_array_equal(y, Y[0], err_msg=f"trial {trial}", strict=True)


def test_thirty_robots_filtered(tmp_path):
    """A 30-robot lattice from random starts under ``proposed+filter``: the filter corrects, both engines agree."""
    sc = lattice(tmp_path, 29).with_options(duration=3.0, dt=0.02)
    plant = random_starts(sc, 2, np.random.default_rng(7), radius=(10.0, 60.0))
    stages: set[int] = set()
    a, _ = both(plant, "proposed+filter", spies=[filter_stages(stages)])
    assert a.tally.interventions.sum() > 0 and {1, 2} <= stages
