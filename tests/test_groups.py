"""``groups``: the paper's three-robot groups (Section 6). The followers in priority order make groups led by their
first robot; the units (the reference and the group leaders, with a boundary enlarged to cover their groups) run
the four-case scheme between them, and every group runs it inside, its leader as the reference."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from _main import run_main
from formation.contract import CASE1
from formation.kinematics import vrr_point
from formation.supervisor.base import build_supervisor
from formation.supervisor.geometry import Geometry
from formation.supervisor.groups import Groups, GroupsParams, group_members, group_warnings, unit_radius
from formation.supervisor.switching import LLState


@pytest.fixture(scope="module")
def platoon() -> fm.Scenario:
    return fm.load_scenario("platoon").with_options(duration=40.0, dt=0.05)


@given(n=st.integers(1, 40), size=st.integers(1, 7), reference=st.sampled_from(["leads", "apart"]))
@settings(max_examples=200, deadline=None)
def test_every_robot_is_in_exactly_one_group_in_priority_order(n: int, size: int, reference: str) -> None:
    groups = group_members(n, size, reference)
    flat = [i for group in groups for i in group]
    assert flat == list(range(n))  # each robot once, the followers in priority order
    assert all(1 <= len(group) <= size for group in groups)
    assert all(len(group) == size for group in groups[1 if reference == "apart" else 0:-1])
    if reference == "apart":
        assert groups[0] == [0]
    else:
        assert groups[0] == list(range(min(size, n)))


def _same(a: fm.Run, b: fm.Run) -> bool:
    return bool(np.array_equal(a.q, b.q) and np.array_equal(a.u, b.u) and np.array_equal(a.mode, b.mode))


@pytest.mark.parametrize("name", ["paper", "case3", "wedge5"])
@pytest.mark.parametrize("wrapped", ["", "+filter"])
def test_one_group_or_groups_of_one_are_proposed_bit_for_bit(name: str, wrapped: str) -> None:
    """The whole platoon one group led by the reference, or every follower a unit of its own, is ``proposed``."""
    sc = fm.load_scenario(name).with_options(duration=25.0)
    want = fm.simulate(sc, "proposed" + wrapped, backend="numpy")
    assert want.summary["switches"] > 0  # the scheme acts: something to be equal about
    for params in (GroupsParams(size=sc_n(sc)), GroupsParams(size=1), GroupsParams(size=1, reference="apart")):
        got = fm.simulate(sc, build_supervisor("groups" + wrapped, {"groups": params}), backend="numpy")
        assert _same(got, want), params


def sc_n(sc: fm.Scenario) -> int:
    return 1 + len(sc.followers)


class Recorder:
    """``groups``, keeping the platoon's geometry and the new state of every step."""

    def __init__(self, params: GroupsParams) -> None:
        self.inner = Groups(params)
        self.steps: list[tuple[Geometry, LLState, np.ndarray]] = []

    def init(self, plant: fm.Plant) -> LLState:
        return self.inner.init(plant)

    def step(self, t: float, g: Geometry, state: LLState, plant: fm.Plant) -> tuple[np.ndarray, LLState]:
        u, new = self.inner.step(t, g, state, plant)
        self.steps.append((g, new, unit_radius(plant, self.inner.groups(plant.N))))
        return u, new

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


#: Eight followers in three wedges, the reference leading the first (F1, F2), F3 and F6 the others: the paper's
#: three-robot groups under ``reference = "leads"``.
LEADS = {"F1": (7.0, 7.0), "F2": (-7.0, 7.0), "F3": (25.0, 30.0), "F4": (32.0, 37.0), "F5": (18.0, 37.0),
         "F6": (-25.0, 30.0), "F7": (-18.0, 37.0), "F8": (-32.0, 37.0)}


def leads_platoon(sc: fm.Scenario) -> fm.Scenario:
    """``sc`` (the platoon) with its first eight followers at :data:`LEADS`, under ``groups`` led by the reference."""
    followers = tuple(dataclasses.replace(f, offset=LEADS[f.name]) for f in sc.followers if f.name in LEADS)
    return dataclasses.replace(sc, followers=followers, supervisor="groups",
                               supervisor_params=(("groups", GroupsParams(size=3)),))


@pytest.mark.parametrize(("layout", "see"), [("apart", "above"), ("apart", "group"), ("leads", "above")])
def test_leaders_yield_to_units_and_members_to_robots_they_see_at_every_step(platoon: fm.Scenario, layout: str,
                                                                             see: str) -> None:
    """Every robot code a leader's state holds is a unit (the reference or a group leader), every code a
    member's a robot of its group (or, with ``members_see = "above"``, above its group); a leader starts a case
    about another unit within the units' threshold ``2(D_unit + d)``, and some do beyond a single robot's
    ``2(D + d)``: the enlarged boundary acts."""
    sc = platoon if layout == "apart" else leads_platoon(platoon)
    rec = Recorder(GroupsParams(size=3, reference=layout, members_see=see))
    run = fm.simulate(sc, rec, backend="numpy")
    groups = rec.inner.groups(len(run.names))
    assert len([g for g in groups if len(g) == 3]) == 3
    units = {group[0] for group in groups}
    home = {i: set(group) | (set(range(group[0])) if see == "above" else set()) for group in groups for i in group}
    D, d = sc.robot.D, sc.robot.d
    beyond = above = 0
    prev = LLState.initial(sc.to_plant())
    for g, st_, radius in rec.steps:
        for i in range(1, len(run.names)):
            allowed = units if i in units else home[i]
            for code in (st_.leader1[0, i], st_.leader2[0, i], st_.other[0, i]):
                assert code < 0 or int(code) in allowed, (i, code)
            above += i not in units and st_.other[0, i] >= 0 and int(st_.other[0, i]) not in groups_of(groups, i)
            started = st_.mode[0, i] >= CASE1 and st_.mode[0, i] != prev.mode[0, i]
            if started and i in units and st_.other[0, i] >= 0:
                rho = g.rho[0, i, st_.other[0, i]]
                assert rho <= 2.0 * (radius[0] + d) + 1e-9
                beyond += rho > 2.0 * (D + d)
        prev = st_
    assert beyond > 0
    assert (above > 0) == (see == "above")  # members yield to robots of other groups only when they see them
    assert np.all(radius == D + np.hypot(7.0, 7.0))  # the wedges: members 7 m back, 7 m aside


def groups_of(groups: list[list[int]], i: int) -> set[int]:
    return next(set(g) for g in groups if i in g)


def test_a_batch_of_platoons_with_different_boundaries_is_each_run_alone(platoon: fm.Scenario) -> None:
    """Scenarios whose groups are of different sizes (so ``D_unit`` differs) in one batch give each one's run."""
    from formation.sim import simulate_batch

    sc = platoon.with_options(duration=12.0, supervisor="groups")
    wide = dataclasses.replace(sc, followers=tuple(
        dataclasses.replace(f, offset=(1.3 * f.offset[0], 1.3 * f.offset[1])) for f in sc.followers))
    plants = [s.to_plant() for s in (sc, wide)]
    params = GroupsParams(size=3, reference="apart")
    radii = [float(unit_radius(p, Groups(params).groups(p.N))[0]) for p in plants]
    assert radii[0] != radii[1]
    both = simulate_batch(fm.Plant.stack(plants), Groups(params), record=True)
    for b, p in enumerate(plants):
        one = simulate_batch(p, Groups(params), record=True)
        assert np.array_equal(both.q[:, b], one.q[:, 0]) and np.array_equal(both.mode[:, b], one.mode[:, 0])


@pytest.mark.parametrize(("layout", "params"), [
    ("apart", GroupsParams(size=3, reference="apart")),
    ("apart", GroupsParams(size=3, reference="apart", members_see="group")),
    ("leads", GroupsParams(size=3)),
    ("apart", GroupsParams(size=1)),
])
@given(theta=st.floats(-np.pi, np.pi), v=st.floats(0.5, 3.0), omega=st.floats(-0.2, 0.2))
@settings(max_examples=25, deadline=None)
def test_at_their_places_the_groups_track_as_the_platoon(layout: str, params: GroupsParams, theta: float, v: float,
                                                         omega: float) -> None:
    """With every robot at its place (the reference's heading), a member's place relative to its leader is its
    place in the platoon: the commands are ``proposed``'s to rounding, and nobody switches. On the platoon's three
    wedges, apart from the reference or led by it (and groups of one: ``proposed`` itself)."""
    sc = fm.load_scenario("platoon")
    plant = (sc if layout == "apart" else leads_platoon(sc)).to_plant()
    assert Groups.refuses(plant, params) is None and not group_warnings(params, plant)
    q_ref = np.array([[0.0, 0.0, theta]])
    q = np.repeat(q_ref[:, None], plant.N, axis=1)
    q[:, 1:, :2] = vrr_point(q_ref[:, None], plant.offset[:, 1:])
    plant = dataclasses.replace(plant, q0=q, u_ref=np.array([[v, omega]]))
    u_prev = np.zeros((1, plant.N, 2))
    u_prev[:] = plant.u_ref[:, None]
    g = Geometry.of(q, u_prev, plant)
    want, _ = build_supervisor("proposed", {}).step(0.0, g, LLState.initial(plant), plant)
    sup = Groups(params)
    got, state = sup.step(0.0, g, sup.init(plant), plant)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert (state.mode[:, 1:] == LLState.initial(plant).mode[:, 1:]).all()


def test_batched_equals_one_by_one_and_a_trial_replays(platoon: fm.Scenario, tmp_path) -> None:
    from formation.sweep import SweepSpec, replay_trial, run_sweep

    sc = platoon.with_options(duration=15.0)
    rows = {c: run_sweep(SweepSpec(base=sc, trials=3, seed=4, supervisors=("groups",), chunk=c), tmp_path / f"c{c}")
            for c in (1, 3)}
    assert rows[1].drop(columns=["chunk"], errors="ignore").equals(rows[3].drop(columns=["chunk"], errors="ignore"))
    run = replay_trial(tmp_path / "c3", 2, "groups")
    assert run.summary["min_distance_overall"] == pytest.approx(rows[3]["min_distance"].iloc[2], abs=5e-10)  # 9 digits


def test_the_platoon_file_sets_its_groups() -> None:
    sup = fm.load_scenario("platoon").make_supervisor()
    assert isinstance(sup.inner, Groups) and sup.inner.params == GroupsParams(size=3, reference="apart")
    assert sup.inner.groups(10) == [[0], [1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert fm.load_scenario("platoon").warnings() == []


def test_units_placed_within_their_threshold_are_warned_of() -> None:
    sc = fm.load_scenario("platoon")
    moved = {"F7": (0.0, 30.0), "F8": (7.0, 37.0), "F9": (-7.0, 37.0)}
    followers = tuple(dataclasses.replace(f, offset=moved.get(f.name, f.offset)) for f in sc.followers)
    plant = dataclasses.replace(sc, followers=followers).to_plant()
    out = group_warnings(GroupsParams(size=3, reference="apart"), plant)
    assert out == ["the places of the group leaders F1 and F7 are 25.5 m apart, within the units' threshold "
                   "2(D_unit + d) = 27.8 m: they yield to each other there; space the groups or make them smaller",
                   "the places of the group leaders F4 and F7 are 25.5 m apart, within the units' threshold "
                   "2(D_unit + d) = 27.8 m: they yield to each other there; space the groups or make them smaller"]


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["run", "wedge5", "--supervisor", "groups"],
         "supervisor.groups.size: supervisor 'groups': the place of F4 is not behind its group leader F3's"),
        (["run", "corridor", "--supervisor", "groups"],
         "change: supervisor 'groups': expected no formation changes under groups"),
        (["run", "platoon", "--backend", "numba"], "backend 'numba' does not run supervisor 'groups+filter'"),
    ],
)
def test_what_groups_cannot_run_is_one_line_and_exit_2(args: list[str], says: str, tmp_path, capsys) -> None:
    if "numba" in args:
        pytest.importorskip("numba")
    code, _, err = run_main([*args, "--out", str(tmp_path / "run")], capsys)
    assert code == 2 and says in err and "\n" not in err.strip(), err
    assert not (tmp_path / "run").exists()


def test_the_readme_figures_of_platoon() -> None:
    """The README's line for ``formation run platoon``: under ``groups+filter`` no contact in continuous time,
    the closest pair 7.00 m apart, every follower in place by 54.54 s."""
    grouped = fm.simulate(fm.load_scenario("platoon")).summary
    assert grouped["supervisor"] == "groups+filter"
    assert not grouped["contact"] and grouped["min_distance_continuous"] and grouped["reached"]
    assert round(grouped["min_distance_overall"], 2) == 7.00
    assert max(grouped["time_to_formation"].values()) == 54.54


def test_a_sweep_refuses_drawn_offsets_groups_cannot_run() -> None:
    """Drawn places are checked against every supervisor of the sweep, and only those, before anything runs."""
    from formation.sweep import Draw, SweepSpec

    sc = fm.load_scenario("platoon")  # its own supervisor: groups+filter
    level = [list(f.offset) for f in sc.followers]
    level[4][1] = 20.0  # F5 ahead of its leader F4 (l = 25)
    with pytest.raises(ValueError, match=r"^draw\.offsets\[1\]: supervisor 'groups': the place of F5 is not behind"):
        SweepSpec(base=sc, trials=2, seed=1, supervisors=("proposed", "groups"),
                  draw=Draw(offsets=([list(f.offset) for f in sc.followers], level)))
    spec = SweepSpec(base=sc, trials=2, seed=1, supervisors=("proposed",), draw=Draw(offsets=(level,)))
    assert spec.supervisors == ("proposed",)


def test_the_trajectory_figure_draws_every_units_boundary_and_its_members(platoon: fm.Scenario) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    from formation.plot import trajectories

    for sup, units, members in (("groups", 4, 6), ("proposed", 0, 0)):
        run = fm.simulate(platoon.with_options(duration=2.0), sup)
        fig, ax = trajectories(run)
        radius = platoon.robot.D + np.hypot(7.0, 7.0)
        rings = [p for p in ax.patches if isinstance(p, Circle) and np.isclose(p.radius, radius)]
        assert len(rings) == units
        centres = sorted(tuple(np.round(p.center, 9)) for p in rings)
        assert centres == sorted(tuple(np.round(run.pose[-1, i, :2], 9)) for i in (0, 1, 4, 7)[:units])
        links = [c for c in ax.collections if isinstance(c, LineCollection) and len(c.get_segments()) == members]
        assert bool(links) == bool(members)
        plt.close(fig)


def test_the_docs_figures_of_the_platoon_sweep_are_its_table() -> None:
    """The prose of docs/supervisors.md and docs/evaluation.md quotes the sweep's table (docs/data): contact,
    reach, median time to formation and interventions, as percentages and rounded seconds."""
    import json

    root = Path(__file__).resolve().parents[1]
    t = json.loads((root / "docs/data/sweep-platoon.json").read_text())["results"]["tables"][0]
    row = {r[0]: dict(zip(t["header"], r, strict=True)) for r in t["rows"]}

    def pct(sup: str, col: str) -> str:
        return f"{100 * float(row[sup][col].split()[0]):.1f}%"

    sup_doc = (root / "docs/supervisors.md").read_text()
    eva = (root / "docs/evaluation.md").read_text()
    for doc in (sup_doc, eva):
        assert pct("groups", "contact [95% CI]") in doc and pct("proposed", "contact [95% CI]") in doc
        assert pct("groups+filter", "reached") in doc and pct("proposed", "reached") in doc
        assert pct("proposed+filter", "reached") in doc
        assert f"median {round(float(row['groups']['median time to formation [s]']))} s" in doc
    assert f"median {round(float(row['proposed']['median time to formation [s]']))} s" in eva
    assert f"{round(float(row['proposed+filter']['mean interventions'])):,} steps" in eva
    assert f"(`groups+filter`: {round(float(row['groups+filter']['mean interventions']))})" in eva
    assert row["groups+filter"]["contact [95% CI]"].startswith("0.000") and row["groups"]["reached"] == "1.000"


def test_check_shows_the_groups_and_their_boundary(capsys) -> None:
    line = ("groups (size=3, reference=apart, members_see=above): R | F1 F2 F3 | F4 F5 F6 | F7 F8 F9; units of "
            "radius D_unit = 12.9 m collide at rho <= 27.8 m")
    scenario_file = Path(fm.__file__).parent / "scenarios" / "platoon.toml"
    for target in ("platoon", str(scenario_file)):  # the sweep spec (the name's), the scenario file
        code, out, _ = run_main(["check", target], capsys)
        assert code == 0 and line in out
    code, out, _ = run_main(["check", "paper"], capsys)
    assert code == 0 and "groups (" not in out


def test_check_of_a_name_both_a_scenario_and_a_sweep_says_so(capsys) -> None:
    """``formation check platoon`` checks the sweep spec; it says which, and how to check the scenario."""
    code, out, _ = run_main(["check", "platoon"], capsys)
    note = out.splitlines()[-1]
    assert code == 0 and note.startswith("  note: 'platoon' is also a built-in scenario (formation run platoon)")
    path = note.split("formation check ")[1].removesuffix(" checks the scenario")
    code, out, _ = run_main(["check", path], capsys)
    assert code == 0 and out.startswith(f"{path}: ok — scenario 'platoon'")
    code, out, _ = run_main(["check", "paper-10k"], capsys)  # a sweep spec only
    assert code == 0 and "note:" not in out


def test_the_ten_robots_of_a_platoon_have_ten_colours() -> None:
    from formation.plot_style import robot_colors

    assert len(set(robot_colors(10))) == 10 and len(set(robot_colors(11))) == 11
    assert robot_colors(3) == ["#222222", "#1f77b4", "#d62728"]  # the paper's figures keep theirs
