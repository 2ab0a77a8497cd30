"""The backup filter (``formation.safety.BackupFilter``, ``"<name>+backup"``): certified under limits.

Part 2 of the safety issue: actuator limits ``v_max = 5``, ``omega_max = 2``
and the ``unicycle-accel`` model (2 m/s^2, 4 rad/s^2). The certificate is
``rho_ij(t) >= s_ij(0)`` at every instant, with ``s_ij(0) = min(s, what the
backups chosen at the start keep)`` (``docs/safety.md``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from formation.dynamics import Bicycle, Unicycle, UnicycleAccel
from formation.kinematics import step
from formation.safety import (
    DEFAULT_BACKUP,
    BackupFilter,
    BackupParams,
    certify_start,
    wrapped_names,
)
from formation.safety.backup import antiderivative, family, rollout, speed_profile, turn_profile
from formation.sampling import random_starts
from formation.sim import simulate_batch
from formation.supervisor.base import supervisor_class
from formation.supervisor.vr_only import VROnly

ACCEL = UnicycleAccel(accel=2.0, alpha=4.0)


def limited(plant: fm.Plant, v_max: float = 5.0, omega_max: float = 2.0, dynamics=None) -> fm.Plant:
    plant = dataclasses.replace(plant, v_max=np.full(plant.B, v_max), omega_max=np.full(plant.B, omega_max))
    return plant if dynamics is None else dataclasses.replace(plant, dynamics=dynamics)


def paper_starts(n: int, seed: int, duration: float) -> fm.Plant:
    base = dataclasses.replace(fm.load_scenario("paper"), gains=fm.Gains()).with_options(duration=duration, dt=0.01)
    return random_starts(base, n, np.random.default_rng(seed), radius=(10.0, 40.0))


class Probe:
    """Measures at every step: the certificate's slack, inside the steps too, and the commands."""

    def __init__(self, sup, samples: int = 5) -> None:
        self.sup, self.samples = sup, samples
        self.name, self.modes, self.inputs = sup.name, sup.modes, sup.inputs

    def init(self, plant):
        st0 = self.sup.init(plant)
        self.b0 = np.where(np.isfinite(st0.barrier0), st0.barrier0, 0.0)
        self.iu = np.triu_indices(plant.N, 1)
        self.slack = np.full(plant.B, np.inf)
        self.between = np.full(plant.B, np.inf)
        self.worst_limit = 0.0  # largest excess of a filtered command over the limits
        self.worst_ramp = 0.0  # largest excess of a velocity change over accel dt, alpha dt
        self.first = st0
        return st0

    def step(self, t, g, state, plant):
        gap = (g.rho - self.b0)[:, self.iu[0], self.iu[1]]
        np.minimum(self.slack, gap.min(axis=1), out=self.slack)
        u, new = self.sup.step(t, g, state, plant)
        self.last = new
        f = new.stage[:, 1:] != 0
        if f.any():
            over = np.maximum(np.abs(u[:, 1:, 0]) - plant.v_max[:, None],
                              np.abs(u[:, 1:, 1]) - plant.omega_max[:, None])
            self.worst_limit = max(self.worst_limit, float(over[f].max()))
        dyn = plant.dynamics
        x = g.q if dyn.states == Unicycle.states else np.concatenate([g.q, g.u_prev], axis=-1)
        vel = dyn.velocity(x, dyn.clip(u, plant.v_max, plant.omega_max), plant.dt)
        if isinstance(dyn, UnicycleAccel):
            dv = np.abs(vel[:, 1:] - g.u_prev[:, 1:]) - np.array([dyn.accel, dyn.alpha]) * plant.dt
            self.worst_ramp = max(self.worst_ramp, float(dv.max()))
        if self.samples and t < plant.steps * plant.dt - 0.5 * plant.dt:
            tau = plant.dt * np.arange(1, self.samples + 1) / (self.samples + 1)
            p = step(g.q[None], vel[None], tau[:, None, None])
            d = p[:, :, self.iu[0], :2] - p[:, :, self.iu[1], :2]
            gap = np.hypot(d[..., 0], d[..., 1]) - self.b0[None, :, self.iu[0], self.iu[1]]
            np.minimum(self.between, gap.min(axis=(0, 2)), out=self.between)
        return u, new


# -- profiles and rollouts -------------------------------------------------------------------------


@settings(max_examples=80, deadline=None)
@given(st.floats(-2, 2), st.floats(-4, 4), st.sampled_from([0.5, 2.0, 8.0]), st.sampled_from([1.0, 4.0, math.inf]))
def test_turn_profile_turns_exactly_within_its_rates(w0, delta, W, alpha):
    T, V = turn_profile(np.array(max(-W, min(W, w0))), np.array(delta), np.array(W), alpha)
    assert np.all(np.diff(T) >= -1e-12) and T[0] == 0.0 and V[-1] == 0.0
    assert np.all(np.abs(V) <= W * (1 + 1e-12))
    L = np.diff(T)
    if math.isfinite(alpha):  # (the unicycle's rates are unbounded: jumps)
        slope = np.abs(np.diff(V))[L > 1e-12] / L[L > 1e-12]
        assert np.all(slope <= alpha * (1 + 1e-9))
    big = T[-1] + 1.0
    np.testing.assert_allclose(antiderivative(T, V, np.array([big]))[0], delta, atol=1e-9)


@pytest.mark.parametrize("dyn", [Unicycle(), ACCEL], ids=["unicycle", "unicycle-accel"])
def test_backups_respect_the_limits_and_are_realised_exactly(dyn):
    """Every backup's commands are within v_max, omega_max and the ramps; the model realises them exactly."""
    rng = np.random.default_rng(0)
    b, dt, n = 40, 0.01, 330
    q = np.column_stack([rng.uniform(-20, 20, (b, 2)), rng.uniform(-np.pi, np.pi, b)])
    vel = np.column_stack([rng.uniform(-5, 5, b), rng.uniform(-2, 2, b)])
    v_max, W = np.full(b, 5.0), np.full(b, 2.0)
    fam = family(rng.uniform(-np.pi, np.pi, b), np.full(b, 2.5), v_max, DEFAULT_BACKUP)
    accel, alpha = (math.inf, math.inf) if isinstance(dyn, Unicycle) else (dyn.accel, dyn.alpha)
    r = rollout(q, vel, fam, n, dt, W, v_max, accel, alpha)
    u = r.u
    assert np.abs(u[..., 0]).max() <= 5.0 + 1e-12 and np.abs(u[..., 1]).max() <= 2.0 + 1e-12
    if isinstance(dyn, UnicycleAccel):
        prev = np.concatenate([np.broadcast_to(vel[:, None, None, :], (b, u.shape[1], 1, 2)), u], axis=2)
        jump = np.abs(np.diff(prev, axis=2))
        assert jump[..., 0].max() <= dyn.accel * dt * (1 + 1e-9) and jump[..., 1].max() <= dyn.alpha * dt * (1 + 1e-9)
    assert r.valid.any(axis=1).all() and r.valid.mean() > 0.6  # (some need more than the horizon to ramp)
    # Matched at the end: heading theta_r or theta_r + pi, speed +-v_ref, no turn.
    last = u[:, :, -1]
    ok = r.valid
    np.testing.assert_allclose(last[..., 1][ok], 0.0, atol=1e-12)
    np.testing.assert_allclose(last[..., 0][ok], fam.v_match[ok], atol=1e-9)
    # The simulator's own step with these commands gives the rollout's positions.
    x = np.broadcast_to(q[:, None, :], (b, u.shape[1], 3)).copy()
    if isinstance(dyn, UnicycleAccel):
        x = np.concatenate([x, np.broadcast_to(vel[:, None, :], (b, u.shape[1], 2))], axis=-1)
    X = np.concatenate([np.zeros((1, *x.shape[1:])), x], axis=0)  # row 0 of a batch is the reference: move it out
    X = np.moveaxis(X, 0, 1)  # (c, 1 + b, S): batch over backups, robots = scenarios
    big = np.full(X.shape[0], 1e9)
    for k in range(n):
        Uk = np.concatenate([np.zeros((X.shape[0], 1, 2)), np.moveaxis(u[:, :, k], 0, 1)], axis=1)
        X = dyn.step(X, dyn.clip(Uk, big, big), dt)
    got = np.moveaxis(X[:, 1:, :2], 0, 1)
    np.testing.assert_allclose(got, r.p[:, :, -1], atol=1e-9)
    heading = np.moveaxis(X[:, 1:, 2], 0, 1)
    d = (heading - fam.heading + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d[ok]).max() < 1e-9


def test_speed_profile_shape():
    T, V = speed_profile(np.array(0.0), np.array(5.0), np.array(2.5), np.array(1.0), 2.0)
    np.testing.assert_allclose(T, [0.0, 2.5, 2.5, 3.75], rtol=1e-8)
    np.testing.assert_allclose(V, [0.0, 5.0, 5.0, 2.5])


# -- the certificate in closed loop -----------------------------------------------------------------


def _check_run(plant, label):
    probe = Probe(BackupFilter("proposed"))
    br = simulate_batch(plant, probe)
    st_ = probe.last
    s = 2 * plant.D[0] + 1.0
    iu = probe.iu
    b0 = st_.barrier0[:, iu[0], iu[1]]
    assert (b0 <= s + 1e-12).all(), label
    assert probe.slack.min() >= -1e-9, (label, probe.slack.min())  # every step, every pair: rho_ij(k) >= s_ij(0)
    assert probe.between.min() >= -1e-9, (label, probe.between.min())  # and inside the steps
    assert st_.unmet_steps.sum() == 0, label
    assert probe.worst_limit <= 1e-12 and probe.worst_ramp <= 1e-12, label
    assert st_.interventions.sum() > 0, label  # the filter had work to do
    assert not st_.infeasible.any(), label
    return br, probe


def test_certificate_under_actuator_limits():
    plant = limited(paper_starts(16, seed=21, duration=15.0))
    _check_run(plant, "limits, 16 starts, 15 s")


def test_certificate_under_acceleration_limits():
    plant = limited(paper_starts(12, seed=22, duration=15.0), dynamics=ACCEL)
    _check_run(plant, "unicycle-accel, 12 starts, 15 s")


def test_lowered_barrier_for_a_start_closer_than_s():
    sc = _one_follower((6.5, 0.5, 0.0))
    plant = limited(sc.to_plant())
    cert = certify_start(plant)
    assert cert.lowered[0] and not cert.infeasible[0]
    assert 2 * plant.D[0] <= cert.barrier[0, 0, 1] <= 6.5
    probe = Probe(BackupFilter("vr-only"))
    simulate_batch(plant, probe)
    assert probe.slack.min() >= -1e-9 and probe.between.min() >= -1e-9


# -- infeasible starts ------------------------------------------------------------------------------


def _one_follower(pose, offset=(10.0, 10.0), duration=4.0) -> fm.Scenario:
    return fm.Scenario(
        reference=fm.ReferenceSpec(pose=(0.0, 0.0, 0.0), velocity=(2.5, 0.0)),
        followers=(fm.FollowerSpec("F1", pose, offset),), sim=fm.SimParams(duration=duration, dt=0.01),
    )


def test_infeasible_start_is_detected():
    """A follower just in front of the reference, facing it, at rest with bounded acceleration: contact is unavoidable.

    Straight back at 2 m/s^2 from rest, the gap shrinks by 2.5 t - t^2, 1.5625 m at t = 1.25 s: from 7 m the
    centres come within 5.44 m < 2D = 6 m, and turning away first is slower. The certificate says so at t = 0,
    and the run is counted apart, not hidden.
    """
    sc = _one_follower((7.0, 0.0, math.pi))
    plant = limited(sc.to_plant(), dynamics=ACCEL)
    cert = certify_start(plant)
    assert cert.infeasible[0] and cert.barrier[0, 0, 1] < 2 * plant.D[0]
    sup = BackupFilter("vr-only")
    state = sup.init(plant)
    assert state.infeasible[0] and state.lowered[0]
    # Brute force over constant commands: every one of them touches.
    worst = np.inf
    for v in np.linspace(-5, 5, 11):
        for w in np.linspace(-2, 2, 9):
            p = plant
            x = p.dynamics.initial(p.q0, p.u_ref)
            best = np.inf
            for _ in range(300):
                u = np.array([[[2.5, 0.0], [v, w]]])
                x = p.dynamics.step(x, p.dynamics.clip(u, p.v_max, p.omega_max), p.dt)
                best = min(best, float(np.hypot(*(x[0, 0, :2] - x[0, 1, :2]))))
            worst = min(worst, -best)
    assert -worst < 2 * plant.D[0]  # even the best constant command comes closer than 2D
    # The same start under the kinematic unicycle (v_max = 5 > v_ref: it can back away at once) is certified,
    # at a lowered barrier.
    kin = certify_start(limited(sc.to_plant()))
    assert not kin.infeasible[0] and kin.lowered[0]
    # With v_max below the reference's speed it cannot get away either.
    slow = certify_start(limited(sc.to_plant(), v_max=2.0))
    assert slow.infeasible[0]


def test_infeasible_starts_in_a_batch_are_flagged_per_scenario():
    plant = limited(paper_starts(6, seed=3, duration=1.0), dynamics=ACCEL)
    q0 = plant.q0.copy()
    q0[2, 1] = [q0[2, 0, 0] + 6.8, q0[2, 0, 1], math.pi]  # scenario 2: F1 in front of the reference, facing it
    plant = dataclasses.replace(plant, q0=q0)
    cert = certify_start(plant)
    assert cert.infeasible[2] and cert.infeasible.sum() == 1


# -- names, parameters, what is refused ---------------------------------------------------------------


def test_names_and_parameters():
    sup = fm.get_supervisor("proposed+backup")
    assert isinstance(sup, BackupFilter) and sup.name == "proposed+backup" and sup.params == DEFAULT_BACKUP
    assert supervisor_class("vr-only+backup") is BackupFilter
    assert "proposed+backup" in wrapped_names()
    assert fm.get_supervisor("vr-only+backup", BackupParams(margin=2.0)).params.margin == 2.0
    for bad in ({"margin": -1.0}, {"horizon": 0.0}, {"offsets": ()}, {"tol": 0.0}, {"L": 0.0}, {"smooth": 1},
                {"push": -1.0}, {"escape_after": 0.0}, {"retry_every": 0}, {"retry_after": 1.5}):
        with pytest.raises(ValueError):
            BackupParams(**bad)
    with pytest.raises(TypeError):
        BackupFilter("proposed", {"margin": 1.0})  # type: ignore[arg-type]
    plant = limited(paper_starts(2, seed=1, duration=1.0))
    # The documented horizon (docs/scenarios.md): pi / omega_max + 3 omega_max / alpha + 0.15 s, in steps rounded up.
    assert BackupParams().steps(plant) == math.ceil((math.pi / 2.0 + 0.15) / 0.01)
    horizon = math.pi / 2.0 + 3.0 * 2.0 / ACCEL.alpha + 0.15
    assert BackupParams().steps(dataclasses.replace(plant, dynamics=ACCEL)) == math.ceil(horizon / 0.01)


BACKUP_FILE = """name = "backup-table"
[supervisor]
name = "vr-only+backup"
[supervisor.backup]
margin = 2.0
offsets = [0.0, 1.0]
smooth = false
[robot]
v_max = 5.0
omega_max = 2.0
[sim]
duration = 2.0
[reference]
pose = [0.0, 0.0, 0.0]
velocity = [2.5, 0.0]
[[follower]]
name = "F1"
pose = [-20.0, 0.0, 0.0]
offset = [10.0, 10.0]
"""


def test_backup_table_in_a_scenario_file(tmp_path):
    """``[supervisor.backup]`` is declared like every table: read, applied, written back, refused in one line."""
    import subprocess
    import sys

    path = tmp_path / "s.toml"
    path.write_text(BACKUP_FILE)
    sc = fm.load_scenario(str(path))
    want = BackupParams(margin=2.0, offsets=(0.0, 1.0), smooth=False)
    assert dict(sc.supervisor_params) == {"backup": want}
    sup = sc.make_supervisor()
    assert isinstance(sup, BackupFilter) and sup.params == want
    by_hand = fm.simulate(sc, BackupFilter("vr-only", want))
    from_file = fm.simulate(sc)
    assert np.array_equal(by_hand.q, from_file.q) and from_file.supervisor == "vr-only+backup"
    out = subprocess.run([sys.executable, "-m", "formation", "run", str(path), "--out", str(tmp_path / "run"),
                          "--no-figures"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    again = fm.load_scenario(str(tmp_path / "run" / "scenario.toml"))
    assert again.supervisor_params == sc.supervisor_params
    for bad, words in (("smooth = false", "supervisor.backup.smooth = 1"), ("offsets = [0.0, 1.0]", "offsets = []"),
                       ("margin = 2.0", "margin = -1.0")):
        path.write_text(BACKUP_FILE.replace(bad, words.replace("supervisor.backup.", "")))
        out = subprocess.run([sys.executable, "-m", "formation", "check", str(path)], capture_output=True, text=True)
        key = words.split(" = ")[0].replace("supervisor.backup.", "")
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
        assert f"supervisor.backup.{key}" in out.stderr and str(path) in out.stderr


def test_refuses_what_it_does_not_cover():
    plant = limited(paper_starts(2, seed=1, duration=1.0))
    turning = BackupFilter(VROnly()).init(dataclasses.replace(plant, u_ref=plant.u_ref + np.array([0.0, 0.1])))
    assert turning.plan_b.max() == 0  # a turning reference is covered: the stop backup, the family's only one
    with pytest.raises(ValueError, match="bicycle"):
        BackupFilter(VROnly()).init(dataclasses.replace(plant, dynamics=Bicycle()))


def test_nominal_untouched_when_nothing_comes_close():
    plant = limited(paper_starts(10, seed=11, duration=6.0))
    br_raw = simulate_batch(plant, VROnly(), record=True)
    probe = Probe(BackupFilter(VROnly()), samples=0)
    br = simulate_batch(plant, probe, record=True)
    never = probe.last.interventions.sum(axis=1) == 0
    assert never.sum() >= 2 and (~never).sum() >= 2
    assert np.array_equal(br.q[:, never], br_raw.q[:, never]) and np.array_equal(br.u[:, never], br_raw.u[:, never])


def test_paper_run_is_proposed_bit_for_bit(paper):
    a = fm.simulate(paper, "proposed")
    b = fm.simulate(paper, "proposed+backup")  # no limits: the backups turn by pi in 2 steps
    assert np.array_equal(a.q, b.q) and np.array_equal(a.u, b.u) and b.summary["interventions"] == 0
    assert b.events == a.events
    assert [e["case"] for e in b.events if e["event"] == "switch-to-ll"] == [3, 2, 1]  # the paper's order (Section 5)
