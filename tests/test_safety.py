"""The priority safety filter (``formation.safety``): its geometry, its QP, its certificate, its names."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from _safety_cases import HEAD_ON, scenario
from formation.dynamics import UnicycleAccel
from formation.io import write_run
from formation.kinematics import step
from formation.safety import (
    DEFAULT_FILTER,
    FALLBACK,
    NOMINAL,
    SMOOTH,
    FilterParams,
    SafetyFilter,
    arc_to_point,
    nearest_outside,
    solve_qp2,
    wrapped_names,
)
from formation.sampling import random_starts
from formation.sim import simulate_batch
from formation.supervisor.base import is_supervisor_name, supervisor_class
from formation.supervisor.proposed import Proposed
from formation.supervisor.vr_only import VROnly

finite = st.floats(-50.0, 50.0, allow_nan=False)


class Probe:
    """Wraps a supervisor and measures at every step (tests only: it keeps results on the object).

    ``slack`` (B,): smallest ``rho_ij(k) - min(rho_ij(0), s)`` over all steps and pairs;
    ``between`` (B,): smallest distance at ``samples`` instants inside each step's arcs;
    ``last``: the supervisor's last state.
    """

    def __init__(self, sup, samples: int = 10, s: float = 7.0) -> None:
        self.sup, self.samples, self.s = sup, samples, s
        self.name, self.modes, self.inputs = sup.name, sup.modes, sup.inputs

    def init(self, plant):
        self.rho0 = None
        self.slack = np.full(plant.B, np.inf)
        self.between = np.full(plant.B, np.inf)
        self.iu = np.triu_indices(plant.N, 1)
        return self.sup.init(plant)

    def step(self, t, g, state, plant):
        if self.rho0 is None:
            self.rho0 = g.rho.copy()
        gap = g.rho - np.minimum(self.rho0, self.s)
        np.minimum(self.slack, gap[:, self.iu[0], self.iu[1]].min(axis=1), out=self.slack)
        u, new = self.sup.step(t, g, state, plant)
        self.last = new
        if self.samples and t < plant.steps * plant.dt - 0.5 * plant.dt:
            tau = plant.dt * np.arange(1, self.samples + 1) / (self.samples + 1)
            p = step(g.q[None], plant.dynamics.clip(u, plant.v_max, plant.omega_max)[None], tau[:, None, None])
            d = p[:, :, self.iu[0], :2] - p[:, :, self.iu[1], :2]
            np.minimum(self.between, np.hypot(d[..., 0], d[..., 1]).min(axis=(0, 2)), out=self.between)
        return u, new


def paper_starts(n: int, seed: int, duration: float = 15.0, name: str = "paper") -> fm.Plant:
    """``n`` random starts of a built-in or example scenario with the library's gains (as paper-10k)."""
    base = fm.load_scenario(name)
    base = dataclasses.replace(base, gains=fm.Gains()).with_options(duration=duration, dt=0.01)
    return random_starts(base, n, np.random.default_rng(seed), radius=(10.0, 40.0 if name == "paper" else 50.0))


def run(plant: fm.Plant, sup, samples: int = 10):
    probe = Probe(sup, samples)
    br = simulate_batch(plant, probe, record=True)
    return br, probe


# -- geometry: the nearest point outside the discs, the arc that reaches it ----------------


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_nearest_outside_is_outside_and_nearest(m, seed):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-8, 8, (1, m, 2))
    r = rng.uniform(1.0, 7.0, (1, m))
    x = c[0, 0] + rng.uniform(-3, 3, 2)  # usually inside the first disc
    y = nearest_outside(x[None], c, r)[0]
    dist_c = np.hypot(*(y - c[0]).T)
    assert (dist_c >= r[0] - 1e-9).all()
    # Brute force: the nearest outside point lies on a circle; sample every circle finely, and the plane.
    th = np.linspace(-np.pi, np.pi, 20001)
    ring = (c[0, :, None, :] + r[0, :, None, None] * np.stack([np.cos(th), np.sin(th)], -1)).reshape(-1, 2)
    cloud = np.concatenate([x[None], ring, rng.uniform(-20, 20, (20000, 2))])
    ok = (np.hypot(cloud[:, None, 0] - c[0, None, :, 0], cloud[:, None, 1] - c[0, None, :, 1])
          >= r[0][None] - 1e-9).all(axis=1)
    best = np.hypot(*(cloud[ok] - x).T).min()
    got = np.hypot(*(y - x))
    assert got <= best + 1e-9
    assert got >= best - r.max() * (th[1] - th[0])  # the grid's resolution


def test_nearest_outside_cases():
    c = np.array([[[0.0, 0.0], [6.0, 0.0]]])
    r = np.array([[5.0, 5.0]])
    # Between two overlapping discs: a crossing point (3, +-4), not a radial projection.
    y = nearest_outside(np.array([[3.0, 0.5]]), c, r)[0]
    np.testing.assert_allclose(y, [3.0, 4.0], atol=1e-12)
    # Outside already: itself.
    np.testing.assert_array_equal(nearest_outside(np.array([[20.0, 1.0]]), c, r)[0], [20.0, 1.0])
    # Exactly at a centre: towards the given point.
    y = nearest_outside(np.array([[0.0, 0.0]]), c[:, :1], r[:, :1], toward=np.array([[0.0, -1.0]]))[0]
    np.testing.assert_allclose(y, [0.0, -5.0], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(finite, finite, st.floats(-10, 10), finite, finite, st.sampled_from([0.01, 0.1, 1.0]))
def test_arc_reaches_any_point(x, y, th, tx, ty, dt):
    q = np.array([x, y, th])
    u = arc_to_point(q, np.array([tx, ty]), dt)
    np.testing.assert_allclose(step(q, u, dt)[:2], [tx, ty], atol=1e-9 * (1 + abs(tx) + abs(ty)))
    assert abs(u[1]) * dt <= np.pi + 1e-12  # at most half a turn: backwards when the point is behind


# -- the QP --------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 5), st.integers(0, 2**32 - 1))
def test_qp_equals_reference_solver(m, seed):
    from scipy.optimize import minimize, nnls

    rng = np.random.default_rng(seed)
    n = 20
    w0 = rng.normal(0, 5, (n, 2))
    A = rng.normal(0, 1, (n, m, 2))
    inner = rng.normal(0, 5, (n, 2))  # a feasible point: every QP here is feasible
    b = np.einsum("nmk,nk->nm", A, inner) - rng.exponential(2.0, (n, m)) * rng.integers(0, 2, (n, m))
    w, feasible = solve_qp2(w0, A, b)
    assert feasible.all()
    for k in range(n):
        cons = [{"type": "ineq", "fun": lambda z, k=k: A[k] @ z - b[k], "jac": lambda z, k=k: A[k]}]
        ref = minimize(lambda z, k=k: np.sum((z - w0[k]) ** 2), inner[k], jac=lambda z, k=k: 2 * (z - w0[k]),
                       constraints=cons,
                       method="SLSQP", options={"ftol": 1e-12, "maxiter": 500})
        np.testing.assert_allclose(w[k], ref.x, atol=1e-5)  # SLSQP's own accuracy here: ~1e-6
        assert (A[k] @ w[k] >= b[k] - 1e-9).all()
        # Exact optimality (KKT): w - w0 is a non-negative combination of the active normals.
        active = np.abs(A[k] @ w[k] - b[k]) <= 1e-8 * (1 + np.abs(b[k]))
        if active.any():
            _lam, resid = nnls(A[k][active].T, w[k] - w0[k])
            assert resid <= 1e-8 * (1 + np.abs(w0[k]).max())
        else:
            np.testing.assert_array_equal(w[k], w0[k])


def test_qp_infeasible_and_trivial():
    A = np.array([[[1.0, 0.0], [-1.0, 0.0]]])
    w, ok = solve_qp2(np.zeros((1, 2)), A, np.array([[1.0, 1.0]]))  # x >= 1 and x <= -1
    assert not ok[0] and np.isnan(w).all()
    w, ok = solve_qp2(np.array([[2.0, 3.0]]), A, np.array([[1.0, -5.0]]))  # nominal feasible: itself
    assert ok[0] and np.array_equal(w[0], [2.0, 3.0])


# -- the closed loop: the certificate -------------------------------------------------------


@pytest.mark.parametrize("inner", ["proposed", "vr-only"])
def test_every_pair_keeps_its_distance_at_every_step(inner):
    plant = paper_starts(40, seed=11)
    _, probe = run(plant, fm.get_supervisor(f"{inner}+filter"))
    assert probe.slack.min() >= -1e-9  # rho_ij(k) >= min(rho_ij(0), s), every step, every pair
    st_ = probe.last
    assert st_.unmet_steps.sum() == 0
    assert st_.interventions.sum() > 0  # the filter had work to do
    assert (st_.interventions == st_.smooth_steps + st_.fallback_steps + st_.rescue_steps).all()
    assert (st_.episodes <= st_.interventions).all() and (st_.interventions[:, 0] == 0).all()
    assert probe.between.min() > 2 * plant.D[0]  # and no contact inside the steps, measured 10x per step
    # The unfiltered supervisor on the same starts does touch (the filter is what keeps them apart).
    _, raw = run(plant, fm.get_supervisor(inner), samples=0)
    assert raw.slack.min() < -1.0


def test_certificate_with_five_robots_and_crafted_encounters():
    plant = paper_starts(12, seed=5, name="wedge5")
    _, probe = run(plant, fm.get_supervisor("proposed+filter"))
    assert probe.slack.min() >= -1e-9 and probe.last.unmet_steps.sum() == 0
    for name, followers in HEAD_ON.items():
        sc = scenario(followers, duration=10.0)
        _, probe = run(sc.to_plant(), fm.get_supervisor("vr-only+filter"))
        assert probe.slack.min() >= -1e-9, name
        assert probe.last.interventions.sum() > 0, name


def test_previous_prediction_runs_uncertified():
    plant = paper_starts(40, seed=11)
    br, probe = run(plant, SafetyFilter("proposed", FilterParams(prediction="previous")))
    assert probe.last.interventions.sum() > 0
    iu = np.triu_indices(plant.N, 1)
    assert br.tally.min_distance[:, iu[0], iu[1]].min() > 2 * plant.D[0]  # measured here, not certified


def test_unbounded_acceleration_model_is_certified_too():
    plant = dataclasses.replace(paper_starts(10, seed=3, duration=10.0), dynamics=UnicycleAccel(math.inf, math.inf))
    _, probe = run(plant, fm.get_supervisor("proposed+filter"), samples=0)
    assert probe.slack.min() >= -1e-9 and probe.last.unmet_steps.sum() == 0


def test_under_limits_only_the_reference_corners_a_follower():
    """Actuator limits, ``v_max = 5``, ``omega_max = 2``: when robots above ignore robots below
    (``clear_below = "never"``) the fallback is out of reach at some steps (``unmet_steps``); by default
    (``"cornered"``) the robots above then keep clear of where such a follower stands, and standing still answers
    them, so on these starts no step is left unmet and the barrier holds at every step."""
    plant = paper_starts(10, seed=3, duration=10.0)
    plant = dataclasses.replace(plant, v_max=np.full(plant.B, 5.0), omega_max=np.full(plant.B, 2.0))
    _, probe = run(plant, SafetyFilter("proposed", FilterParams(clear_below="never")), samples=0)
    assert probe.last.unmet_steps.sum() > 0
    _, probe = run(plant, fm.get_supervisor("proposed+filter"), samples=0)
    assert probe.last.unmet_steps.sum() == 0 and probe.slack.min() >= -1e-9


def test_limits_are_where_the_certificate_stops():
    """The reference (never filtered) drives at F1, which faces across its path 7.2 m ahead and may drive only
    0.5 m/s: no input keeps the barrier, the step is counted in ``unmet_steps``."""
    base = fm.load_scenario("paper").with_options(duration=2.0, dt=0.1).to_plant()
    q0 = np.array([[[0.0, 0.0, 0.0], [7.2, 0.0, np.pi / 2], [-80.0, 60.0, 0.0]]])
    plant = dataclasses.replace(base, q0=q0, v_max=np.array([0.5]), omega_max=np.array([0.1]))
    _, probe = run(plant, fm.get_supervisor("vr-only+filter"), samples=0)
    assert probe.last.unmet_steps[0, 1] > 0 and probe.last.unmet_steps[0, 2] == 0


# -- the nominal is untouched; robots below never move robots above -------------------------


def test_nominal_untouched_when_nothing_comes_close():
    plant = paper_starts(40, seed=11)
    br_raw, _ = run(plant, VROnly(), samples=0)
    br, probe = run(plant, SafetyFilter(VROnly()), samples=0)
    never = probe.last.interventions.sum(axis=1) == 0
    assert never.sum() >= 10 and (~never).sum() >= 5
    assert np.array_equal(br.q[:, never], br_raw.q[:, never]) and np.array_equal(br.u[:, never], br_raw.u[:, never])
    assert not np.array_equal(br.q[:, ~never], br_raw.q[:, ~never])


@pytest.mark.parametrize("name,prediction", [("paper", "filtered"), ("paper", "previous"), ("wedge5", "filtered")])
def test_robots_above_never_affected_by_a_robot_below(name, prediction):
    """With ``clear_below = "never"`` a follower yields to every robot above and is never looked at by them
    (otherwise they may go around where it stands: ``test_filter_along.py``)."""
    plant = paper_starts(12, seed=7, duration=10.0, name=name)
    N = plant.N
    q0 = plant.q0.copy()
    q0[:, :-1] = q0[0, :-1]  # the same starts, but the last follower's
    ref = q0[0, 0, :2]
    q0[:6, -1, :2] = ref + np.array([[12.0, 0.0], [-10.0, 1.0], [0.0, 9.0], [20.0, -3.0], [-15.0, 0.0], [5.0, -9.0]])
    q0[:6, -1, 2] = np.pi  # facing the reference, close: filtered
    plant = dataclasses.replace(plant, q0=q0)
    br, probe = run(plant, SafetyFilter("proposed", FilterParams(prediction=prediction, clear_below="never")),
                    samples=0)
    assert probe.last.interventions[:, -1].sum() > 0
    assert np.array_equal(br.q[:, :, : N - 1], np.broadcast_to(br.q[:, :1, : N - 1], br.q[:, :, : N - 1].shape))
    assert (probe.last.interventions[:, : N - 1] == probe.last.interventions[:1, : N - 1]).all()


def test_paper_run_is_proposed_bit_for_bit(paper, tmp_path):
    a = fm.simulate(paper, "proposed")
    b = fm.simulate(paper, "proposed+filter")
    assert b.supervisor == "proposed+filter" and b.modes == a.modes
    write_run(a, tmp_path / "a", figures=False)
    write_run(b, tmp_path / "b", figures=False)
    for f in ("trajectory.csv", "events.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    assert b.events == a.events
    assert [e["case"] for e in b.events if e["event"] == "switch-to-ll"] == [3, 2, 1]  # the paper's order (Section 5)
    assert b.summary["switches"] == a.summary["switches"] and not b.summary["contact"]


# -- names, parameters, state ---------------------------------------------------------------


def test_wrapped_names_everywhere(paper):
    sup = fm.get_supervisor("proposed+filter")
    assert isinstance(sup, SafetyFilter) and isinstance(sup.inner, Proposed) and sup.params == DEFAULT_FILTER
    assert sup.name == "proposed+filter" and sup.modes == Proposed.modes
    assert supervisor_class("baseline+filter") is SafetyFilter
    assert fm.get_supervisor("vr-only+filter", FilterParams(margin=2.0)).params.margin == 2.0
    assert all("+" not in n for n in fm.supervisor_names())
    assert {"proposed+filter", "vr-only+filter", "baseline+filter"} <= set(wrapped_names())
    for good in ("proposed+filter", "cbf+filter", "orca+filter", "proposed+filter+filter"):
        assert good not in fm.supervisor_names() and is_supervisor_name(good)
    for bad in ("nope+filter", "proposed+nope", "+filter", "proposed+", "filter"):
        assert not is_supervisor_name(bad)
        with pytest.raises(KeyError):
            fm.get_supervisor(bad)
    # Scenario files, the scenario object, sweep specs, the CLI's check.
    sc = fm.parse_scenario({**_toml(paper), "supervisor": "baseline+filter"}, "x.toml")
    assert sc.supervisor == "baseline+filter"
    assert paper.with_options(supervisor="vr-only+filter").supervisor == "vr-only+filter"
    spec = fm.SweepSpec(paper, trials=2, seed=0, supervisors=("proposed", "proposed+filter"))
    assert spec.supervisors[1] == "proposed+filter"
    from formation.cli import _supervisor

    assert _supervisor("proposed+filter") == "proposed+filter"


def test_sweep_runs_a_filtered_supervisor(paper, tmp_path):
    pytest.importorskip("pyarrow")
    base = dataclasses.replace(paper, gains=fm.Gains()).with_options(duration=3.0)
    spec = fm.SweepSpec(base, trials=6, seed=1, supervisors=("proposed", "proposed+filter"), chunk=3)
    df = fm.run_sweep(spec, tmp_path / "sweep")
    assert sorted(set(df["supervisor"])) == ["proposed", "proposed+filter"]
    assert (tmp_path / "sweep" / "chunks" / "proposed+filter-00001.parquet").is_file()
    filt = df[df["supervisor"] == "proposed+filter"]
    assert (filt["error"] == "").all() and not filt["contact"].any()


def _toml(sc: fm.Scenario) -> dict:
    return {
        "name": sc.name,
        "reference": {"pose": list(sc.reference.pose), "velocity": list(sc.reference.velocity)},
        "follower": [{"name": f.name, "pose": list(f.pose), "offset": list(f.offset)} for f in sc.followers],
    }


def test_params_are_checked():
    for bad in ({"kappa": 0.0}, {"kappa": 1.5}, {"margin": -1.0}, {"L": 0.0}, {"prediction": "radio"},
                {"max_turn_change": -1.0}, {"tol": 0.0}, {"margin": float("nan")}):
        with pytest.raises(ValueError):
            FilterParams(**bad)
    p = FilterParams(kappa=0.5)
    np.testing.assert_allclose(p.required(np.array([[9.0, 7.5]]), np.array([7.0])), [[8.0, 7.25]])
    with pytest.raises(TypeError):
        SafetyFilter("proposed", {"margin": 1.0})  # type: ignore[arg-type]


def test_state_records_each_stage():
    sc = scenario(HEAD_ON["followers-swap"], duration=6.0)
    plant = sc.to_plant()
    sup = fm.get_supervisor("vr-only+filter")
    _, probe = run(plant, sup, samples=0)
    st_ = probe.last
    assert st_.mode.shape == (1, 3) and st_.inner.mode is st_.mode
    assert set(np.unique(st_.stage)) <= {NOMINAL, SMOOTH, FALLBACK}
    assert (st_.active == (st_.stage != NOMINAL)).all()
    assert st_.fallback_steps.sum() + st_.smooth_steps.sum() + st_.rescue_steps.sum() == st_.interventions.sum() > 0
