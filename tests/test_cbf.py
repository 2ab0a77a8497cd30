"""``cbf``: the batched barrier-certificate QP, its reference solver and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

import formation as fm
from _safety_cases import HEAD_ON, F, scenario
from formation.comparators import CBF, DEFAULT_CBF, CBFParams
from formation.comparators.cbf import barrier_constraints, solve_box_qp, solve_box_qp_qpsolvers
from formation.comparators.projection import point_ahead, si_to_uni, uni_to_si
from formation.supervisor.base import VR
from formation.supervisor.geometry import Geometry

#: batched vs qpsolvers (OSQP at eps 1e-10): solutions agree to this [m/s]
SOLUTION_TOL = 1e-6
#: constraints hold to this in both solutions, where the QP is feasible [m/s]
CONSTRAINT_TOL = 1e-7



def random_qps(rng: np.random.Generator, B: int, N: int, boxed: bool):
    p = rng.uniform(-12, 12, (B, N, 2))
    w = rng.normal(0, 3, (B, N, 2))
    bound = rng.choice([2.0, 4.0, 8.0], B) if boxed else np.full(B, 1e3)
    A, b, _ = barrier_constraints(p, w[:, 0], np.full(B, 9.0), 1.0)
    w0 = np.clip(w[:, 1:].reshape(B, -1), -bound[:, None], bound[:, None])
    return w0, A, b, bound


def violation(w, A, b):
    return np.max(b - np.einsum("bmv,bv->bm", A, w), axis=1)


# -- the QP solver ------------------------------------------------------------------


@pytest.mark.parametrize("boxed", [False, True])
@pytest.mark.parametrize("N", [2, 3, 4, 5])
def test_batched_solver_matches_qpsolvers(N, boxed):
    """800 random QPs (4 robot counts x box or not): same solution, same constraint satisfaction.

    With a box, deep overlaps make some QPs infeasible; both solvers then drop
    the box and clip (the certificates win), and still agree.
    """
    pytest.importorskip("qpsolvers")
    rng = np.random.default_rng(100 * N + boxed)
    w0, A, b, bound = random_qps(rng, 100, N, boxed)
    x, info = solve_box_qp(w0, A, b, bound)
    y = solve_box_qp_qpsolvers(w0, A, b, bound, "osqp")
    assert info.active.sum() >= 30 and info.converged.all()
    np.testing.assert_allclose(x, y, rtol=0, atol=SOLUTION_TOL)
    # where the box leaves a feasible set, both meet every certificate and the box
    feasible = violation(y, A, b) <= CONSTRAINT_TOL
    assert feasible.sum() >= (20 if boxed else 100)
    assert (violation(x, A, b)[feasible] <= CONSTRAINT_TOL).all()
    assert (np.abs(x) <= bound[:, None] + 1e-12).all()


def test_without_box_the_certificates_can_always_be_met():
    """Followers' velocities free, the reference fixed: every random QP is feasible."""
    rng = np.random.default_rng(5)
    w0, A, b, bound = random_qps(rng, 400, 5, boxed=False)
    x, info = solve_box_qp(w0, A, b, bound)
    assert info.converged.all() and (violation(x, A, b) <= CONSTRAINT_TOL).all()


def test_solver_leaves_a_feasible_nominal_alone():
    rng = np.random.default_rng(6)
    w0, A, b, bound = random_qps(rng, 300, 3, boxed=False)
    x, info = solve_box_qp(w0, A, b, bound)
    ok = ~info.active
    assert ok.sum() > 20
    assert np.array_equal(x[ok], w0[ok])
    assert (violation(w0[ok], A[ok], b[ok]) <= 1e-9).all()


def test_batched_solver_matches_qpsolvers_along_the_paper_run(paper_runs):
    """The QPs the paper run meets (every 20th step) give the same solutions with OSQP."""
    pytest.importorskip("qpsolvers")
    res = paper_runs["cbf"]
    plant = res.scenario.to_plant()
    sup = CBF()
    q = res.q[::20]
    plants = plant.repeat(q.shape[0])
    u_nom = Geometry.of(q, plants.initial_velocity(), plants).u_vr
    w0, A, b, bound = sup.qp(q, u_nom, plants)
    x, info = solve_box_qp(w0, A, b, bound)
    y = solve_box_qp_qpsolvers(w0, A, b, bound, "osqp")
    assert info.active.sum() >= 20
    np.testing.assert_allclose(x, y, rtol=0, atol=SOLUTION_TOL)


# -- the filter ------------------------------------------------------------------


def test_round_trip_of_the_point_ahead():
    rng = np.random.default_rng(1)
    q = rng.uniform(-5, 5, (50, 3))
    u = rng.normal(0, 2, (50, 2))
    np.testing.assert_allclose(si_to_uni(q, uni_to_si(q, u, 0.7), 0.7), u, atol=1e-12)


def test_filter_leaves_the_nominal_alone_when_no_constraint_is_active():
    sc = scenario([F("F1", (-10.0, -10.0, 0.0), (10.0, 10.0)), F("F2", (-1.0, 10.0, 0.0), (-10.0, 1.0))])
    plant = sc.to_plant()
    q = plant.q0
    u_nom = Geometry.of(q, plant.initial_velocity(), plant).u_vr
    u, info = CBF().filter(q, u_nom, plant)
    assert not info.active.any()
    np.testing.assert_allclose(u, u_nom, rtol=0, atol=1e-12)


def test_far_apart_the_closed_loop_is_vr_tracking():
    """Followers that never come near anything: ``cbf`` runs exactly as ``vr-only``."""
    sc = scenario([F("F1", (-12.0, -9.0, 0.3), (10.0, 10.0)), F("F2", (0.0, 12.0, -0.2), (-10.0, 1.0))],
                  duration=10.0)
    a = fm.simulate(sc, "vr-only")
    b = fm.simulate(sc, "cbf")
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", HEAD_ON)
def test_head_on_keeps_the_barrier(name):
    """The certified set h >= 0 stays invariant (to 1e-3 m^2) where VR tracking alone collides."""
    sc = scenario(HEAD_ON[name])
    assert fm.simulate(sc, "vr-only").summary["contact"] is True
    res = fm.simulate(sc, "cbf")
    p = point_ahead(res.q, DEFAULT_CBF.L)
    iu = np.triu_indices(p.shape[1], 1)
    dist = np.hypot(*(p[:, iu[0]] - p[:, iu[1]]).transpose(2, 0, 1))
    s = DEFAULT_CBF.safety_distance(sc.robot.D, sc.robot.d)
    assert (dist**2 - s**2).min() >= -1e-3
    assert res.summary["contact"] is False
    assert res.summary["min_distance_overall"] >= s - 2 * DEFAULT_CBF.L - 1e-3


def test_qpsolvers_closed_loop_matches_batched(paper):
    pytest.importorskip("qpsolvers")
    a = fm.simulate(paper, CBF(), duration=5.0)
    b = fm.simulate(paper, CBF(CBFParams(solver="qpsolvers")), duration=5.0)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-6)


# -- conformance on the paper scenario ----------------------------------------------


def test_paper_scenario_no_contact(paper_runs):
    res = paper_runs["cbf"]
    assert np.isfinite(res.q).all() and np.isfinite(res.u).all()
    assert res.summary["contact"] is False
    assert (res.mode[:, 1:] == VR).all()
    assert res.summary["switches"] == 0


# Batched equals one-by-one: tests/test_sim.py::test_batched_equals_one_by_one runs every supervisor.


def test_parameters():
    assert fm.get_supervisor("cbf").params == DEFAULT_CBF == CBFParams()
    for bad in ({"L": 0.0}, {"margin": -1.0}, {"gamma": 0.0}, {"class_k": "quadratic"},
                {"solver": "cvxpy"}, {"max_iter": 0}):
        with pytest.raises(ValueError):
            CBFParams(**bad)
