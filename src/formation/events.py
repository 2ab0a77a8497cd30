"""The event log: guard crossings and mode switches, with time and place.

One schema, :data:`EVENT_COLUMNS` (the columns of ``events.csv``); one
function, :func:`detect_events`, turns a step's guard sign changes and mode
changes into rows; :class:`EventLog` keeps them for a batch and gives one
scenario's rows as dictionaries.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from formation.collision import crossings
from formation.contract import (
    INTERVENTION,  # an ``intervention`` row: a safety filter starts changing a robot's commands
    OBSTACLE_CONTACT,  # an ``obstacle-contact`` row: a body starts to touch an obstacle
)
from formation.kinematics import Array, BoolArray, IntArray
from formation.supervisor.base import Mode, ModeState, leader_label

__all__ = ["EVENT_COLUMNS", "EVENT_KINDS", "FORMATION_CHANGE", "INTERVENTION", "EventLog", "change_rows",
           "detect_events"]

#: What an event is: a collision detected (eq. 9), a switch into an l-l mode, a switch out of one, a safety
#: filter starting to change a robot's commands, a body starting to touch an obstacle (``other`` names it),
#: the formation changing (a row of the reference; ``other`` names the new formation).
EVENT_KINDS = ("collision", "switch-to-ll", "switch-to-vr", "intervention", "obstacle-contact", "formation-change")
#: The code of a ``formation-change`` row (the numpy engine's alone: the compiled one refuses formation changes).
FORMATION_CHANGE = 5
#: Columns of ``events.csv`` (the dictionaries of :meth:`EventLog.rows` also have ``mode``).
EVENT_COLUMNS = ("t", "robot", "event", "case", "leader1", "leader2", "l13d", "l23d", "x", "y", "other")


@dataclass(eq=False)
class EventLog:
    """Columnar event log of a batch; one entry per event.

    ``kind`` indexes :data:`EVENT_KINDS`; ``case`` is the new mode's case
    (1-4), 0 otherwise; ``mode`` is the mode code after the event; leaders
    use the codes of :mod:`formation.supervisor.base`.
    """

    t: list[float] = field(default_factory=list)
    batch: list[int] = field(default_factory=list)
    robot: list[int] = field(default_factory=list)
    kind: list[int] = field(default_factory=list)
    case: list[int] = field(default_factory=list)
    mode: list[int] = field(default_factory=list)
    leader1: list[int] = field(default_factory=list)
    leader2: list[int] = field(default_factory=list)
    l1d: list[float] = field(default_factory=list)
    l2d: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    other: list[int] = field(default_factory=list)

    def extend(self, rows: dict[str, Array | IntArray]) -> None:
        """Append the rows of a column dictionary (as made by :func:`detect_events`)."""
        for k, v in rows.items():
            getattr(self, k).extend(np.asarray(v).tolist())

    def __len__(self) -> int:
        return len(self.t)

    def counts(self, B: int) -> IntArray:
        """Number of events of each scenario of a batch of ``B``, shape (B,)."""
        return np.bincount(np.asarray(self.batch, dtype=np.int64), minlength=B)[:B].astype(np.int64)

    def count(self, b: int) -> int:
        """Number of events of scenario ``b``."""
        return int(np.sum(np.asarray(self.batch, dtype=np.int64) == b))

    def merge(self, rows: dict[str, Array | IntArray]) -> None:
        """Add rows of any times, keeping the log in time order (a stable sort: rows of one time keep theirs)."""
        self.extend(rows)
        order = np.argsort(np.asarray(self.t), kind="stable").tolist()
        for f in fields(self):
            column = getattr(self, f.name)
            column[:] = [column[k] for k in order]

    def rows(self, b: int, names: tuple[str, ...], modes: tuple[Mode, ...],
             obstacles: tuple[str, ...] = (), formations: tuple[str, ...] = ()) -> list[dict[str, Any]]:
        """Events of scenario ``b`` as dictionaries with :data:`EVENT_COLUMNS` and ``mode``; ``other`` of an
        ``obstacle-contact`` names the obstacle (``obstacles``: their names), of a ``formation-change`` the
        formation (``formations``: their names)."""
        others = {OBSTACLE_CONTACT: obstacles, FORMATION_CHANGE: formations}
        out = []
        for k in range(len(self.t)):
            if self.batch[k] != b:
                continue
            robot = names[self.robot[k]]
            ll = self.kind[k] == 1
            out.append(
                {
                    "t": self.t[k],
                    "robot": robot,
                    "event": EVENT_KINDS[self.kind[k]],
                    "case": self.case[k] if self.case[k] else None,
                    "leader1": leader_label(self.leader1[k], robot, names) if ll else "",
                    "leader2": leader_label(self.leader2[k], robot, names) if ll else "",
                    "l13d": self.l1d[k] if ll else None,
                    "l23d": self.l2d[k] if ll else None,
                    "x": self.x[k],
                    "y": self.y[k],
                    "other": others.get(self.kind[k], names)[self.other[k]]
                    if self.other[k] >= 0 else "",
                    "mode": modes[self.mode[k]].name,
                }
            )
        return out


def detect_events(
    t: float,
    q: Array,
    rho: Array,
    thr: Array,
    guard_prev: Array,
    old: ModeState,
    new: ModeState,
    modes: tuple[Mode, ...],
    started: BoolArray | None = None,
) -> tuple[dict[str, Array | IntArray], Array, BoolArray]:
    """Events of one step, the new guard values and the switch mask.

    Collision guards are ``g_ij = rho_ij - 2(D + d)`` (eq. 8-9); an event is a
    sign change from safe to collision (:func:`formation.collision.crossings`),
    logged for the lower-priority robot ``j`` with the other robot ``i``.
    A switch is a change of mode; it is logged with the new mode's case and
    the leaders and target lengths of the new state (``switch-to-ll``) or the
    robot the old mode was about (``switch-to-vr``). ``started`` (B, N) marks
    robots whose commands a safety filter starts changing at this step: an
    ``intervention`` row each, after the switches.

    Returns
    -------
    rows : dict of column arrays (see :class:`EventLog`)
    guard : (B, N, N) guard values now
    switched : bool (B, N)
    """
    guard = rho - thr[..., None]
    hit = crossings(guard_prev, guard)
    switched = new.mode != old.mode
    if not (hit.any() or switched.any() or (started is not None and started.any())):
        return {}, guard, switched
    hit &= np.triu(np.ones(hit.shape[-2:], dtype=bool), k=1)[None]  # i < j, once per pair
    cb, ci, cj = np.nonzero(hit)
    sb, sr = np.nonzero(switched)
    m = new.mode[sb, sr]
    is_ll = np.array([md.ll for md in modes], dtype=bool)
    cases = np.array([md.case for md in modes], dtype=np.int64)
    to_ll = is_ll[m]
    leader1, leader2, l1d, l2d, other_new = new.details(sb, sr)
    other_old = old.details(sb, sr)[4]
    nc = len(cb)
    rows = {
        "t": np.full(nc + len(sb), t),
        "batch": np.concatenate([cb, sb]),
        "robot": np.concatenate([cj, sr]),
        "kind": np.concatenate([np.zeros(nc, dtype=np.int64), np.where(to_ll, 1, 2)]),
        "case": np.concatenate([np.zeros(nc, dtype=np.int64), cases[m]]),
        "mode": np.concatenate([new.mode[cb, cj], m]),
        "leader1": np.concatenate([np.full(nc, -1), leader1]),
        "leader2": np.concatenate([np.full(nc, -1), leader2]),
        "l1d": np.concatenate([np.full(nc, np.nan), l1d]),
        "l2d": np.concatenate([np.full(nc, np.nan), l2d]),
        "x": np.concatenate([q[cb, cj, 0], q[sb, sr, 0]]),
        "y": np.concatenate([q[cb, cj, 1], q[sb, sr, 1]]),
        "other": np.concatenate([ci, np.where(to_ll, other_new, other_old)]),
    }
    if started is not None and started.any():
        ib, ir = np.nonzero(started)
        n = len(ib)
        more: dict[str, Array | IntArray] = {
            "t": np.full(n, t), "batch": ib, "robot": ir, "kind": np.full(n, INTERVENTION),
            "case": np.zeros(n, dtype=np.int64), "mode": new.mode[ib, ir], "leader1": np.full(n, -1),
            "leader2": np.full(n, -1), "l1d": np.full(n, np.nan), "l2d": np.full(n, np.nan),
            "x": q[ib, ir, 0], "y": q[ib, ir, 1], "other": np.full(n, -1),
        }
        rows = {k: np.concatenate([v, more[k]]) for k, v in rows.items()}
    return rows, guard, switched


def change_rows(t: float, q: Array, which: IntArray, changed: BoolArray, mode: IntArray) -> dict[str, Array | IntArray]:
    """The ``formation-change`` rows of one step: a row of the reference of every scenario whose formation
    changes (``changed`` (B,)) to formation ``which`` (B,), at its pose ``q`` (B, N, 3)."""
    b = np.flatnonzero(changed)
    n = len(b)
    return {
        "t": np.full(n, t), "batch": b, "robot": np.zeros(n, dtype=np.int64), "kind": np.full(n, FORMATION_CHANGE),
        "case": np.zeros(n, dtype=np.int64), "mode": mode[b, 0], "leader1": np.full(n, -1),
        "leader2": np.full(n, -1), "l1d": np.full(n, np.nan), "l2d": np.full(n, np.nan),
        "x": q[b, 0, 0], "y": q[b, 0, 1], "other": which[b],
    }
