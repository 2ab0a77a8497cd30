"""Observations and rewards of the learners, from one step's :class:`~formation.supervisor.geometry.Geometry`.

An observation is a flat float64 vector in the learner's body frame
(``x`` along its heading, ``y`` to its left), ``docs/envs.md`` lists it:

=========  ==================================================================
entries    what
=========  ==================================================================
0, 1       its VR target (its VRR, its place) minus its control point [m]
2          the VR's heading (the reference's) minus its own, in [-pi, pi) [rad]
3, 4       the VR target's velocity [m/s]
5, 6       its own ``(v, omega)`` over the last step [m/s, rad/s]
7 + 5s ..  neighbour slot ``s`` (nearest first): present (1 or 0), relative
           position [m] and relative velocity [m/s] of that robot's control
           point; zeros when absent (fewer robots within ``radius``)
=========  ==================================================================
"""

from __future__ import annotations

import numpy as np

from formation.envs.config import RewardWeights
from formation.kinematics import Array, BoolArray, IntArray, angle_between, norm
from formation.plant import Plant
from formation.supervisor.geometry import Geometry

__all__ = ["OWN", "SLOT", "learner_facts", "obs_size", "observe", "step_terms"]

#: Entries of an observation about the learner itself, and per neighbour slot.
OWN, SLOT = 7, 5


def obs_size(slots: int) -> int:
    """Length of an observation with ``slots`` neighbour slots."""
    return OWN + SLOT * slots


def _body(v: Array, e: Array, en: Array) -> Array:
    """Planar vectors ``v`` (..., 2) in the frame of headings ``e``, normals ``en`` (broadcast)."""
    return np.stack([np.sum(v * e, axis=-1), np.sum(v * en, axis=-1)], axis=-1)


def observe(g: Geometry, learners: IntArray, radius: float, slots: int) -> Array:
    """The observations (B, L, :func:`obs_size`) of robots ``learners`` (L,) at the geometry ``g``."""
    B, N = g.p.shape[:2]
    L = len(learners)
    e, en = g.e[:, learners], g.en[:, learners]  # (B, L, 2)
    out = np.zeros((B, L, obs_size(slots)))
    out[..., 0:2] = _body(g.vrr[:, learners] - g.p[:, learners], e, en)
    out[..., 2] = angle_between(g.q[:, 0:1, 2], g.q[:, learners, 2])
    out[..., 3:5] = _body(g.vrr_vel[:, learners], e, en)
    out[..., 5:7] = g.u_prev[:, learners]
    if slots == 0 or N == 1:
        return out
    dist = g.rho[:, learners, :].copy()  # (B, L, N)
    dist[:, np.arange(L), learners] = np.inf  # not its own neighbour
    dist[dist > radius] = np.inf
    order = np.argsort(dist, axis=-1, kind="stable")[..., :slots]  # nearest first, ties by priority
    near = np.take_along_axis(dist, order, axis=-1)
    present = np.isfinite(near)  # (B, L, n)
    b = np.arange(B)[:, None, None]
    rel_p = g.p[b, order] - g.p[:, learners, None]
    rel_v = g.vel[b, order] - g.vel[:, learners, None]
    n = order.shape[-1]
    block = np.concatenate([present[..., None].astype(float), _body(rel_p, e[:, :, None], en[:, :, None]),
                            _body(rel_v, e[:, :, None], en[:, :, None])], axis=-1)
    block[~present] = 0.0
    out[..., OWN:OWN + SLOT * n] = block.reshape(B, L, SLOT * n)
    return out


def step_terms(g1: Geometry, u: Array, plant: Plant, learners: IntArray, w: RewardWeights
               ) -> tuple[Array, BoolArray, BoolArray]:
    """Rewards (R, L), learners' contacts (R, L) and any contact (R,) of a step.

    ``g1`` is the geometry after the step, ``u`` (R, N, 2) the commands
    applied over it (``docs/envs.md``, "Rewards").
    """
    dt = plant.dt
    rho = g1.rho.copy()
    N = rho.shape[1]
    rho[:, np.arange(N), np.arange(N)] = np.inf
    touch = rho < 2.0 * plant.D[:, None, None]
    contact = np.asarray(touch[:, learners].any(axis=-1))
    error = norm(g1.p[:, learners] - g1.vrr[:, learners])
    effort = np.sum(u[:, learners] ** 2, axis=-1)
    reward = -(w.error * error * dt + w.contact * contact + w.effort * effort * dt)
    return reward, contact, np.asarray(touch.any(axis=(1, 2)))


def learner_facts(g: Geometry, learners: IntArray) -> tuple[Array, Array]:
    """Formation error (B, L) and distance to the nearest other robot (B, L) of the learners at ``g``."""
    rho = g.rho[:, learners].copy()
    rho[:, np.arange(len(learners)), learners] = np.inf
    return norm(g.p[:, learners] - g.vrr[:, learners]), rho.min(axis=-1)
