"""Simulator, supervisors and the paper's Section 5 run."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import formation as fm
from formation.kinematics import step, vrr_point
from formation.sampling import random_starts
from formation.sim import simulate_batch
from formation.supervisor import known_modes, supervisor_class
from formation.supervisor.base import MODE_REF, MODE_VR, REF, ModeState
from formation.supervisor.geometry import Geometry
from formation.supervisor.proposed import CASE1


def switch_events(res: fm.Result, robot: str | None = None) -> list[dict]:
    return [
        e for e in res.events
        if e["event"] != "collision" and (robot is None or e["robot"] == robot)
    ]


# -- the paper (its Section 5 narrative: tests/test_paper.py) -------------------


@pytest.mark.parametrize("name", ["proposed", "baseline"])
def test_a_collision_seen_under_vr_tracking_starts_ll_at_once(paper_runs, name):
    """min_dwell never delays a reaction: a collision detected under VR tracking starts l-l at that step.

    The switch to l-l is logged at the same step as the collision, even within
    min_dwell of the last switch (min_dwell only guards leaving l-l and
    case-to-case changes).
    """
    res = paper_runs[name]
    mode = "VR"
    for e in (e for e in res.events if e["robot"] == "F2"):
        if e["event"] == "collision" and mode == "VR" and (name == "proposed" or e["other"] != "R"):
            # the baseline does not look at the reference
            nxt = next(f for f in res.events if f["robot"] == "F2" and f["event"] != "collision" and f["t"] >= e["t"])
            assert nxt["event"] == "switch-to-ll" and nxt["t"] == e["t"], (e, nxt)
        elif e["event"] == "switch-to-ll":
            mode = "LL"
        elif e["event"] == "switch-to-vr":
            mode = "VR"
    # The run exercises the rule: some switch back to l-l comes less than min_dwell after leaving it
    # (in the paper run, F2 meets F1 again just after leaving the rear route).
    dwell = res.scenario.switching.min_dwell
    sw = switch_events(res, "F2")
    assert any(
        a["event"] == "switch-to-vr" and b["event"] == "switch-to-ll" and b["t"] - a["t"] < dwell
        for a, b in itertools.pairwise(sw)
    )


# -- conformance: every supervisor on every built-in scenario ----------------


@pytest.mark.parametrize("name", fm.supervisor_names())
def test_supervisor_conformance(paper_runs, name):
    res = paper_runs[name]
    S, N = res.mode.shape
    assert res.q.shape == (S, N, 3) and res.u.shape == (S, N, 2) and res.t.shape == (S,)
    assert np.isfinite(res.q).all() and np.isfinite(res.u).all()
    # The reference is never steered by a supervisor: it follows the closed form.
    q_ref = step(res.q[0, 0], np.array([2.5, 0.0]), res.t)
    np.testing.assert_allclose(res.q[:, 0], q_ref, atol=1e-8)
    assert (res.mode[:, 0] == REF).all()
    # The supervisor's own mode table: REF and VR first, unique names, every code in range.
    cls = supervisor_class(name)
    assert res.modes == cls.modes and res.modes[:2] == (MODE_REF, MODE_VR)
    assert len({m.name for m in res.modes}) == len(res.modes)
    assert res.mode.min() >= 0 and res.mode.max() < len(res.modes)
    # l-l modes: the paper's cases, the baseline's, and proposed's obstacle case (marked "ob" in figures)
    assert all(m.ll == (m.case > 0 or m.name == "LL-baseline" or m.short == "ob") for m in res.modes)
    # Its state is its own frozen type, with ``mode`` and nothing but batched arrays.
    sup = fm.get_supervisor(name)
    plant = res.scenario.to_plant().repeat(3)
    state = sup.init(plant)
    assert isinstance(state, ModeState) and dataclasses.is_dataclass(state)
    for f in dataclasses.fields(state):
        assert getattr(state, f.name).shape[:2] == (3, N), f.name
    u, new = sup.step(0.0, Geometry.of(plant.q0, plant.initial_velocity(), plant), state, plant)
    assert u.shape == (3, N, 2) and type(new) is type(state)
    np.testing.assert_array_equal(u[:, 0], plant.u_ref)
    # Every event row is well formed and every mode change is logged.
    kinds = {"collision", "switch-to-ll", "switch-to-vr"}
    for e in res.events:
        assert e["event"] in kinds and e["robot"] in res.names
        if e["event"] == "switch-to-ll":
            assert e["leader1"] and e["leader2"] and e["l13d"] > 0 and e["l23d"] > 0
    changes = int((np.diff(res.mode, axis=0) != 0).sum())
    assert changes == len(switch_events(res)) == res.summary["switches"]
    # No robot leaves l-l (to VR tracking or another case) within min_dwell of entering it.
    dwell = res.scenario.switching.min_dwell
    for robot in res.names:
        ev = switch_events(res, robot)
        assert all(b["t"] - a["t"] >= dwell - 1e-9 for a, b in itertools.pairwise(ev) if a["event"] == "switch-to-ll")


def test_result_frame_and_errors(paper_runs):
    res = paper_runs["proposed"]
    df = res.to_frame()
    assert list(df.columns) == ["t", "robot", "x", "y", "theta", "v", "omega", "mode"]
    assert len(df) == res.q.shape[0] * 3
    assert set(df["mode"]) <= {m.name for m in res.modes} <= set(known_modes())
    err = res.formation_error()
    place = vrr_point(res.q[-1, 0], res.offset[2])
    assert err[-1, 2] == pytest.approx(np.hypot(*(res.q[-1, 2, :2] - place)))
    assert res.summary["formation_error_final"]["F2"] == pytest.approx(err[-1, 2], abs=1e-9)


def test_time_to_formation_is_consistent(paper_runs):
    res = paper_runs["proposed"]
    err = res.formation_error()[:, 2]
    ttf = res.summary["time_to_formation"]["F2"]
    after = res.t >= ttf
    assert (err[after] < 0.5).all()
    assert err[res.t < ttf].max() >= 0.5


# -- determinism and batching ------------------------------------------------


def test_same_inputs_same_run(paper):
    a = fm.simulate(paper, "proposed", duration=8.0)
    b = fm.simulate(paper, "proposed", duration=8.0)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.u, b.u)
    assert a.events == b.events and a.summary == b.summary


@pytest.mark.parametrize("name", fm.supervisor_names())
def test_batched_equals_one_by_one(paper, name):
    base = dataclasses.replace(paper, sim=fm.SimParams(duration=10.0, dt=0.01))
    # the paper's own start and five random ones, with gains varied per scenario too
    plant = fm.Plant.stack([base.to_plant(), random_starts(base, 5, np.random.default_rng(7))])
    plant = dataclasses.replace(plant, k_vr=plant.k_vr * np.linspace(1, 3, plant.B)[:, None])
    batch = simulate_batch(plant, name, record=True)
    for b in range(plant.B):
        one = simulate_batch(plant.take(b), name, record=True)
        np.testing.assert_allclose(batch.q[:, b], one.q[:, 0], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(batch.mode[:, b], one.mode[:, 0])
        assert batch.events.rows(b, plant.names, batch.modes) == one.events.rows(0, plant.names, one.modes)


# -- robustness of the proposed supervisor ------------------------------------


def test_proposed_random_starts_finite_and_no_stall(paper):
    """Random three-robot starts: states stay finite and no follower stalls in l-l."""
    base = dataclasses.replace(
        paper, gains=fm.Gains(), sim=fm.SimParams(duration=40.0, dt=0.02)
    )
    plant = random_starts(base, 64, np.random.default_rng(2026))
    br = simulate_batch(plant, "proposed", record=True)
    assert np.isfinite(br.q).all() and np.isfinite(br.u).all()
    in_ll = br.mode[:, :, 1:] >= CASE1
    # Never stuck under l-l control: every follower is under VR tracking at the end ...
    assert not in_ll[-1].any()
    # ... and the great majority reach their places.
    reached = (br.tally.final_error[:, 1:] < 0.5).all(axis=1)
    assert reached.mean() > 0.9


# -- the start certificate goes through the supervisor protocol ---------------------------------------


def test_the_start_certificate_is_the_supervisors_own_through_its_hook():
    """A supervisor's ``start_certificate(plant, state)`` gives the reported words; ``None`` leaves the default."""
    from formation.safety import start_status

    plant = fm.load_scenario("paper").with_options(duration=0.05).to_plant()

    class Says(fm.get_supervisor("vr-only").__class__):
        words: object = None

        def start_certificate(self, plant, state):
            assert isinstance(state, ModeState)  # the numpy loop passes the initial state
            return self.words

    sup = Says()
    assert list(simulate_batch(plant, sup).start) == list(start_status(plant)) == ["certified"]
    sup.words = np.array(["lowered"])
    assert list(simulate_batch(plant, sup).start) == ["lowered"]


def test_a_filter_around_the_backup_filter_reports_the_backup_filters_certificate():
    """``<name>+backup+filter``: the safety filter has no certificate of its own; the words are the backup filter's."""
    from formation.safety import BackupParams, start_status
    from formation.supervisor.base import build_supervisor

    plant = fm.load_scenario("paper-limits").with_options(duration=0.05).to_plant()
    wide = BackupParams(margin=20.0)  # s = 2D + 20 m: the paper's start is closer than that
    words = start_status(plant, wide)
    assert list(words) != list(start_status(plant))  # the parameters matter here
    for name in ("vr-only+backup", "vr-only+backup+filter"):
        sup = build_supervisor(name, {"backup": wide})
        assert list(simulate_batch(plant, sup).start) == list(words), name
