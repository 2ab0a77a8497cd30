"""The filter's uncertainty region: the bounds of :func:`formation.safety.robust.error_bound` hold on random
realisations of what they bound, ``region = "auto"`` takes them, a region widens every barrier by itself, an
unbounded table is refused in one line, and the filter with its region keeps the bodies apart under noise and a
delay within the bounds."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from formation.kinematics import step, wrap_angle
from formation.safety import SafetyFilter
from formation.safety.params import FilterParams
from formation.safety.robust import error_bound, plant_bound, resolve_region
from formation.sim import simulate_batch
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams

unit = st.floats(0.0, 1.0)


@settings(max_examples=150, deadline=None)
@given(dt=st.floats(0.005, 0.1), v_max=st.floats(0.5, 10.0), w_max=st.floats(0.2, 4.0),
       sp=st.floats(0.0, 0.3), sh=st.floats(0.0, 0.1), cn=st.floats(0.5, 4.0), lag=st.integers(0, 6),
       g=st.tuples(st.floats(0.8, 1.2), st.floats(0.8, 1.2)), sw=st.tuples(st.floats(0.0, 0.5), st.floats(0.0, 0.2)),
       cd=st.floats(0.5, 3.0), seed=st.integers(0, 2**32 - 1))
def test_the_bounds_hold_on_random_realisations(dt: float, v_max: float, w_max: float, sp: float, sh: float,
                                                cn: float, lag: int, g: tuple[float, float],
                                                sw: tuple[float, float], cd: float, seed: int) -> None:
    """A robot drives ``lag + 1`` steps of commands within its limits, applied with a gain and a clipped noise
    and clipped to the limits (as the simulator does); the filter sees its pose of ``lag`` steps ago with a
    clipped noise and predicts the last step's arc from it with the command: the pose seen is within ``e_p`` and
    ``e_theta`` of the true one, and the arc predicted within ``eps`` of the true path at every instant."""
    rng = np.random.default_rng(seed)
    lim = np.array([v_max, w_max])
    noise = NoiseParams(position=sp, heading=sh, clip=cn)
    dist = DisturbanceParams(gain=g, additive=sw, clip=cd)
    b = error_bound(dt, v_max, w_max, noise, dist, CommParams(delay=lag * dt))
    u = rng.uniform(-1.0, 1.0, (lag + 1, 2))
    u = np.where(rng.random((lag + 1, 2)) < 0.3, np.sign(u), u) * lim  # some at the limits
    w = np.clip(rng.standard_normal((lag + 1, 2)), -cd, cd) * np.asarray(sw)
    applied = np.clip(np.asarray(g) * u + w, -lim, lim)
    q = [np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-np.pi, np.pi)])]
    for k in range(lag):
        q.append(step(q[-1], applied[k], dt))
    n = np.clip(rng.standard_normal(3), -cn, cn) * np.array([sp, sp, sh])
    seen = q[0] + n
    true = q[lag]
    assert math.hypot(*(seen[:2] - true[:2])) <= b.position + 1e-9
    assert abs(float(wrap_angle(seen[2] - true[2]))) <= b.heading + 1e-9
    for s in np.linspace(0.0, 1.0, 21):
        pred = step(seen, u[lag], s * dt)
        path = step(true, applied[lag], s * dt)
        assert math.hypot(*(pred[:2] - path[:2])) <= b.arc + 1e-9


@settings(max_examples=100, deadline=None)
@given(dt=st.floats(0.005, 0.1), v_max=st.floats(0.5, 10.0), w_max=st.floats(0.2, 4.0),
       v_ref=st.floats(-12.0, 12.0), w_ref=st.floats(-3.0, 3.0), sp=st.floats(0.0, 0.3), sh=st.floats(0.0, 0.1),
       cn=st.floats(0.5, 4.0), lag=st.integers(0, 6), g=st.floats(0.1, 1.0), seed=st.integers(0, 2**32 - 1))
def test_the_bounds_hold_for_the_reference(dt: float, v_max: float, w_max: float, v_ref: float, w_ref: float,
                                           sp: float, sh: float, cn: float, lag: int, g: float, seed: int) -> None:
    """The reference drives its own input exactly, unclipped (faster than the followers' limits too, and
    whatever their gains): its pose seen ``lag`` steps late with clipped noise, and its arc predicted from it,
    stay within the bounds."""
    rng = np.random.default_rng(seed)
    b = error_bound(dt, v_max, w_max, NoiseParams(position=sp, heading=sh, clip=cn),
                    DisturbanceParams(gain=(g, g)), CommParams(delay=lag * dt), reference=(abs(v_ref), abs(w_ref)))
    u = np.array([v_ref, w_ref])
    q = [np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-np.pi, np.pi)])]
    for _ in range(lag):
        q.append(step(q[-1], u, dt))
    seen = q[0] + np.clip(rng.standard_normal(3), -cn, cn) * np.array([sp, sp, sh])
    assert math.hypot(*(seen[:2] - q[lag][:2])) <= b.position + 1e-9
    assert abs(float(wrap_angle(seen[2] - q[lag][2]))) <= b.heading + 1e-9
    for s in np.linspace(0.0, 1.0, 21):
        assert math.hypot(*(step(seen, u, s * dt)[:2] - step(q[lag], u, s * dt)[:2])) <= b.arc + 1e-9


def test_the_region_is_the_stated_formula_and_zero_without_uncertainty() -> None:
    off = error_bound(0.01, 5.0, 2.0, NoiseParams(), DisturbanceParams(), CommParams())
    assert (off.position, off.heading, off.arc, off.region, off.why) == (0.0, 0.0, 0.0, 0.0, "")
    b = error_bound(0.01, 5.0, 2.0, NoiseParams(position=0.1, heading=0.02, clip=3.0), DisturbanceParams(),
                    CommParams(delay=0.05))
    e_p, e_th = math.sqrt(2.0) * 0.3 + 5.0 * 0.05, 0.06 + 2.0 * 0.05
    assert b.position == pytest.approx(e_p) and b.heading == pytest.approx(e_th)
    assert b.arc == pytest.approx(e_p + 5.0 * 0.01 * e_th) and b.region == pytest.approx(2 * b.arc + e_p)


@pytest.mark.parametrize(("noise", "dist", "comm", "limits", "says"), [
    (NoiseParams(position=0.1), DisturbanceParams(), CommParams(), (5.0, 2.0), "[noise] is Gaussian"),
    (NoiseParams(), DisturbanceParams(additive=(0.1, 0.0)), CommParams(), (5.0, 2.0), "[disturbance] additive"),
    (NoiseParams(), DisturbanceParams(), CommParams(drop=0.1), (5.0, 2.0), "[comm] drop > 0"),
    (NoiseParams(), DisturbanceParams(), CommParams(delay=0.05), (math.inf, 2.0),
     "a delay needs actuator limits: set [robot] v_max"),
    (NoiseParams(heading=0.01, clip=2.0), DisturbanceParams(), CommParams(), (math.inf, 2.0), "heading noise needs"),
])
def test_no_bound_where_the_tables_give_none(noise: NoiseParams, dist: DisturbanceParams, comm: CommParams,
                                             limits: tuple[float, float], says: str) -> None:
    b = error_bound(0.01, *limits, noise, dist, comm)
    assert math.isinf(b.region) and says in b.why


def test_noise_without_heading_needs_no_limit() -> None:
    b = error_bound(0.01, math.inf, math.inf, NoiseParams(position=0.1, clip=2.0), DisturbanceParams(),
                    CommParams())
    assert b.region == pytest.approx(3 * math.sqrt(2.0) * 0.2) and not b.why


def test_clipped_noise_stays_within_its_bound_and_keeps_the_stream() -> None:
    """``clip`` clips the same draws: within ``clip`` standard deviations, and equal to the unclipped ones
    wherever those are inside."""
    from formation.uncertainty import Streams, Uncertainty

    pose = np.zeros((3, 4, 3))
    got = {}
    for clip in (0.0, 1.5):
        u = Uncertainty(NoiseParams(position=0.2, heading=0.1, clip=clip), DisturbanceParams(), CommParams())
        s = Streams(u, [1, 2, 3])
        got[clip] = np.stack([s.measure(pose) for _ in range(200)])
    z = got[0.0] / np.array([0.2, 0.2, 0.1])
    inside = np.abs(z) <= 1.5
    assert 0.05 < 1 - inside.mean() < 0.25  # about 13 % of standard normal draws lie beyond 1.5
    np.testing.assert_array_equal(got[1.5][inside], got[0.0][inside])
    assert np.all(np.abs(got[1.5]) <= np.array([0.2, 0.2, 0.1]) * 1.5 + 1e-15)


@pytest.fixture(scope="module")
def limits() -> fm.Scenario:
    return fm.load_scenario("paper-limits").with_options(duration=20.0)


def _robust(sc: fm.Scenario, region: float | str, **tables: object) -> fm.Scenario:
    return dataclasses.replace(sc, supervisor="proposed+filter",
                               supervisor_params=(("filter", FilterParams(region=region)),), **tables)


def test_a_region_widens_every_barrier_and_auto_takes_the_bound(limits: fm.Scenario) -> None:
    noisy = {"noise": NoiseParams(position=0.05, heading=0.01, clip=3.0), "comm": CommParams(delay=0.03)}
    sc = _robust(limits, "auto", **noisy)
    plant = sc.to_plant()
    b = plant_bound(plant)
    p = resolve_region(FilterParams(region="auto"), plant)
    assert p.region == b.region > 0
    assert p.barrier(plant.D)[0] == 2 * 3.0 + 1.0 + 2 * b.region and p.obstacle_margin == 1.0 + b.region
    a, n = fm.simulate(sc), fm.simulate(_robust(limits, b.region, **noisy))
    np.testing.assert_array_equal(a.q, n.q)
    assert a.summary == n.summary


def test_region_auto_is_refused_in_one_line_where_no_bound_exists(limits: fm.Scenario, tmp_path: Path) -> None:
    with pytest.raises(fm.ScenarioError, match=r'supervisor\.filter\.region: .*region = "auto": \[noise\] is '
                                               "Gaussian"):
        _robust(limits, "auto", noise=NoiseParams(position=0.05))
    path = tmp_path / "s.toml"
    path.write_text(
        '[robot]\nv_max = 5.0\nomega_max = 2.0\n[reference]\nname = "R"\npose = [0.0, 0.0, 0.0]\n'
        'velocity = [2.5, 0.0]\n[[follower]]\nname = "F1"\npose = [-10.0, -10.0, 0.0]\noffset = [10.0, 10.0]\n'
        '[supervisor]\nname = "proposed+filter"\n[supervisor.filter]\nregion = "auto"\n[noise]\nposition = 0.1\n')
    out = subprocess.run([sys.executable, "-m", "formation", "check", str(path)], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.count("\n") == 1 and 'supervisor.filter.region' in out.stderr and "set [noise] clip" in out.stderr


def test_a_filter_alone_takes_a_number_or_its_plant_bound(limits: fm.Scenario) -> None:
    """Built in Python around a plant without uncertainty, ``"auto"`` is a region of 0: the plain filter."""
    sup = SafetyFilter("proposed", FilterParams(region="auto"))
    plain = simulate_batch(limits.to_plant(), "proposed+filter")
    auto = simulate_batch(limits.to_plant(), sup)
    np.testing.assert_array_equal(plain.tally.min_distance, auto.tally.min_distance)
    with pytest.raises(ValueError, match="worked out from a plant"):
        FilterParams(region="auto").barrier(np.array([3.0]))


def test_a_low_region_is_warned_of(limits: fm.Scenario) -> None:
    noisy = {"noise": NoiseParams(position=0.05, heading=0.01, clip=3.0)}
    assert any("region 0.1 m is below" in w for w in _robust(limits, 0.1, **noisy).warnings())
    assert not any("region" in w for w in _robust(limits, "auto", **noisy).warnings())
    assert any("covers no stated bound" in w
               for w in _robust(limits, 0.1, noise=NoiseParams(position=0.05)).warnings())
    off = dataclasses.replace(_robust(limits, 1.0, **noisy), supervisor_params=(
        ("filter", FilterParams(region=1.0, kappa=0.5, prediction="previous")),))
    said = [w for w in off.warnings() if "not covered by its guarantee" in w]
    assert len(said) == 1 and 'prediction = "previous"' in said[0] and "kappa = 0.5" in said[0]
    inside = dataclasses.replace(_robust(limits, 2.0, **noisy), followers=(
        dataclasses.replace(limits.followers[0], pose=(100.0, -10.5, 0.0)), limits.followers[1]))
    assert any("F1 start 10.5 m apart, inside the widened barrier" in w for w in inside.warnings())
    assert not any("widened barrier" in w for w in _robust(limits, 2.0, **noisy).warnings())
    walls = fm.load_scenario("obstacles")
    assert walls.to_plant().obstacles.segments()[0].size
    walled = dataclasses.replace(walls, supervisor="proposed+filter", noise=NoiseParams(position=0.05, clip=3.0),
                                 supervisor_params=(("filter", FilterParams(region="auto")),))
    assert any("walls and polygons" in w for w in walled.warnings())


class Last:
    """A supervisor as it is, keeping its last state (for ``unmet_steps``)."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.last = inner, None
        self.name, self.modes, self.inputs = inner.name, inner.modes, inner.inputs

    def init(self, plant: fm.Plant) -> Any:
        return self.inner.init(plant)

    def step(self, t: float, g: Any, state: Any, plant: fm.Plant) -> tuple[np.ndarray, Any]:
        u, self.last = self.inner.step(t, g, state, plant)
        return u, self.last


def test_the_region_keeps_the_bodies_apart_under_noise_within_its_bound() -> None:
    """The claim of docs/safety.md where its conditions hold (no limits, bounded noise on the positions):
    sixteen paper-10k starts at dt = 0.05 with 0.1 m of noise clipped at 3 standard deviations. With
    ``region = "auto"`` every run with no unmet step from a start at the barrier or more keeps every pair at
    ``2D + margin - slack`` or more at every instant; the plain filter on the same runs comes closer."""
    from formation.sweep import apply_draws, draw_trials

    spec = fm.load_sweep_spec("paper-10k")
    base = spec.base.with_options(dt=0.05, duration=20.0)
    draws = draw_trials(dataclasses.replace(spec, trials=16))
    noise = NoiseParams(position=0.1, clip=3.0)
    floor = 2 * 3.0 + 1.0 - 0.1
    closest = {}
    for region in ("auto", 0.0):
        sc = _robust(base, region, noise=noise)
        plant = dataclasses.replace(apply_draws(sc.to_plant(), list(draws)), seeds=np.arange(16, dtype=np.int64))
        sup = Last(sc.make_supervisor())
        md = simulate_batch(plant, sup).tally.min_distance
        iu = np.triu_indices(plant.N, 1)
        closest[region] = md[:, iu[0], iu[1]].min(axis=1)
        if region == "auto":
            s = resolve_region(FilterParams(region="auto"), plant).barrier(plant.D)
            rho0 = np.linalg.norm(plant.q0[:, :, None, :2] - plant.q0[:, None, :, :2], axis=-1)[:, iu[0], iu[1]]
            covered = (sup.last.unmet_steps.sum(axis=1) == 0) & (rho0.min(axis=1) >= s)
            assert covered.sum() >= 8
            assert np.all(closest[region][covered] >= floor - 1e-9)
    assert closest[0.0].min() < floor


def test_the_built_in_paper_robust_runs_as_the_readme_says() -> None:
    """README: paper-robust from its file's start under limits, noise and a 0.05 s delay, the filter with its
    region (1.4 m): no contact in continuous time, the closest pair 9.69 m apart, every follower in place."""
    sc = fm.load_scenario("paper-robust")
    b = plant_bound(sc.to_plant())
    assert round(b.region, 3) == 1.399
    run = fm.simulate(sc)
    s = run.summary
    assert not s["contact"] and s["reached"]
    assert round(min(s["min_distance"].values()), 2) == 9.69


def test_check_warns_of_a_compiled_backend_that_will_refuse_the_tables() -> None:
    sc = fm.load_scenario("paper-robust")
    said = dataclasses.replace(sc, sim=sc.sim.replace(backend="numba")).warnings()
    assert any(w.startswith('[sim] backend = "numba" does not run noise') for w in said)
    assert not any("backend" in w for w in sc.warnings())
