"""The numba engine runs the one-step safety filter (``<inner>+filter``) to the numpy engine's last bit.

Each test runs a plant through both engines and compares everything
(:func:`test_engine.assert_same`: tallies with ``interventions`` and
``intervention_episodes``, the event log with its ``intervention`` rows,
recorded q/u/mode). The numpy run is watched (``filter_inputs`` wrapped) to
check that the filter acted and which stages it used: nominal, smooth and
fallback all occur in the random batches.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("numba")

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formation as fm
from formation.events import INTERVENTION
from formation.safety import FilterParams, SafetyFilter
from formation.safety.filter import DASH, ESCAPE, SHORT, STAGES, TURN
from formation.sampling import random_starts
from formation.sim import BackendError, BatchResult, simulate_batch
from test_engine import assert_same, filter_stages
from test_engine import both as both_engines

INNER = ("proposed", "vr-only", "baseline")


def both(plant: fm.Plant, sup: object) -> tuple[BatchResult, set[int]]:
    """Both engines' results, asserted equal; the numpy result and the filter stages it used."""
    stages: set[int] = set()
    a, _ = both_engines(plant, sup, spies=[filter_stages(stages)])
    return a, stages


def intervention_rows(br: BatchResult) -> int:
    return sum(k == INTERVENTION for k in br.events.kind)


@pytest.fixture
def starts(paper):
    """24 random starts of the paper scenario, 12 s at dt = 0.02: the filter acts in many."""
    return random_starts(paper.with_options(duration=12.0, dt=0.02), 24, np.random.default_rng(1))


@pytest.mark.parametrize("inner", INNER)
def test_random_starts(starts, inner):
    a, stages = both(starts, f"{inner}+filter")
    assert a.tally.interventions.sum() > 0
    assert intervention_rows(a) == a.tally.intervention_episodes.sum() > 0
    assert {0, 1, 2} <= stages <= set(range(len(STAGES)))  # nominal, smooth and fallback all used


@pytest.mark.parametrize("inner", ["proposed", "vr-only"])
def test_rescues_along_the_step(paper, inner):
    """48 starts at dt = 0.1: fallback arcs that pass through a robot above inside the step, and the rescues."""
    plant = random_starts(paper.with_options(duration=8.0, dt=0.1), 48, np.random.default_rng(3))
    _, stages = both(plant, f"{inner}+filter")
    assert stages & {TURN, ESCAPE, SHORT, DASH}


@pytest.mark.parametrize("inner", INNER)
def test_prediction_previous_and_kappa(starts, inner):
    params = FilterParams(prediction="previous", kappa=0.5, margin=2.0)
    a, stages = both(starts, SafetyFilter(inner, params))
    assert a.tally.interventions.sum() > 0 and 2 in stages


@pytest.mark.parametrize("inner", ("proposed", "vr-only"))
def test_actuator_limits(starts, inner):
    """Finite v_max / omega_max: the clip binds inside the filter's predictions and after it."""
    plant = dataclasses.replace(starts, v_max=np.full(starts.B, 3.0), omega_max=np.linspace(0.3, 1.0, starts.B))
    a, _ = both(plant, f"{inner}+filter")
    assert a.tally.interventions.sum() > 0
    assert a.u is not None and np.any(np.abs(a.u[:, :, 1:, 1]) == 0.3)


def test_five_robots_and_loose_guards():
    """wedge5 (up to 4 robots above a follower: QP vertices, disc crossings), guards off."""
    sc = fm.load_scenario("wedge5")
    plant = random_starts(sc.with_options(duration=8.0, dt=0.02), 8, np.random.default_rng(5), radius=(8.0, 25.0))
    for clear in ("cornered", "always", "never"):
        params = FilterParams(max_turn_change=np.inf, max_speed_change=np.inf, margin=3.0, clear_below=clear)
        a, stages = both(plant, SafetyFilter("proposed", params))
        assert a.tally.interventions.sum() > 0 and 1 in stages


def test_paper_run_never_filtered(paper):
    """The paper run: the filter never acts, and proposed+filter is proposed to the last bit in both engines."""
    a, stages = both(paper.to_plant(), "proposed+filter")
    assert stages == {0} and a.tally.interventions.sum() == 0
    plain = simulate_batch(paper.to_plant(), "proposed", record=True, backend="numba")
    np.testing.assert_array_equal(plain.u, a.u, strict=True)


def test_unsupported_inner_is_refused(paper):
    plant = paper.with_options(duration=1.0).to_plant()
    name = "proposed+backup+filter"  # an inner supervisor the kernels do not run
    with pytest.raises(BackendError, match=r"does not run supervisor 'proposed\+backup\+filter' \(it runs "):
        simulate_batch(plant, name, backend="numba")
    assert_same(simulate_batch(plant, name, backend="auto"), simulate_batch(plant, name))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**32 - 1),
    inner=st.sampled_from(INNER),
    B=st.integers(1, 4),
    prediction=st.sampled_from(("filtered", "previous")),
    kappa=st.sampled_from((1.0, 0.3)),
    clear_below=st.sampled_from(("cornered", "always", "never")),
    margin=st.sampled_from((0.0, 1.0, 4.0)),
    L=st.sampled_from((0.5, 2.0)),
    turn=st.sampled_from((0.5, 0.05, np.inf)),
    v_max=st.sampled_from((np.inf, 3.0)),
)
def test_random_starts_hypothesis(paper, seed, inner, B, prediction, kappa, clear_below, margin, L, turn, v_max):
    base = paper.with_options(duration=5.0, dt=0.02)
    plant = random_starts(base, B, np.random.default_rng(seed), radius=(8.0, 30.0))
    plant = dataclasses.replace(plant, v_max=np.full(B, v_max))
    params = FilterParams(prediction=prediction, kappa=kappa, margin=margin, L=L, max_turn_change=turn,
                          clear_below=clear_below)
    both(plant, SafetyFilter(inner, params))


def test_dash_rescue_against_a_robot_coming_sideways(paper):
    """The reference drives at 50 m/s straight at F1, which faces across its path 7.5 m ahead: only a run clears."""
    base = paper.with_options(duration=1.0, dt=0.1).to_plant()
    q0 = np.array([[[0.0, 0.0, 0.0], [7.5, 0.0, np.pi / 2], [-80.0, 60.0, 0.0]]])
    plant = dataclasses.replace(base, q0=q0, u_ref=np.array([[50.0, 0.0]]))
    _, stages = both(plant, "vr-only+filter")
    assert DASH in stages


def test_the_engine_tries_the_rescues_numpy_tries():
    from formation.engine._filter import N_RESCUES
    from formation.safety.filter import RESCUES

    assert len(RESCUES) == N_RESCUES


def unmet_spy(unmet: list[bool]):
    """A wrapper of ``filter_inputs`` appending, at every call, whether some follower was left unmet."""
    def spy(real):
        def wrapped(*args, **kwargs):
            u, stage, miss = real(*args, **kwargs)
            unmet.append(bool(miss.any()))
            return u, stage, miss
        return wrapped
    return spy


def test_best_effort_when_no_candidate_keeps_every_floor():
    """A wedge5 start (trial 774 of wedge5-120) where, when robots above ignore robots below
    (``clear_below = "never"``), F4 at the barrier from two robots above has no input that keeps every floor at
    11.11 s: both engines take the same best effort, and the steps keep the barrier (the arc still dips: none of
    the candidates avoids it). With ``"cornered"`` (the default) the chain is filtered again with the robots
    above keeping clear of F4, and with ``"always"`` they always do: no step is left unmet and no pair comes
    below its floor, in either engine."""
    from formation.sweep import apply_draws, draw_trials, load_sweep_spec

    spec = load_sweep_spec("wedge5-120")
    plant = apply_draws(spec.base.with_options(duration=11.5).to_plant(), draw_trials(spec, [774]))
    unmet: list[bool] = []
    import formation.safety.filter as filter_mod

    spy = unmet_spy(unmet)
    yielding = SafetyFilter("proposed", FilterParams(clear_below="never"))
    a, _ = both_engines(plant, yielding, spies=[(filter_mod, "filter_inputs", spy)])
    pairs = np.triu_indices(plant.N, 1)
    assert any(unmet)  # the best effort was taken
    assert a.tally.min_distance_at_steps[0][pairs].min() >= 7.0 - 1e-9  # R_ij kept
    assert a.tally.min_distance[0][pairs].min() < 6.9  # below the floor inside a step
    for clear in ("cornered", "always"):
        unmet.clear()
        b, _ = both_engines(plant, SafetyFilter("proposed", FilterParams(clear_below=clear)),
                            spies=[(filter_mod, "filter_inputs", spy)])
        assert not any(unmet), clear
        assert b.tally.min_distance[0][pairs].min() >= 6.9 - 1e-9  # the floor, in continuous time


#: paper-limits starts on which, before the turn on the spot was a rescue, both followers stood still from a few
#: seconds on to the end (60 s): a follower whose forward arcs all came at the robot above stood still, cornered
#: at every step, and the robot above stood still for it (measured on the sweep's 1,000 starts).
FROZE_WITHOUT_TURN = [14, 24, 28, 54, 70, 91]


def test_under_limits_a_follower_facing_a_robot_above_turns_on_the_spot():
    """paper-limits (``v_max = 5``, ``omega_max = 2``): both engines turn such a follower on the spot, bit for bit
    over the first 8 s, and the compiled engine takes every one of these starts to its formation by 60 s."""
    from formation.sweep.draws import apply_draws, draw_trials
    from formation.sweep.load import load_sweep_spec
    from formation.sweep.rows import simulate_rows

    spec = load_sweep_spec("paper-limits")
    draws = draw_trials(spec, FROZE_WITHOUT_TURN)
    plant = apply_draws(spec.base.to_plant(), draws)
    _, stages = both(apply_draws(spec.base.with_options(duration=8.0).to_plant(), draws), "proposed+filter")
    assert TURN in stages
    rows = simulate_rows(plant, spec.base.make_supervisor("proposed+filter"), scenario="paper-limits",
                         trials=FROZE_WITHOUT_TURN, seeds=[0] * len(draws), backend="numba")
    assert rows["reached"].all(), rows[["trial", "reached", "formation_error_final_max"]]


def test_a_follower_the_reference_corners_is_promoted():
    """Trial 98 of the ten-robot sweep (seed 10): at 4.07 s F6 sits at the barrier from the reference, F2 and F5,
    and even with F2 and F5 keeping clear of it standing, the reference leaves it no input (before promotion:
    5.72 m F5-F6 inside that step, a contact). Promoted, F6 answers the reference first and the others its arc:
    both engines bit for bit over the first 6 s, no step unmet and every pair at or above its floor (6.9 m)
    at every instant."""
    import formation.safety.filter as filter_mod
    from formation.sweep import apply_draws, draw_trials, load_sweep_spec

    spec = load_sweep_spec("ten")
    plant = apply_draws(spec.base.with_options(duration=6.0).to_plant(), draw_trials(spec, [98]))
    promoted: list[int] = []

    def spy(real):
        def wrapped(sc, out, *args, **kwargs):
            stuck = out[2] & args[-1][1]
            promoted.extend(int(i) for i in np.flatnonzero(stuck.any(axis=0)))
            return real(sc, out, *args, **kwargs)
        return wrapped

    unmet: list[bool] = []
    a, _ = both_engines(plant, "proposed+filter", spies=[(filter_mod, "_promote", spy),
                                                          (filter_mod, "filter_inputs", unmet_spy(unmet))])
    assert promoted and set(promoted) == {6}  # F6 (at 14 steps)
    assert not any(unmet)
    pairs = np.triu_indices(plant.N, 1)
    assert a.tally.min_distance[0][pairs].min() >= 6.9 - 1e-9  # the floor, in continuous time
