"""Every robot's closest signed distance to every obstacle, at the steps and between them along the exact arcs.

The body of radius ``D`` touches an obstacle when its control point's signed
distance (:meth:`formation.obstacles.Obstacles.signed_distance`) falls
below ``D``. :class:`ObstacleTally` folds into a
:class:`~formation.metrics.Tally` each robot's smallest signed distance to
each obstacle (``min_clearance``, (B, N, K)) over continuous time:

* at the steps (``min_clearance_at_steps``), and
* inside every step, along the arc of the held velocity: a circle's closest
  approach by the arcs' law with its centre as a robot moving straight
  (:func:`formation.obstacles.arc_circle_min`), a wall's or a polygon
  edge's by :func:`formation.obstacles.arc_segment_min`; a step's value
  counts where it is more than ``DIP`` below both of the step's ends
  (as the pairs' dips: :mod:`formation.arc_tally`).

Outside an obstacle the figure is its distance; inside a polygon it is the
step ends' (negative) signed distance or the edges' distance along the step,
at most the true value. In both cases it falls below ``D`` exactly when the
body touches (to ``DIP``, 1e-6 m): outside, an edge's distance is the
signed distance; to get inside, the point crosses an edge (distance 0) or is
inside at a step's end.

Few steps reach the laws. Along an arc the distance ``h`` to a convex
primitive (a circle, a segment) is convex but for the arc's curvature:
``h'' >= -|v omega|``, so ``h`` lies above its two end tangents less
``|v omega| dt^2 / 2``; with :func:`formation.arcs.ends_bound` this clears a
step that surely has no dip deeper than ``DIP`` and surely cannot lower the
running minimum nor reach ``D`` from above (a robot heading straight at or
away from an obstacle, or far from it). The result is the same without it
(``prefilter=False``), only slower.

Contact episodes (``obstacle-contact`` events, :meth:`ObstacleTally.events`)
are read from the instants found below ``D``: the steps, and the closest
instants inside the steps whose dip reaches below ``D``. An episode starts at
the first such instant after a step out of contact.
"""

from __future__ import annotations

import numpy as np

from formation.arc_tally import fold_least, lexmin
from formation.arcs import DIP, ends_bound, skip_margin
from formation.contract import OBSTACLE_CONTACT
from formation.kinematics import Array, IntArray
from formation.kinematics import step as arc_step
from formation.metrics import Tally
from formation.obstacles import Obstacles, arc_circle_min, arc_segment_min

__all__ = ["ObstacleTally"]


class ObstacleTally:
    """Each robot's closest signed distance to each obstacle over continuous time, folded into a tally.

    :meth:`observe` takes the poses at every step, :meth:`add` every step's
    motion; the laws run on the queued steps in batches of :data:`QUEUE`,
    and :meth:`finish` writes ``min_clearance`` and ``t_min_clearance``.
    ``D`` (B,) is each scenario's body radius (the contact episodes).
    """

    #: Robot-primitive steps queued before the laws run on them.
    QUEUE = 4096

    def __init__(self, tally: Tally, obstacles: Obstacles, dt: float, D: Array, *, prefilter: bool = True) -> None:
        self.tally, self.obstacles, self.dt, self.prefilter = tally, obstacles, float(dt), prefilter
        self.D = np.asarray(D, dtype=float)
        B, N, K = tally.min_clearance.shape
        self.seg, seg_owner = obstacles.segments()
        self.owner = np.concatenate([obstacles.circle_owner(), seg_owner])  # circles first, then segments
        self.C = len(obstacles.circles)
        P = self.C + len(self.seg)
        self.dip = np.full((B, N, K), np.inf)  # each robot's smallest dip so far to each obstacle, and its time
        self.t_dip = np.zeros((B, N, K))
        self._m = np.full((B, N, P), np.inf)  # each robot's smallest distance to each primitive at the steps
        self._queue: list[tuple[np.ndarray, ...]] = []
        self._queued = 0
        self._touch: list[tuple[np.ndarray, ...]] = []  # instants below D: (b, i, k, 2 x step [+ 1 inside], t, x, y)
        self._prev: tuple[Array, Array] | None = None

    # -- at the steps --------------------------------------------------------
    def observe(self, step: int, t: float, q: Array, mode: IntArray) -> None:
        """Fold in the poses ``q`` (B, N, 3) at step ``step``, time ``t``: the signed distances at the steps
        (``mode`` (B, N): the robots' modes, for the events)."""
        sd = self.obstacles.signed_distance(q[..., :2], t)  # (B, N, K)
        tl = self.tally
        for d, when in ((tl.min_clearance_at_steps, tl.t_min_clearance_at_steps),
                        (tl.min_clearance, tl.t_min_clearance)):
            closer = sd < d
            np.minimum(d, sd, out=d)
            np.copyto(when, t, where=closer)
        b, i, k = np.nonzero(sd < self.D[:, None, None])
        if b.size:
            self._touch.append((b, i, k, np.full(b.size, 2 * step), mode[b, i], np.full(b.size, t), q[b, i, 0],
                                q[b, i, 1]))

    # -- between them ----------------------------------------------------------
    def add(self, step: int, t: float, q: Array, u: Array, q_next: Array, mode: IntArray) -> None:
        """The step ``step`` from ``t``: poses ``q`` (B, N, 3), velocities ``u`` (B, N, 2) held over it, poses
        ``q_next`` at its end, ``mode`` (B, N) the robots' modes over it."""
        if not self._m.shape[-1]:
            return
        d0, g0 = self._distances(q, t) if self._prev is None else self._prev
        d1, g1 = self._distances(q_next, t + self.dt)
        self._prev = (d1, g1)
        m = self._m = np.minimum(self._m, np.minimum(d0, d1))
        if self.prefilter:
            b, i, p = self._uncleared(q, u, q_next, d0, g0, d1, g1, m, t)
        else:
            b, i, p = (x.ravel() for x in np.indices(d0.shape))
        if b.size:
            pad = self._pad(q, u)[b]
            below = np.minimum(d0[b, i, p], d1[b, i, p]) - (DIP + pad)
            self._queue.append((b, i, p, q[b, i, :3], u[b, i], np.full(b.size, step), mode[b, i], below))
            self._queued += b.size
            if self._queued >= self.QUEUE:
                self._run()

    def _distances(self, q: Array, t: float) -> tuple[Array, Array]:
        """Each robot's distance to each primitive (B, N, P): signed for a circle, to the segment for a segment;
        and the unit gradient (B, N, P, 2) (zero where it is not defined)."""
        p = q[..., None, :2]
        c = self.obstacles.circles
        centre = self.obstacles.centres(t)
        near = np.concatenate([np.broadcast_to(centre, (*q.shape[:-1], self.C, 2)),
                               _closest(p, self.seg[:, :2], self.seg[:, 2:])], axis=-2)
        r = p - near
        dist = np.hypot(r[..., 0], r[..., 1])
        grad = r / np.where(dist > 0.0, dist, np.inf)[..., None]
        dist[..., : self.C] -= c[:, 2]
        return dist, grad

    def _pad(self, q: Array, u: Array) -> Array:
        """Each scenario's rounding margin (B,): the arcs' margin at the step's coordinate scale."""
        obs = self.obstacles
        ext = [np.abs(q[..., :2]).max(axis=(1, 2))]
        if len(self.seg) or self.C:
            far = max(np.abs(self.seg).max(initial=0.0), np.abs(obs.circles).max(initial=0.0))
            ext.append(np.full(len(q), far))
        return skip_margin(np.max(ext, axis=0) + 2.0 * np.abs(u[..., 0]).max(axis=1) * self.dt)

    def _uncleared(self, q: Array, u: Array, q_next: Array, d0: Array, g0: Array, d1: Array, g1: Array, m: Array,
                   t: float) -> tuple[IntArray, IntArray, IntArray]:
        """The (scenario, robot, primitive) steps that no bound clears (module docstring)."""
        dt, C = self.dt, self.C
        vel = np.zeros((*d0.shape[-1:], 2))
        vel[:C] = self.obstacles.velocity
        v, w = u[..., 0:1], u[..., 1:2]
        e0 = np.stack([np.cos(q[..., 2:3]), np.sin(q[..., 2:3])], axis=-1)  # (B, N, 1, 2)
        e1 = np.stack([np.cos(q_next[..., 2:3]), np.sin(q_next[..., 2:3])], axis=-1)
        rel0, rel1 = v[..., None] * e0 - vel, v[..., None] * e1 - vel  # (B, N, P, 2)
        s0 = (g0 * rel0).sum(axis=-1)  # h'(0), h'(dt)
        s1 = (g1 * rel1).sum(axis=-1)
        speed = np.abs(v) + np.hypot(vel[:, 0], vel[:, 1])
        curv = np.abs(v * w)
        # h + curv tau^2 / 2 is convex: above its tangents at both ends; their max is least at an end or where
        # they cross
        f1 = d1 + 0.5 * curv * dt * dt
        k1 = s1 + curv * dt
        L = np.minimum(np.maximum(d0, f1 - k1 * dt), np.maximum(d0 + s0 * dt, f1))
        cross = (f1 - k1 * dt - d0) / np.where(s0 != k1, s0 - k1, np.inf)  # tau where the tangents meet
        inside = (cross > 0.0) & (cross < dt)
        L = np.where(inside, np.minimum(L, d0 + s0 * np.where(inside, cross, 0.0)), L)
        low = np.maximum(L - 0.5 * curv * dt * dt, ends_bound(d0, d1, speed, dt))
        ok = np.any(g0 != 0.0, axis=-1) & np.any(g1 != 0.0, axis=-1)  # a gradient at both ends
        pad = self._pad(q, u)[:, None, None]
        end = np.minimum(d0, d1)
        dips = low < end - DIP - pad
        matters = (low < m + pad) | ((low < self.D[:, None, None] + pad) & (end >= self.D[:, None, None]))
        b, i, p = np.nonzero(~(ok & np.isfinite(low)) | (dips & matters))
        return b, i, p

    def _run(self) -> None:
        """The laws on the queued steps; their dips folded into :attr:`dip`, the ones below ``D`` kept."""
        if not self._queue:
            return
        b, i, p, q, u, step, mode, below = (np.concatenate(c) for c in zip(*self._queue, strict=True))
        self._queue, self._queued = [], 0
        t0 = step * self.dt
        d = np.empty(b.size)
        tau = np.empty(b.size)
        circ = p < self.C
        if circ.any():
            c = p[circ]
            d[circ], tau[circ], _ = arc_circle_min(q[circ], u[circ], self.dt, self.obstacles.circles[c],
                                                   self.obstacles.velocity[c], t0[circ])
        seg = ~circ
        if seg.any():
            s = self.seg[p[seg] - self.C]
            d[seg], tau[seg] = arc_segment_min(q[seg], u[seg], self.dt, s[:, :2], s[:, 2:])
        dip = d < below
        b, i, k, d, when, q, u, step, tau, mode = b[dip], i[dip], self.owner[p[dip]], d[dip], (t0 + tau)[dip], \
            q[dip], u[dip], step[dip], tau[dip], mode[dip]
        if not b.size:
            return
        touch = d < self.D[b]
        if touch.any():
            at = arc_step(q[touch], u[touch], tau[touch])
            self._touch.append((b[touch], i[touch], k[touch], 2 * step[touch] + 1, mode[touch], when[touch],
                                at[:, 0], at[:, 1]))
        fold_least(self.dip, self.t_dip, (b, i, k), d, when)

    def finish(self) -> None:
        """Run the queue and write the tally's ``min_clearance``, ``t_min_clearance``: steps and dips together."""
        self._run()
        tl = self.tally
        upd = lexmin(tl.min_clearance_at_steps, tl.t_min_clearance_at_steps, self.dip, self.t_dip)
        tl.min_clearance[...] = np.where(upd, self.dip, tl.min_clearance_at_steps)
        tl.t_min_clearance[...] = np.where(upd, self.t_dip, tl.t_min_clearance_at_steps)

    def events(self) -> dict[str, Array | IntArray]:
        """The start of every contact episode as :class:`~formation.events.EventLog` columns (``obstacle-contact``
        rows, ``other`` the obstacle), in time order (after :meth:`finish`)."""
        if not self._touch:
            return {}
        cols = [np.concatenate(c) for c in zip(*self._touch, strict=True)]
        b, i, k, s, mode = (np.asarray(c, dtype=np.int64) for c in cols[:5])
        t, x, y = cols[5:]
        N, K = self.dip.shape[1:]
        key = (b * N + i) * K + k
        order = np.lexsort((s, key))
        key, s = key[order], s[order]
        # a new episode: another robot or obstacle, or a step out of contact strictly between two instants found
        # (an even instant: 2 x step; inside step k is 2k + 1)
        gap = (s[1:] - s[:-1] > 2) | ((s[1:] - s[:-1] == 2) & (s[1:] % 2 == 1))
        first = order[np.r_[True, (key[1:] != key[:-1]) | gap]]
        first = first[np.lexsort((cols[3][first], t[first]))]
        n = first.size
        return {"t": t[first], "batch": b[first], "robot": i[first], "kind": np.full(n, OBSTACLE_CONTACT),
                "case": np.zeros(n, dtype=np.int64), "mode": mode[first], "leader1": np.full(n, -1),
                "leader2": np.full(n, -1), "l1d": np.full(n, np.nan), "l2d": np.full(n, np.nan), "x": x[first],
                "y": y[first], "other": k[first]}


def _closest(p: Array, a: Array, b: Array) -> Array:
    """The closest point of each segment ``a``-``b`` (S, 2) to the points ``p`` (..., 1, 2): (..., S, 2)."""
    d = b - a
    dd = (d * d).sum(axis=-1)
    w = p - a
    s = np.clip((w * d).sum(axis=-1) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
    return a + s[..., None] * d

