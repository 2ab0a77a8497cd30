"""The one-step safety filter keeps each pair at its floor all along every step, not only at the steps.

A candidate input is accepted only when its arc stays at or above the floor
``F_ij = min(rho_ij, R_ij) - slack`` from every robot above (both on their
arcs, :mod:`formation.safety.along`). These tests check that property with
the certified arc-to-arc law on what the filter returned, step by step, in
batches where the nominal arcs do pass through other robots inside a step
while ending outside them (what a check of the endpoints alone lets by).
"""

from __future__ import annotations

import dataclasses
from typing import Any
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formation as fm
import formation.safety.filter as filter_mod
from formation.arcs import arc_min_bounds
from formation.kinematics import step as arc_step
from formation.safety import FilterParams, SafetyFilter
from formation.safety.filter import ESCAPE, FALLBACK, NOMINAL, filter_inputs
from formation.sampling import random_starts
from formation.sim import simulate_batch
from formation.supervisor.geometry import Geometry

DEFAULT = FilterParams()


def floor_of(rho: np.ndarray, R: np.ndarray, slack: float, D: np.ndarray) -> np.ndarray:
    """The floor written out: ``m - min(slack, (m - 2D) / 2)``, ``m = min(rho, R)``, no dip below contact."""
    m = np.minimum(rho, R)
    return m - np.clip((m - 2.0 * D) / 2.0, 0.0, slack)


def watched(plant: fm.Plant, sup: Any) -> list[tuple[Any, ...]]:
    """Run ``plant`` under ``sup`` (numpy); each step's (q, rho, u_nom, u, stage, unmet) as the filter saw it."""
    steps: list[tuple[Any, ...]] = []
    real = filter_mod.filter_inputs

    def spy(g: Geometry, u_nom: Any, plant_: fm.Plant, params: FilterParams = DEFAULT, **kw: Any) -> Any:
        u, stage, unmet = real(g, u_nom, plant_, params, **kw)
        steps.append((g.q.copy(), g.rho.copy(), u_nom.copy(), u.copy(), stage.copy(), unmet.copy()))
        return u, stage, unmet

    with mock.patch.object(filter_mod, "filter_inputs", spy):
        simulate_batch(plant, sup)
    return steps


def arc_minima(q: np.ndarray, u: np.ndarray, plant: fm.Plant) -> np.ndarray:
    """Each pair's closest distance over the step (B, N, N), ``i > j`` filled: the law on the applied inputs."""
    w = u.copy()
    w[:, 1:, 0] = np.clip(u[:, 1:, 0], -plant.v_max[:, None], plant.v_max[:, None])
    w[:, 1:, 1] = np.clip(u[:, 1:, 1], -plant.omega_max[:, None], plant.omega_max[:, None])
    N = q.shape[1]
    out = np.full((q.shape[0], N, N), np.inf)
    for i in range(1, N):
        for j in range(i):
            out[:, i, j] = arc_min_bounds(q[:, i], w[:, i], q[:, j], w[:, j], plant.dt)[0]
    return out


@pytest.fixture(scope="module")
def fast_starts() -> fm.Plant:
    """48 random paper starts at dt = 0.1, 8 s: start-up commands of hundreds of m/s."""
    paper = fm.load_scenario("paper")
    return random_starts(paper.with_options(duration=8.0, dt=0.1), 48, np.random.default_rng(3))


@pytest.mark.parametrize("inner", ["proposed", "vr-only"])
def test_every_accepted_arc_keeps_its_floor(fast_starts: fm.Plant, inner: str) -> None:
    plant = fast_starts
    s = DEFAULT.barrier(plant.D)[:, None]
    passed_through = accepted = 0
    stages: set[int] = set()
    for q, rho, u_nom, u, stage, unmet in watched(plant, f"{inner}+filter"):
        got, nominal = arc_minima(q, u, plant), arc_minima(q, u_nom, plant)
        stages.update(np.unique(stage[:, 1:]).tolist())
        for i in range(1, plant.N):
            floor = floor_of(rho[:, i, :i], s, DEFAULT.slack, plant.D[:, None])
            ok = ~unmet[:, i]
            assert (got[ok, i, :i] >= floor[ok] - 1e-9).all(), f"follower {i}: an accepted arc dips below its floor"
            accepted += int(ok.sum())
            # what a check of the endpoints alone lets by: the nominal ends outside s, dips below the floor inside
            passed_through += int(((nominal[:, i, :i] < floor - 1e-3).any(axis=1) & (stage[:, i] != NOMINAL)).sum())
    assert passed_through > 0  # the batch has arcs the filter had to refuse inside the step
    assert accepted > 0
    assert {NOMINAL, FALLBACK} <= stages
    assert max(stages) >= ESCAPE  # a rescue was needed and found


def test_a_nominal_arc_through_the_reference_is_refused(paper: fm.Scenario) -> None:
    """F1 drives 30 m in one step straight through the reference and ends 15 m past it."""
    plant = dataclasses.replace(paper.with_options(dt=0.01).to_plant(), q0=np.array(
        [[[0.0, 0.0, 0.0], [-15.0, 0.0, 0.0], [-60.0, 40.0, 0.0]]]))
    q = plant.q0
    g = Geometry.of(q, np.zeros((1, 3, 2)), plant)
    u_nom = np.array([[[2.5, 0.0], [3000.0, 0.0], [0.0, 0.0]]])
    end = q[0, 1, 0] + 3000.0 * plant.dt
    assert end - 2.5 * plant.dt > DEFAULT.barrier(plant.D)[0]  # the endpoint alone passes
    u, stage, unmet = filter_inputs(g, u_nom, plant)
    assert stage[0, 1] != NOMINAL and not unmet[0, 1]
    d = arc_minima(q, u, plant)[0, 1, 0]
    assert d >= DEFAULT.barrier(plant.D)[0] - DEFAULT.slack
    assert arc_minima(q, u_nom, plant)[0, 1, 0] < 1e-6  # the nominal goes through the reference


def test_slack_is_a_parameter(fast_starts: fm.Plant) -> None:
    """A larger slack accepts more arcs (fewer rescues); every accepted arc still keeps the looser floor."""
    loose = FilterParams(slack=0.5)
    sup = SafetyFilter("vr-only", loose)
    s = loose.barrier(fast_starts.D)[:, None]
    for q, rho, _, u, _, unmet in watched(fast_starts, sup):
        got = arc_minima(q, u, fast_starts)
        for i in range(1, fast_starts.N):
            ok = ~unmet[:, i]
            assert (got[ok, i, :i] >= floor_of(rho[:, i, :i], s, 0.5, fast_starts.D[:, None])[ok] - 1e-9).all()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), dt=st.sampled_from([0.01, 0.03, 0.05, 0.1, 0.2]),
       inner=st.sampled_from(["proposed", "vr-only", "baseline"]), radius=st.sampled_from([(8.0, 20.0), (10.0, 40.0)]))
def test_accepted_arcs_keep_their_floor_on_any_start(seed: int, dt: float, inner: str,
                                                      radius: tuple[float, float]) -> None:
    """Random starts, steps and inner supervisors: every accepted arc keeps its floor; the steps keep R_ij."""
    paper = fm.load_scenario("paper")
    plant = random_starts(paper.with_options(duration=3.0, dt=dt), 8, np.random.default_rng(seed), radius=radius)
    s = DEFAULT.barrier(plant.D)[:, None]
    for q, rho, _, u, _, unmet in watched(plant, f"{inner}+filter"):
        got = arc_minima(q, u, plant)
        for i in range(1, plant.N):
            ok = ~unmet[:, i]
            floor = floor_of(rho[:, i, :i], s, DEFAULT.slack, plant.D[:, None])
            assert (got[ok, i, :i] >= floor[ok] - 1e-9).all()
            contact = np.broadcast_to(2.0 * plant.D[:, None], floor.shape)
            apart = ok[:, None] & (np.minimum(rho[:, i, :i], s) > contact)  # accepted, not in contact now
            assert (got[:, i, :i][apart] > contact[apart]).all()  # no contact inside the step


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dt=st.sampled_from([0.01, 0.1, 0.5]))
def test_the_turn_on_the_spot_passes_where_standing_still_does(seed: int, dt: float) -> None:
    """The rescue ``turn`` (``v = 0``, any turn rate) has standing still's path: ``Above.passes`` gives it the same
    answer, against robots above on arcs of up to hundreds of m/s, some of them crossing the follower's floor."""
    from formation.safety.candidates import Above

    rng = np.random.default_rng(seed)
    b, m = 64, 3
    q = np.column_stack([rng.uniform(-5, 5, (b, 2)), rng.uniform(-np.pi, np.pi, b)])
    dist = 7.0 + rng.uniform(-0.5, 1.0, (b, m))
    bearing = rng.uniform(-np.pi, np.pi, (b, m))
    qa = np.stack([q[:, None, 0] + dist * np.cos(bearing), q[:, None, 1] + dist * np.sin(bearing),
                   rng.uniform(-np.pi, np.pi, (b, m))], axis=-1)
    V = np.stack([rng.choice([0.0, 1.0, 30.0, 300.0], (b, m)) * rng.uniform(-1, 1, (b, m)),
                  rng.uniform(-20.0, 20.0, (b, m))], axis=-1)
    P = arc_step(qa, V, dt)
    R = np.minimum(dist, 7.0)
    above = Above(qa, P, V, R, R - 0.5)
    stand = above.passes(q, np.zeros((b, 2)), q, dt)
    turn = np.column_stack([np.zeros(b), rng.uniform(-50.0, 50.0, b)])
    e = np.column_stack([q[:, :2], q[:, 2] + turn[:, 1] * dt])
    np.testing.assert_array_equal(above.passes(q, turn, e, dt), stand)
    assert 0 < stand.sum() < b  # both answers occur


def test_the_floor_never_allows_contact() -> None:
    """A pair may dip slack below min(rho, R), but at most half its way to contact, and none once in contact."""
    from formation.safety.along import floors

    rho = np.array([[7.0, 20.0, 6.02, 6.2, 5.9]])
    R = np.full_like(rho, 7.0)
    got = floors(rho, R, 0.1, np.array([[6.0]]))
    np.testing.assert_allclose(got, [[6.9, 6.9, 6.01, 6.1, 5.9]], atol=1e-12)
    assert (got[rho > 6.0] > 6.0).all()


# -- clear_below: a robot above keeps clear of the robots below standing still ----------------------------------


def still_margins(q: np.ndarray, rho: np.ndarray, u: np.ndarray, unmet: np.ndarray, plant: fm.Plant,
                  params: FilterParams) -> np.ndarray:
    """For every pair of followers j < i: how far j's applied arc stays above the floor from i standing still.

    The smaller of the margin along the step (the law's closest distance less the floor) and at the end (j's
    endpoint less ``min(rho, R)``), (B, N, N) at ``[b, j, i]``; ``inf`` where j's own step was unmet or j is the
    reference (whose input is not filtered).
    """
    w = u.copy()
    w[:, 1:, 0] = np.clip(u[:, 1:, 0], -plant.v_max[:, None], plant.v_max[:, None])
    w[:, 1:, 1] = np.clip(u[:, 1:, 1], -plant.omega_max[:, None], plant.omega_max[:, None])
    s = params.barrier(plant.D)
    B, N = q.shape[:2]
    out = np.full((B, N, N), np.inf)
    for j in range(1, N):
        end = arc_step(q[:, j], w[:, j], plant.dt)
        for i in range(j + 1, N):
            m = np.minimum(rho[:, i, j], s)
            floor = floor_of(rho[:, i, j], s, params.slack, plant.D)
            along = arc_min_bounds(q[:, i], np.zeros((B, 2)), q[:, j], w[:, j], plant.dt)[0] - floor
            at_end = np.hypot(*(end[:, :2] - q[:, i, :2]).T) - m
            out[:, j, i] = np.where(unmet[:, j], np.inf, np.minimum(along, at_end))
    return out


@pytest.mark.parametrize("limits", [False, True])
def test_standing_still_is_always_an_answer(limits: bool) -> None:
    """Five robots at dt = 0.1, with and without actuator limits. ``clear_below = "always"``: every follower's
    applied arc keeps its floor (and ``min(rho, R)`` at the end) from every follower below standing where it is,
    so that standing still passes every follower above. ``"never"``: the same batch has arcs that corner a robot
    below. ``"cornered"`` (the default) leaves no more steps without a passing input than ``"never"`` (the few
    left under limits are the reference's, which no filter moves: ``test_engine_filter.py`` has a follower
    cornered by followers above and freed)."""
    sc = fm.load_scenario("wedge5").with_options(duration=6.0, dt=0.1)
    plant = random_starts(sc, 12, np.random.default_rng(8), radius=(8.0, 25.0))
    if limits:
        plant = dataclasses.replace(plant, v_max=np.full(plant.B, 6.0), omega_max=np.full(plant.B, 1.5))
    worst, unmet_steps = {}, {}
    for clear in ("always", "never", "cornered"):
        params = FilterParams(clear_below=clear)
        steps = watched(plant, SafetyFilter("proposed", params))
        worst[clear] = min(still_margins(q, rho, u, unmet, plant, params).min() for q, rho, _, u, _, unmet in steps)
        unmet_steps[clear] = sum(int(unmet.sum()) for *_, unmet in steps)
    assert -1e-9 <= worst["always"] < 1.0  # some arcs come close to a robot below, none below its floor
    assert worst["never"] < -0.1  # robots above drove through where robots below stood
    assert unmet_steps["cornered"] <= unmet_steps["never"], unmet_steps


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 9), st.data())
def test_every_chain_handles_each_pair_once(N, data):
    """``filter._chain`` with followers filtered first (promoted) and/or only some filtered: every filtered
    follower comes once, after the robots it yields to; each pair with a filtered robot is handled by exactly one of
    its robots (the one filtered later); the reference is never filtered and yields to no one."""
    from formation.safety.filter import _chain

    followers = list(range(1, N))
    only = data.draw(st.none() | st.lists(st.sampled_from(followers), min_size=1, unique=True))
    chosen = followers if only is None else sorted(only)
    first = data.draw(st.lists(st.sampled_from(chosen), unique=True, max_size=len(chosen)))
    chain = _chain(N, only, first)
    order = [i for i, _, _ in chain]
    assert sorted(order) == chosen and order[:len(first)] == first
    handled: dict[tuple[int, int], int] = {}
    for k, (i, others, lower) in enumerate(chain):
        yields = list(range(N))[others] if isinstance(others, slice) else [int(j) for j in others]
        assert i not in yields and 0 in yields
        assert [int(j) for j in lower] == order[k + 1:]
        assert set(order[:k]) <= set(yields) and not set(order[k:]) & set(yields)
        for j in yields:
            pair = (min(i, j), max(i, j))
            handled[pair] = handled.get(pair, 0) + 1
    expected = {(min(i, j), max(i, j)) for i in chosen for j in range(N) if j != i}
    assert set(handled) == expected and set(handled.values()) == {1}
