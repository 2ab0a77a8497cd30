"""The reference's input over time: a constant ``(v, omega)``, or a schedule of changes.

A scenario's ``[reference] schedule = [[t, v, omega], ...]`` changes the
reference's input at times ``t`` (increasing, > 0): from the first step at or
after ``t`` it drives ``(v, omega)``, until the next change. Its path is then a
chain of straight and circular pieces, each the exact arc of eq. 1 over its
steps. Pure functions over arrays; :class:`formation.plant.Plant` holds the
schedule as an ``(M, 3)`` array shared by its batch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, IntArray, step

__all__ = ["change_steps", "input_at", "pieces", "same_schedule"]


def change_steps(times: ArrayLike, dt: float) -> IntArray:
    """The step from which each change applies: the first ``k`` with ``k dt >= t`` (to 1e-9 of a step)."""
    return np.ceil(np.asarray(times, dtype=float) / dt - 1e-9).astype(np.int64)


def input_at(u0: Array, schedule: Array | None, dt: float, k: ArrayLike) -> Array:
    """The reference's input (B, 2) over step ``k`` (an int, or one per scenario (B,)).

    ``u0`` (B, 2) the input from the start, ``schedule`` (M, 3) the changes
    ``[t, v, omega]`` (``None``: none).
    """
    if schedule is None or not len(schedule):
        return u0
    at = np.searchsorted(change_steps(schedule[:, 0], dt), np.asarray(k), side="right") - 1  # last change so far
    out = np.array(u0, dtype=float, copy=True)
    chosen = schedule[np.maximum(at, 0), 1:]
    return np.asarray(np.where(np.asarray(at)[..., None] >= 0, chosen, out))


def pieces(pose: ArrayLike, u0: ArrayLike, schedule: Array | None, dt: float, steps: int
           ) -> list[tuple[float, float, Array, Array]]:
    """The reference's path over ``steps`` steps as pieces ``(t0, span, pose at t0, input)``.

    ``pose`` (..., 3) and ``u0`` (..., 2), one per scenario or one alone: each piece's pose and input have
    that leading shape. One piece without a schedule; a change after the run's end adds none.
    """
    q = np.asarray(pose, dtype=float)
    u = np.asarray(u0, dtype=float)
    ks = [0]
    us = [u]
    if schedule is not None and len(schedule):
        for k, row in zip(change_steps(schedule[:, 0], dt), schedule, strict=True):
            if k < steps:
                ks.append(int(k))
                us.append(np.broadcast_to(np.asarray(row[1:], dtype=float), u.shape))
    ks.append(steps)
    out = []
    for j in range(len(us)):
        span = (ks[j + 1] - ks[j]) * dt
        if span > 0.0:
            out.append((ks[j] * dt, span, q, us[j]))
        q = step(q, us[j], span) if span > 0.0 else q
    return out


def same_schedule(a: Array | None, b: Array | None) -> bool:
    """Whether two schedules (or ``None``: none) are the same changes."""
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and bool(np.array_equal(a, b))
