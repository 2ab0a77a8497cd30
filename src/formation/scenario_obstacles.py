"""The rules that tie a scenario's ``[[obstacle]]`` tables to it: kinds, names, shapes, starts, the reference's path.

:func:`validate_obstacles` raises a one-line
:class:`~formation.schema.ScenarioError` naming the file, the key and what
was expected: a key the obstacle's kind lacks or does not take, a name used
twice (or a robot's), a polygon with no area or with crossing edges, a robot
whose body touches an obstacle at the start, and a reference whose path over
the run meets an obstacle (the reference drives its constant input and
avoids nothing: every run of such a scenario has a contact).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from formation.kinematics import step as arc_step
from formation.obstacles import Obstacles, ShapeError, arc_circle_min, arc_segment_min
from formation.reference_path import pieces
from formation.schema import ScenarioError
from formation.specs import obstacle_problem

if TYPE_CHECKING:
    from formation.scenario import Scenario

__all__ = ["reference_clearance", "validate_obstacles"]


def validate_obstacles(sc: Scenario, pose_keys: Sequence[str]) -> None:
    """Raise :class:`ScenarioError` on the first problem of ``sc``'s obstacles (module docstring).

    ``pose_keys`` are the robots' pose keys (``reference.pose``,
    ``follower[0].pose``, ...), reference first.
    """
    if not sc.obstacles:
        return
    src, names = sc.source, sc.obstacle_names
    robots = set(sc.names)
    seen: dict[str, int] = {}
    for k, (spec, name) in enumerate(zip(sc.obstacles, names, strict=True)):
        where = f"obstacle[{k}]"
        if (problem := obstacle_problem(spec)) is not None:
            raise ScenarioError(src, f"{where}.{problem[0]}", problem[1])
        if name in seen or name in robots:
            other = f"obstacle[{seen[name]}]" if name in seen else "a robot"
            whose = "name" if spec.name else "default name (its place in the file; give it a name)"
            raise ScenarioError(src, f"{where}.name", f"{whose} {name!r} is already used by {other}")
        seen[name] = k
    try:
        obstacles = sc.obstacle_set()
    except ShapeError as err:  # "obstacle 'O1': vertices: expected ..."
        key, _, message = str(err).split(": ", 1)[1].partition(": ")
        raise ScenarioError(src, f"obstacle[{err.index}].{key}", message) from None
    assert obstacles is not None
    D = sc.robot.D
    poses = np.array([sc.reference.pose, *(f.pose for f in sc.followers)], dtype=float)
    start = obstacles.signed_distance(poses[:, :2], 0.0)  # (N, K)
    for i, k in zip(*np.nonzero(start < D), strict=True):
        raise ScenarioError(src, pose_keys[i], f"{sc.names[i]} starts touching obstacle {names[k]!r} (its control "
                            f"point {start[i, k]:.6g} m from it, a body needs D = {D:g} m)")
    u0, schedule = sc.reference_inputs()
    path = None if schedule is None else pieces(poses[0], u0, schedule, sc.sim.dt, sc.sim.steps)
    clear, when = reference_clearance(obstacles, poses[0], u0.tolist(), sc.sim.duration, path)
    k = int(np.argmin(clear))
    if clear[k] < D:
        drives = "its constant velocity" if path is None else ("its waypoints" if sc.reference.waypoints
                                                                  else "its schedule")
        raise ScenarioError(src, "reference", f"the reference's path meets obstacle {names[k]!r} at t = "
                            f"{when[k]:.4g} s (its control point {clear[k]:.6g} m from it, a body needs D = {D:g} m); "
                            f"the reference drives {drives} and avoids nothing: move the obstacle or "
                            "the reference, or shorten sim.duration")


def reference_clearance(obstacles: Obstacles, pose: Sequence[float], velocity: Sequence[float],
                        duration: float, path: Sequence[tuple[float, float, np.ndarray, np.ndarray]] | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The reference's closest signed distance to each obstacle over ``[0, duration]`` on its path, and when (K,).

    The reference holds ``velocity`` from ``pose``: one arc (exact, as
    :func:`formation.obstacles.arc_segment_min` and
    :func:`formation.obstacles.arc_circle_min` give it); with a schedule,
    ``path`` gives its pieces ``(t0, span, pose, input)``
    (:func:`formation.reference_path.pieces`), each such an arc. A polygon's
    value is its edges' closest distance, or the (negative) signed distance
    at the start or the end of a piece when inside.
    """
    pieces = path if path is not None else [(0.0, duration, np.asarray(pose, dtype=float),
                                              np.asarray(velocity, dtype=float))]
    out, when = np.full(len(obstacles), np.inf), np.zeros(len(obstacles))
    for t0, span, q, u in pieces:
        d, tau = _one_arc(obstacles, np.asarray(q, dtype=float), np.asarray(u, dtype=float), t0, span)
        closer = d < out
        out[closer], when[closer] = d[closer], tau[closer]
    return out, when


def _one_arc(obstacles: Obstacles, q: np.ndarray, u: np.ndarray, t0: float, span: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reference_clearance` over one arc from ``q`` at time ``t0``, holding ``u`` for ``span``."""
    K = len(obstacles)
    out, when = np.full(K, np.inf), np.zeros(K)
    if len(obstacles.circles):
        C = len(obstacles.circles)
        circles = obstacles.circles.copy()
        circles[:, :2] = obstacles.centres(t0)
        d, tau, _ = arc_circle_min(np.tile(q, (C, 1)), np.tile(u, (C, 1)), span, circles, obstacles.velocity)
        own = obstacles.circle_owner()
        out[own], when[own] = d, t0 + tau
    seg, owner = obstacles.segments()
    if len(seg):
        d, tau = arc_segment_min(np.tile(q, (len(seg), 1)), np.tile(u, (len(seg), 1)), span, seg[:, :2],
                                 seg[:, 2:])
        order = np.lexsort((tau, d, owner))  # each obstacle's closest edge first
        first = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
        out[owner[first]], when[owner[first]] = d[first], t0 + tau[first]
    ends = np.stack([q, arc_step(q, u, span)])
    sd = obstacles.signed_distance(ends[:, :2], np.array([t0, t0 + span]))  # (2, K)
    for e, t in ((0, t0), (1, t0 + span)):
        inside = sd[e] < out
        out[inside], when[inside] = sd[e][inside], t
    return out, when
