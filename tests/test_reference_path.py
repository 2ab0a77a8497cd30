"""A reference that changes its input on a schedule: a chain of exact arcs (formation.reference_path)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import formation as fm
from formation.io.run import write_run
from formation.reference_path import change_steps, input_at, pieces
from formation.scenario import parse_scenario
from formation.schema import ScenarioError
from formation.sim import BackendError

TURN = (np.pi / 2) / 8.0  # a quarter turn in 8 s


def doc(schedule: Any, **extra: Any) -> dict[str, Any]:
    return {"name": "s", "sim": {"duration": 40.0, "dt": 0.01},
            "reference": {"pose": [0.0, 0.0, 0.0], "velocity": [2.0, 0.0], "schedule": schedule},
            "follower": [{"name": "F1", "pose": [-10.0, -10.0, 0.0], "offset": [10.0, 10.0]}], **extra}


@pytest.mark.parametrize(("schedule", "message"), [
    ([[10.0, 2.0, 0.1], [5.0, 2.0, 0.0]], r"reference\.schedule: expected increasing times, got t = 5\.0 after "
                                          r"t = 10\.0 \(change 1 after change 0\)"),
    ([[0.0, 2.0, 0.0]], r"reference\.schedule\[0\]\[0\]: expected a value > 0, got 0"),
    ([[10.0, -1.0, 0.0]], r"reference\.schedule\[0\]: expected v > 0 \(paper assumption iii\), got -1"),
    ([[10.0, 2.0]], r"reference\.schedule\[0\]: expected a change \[t, v, omega\] \(a list of 3 numbers\), got a "
                    r"list of 2"),
    ("fast", r"reference\.schedule: expected a list of changes \[\[t, v, omega\], \.\.\.\], got a string"),
    ([[10.0, 2.0, float("nan")]], r"reference\.schedule\[0\]\[2\]: expected a finite number, got nan"),
])
def test_a_bad_schedule_is_refused_in_one_line(schedule: Any, message: str) -> None:
    with pytest.raises(ScenarioError, match=message) as err:
        parse_scenario(doc(schedule), "s.toml")
    assert "\n" not in str(err.value) and str(err.value).startswith("s.toml: ")


def test_a_change_applies_from_the_first_step_at_or_after_its_time() -> None:
    """On the step grid whatever the rounding of ``t / dt``; per scenario or one step for all."""
    assert list(change_steps([17.85, 10.0, 0.004, 0.01], 0.01)) == [1785, 1000, 1, 1]
    u0 = np.array([[1.0, 0.0], [2.0, 0.0]])
    sched = np.array([[0.5, 3.0, 0.1], [1.0, 4.0, -0.1]])
    assert input_at(u0, sched, 0.1, 4) is not u0 and (input_at(u0, sched, 0.1, 4) == u0).all()
    np.testing.assert_array_equal(input_at(u0, sched, 0.1, 5), [[3.0, 0.1], [3.0, 0.1]])
    np.testing.assert_array_equal(input_at(u0, sched, 0.1, np.array([9, 10])), [[3.0, 0.1], [4.0, -0.1]])
    assert input_at(u0, None, 0.1, 7) is u0


def test_the_reference_drives_the_chain_of_arcs_and_round_the_block_comes_back() -> None:
    """city-block: the simulated reference is the pieces' closed form at every saved step (to 1e-8 m), and
    four quarter turns of 8 s with 25 s between bring it back to its start, facing the same way."""
    sc = fm.load_scenario("city-block")
    run = fm.simulate(sc.with_options(duration=140.0), "vr-only")
    plant = sc.with_options(duration=140.0).to_plant()
    for k in range(0, len(run.t), 250):
        np.testing.assert_allclose(run.q[k, 0], plant.reference_pose(run.t[k])[0], atol=1e-8)
    k = int(np.argmin(np.abs(run.t - 132.0)))
    np.testing.assert_allclose(run.q[k, 0, :2], [0.0, 0.0], atol=1e-9)
    assert abs(np.angle(np.exp(1j * run.q[k, 0, 2]))) < 1e-9
    path = pieces(sc.reference.pose, sc.reference.velocity, plant.schedule, sc.sim.dt, plant.steps)
    assert len(path) == 9 and [p[0] for p in path[:3]] == [0.0, 25.0, 33.0]


def test_round_the_block_proposed_keeps_clear_and_ends_in_place() -> None:
    """The built-in city-block under proposed: no contact of either kind, every follower in place by 168 s."""
    s = fm.simulate(fm.load_scenario("city-block"), "proposed").summary
    assert not s["contact"] and not s["obstacle_contact"] and s["reached"]
    assert s["obstacle_clearance"]["F2"] > 8.0 and max(s["time_to_formation"].values()) < 168.0


def test_the_path_check_follows_the_schedule() -> None:
    """A rock where the turn ends (20 m left of (20, 0) after a 1 rad turn) is refused only when the reference
    turns; the message says it drives its schedule."""
    rock = {"obstacle": [{"kind": "circle", "name": "rock", "radius": 1.0,
                          "center": [20.0 + 20.0 * np.sin(1.0), 20.0 - 20.0 * np.cos(1.0)]}]}
    parse_scenario(doc([], **rock), "s.toml")  # straight along y = 0: 8.2 m clear of it
    with pytest.raises(ScenarioError, match=r"s\.toml: reference: the reference's path meets obstacle 'rock' at "
                                            r"t = 20 s \(its control point -1 m from it.* the reference drives "
                                            r"its schedule and avoids nothing"):
        parse_scenario(doc([[10.0, 2.0, 0.1], [20.0, 2.0, 0.0]], **rock), "s.toml")


def test_a_schedule_is_written_back_and_refused_where_it_is_not_run(tmp_path: Path) -> None:
    sc = parse_scenario(doc([[10.0, 2.0, 0.1], [20.0, 2.0, 0.0]]), "s.toml")
    write_run(fm.simulate(sc.with_options(duration=1.0), "vr-only"), tmp_path, figures=False)
    back = fm.load_scenario(tmp_path / "scenario.toml")
    assert back.reference.schedule == sc.reference.schedule
    with pytest.raises(BackendError, match=r"backend 'numba' does not run a reference schedule \(the numpy engine "
                                           r"runs it\)"):
        fm.simulate(sc, "proposed", backend="numba")
    assert sc.with_options(supervisor="proposed+backup").supervisor == "proposed+backup"  # numpy: stop backups
    with pytest.raises(BackendError, match=r"backend 'numba' does not run a reference schedule"):
        fm.simulate(sc, "proposed+backup", backend="numba")


def test_a_batch_of_references_on_one_schedule_each_from_its_own_pose() -> None:
    """Plant.stack of two starts: each row's closed-form pose is its own scenario's, batched equals one by one."""
    one = parse_scenario(doc([[10.0, 2.0, 0.1], [20.0, 2.0, 0.0]]), "s.toml")
    other = parse_scenario({**doc([[10.0, 2.0, 0.1], [20.0, 2.0, 0.0]]),
                            "reference": {"pose": [5.0, -3.0, 0.7], "velocity": [1.5, 0.0],
                                          "schedule": [[10.0, 2.0, 0.1], [20.0, 2.0, 0.0]]}}, "s.toml")
    from formation.plant import Plant

    both = Plant.stack([one.to_plant(), other.to_plant()])
    for t in (0.0, 5.0, 10.0, 15.5, 20.0, 33.3):
        got = both.reference_pose(t)
        np.testing.assert_array_equal(got[0], one.to_plant().reference_pose(t)[0])
        np.testing.assert_array_equal(got[1], other.to_plant().reference_pose(t)[0])
    np.testing.assert_array_equal(both.reference_input(np.array([999, 1000])), [[2.0, 0.0], [2.0, 0.1]])
