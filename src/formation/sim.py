"""Fixed-step simulation: scenario (or a batch of them) + supervisor -> result.

One loop advances ``B`` scenarios of ``N`` robots with array operations::

    u_k, state = supervisor.step(t_k, q_k, state, plant)    # hold u_k over dt
    q_{k+1}   = kinematics.step(q_k, u_k, dt)               # exact arc step

Events (collision detections and switches) come from :func:`detect_events`,
the one function that turns guard sign changes and mode changes into log
rows. Metrics are accumulated at every step (:class:`formation.metrics.Tally`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation.collision import crossings
from formation.kinematics import Array, step
from formation.metrics import Tally, formation_error, summary
from formation.plant import Plant
from formation.scenario import Scenario
from formation.supervisor import MODE_NAMES, SupervisorState, get_supervisor
from formation.supervisor.base import CASE1, CASE4, Geometry, Supervisor, leader_label, takes_geometry

__all__ = [
    "BatchResult",
    "EventLog",
    "Result",
    "SimulationError",
    "detect_events",
    "simulate",
    "simulate_batch",
]

EVENT_KINDS = ("collision", "switch-to-ll", "switch-to-vr")


class SimulationError(RuntimeError):
    """The simulation produced a non-finite state or input (one line for the user).

    Attributes
    ----------
    robot : str or None
        The robot whose state or input went non-finite.
    t : float or None
        The simulated time [s].
    mode : str or None
        The mode (controller) in force for that robot (``VR``, ``LL-case3`` ...).
    batch : int or None
        The scenario of the batch.
    detail : str
        The message without the batch index (what it says of that scenario alone).
    """

    def __init__(
        self,
        message: str,
        *,
        robot: str | None = None,
        t: float | None = None,
        mode: str | None = None,
        batch: int | None = None,
        detail: str | None = None,
    ) -> None:
        super().__init__(message)
        self.robot, self.t, self.mode, self.batch = robot, t, mode, batch
        self.detail = message if detail is None else detail


@dataclass(eq=False)
class EventLog:
    """Columnar event log of a batch; one entry per event.

    ``kind`` indexes :data:`EVENT_KINDS`; ``case`` is 1-4 for the proposed
    cases, 0 otherwise; leaders use the codes of :mod:`formation.supervisor.base`.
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

    def extend(self, rows: dict[str, Array]) -> None:
        """Append the rows of a column dictionary (as made by :func:`detect_events`)."""
        for k, v in rows.items():
            getattr(self, k).extend(np.asarray(v).tolist())

    def __len__(self) -> int:
        return len(self.t)

    def count(self, b: int) -> int:
        """Number of events of scenario ``b``."""
        return int(np.sum(np.asarray(self.batch, dtype=np.int64) == b))

    def rows(self, b: int, names: tuple[str, ...]) -> list[dict[str, Any]]:
        """Events of scenario ``b`` as dictionaries with the contract's columns."""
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
                    "other": names[self.other[k]] if self.other[k] >= 0 else "",
                    "mode": MODE_NAMES[self.mode[k]],
                }
            )
        return out


def detect_events(
    t: float,
    q: Array,
    rho: Array,
    thr: Array,
    guard_prev: Array,
    old: SupervisorState,
    new: SupervisorState,
) -> tuple[dict[str, Array], Array, Array]:
    """Events of one step, the new guard values and the switch mask.

    Collision guards are ``g_ij = rho_ij - 2(D + d)`` (eq. 8-9); an event is a
    sign change from safe to collision (:func:`formation.collision.crossings`),
    logged for the lower-priority robot ``j`` with the other robot ``i``.
    A switch is a change of mode; it is logged with the new case, leaders and
    target lengths.

    Returns
    -------
    rows : dict of column arrays (see :class:`EventLog`)
    guard : (B, N, N) guard values now
    switched : bool (B, N)
    """
    guard = rho - thr[..., None]
    hit = crossings(guard_prev, guard)
    switched = new.mode != old.mode
    if not (hit.any() or switched.any()):
        return {}, guard, switched
    hit &= np.triu(np.ones(hit.shape[-2:], dtype=bool), k=1)[None]  # i < j, once per pair
    cb, ci, cj = np.nonzero(hit)
    sb, sr = np.nonzero(switched)
    to_ll = new.mode[sb, sr] >= CASE1
    m = new.mode[sb, sr]
    case = np.where((m >= CASE1) & (m <= CASE4), m - 1, 0)
    nc = len(cb)
    rows = {
        "t": np.full(nc + len(sb), t),
        "batch": np.concatenate([cb, sb]),
        "robot": np.concatenate([cj, sr]),
        "kind": np.concatenate([np.zeros(nc, dtype=np.int64), np.where(to_ll, 1, 2)]),
        "case": np.concatenate([np.zeros(nc, dtype=np.int64), case]),
        "mode": np.concatenate([new.mode[cb, cj], m]),
        "leader1": np.concatenate([np.full(nc, -1), new.leader1[sb, sr]]),
        "leader2": np.concatenate([np.full(nc, -1), new.leader2[sb, sr]]),
        "l1d": np.concatenate([np.full(nc, np.nan), new.l1d[sb, sr]]),
        "l2d": np.concatenate([np.full(nc, np.nan), new.l2d[sb, sr]]),
        "x": np.concatenate([q[cb, cj, 0], q[sb, sr, 0]]),
        "y": np.concatenate([q[cb, cj, 1], q[sb, sr, 1]]),
        "other": np.concatenate([ci, np.where(to_ll, new.other[sb, sr], old.other[sb, sr])]),
    }
    return rows, guard, switched


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Outcome of a batch run: the tally and event log of every scenario.

    Attributes
    ----------
    plant : Plant
    supervisor : str
    tally : Tally
    events : EventLog
    t, q, u, mode : arrays or None
        Saved samples, shapes (S,), (S, B, N, 3), (S, B, N, 2), (S, B, N),
        when the run was recorded.
    """

    plant: Plant
    supervisor: str
    tally: Tally
    events: EventLog
    t: Array | None = None
    q: Array | None = None
    u: Array | None = None
    mode: Array | None = None


def _check_finite(t: float, q: Array, u: Array, state: SupervisorState, plant: Plant) -> None:
    """Raise :class:`SimulationError` naming the first robot whose pose or input is not finite."""
    if np.isfinite(q).all() and np.isfinite(u).all():  # the usual case: one pass over each array
        return
    ok_q = np.isfinite(q).all(axis=-1)
    ok_u = np.isfinite(u).all(axis=-1)
    bad = ~(ok_q & ok_u)
    if bad.any():
        controllers = {
            "REF": "the reference's given input",
            "VR": "VR tracking",
            "LL-case1": "l-l control, case 1",
            "LL-case2": "l-l control, case 2",
            "LL-case3": "l-l control, case 3",
            "LL-case4": "l-l control, case 4",
            "LL-baseline": "the baseline's l-l control",
        }
        b, i = (int(x[0]) for x in np.nonzero(bad))
        if not ok_q[b, i]:
            what, values = "state (x, y, theta)", q[b, i]
        else:
            what, values = "input (v, omega)", u[b, i]
        shown = ", ".join(f"{float(x):.6g}" for x in values)
        mode = MODE_NAMES[int(state.mode[b, i])]
        where = f" (scenario {b} of the batch)" if plant.B > 1 else ""
        detail = (
            f"robot {plant.names[i]}: non-finite {what} = ({shown}) at t = {t:.6g} s "
            f"under {controllers.get(mode, mode)} (mode {mode})"
        )
        raise SimulationError(detail + where, robot=plant.names[i], t=float(t), mode=mode, batch=b, detail=detail)


def simulate_batch(plant: Plant, supervisor: str | Supervisor, *, record: bool = False) -> BatchResult:
    """Simulate a batch of scenarios under one supervisor.

    Parameters
    ----------
    plant : Plant
        ``B`` scenarios with the same robots and time grid.
    supervisor : str or Supervisor
        A registered name (``proposed``, ``baseline``, ``vr-only``) or an
        instance.
    record : bool
        Keep every ``save_every``-th sample of poses, inputs and modes.

    Raises
    ------
    SimulationError
        As soon as a state or input becomes non-finite.
    """
    sup = get_supervisor(supervisor) if isinstance(supervisor, str) else supervisor
    B, N, dt = plant.B, plant.N, plant.dt
    q = plant.q0.copy()
    state = sup.init(plant)
    tally = Tally.new(B, N)
    log = EventLog()
    guard = np.full((B, N, N), np.inf)
    thr = plant.safety[:, None]
    every, steps = plant.save_every, plant.steps
    shared = takes_geometry(sup)
    S = steps // every + 1 + (steps % every != 0)  # every save_every-th step and the last
    if record:
        saved_t = np.empty(S)
        saved_q = np.empty((S, B, N, 3))
        saved_u = np.empty((S, B, N, 2))
        saved_m = np.empty((S, B, N), dtype=np.int8)
    s = 0
    for k in range(steps + 1):
        t = k * dt
        if shared:  # one Geometry for the supervisor and the metrics
            g = Geometry.of(q, state, plant)
            rho = tally.observe(t, q, plant.offset, rho=g.rho, place=g.vrr)
            u, new_state = sup.step(t, q, state, plant, geometry=g)
        else:
            rho = tally.observe(t, q, plant.offset)
            u, new_state = sup.step(t, q, state, plant)
        _check_finite(t, q, u, new_state, plant)
        rows, guard, switched = detect_events(t, q, rho, thr, guard, state, new_state)
        if rows:
            log.extend(rows)
        state = new_state
        if record and (k % every == 0 or k == steps):
            saved_t[s], saved_q[s], saved_u[s], saved_m[s] = t, q, u, state.mode
            s += 1
        if k < steps:
            tally.add_motion(u, dt, switched)
            q = step(q, u, dt)
        else:
            tally.switches += switched
    name = getattr(sup, "name", type(sup).__name__)
    if not record:
        return BatchResult(plant, name, tally, log)
    return BatchResult(
        plant, name, tally, log,
        t=saved_t, q=saved_q, u=saved_u, mode=saved_m,
    )


@dataclass(frozen=True, eq=False)
class Result:
    """One simulated scenario: arrays, the event log and the summary.

    Attributes
    ----------
    scenario : Scenario
    supervisor : str
    names : tuple of str
        Robot names, reference first.
    t : (S,) saved times
    q : (S, N, 3) poses
    u : (S, N, 2) inputs applied from each saved time
    mode : (S, N) mode codes (names in :data:`formation.supervisor.MODE_NAMES`)
    events : list of dict
        The event log with the columns of ``events.csv``.
    summary : dict
        What ``summary.json`` holds.
    """

    scenario: Scenario
    supervisor: str
    names: tuple[str, ...]
    t: Array
    q: Array
    u: Array
    mode: Array
    events: list[dict[str, Any]]
    summary: dict[str, Any]

    @property
    def offset(self) -> Array:
        """``(r, l)`` of each robot, shape (N, 2) (zeros for the reference)."""
        return self.scenario.to_plant().offset[0]

    def formation_error(self) -> Array:
        """Distance of each robot to its desired place at each saved time, (S, N)."""
        return formation_error(self.q, self.offset)

    def mode_names(self) -> Array:
        """Mode names, shape (S, N)."""
        return np.asarray(MODE_NAMES, dtype=object)[self.mode]

    def to_frame(self):
        """Long-format :class:`pandas.DataFrame`: one row per robot per saved sample.

        Columns ``t, robot, x, y, theta, v, omega, mode`` (``trajectory.csv``).
        """
        import pandas as pd

        S, N = self.mode.shape
        return pd.DataFrame(
            {
                "t": np.repeat(self.t, N),
                "robot": np.tile(np.asarray(self.names, dtype=object), S),
                "x": self.q[..., 0].ravel(),
                "y": self.q[..., 1].ravel(),
                "theta": self.q[..., 2].ravel(),
                "v": self.u[..., 0].ravel(),
                "omega": self.u[..., 1].ravel(),
                "mode": self.mode_names().ravel(),
            }
        )

    def events_frame(self):
        """The event log as a :class:`pandas.DataFrame` (``events.csv`` columns)."""
        import pandas as pd

        from formation.io import EVENT_COLUMNS

        return pd.DataFrame(self.events, columns=[*list(EVENT_COLUMNS), "mode"])

    def plot(self, kind: str = "trajectories", ax=None):
        """Draw ``"trajectories"`` (Figure 10) or ``"distances"`` (Figure 11).

        Returns the matplotlib ``(figure, axes)``; never calls ``plt.show()``.
        """
        from formation import plot

        if kind == "trajectories":
            return plot.trajectories(self, ax=ax)
        if kind == "distances":
            return plot.distances(self, ax=ax)
        raise ValueError(f"unknown plot kind {kind!r}; expected 'trajectories' or 'distances'")


def simulate(
    scenario: Scenario,
    supervisor: str | Supervisor | None = None,
    *,
    dt: float | None = None,
    duration: float | None = None,
) -> Result:
    """Simulate one scenario and keep its trajectory.

    Parameters
    ----------
    scenario : Scenario
    supervisor : str or Supervisor, optional
        Defaults to the scenario's ``supervisor`` (``proposed``).
    dt, duration : float, optional
        Override the scenario's ``[sim]`` values.
    """
    name = supervisor if isinstance(supervisor, str) else None
    sc = scenario.with_options(dt=dt, duration=duration, supervisor=name)
    sup = supervisor if supervisor is not None and not isinstance(supervisor, str) else sc.supervisor
    br = simulate_batch(sc.to_plant(), sup, record=True)
    names = sc.names
    assert br.t is not None and br.q is not None and br.u is not None and br.mode is not None
    summ = summary(
        br.tally, 0, names,
        scenario=sc.name, supervisor=br.supervisor, duration=sc.sim.duration, dt=sc.sim.dt,
        D=sc.robot.D, comm_range=sc.robot.comm_range, events=len(br.events),
    )
    return Result(
        scenario=sc, supervisor=br.supervisor, names=names,
        t=br.t, q=br.q[:, 0], u=br.u[:, 0], mode=br.mode[:, 0],
        events=br.events.rows(0, names), summary=summ,
    )
