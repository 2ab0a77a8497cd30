"""Run metrics, accumulated at every step (not only at saved samples).

:class:`Tally` is updated by the simulator after each step for the whole
batch at once; :class:`Metrics` derives every metric of the batch from it
once, and both ``summary.json`` (:meth:`Metrics.summary`) and a sweep's rows
(:meth:`Metrics.columns`) read them.

The smallest distance of a pair is over continuous time: at the steps
(:meth:`Tally.observe`) and along every step's arcs
(:class:`formation.arc_tally.ArcTally`), for robot models that move on the
arc of their held velocity (:func:`formation.dynamics.moves_on_arcs`); the
smallest distance at the steps only is kept beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation.collision import pairwise_distances
from formation.contract import FORMATION_TOL
from formation.kinematics import Array, BoolArray, IntArray, norm, vrr_point

__all__ = ["FORMATION_TOL", "Metrics", "Tally", "formation_error", "wilson"]

def formation_error(q: Array, offset: Array, place: Array | None = None) -> Array:
    """Distance from each robot to its desired place (its VRR), shape (..., N).

    ``q`` is (..., N, 3) with the reference in row 0 (its error is 0);
    ``place``, if given, is the VRR of every robot already computed (..., N, 2).
    """
    if place is None:
        place = vrr_point(q[..., 0:1, :], offset)
    err = norm(q[..., :2] - place)
    err[..., 0] = 0.0
    return err


@dataclass(eq=False)
class Tally:
    """Running aggregates over a batch (B scenarios, N robots).

    Attributes
    ----------
    min_distance : (B, N, N) smallest control-point distance of each pair over continuous time: at the
        steps and along the steps' arcs (:class:`formation.arc_tally.ArcTally`; at the steps only without it)
    t_min_distance : (B, N, N) when it happened (the first time)
    min_distance_at_steps : (B, N, N) smallest control-point distance of each pair at the steps
    t_min_distance_at_steps : (B, N, N) when it happened (the first step)
    max_ref_distance : (B, N) largest distance of each robot to the reference
    out_of_range_steps : (B, N) steps at which each robot was farther than ``[robot] comm_range`` from the
        reference (at the steps)
    last_out : (B, N) last time the formation error was >= FORMATION_TOL
    final_error : (B, N) formation error at the last step
    switches : (B, N) number of control switches
    interventions : (B, N) steps whose command a safety filter changed
    intervention_episodes : (B, N) runs of such steps (interventions that started)
    path_length : (B, N) distance travelled
    effort : (B, N) integral of v^2 + omega^2
    min_clearance : (B, N, K) smallest signed distance of each robot's control point to each obstacle over
        continuous time (:class:`formation.obstacle_tally.ObstacleTally`); K = 0 without obstacles
    t_min_clearance : (B, N, K) when it happened (the first time)
    min_clearance_at_steps, t_min_clearance_at_steps : (B, N, K) the same at the steps only
    """

    min_distance: Array
    t_min_distance: Array
    min_distance_at_steps: Array
    t_min_distance_at_steps: Array
    max_ref_distance: Array
    out_of_range_steps: IntArray
    last_out: Array
    final_error: Array
    switches: IntArray
    interventions: IntArray
    intervention_episodes: IntArray
    path_length: Array
    effort: Array
    min_clearance: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))
    t_min_clearance: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))
    min_clearance_at_steps: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))
    t_min_clearance_at_steps: Array = field(default_factory=lambda: np.zeros((0, 0, 0)))

    @staticmethod
    def new(B: int, N: int, K: int = 0) -> Tally:
        """An empty tally (``K`` obstacles)."""
        return Tally(
            min_distance=np.full((B, N, N), np.inf),
            t_min_distance=np.zeros((B, N, N)),
            min_distance_at_steps=np.full((B, N, N), np.inf),
            t_min_distance_at_steps=np.zeros((B, N, N)),
            max_ref_distance=np.zeros((B, N)),
            out_of_range_steps=np.zeros((B, N), dtype=np.int64),
            last_out=np.full((B, N), -np.inf),
            final_error=np.zeros((B, N)),
            switches=np.zeros((B, N), dtype=np.int64),
            interventions=np.zeros((B, N), dtype=np.int64),
            intervention_episodes=np.zeros((B, N), dtype=np.int64),
            path_length=np.zeros((B, N)),
            effort=np.zeros((B, N)),
            min_clearance=np.full((B, N, K), np.inf),
            t_min_clearance=np.zeros((B, N, K)),
            min_clearance_at_steps=np.full((B, N, K), np.inf),
            t_min_clearance_at_steps=np.zeros((B, N, K)),
        )

    def observe(
        self, t: float, q: Array, offset: Array, *, rho: Array | None = None, place: Array | None = None,
        comm_range: Array | None = None,
    ) -> Array:
        """Fold in the poses ``q`` (B, N, 3) at time ``t``; returns the distances.

        ``comm_range`` (B,): each scenario's ``[robot] comm_range`` (``None``: none).

        ``rho`` (B, N, N) and ``place`` (B, N, 2), if given, are the distances
        and the VRRs of ``q`` already computed (:class:`formation.supervisor.base.Geometry`).
        Both minima get them (the arcs' dips come on top of ``min_distance``:
        :class:`formation.arc_tally.ArcTally`).
        """
        if rho is None:
            rho = pairwise_distances(q)
        for d, when in ((self.min_distance, self.t_min_distance),
                        (self.min_distance_at_steps, self.t_min_distance_at_steps)):
            closer = rho < d
            np.minimum(d, rho, out=d)
            np.copyto(when, t, where=closer)
        np.maximum(self.max_ref_distance, rho[:, :, 0], out=self.max_ref_distance)
        if comm_range is not None:
            self.out_of_range_steps += rho[:, :, 0] > comm_range[:, None]
        err = formation_error(q, offset, place)
        np.copyto(self.last_out, t, where=err >= FORMATION_TOL)
        self.final_error = err
        return rho

    def add_motion(self, u: Array, dt: float, switched: BoolArray) -> None:
        """Fold in inputs ``u`` (B, N, 2) held for ``dt`` and the switch mask (B, N)."""
        self.path_length += np.abs(u[..., 0]) * dt
        self.effort += (u[..., 0] ** 2 + u[..., 1] ** 2) * dt
        self.switches += switched

    def time_to_formation(self, dt: float) -> Array:
        """First time after which each robot's error stays below the tolerance (nan if never)."""
        ok = self.final_error < FORMATION_TOL
        ttf = np.where(np.isneginf(self.last_out), 0.0, self.last_out + dt)
        return np.where(ok, ttf, np.nan)


def _num(x: float) -> float | None:
    x = float(x)
    return None if math.isnan(x) else round(x, 9)


@dataclass(frozen=True, eq=False)
class Metrics:
    """The metrics of every scenario of a batch, computed once from its :class:`Tally`.

    ``summary.json`` (:meth:`summary`) and the rows of a sweep
    (:meth:`columns`) are both read from here.

    Attributes
    ----------
    names : tuple of str
        Robot names, reference first.
    tally : Tally
        The running aggregates (pairwise minima, errors, switches, path, effort).
    pair_min : (B,) smallest control-point distance over all pairs and continuous time (``along_arcs``)
    pair_best : (B,) int, index of that pair in ``pairs``
    pair_min_at_steps : (B,) smallest control-point distance over all pairs at the steps
    pairs : list of (i, j)
        The pairs ``i < j`` in order.
    contact : (B,) bool, ``pair_min < 2D``
    along_arcs : bool
        Whether the tally's ``min_distance`` includes the steps' arcs (the
        robot model moves on arcs: :func:`formation.dynamics.moves_on_arcs`);
        ``False``: it is at the steps only.
    reached : (B,) bool, every follower ends within :data:`FORMATION_TOL` of its place
    time_to_formation : (B, N) first time after which each robot stays in place (NaN if never)
    latest_time_to_formation : (B,) the latest follower's (NaN if not reached)
    events : (B,) int, events of each scenario
    comm_range : (B,) the scenario's ``comm_range``
    start : (B,) str, the certificate at ``t = 0`` of each start
        (:data:`formation.safety.START_STATUSES`); ``infeasible`` starts are
        those no input within the limits can keep out of contact
    obstacles : tuple of str
        The obstacles' names (empty without obstacles: then the obstacle metrics are left out).
    clearance_min : (B,) smallest signed distance of any robot to any obstacle over continuous time (inf without)
    clearance_best : (B,) int, where it is: ``robot * K + obstacle``
    clearance_min_at_steps : (B,) the same at the steps only
    obstacle_contact : (B,) bool, ``clearance_min < D``: a body touched an obstacle
    formations : tuple of str
        The formations' names (empty without formation changes: then their metrics are left out).
    formation_changes : (B,) int, how many times the formation changed
    final_formation : (B,) str, the formation at the end
    messages_dropped : (B, N) int, each robot's broadcasts lost (empty without a ``[comm]`` table: then left out)
    messages_out_of_range : (B, N) int, with ``[comm] ranged``: the followers' broadcasts each robot did not hear,
        out of its range (empty otherwise: then left out)
    """

    names: tuple[str, ...]
    tally: Tally
    pair_min: Array
    pair_best: IntArray
    pair_min_at_steps: Array
    pairs: list[tuple[int, int]]
    contact: BoolArray
    reached: BoolArray
    time_to_formation: Array
    latest_time_to_formation: Array
    events: IntArray
    comm_range: Array
    start: np.ndarray
    along_arcs: bool = True
    obstacles: tuple[str, ...] = ()
    clearance_min: Array = field(default_factory=lambda: np.zeros(0))
    clearance_best: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    clearance_min_at_steps: Array = field(default_factory=lambda: np.zeros(0))
    obstacle_contact: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    formations: tuple[str, ...] = ()
    formation_changes: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    final_formation: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))
    messages_dropped: IntArray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    messages_out_of_range: IntArray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))

    @staticmethod
    def of(
        tally: Tally, names: tuple[str, ...], *, D: Array, dt: float, events: IntArray, comm_range: Array,
        start: np.ndarray, along_arcs: bool = True, obstacles: tuple[str, ...] = (),
    ) -> Metrics:
        """Metrics of a batch from its tally; ``D``, ``comm_range``, ``events`` and ``start`` (B,) per scenario,
        ``obstacles`` the obstacles' names."""
        B, N = tally.final_error.shape
        flat = tally.min_clearance.reshape(B, -1)  # (B, N K): robot-major
        c_best = np.argmin(flat, axis=1) if flat.shape[1] else np.zeros(B, dtype=np.int64)
        c_min = flat[np.arange(B), c_best] if flat.shape[1] else np.full(B, np.inf)
        c_steps = tally.min_clearance_at_steps.reshape(B, -1).min(axis=1, initial=np.inf)
        iu, ju = np.triu_indices(N, 1)
        pair_d = tally.min_distance[:, iu, ju]  # (B, P)
        best = np.argmin(pair_d, axis=1) if N > 1 else np.zeros(B, dtype=np.int64)
        pair_min = pair_d[np.arange(B), best] if N > 1 else np.full(B, np.inf)
        at_steps = tally.min_distance_at_steps[:, iu, ju].min(axis=1, initial=np.inf)
        reached = np.all(tally.final_error[:, 1:] < FORMATION_TOL, axis=1)
        ttf = tally.time_to_formation(dt)
        latest = np.full(B, np.nan)
        if N > 1:
            latest[reached] = np.max(ttf[reached, 1:], axis=1)
        return Metrics(
            names=tuple(names), tally=tally, pair_min=pair_min, pair_best=best, pair_min_at_steps=at_steps,
            pairs=[(int(i), int(j)) for i, j in zip(iu, ju, strict=True)],
            contact=np.asarray(pair_min < 2.0 * np.asarray(D)), reached=reached, time_to_formation=ttf,
            latest_time_to_formation=latest, events=np.asarray(events, dtype=np.int64),
            comm_range=np.asarray(comm_range, dtype=float), start=np.asarray(start, dtype=object),
            along_arcs=bool(along_arcs), obstacles=tuple(obstacles), clearance_min=c_min, clearance_best=c_best,
            clearance_min_at_steps=c_steps, obstacle_contact=np.asarray(c_min < np.asarray(D)),
        )

    def pair_name(self, k: int) -> str:
        """``"A-B"`` for pair ``k``."""
        i, j = self.pairs[k]
        return f"{self.names[i]}-{self.names[j]}"

    def columns(self) -> dict[str, Any]:
        """Per-scenario columns of a sweep's rows (see :data:`formation.sweep.RESULT_COLUMNS`)."""
        t = self.tally
        pair_names = np.array([self.pair_name(k) for k in range(len(self.pairs))], dtype=object)
        return {
            "contact": self.contact,
            "min_distance": self.pair_min,
            "min_distance_pair": pair_names[self.pair_best] if len(self.pairs) else np.full(len(self.contact), ""),
            "min_distance_at_steps": self.pair_min_at_steps,
            "reached": self.reached,
            "time_to_formation": self.latest_time_to_formation,
            "switches": t.switches.sum(axis=1).astype(np.int64),
            "interventions": t.interventions.sum(axis=1).astype(np.int64),
            "intervention_episodes": t.intervention_episodes.sum(axis=1).astype(np.int64),
            "formation_error_final_max": t.final_error[:, 1:].max(axis=1, initial=0.0),
            "path_length": t.path_length[:, 1:].sum(axis=1),
            "control_effort": t.effort[:, 1:].sum(axis=1),
            "events": self.events,
            "start_certificate": self.start,
            "infeasible_start": np.asarray(self.start == "infeasible", dtype=bool),
        }

    def obstacle_columns(self) -> dict[str, Any]:
        """The obstacle columns of a sweep's rows (:data:`formation.sweep.rows.OBSTACLE_COLUMNS`; none without
        obstacles): ``obstacle_contact``, ``min_obstacle_clearance`` (over the robots, continuous time), its robot
        and obstacle (``"F1-rock"``) and the same at the steps."""
        if not self.obstacles:
            return {}
        K = len(self.obstacles)
        where = np.array([f"{self.names[i]}-{self.obstacles[k]}" for i in range(len(self.names)) for k in range(K)],
                         dtype=object)
        return {
            "obstacle_contact": self.obstacle_contact,
            "min_obstacle_clearance": self.clearance_min,
            "min_obstacle_clearance_at": where[self.clearance_best],
            "min_obstacle_clearance_at_steps": self.clearance_min_at_steps,
        }

    def summary(self, b: int, *, scenario: str, supervisor: str, duration: float, dt: float) -> dict[str, Any]:
        """The ``summary.json`` dictionary of scenario ``b`` (see the contract and ``docs/outputs.md``)."""
        t, names = self.tally, self.names
        min_d: dict[str, float | None] = {}
        t_min: dict[str, float | None] = {}
        at_steps: dict[str, float | None] = {}
        for i, j in self.pairs:
            key = f"{names[i]}-{names[j]}"
            min_d[key] = _num(t.min_distance[b, i, j])
            t_min[key] = _num(t.t_min_distance[b, i, j])
            at_steps[key] = _num(t.min_distance_at_steps[b, i, j])
        ttf = self.time_to_formation[b]
        fol = names[1:]
        max_ref = t.max_ref_distance[b]
        comm_range = float(self.comm_range[b])
        return {
            "scenario": scenario,
            "supervisor": supervisor,
            "duration": duration,
            "dt": dt,
            "robots": list(names),
            "min_distance": min_d,
            "min_distance_time": t_min,
            "min_distance_overall": _num(self.pair_min[b]),
            "min_distance_continuous": self.along_arcs,
            "min_distance_at_steps": at_steps,
            "contact": bool(self.contact[b]),
            "switches": int(t.switches[b].sum()),
            "switches_per_robot": {n: int(t.switches[b, i + 1]) for i, n in enumerate(fol)},
            "formation_error_final": {n: _num(t.final_error[b, i + 1]) for i, n in enumerate(fol)},
            "time_to_formation": {n: _num(ttf[i + 1]) for i, n in enumerate(fol)},
            "reached": bool(self.reached[b]),
            "max_distance_to_reference": {n: _num(max_ref[i + 1]) for i, n in enumerate(fol)},
            "comm_range": None if math.isinf(comm_range) else comm_range,
            "comm_range_kept": bool(np.all(max_ref[1:] <= comm_range)),
            **self._range_summary(b),
            "path_length": {n: _num(t.path_length[b, i + 1]) for i, n in enumerate(fol)},
            "control_effort": {n: _num(t.effort[b, i + 1]) for i, n in enumerate(fol)},
            "events": int(self.events[b]),
            "interventions": int(t.interventions[b].sum()),
            "interventions_per_robot": {n: int(t.interventions[b, i + 1]) for i, n in enumerate(fol)},
            "intervention_episodes": int(t.intervention_episodes[b].sum()),
            "start_certificate": str(self.start[b]),
            "infeasible_start": bool(self.start[b] == "infeasible"),
            **self._clearance_summary(b),
            **self._formation_summary(b),
            **self._comm_summary(b),
        }

    def _range_summary(self, b: int) -> dict[str, Any]:
        """With a finite ``comm_range``: the steps each follower spent farther than it from the reference."""
        if math.isinf(float(self.comm_range[b])):
            return {}
        out = self.tally.out_of_range_steps[b]
        return {"steps_out_of_range": int(out[1:].sum()),
                "steps_out_of_range_per_robot": {n: int(out[i + 1]) for i, n in enumerate(self.names[1:])}}

    def _comm_summary(self, b: int) -> dict[str, Any]:
        """The ``[comm]`` keys of ``summary.json`` for scenario ``b`` (none without the table)."""
        if not self.messages_dropped.size:
            return {}
        lost = self.messages_dropped[b]
        out = {"messages_dropped": int(lost.sum()),
               "messages_dropped_per_robot": {n: int(lost[i]) for i, n in enumerate(self.names)}}
        if self.messages_out_of_range.size:
            far = self.messages_out_of_range[b]
            out |= {"messages_out_of_range": int(far.sum()),
                    "messages_out_of_range_per_robot": {n: int(far[i]) for i, n in enumerate(self.names)}}
        return out

    def comm_columns(self) -> dict[str, Any]:
        """The ``[comm]`` column of a sweep's rows (:data:`formation.sweep.rows.COMM_COLUMNS`; none without the
        table): ``messages_dropped``, every robot's broadcasts lost; with ``[comm] ranged`` also
        ``messages_out_of_range``, the broadcasts its listeners did not hear, out of range."""
        if not self.messages_dropped.size:
            return {}
        out = {"messages_dropped": self.messages_dropped.sum(axis=1).astype(np.int64)}
        if self.messages_out_of_range.size:
            out["messages_out_of_range"] = self.messages_out_of_range.sum(axis=1).astype(np.int64)
        return out

    def range_columns(self) -> dict[str, Any]:
        """The communication-range columns of a sweep's rows (:data:`formation.sweep.rows.RANGE_COLUMNS`; none
        unless some scenario sets ``[robot] comm_range``): ``comm_range_kept``, every follower within it of the
        reference at every step, ``max_distance_to_reference``, the farthest follower's largest distance, and
        ``steps_out_of_range``, the followers' steps beyond it (summed over the followers)."""
        if not np.isfinite(self.comm_range).any():
            return {}
        far = self.tally.max_ref_distance[:, 1:].max(axis=1)
        return {"comm_range_kept": far <= self.comm_range, "max_distance_to_reference": far,
                "steps_out_of_range": self.tally.out_of_range_steps[:, 1:].sum(axis=1).astype(np.int64)}

    def _formation_summary(self, b: int) -> dict[str, Any]:
        """The formation keys of ``summary.json`` for scenario ``b`` (none without formation changes)."""
        if not self.formations:
            return {}
        return {"formation_changes": int(self.formation_changes[b]), "final_formation": str(self.final_formation[b])}

    def formation_columns(self) -> dict[str, Any]:
        """The formation columns of a sweep's rows (:data:`formation.sweep.rows.FORMATION_COLUMNS`; none
        without formation changes)."""
        if not self.formations:
            return {}
        return {"formation_changes": self.formation_changes, "final_formation": self.final_formation}

    def _clearance_summary(self, b: int) -> dict[str, Any]:
        """The obstacle keys of ``summary.json`` for scenario ``b`` (none without obstacles)."""
        if not self.obstacles:
            return {}
        t, names = self.tally, self.names
        d, when, at_steps = t.min_clearance[b], t.t_min_clearance[b], t.min_clearance_at_steps[b]  # (N, K)
        k = np.argmin(d, axis=1)
        rows = np.arange(len(names))
        return {
            "obstacles": list(self.obstacles),
            "obstacle_contact": bool(self.obstacle_contact[b]),
            "obstacle_clearance_overall": _num(self.clearance_min[b]),
            "obstacle_clearance": {n: _num(d[i, k[i]]) for i, n in enumerate(names)},
            "obstacle_clearance_obstacle": {n: self.obstacles[k[i]] for i, n in enumerate(names)},
            "obstacle_clearance_time": {n: _num(when[i, k[i]]) for i, n in enumerate(names)},
            "obstacle_clearance_at_steps": {n: _num(v) for n, v in zip(names, at_steps[rows].min(axis=1),
                                                                         strict=True)},
        }


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95% for ``z = 1.96``).

    Unlike the normal approximation it stays inside ``[0, 1]`` and is
    sensible for rates near 0 or 1 (e.g. 0 contacts in 1,000 runs gives
    ``(0, 0.0038)``).
    """
    if n <= 0:
        raise ValueError(f"n: expected a positive count, got {n}")
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    low = 0.0 if k == 0 else max(0.0, mid - half)  # exact ends: rounding must not exclude p = 0 or 1
    high = 1.0 if k == n else min(1.0, mid + half)
    return low, high
