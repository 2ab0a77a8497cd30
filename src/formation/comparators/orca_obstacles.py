"""ORCA's obstacle lines, RVO2's construction, batched: walls and polygons for ``orca``.

RVO2 (van den Berg et al. 2011) takes a static obstacle as a chain of
vertices: a polygon counter-clockwise, closed; a wall as two vertices, each
the other's next (both sides). Each directed edge ``v1 -> v2`` that an agent
sees from its right side (the outside of a counter-clockwise polygon) within
``(time_horizon_obst * max_speed + radius)`` gives at most one hard ORCA line,
built in order of distance, skipped when the lines already built cover it
(``Agent::computeNewVelocity``'s first loop: collision with a vertex or the
edge, the legs, the cut-off circles and line of time ``time_horizon_obst``,
foreign legs). Obstacle lines come before the agents' lines and
``linearProgram3`` never relaxes them.

:func:`obstacle_chain` turns :class:`formation.obstacles.Obstacles`' walls and
polygons into the vertex table; :func:`obstacle_lines` builds the lines of
every problem (agent) at once, looping over the edges by rank only. Checked
against RVO2 (pyrvo) in ``tests/test_orca.py``: RVO2's k-d tree splits edges
that cross another edge's line; walls and convex polygons are not split, and
with them (or with RVO2's own split vertices) the velocities agree to single
precision. One departure from RVO2: an agent exactly on a wall's line (where
RVO2 sees neither of its two edges from the right) sees both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.contract import RVO_EPSILON
from formation.kinematics import Array, BoolArray, IntArray
from formation.obstacles import Obstacles

__all__ = ["Chain", "obstacle_chain", "obstacle_lines", "obstacle_loops"]


def _det(a: Array, b: Array) -> Array:  # the 2-D cross product (orca.py's lines use it too)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a: Array, b: Array) -> Array:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _unit(a: Array) -> Array:
    n = np.hypot(a[..., 0], a[..., 1])
    return a / np.where(n > 0.0, n, 1.0)[..., None]


@dataclass(frozen=True, eq=False)
class Chain:
    """RVO2's obstacle vertices as edges ``v1 -> v2`` (E of them).

    ``p1``, ``p2`` (E, 2) the points; ``d1``, ``d2`` (E, 2) the unit directions of ``v1`` and ``v2`` (towards
    their next vertices); ``dp1`` (E, 2) that of ``v1``'s previous vertex; ``c1``, ``c2`` (E,) whether ``v1``,
    ``v2`` are convex; ``wall`` (E,) whether the edge is a wall's (two vertices).
    """

    p1: Array
    p2: Array
    d1: Array
    d2: Array
    dp1: Array
    c1: BoolArray
    c2: BoolArray
    wall: BoolArray | None = None

    def __len__(self) -> int:
        return len(self.p1)


def _loop(v: Array) -> tuple[Array, Array, Array, BoolArray]:
    """One RVO2 obstacle from its vertices in order: points, next points, unit directions, convexity."""
    n = len(v)
    nxt, prv = np.roll(v, -1, axis=0), np.roll(v, 1, axis=0)
    d = _unit(nxt - v)
    if n == 2:
        convex = np.ones(2, dtype=bool)
    else:  # leftOf(prev, this, next) >= 0: det(prev - next, this - prev)
        convex = _det(prv - nxt, v - prv) >= 0.0
    return v, nxt, d, convex


def obstacle_loops(obstacles: Obstacles | None) -> list[Array]:
    """RVO2's obstacles of ``obstacles``: each wall's two ends, each polygon's vertices counter-clockwise."""
    if obstacles is None:
        return []
    loops = [w.reshape(2, 2) for w in obstacles.walls]
    for k in range(len(obstacles.starts) - 1):
        v = obstacles.vertices[obstacles.starts[k]:obstacles.starts[k + 1]]
        area = 0.5 * np.sum(_det(v, np.roll(v, -1, axis=0)))
        loops.append(v if area > 0.0 else v[::-1])
    return loops


def obstacle_chain(obstacles: Obstacles | None) -> Chain | None:
    """The walls and polygons of ``obstacles`` as RVO2 vertices (:func:`obstacle_loops`); ``None`` without any."""
    loops = obstacle_loops(obstacles)
    if not loops:
        return None
    parts = [_loop(np.asarray(v, dtype=float)) for v in loops]
    p1 = np.concatenate([p[0] for p in parts])
    p2 = np.concatenate([p[1] for p in parts])
    d1 = np.concatenate([p[2] for p in parts])
    d2 = np.concatenate([np.roll(p[2], -1, axis=0) for p in parts])
    dp1 = np.concatenate([np.roll(p[2], 1, axis=0) for p in parts])
    c1 = np.concatenate([p[3] for p in parts])
    c2 = np.concatenate([np.roll(p[3], -1) for p in parts])
    wall = np.concatenate([np.full(len(p[0]), len(p[0]) == 2) for p in parts])
    return Chain(p1, p2, d1, d2, dp1, c1, c2, wall)


def _neighbours(chain: Chain, pos: Array, range_sq: Array) -> tuple[IntArray, BoolArray]:
    """Each problem's edges nearest first (P, E) and which count: seen from the right, closer than the range."""
    a, b = chain.p1[None], chain.p2[None]
    p = pos[:, None]
    side = _det(a - p, b - a)  # leftOf(v1, v2, position)
    right = side < 0.0
    if chain.wall is not None:  # on a wall's line: both its edges (RVO2 would see neither)
        right |= (side == 0.0) & chain.wall[None]
    e = b - a
    s = np.clip(_dot(p - a, e) / np.maximum(_dot(e, e), 1e-300), 0.0, 1.0)
    gap = p - (a + s[..., None] * e)
    dist_sq = _dot(gap, gap)
    seen = right & (dist_sq < range_sq[:, None])
    order = np.argsort(np.where(seen, dist_sq, np.inf), axis=1, kind="stable")
    return order, np.take_along_axis(seen, order, axis=1)


def obstacle_lines(chain: Chain, pos: Array, vel: Array, radius: Array, max_speed: Array, tau_obst: float
                   ) -> tuple[Array, Array, BoolArray]:
    """The obstacle ORCA lines of ``P`` agents at ``pos`` (P, 2) moving at ``vel`` (P, 2), of radius ``radius``
    and speed ``max_speed`` (P,): ``point``, ``direction`` (P, E, 2) and ``valid`` (P, E), nearest edge first."""
    P, E = len(pos), len(chain)
    inv = 1.0 / tau_obst
    order, seen = _neighbours(chain, pos, (tau_obst * max_speed + radius) ** 2)
    pt, dr = np.zeros((P, E, 2)), np.zeros((P, E, 2))
    ok = np.zeros((P, E), dtype=bool)
    r, r_sq = radius, radius * radius
    rows = np.arange(P)
    for k in range(E):
        live = seen[:, k]
        if not live.any():
            continue
        j = order[:, k]
        p1, p2 = chain.p1[j], chain.p2[j]
        rel1, rel2 = p1 - pos, p2 - pos
        # already covered by a line built so far
        c1 = _det(inv * rel1[:, None] - pt[:, :k], dr[:, :k]) - (inv * r)[:, None] >= -RVO_EPSILON
        c2 = _det(inv * rel2[:, None] - pt[:, :k], dr[:, :k]) - (inv * r)[:, None] >= -RVO_EPSILON
        live &= ~np.any(ok[:, :k] & c1 & c2, axis=1)
        point, direction, add = _edge_line(chain, j, rel1, rel2, vel, r, r_sq, inv)
        add &= live
        pt[rows, k] = np.where(add[:, None], point, 0.0)
        dr[rows, k] = np.where(add[:, None], direction, 0.0)
        ok[:, k] = add
    return pt, dr, ok


def _edge_line(chain: Chain, j: IntArray, rel1: Array, rel2: Array, vel: Array, r: Array, r_sq: Array, inv: float
               ) -> tuple[Array, Array, BoolArray]:
    """The line of edge ``j`` of each problem (its branches as masks): point, direction, whether one is added."""
    d1, d2, dp1, cv1, cv2 = chain.d1[j], chain.d2[j], chain.dp1[j], chain.c1[j], chain.c2[j]
    dist1, dist2 = _dot(rel1, rel1), _dot(rel2, rel2)
    ev = rel2 - rel1  # obstacleVector
    s = _dot(-rel1, ev) / _dot(ev, ev)
    dist_line = _dot(-rel1 - s[:, None] * ev, -rel1 - s[:, None] * ev)
    zero = np.zeros_like(rel1)
    # collisions
    hit1 = (s < 0.0) & (dist1 <= r_sq)
    hit2 = ~hit1 & (s > 1.0) & (dist2 <= r_sq)
    hit_e = ~hit1 & ~hit2 & (s >= 0.0) & (s <= 1.0) & (dist_line <= r_sq)
    perp = lambda v: _unit(np.stack([-v[:, 1], v[:, 0]], axis=-1))  # noqa: E731
    free = ~(hit1 | hit2 | hit_e)
    # legs; oblique views put both at one vertex (obstacle2 = obstacle1, or obstacle1 = obstacle2)
    left_v = free & (s < 0.0) & (dist_line <= r_sq)
    right_v = free & ~left_v & (s > 1.0) & (dist_line <= r_sq)
    keep = ~((left_v & ~cv1) | (right_v & ~cv2))

    def legs(rel: Array, dist: Array) -> tuple[Array, Array]:
        leg = np.sqrt(np.maximum(dist - r_sq, 0.0))
        x, y = rel[:, 0], rel[:, 1]
        safe = np.where(dist > 0.0, dist, 1.0)[:, None]
        left = np.stack([x * leg - y * r, x * r + y * leg], axis=-1) / safe
        right = np.stack([x * leg + y * r, -x * r + y * leg], axis=-1) / safe
        return left, right

    l1, r1 = legs(rel1, dist1)
    l2, r2 = legs(rel2, dist2)
    m = lambda mask: mask[:, None]  # noqa: E731
    left_leg = np.where(m(left_v), l1, np.where(m(right_v), l2, np.where(m(cv1), l1, -d1)))
    right_leg = np.where(m(left_v), r1, np.where(m(right_v), r2, np.where(m(cv2), r2, d1)))
    # the vertices after the oblique reassignments: o1 (point, convex, its previous direction), o2 (point,
    # convex, direction)
    q1 = np.where(m(right_v), rel2, rel1)
    q2 = np.where(m(left_v), rel1, rel2)
    conv1 = np.where(right_v, cv2, cv1)
    conv2 = np.where(left_v, cv1, cv2)
    prev1 = np.where(m(right_v), d1, dp1)
    dir1 = np.where(m(right_v), d2, d1)
    dir2 = np.where(m(left_v), d1, d2)
    same = left_v | right_v
    foreign_l = conv1 & (_det(left_leg, -prev1) >= 0.0)
    left_leg = np.where(m(foreign_l), -prev1, left_leg)
    foreign_r = conv2 & (_det(right_leg, dir2) <= 0.0)
    right_leg = np.where(m(foreign_r), dir2, right_leg)
    lc, rc = inv * q1, inv * q2  # cut-off centres
    cv = rc - lc
    t = np.where(same, 0.5, _dot(vel - lc, cv) / np.where(same, 1.0, np.maximum(_dot(cv, cv), 1e-300)))
    t_l, t_r = _dot(vel - lc, left_leg), _dot(vel - rc, right_leg)
    on_left = ((t < 0.0) & (t_l < 0.0)) | (same & (t_l < 0.0) & (t_r < 0.0))
    on_right = ~on_left & (t > 1.0) & (t_r < 0.0)
    w_l, w_r = _unit(vel - lc), _unit(vel - rc)
    rinv = (r * inv)[:, None]
    d_cut = np.where((t < 0.0) | (t > 1.0) | same, np.inf, _sq(vel - (lc + t[:, None] * cv)))
    d_left = np.where(t_l < 0.0, np.inf, _sq(vel - (lc + t_l[:, None] * left_leg)))
    d_right = np.where(t_r < 0.0, np.inf, _sq(vel - (rc + t_r[:, None] * right_leg)))
    use_cut = (d_cut <= d_left) & (d_cut <= d_right)
    use_left = ~use_cut & (d_left <= d_right)
    proj_dir = np.where(m(use_cut), -dir1, np.where(m(use_left), left_leg, -right_leg))
    base = np.where(m(use_cut | use_left), lc, rc)
    proj_pt = base + rinv * np.stack([-proj_dir[:, 1], proj_dir[:, 0]], axis=-1)
    proj_add = ~((use_left & foreign_l) | (~use_cut & ~use_left & foreign_r))
    circ_w = np.where(m(on_left), w_l, w_r)
    circ_dir = np.stack([circ_w[:, 1], -circ_w[:, 0]], axis=-1)
    circ_pt = np.where(m(on_left), lc, rc) + rinv * circ_w
    circle = on_left | on_right
    point = np.where(m(circle), circ_pt, proj_pt)
    direction = np.where(m(circle), circ_dir, proj_dir)
    add_free = keep & (circle | proj_add)
    # collisions: through the origin, away from the vertex or along the edge
    add_hit = (hit1 & cv1) | (hit2 & cv2 & (_det(rel2, d2) >= 0.0)) | hit_e
    hit_dir = np.where(m(hit1), perp(rel1), np.where(m(hit2), perp(rel2), -d1))
    point = np.where(m(free), point, zero)
    direction = np.where(m(free), direction, hit_dir)
    add = np.where(free, add_free, add_hit)
    return point, direction, add


def _sq(a: Array) -> Array:
    return a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1]
