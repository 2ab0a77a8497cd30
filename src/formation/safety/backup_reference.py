"""The backup filter with a turning reference: the reference's future path, exactly, and the distance to it.

A reference that turns (``omega_ref != 0``) or follows a schedule of inputs (a schedule, or waypoints) has
no matched motion a follower could keep for ever at a constant distance, so the backups are the stop
backups alone (:func:`formation.safety.backup.family` with ``matched=False``): every committed plan
ends at rest. The reference never yields, so a plan at rest must stay clear of the reference's whole
future path, which is known: its inputs are a schedule of pieces of constant ``(v, omega)``.

* :func:`reference_poses`: its poses at the next steps, piece by piece in closed form (an exact arc
  each, :func:`formation.kinematics.step`), as the simulator steps it to rounding.
* :func:`future_distance`: the smallest distance from points to its path from a step on, for ever
  (the last piece goes on without end: a ray, or its whole circle), exactly: to each straight piece
  the distance to a segment or a ray, to each arc the distance to the circle where the point's
  bearing from the centre lies within the arc's sweep, else to the arc's ends.
* :func:`turning`: whether a reference needs this (else the matched backups keep it bit-identical).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation.kinematics import Array, IntArray, step
from formation.reference_path import change_steps

__all__ = ["FuturePath", "future_distance", "future_path", "reference_poses", "turning"]


def turning(u_ref: Array, schedule: Array | None) -> bool:
    """Whether the reference turns or changes input: a schedule, or ``omega_ref != 0`` in some scenario."""
    return schedule is not None or bool(np.any(np.asarray(u_ref)[:, 1] != 0.0))


def _pieces(u0: Array, schedule: Array | None, dt: float, k0: int) -> list[tuple[int, Array]]:
    """The pieces from step ``k0`` on: ``(first step, input (B, 2))``, the last one without end."""
    out = [(k0, np.asarray(u0, dtype=float))]
    if schedule is not None and len(schedule):
        for k, row in zip(change_steps(schedule[:, 0], dt), schedule, strict=True):
            u = np.broadcast_to(np.asarray(row[1:], dtype=float), out[0][1].shape)
            if k <= k0:
                out[0] = (k0, u)
            else:
                out.append((int(k), u))
    return out


def reference_poses(q: Array, u0: Array, schedule: Array | None, dt: float, k0: int, n: int) -> Array:
    """The reference's poses at steps ``k0`` to ``k0 + n`` from its pose ``q`` (B, 3) at step ``k0``: (B, n + 1, 3).

    ``u0`` (B, 2) its input from the start, ``schedule`` (M, 3) the changes ``[t, v, omega]`` (or ``None``).
    """
    out = np.empty((q.shape[0], n + 1, 3))
    pieces = _pieces(u0, schedule, dt, k0)
    start = np.asarray(q, dtype=float)
    for j, (k, u) in enumerate(pieces):
        end = pieces[j + 1][0] if j + 1 < len(pieces) else k0 + n + 1
        lo, hi = k - k0, min(end - k0, n + 1)
        if lo > n:
            break
        m = np.arange(hi - lo, dtype=float) * dt
        out[:, lo:hi] = step(start[:, None, :], u[:, None, :], m[None, :])
        start = step(start, u, (end - k) * dt) if j + 1 < len(pieces) else start
    return out


@dataclass(frozen=True, eq=False)
class FuturePath:
    """A reference's path from a step on, as pieces: start poses ``q`` (B, P, 3), inputs ``u`` (B, P, 2) and
    lengths ``span`` (P,) [s], the last ``inf``."""

    q: Array
    u: Array
    span: Array

    def distance(self, p: Array, idx: IntArray | None = None) -> Array:
        """The smallest distance from points ``p`` (b, ..., 2) of scenarios ``idx`` (all: ``None``) to it: (b, ...)."""
        p = np.asarray(p, dtype=float)
        q, u = (self.q, self.u) if idx is None else (self.q[idx], self.u[idx])
        shape = (q.shape[0],) + (1,) * (p.ndim - 2) + q.shape[1:]
        d = _piece_distance(p[..., None, :], q.reshape(shape), u.reshape(*shape[:-1], 2), self.span)
        return np.asarray(d.min(axis=-1))


def future_path(q: Array, u0: Array, schedule: Array | None, dt: float, k0: int) -> FuturePath:
    """The reference's path from step ``k0`` on, its pose ``q`` (B, 3) there, for ever (:class:`FuturePath`)."""
    pieces = _pieces(u0, schedule, dt, k0)
    starts, inputs, spans = [], [], []
    start = np.asarray(q, dtype=float)
    for j, (k, u) in enumerate(pieces):
        span = (pieces[j + 1][0] - k) * dt if j + 1 < len(pieces) else math.inf
        starts.append(start)
        inputs.append(u)
        spans.append(span)
        if j + 1 < len(pieces):
            start = step(start, u, span)
    return FuturePath(np.stack(starts, axis=1), np.stack(inputs, axis=1), np.array(spans))


def future_distance(p: Array, q: Array, u0: Array, schedule: Array | None, dt: float, k0: int) -> Array:
    """The smallest distance from points ``p`` (B, ..., 2) to the reference's path from step ``k0`` on, for ever.

    ``q`` (B, 3) its pose at step ``k0``. Returns (B, ...).
    """
    return future_path(q, u0, schedule, dt, k0).distance(p)


def _piece_distance(p: Array, q: Array, u: Array, span: Array) -> Array:
    """Distance from ``p`` (..., 2) to the arcs of unicycles from poses ``q`` under inputs ``u`` for ``span`` s
    (``inf``: without end), broadcast together."""
    v, w = u[..., 0], u[..., 1]
    span = np.asarray(span, dtype=float)
    finite = np.isfinite(span)
    e = np.stack([np.cos(q[..., 2]), np.sin(q[..., 2])], axis=-1)
    rel = q[..., :2] - p
    # straight: no turn, or one too slight to matter over a finite piece (its arc within 1e-8 m of the chord
    # for pieces up to 1e5 m); a piece without end turns all the way round unless omega is 0
    with np.errstate(invalid="ignore"):  # 0 * inf
        straight = np.where(finite, np.abs(w * np.where(finite, span, 0.0)) < 1e-12, w == 0.0)
    # a straight piece (or a turn on the spot): the segment (ray) p0 + t v e, t in [0, span]
    vel = v[..., None] * e
    vv = np.sum(vel * vel, axis=-1)
    t = np.where(vv > 0.0, -np.sum(rel * vel, axis=-1) / np.where(vv > 0.0, vv, 1.0), 0.0)
    t = np.clip(t, 0.0, span)
    line = np.hypot(rel[..., 0] + t * vel[..., 0], rel[..., 1] + t * vel[..., 1])
    # an arc: centre c = p0 + (v / w) e(theta + pi / 2), radius |v / w|, bearing phi0 + w t
    ws = np.where(straight, 1.0, w)
    c = q[..., :2] + (v / ws)[..., None] * np.stack([-e[..., 1], e[..., 0]], axis=-1)
    rho = np.abs(v / ws)
    phi0 = np.arctan2(q[..., 1] - c[..., 1], q[..., 0] - c[..., 0])
    d = p - c
    r = np.hypot(d[..., 0], d[..., 1])
    with np.errstate(invalid="ignore"):  # 0 * inf: a straight piece without end, decided above
        sweep = np.abs(w) * span
    # the point's bearing from the centre, measured from phi0 in the sense of the turn, within [0, 2 pi)
    phi = np.mod(np.sign(ws) * (np.arctan2(d[..., 1], d[..., 0]) - phi0), 2.0 * math.pi)
    within = (phi <= sweep) | (sweep >= 2.0 * math.pi) | (r == 0.0)
    end = step(q, u, np.where(finite, span, 0.0))
    ends = np.minimum(np.hypot(rel[..., 0], rel[..., 1]), np.hypot(end[..., 0] - p[..., 0], end[..., 1] - p[..., 1]))
    arc = np.where(within, np.abs(r - rho), ends)
    return np.asarray(np.where(straight, line, arc))
