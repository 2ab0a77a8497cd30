"""The start certificate's short cuts give :func:`certify_start`'s results exactly.

:func:`formation.safety.start_bound.surely_certified` settles starts without
rolling out their backups, and the certificate rolls out a few scenarios at
a time: ``start_status`` must give the words of the full computation, and
the chunks its arrays to the last bit, over random starts that include pairs
closer than ``s`` and in contact, under the three robot models the backups
cover.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import formation as fm
from formation.dynamics import UnicycleAccel
from formation.safety import DEFAULT_BACKUP, BackupParams, certify_start, start_status
from formation.safety.backup import family, model_rates, rollout, turn_limit
from formation.safety.certificate import _chain, status_words
from formation.safety.start_bound import backup_stray, surely_certified
from formation.sampling import random_starts
from formation.sim import start_of

MODELS = ("unbounded", "limits", "accel", "slow")


def _plant(rows: list[tuple[float, ...]], model: str) -> fm.Plant:
    """Three robots per row ``(x, y, theta, v_ref, xF1, yF1, thF1, xF2, yF2, thF2)``."""
    B = len(rows)
    a = np.asarray(rows, dtype=float)
    base = fm.load_scenario("paper").with_options(duration=1.0, dt=0.01).to_plant().take(np.zeros(B, dtype=np.int64))
    q0 = np.stack([a[:, 0:3], a[:, 4:7], a[:, 7:10]], axis=1)
    u_ref = np.stack([a[:, 3], np.zeros(B)], axis=1)
    plant = dataclasses.replace(base, q0=q0, u_ref=u_ref)
    if model == "unbounded":
        return plant
    # "slow": v_max below most references' speeds, so that no backup is valid (infeasible, however far apart).
    plant = dataclasses.replace(plant, v_max=np.full(B, 2.0 if model == "slow" else 5.0), omega_max=np.full(B, 2.0))
    return plant if model != "accel" else dataclasses.replace(plant, dynamics=UnicycleAccel(accel=2.0, alpha=4.0))


angles = st.floats(-math.pi, math.pi)


@st.composite
def start_rows(draw: st.DrawFn) -> list[tuple[float, ...]]:
    """1-4 starts: followers 0-40 m from the reference and from each other (in contact, within s, or clear)."""
    rows = []
    for _ in range(draw(st.integers(1, 4))):
        x, y, th = draw(st.floats(-60, 60)), draw(st.floats(-60, 60)), draw(angles)
        v_ref = draw(st.sampled_from([2.5, 2.5, 1.0, 4.0, 0.0]))
        poses = []
        cx, cy = x, y
        for _ in range(2):
            r, phi = draw(st.one_of(st.floats(0.0, 15.0), st.floats(5.5, 9.0), st.floats(9.0, 40.0))), draw(angles)
            cx, cy = cx + r * math.cos(phi), cy + r * math.sin(phi)  # F1 from R, F2 from F1
            heading = draw(st.one_of(angles, st.sampled_from([th, th + math.pi])))  # matched headings too
            poses.append((cx, cy, heading))
        rows.append((x, y, th, v_ref, *poses[0], *poses[1]))
    return rows


@settings(max_examples=60, deadline=None)
@given(start_rows(), st.sampled_from(MODELS))
def test_start_status_is_the_certificates(rows, model):
    plant = _plant(rows, model)
    cert = certify_start(plant)
    assert list(start_status(plant)) == list(status_words(cert.infeasible, cert.lowered))
    sure = surely_certified(plant)
    off = ~np.eye(plant.N, dtype=bool)
    s = DEFAULT_BACKUP.barrier(plant.D)
    assert (cert.barrier[sure][:, off] == s[sure, None]).all()


@settings(max_examples=30, deadline=None)
@given(start_rows(), st.sampled_from(MODELS))
def test_the_bound_holds_along_every_backup(rows, model):
    """``E_ib`` bounds how far each rolled-out backup strays from its line; speed and validity are the rollouts'."""
    plant = _plant(rows, model)
    K = DEFAULT_BACKUP.steps(plant)
    accel, alpha = model_rates(plant.dynamics)
    W = turn_limit(plant.omega_max, plant.dt)
    fam = family(plant.q0[:, 0, 2], plant.u_ref[:, 0], plant.v_max, DEFAULT_BACKUP)
    vel = plant.initial_velocity()
    tk = plant.dt * np.arange(K + 1)
    e_r = np.stack([np.cos(plant.q0[:, 0, 2]), np.sin(plant.q0[:, 0, 2])], axis=-1)
    E_all, fast_all, valid_all = backup_stray(plant, fam, K, slice(None))  # (B, N - 1, c)
    for i in range(1, plant.N):
        r = rollout(plant.q0[:, i], vel[:, i], fam, K, plant.dt, W, plant.v_max, accel, alpha)
        line = plant.q0[:, i, None, :2] + tk[None, :, None] * (plant.u_ref[:, 0, None] * e_r)[:, None, :]
        for j in range(fam.heading.shape[1]):
            E, fast, valid = E_all[:, i - 1, j], fast_all[:, i - 1, j], valid_all[:, i - 1, j]
            np.testing.assert_array_equal(valid, r.valid[:, j])
            np.testing.assert_array_equal(fast, r.vb[:, j])
            stray = np.hypot(*np.moveaxis(r.p[:, j] - line, -1, 0)).max(axis=1)
            assert (stray[valid] <= E[valid] + 1e-9).all(), (i, j, stray - E)


def test_the_bound_at_its_edge():
    """Followers matched and in line behind the reference, their turning backups cut off by a short horizon.

    Then the chain's plan strays by nothing and its clearance is ``d - (v_ref + v_ref) dt / 2``: the bound
    ``d - (2 v_ref + v_ref) dt / 2`` (the largest speed of a backup is ``2 v_ref``) is within ``v_ref dt / 2``
    of it, and starts on a fine grid of distances across ``s`` must get the certificate's words.
    """
    params = BackupParams(horizon=0.015)  # K = 2: a turn by pi (2 steps) is never matched in time
    d = DEFAULT_BACKUP.barrier(np.array([3.0]))[0] + np.linspace(-0.1, 0.1, 81)
    rows = [(0.0, 0.0, 0.0, 2.5, -x, 0.0, 0.0, -x - 60.0, 0.0, 0.0) for x in d]
    plant = _plant(rows, "unbounded")
    cert = certify_start(plant, params)
    words = status_words(cert.infeasible, cert.lowered)
    assert list(start_status(plant, params)) == list(words)
    sure = surely_certified(plant, params)
    assert sure.any() and (words[sure] == "certified").all() and (words == "lowered").any()


def test_random_paper_starts_are_settled_without_rollouts():
    base = fm.load_scenario("paper").with_options(duration=1.0, dt=0.01)
    plant = random_starts(base, 300, np.random.default_rng(5))
    sure = surely_certified(plant)
    assert sure.mean() > 0.9  # the short cut is taken for nearly every start
    cert = certify_start(plant)
    assert list(start_status(plant)) == list(status_words(cert.infeasible, cert.lowered))
    assert not sure[cert.lowered].any() and cert.lowered.any()
    # A backup filter's words are read from its initial state: the same.
    sup = fm.get_supervisor("vr-only+backup")
    limited = dataclasses.replace(plant.take(np.arange(40)), v_max=np.full(40, 5.0), omega_max=np.full(40, 2.0))
    assert list(start_of(limited, sup, sup.init(limited))) == list(start_of(limited, sup))


def test_chunks_give_the_whole_batchs_values_to_the_last_bit():
    rows = [(0.0, 0.0, 0.3, v, 4.0 + k, -7.0, h, -9.0, 3.0 * k, -h) for k, (v, h) in
            enumerate([(2.5, 0.3), (0.0, 1.0), (1.0, 0.3 + math.pi), (4.0, -2.0), (2.5, 3.0)])]
    for model in MODELS:
        plant = _plant(rows, model)
        K = DEFAULT_BACKUP.steps(plant)
        out = []
        for chunk in (None, 1, 2):
            plans = tuple(np.zeros(shape) for shape in [(5, 3, K + 1, 2), (5, 3, K, 2), (5, 3), (5, 3), (5, 3)])
            out.append([_chain(plant, DEFAULT_BACKUP, K, plans, chunk)[0].tobytes(), *(a.tobytes() for a in plans)])
        cert = certify_start(plant)
        whole = [cert.barrier, cert.plan_p, cert.plan_u, cert.plan_vb, cert.plan_b.astype(float), cert.plan_vm]
        assert out[0] == out[1] == out[2] == [a.tobytes() for a in whole]


def test_many_robots_the_bound_is_the_certificates():
    """Lattices of 12 and 40 robots from random starts (with limits, too): what the bound settles is certified."""
    seen: set[bool] = set()
    for F, model in ((11, None), (11, "limits"), (39, None)):
        side = math.ceil(math.sqrt(F))
        sc = fm.Scenario(
            reference=fm.ReferenceSpec(pose=(0.0, 0.0, 0.0), velocity=(2.0, 0.0)),
            followers=tuple(fm.FollowerSpec(f"F{k + 1}", (-15.0 * (k + 1), 0.0, 0.0),
                                            (12.0 * (k % side - side // 2), 12.0 * (k // side + 1)))
                            for k in range(F)),
            sim=fm.SimParams(duration=1.0, dt=0.01),
        )
        plant = random_starts(sc, 6, np.random.default_rng(F), radius=(10.0, 30.0 + 2.0 * F))
        if model == "limits":
            plant = dataclasses.replace(plant, v_max=np.full(6, 5.0), omega_max=np.full(6, 2.0))
        sure = surely_certified(plant)
        cert = certify_start(plant)
        assert list(start_status(plant)) == list(status_words(cert.infeasible, cert.lowered))
        off = ~np.eye(plant.N, dtype=bool)
        assert (cert.barrier[sure][:, off] == DEFAULT_BACKUP.barrier(plant.D)[sure, None]).all(), (F, model)
        seen.update(sure.tolist())
    assert seen == {True, False}  # both sides of the bound taken
