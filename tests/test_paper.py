"""Checks against the paper, not against the code's own output.

Every expected value here is derived in the test from the paper
(/work/shared/paper/formation-collision-avoidance.txt, "the paper"): its
Section 5 parameters, its eq. 10-13 written out below, and its Section 5
narrative with tolerances stated from how the paper gives its figures. The
package's values are then compared with them. Where the package departs from
the paper on purpose (case 1's target length, ``circle_margin``) or where our
run does not match the narrative (docs/reproduction.md, "Differences,
honestly"), the test says so and checks the departure, rather than copying
the package's numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

import formation as fm
from formation.params import SwitchParams
from formation.supervisor.geometry import Geometry
from formation.supervisor.proposed import CASE1, CASE2, CASE3, CASE4, Proposed, rear_point

# -- Section 5's parameters, as the paper lists them ---------------------------------------------

D, d, delta = 3.0, 1.0, 0.1  # "Common: D = 3, d = 1, delta = 0.1"
Q_R0, U_R = (100.0, 0.0, 0.0), (2.5, 0.0)  # reference
Q_10, RL_1 = (90.0, -10.0, 0.0), (10.0, 10.0)  # follower 1, (r, l)
Q_20, RL_2 = (90.0, -30.0, 0.0), (-10.0, 1.0)  # follower 2, (r, l); lowest priority

#: eq. 8-9: robots i and j are in collision when rho_ij <= 2(D + d).
SAFE = 2 * (D + d)
#: Figure 3: a robot is covered by a disc of radius D around its control point: bodies touch below 2D.
CONTACT = 2 * D
#: The safety length of every case, l13^d of eq. 10-13: 2(D + d) + D + delta.
LC = 2 * (D + d) + D + delta


def eq10_l23(r: float, l: float) -> float:
    """eq. 10 (case 1): l23^d = |sqrt(r^2 + l^2) - 2(D + d) - D| + delta."""
    return abs(math.hypot(r, l) - 2 * (D + d) - D) + delta


def eq11_l23(rho_rr1: float) -> float:
    """eq. 11 (case 2): l23^d = |rho_rr1 - 2(D + d) - D| + delta, rho_rr1 = |VRR - follower 1|."""
    return abs(rho_rr1 - 2 * (D + d) - D) + delta


EQ12_L23 = delta  # eq. 12 (case 3)
EQ13_L23 = 2 * (D + d) + D + delta  # eq. 13 (case 4)


def place(q_r, rl):
    """Where a follower with clearances (r, l) belongs (Section 3, the VRR: -r, -l from the reference)."""
    x, y, th = q_r
    r, l = rl
    return np.array([x - l * math.cos(th) + r * math.sin(th), y - l * math.sin(th) - r * math.cos(th)])


def side(a, b, p) -> float:
    """Signed area cross(b - a, p - a): which side of line a -> b the point p is on."""
    return float((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]))


def test_the_paper_scenario_is_section_5():
    sc = fm.load_scenario("paper")
    assert (sc.robot.D, sc.robot.d, sc.robot.delta) == (D, d, delta)
    assert sc.reference.pose == Q_R0 and sc.reference.velocity == U_R
    assert [f.name for f in sc.followers] == ["F1", "F2"]  # priority order: R > F1 > F2
    assert [f.pose for f in sc.followers] == [Q_10, Q_20]
    assert [f.offset for f in sc.followers] == [RL_1, RL_2]


# -- eq. 10-13: the l-l target lengths ---------------------------------------------------------------


def test_target_lengths_of_the_paper_scenario():
    """The values of eq. 10-13 for Section 5's D, d, delta and offsets (the figures the issue quotes)."""
    assert LC == pytest.approx(11.1, abs=1e-12)
    # Case 1 for F2: sqrt(101) = 10.05 < 2(D + d) + D = 11.
    assert eq10_l23(*RL_2) == pytest.approx(1.05, abs=5e-3)
    # Case 2 with F1 at its place: rho_rr1 = |place(F2) - place(F1)| = |(r1 - r2, l1 - l2)| = sqrt(20^2 + 9^2).
    rho_rr1 = float(np.hypot(*(place(Q_R0, RL_2) - place(Q_R0, RL_1))))
    assert rho_rr1 == pytest.approx(math.hypot(RL_1[0] - RL_2[0], RL_1[1] - RL_2[1]), abs=1e-12)
    assert eq11_l23(rho_rr1) == pytest.approx(11.03, abs=5e-3)
    assert EQ12_L23 == 0.1 and EQ13_L23 == pytest.approx(11.1, abs=1e-12)
    # eq. 10's circles (radius LC around R, l23 around the VRR, sqrt(r^2 + l^2) apart) are internally tangent:
    # the only point at both lengths lies on line R-VRR, where l-l control is singular (Section 2.3). This is
    # why the package moves l23 off tangency by circle_margin (docs/supervisors.md): 1.05 -> 1.15.
    s = math.hypot(*RL_2)
    assert abs(s - LC) == pytest.approx(eq10_l23(*RL_2), abs=1e-12)
    assert eq10_l23(*RL_2) + SwitchParams().circle_margin == pytest.approx(1.15, abs=5e-3)


def _decide(q2: tuple[float, float, float]):
    """The proposed supervisor's first decision with F2 at ``q2``, R and F1 at Section 5's start."""
    sc = fm.load_scenario("paper")
    plant = sc.to_plant()
    q0 = plant.q0.copy()
    q0[0, 2] = q2
    plant = dataclasses.replace(plant, q0=q0)
    g = Geometry.of(plant.q0, plant.initial_velocity(), plant)
    sup = Proposed()
    _, new = sup.step(0.0, g, sup.init(plant), plant)
    return g, new


# F2 placed for each case, with R at (100, 0) and F1 at (90, -10) (its place; rho_r1 = 14.1 <= 4(D + d)):
CASE_STARTS = {
    # within 2(D + d) of R only
    CASE1: (100.0, 7.0, 0.0),
    # within 2(D + d) of F1 only, on its target's side of line F1-R
    CASE2: (86.0, -4.0, 0.0),
    # within 2(D + d) of F1 only, on the far side of line F1-R from its target: the rear route
    CASE3: (93.0, -17.0, 0.0),
    # within 2(D + d) of both
    CASE4: (95.0, -5.0, 0.0),
}


@pytest.mark.parametrize("case", sorted(CASE_STARTS), ids=lambda c: f"case{c - CASE1 + 1}")
def test_each_case_targets_the_papers_lengths(case):
    """What the proposed supervisor sets for cases 1-4 against eq. 10-13 evaluated here."""
    q2 = CASE_STARTS[case]
    p_r, p_1, p_2 = np.array(Q_R0[:2]), np.array(Q_10[:2]), np.array(q2[:2])
    tg_2 = place(Q_R0, RL_2)
    # The start is the case it is meant to be (Section 3's conditions, evaluated here).
    near_r, near_1 = np.hypot(*(p_2 - p_r)) <= SAFE, np.hypot(*(p_2 - p_1)) <= SAFE
    assert (near_r, near_1) == {CASE1: (True, False), CASE4: (True, True)}.get(case, (False, True))
    if case in (CASE2, CASE3):
        assert np.hypot(*(p_1 - p_r)) <= 2 * SAFE  # rho_r1 <= 4(D + d)
        far = side(p_1, p_r, tg_2) * side(p_1, p_r, p_2) < 0
        assert far == (case == CASE3)
    g, st = _decide(q2)
    assert int(st.mode[0, 2]) == case
    assert st.l1d[0, 2] == pytest.approx(LC, abs=1e-12)  # eq. 10-13: l13^d
    paper = {
        CASE1: eq10_l23(*RL_2),
        CASE2: eq11_l23(float(np.hypot(*(g.vrr[0, 2] - p_1)))),
        CASE3: EQ12_L23,
        CASE4: EQ13_L23,
    }[case]
    if case == CASE1:  # eq. 10's circles are tangent here: moved off by circle_margin (see above)
        assert st.l2d[0, 2] == pytest.approx(paper + SwitchParams().circle_margin, abs=1e-12)
    else:
        assert st.l2d[0, 2] == pytest.approx(paper, abs=1e-12)


def test_case3_rear_point_is_perpendicular():
    """Figure 9: the line P_x - follower 1 is perpendicular to the line follower 1 - follower 2, P_x at LC."""
    p_1, p_2 = np.array([90.0, -10.0]), np.array([93.0, -17.0])
    for s in (1.0, -1.0):
        px = rear_point(p_2[None], p_1[None], np.array([LC]), np.array([s]))[0]
        assert np.dot(px - p_1, p_2 - p_1) == pytest.approx(0.0, abs=1e-9)
        assert np.hypot(*(px - p_1)) == pytest.approx(LC, abs=1e-12)


# -- Section 5's narrative ------------------------------------------------------------------------


@functools.cache
def paper_run(supervisor: str) -> fm.Run:
    return fm.simulate(fm.load_scenario("paper"), supervisor)


def _f2_switches(res: fm.Run) -> list[dict]:
    return [e for e in res.events if e["robot"] == "F2" and e["event"] == "switch-to-ll"]


def _at(res: fm.Run, t: float) -> int:
    k = int(np.argmin(np.abs(res.t - t)))
    assert abs(res.t[k] - t) < 1e-9, "events fall on saved steps (save_every = 1)"
    return k


#: The incidents Section 5 narrates, in order: (case, the robot F2 meets, the place, the time).
#: "near x = 100 and y = -20 and at around the 2.5th second" (rear route, Figure 9: case 3);
#: "near x = 100 and y = -20 and at the 6th second" (Figure 8: case 2);
#: "near x = 130 and y = 0 and at the 14th second" (Figure 7: case 1).
NARRATIVE = [(3, "F1", (100.0, -20.0), 2.5), (2, "F1", (100.0, -20.0), 6.0), (1, "R", (130.0, 0.0), 14.0)]
#: The paper gives places as multiples of 10 m: read as rounded to the nearest 10 m, each coordinate is within 5 m.
PLACE_TOL = 5.0
#: It gives times as "the 6th second", "the 14th second", "around the 2.5th second": within a second.
TIME_TOL = 1.0


def test_proposed_follows_the_narrative_in_order():
    """F2 switches exactly three times, case 3, then case 2, then case 1, each at a detection (eq. 9)."""
    res = paper_run("proposed")
    sw = _f2_switches(res)
    assert [e["case"] for e in sw] == [c for c, *_ in NARRATIVE]
    for e, (_, other, _, _) in zip(sw, NARRATIVE, strict=True):
        # The switch is made at the step F2's collision with that robot is detected.
        hits = [c for c in res.events if c["event"] == "collision" and c["robot"] == "F2" and c["t"] == e["t"]]
        assert [c["other"] for c in hits] == [other]
        # Leader 1 is the robot to keep LC from; leader 2 the VRR (Figures 7, 8) or the point P_x (Figure 9).
        assert (e["leader1"], e["leader2"]) == (other, "Px-F2" if e["case"] == 3 else "VRR-F2")
        k = _at(res, e["t"])
        i = res.names.index(other)
        rho = np.hypot(*(res.q[:, 2, :2] - res.q[:, i, :2]).T)
        assert rho[k] <= SAFE < rho[k - 1]  # eq. 8-9: detected at the step the guard changes sign


def test_rear_route_is_taken_for_the_papers_reasons():
    """Case 3 starts with F1 and R too close (rho_r1 <= 4(D + d)) and F2's target across line F1-R;
    VR tracking resumes once F2 is clear of F1 and on its target's side ("went to the same side")."""
    res = paper_run("proposed")
    f2 = [e for e in res.events if e["robot"] == "F2" and e["event"] != "collision"]
    k3 = next(i for i, e in enumerate(f2) if e.get("case") == 3)
    start, back = f2[k3], f2[k3 + 1]
    assert back["event"] == "switch-to-vr"

    def geometry(t):
        k = _at(res, t)
        p_r, p_1, p_2 = res.q[k, 0, :2], res.q[k, 1, :2], res.q[k, 2, :2]
        return p_r, p_1, p_2, place(res.q[k, 0], RL_2)

    p_r, p_1, p_2, tg = geometry(start["t"])
    assert np.hypot(*(p_1 - p_r)) <= 2 * SAFE
    assert side(p_1, p_r, tg) * side(p_1, p_r, p_2) < 0
    p_r, p_1, p_2, tg = geometry(back["t"])
    assert np.hypot(*(p_2 - p_1)) > SAFE
    assert side(p_1, p_r, tg) * side(p_1, p_r, p_2) > 0


def test_switch_lengths_are_the_papers():
    """The l13^d, l23^d logged at each switch against eq. 10-12 evaluated on the run's own poses."""
    res = paper_run("proposed")
    for e in _f2_switches(res):
        k = _at(res, e["t"])
        assert e["l13d"] == pytest.approx(LC, abs=1e-12)
        if e["case"] == 1:
            assert e["l23d"] == pytest.approx(eq10_l23(*RL_2) + SwitchParams().circle_margin, abs=1e-12)
        elif e["case"] == 2:
            rho_rr1 = float(np.hypot(*(place(res.q[k, 0], RL_2) - res.q[k, 1, :2])))
            assert e["l23d"] == pytest.approx(eq11_l23(rho_rr1), abs=1e-9)
        else:
            assert e["l23d"] == pytest.approx(EQ12_L23, abs=1e-12)


def _event(k: int) -> dict:
    return _f2_switches(paper_run("proposed"))[k]


#: Where our run departs from the narrative (as docs/reproduction.md says): strict xfails, so that a change that
#: brings it within the paper's tolerance fails them (XPASS) and the mark is removed.
_LATE = "docs/reproduction.md, 'Differences, honestly': "


@pytest.mark.parametrize(
    "k",
    [
        pytest.param(0, id="case3"),
        pytest.param(1, id="case2", marks=pytest.mark.xfail(strict=True, reason=_LATE + "it is at (97.2, -12.0)")),
        pytest.param(2, id="case1"),
    ],
)
def test_incident_places(k):
    """Each incident within PLACE_TOL of the place the paper gives, in each coordinate."""
    e = _event(k)
    _, _, (x, y), _ = NARRATIVE[k]
    assert abs(e["x"] - x) <= PLACE_TOL and abs(e["y"] - y) <= PLACE_TOL, (e["x"], e["y"])


@pytest.mark.parametrize(
    "k",
    [
        pytest.param(0, id="case3", marks=pytest.mark.xfail(strict=True, reason=_LATE + "it is 2.1 s late")),
        pytest.param(1, id="case2"),
        pytest.param(2, id="case1", marks=pytest.mark.xfail(strict=True, reason=_LATE + "it is 1.5 s late")),
    ],
)
def test_incident_times(k):
    """Each incident within TIME_TOL of the time the paper gives."""
    e = _event(k)
    assert abs(e["t"] - NARRATIVE[k][3]) <= TIME_TOL, e["t"]


def test_proposed_is_collision_free_and_reaches_formation():
    """No contact between any two robots, F1 never changes its law, both followers end at their places."""
    res = paper_run("proposed")
    s = res.summary
    assert s["contact"] is False and min(s["min_distance"].values()) >= CONTACT
    # Section 2.4: robots of higher priority "do not have to change their control laws".
    assert not [e for e in res.events if e["robot"] == "F1" and e["event"] != "collision"]
    # "finally, follower 2 approached the desired position": under VR tracking at the end, near its place.
    assert (res.mode[-1, 1:] == 1).all()  # MODE_VR
    for i, rl in ((1, RL_1), (2, RL_2)):
        err = np.hypot(*(res.q[:, i, :2] - np.array([place(q, rl) for q in res.q[:, 0]])).T)
        assert err[-1] < 0.5 and err[-1] <= 0.05 * err.max()  # (F1 starts at its place: 0 throughout)


def test_vr_tracking_alone_runs_f2_into_f1():
    """Section 2.5 / the abstract: VR tracking alone lets F2 collide with F1 (bodies overlap)."""
    res = paper_run("vr-only")
    assert res.summary["switches"] == 0
    assert res.summary["min_distance"]["F1-F2"] < CONTACT


def test_baseline_meets_f1_again_and_again():
    """Section 2.5: with TG_2 outside the accessible area, the baseline's F2 meets F1 repeatedly, the
    proposed scheme (Section 6: "too many collisions among the follower robots" overcome) far less."""
    base, prop = paper_run("baseline"), paper_run("proposed")

    def meetings(res):
        return [e for e in res.events if e["event"] == "collision" and {e["robot"], e["other"]} == {"F1", "F2"}]

    first = meetings(base)[0]
    k = _at(base, first["t"])
    p_r, p_1, p_2 = base.q[k, 0, :2], base.q[k, 1, :2], base.q[k, 2, :2]
    assert side(p_1, p_r, place(base.q[k, 0], RL_2)) * side(p_1, p_r, p_2) < 0  # TG_2 across line F1-R
    assert len(meetings(prop)) == 2  # the two the paper narrates
    assert len(meetings(base)) > 3 * len(meetings(prop))
    assert base.summary["switches"] > prop.summary["switches"]  # "minimum number of control switchings"
