"""The pairs' closest distance between the steps, along the exact arcs: the numpy engine's part of the tally.

A :class:`~formation.metrics.Tally` folds in every pair's distance at the
steps. Between two steps both robots of a pair move on the arcs of their
held velocities (:func:`formation.kinematics.step`), and the pair may come
closer than at either step: :class:`ArcTally` adds those *dips*. The
tally's ``min_distance`` is then, for each pair, the smallest of

* its distances at the steps (``min_distance_at_steps``), and
* every step's closest distance along the arcs
  (:func:`formation.arcs.arc_min_distance`, certified to
  :data:`formation.arcs.TOL`, 1e-9 m) that is more than ``DIP + margin``
  below both of the step's ends (:data:`formation.arcs.DIP`, 1e-6 m, and
  :func:`formation.arcs.skip_margin`, below 1e-9 m up to 17 km);

with its time (a step's time, or ``t + tau`` inside a step; the earliest of
equal values). So it is at most the minimum at the steps, and at most
``DIP`` (plus the margin) above the smallest distance over continuous time.
Both parts are order-free (the least value, then the earliest time), so the
law's work can be queued and done in batches, and the compiled engine
(:mod:`formation.engine._pairs`) gets the same result to the last bit.

Few pairs reach the law: the cheap bounds of :mod:`formation.arcs` clear a
pair whose distance over the step surely stays above its running minimum
(:func:`~formation.arcs.ends_bound`), only falls or only rises
(:func:`~formation.arcs.monotone`), or surely dips less than ``DIP``
below its ends (:func:`~formation.arcs.taylor_bound`: robots in
formation). None of these can have a dip that counts, so the result is the
same without them (``prefilter=False``), only slower.
"""

from __future__ import annotations

import numpy as np

from formation.arcs import (
    DIP,
    arc_min_distance,
    cannot_lower,
    ends_bound,
    monotone,
    relative_speed,
    skip_margin,
    taylor_bound,
)
from formation.kinematics import Array, BoolArray, IntArray
from formation.metrics import Tally

__all__ = ["ArcTally", "fold_least", "lexmin"]


def lexmin(d: Array, t: Array, d2: Array, t2: Array) -> BoolArray:
    """Where ``(d2, t2)`` comes before ``(d, t)``: a smaller distance, or an equal one earlier."""
    return np.asarray((d2 < d) | ((d2 == d) & (t2 < t)))


def fold_least(dip: Array, t_dip: Array, at: tuple[IntArray, IntArray, IntArray], d: Array, when: Array) -> None:
    """Fold distances ``d`` found at times ``when`` into the cells ``at`` of ``dip`` and ``t_dip`` (3-D), in place:
    each cell keeps its least ``(distance, time)`` (:func:`lexmin`), whatever the order of the values."""
    b, i, j = at
    n1, n2 = dip.shape[1:]
    key = (b * n1 + i) * n2 + j
    order = np.lexsort((when, d, key))  # by cell, then distance, then time
    key, b, i, j, d, when = key[order], b[order], i[order], j[order], d[order], when[order]
    first = np.r_[True, key[1:] != key[:-1]]  # each cell's least (distance, time)
    b, i, j, d, when = b[first], i[first], j[first], d[first], when[first]
    upd = lexmin(dip[b, i, j], t_dip[b, i, j], d, when)
    dip[b[upd], i[upd], j[upd]] = d[upd]
    t_dip[b[upd], i[upd], j[upd]] = when[upd]


class ArcTally:
    """The dips of every pair along every step's arcs, folded into a :class:`~formation.metrics.Tally` at the end.

    Per step (:meth:`add`) the pairs the cheap bounds do not clear are
    queued; the law runs on the queue in one batch when it holds
    :data:`QUEUE` pairs, and :meth:`finish` (after the last step) runs the
    rest and writes ``min_distance`` and ``t_min_distance`` (module
    docstring). ``prefilter=False`` sends every pair of every step to the
    law: the same tally, slower.
    """

    #: Pairs queued before the law runs on them.
    QUEUE = 4096
    #: The sharper bounds run on the pairs the first one leaves when there are at least this many (on fewer the
    #: law, batched over steps, costs less than the bounds' fixed cost of a step).
    SHARP = 64

    def __init__(self, tally: Tally, dt: float, *, prefilter: bool = True) -> None:
        self.tally, self.dt, self.prefilter = tally, float(dt), prefilter
        B, N = tally.final_error.shape
        self.dip = np.full((B, N, N), np.inf)  # each pair's smallest dip so far (upper triangle) and its time
        self.t_dip = np.zeros((B, N, N))
        self._queue: list[tuple[np.ndarray, ...]] = []
        self._queued = 0
        iu, ju = np.triu_indices(N, 1)
        self._iu, self._ju = iu, ju
        self._m = np.full((B, len(iu)), np.inf)  # each pair's smallest distance at the steps so far (sqrt(d2))

    def add(self, t: float, q: Array, u: Array, q_next: Array) -> None:
        """The step from ``t``: poses ``q`` (B, N, 3) at ``t``, velocities ``u`` (B, N, 2) held over it, poses
        ``q_next`` at its end."""
        iu, ju = self._iu, self._ju
        if not len(iu):
            return
        dt = self.dt
        ends = np.concatenate([q[..., :2], q_next[..., :2]], axis=-1)  # (B, N, 4)
        diff = ends[:, iu] - ends[:, ju]  # (B, P, 4)
        speed = np.abs(u[..., 0])
        scale = np.abs(q[..., :2]).max(axis=(1, 2)) + 2.0 * speed.max(axis=1) * dt  # (B,)
        pad = skip_margin(scale)
        if self.prefilter:
            b, p = self._uncleared(q, u, diff, speed, scale, pad)
        else:
            b, p = np.divmod(np.arange(diff.shape[0] * len(iu)), len(iu))
        if not b.size:
            return
        i, j = iu[p], ju[p]
        s0 = np.hypot(diff[b, p, 0], diff[b, p, 1])  # the distances at the ends, as Tally.observe has them
        s1 = np.hypot(diff[b, p, 2], diff[b, p, 3])
        below = np.minimum(s0, s1) - (DIP + pad[b])  # a dip is below this
        self._queue.append((b, i, j, q[b, i, :3], u[b, i], q[b, j, :3], u[b, j], np.full(b.size, t), below))
        self._queued += b.size
        if self._queued >= self.QUEUE:
            self._run()

    def _uncleared(
        self, q: Array, u: Array, diff: Array, speed: Array, scale: Array, pad: Array
    ) -> tuple[IntArray, IntArray]:
        """The scenarios and pairs (indices into the pairs ``i < j``) that no cheap bound clears.

        ``diff`` (B, P, 4) holds each pair's ``p_i - p_j`` at the step's start
        and end, ``speed`` (B, N) the robots' ``|v|``, ``scale`` and ``pad``
        (B,) the step's coordinate scale and margin. First every pair gets
        :func:`~formation.arcs.ends_bound` with ``|v_i| + |v_j|`` against its
        running minimum at the steps (the dips only lower it further: a pair
        cleared against it is cleared); when at least :data:`SHARP` pairs are
        left, those get the sharper bounds (the law would cost more), else
        all go to the law.
        """
        iu, ju, dt = self._iu, self._ju, self.dt
        sq = diff * diff
        r0, r1 = np.sqrt(sq[..., 0] + sq[..., 1]), np.sqrt(sq[..., 2] + sq[..., 3])
        m = self._m = np.minimum(self._m, np.minimum(r0, r1))
        s = speed[:, iu] + speed[:, ju]
        lb = ends_bound(r0, r1, s, dt)
        b, p = np.nonzero(~cannot_lower(lb, m, pad[:, None]))
        if b.size < self.SHARP:
            return b, p
        i, j = iu[p], ju[p]
        v, w, th = u[b, :, 0], u[b, :, 1], q[b, :, 2]  # (n, N): the robots of each pair left
        k = np.arange(b.size)
        vx, vy = v * np.cos(th), v * np.sin(th)
        ax, ay, curv, jerk = -w * vy, w * vx, np.abs(v * w), np.abs(v) * w * w
        dx, dy = diff[b, p, 0], diff[b, p, 1]
        dvx, dvy, dax, day = vx[k, i] - vx[k, j], vy[k, i] - vy[k, j], ax[k, i] - ax[k, j], ay[k, i] - ay[k, j]
        c, jk, s, r0, r1, m, pb = curv[k, i] + curv[k, j], jerk[k, i] + jerk[k, j], s[b, p], r0[b, p], r1[b, p], \
            m[b, p], pad[b]
        rel = relative_speed(dvx, dvy, s, c, dt)
        low = np.maximum(ends_bound(r0, r1, rel, dt), taylor_bound(dx, dy, dvx, dvy, dax, day, r0, rel, c, jk, dt))
        clear = (cannot_lower(low, m, pb) | (low >= np.minimum(r0, r1) - DIP)  # above the minimum, or no dip
                 | monotone(dx, dy, dvx, dvy, dax, day, r0, rel, s, c, jk, dt, scale[b]))
        return b[~clear], p[~clear]

    def _run(self) -> None:
        """The law on the queued pairs; their dips folded into :attr:`dip`."""
        if not self._queue:
            return
        b, i, j, qi, ui, qj, uj, t, below = (np.concatenate(c) for c in zip(*self._queue, strict=True))
        self._queue, self._queued = [], 0
        dmin, tau = arc_min_distance(qi, ui, qj, uj, self.dt)
        dip = dmin < below
        b, i, j, d, when = b[dip], i[dip], j[dip], dmin[dip], (t + tau)[dip]
        if not b.size:
            return
        fold_least(self.dip, self.t_dip, (b, i, j), d, when)

    def finish(self) -> None:
        """Run the queue and write the tally's ``min_distance``, ``t_min_distance``: steps and dips together."""
        self._run()
        tl, iu, ju = self.tally, self._iu, self._ju
        d, t = self.dip.copy(), self.t_dip.copy()
        d[:, ju, iu], t[:, ju, iu] = d[:, iu, ju], t[:, iu, ju]
        upd = lexmin(tl.min_distance_at_steps, tl.t_min_distance_at_steps, d, t)
        tl.min_distance[...] = np.where(upd, d, tl.min_distance_at_steps)
        tl.t_min_distance[...] = np.where(upd, t, tl.t_min_distance_at_steps)
