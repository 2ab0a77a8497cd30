"""The reference's input over time: a constant ``(v, omega)``, or a schedule of changes.

A scenario's ``[reference] schedule = [[t, v, omega], ...]`` changes the
reference's input at times ``t`` (increasing, > 0): from the first step at or
after ``t`` it drives ``(v, omega)``, until the next change. Its path is then a
chain of straight and circular pieces, each the exact arc of eq. 1 over its
steps. Pure functions over arrays; :class:`formation.plant.Plant` holds the
schedule as an ``(M, 3)`` array shared by its batch.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, IntArray, step

__all__ = ["WaypointError", "change_steps", "input_at", "pieces", "same_schedule", "waypoint_inputs", "waypoint_passes",
           "waypoint_pieces"]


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


#: Headings closer than this [rad] are the same (rounding at large coordinates).
_STRAIGHT = 1e-9


class WaypointError(ValueError):
    """Waypoints the reference cannot drive through with its turn radius; ``index`` names the waypoint."""

    def __init__(self, message: str, index: int) -> None:
        super().__init__(message)
        self.index = index


def _bearing(d: Array) -> float:
    return float(np.arctan2(d[1], d[0]))


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def _start_turn(p: Array, theta: float, target: Array, R: float) -> float:
    """The signed angle of the turn of radius ``R`` from ``(p, theta)`` after which ``target`` is straight ahead."""
    e = np.array([np.cos(theta), np.sin(theta)])
    d = target - p
    side = float(e[0] * d[1] - e[1] * d[0])
    if abs(math.atan2(side, float(e @ d))) <= _STRAIGHT:  # already heading at it (to rounding)
        return 0.0
    sigma = 1.0 if side > 0.0 else -1.0  # turn towards it
    c = p + sigma * R * np.array([-e[1], e[0]])
    w = target - c
    dist = float(np.hypot(*w))
    if dist <= R:
        raise WaypointError(f"it is {dist:.4g} m from the centre of the reference's first turn, within the turn "
                            f"radius {R:g} m: no turn of that radius heads the reference at it", 0)
    # the tangent from the target to the circle, on the side the turn runs
    alpha = _bearing(w) - sigma * np.arccos(R / dist)  # the tangent point's angle round c
    start = theta - sigma * np.pi / 2.0  # the start's angle round c
    turn = (sigma * (alpha - start)) % (2.0 * np.pi)
    return 0.0 if turn > 2.0 * np.pi - _STRAIGHT else sigma * turn  # a whole circle is rounding: none


def waypoint_pieces(pose: ArrayLike, v: float, waypoints: ArrayLike, R: float) -> list[tuple[float, float]]:
    """The reference's path through ``waypoints`` as pieces ``(length, turn)``: a straight leg (``turn = 0``) or
    an arc of radius ``R`` turning ``turn`` rad (signed, left positive).

    From ``pose`` it turns towards the first waypoint, then drives the polyline with each corner rounded by the
    arc of radius ``R`` tangent to both legs, and on straight after the last waypoint (not a piece).

    Raises
    ------
    WaypointError
        A waypoint within the first turn's circle, or a leg too short for the arcs at its ends.
    """
    q = np.asarray(pose, dtype=float)
    w = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    p, theta = q[:2].copy(), float(q[2])
    scale = 1e-12 * max(1.0, float(np.abs(w).max()), float(np.abs(p).max()))  # rounding of the coordinates
    if float(np.hypot(*(w[0] - p))) <= scale:
        raise WaypointError("it is where the reference starts: expected a first waypoint away from it", 0)
    for k in range(1, len(w)):
        if float(np.hypot(*(w[k] - w[k - 1]))) <= scale:
            raise WaypointError(f"it repeats waypoint {k - 1}: expected each waypoint away from the one before", k)
    out: list[tuple[float, float]] = []
    turn = _start_turn(p, theta, w[0], R)
    if turn:
        sigma = float(np.sign(turn))
        c = p + sigma * R * np.array([-np.sin(theta), np.cos(theta)])
        theta += turn
        p = c + sigma * R * np.array([np.sin(theta), -np.cos(theta)])
        out.append((abs(turn) * R, turn))
    before = 0.0  # what the last arc took of the leg ending at waypoint k
    for k in range(len(w)):
        leg = float((w[k] - p) @ np.array([np.cos(theta), np.sin(theta)]))  # ahead along the leg (< 0: passed)
        delta = _wrap(_bearing(w[k + 1] - w[k]) - theta) if k + 1 < len(w) else 0.0
        if k + 1 < len(w) and abs(delta) >= np.pi - 1e-9:
            raise WaypointError(f"the path turns back at it ({np.degrees(delta):.4g} degrees): no arc of radius "
                                f"{R:g} m rounds a turn back", k)
        take = R * float(np.tan(abs(delta) / 2.0))
        if leg < take - 1e-9 * max(1.0, float(np.abs(w[k]).max())):  # to rounding at these coordinates
            raise WaypointError(f"the arc of radius {R:g} m round it starts {take:.4g} m before it, but its leg is "
                                f"{leg + before:.4g} m long ({before:.4g} m of it taken by the arc before): lower "
                                "[reference] turn_radius or move the waypoints apart", k)
        out.append((max(leg - take, 0.0), 0.0))
        if delta:
            out.append((abs(delta) * R, delta))
            theta += delta
            p = w[k] + take * np.array([np.cos(theta), np.sin(theta)])
            before = take
        else:
            p, before = w[k].copy(), 0.0
    return out


def _steps(parts: list[tuple[float, float]], v: float, dt: float) -> list[tuple[int, int, float, float]]:
    """Each piece's first step and number of steps (the fewest at speed ``v``; 0 for an empty piece)."""
    out, k = [], 0
    for length, turn in parts:
        n = max(1, math.ceil(length / (v * dt) - 1e-9)) if length > 0.0 else 0
        out.append((k, n, length, turn))
        k += n
    return out


def waypoint_passes(pose: ArrayLike, v: float, waypoints: ArrayLike, R: float, dt: float) -> IntArray:
    """The step at which the reference passes each waypoint (:func:`waypoint_inputs`' path): the middle of the
    arc round it (its closest approach), or the step it reaches it where the path does not turn there."""
    parts = waypoint_pieces(pose, v, waypoints, R)
    timed = _steps(parts, v, dt)
    i = 1 if parts[0][1] else 0  # past the turn towards the first waypoint (a leg never turns)
    out = []
    for _ in range(len(np.asarray(waypoints, dtype=float).reshape(-1, 2))):
        k0, n, _, _ = timed[i]  # the leg into the waypoint
        i += 1
        if i < len(timed) and timed[i][3]:  # the arc round it
            a0, an, _, _ = timed[i]
            out.append(a0 + an // 2)
            i += 1
        else:
            out.append(k0 + n)
    return np.array(out, dtype=np.int64)


def waypoint_inputs(pose: ArrayLike, v: float, waypoints: ArrayLike, R: float, dt: float) -> tuple[Array, Array]:
    """The reference's input from the start and its schedule ``[t, v, omega]`` through ``waypoints``
    (:func:`waypoint_pieces`): each piece lasts a whole number of steps (the fewest at speed ``v``, at least one)
    at the speed that covers it exactly in them (``v`` or less, so its turns never exceed ``v / R``; a piece
    shorter than a step at ``v`` takes one step, slower), so the path is the pieces' to rounding. Returns ``u0``
    (2,) and ``(M, 3)``."""
    timed = _steps(waypoint_pieces(pose, v, waypoints, R), v, dt)
    rows = [[k * dt, length / (n * dt), turn / (n * dt)] for k, n, length, turn in timed if n]
    # never faster than v, never turning faster than v / R; straight on after the last waypoint
    rows.append([(timed[-1][0] + timed[-1][1]) * dt, v, 0.0])
    merged = [rows[0]]
    for r in rows[1:]:
        if r[1:] != merged[-1][1:]:
            merged.append(r)
    u0 = np.array(merged[0][1:], dtype=float)
    return u0, np.array(merged[1:], dtype=float).reshape(-1, 3)
