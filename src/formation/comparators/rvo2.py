"""RVO2 (pyrvo) as the reference solver of ``orca``: :func:`orca_velocities_pyrvo`.

Re-exported by :mod:`formation.comparators.orca`, which documents the agents
it builds; pyrvo is an optional dependency (``formation-control[reference]``), imported
only when this solver runs.
"""

from __future__ import annotations

import math

import numpy as np

from formation.comparators.orca_obstacles import obstacle_loops
from formation.kinematics import Array
from formation.obstacles import Obstacles

__all__ = ["orca_velocities_pyrvo"]


def orca_velocities_pyrvo(
    pos: Array,
    vel: Array,
    pref: Array,
    radius: Array,
    max_speed: Array,
    *,
    tau: float,
    dt: float,
    neighbor_dist: float = math.inf,
    max_neighbors: int | None = None,
    obstacles: Obstacles | None = None,
    tau_obst: float = 1.0,
) -> Array:
    """The same with RVO2 (pyrvo): one simulator per scenario, one ``do_step``.

    The simulator is built afresh from the arguments, so nothing is carried
    between calls. Agent 0 is the reference with ``max_neighbors = 0``.
    ``obstacles``: their walls (two vertices each) and polygons
    (counter-clockwise) are RVO2 obstacles, of time horizon ``tau_obst``
    (circles are refused before this runs).
    """
    import pyrvo  # lazy: an optional dependency (``formation-control[reference]``)

    B, N = pos.shape[:2]
    nd = float(min(neighbor_dist, 1e9))
    mn = N - 1 if max_neighbors is None else int(max_neighbors)
    out = np.empty((B, N - 1, 2))
    for b in range(B):
        sim = pyrvo.RVOSimulator()
        sim.set_time_step(float(dt))
        for loop in obstacle_loops(obstacles):
            sim.add_obstacle([(float(x), float(y)) for x, y in loop])
        sim.process_obstacles()
        r = float(radius[b])
        for i in range(N):
            sim.add_agent(
                (float(pos[b, i, 0]), float(pos[b, i, 1])),
                nd, 0 if i == 0 else mn, float(tau), float(tau_obst), r, float(max_speed[b, i]),
                (float(vel[b, i, 0]), float(vel[b, i, 1])),
            )
            sim.set_agent_pref_velocity(i, (float(pref[b, i, 0]), float(pref[b, i, 1])))
        sim.do_step()
        for i in range(1, N):
            v = sim.get_agent_velocity(i)
            out[b, i - 1] = (v.x, v.y)
    return out

