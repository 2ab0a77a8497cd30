"""Formation change: named formations, the rule that changes between them, and the plan it makes.

A scenario's ``[[formation]]`` tables name formations, one place ``(r, l)``
per follower; the followers' own offsets are the formation named
``[change] initial``. Its ``[change]`` table says when the formation changes:

* ``at = [[t, NAME], ...]``: from the first step at or after ``t`` the
  formation is ``NAME`` (the *base* formation, until the next time);
* ``narrow = NAME``: while the base formation does not fit the free space
  beside the reference's path (:func:`free_space`), the formation is
  ``NAME`` (a column before a passage, say), and the base one again after.

The base formation fits at step ``k`` when, at every step whose reference
position lies within ``ahead`` metres ahead of the reference's and the
formation's length behind it (the largest ``l`` of that step's base
formation and of the narrow one, plus ``D + d``), the free space to each side of the path is at
least the formation's extent to that side plus ``D + d``
(:func:`formation_extent`). Both the reference's path and the obstacles are
known before the run, so the whole plan is computed once, at the start
(:func:`plan_changes`): per scenario, the steps at which the formation
changes and every follower's place after each change.

At each change the followers are assigned the new places (``assign``):
``"distance"`` (default) the assignment of least total distance between each
follower's place now and its new one, in the reference's frame
(:func:`scipy.optimize.linear_sum_assignment`), ``"order"`` follower ``k``
to the formation's place ``k``. Priorities stay with the robots (follower 1
yields to none, as before the change). Pure functions over arrays; a
:class:`formation.plant.Plant` holds the declaration as :class:`Formations`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.kinematics import Array, IntArray, normal, step
from formation.obstacles import Obstacles
from formation.reference_path import change_steps, pieces

__all__ = ["ASSIGNMENTS", "Formations", "Plan", "assign_places", "formation_extent", "free_space", "plan_changes",
           "same_formations"]

#: How followers are given the new places at a change.
ASSIGNMENTS = ("distance", "order")
#: Poses of the reference's path whose free space is computed at once (bounds the memory of the rays).
_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class Formations:
    """The formations of a scenario and its change rule, shared by a batch.

    Attributes
    ----------
    names : tuple of str
        Formation names; ``names[0]`` is the followers' own offsets (``[change] initial``).
    places : array (F - 1, M, 2)
        The places ``(r, l)`` of formations ``1..F-1`` for the ``M`` followers (formation 0's are each
        scenario's offsets).
    at : array (A,)
        Times [s] of the base formation's changes (increasing).
    to : int array (A,)
        The base formation from each of those times.
    narrow : int
        The formation taken while the base one does not fit, ``-1``: none.
    ahead : float
        How far ahead of the reference the free space is looked at [m].
    assign : str
        One of :data:`ASSIGNMENTS`.
    """

    names: tuple[str, ...]
    places: Array
    at: Array
    to: IntArray
    narrow: int = -1
    ahead: float = 20.0
    assign: str = "distance"

    def __post_init__(self) -> None:
        if self.assign not in ASSIGNMENTS:
            raise ValueError(f"Formations: assign: expected one of {', '.join(ASSIGNMENTS)}, got {self.assign!r}")
        if self.places.ndim != 3 or self.places.shape[0] != len(self.names) - 1 or self.places.shape[2] != 2:
            raise ValueError("Formations: places: expected one (M, 2) table per formation after the first")

    def places_of(self, offset: Array) -> Array:
        """Every formation's places for a scenario whose followers' offsets are ``offset`` (M, 2): (F, M, 2).

        Raises
        ------
        ValueError
            If the formations have another number of places than there are followers.
        """
        offset = np.asarray(offset, dtype=float)
        if self.places.shape[1:] != offset.shape:
            raise ValueError(f"Formations: places: expected {offset.shape[0]} places (one per follower) in each "
                             f"formation, got {self.places.shape[1]}")
        return np.concatenate([offset[None], self.places])


def same_formations(a: Formations | None, b: Formations | None) -> bool:
    """Whether two declarations (or ``None``: none) are the same."""
    if a is None or b is None:
        return a is None and b is None
    return (a.names, a.narrow, a.ahead, a.assign) == (b.names, b.narrow, b.ahead, b.assign) and all(
        x.shape == y.shape and bool(np.array_equal(x, y)) for x, y in ((a.places, b.places), (a.at, b.at), (a.to, b.to))
    )


@dataclass(frozen=True, eq=False)
class Plan:
    """The formation changes of a batch (:func:`plan_changes`); ``C`` the most changes of any scenario.

    Attributes
    ----------
    steps : int array (B, C)
        The step of each change, increasing; rows with fewer changes are padded with a step past the run.
    which : int array (B, C + 1)
        The formation (index into :attr:`Formations.names`) from the start and after each change.
    offset : array (B, C + 1, N, 2)
        Every robot's ``(r, l)`` from the start and after each change (row 0, the reference: zeros).
    """

    steps: IntArray
    which: IntArray
    offset: Array

    def index_at(self, k: int | IntArray) -> IntArray:
        """How many changes each scenario has had by step ``k`` (an int, or one per scenario (B,)): (B,)."""
        at = np.asarray(k)
        return np.asarray(np.sum(self.steps <= (at[:, None] if at.ndim else at), axis=1), dtype=np.int64)

    def offset_at(self, k: int | IntArray) -> Array:
        """Every robot's ``(r, l)`` at step ``k`` (an int, or one per scenario (B,)): (B, N, 2)."""
        return np.asarray(self.offset[np.arange(self.offset.shape[0]), self.index_at(k)])

    def with_rows(self, rows: IntArray, sub: Plan) -> Plan:
        """This plan with its scenarios ``rows`` replaced by ``sub``'s (one row of ``sub`` each, in order): a
        scenario's plan depends on its own values only (:func:`plan_changes`), so the others need no new one."""
        C = max(self.steps.shape[1], sub.steps.shape[1])
        a, b = self._padded(C), sub._padded(C)
        steps, which, offset = a.steps.copy(), a.which.copy(), a.offset.copy()
        steps[rows], which[rows], offset[rows] = b.steps, b.which, b.offset
        return Plan(steps, which, offset)

    def _padded(self, C: int) -> Plan:
        """The same plan with room for ``C`` changes (a step past the run, the last formation kept)."""
        c = self.steps.shape[1]
        if c == C:
            return self
        extra = C - c
        pad = np.full((self.steps.shape[0], extra), np.iinfo(np.int64).max, dtype=np.int64)
        return Plan(np.concatenate([self.steps, pad], axis=1),
                    np.concatenate([self.which, np.repeat(self.which[:, -1:], extra, axis=1)], axis=1),
                    np.concatenate([self.offset, np.repeat(self.offset[:, -1:], extra, axis=1)], axis=1))

    def changes(self, b: int) -> list[tuple[int, int]]:
        """The changes of scenario ``b``: ``(step, formation)`` in order."""
        return [(int(k), int(f)) for k, f in zip(self.steps[b], self.which[b, 1:], strict=True)
                if k < np.iinfo(np.int64).max]

    def count(self) -> IntArray:
        """Number of changes of each scenario (B,)."""
        return np.asarray(np.sum(self.steps < np.iinfo(np.int64).max, axis=1), dtype=np.int64)


def formation_extent(places: Array) -> tuple[Array, Array, Array]:
    """How far a formation reaches from the reference: ``(left, right, behind)`` over its places (..., M, 2).

    ``left`` the largest ``-r`` and ``right`` the largest ``r`` (the reference itself at ``r = 0``: never
    below 0), ``behind`` the largest ``l``; add ``D + d`` for the bodies.
    """
    r, l = places[..., 0], places[..., 1]
    return (np.maximum(np.max(-r, axis=-1), 0.0), np.maximum(np.max(r, axis=-1), 0.0),
            np.maximum(np.max(l, axis=-1), 0.0))


def ray_distance(obstacles: Obstacles, p: Array, direction: Array, t: Array) -> Array:
    """Distance from points ``p`` (n, 2) along unit ``direction`` (n, 2) to the first obstacle boundary at
    times ``t`` (n,): (n,), ``inf`` where the ray meets none (a ray along a segment meets it at its ends)."""
    best = np.full(len(p), np.inf)
    if len(obstacles.circles):
        w = p[:, None, :] - obstacles.centres(t)  # (n, C, 2)
        b = np.sum(w * direction[:, None, :], axis=-1)
        c = np.sum(w * w, axis=-1) - obstacles.circles[:, 2] ** 2
        disc = b * b - c
        root = np.sqrt(np.maximum(disc, 0.0))
        s = np.where(-b - root >= 0.0, -b - root, -b + root)  # the first crossing ahead (the far one from inside)
        s = np.where((disc >= 0.0) & (s >= 0.0), s, np.inf)
        best = np.minimum(best, s.min(axis=1))
    seg, _ = obstacles.segments()
    if len(seg):
        a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]  # (S, 2)
        w = a[None] - p[:, None, :]  # (n, S, 2)
        dx, dy = direction[:, None, 0], direction[:, None, 1]
        den = dx * e[:, 1] - dy * e[:, 0]  # cross(direction, e)
        ok = np.abs(den) > 1e-12
        safe = np.where(ok, den, 1.0)
        s = (w[..., 0] * e[:, 1] - w[..., 1] * e[:, 0]) / safe  # along the ray
        v = (w[..., 0] * dy - w[..., 1] * dx) / safe  # along the segment
        s = np.where(ok & (s >= 0.0) & (v >= 0.0) & (v <= 1.0), s, np.inf)
        for end in (seg[:, :2], seg[:, 2:]):  # a ray through a segment's end (or along it) meets it there
            w = end[None] - p[:, None, :]
            along = np.sum(w * direction[:, None, :], axis=-1)
            off = np.abs(w[..., 0] * direction[:, None, 1] - w[..., 1] * direction[:, None, 0])
            s = np.minimum(s, np.where((along >= 0.0) & (off <= 1e-9), along, np.inf))
        best = np.minimum(best, s.min(axis=1))
    return best


def free_space(obstacles: Obstacles, q: Array, t: Array) -> tuple[Array, Array]:
    """The free space to the left and to the right of poses ``q`` (n, 3) at times ``t`` (n,): two (n,) arrays.

    The distance from the pose's point, across its heading, to the first obstacle boundary on each side
    (``inf`` where none).
    """
    p, n = q[:, :2], normal(q[:, 2])
    return ray_distance(obstacles, p, n, t), ray_distance(obstacles, p, -n, t)


def _path(pose: Array, u0: Array, schedule: Array | None, dt: float, steps: int) -> Array:
    """The reference's pose at every step 0..steps, closed form piece by piece: (steps + 1, 3)."""
    out = np.empty((steps + 1, 3))
    out[0] = pose
    for t0, span, q, u in pieces(pose, u0, schedule, dt, steps):
        k0, n = round(t0 / dt), round(span / dt)
        out[k0 + 1 : k0 + n + 1] = step(q, u, np.arange(1, n + 1) * dt)
    return out


def _window_min(x: Array, lo: IntArray, hi: IntArray) -> Array:
    """``min(x[lo[j]:hi[j] + 1])`` for every ``j`` (a sparse table: log2(n) levels)."""
    levels = [x]
    while 2 ** len(levels) <= len(x):
        h = 2 ** (len(levels) - 1)
        prev = levels[-1]
        levels.append(np.minimum(prev[:-h], prev[h:]))
    size = hi - lo + 1
    level = np.floor(np.log2(size)).astype(np.int64)
    out = np.empty(len(lo))
    for j in np.unique(level):
        m = level == j
        table = levels[j]
        out[m] = np.minimum(table[lo[m]], table[hi[m] - 2 ** j + 1])
    return out


def _base(f: Formations, dt: float, steps: int) -> IntArray:
    """The base formation at every step 0..steps (the last ``at`` change so far, else 0)."""
    base = np.zeros(steps + 1, dtype=np.int64)
    for k, to in zip(change_steps(f.at, dt), f.to, strict=True):
        if k <= steps:
            base[k:] = to
    return base


def _formation_steps(f: Formations, places: Array, path: Array, obstacles: Obstacles | None, margin: float,
                     dt: float) -> IntArray:
    """The formation at every step of one scenario (``places`` (F, M, 2), ``margin = D + d``)."""
    base = _base(f, dt, len(path) - 1)
    if f.narrow < 0 or obstacles is None or not len(obstacles):
        return base
    left, right, behind = formation_extent(places)
    times = np.arange(len(path), dtype=float) * dt
    free_l, free_r = np.empty(len(path)), np.empty(len(path))
    for a in range(0, len(path), _CHUNK):  # rays to every segment: (chunk, S) arrays at a time
        free_l[a : a + _CHUNK], free_r[a : a + _CHUNK] = free_space(obstacles, path[a : a + _CHUNK],
                                                                  times[a : a + _CHUNK])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path[:, :2], axis=0).T))])  # along the path
    back = np.maximum(behind[base], behind[f.narrow]) + margin  # the base's and the narrow one's length behind
    lo = np.searchsorted(s, s - back, side="left")
    hi = np.searchsorted(s, s + f.ahead, side="right") - 1
    room_l, room_r = _window_min(free_l, lo, hi), _window_min(free_r, lo, hi)
    tight = (room_l < left[base] + margin) | (room_r < right[base] + margin)
    return np.where(tight & (base != f.narrow), f.narrow, base)


def assign_places(now: Array, new: Array, how: str) -> Array:
    """The new place of each follower: ``new`` (M, 2) reordered to the followers whose places are ``now`` (M, 2).

    ``"distance"``: the permutation of least total distance between old and new places; ``"order"``: as given.
    Every place goes to exactly one follower.
    """
    if how == "order":
        return np.array(new, dtype=float, copy=True)
    from scipy.optimize import linear_sum_assignment  # lazy: the core imports without scipy

    cost = np.hypot(*np.moveaxis(now[:, None, :] - new[None, :, :], -1, 0))
    rows, cols = linear_sum_assignment(cost)
    return np.asarray(new[cols[np.argsort(rows)]], dtype=float)


def plan_changes(f: Formations, q0: Array, offset: Array, u_ref: Array, margin: Array, *,
                 obstacles: Obstacles | None, schedule: Array | None, dt: float, steps: int) -> Plan:
    """The formation changes of every scenario of a batch (shapes as in :class:`formation.plant.Plant`).

    ``q0`` (B, N, 3), ``offset`` (B, N, 2), ``u_ref`` (B, 2), ``margin`` (B,) ``D + d``. Each scenario's plan
    depends on its own values only.
    """
    B, N = offset.shape[:2]
    rows: list[tuple[list[int], list[int], list[Array]]] = []
    for b in range(B):
        places = f.places_of(offset[b, 1:])
        path = _path(q0[b, 0], u_ref[b], schedule, dt, steps)
        which = _formation_steps(f, places, path, obstacles, float(margin[b]), dt)
        before = np.concatenate([[0], which[:-1]])  # the followers' own formation before the start
        ks = np.flatnonzero(which != before).tolist()  # a change at step 0 when the start is already narrow
        now = places[0]
        out = [now]
        for k in ks:
            now = assign_places(now, places[which[k]], f.assign)
            out.append(now)
        rows.append((ks, [0, *(int(which[k]) for k in ks)], out))
    C = max((len(r[0]) for r in rows), default=0)
    pad = np.iinfo(np.int64).max
    steps_ = np.full((B, C), pad, dtype=np.int64)
    which_ = np.zeros((B, C + 1), dtype=np.int64)
    off = np.zeros((B, C + 1, N, 2))
    for b, (ks, ws, places_) in enumerate(rows):
        steps_[b, : len(ks)] = ks
        which_[b, : len(ws)] = ws
        which_[b, len(ws):] = ws[-1]
        off[b, : len(places_), 1:] = places_
        off[b, len(places_):, 1:] = places_[-1]
    return Plan(steps=steps_, which=which_, offset=off)
