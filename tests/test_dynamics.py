"""Robot models: one conformance test for every registered model, then each model's own law."""

from __future__ import annotations

import dataclasses
import re
import tomllib

import numpy as np
import pytest

import formation as fm
from formation.dynamics import POSE_STATES, UNICYCLE_INPUTS, UnicycleAccel, dynamics_names, get_dynamics
from formation.kinematics import step as arc_step
from formation.sim import simulate_batch

MODELS = dynamics_names()


def _batch(rng: np.random.Generator, B: int = 6, N: int = 4):
    pose = np.concatenate([rng.uniform(-20, 20, (B, N, 2)), rng.uniform(-np.pi, np.pi, (B, N, 1))], axis=-1)
    u_ref = np.column_stack([rng.uniform(0.5, 3, B), rng.uniform(-0.2, 0.2, B)])
    u = rng.normal(0, 4, (B, N, 2))
    u[:, 0] = u_ref
    return pose, u_ref, u


def test_the_paper_models_are_registered():
    assert {"unicycle", "unicycle-accel"} <= set(MODELS)
    with pytest.raises(KeyError, match="unknown dynamics model 'car'; known: "):
        get_dynamics("car")


@pytest.mark.parametrize("name", MODELS)
def test_every_model_conforms(name):
    dyn = get_dynamics(name)
    assert dyn.name == name and dyn.states[:3] == POSE_STATES and dyn.inputs == UNICYCLE_INPUTS
    assert len(set(dyn.states)) == len(dyn.states)
    rng = np.random.default_rng(7)
    pose, u_ref, u = _batch(rng)
    B, N = pose.shape[:2]
    x = dyn.initial(pose, u_ref)
    assert x.shape == (B, N, len(dyn.states))
    np.testing.assert_array_equal(x[..., :3], pose)
    v_max, w_max = rng.uniform(0.5, 2, B), rng.uniform(0.2, 1, B)
    uc = dyn.clip(u, v_max, w_max)
    assert uc is not u and uc.shape == u.shape
    np.testing.assert_array_equal(uc[:, 0], u[:, 0])  # the reference is given
    assert (np.abs(uc[:, 1:, 0]) <= v_max[:, None]).all() and (np.abs(uc[:, 1:, 1]) <= w_max[:, None]).all()
    np.testing.assert_array_equal(dyn.clip(uc, v_max, w_max), uc)  # idempotent
    dt = 0.05
    vel = dyn.velocity(x, uc, dt)
    assert (np.abs(vel[:, 1:, 0]) <= v_max[:, None] + 1e-12).all()
    assert (np.abs(vel[:, 1:, 1]) <= w_max[:, None] + 1e-12).all()
    np.testing.assert_array_equal(vel[:, 0], u_ref)  # the reference moves at its input
    # Every model moves along the arc of the velocity it applies over the step.
    x1 = dyn.step(x, uc, dt)
    assert x1.shape == x.shape
    np.testing.assert_allclose(x1[..., :3], arc_step(pose, vel, dt), rtol=0, atol=1e-12)
    # Pure and batched: one scenario at a time gives the same numbers.
    for b in range(B):
        np.testing.assert_array_equal(dyn.step(x[b : b + 1], uc[b : b + 1], dt), x1[b : b + 1])
    np.testing.assert_array_equal(x, dyn.initial(pose, u_ref))  # the input was not modified


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("supervisor", ["vr-only", "proposed", "baseline"])
def test_every_model_runs_the_paper_scenario(name, supervisor, paper):
    sc = paper.with_options(duration=6.0)
    plant = dataclasses.replace(sc.to_plant(), dynamics=get_dynamics(name))
    br = simulate_batch(plant, supervisor, record=True)
    assert br.q is not None and br.q.shape[-1] == len(plant.dynamics.states)
    assert np.isfinite(br.q).all() and np.isfinite(br.u).all()
    # The reference's motion is given: whatever the model, it follows the closed form.
    np.testing.assert_allclose(br.q[:, 0, 0, :3], plant.reference_pose(br.t), rtol=0, atol=1e-8)


def test_unicycle_is_the_exact_arc():
    rng = np.random.default_rng(3)
    pose, _, u = _batch(rng)
    dyn = get_dynamics("unicycle")
    np.testing.assert_array_equal(dyn.step(pose, u, 0.1), arc_step(pose, u, 0.1))
    np.testing.assert_array_equal(dyn.velocity(pose, u, 0.1), u)


def test_unicycle_accel_bounds_the_change_of_velocity():
    rng = np.random.default_rng(4)
    pose, u_ref, u = _batch(rng)
    dyn = UnicycleAccel(accel=1.5, alpha=3.0)
    dt = 0.1
    x = dyn.initial(pose, u_ref)
    np.testing.assert_array_equal(x[:, 1:, 3:], 0.0)  # followers start at rest
    np.testing.assert_array_equal(x[:, 0, 3:], u_ref)
    for _ in range(120):
        x1 = dyn.step(x, u, dt)
        dv = x1[:, 1:, 3:] - x[:, 1:, 3:]
        assert (np.abs(dv[..., 0]) <= 1.5 * dt + 1e-12).all() and (np.abs(dv[..., 1]) <= 3.0 * dt + 1e-12).all()
        x = x1
    # Held long enough, the commands are reached exactly.
    np.testing.assert_allclose(x[:, 1:, 3:], u[:, 1:], rtol=0, atol=1e-12)


def test_unicycle_accel_without_limits_is_the_unicycle(paper):
    plant = paper.with_options(duration=5.0).to_plant()
    a = simulate_batch(plant, "proposed", record=True)
    fast = dataclasses.replace(plant, dynamics=UnicycleAccel(accel=np.inf, alpha=np.inf))
    b = simulate_batch(fast, "proposed", record=True)
    np.testing.assert_allclose(b.q[..., :3], a.q, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    ("bad", "says"),
    [(0.0, "expected a limit > 0, got 0"), (-1.0, "expected a limit > 0, got -1"),
     (float("nan"), "expected a finite number, got nan"), (True, "expected a number, got a boolean"),
     ("2", "expected a number, got a string")],
)
def test_unicycle_accel_parameters_are_checked(bad, says):
    with pytest.raises(fm.ScenarioError, match=f"^<scenario>: dynamics.accel: {says}"):
        UnicycleAccel(accel=bad)


def test_dynamics_table_of_a_scenario_file(paper, tmp_path):
    from formation.io import read_run, scenario_to_toml, write_run

    text = scenario_to_toml(paper)
    assert '[dynamics]\nmodel = "unicycle"\n' in text
    sc = fm.parse_scenario({**tomllib.loads(text), "dynamics": {"model": "unicycle-accel", "accel": 1.5}}, "a.toml")
    assert sc.dynamics == UnicycleAccel(accel=1.5) and sc.to_plant().dynamics == sc.dynamics
    # The resolved scenario keeps the model: a run folder reads back with it.
    run = fm.simulate(sc, "vr-only", duration=1.0)
    back = read_run(write_run(run, tmp_path / "run", figures=False))
    assert back.scenario is not None and back.scenario.dynamics == UnicycleAccel(accel=1.5)
    assert back.states == ("x", "y", "theta", "v", "omega")
    np.testing.assert_allclose(back.q, run.q, rtol=1e-9, atol=1e-9)  # trajectory.csv keeps 10 digits
    base = tomllib.loads(text)
    for table, says in [
        ({"model": "car"}, "dynamics.model: unknown robot model 'car'; expected one of"),
        ({"model": "bicycle", "wheel": 2}, "dynamics.wheel: unknown key; did you mean 'wheelbase'?"),
        ({"model": "unicycle", "accel": 1},
         "dynamics.accel: unknown key: the robot model 'unicycle' has no parameters"),
        ({"model": "bicycle", "steer_max": 2.0}, "dynamics.steer_max: expected an angle < 1.5708, got 2"),
        (5, "dynamics: expected a table, got a number"),
    ]:
        with pytest.raises(fm.ScenarioError, match=f"^a.toml: {re.escape(says)}"):
            fm.parse_scenario({**base, "dynamics": table}, "a.toml")
    with pytest.raises(fm.ScenarioError, match=r"dynamics: expected a robot model of formation\.dynamics"):
        dataclasses.replace(paper, dynamics="unicycle")


def test_a_supervisor_must_command_what_the_model_takes(paper):
    @dataclasses.dataclass(frozen=True)
    class Wheels(UnicycleAccel):
        inputs = ("left", "right")  # type: ignore[assignment]

    plant = dataclasses.replace(paper.to_plant(), dynamics=Wheels())
    with pytest.raises(ValueError, match=r"commands \(v, omega\) but the robot model .* takes \(left, right\)"):
        simulate_batch(plant, "proposed")


def test_run_columns_follow_the_model(paper):
    plant = dataclasses.replace(paper.with_options(duration=1.0).to_plant(), dynamics=UnicycleAccel())
    br = simulate_batch(plant, "vr-only", record=True)
    assert br.q.shape[-1] == 5 and br.u.shape[-1] == 2
    run = fm.Run(names=plant.names, t=br.t, q=br.q[:, 0], u=br.u[:, 0], mode=br.mode[:, 0], modes=br.modes,
                 states=plant.dynamics.states, inputs=plant.dynamics.inputs)
    assert list(run.to_frame().columns) == ["t", "robot", "x", "y", "theta", "v", "omega", "v_cmd", "omega_cmd", "mode"]


def test_bicycle_turns_no_tighter_than_its_steering_allows(paper):
    from formation.dynamics import Bicycle

    car = Bicycle(wheelbase=2.0, steer_max=0.5)
    u = np.array([[[2.5, 0.0], [0.0, 1.0], [2.0, 5.0], [-3.0, -5.0]]])
    c = car.clip(u, np.array([np.inf]), np.array([np.inf]))
    k = np.tan(0.5) / 2.0
    np.testing.assert_allclose(c[0, 1:, 1], [0.0, 2.0 * k, -3.0 * k])  # no turning on the spot
    # Under proposed, the followers' paths never bend tighter than the minimum radius.
    plant = dataclasses.replace(paper.with_options(duration=20.0).to_plant(), dynamics=car)
    br = simulate_batch(plant, "proposed", record=True)
    v, w = br.u[:, 0, 1:, 0], br.u[:, 0, 1:, 1]
    assert (np.abs(w) <= np.abs(v) * car.curvature_max + 1e-12).all()
    active = (np.abs(w) > 0) & np.isclose(np.abs(w), np.abs(v) * car.curvature_max, rtol=1e-12, atol=0)
    assert active.sum() > 10  # the bound is reached, not idle
    for bad in ({"wheelbase": 0.0}, {"steer_max": 2.0}, {"steer_max": True}):
        with pytest.raises(ValueError, match="expected"):
            Bicycle(**bad)
