"""``min_distance`` and ``contact`` are over continuous time: along every step's arcs, not only at the steps.

The reference here is independent of :mod:`formation.arcs`: each step's
arcs are rebuilt from the run's saved poses and applied inputs
(``save_every = 1``) in closed form, ``p + (v / omega) (sin(theta + omega
tau) - sin theta, cos theta - cos(theta + omega tau))`` (a Taylor series
for tiny ``omega tau``), and sampled densely. The tool's continuous
minimum must be at most the smallest sample (plus the law's tolerance),
at least that minus what the sampling can miss (``(|v_i| + |v_j|)
spacing / 2``), and at most the minimum at the steps.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formation as fm
import formation.arc_tally as arc_tally
from _main import run_main
from formation.arc_tally import ArcTally
from formation.arcs import DIP
from formation.dynamics import Unicycle, UnicycleAccel, get_dynamics, moves_on_arcs
from formation.engine import available
from formation.io import read_run, write_run
from formation.plant import Plant
from formation.sampling import random_starts
from formation.scenario import parse_scenario, parse_toml
from formation.sim import BatchResult, simulate_batch
from formation.sweep.rows import simulate_rows

#: Samples per step of the brute force.
SAMPLES = 4001
#: The law's tolerance and the rounding of the closed form against formation.kinematics.step [m].
TOL = 1e-8
#: How far above the arcs' minimum the tally may be: a dip of less than DIP below a step's ends is not one [m].
ABOVE = DIP + TOL

#: F1 starts 20 m ahead of R, its place 20 m behind: VR tracking at gain 10 backs it through R within the first
#: step (-397.5 m/s), and the steps see 20 m at both ends.
THROUGH = """
name = "through"
[robot]
D = 3.0
d = 1.0
[sim]
duration = 0.5
dt = 0.1
[gains]
vr = 10.0
[reference]
name = "R"
pose = [0.0, 0.0, 0.0]
velocity = [2.5, 0.0]
[[follower]]
name = "F1"
pose = [20.0, 1.0, 0.0]
offset = [0.0, 20.0]
"""

#: The first counter-example of the issue: proposed+filter, dt = 0.1; the steps see 7.000 m for F1-F2.
CE1 = """
name = "ce1"
[robot]
D = 3.0
d = 1.0
delta = 0.1
[sim]
duration = 40.0
dt = 0.1
save_every = 1
[gains]
vr = 1.0
ll = 1.0
[reference]
name = "R"
pose = [100.0, 0.0, 0.0]
velocity = [2.5, 0.0]
[[follower]]
name = "F1"
pose = [111.332262, 37.118623, -2.682787]
offset = [10.0, 10.0]
[[follower]]
name = "F2"
pose = [99.613993, 34.959668, 0.105942]
offset = [-10.0, 1.0]
"""


def arc_points(q: np.ndarray, vel: np.ndarray, dt: float, n: int = SAMPLES) -> np.ndarray:
    """Positions (K, n, N, 2) of every robot at ``n`` even times along each of the ``K`` steps.

    ``q`` (K + 1, N, 3+) are the poses at the steps, ``vel`` (K, N, 2) the
    velocities held over them.
    """
    tau = np.linspace(0.0, dt, n)[None, :, None]
    x, y, th = (q[:-1, None, :, c] for c in range(3))
    v, w = vel[:, None, :, 0], vel[:, None, :, 1]
    wt = w * tau
    small = np.abs(w) * dt < 1e-3
    ws = np.where(small, 1.0, w)
    cx = x + v / ws * (np.sin(th + wt) - np.sin(th))
    cy = y + v / ws * (np.cos(th) - np.cos(th + wt))
    c, s = np.cos(th), np.sin(th)
    t2, t3, t4 = wt * tau / 2.0, wt * wt * tau / 6.0, wt * wt * wt * tau / 24.0  # omega^k tau^(k+1) / (k+1)!
    sx = x + v * (tau * c - t2 * s - t3 * c + t4 * s)
    sy = y + v * (tau * s + t2 * c - t3 * s - t4 * c)
    return np.stack([np.where(small, sx, cx), np.where(small, sy, cy)], axis=-1)


def brute_minima(q: np.ndarray, vel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Each pair's smallest sampled distance along the arcs (N, N) and what the sampling can miss (N, N)."""
    pts = arc_points(q, vel, dt)
    ends = np.abs(pts[:, -1] - q[1:, :, :2]).max()
    assert ends < 1e-9 * (1.0 + np.abs(q[..., :2]).max()), ends  # the rebuilt arcs end on the next saved pose
    N = q.shape[1]
    low, miss = np.full((N, N), np.inf), np.zeros((N, N))
    speed = np.abs(vel[..., 0])
    spacing = dt / (SAMPLES - 1)
    for i in range(N):
        for j in range(i + 1, N):
            d = np.hypot(pts[..., i, 0] - pts[..., j, 0], pts[..., i, 1] - pts[..., j, 1])
            low[i, j] = low[j, i] = d.min()
            miss[i, j] = miss[j, i] = ((speed[:, i] + speed[:, j]) * spacing / 2.0).max()
    return low, miss


def applied(br: BatchResult, b: int) -> np.ndarray:
    """The velocities (K, N, 2) scenario ``b`` held over its steps (saved at every step)."""
    assert br.q is not None and br.u is not None
    if isinstance(br.plant.dynamics, UnicycleAccel):
        return br.q[1:, b, :, 3:5]  # the ramped velocity is the next state's
    return br.u[:-1, b]


def check_against_brute_force(br: BatchResult) -> None:
    """Every scenario's tally against the rebuilt arcs: continuous <= at steps, and the brute force's minimum."""
    assert br.q is not None and br.plant.save_every == 1
    tl, N = br.tally, br.plant.N
    iu = np.triu_indices(N, 1)
    for b in range(br.plant.B):
        q = br.q[:, b]
        low, miss = brute_minima(q, applied(br, b), br.plant.dt)
        at_steps = np.hypot(q[:, :, None, 0] - q[:, None, :, 0], q[:, :, None, 1] - q[:, None, :, 1]).min(axis=0)
        cont = tl.min_distance[b]
        np.testing.assert_array_equal(tl.min_distance_at_steps[b][iu], at_steps[iu])
        assert (cont[iu] <= tl.min_distance_at_steps[b][iu]).all()
        assert (cont[iu] <= low[iu] + ABOVE).all(), (cont[iu], low[iu])
        assert (cont[iu] >= low[iu] - miss[iu] - TOL).all(), (cont[iu], low[iu], miss[iu])
        t = tl.t_min_distance[b][iu]
        assert ((t >= 0.0) & (t <= br.plant.steps * br.plant.dt)).all()


def through() -> fm.Scenario:
    return parse_scenario(parse_toml(THROUGH, "through.toml"), "through.toml")


def _engines() -> list[object]:
    return ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not available(), reason="no numba"))]


@pytest.mark.parametrize("backend", _engines())
def test_bodies_passing_through_each_other_inside_a_step_are_a_contact(backend):
    """The steps see 20 m; the arcs cross at about 1.25 m: contact, and the arcs' minimum, at its time."""
    sc = through()
    run = fm.simulate(sc, "vr-only", backend=backend)
    s = run.summary
    assert s["min_distance_at_steps"]["R-F1"] > 19.9  # the samples are far apart
    assert s["contact"] is True and s["min_distance_continuous"] is True
    vel = run.u[:-1]
    low, miss = brute_minima(run.q, vel, sc.sim.dt)
    assert low[0, 1] < 2.0
    assert s["min_distance"]["R-F1"] == pytest.approx(low[0, 1], abs=miss[0, 1] + TOL)
    assert s["min_distance"]["R-F1"] <= low[0, 1] + ABOVE
    assert s["min_distance_overall"] == s["min_distance"]["R-F1"]
    assert 0.0 < s["min_distance_time"]["R-F1"] < sc.sim.dt  # inside the first step


def test_ce1_min_distance_is_the_arcs_minimum(tmp_path, capsys):
    """``formation run CE1 --supervisor proposed+filter``: the reported minimum is the arcs' minimum.

    Under a filter that checked endpoints only, CE1's F1-F2 arcs came within
    2.40 m inside the second step while the steps saw 7.000 m; the filter now
    refuses such arcs, so the closest distance in continuous time stays at or
    above its floor (6.9 m), never above what the steps see, and there is no
    contact.
    """
    path = tmp_path / "ce1.toml"
    path.write_text(CE1)
    code, out, err = run_main(["run", str(path), "--supervisor", "proposed+filter", "--out", str(tmp_path / "o"),
                               "--no-figures"], capsys)
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    run = read_run(tmp_path / "o")
    low, _ = brute_minima(run.q, run.u[:-1], 0.1)  # from the trajectory as written (9-10 digits)
    iu = np.triu_indices(3, 1)
    assert s["min_distance_overall"] == pytest.approx(low[iu].min(), abs=1e-3)
    assert s["min_distance"]["F1-F2"] == pytest.approx(low[1, 2], abs=1e-3)
    assert s["min_distance"]["F1-F2"] <= s["min_distance_at_steps"]["F1-F2"]
    assert s["min_distance_overall"] >= 7.0 - 0.1 - 1e-6  # the filter's floor: s - slack
    assert s["contact"] is False and "contact=false" in out


def _plant(seed: int, B: int, dt: float, steps: int, gain: float, model: str) -> Plant:
    base = fm.load_scenario("paper").with_options(dt=dt, duration=steps * dt)
    plant = random_starts(base, B, np.random.default_rng(seed))
    return dataclasses.replace(plant, k_vr=plant.k_vr * gain, dynamics=get_dynamics(model))


runs = st.tuples(
    st.integers(0, 2**32 - 1),
    st.integers(1, 3),
    st.sampled_from([0.01, 0.05, 0.1]),
    st.integers(1, 25),
    st.sampled_from([0.5, 1.0, 5.0, 15.0]),
    st.sampled_from(["vr-only", "proposed", "proposed+filter"]),
    st.sampled_from(["unicycle", "unicycle-accel", "bicycle"]),
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(runs)
def test_random_runs_against_the_arcs_and_without_the_prefilter(args):
    """Random short runs (fast VR gains, all three models): the brute force's bounds; the same tally without the
    pre-filter, with the law run at every step (no queue) and with the sharper bounds at every step."""
    seed, B, dt, steps, gain, sup, model = args
    plant = dataclasses.replace(_plant(seed, B, dt, steps, gain, model), save_every=1)
    assert moves_on_arcs(plant.dynamics)
    calls: list[int] = []
    real = arc_tally.arc_min_distance

    def counted(qi, *a, **k):
        calls.append(len(qi))
        return real(qi, *a, **k)

    with mock.patch.object(arc_tally, "arc_min_distance", counted):
        br = simulate_batch(plant, sup, record=True)
    check_against_brute_force(br)
    with mock.patch("formation.sim.ArcTally", functools.partial(ArcTally, prefilter=False)):
        off = simulate_batch(plant, sup)
    with mock.patch.object(ArcTally, "QUEUE", 1):
        each = simulate_batch(plant, sup)
    with mock.patch.object(ArcTally, "SHARP", 0):
        sharp = simulate_batch(plant, sup)
    for other in (off, each, sharp):
        for name in ("min_distance", "t_min_distance", "min_distance_at_steps", "t_min_distance_at_steps"):
            np.testing.assert_array_equal(getattr(br.tally, name), getattr(other.tally, name), strict=True)
    assert sum(calls) <= plant.B * plant.steps * plant.N * (plant.N - 1) // 2


def test_the_prefilter_skips_most_pairs_of_a_formation():
    """On the paper scenario the bounds (all of them at every step) leave the law a few pair-steps in a hundred,
    and the tally is the one without them."""
    plant = fm.load_scenario("paper").with_options(duration=10.0).to_plant()
    calls: list[int] = []
    real = arc_tally.arc_min_distance

    def counted(qi, *a, **k):
        calls.append(len(qi))
        return real(qi, *a, **k)

    with mock.patch.object(arc_tally, "arc_min_distance", counted), mock.patch.object(ArcTally, "SHARP", 0):
        br = simulate_batch(plant, "proposed")
    with mock.patch("formation.sim.ArcTally", functools.partial(ArcTally, prefilter=False)):
        off = simulate_batch(plant, "proposed")
    np.testing.assert_array_equal(br.tally.min_distance, off.tally.min_distance, strict=True)
    np.testing.assert_array_equal(br.tally.t_min_distance, off.tally.t_min_distance, strict=True)
    assert sum(calls) < 0.05 * plant.steps * 3


@pytest.mark.skipif(not available(), reason="no numba")
@pytest.mark.parametrize("sup", ["vr-only", "proposed", "proposed+filter"])
def test_numba_is_numpy_on_fast_random_runs(sup):
    """Fast commands (gain 15, dt = 0.1) through both engines: the same tallies, bit for bit, and the brute force's
    bounds; some runs have a contact only between the steps."""
    from test_engine import both

    plant = dataclasses.replace(_plant(7, 24, 0.1, 30, 15.0, "unicycle"), save_every=1)
    a, b = both(plant, sup)
    check_against_brute_force(b)
    iu = np.triu_indices(plant.N, 1)
    between = (a.tally.min_distance[:, iu[0], iu[1]] < a.tally.min_distance_at_steps[:, iu[0], iu[1]] - 1e-3).any(1)
    assert between.sum() >= 3


def test_summary_and_rows_carry_both_minima(tmp_path):
    """summary.json: ``min_distance`` (continuous), ``min_distance_at_steps``, the flag; rows both columns."""
    sc = through()
    run = fm.simulate(sc, "vr-only")
    write_run(run, tmp_path / "o", figures=False)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert set(s["min_distance_at_steps"]) == set(s["min_distance"]) == {"R-F1"}
    assert s["min_distance_continuous"] is True
    assert s["min_distance"]["R-F1"] < 2.0 < 19.9 < s["min_distance_at_steps"]["R-F1"]
    plant = random_starts(fm.load_scenario("paper").with_options(duration=2.0, dt=0.1), 4, np.random.default_rng(3))
    plant = dataclasses.replace(plant, k_vr=plant.k_vr * 15.0)
    df = simulate_rows(plant, "proposed+filter", scenario="paper", trials=[0, 1, 2, 3], seeds=[0, 1, 2, 3])
    assert {"min_distance", "min_distance_at_steps"} <= set(df.columns)
    assert (df["min_distance"] <= df["min_distance_at_steps"]).all()
    assert (df["min_distance"] < df["min_distance_at_steps"]).any()
    assert (df["contact"] == (df["min_distance"] < 6.0)).all()


class _NotOnArcs(Unicycle):
    """A model that does not say it moves on arcs (a plugged-in model): metrics at the steps only."""

    arc_motion = False


def test_a_model_not_on_arcs_is_at_the_steps_and_says_so():
    plant = dataclasses.replace(through().to_plant(), dynamics=_NotOnArcs())
    assert not moves_on_arcs(plant.dynamics)
    br = simulate_batch(plant, "vr-only")
    s = br.metrics.summary(0, scenario="through", supervisor="vr-only", duration=0.5, dt=0.1)
    assert s["min_distance_continuous"] is False
    assert s["min_distance"] == s["min_distance_at_steps"] and s["contact"] is False
    np.testing.assert_array_equal(br.tally.t_min_distance, br.tally.t_min_distance_at_steps)


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


speeds = st.one_of(_floats(-5.0, 5.0), _floats(-3000.0, 3000.0), st.sampled_from([0.0, 2.5]))
turns = st.one_of(_floats(-0.5, 0.5), _floats(-300.0, 300.0), st.sampled_from([0.0, 1e-12, 1e-4]))
poses = st.tuples(_floats(-50.0, 50.0), _floats(-50.0, 50.0), _floats(-7.0, 7.0))
steps_ = st.sampled_from([0.01, 0.05, 0.1])


@settings(max_examples=300, deadline=None)
@given(poses, st.tuples(speeds, turns), poses, st.tuples(speeds, turns), steps_, st.booleans())
def test_cheap_bounds_hold_on_random_arcs(qi, ui, qj, uj, dt, alike):
    """The pre-filter's bounds against the densely sampled arcs: lower bounds below every sample, ``monotone``
    only where the minimum is at an end. ``alike``: j moves as i does, a few metres aside (a formation)."""
    from formation.arcs import ends_bound, monotone, relative_speed, skip_margin, taylor_bound

    qi, ui, qj, uj = np.array(qi), np.array(ui), np.array(qj), np.array(uj)
    if alike:
        qj = qi + np.array([qj[0] / 10.0, qj[1] / 10.0, qj[2] / 1e3])
        uj = ui * (1.0 + np.array([uj[0], uj[1]]) / 1e4)
    q = np.stack([qi, qj])[None]
    u = np.stack([ui, uj])[None]
    from formation.kinematics import step

    q = np.concatenate([q, step(q, u, dt)])
    pts = arc_points(q, u[:1], dt)[0]  # (n, 2, 2)
    d = np.hypot(pts[:, 0, 0] - pts[:, 1, 0], pts[:, 0, 1] - pts[:, 1, 1])
    miss = (abs(ui[0]) + abs(uj[0])) * dt / (SAMPLES - 1) / 2.0
    true_low = d.min() - miss  # every distance along the step is above this
    r = qi[:2] - qj[:2]
    r0, r1 = d[0], d[-1]
    v = np.array([ui[0], uj[0]])
    w = np.array([ui[1], uj[1]])
    th = np.array([qi[2], qj[2]])
    vx, vy = v * np.cos(th), v * np.sin(th)
    dv = np.array([vx[0] - vx[1], vy[0] - vy[1]])
    da = np.array([-w[0] * vy[0] + w[1] * vy[1], w[0] * vx[0] - w[1] * vx[1]])
    speed, curv, jerk = np.abs(v).sum(), np.abs(v * w).sum(), (np.abs(v) * w * w).sum()
    rel = relative_speed(dv[0], dv[1], speed, curv, dt)
    pad = skip_margin(np.abs(q[0, :, :2]).max() + 2.0 * np.abs(v).max() * dt)
    sampled = min(d.min(), true_low + miss)
    assert ends_bound(r0, r1, rel, dt) <= sampled + pad
    assert ends_bound(r0, r1, speed, dt) <= sampled + pad
    assert taylor_bound(r[0], r[1], dv[0], dv[1], da[0], da[1], r0, rel, curv, jerk, dt) <= sampled + pad
    if monotone(r[0], r[1], dv[0], dv[1], da[0], da[1], r0, rel, speed, curv, jerk, dt, pad / 2.0**-44):
        assert d.min() >= min(r0, r1) - pad  # the minimum is at an end
