"""Obstacles: circles (static or moving at a constant velocity), polygons and wall segments.

A pure law over arrays: :meth:`Obstacles.signed_distance` gives, for points
of any leading shape ``(..., 2)``, the signed distance to every obstacle
``(..., K)`` in the order the obstacles were given: positive outside,
negative inside a circle or a polygon, and, for a wall (a segment, no
inside), the distance to it. A robot's body of radius ``D`` touches an
obstacle when the signed distance of its control point is below ``D``.

* **circle** ``(cx, cy, r)``, with a velocity ``(vx, vy)`` (0 for a static
  one): its centre at time ``t`` is ``c + t v``; ``|p - c(t)| - r``.
* **wall** ``(x0, y0)-(x1, y1)``: the distance to the closed segment.
* **polygon** (vertices in order, at least 3, convex or not, not
  self-intersecting; closed implicitly): the distance to its boundary,
  negative inside (the even-odd rule; a point on the boundary is at 0).

Polygon and wall distances are checked against shapely
(``tests/test_obstacles.py``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from formation.arcs import arc_min_bounds
from formation.kinematics import Array, ArrayLike, IntArray
from formation.kinematics import step as arc_step

__all__ = ["KEYS", "KINDS", "Nearest", "Obstacles", "ShapeError", "arc_circle_min", "arc_segment_min",
           "polygon_signed_distance", "same_obstacles", "segment_distance", "segment_distance_pairs"]

#: The obstacle kinds, in the order of :attr:`Obstacles.kind`'s codes.
KINDS = ("circle", "wall", "polygon")
_CIRCLE, _WALL, _POLYGON = range(3)
#: The keys each kind takes besides ``kind`` and ``name``: required, then optional.
KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "circle": (("center", "radius"), ("velocity",)), "wall": (("start", "end"), ()), "polygon": (("vertices",), ()),
}
#: Largest coordinate, radius or speed of an obstacle (as every number of a scenario: formation.schema.MAX_MAGNITUDE).
MAX_MAGNITUDE = 1e9
#: Most vertices of one polygon (checking that its edges do not cross compares every pair).
MAX_VERTICES = 1000


def segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> Array:
    """Distance from points ``p`` (..., 2) to segments ``a``-``b`` (S, 2) each: (..., S).

    A degenerate segment (``a == b``) is its point.
    """
    p = np.asarray(p, dtype=float)[..., None, :]
    return segment_distance_pairs(p, np.asarray(a, dtype=float), np.asarray(b, dtype=float))


#: Bisection steps for a root of a monotone piece: its width shrinks by 2**-BISECT.
BISECT = 64


def arc_circle_min(q: ArrayLike, u: ArrayLike, dt: float, circles: ArrayLike, velocity: ArrayLike,
                   t0: ArrayLike = 0.0) -> tuple[Array, Array, Array]:
    """The closest signed distance over a step of a unicycle's control point to circles, when, and a lower bound.

    ``q`` (..., 3) poses and ``u`` (..., 2) inputs held over ``dt`` from time
    ``t0``; ``circles`` (..., 3) ``(cx, cy, r)`` at ``t = 0`` moving at
    ``velocity`` (..., 2). The centre is a robot on a straight line at the
    circle's speed, so the arcs' law gives the answer
    (:func:`formation.arcs.arc_min_bounds`: ``lower <= min <= dmin``,
    ``dmin - lower <= tol``), less the radius.

    Returns
    -------
    dmin, tau, lower : arrays (...)
        As :func:`formation.arcs.arc_min_bounds`, each distance less ``r``.
    """
    c = np.asarray(circles, dtype=float)
    vel = np.asarray(velocity, dtype=float)
    t0 = np.asarray(t0, dtype=float)[..., None]
    start = c[..., :2] + t0 * vel
    pose = np.concatenate([start, np.arctan2(vel[..., 1:], vel[..., :1])], axis=-1)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    dmin, tau, lower = arc_min_bounds(q, u, pose, np.stack([speed, np.zeros_like(speed)], axis=-1), dt)
    return dmin - c[..., 2], tau, lower - c[..., 2]


def arc_segment_min(q: ArrayLike, u: ArrayLike, dt: float, a: ArrayLike, b: ArrayLike) -> tuple[Array, Array]:
    """The closest distance over a step of a unicycle's control point to a segment, and when.

    ``q`` (n, 3) poses and ``u`` (n, 2) inputs held over ``dt`` (the arc of
    :func:`formation.kinematics.step`), ``a``, ``b`` (n, 2) the segments'
    ends. Exact up to the roots' bisection (``dt 2**-BISECT``): along the arc
    the coordinates of the control point along the segment and across it are
    monotone between the instants where the heading is parallel or
    perpendicular to the segment (at most 5 over one turn; a step turning
    more than a full turn sweeps its whole circle within the first turn);
    within each such piece the distance is ``|across|`` while the point is
    beside the segment, and the closest instant is an end of the piece, a
    root of ``along = 0``, ``along = |b - a|`` or ``across = 0``. Beyond the
    segment's ends the distance is to the end: the two ends' own closest
    instants come from the arcs' law (:func:`formation.arcs.arc_min_bounds`,
    an end as a robot standing still).

    Returns
    -------
    dmin : (n,)
        The smallest distance found (at ``tau``, the point placed as
        :func:`formation.kinematics.step` places it).
    tau : (n,)
        Its time in ``[0, dt]``.
    """
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = len(q)
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    along = np.where(length[:, None] > 0.0, d / np.where(length > 0.0, length, 1.0)[:, None], [1.0, 0.0])
    alpha = np.arctan2(along[:, 1], along[:, 0])
    w = u[:, 1]
    turning = w != 0.0
    j0 = np.floor((q[:, 2] - alpha) / (0.5 * np.pi))
    j = j0[:, None] + np.arange(-5, 7)  # heading - alpha = j pi / 2 within one turn either way of the start
    with np.errstate(over="ignore"):  # a subnormal turn rate: a turn of inf s, outside every step (the same values)
        span = np.minimum(dt, np.where(turning, 2.0 * np.pi / np.where(turning, np.abs(w), 1.0), dt))
        turn = (alpha[:, None] + j * 0.5 * np.pi - q[:, 2, None]) / np.where(turning, w, 1.0)[:, None]
    turn = np.where(turning[:, None] & (turn > 0.0) & (turn < span[:, None]), turn, np.nan)
    edges = np.sort(np.column_stack([np.zeros(n), turn, span]), axis=1)  # NaN last
    cands = [edges]
    lo, hi = edges[:, :-1], edges[:, 1:]
    for target in ("start", "end", "across"):
        cands.append(_roots(q, u, a, along, length, target, lo, hi))
    tau = np.concatenate(cands, axis=1)
    ok = np.isfinite(tau)
    tau_ = np.where(ok, tau, 0.0)
    p = arc_step(np.repeat(q[:, None], tau.shape[1], axis=1), np.repeat(u[:, None], tau.shape[1], axis=1), tau_)
    dist = np.where(ok, segment_distance_pairs(p[..., :2], a[:, None], b[:, None]), np.inf)
    stand = np.zeros((n, 3))
    for end in (a, b):  # beyond the segment's ends: the closest instants to the ends themselves
        stand[:, :2] = end
        d_end, t_end, _ = arc_min_bounds(q, u, stand, np.zeros((n, 2)), span)
        dist = np.column_stack([dist, d_end])
        tau_ = np.column_stack([tau_, t_end])
    best = np.argmin(dist, axis=1)
    rows = np.arange(n)
    return dist[rows, best], tau_[rows, best]


def segment_distance_pairs(p: Array, a: Array, b: Array) -> Array:
    """Distance from points ``p`` (..., 2) to the segments ``a``-``b`` broadcast with them (..., 2)."""
    d = b - a
    dd = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    w = p - a
    t = np.clip((w[..., 0] * d[..., 0] + w[..., 1] * d[..., 1]) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    rx, ry = w[..., 0] - t * d[..., 0], w[..., 1] - t * d[..., 1]
    return np.asarray(np.hypot(rx, ry))


def _coordinate(q: Array, u: Array, a: Array, along: Array, length: Array, target: str, tau: Array) -> Array:
    """The coordinate whose root is sought, at times ``tau`` (n, m): along the segment less 0 or its length, or
    across it."""
    p = arc_step(np.repeat(q[:, None], tau.shape[1], axis=1), np.repeat(u[:, None], tau.shape[1], axis=1), tau)
    r = p[..., :2] - a[:, None]
    if target == "across":
        return np.asarray(along[:, None, 0] * r[..., 1] - along[:, None, 1] * r[..., 0])
    s = along[:, None, 0] * r[..., 0] + along[:, None, 1] * r[..., 1]
    return np.asarray(s - (length[:, None] if target == "end" else 0.0))


def _roots(q: Array, u: Array, a: Array, along: Array, length: Array, target: str, lo: Array,
           hi: Array) -> Array:
    """The root in each monotone piece ``[lo, hi]`` (n, m) of a coordinate (NaN where it has none there)."""
    valid = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    lo_ = np.where(valid, lo, 0.0)
    hi_ = np.where(valid, hi, 0.0)
    f_lo = _coordinate(q, u, a, along, length, target, lo_)
    f_hi = _coordinate(q, u, a, along, length, target, hi_)
    valid &= (f_lo <= 0.0) != (f_hi <= 0.0)
    rising = f_lo <= 0.0
    for _ in range(BISECT):
        mid = 0.5 * (lo_ + hi_)
        below = _coordinate(q, u, a, along, length, target, mid) <= 0.0
        go_up = below == rising
        lo_ = np.where(go_up, mid, lo_)
        hi_ = np.where(go_up, hi_, mid)
    return np.where(valid, 0.5 * (lo_ + hi_), np.nan)


def polygon_signed_distance(p: ArrayLike, vertices: ArrayLike, starts: ArrayLike) -> Array:
    """Signed distance from points ``p`` (..., 2) to polygons: (..., P), negative inside.

    ``vertices`` (V, 2) holds the polygons' vertices one after the other,
    polygon ``k`` being ``vertices[starts[k]:starts[k + 1]]`` (``starts``
    (P + 1,), increasing, each polygon with at least 3 vertices). Inside is
    the even-odd rule: a ray from the point crosses the boundary an odd
    number of times.
    """
    p = np.asarray(p, dtype=float)
    vertices = np.asarray(vertices, dtype=float)
    starts = np.asarray(starts, dtype=np.int64)
    a, b = _edges(vertices, starts)
    P = len(starts) - 1
    dist = segment_distance(p, a, b)  # (..., E)
    x, y = p[..., 0, None], p[..., 1, None]
    crosses = ((a[:, 1] > y) != (b[:, 1] > y)) & (
        x < a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0))
    out = np.empty((*p.shape[:-1], P))
    for k in range(P):
        edges = slice(starts[k], starts[k + 1])
        near = dist[..., edges].min(axis=-1)
        out[..., k] = np.where(crosses[..., edges].sum(axis=-1) % 2 == 1, -near, near)
    return out


def _edges(vertices: Array, starts: IntArray) -> tuple[Array, Array]:
    """Each polygon's edges, edge ``v`` from vertex ``v`` to the next (the last back to the first)."""
    nxt = np.arange(len(vertices)) + 1
    nxt[starts[1:] - 1] = starts[:-1]
    return vertices, vertices[nxt]


def _direction(x: Array) -> Array:
    """Unit vectors along ``x`` (..., 2); ``(1, 0)`` where ``x`` is zero."""
    n = np.hypot(x[..., 0], x[..., 1])[..., None]
    return np.where(n > 0.0, x / np.where(n > 0.0, n, 1.0), np.array([1.0, 0.0]))


@dataclass(frozen=True, eq=False)
class Nearest:
    """Each point's nearest obstacle (:meth:`Obstacles.nearest`), arrays of the points' leading shape.

    Attributes
    ----------
    which : int array (...)
        Its declared index.
    clearance : float array (...)
        The signed distance to it (negative inside).
    point, normal, velocity : float arrays (..., 2)
        Its closest boundary point, the unit normal there towards the free side, and the point's velocity
        (a moving circle's; zero for the rest).
    """

    which: IntArray
    clearance: Array
    point: Array
    normal: Array
    velocity: Array


@dataclass(frozen=True, eq=False)
class Obstacles:
    """A set of obstacles, each kind packed into arrays; ``kind``/``index`` give the declared order.

    Build with :meth:`from_shapes`. ``circles`` (C, 3) ``(cx, cy, r)`` at
    ``t = 0``, ``velocity`` (C, 2), ``walls`` (W, 4) ``(x0, y0, x1, y1)``,
    ``vertices`` (V, 2) and ``starts`` (P + 1,) the polygons
    (:func:`polygon_signed_distance`), ``names`` one per obstacle.
    """

    circles: Array
    velocity: Array
    walls: Array
    vertices: Array
    starts: IntArray
    kind: IntArray
    index: IntArray
    names: tuple[str, ...] = field(default=())

    @classmethod
    def from_shapes(cls, shapes: Sequence[dict[str, object]]) -> Obstacles:
        """From dicts with ``kind`` (:data:`KINDS`) and ``name``: a circle's ``center``, ``radius`` and optional
        ``velocity``, a wall's ``start`` and ``end``, a polygon's ``vertices``.

        Raises
        ------
        ValueError
            One line naming the obstacle and what was expected.
        """
        circles: list[list[float]] = []
        velocity: list[list[float]] = []
        walls: list[list[float]] = []
        vertices: list[list[float]] = []
        starts = [0]
        kind: list[int] = []
        index: list[int] = []
        names: list[str] = []
        for k, shape in enumerate(shapes):
            try:
                name, what, values = _read_shape(shape, k, names)
            except ValueError as err:  # the message as it is, and which shape
                raise ShapeError(str(err), k) from None
            names.append(name)
            if what == "circle":
                circles.append(values[0][:3])
                velocity.append(values[0][3:])
                index.append(len(circles) - 1)
            elif what == "wall":
                walls.append(values[0])
                index.append(len(walls) - 1)
            else:
                vertices.extend(values)
                starts.append(len(vertices))
                index.append(len(starts) - 2)
            kind.append(KINDS.index(what))
        return cls(np.array(circles, dtype=float).reshape(-1, 3), np.array(velocity, dtype=float).reshape(-1, 2),
                   np.array(walls, dtype=float).reshape(-1, 4), np.array(vertices, dtype=float).reshape(-1, 2),
                   np.array(starts, dtype=np.int64), np.array(kind, dtype=np.int64),
                   np.array(index, dtype=np.int64), tuple(names))

    def __len__(self) -> int:
        return len(self.kind)

    def segments(self) -> tuple[Array, IntArray]:
        """Every segment, walls then polygon edges: ``(S, 4)`` ``(x0, y0, x1, y1)`` and the obstacle of each (S,)."""
        a, b = _edges(self.vertices, self.starts)
        edge_of = np.repeat(np.arange(len(self.starts) - 1), np.diff(self.starts))  # polygon of each edge
        seg = np.concatenate([self.walls, np.concatenate([a, b], axis=1)])
        owner = np.concatenate([self._declared(_WALL, np.arange(len(self.walls))), self._declared(_POLYGON, edge_of)])
        return seg, owner

    def circle_owner(self) -> IntArray:
        """The declared index of every circle (C,)."""
        return self._declared(_CIRCLE, np.arange(len(self.circles)))

    def _declared(self, code: int, which: IntArray) -> IntArray:
        """The declared indices of the obstacles of kind ``code`` numbered ``which`` within their kind."""
        of_kind = np.nonzero(self.kind == code)[0]  # in declared order, so of_kind[index] = k
        return np.asarray(of_kind[np.asarray(which, dtype=np.int64)], dtype=np.int64)

    def centres(self, t: ArrayLike = 0.0) -> Array:
        """The circles' centres at time ``t`` (a time or an array of them, shape ``(...)``): (..., C, 2)."""
        return np.asarray(self.circles[:, :2] + np.asarray(t, dtype=float)[..., None, None] * self.velocity)

    def signed_distance(self, p: ArrayLike, t: ArrayLike = 0.0) -> Array:
        """Signed distance from points ``p`` (..., 2) at time ``t`` (scalar or broadcastable to ``p``'s leading
        shape) to every obstacle: (..., K), in the declared order."""
        p = np.asarray(p, dtype=float)
        out = np.empty((*p.shape[:-1], len(self)))
        if len(self.circles):
            c = self.centres(t)  # (..., C, 2)
            r = p[..., None, :] - c
            out[..., self.kind == _CIRCLE] = np.hypot(r[..., 0], r[..., 1]) - self.circles[:, 2]
        if len(self.walls):
            out[..., self.kind == _WALL] = segment_distance(p, self.walls[:, :2], self.walls[:, 2:])
        if len(self.starts) > 1:
            out[..., self.kind == _POLYGON] = polygon_signed_distance(p, self.vertices, self.starts)
        return out

    def nearest(self, p: ArrayLike, t: ArrayLike = 0.0) -> Nearest:
        """The nearest obstacle of each point ``p`` (..., 2) at time ``t``: its closest boundary point and more.

        The closest point of a circle is on its rim towards ``p``; of a wall or a polygon the foot of ``p`` on
        its nearest segment (an edge, for a polygon). ``normal`` points from the obstacle to the free side:
        from the closest point to ``p``, reversed inside a polygon or a circle.
        """
        p = np.asarray(p, dtype=float)
        sd = self.signed_distance(p, t)  # (..., K)
        which = np.argmin(sd, axis=-1)
        clearance = np.take_along_axis(sd, which[..., None], axis=-1)[..., 0]
        point = np.zeros_like(p)
        outward = np.zeros_like(p)
        velocity = np.zeros_like(p)
        if len(self.circles):
            c = np.broadcast_to(self.centres(t), (*p.shape[:-1], len(self.circles), 2))
            own = self.circle_owner()
            at = np.maximum(np.searchsorted(own, which), 0).clip(max=len(own) - 1)  # circle of ``which``, if one
            is_c = own[at] == which
            centre = np.take_along_axis(c, at[..., None, None], axis=-2)[..., 0, :]
            away = _direction(p - centre)
            rim = self.circles[at, 2]
            point = np.where(is_c[..., None], centre + rim[..., None] * away, point)
            outward = np.where(is_c[..., None], away, outward)
            velocity = np.where(is_c[..., None], self.velocity[at], velocity)
        seg, owner = self.segments()
        if len(seg):
            a, b = seg[:, :2], seg[:, 2:]
            d = b - a
            dd = np.sum(d * d, axis=-1)
            s = np.clip(np.sum((p[..., None, :] - a) * d, axis=-1) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
            foot = a + s[..., None] * d  # (..., S, 2)
            gap = np.hypot(*np.moveaxis(p[..., None, :] - foot, -1, 0))
            best = np.argmin(np.where(owner == which[..., None], gap, np.inf), axis=-1)
            is_s = np.isin(which, owner)
            near = np.take_along_axis(foot, best[..., None, None], axis=-2)[..., 0, :]
            sign = np.where(clearance < 0.0, -1.0, 1.0)[..., None]
            point = np.where(is_s[..., None], near, point)
            outward = np.where(is_s[..., None], sign * _direction(p - near), outward)
        return Nearest(which=which, clearance=clearance, point=point, normal=outward, velocity=velocity)


def _read_shape(shape: object, k: int, names: list[str]) -> tuple[str, str, list[list[float]]]:
    """Shape ``k`` checked: its name, kind and numbers (a circle's ``[cx, cy, r, vx, vy]``, a wall's
    ``[x0, y0, x1, y1]``, a polygon's vertices); a ValueError of one line otherwise."""
    if not isinstance(shape, Mapping):
        raise ValueError(f"obstacle {k}: expected a dict of its keys (kind, name, ...), got {type(shape).__name__}")
    name = str(shape.get("name") or f"O{k + 1}")
    if name in names:
        raise ValueError(f"obstacle {name!r}: name: expected a name of its own, got one used before")
    what = shape.get("kind")
    if what not in KINDS:
        raise ValueError(f"obstacle {name!r}: kind: expected one of {', '.join(KINDS)}, got {what!r}")
    takes = sum(KEYS[str(what)], ())
    extra = sorted(set(shape) - {"kind", "name", *takes})
    if extra:
        raise ValueError(f"obstacle {name!r}: {extra[0]}: a {what} takes {', '.join(takes)}, not {extra[0]}")
    if what == "circle":
        center, radius = _point(shape, "center", name), _number(shape, "radius", name)
        if not radius > 0.0:
            raise ValueError(f"obstacle {name!r}: radius: expected > 0, got {radius!r}")
        vel = _point(shape, "velocity", name) if shape.get("velocity") is not None else [0.0, 0.0]
        return name, what, [[*center, radius, *vel]]
    if what == "wall":
        a, b = _point(shape, "start", name), _point(shape, "end", name)
        if a == b:
            raise ValueError(f"obstacle {name!r}: end: expected a wall of some length, got end = start = {a}")
        return name, what, [[*a, *b]]
    return name, str(what), _polygon(shape, name)


class ShapeError(ValueError):
    """A shape :meth:`Obstacles.from_shapes` refuses: the one-line message, and ``index``, the shape's place."""

    def __init__(self, message: str, index: int) -> None:
        super().__init__(message)
        self.index = index


def same_obstacles(a: Obstacles | None, b: Obstacles | None) -> bool:
    """Whether two sets (or ``None``: none) hold the same obstacles: the same kinds, names and numbers."""
    if a is None or b is None:
        return a is b or len(a or b or ()) == 0
    return a is b or (a.names == b.names and all(
        np.array_equal(getattr(a, f), getattr(b, f))
        for f in ("circles", "velocity", "walls", "vertices", "starts", "kind", "index")))


def _number(shape: Mapping[str, object], key: str, name: str) -> float:
    value = shape.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not abs(value) <= MAX_MAGNITUDE:
        raise ValueError(f"obstacle {name!r}: {key}: expected a finite number of magnitude at most "
                         f"{MAX_MAGNITUDE:g}, got {_short(value)}")
    return float(value)


def _point(shape: Mapping[str, object], key: str, name: str) -> list[float]:
    value = shape.get(key)
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= MAX_MAGNITUDE
                       for v in value)):
        raise ValueError(f"obstacle {name!r}: {key}: expected [x, y] (two finite numbers of magnitude at most "
                         f"{MAX_MAGNITUDE:g}), got {_short(value)}")
    return [float(value[0]), float(value[1])]


def _short(value: object) -> str:
    """``repr(value)``, or for a long list its length only (messages stay one short line)."""
    if isinstance(value, (list, tuple)) and len(value) > 8:
        return f"a list of {len(value):,} items"
    return repr(value)


def _polygon(shape: Mapping[str, object], name: str) -> list[list[float]]:
    value = shape.get("vertices")
    if not isinstance(value, (list, tuple)) or not 3 <= len(value) <= MAX_VERTICES:
        raise ValueError(f"obstacle {name!r}: vertices: expected 3 to {MAX_VERTICES:,} points [x, y] "
                         f"(formation.obstacles.MAX_VERTICES), got {_short(value)}")
    vs = [_point({"vertex": v}, "vertex", name) for v in value]
    n = len(vs)
    for k in range(n):
        if vs[k] == vs[k - 1]:
            raise ValueError(f"obstacle {name!r}: vertices: expected each vertex once, got vertex {k} repeating "
                             f"vertex {(k - 1) % n} at {vs[k]} (the outline closes by itself: do not repeat the "
                             "first vertex at the end)")
    area = 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(vs, vs[1:] + vs[:1], strict=True))
    if area == 0.0:
        raise ValueError(f"obstacle {name!r}: vertices: expected a polygon with an area, got {_short(value)}")
    crossing = _crossing(np.array(vs))
    if crossing is not None:
        raise ValueError(f"obstacle {name!r}: vertices: expected a polygon whose edges do not cross, "
                         f"edges {crossing[0]} and {crossing[1]} cross")
    return vs


def _crossing(v: Array) -> tuple[int, int] | None:
    """The first pair of edges ``i < j``, not adjacent, that meet (touching included); ``None`` if none."""
    n = len(v)
    a, b = v, np.roll(v, -1, axis=0)  # edge i from vertex i to the next
    i, j = np.triu_indices(n, 2)
    keep = (j + 1) % n != i  # the last edge and the first are adjacent
    i, j = i[keep], j[keep]

    def orient(p: Array, q: Array, r: Array) -> Array:
        return np.asarray((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))

    def within(p: Array, q: Array, r: Array) -> Array:  # r on the line p-q: inside the box
        return np.asarray((np.minimum(p, q) <= r).all(axis=1) & (r <= np.maximum(p, q)).all(axis=1))

    A, B, C, E = a[i], b[i], a[j], b[j]
    o1, o2, o3, o4 = orient(A, B, C), orient(A, B, E), orient(C, E, A), orient(C, E, B)
    proper = ((o1 > 0) != (o2 > 0)) & ((o3 > 0) != (o4 > 0)) & (o1 != 0) & (o2 != 0) & (o3 != 0) & (o4 != 0)
    touch = ((o1 == 0) & within(A, B, C)) | ((o2 == 0) & within(A, B, E)) | ((o3 == 0) & within(C, E, A)) \
        | ((o4 == 0) & within(C, E, B))
    hit = np.flatnonzero(proper | touch)
    return None if not hit.size else (int(i[hit[0]]), int(j[hit[0]]))
