"""The numba backend of :func:`formation.sim.simulate_batch`: plant in, the numpy engine's results out.

:func:`unsupported` says what a plant and supervisor need that the kernels
do not have; :func:`run` packs the plant's arrays, calls
:func:`formation.engine._loop.run_batch` and builds the same
:class:`~formation.metrics.Tally`, :class:`~formation.events.EventLog` and
saved samples as the numpy loop, in the same order.
"""

from __future__ import annotations

import multiprocessing
from typing import Any, NamedTuple

import numpy as np

from formation.engine import layout
from formation.engine.layout import UnfitError
from formation.engine.registry import CBF_MAX_ROBOTS, SUPPORTED_SUPERVISORS, Resolved, model_problem, resolve
from formation.events import INTERVENTION, EventLog
from formation.kinematics import Array, IntArray
from formation.metrics import Tally
from formation.plant import Plant
from formation.supervisor.base import Supervisor
from formation.supervisor.switching import LLState

__all__ = ["CBF_MAX_ROBOTS", "SUPPORTED_SUPERVISORS", "Failure", "Raw", "run", "unfit", "unsupported"]

#: Rows kept per scenario before the kernel runs out of room (those scenarios are then run again); more for
#: many robots (:func:`event_room`).
EVENT_ROOM = 64
#: The most event rows :func:`event_room` gives a batch in all (the rows are ``np.empty``: a page never
#: written costs no memory), and the robots from which it scales the room.
ROW_BUDGET, MANY = 1 << 20, 10
#: Smaller batches run in the calling thread (starting and joining numba's threads costs more).
SERIAL_BELOW = 2
#: Runs of fewer pair-steps (scenarios x steps x robots**2) are called in the calling thread, not in a helper
#: thread that a signal interrupts (:func:`formation.engine.runtime.call`): they end within about 0.1 s.
SHORT_BELOW = 10**6


def _serial(B: int) -> bool:
    """Whether a batch of ``B`` runs in the calling thread rather than on numba's threads.

    Small batches do (:data:`SERIAL_BELOW`), and every batch of a worker
    process (``multiprocessing``: the sweep executors), whose parallelism is
    the processes: numba's OpenMP threads do not survive a ``fork`` (a forked
    child that starts them is terminated).
    """
    return B < SERIAL_BELOW or multiprocessing.parent_process() is not None


class Failure(NamedTuple):
    """The first robot whose state or input went non-finite: what :func:`formation.sim.nonfinite_error` takes."""

    t: float
    b: int
    i: int
    state_bad: bool
    values: Array
    mode: int


class Raw(NamedTuple):
    """What :func:`run` gives :func:`formation.sim.simulate_batch`: the results, or the failure (``failure``).

    ``state0``: the supervisor's initial state where the kernels start from it (the backup filter's plans), for
    its start certificate (``None`` for the others).
    """

    tally: Tally
    events: EventLog
    t: Array | None
    q: Array | None
    u: Array | None
    mode: IntArray | None
    failure: Failure | None = None
    state0: Any = None


def unsupported(plant: Plant, sup: object) -> str | None:
    """What of ``plant`` and ``sup`` the numba backend does not implement (``None``: it runs them)."""
    how = resolve(plant, sup)
    out = [how] if isinstance(how, str) else []
    if (why := model_problem(plant)) is not None:
        out.append(why)
    if plant.K:
        out.append("obstacles (the numpy engine runs them)")
    if plant.schedule is not None:
        out.append("a reference schedule (the numpy engine runs it)")
    elif not isinstance(how, str) and how.wrapper is not None and how.wrapper.suffix == "backup" \
            and bool(np.any(plant.u_ref[:, 1] != 0.0)):
        out.append("a turning reference under +backup (the numpy engine runs it)")
    if plant.formations is not None:
        out.append("formation changes (the numpy engine runs them)")
    if plant.uncertainty is not None:
        out.append("noise, disturbances and [comm] (the numpy engine runs them)")
    if plant.control is not None:
        out.append("the sliding-mode VR law (the numpy engine runs it)")
    return "; ".join(out) or None


def event_room(plant: Plant) -> int:
    """Event rows kept per scenario: :data:`EVENT_ROOM` below :data:`MANY` robots, else about one per 16 robot-steps.

    The benchmark's 100-robot lattice under ``proposed+filter`` logged 464
    rows in 300 steps and 5301 in 3000 (mostly intervention rows): 1875 and
    18,750 rows of room, so such a scenario is not run twice. The batch gets
    at most :data:`ROW_BUDGET` rows (at least ``EVENT_ROOM`` a scenario);
    small formations keep ``EVENT_ROOM`` (their batches are the large ones).
    """
    if plant.N < MANY:
        return EVENT_ROOM
    want = max(EVENT_ROOM, plant.N * plant.steps // 16)
    return min(want, max(EVENT_ROOM, ROW_BUDGET // max(plant.B, 1)))


def _packs(plant: Plant, sup: object) -> tuple[Any, Any]:
    """The plant's and the supervisor's packs (:mod:`formation.engine.layout`); ``sup`` must be supported.

    Raises :class:`~formation.engine.layout.UnfitError` for a value the
    kernels cannot hold exactly, as :func:`unfit` reports.
    """
    how = resolve(plant, sup)
    if not isinstance(how, Resolved):  # pragma: no cover - simulate_batch checks unsupported() first
        raise ValueError(how)
    name = getattr(sup, "name", how.entry.name)
    params: dict[str, tuple[Any, str]] = {}
    if how.entry.pack:
        params[how.entry.pack] = (how.inner.params, f"supervisor {name!r}")
    if how.wrapper is not None:
        params[how.wrapper.pack] = (sup.params, f"supervisor {name!r}")  # type: ignore[attr-defined]
    wrappers = {} if how.wrapper is None else {how.wrapper.head: how.wrapper_code}
    packed = layout.pack_supervisor(plant, how.entry.code, wrappers, sup.modes, params)  # type: ignore[attr-defined]
    return layout.pack_plant(plant), packed


def unfit(plant: Plant, sup: object) -> str | None:
    """An integer parameter of ``plant`` or ``sup`` that the kernels cannot hold exactly (``None``: none).

    Python integers are unbounded; the kernels take ``int64`` scalars and
    ``float64`` parameter packs (:data:`formation.engine.layout.INT64_MAX`,
    :data:`~formation.engine.layout.FLOAT_INT_MAX`), where a larger integer
    would wrap or round. ``sup`` must be supported (:func:`unsupported`).
    """
    try:
        _packs(plant, sup)
    except UnfitError as err:
        return str(err)
    return None


def _outputs(plant: Plant, record: bool, room: int) -> Any:
    """The kernels' output arrays (:data:`formation.engine.layout.OutputPack`)."""
    from formation.engine import kernels

    k = kernels()
    B, N, steps, every = plant.B, plant.N, plant.steps, plant.save_every
    S = steps // every + 1 + (steps % every != 0) if record else 1
    Bs, Ns = (B, N) if record else (1, 1)
    return layout.OutputPack(
        np.empty((S, Bs, Ns, len(plant.dynamics.states))), np.empty((S, Bs, Ns, 2)),
        np.empty((S, Bs, Ns), dtype=np.int8),
        np.empty((B, room, k.EV_INTS), dtype=np.int64), np.empty((B, room, k.EV_FLOATS)), np.zeros(B, dtype=np.int64),
        np.full((B, k.BAD_COLUMNS), -1, dtype=np.int64), np.full((B, 5), np.nan),
    )


def _kernel_call(plant: Plant, sup: Supervisor, record: bool, room: int) -> tuple[Tally, Any, Any]:
    """One call of the batch kernel; the tally, the outputs and the supervisor's initial state if it has plans.

    The backup filter's initial state (its start certificate and committed plans) is the numpy
    ``BackupFilter.init``'s: the kernels start from its plans.
    """
    from formation.engine import kernels
    from formation.engine.runtime import call

    k = kernels()
    plant_pack, sup_pack = _packs(plant, sup)  # simulate_batch checks unsupported() and unfit() first
    state0 = sup.init(plant) if sup_pack.backed else None
    tally, out = Tally.new(plant.B, plant.N), _outputs(plant, record, room)
    init = layout.pack_state(LLState.initial(plant))
    serial = _serial(plant.B)
    head, params = layout.flat(sup_pack)
    call(k.run_batch_serial if serial else k.run_batch, plant_pack, head, params, init,
         layout.pack_plans(plant, state0), layout.pack_tally(tally), out, bool(record), parallel=not serial,
         short=plant.B * plant.steps * plant.N * plant.N < SHORT_BELOW)
    return tally, out, state0


def _rows(ev_i: IntArray, ev_f: Array, counts: IntArray, batch: IntArray) -> tuple[IntArray, Array, IntArray, IntArray]:
    """The kept rows, flat: ints, floats, scenario (``batch[b]``) and place in the scenario's rows."""
    mask = np.arange(ev_i.shape[1])[None, :] < counts[:, None]
    b, seq = np.nonzero(mask)
    return ev_i[mask], ev_f[mask], batch[b], seq


def _first_bad(out: Any) -> int | None:
    """The scenario whose state or input went non-finite first (earliest step, then lowest index)."""
    from formation.engine import kernels

    bad = out.bad
    hit = np.flatnonzero(bad[:, kernels().BAD_K] >= 0)
    if not len(hit):
        return None
    return int(hit[np.argmin(bad[hit, kernels().BAD_K])])  # the first of equal steps


def _log(plant: Plant, parts: list[tuple[IntArray, Array, IntArray, IntArray]]) -> EventLog:
    """The event rows of every scenario in ``detect_events``' order."""
    from formation.engine import kernels

    k = kernels()
    ints = np.concatenate([p[0] for p in parts])
    floats = np.concatenate([p[1] for p in parts])
    batch = np.concatenate([p[2] for p in parts])
    seq = np.concatenate([p[3] for p in parts])
    # detect_events' order: by step; collisions of every scenario, then switches, then interventions;
    # by scenario; as found
    kind = ints[:, k.EV_KIND]
    group = np.where(kind == 0, 0, np.where(kind == INTERVENTION, 2, 1))
    order = np.lexsort((seq, batch, group, ints[:, k.EV_K]))
    ints, floats, batch = ints[order], floats[order], batch[order]

    def col(c: int) -> list[Any]:
        return list(ints[:, c].tolist())

    def fcol(c: int) -> list[Any]:
        return list(floats[:, c].tolist())

    return EventLog(
        t=(ints[:, k.EV_K].astype(np.float64) * plant.dt).tolist(), batch=batch.tolist(), robot=col(k.EV_ROBOT),
        kind=col(k.EV_KIND), case=col(k.EV_CASE), mode=col(k.EV_MODE), leader1=col(k.EV_LEADER1),
        leader2=col(k.EV_LEADER2), l1d=fcol(k.EV_L1D), l2d=fcol(k.EV_L2D), x=fcol(k.EV_X), y=fcol(k.EV_Y),
        other=col(k.EV_OTHER),
    )


def run(plant: Plant, sup: Supervisor, *, record: bool = False) -> Raw:
    """Simulate ``plant`` under ``sup`` with the compiled kernels (:func:`unsupported` must be ``None``).

    A state or input that went non-finite gives ``Raw.failure``: the robot
    and step for which the numpy engine raises its ``SimulationError``.
    """
    from formation.engine import kernels

    k = kernels()
    room = event_room(plant)
    tally, out, state0 = _kernel_call(plant, sup, record, room)
    b = _first_bad(out)
    if b is not None:
        step, i, is_input, mode = (int(out.bad[b, c]) for c in (k.BAD_K, k.BAD_ROBOT, k.BAD_INPUT, k.BAD_MODE))
        values = out.bad_vals[b, : 2 if is_input else len(plant.dynamics.states)]
        failure = Failure(step * plant.dt, b, i, not is_input, values, mode)
        return Raw(tally, EventLog(), None, None, None, None, failure, state0)
    counts = out.ev_n
    over = np.flatnonzero(counts > room)
    keep = np.minimum(counts, room)
    keep[over] = 0
    parts = [_rows(out.ev_i, out.ev_f, keep, np.arange(plant.B))]
    if len(over):  # scenarios with more events than room: run them again with room for all
        _, again, _ = _kernel_call(plant.take(over), sup, False, int(counts[over].max()))
        parts.append(_rows(again.ev_i, again.ev_f, again.ev_n, over))
    log = _log(plant, parts)
    if not record:
        return Raw(tally, log, None, None, None, None, None, state0)
    steps, every = plant.steps, plant.save_every
    saved_t = np.array([s * plant.dt for s in range(steps + 1) if s % every == 0 or s == steps], dtype=np.float64)
    return Raw(tally, log, saved_t, out.saved_q, out.saved_u, out.saved_m, None, state0)
