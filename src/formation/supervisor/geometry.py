"""What every supervisor needs at one step, computed once by the simulator.

:class:`Geometry` is built by :func:`formation.sim.simulate_batch` at every
step from the poses and the velocities applied over the previous step, passed
to the supervisor, and its distances and desired places are reused by the
metrics. The helpers below index batched arrays by per-robot codes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation.collision import pairwise_distances
from formation.control.vr import vr_sliding, vr_tracking
from formation.kinematics import Array, BoolArray, IntArray, norm, vrr_point, vrr_velocity
from formation.plant import Plant

__all__ = ["Geometry", "gather", "pair_values", "select"]


@dataclass(frozen=True, eq=False)
class Geometry:
    """Quantities every supervisor needs at one step (shapes (B, N, ...)).

    Attributes
    ----------
    q : (B, N, 3) poses (the first three states of any robot model)
    p : (B, N, 2) control points
    u_prev : (B, N, 2) body velocities ``(v, omega)`` applied over the
        previous step (row 0: the reference's input; zeros at the start for
        the followers): how robots learn their neighbours' velocities
    vel : (B, N, 2) control-point velocities (reference exact, others from
        ``u_prev``)
    rho : (B, N, N) distances (eq. 7)
    thr : (B, 1) collision threshold ``2(D + d)``
    vrr, vrr_vel : (B, N, 2) each follower's VRR and its velocity
    u_vr : (B, N, 2) the VR-tracking input of every follower (row 0: the
        reference's own input)
    e, en : (B, N, 2) heading ``e(theta)`` and normal ``e_perp(theta)`` of
        every robot (the step's only evaluation of ``cos theta``, ``sin theta``)
    """

    q: Array
    p: Array
    u_prev: Array
    vel: Array
    rho: Array
    thr: Array
    vrr: Array
    vrr_vel: Array
    u_vr: Array
    e: Array
    en: Array

    @staticmethod
    def of(q: Array, u_prev: Array, plant: Plant, u_ref: Array | None = None, offset: Array | None = None
           ) -> Geometry:
        """The geometry of poses ``q`` (B, N, 3) with the previous step's velocities ``u_prev`` (B, N, 2).

        ``u_ref`` (B, 2): the reference's input over this step (default ``plant.u_ref``; with a schedule,
        :meth:`~formation.plant.Plant.reference_input`); ``offset`` (B, N, 2) every robot's ``(r, l)`` now
        (default ``plant.offset``; with formation changes, :meth:`~formation.plant.Plant.offset_at`).
        """
        u_ref = plant.u_ref if u_ref is None else u_ref
        offset = plant.offset if offset is None else offset
        q = q[..., :3]
        q_ref = q[:, 0]
        cos, sin = np.cos(q[..., 2]), np.sin(q[..., 2])
        e = np.stack([cos, sin], axis=-1)  # heading(theta)
        en = np.stack([-sin, cos], axis=-1)  # normal(theta)
        e_ref, en_ref = e[:, 0:1], en[:, 0:1]
        vel = u_prev[..., 0:1] * e
        vel[:, 0] = u_ref[:, 0:1] * e[:, 0]  # plant.reference_velocity(q_ref)
        vrr = vrr_point(q_ref[:, None, :], offset, e=e_ref, en=en_ref)
        vrr_vel = vrr_velocity(q_ref[:, None, :], u_ref[:, None, :], offset, e=e_ref, en=en_ref)
        u_vr = np.empty((*q.shape[:2], 2))
        u_vr[:, 0] = u_ref
        law = plant.control
        if law is None:
            u_vr[:, 1:] = vr_tracking(
                q[:, 1:], offset[:, 1:], q_ref[:, None, :2], vel[:, 0:1], plant.k_vr[:, None, :],
                e=e[:, 1:], en=en[:, 1:],
            )
        else:  # the sliding-mode law (docs/control.md)
            u_vr[:, 1:] = vr_sliding(
                q[:, 1:], offset[:, 1:], q_ref[:, None, :2], vel[:, 0:1], plant.k_vr[:, None, :], law.eta,
                law.layer, e=e[:, 1:], en=en[:, 1:],
            )
        return Geometry(
            q=q,
            p=q[..., :2],
            u_prev=u_prev,
            vel=vel,
            rho=pairwise_distances(q),
            thr=plant.safety[:, None],
            vrr=vrr,
            vrr_vel=vrr_vel,
            u_vr=u_vr,
            e=e,
            en=en,
        )

    def take(self, index: IntArray) -> Geometry:
        """The geometry of the scenarios ``index`` (an integer array over the batch axis)."""
        return Geometry(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def conflicts(self) -> tuple[BoolArray, BoolArray, IntArray]:
        """Collisions each follower must react to (eq. 9).

        Returns
        -------
        with_ref : bool (B, N)
            Follower ``i`` is in collision with the reference.
        any_follower : bool (B, N)
            Follower ``i`` is in collision with a higher-priority follower.
        nearest : int (B, N)
            The nearest such follower (``-1`` if none).
        """
        _B, N = self.p.shape[:2]
        idx = np.arange(N)
        higher = (idx[None, :] < idx[:, None]) & (idx[None, :] >= 1)  # j < i, j a follower
        hit = (self.rho <= self.thr[..., None]) & higher[None]
        with_ref = self.rho[:, :, 0] <= self.thr
        with_ref[:, 0] = False
        masked = np.where(hit, self.rho, np.inf)
        nearest = np.argmin(masked, axis=-1)
        any_follower = np.asarray(hit.any(axis=-1))  # (B, N): an array, not the scalar of a 1-D ``any``
        return with_ref, any_follower, np.where(any_follower, nearest, -1)

    def opening_speed(self, u: Array, other: IntArray) -> Array:
        """``d rho_i,other / dt`` if each robot ``i`` applied input ``u[:, i]``, shape (B, N).

        The other robot moves with its current velocity. Positive: moving apart.
        """
        p_o = gather(self.p, other)
        d = self.p - p_o
        n = d / np.maximum(norm(d), 1e-12)[..., None]
        vel_i = u[..., 0:1] * self.e
        return np.asarray(np.sum(n * (vel_i - gather(self.vel, other)), axis=-1))


def gather(x: Array, index: IntArray) -> Array:
    """``x[b, index[b, i]]`` for ``x`` of shape (B, N, ...) and ``index`` (B, N).

    Negative indices (no robot) read row 0; callers mask those entries.
    """
    B, N = index.shape
    flat = (np.arange(0, B * x.shape[1], x.shape[1])[:, None] + np.maximum(index, 0)).ravel()
    return np.take(x.reshape(B * x.shape[1], *x.shape[2:]), flat, axis=0).reshape(B, N, *x.shape[2:])


def select(conditions: Sequence[BoolArray], choices: Sequence[ArrayLike], default: ArrayLike) -> NDArray[Any]:
    """``np.select`` for a few conditions, without its broadcasting overhead (first match wins).

    The result has the dtype ``np.where`` gives the choices and the default
    (mode codes, masks or lengths).
    """
    out = np.where(conditions[-1], choices[-1], default)
    for cond, choice in zip(conditions[-2::-1], choices[-2::-1], strict=True):
        out = np.where(cond, choice, out)
    return out


def pair_values(m: Array, index: IntArray) -> Array:
    """``m[b, i, index[b, i]]`` for a pair matrix ``m`` (B, N, N), e.g. distances."""
    B, N = index.shape
    return m[np.arange(B)[:, None], np.arange(N)[None, :], np.maximum(index, 0)]
