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

from formation.comparators.cbf import CBF
from formation.comparators.orca import ORCA
from formation.dynamics import Unicycle
from formation.events import INTERVENTION, EventLog
from formation.kinematics import Array, IntArray
from formation.metrics import Tally
from formation.plant import Plant
from formation.safety.filter import SafetyFilter
from formation.supervisor.base import NO_LEADER, REF, VR, Supervisor
from formation.supervisor.baseline import Baseline
from formation.supervisor.proposed import Proposed
from formation.supervisor.vr_only import VROnly

__all__ = ["SUPPORTED_SUPERVISORS", "Failure", "Raw", "run", "supervisor_code", "unfit", "unsupported"]

#: The supervisors the kernels implement, by class, and their codes in :mod:`formation.engine._loop`.
_CODES: dict[type, int] = {VROnly: 0, Proposed: 1, Baseline: 2, CBF: 3, ORCA: 4}
#: Their registered names; each also inside the safety filter (``<name>+filter``, :class:`SafetyFilter`).
SUPPORTED_SUPERVISORS = ("vr-only", "baseline", "proposed", "cbf", "orca")
#: The most robots of a cbf run (priority "none"): larger box QPs (over 99 rows) reach OpenBLAS's threaded solver.
CBF_MAX_ROBOTS = 11
#: Codes of ``FilterParams.prediction`` in :mod:`formation.engine._filter` (0: no filter).
_PREDICTIONS = {"filtered": 1, "previous": 2}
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
#: The largest integers the kernels hold exactly: an ``int64`` argument (``save_every``, the step count), and an
#: integer parameter in their ``float64`` parameter arrays (cbf's ``max_iter``, orca's ``max_neighbors``).
INT64_MAX, FLOAT_INT_MAX = 2**63 - 1, 2**53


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
    """What :func:`run` gives :func:`formation.sim.simulate_batch`: the results, or the failure (``failure``)."""

    tally: Tally
    events: EventLog
    t: Array | None
    q: Array | None
    u: Array | None
    mode: IntArray | None
    failure: Failure | None = None


class _UnfitError(ValueError):
    """A parameter the kernels cannot hold exactly; ``str(err)`` is what :func:`unfit` says of it."""


def _shown(value: int) -> str:
    text = str(value)
    return text if len(text) <= 24 else f"{text[:8]}... ({len(text.lstrip('-'))} digits)"


def _real(value: Any, name: str) -> float:
    """A parameter as an entry of a kernel's ``float64`` parameter array; an integer must be exact there."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > FLOAT_INT_MAX:
        raise _UnfitError(f"{name} = {_shown(value)} (it runs integer parameters up to 2**53)")
    return float(value)


def _integer(value: int, name: str) -> int:
    """An ``int64`` argument of the kernels."""
    if not -INT64_MAX - 1 <= value <= INT64_MAX:
        raise _UnfitError(f"{name} = {_shown(value)} (it runs integers up to 2**63 - 1)")
    return int(value)


def supervisor_code(sup: object) -> int | None:
    """The kernel's code of a supervisor instance, or of the one a :class:`SafetyFilter` wraps.

    ``None``: not implemented (subclasses are not, nor a filter with a
    prediction the kernel lacks, nor parameters :func:`_refused` names).
    """
    if type(sup) is SafetyFilter:
        if sup.params.prediction not in _PREDICTIONS:
            return None
        sup = sup.inner
    if _refused(sup) is not None:
        return None
    return _CODES.get(type(sup))


def _refused(sup: object) -> str | None:
    """The parameters of a supervisor the kernels implement that they do not run (``None``: they run it)."""
    if type(sup) is ORCA and sup.params.solver != "numpy":
        return f"solver {sup.params.solver!r} (it runs the numpy solver)"
    return None


def _filter_args(sup: object) -> tuple[int, Array]:
    """The kernel's filter arguments: the prediction code (0: no filter) and the ``FP_FIELDS`` values."""
    from formation.engine._filter import FP_FIELDS

    if type(sup) is not SafetyFilter:
        return 0, np.zeros(len(FP_FIELDS))
    p, name = sup.params, getattr(sup, "name", "filter")
    fp = [_real(getattr(p, f), f"supervisor {name!r} with {f}") for f in FP_FIELDS]
    return _PREDICTIONS[p.prediction], np.array(fp, dtype=np.float64)


def _orca_args(plant: Plant, sup: object) -> Array:
    """orca's parameters of every scenario, (B, ``OP_FIELDS``) (zeros for another supervisor)."""
    from formation.engine._orca import OP_FIELDS

    inner = sup.inner if type(sup) is SafetyFilter else sup
    op = np.zeros((plant.B, len(OP_FIELDS)))
    if type(inner) is not ORCA:
        return op
    p, name = inner.params, getattr(sup, "name", "orca")
    coded: dict[str, Any] = {
        "radius": p.agent_radius(plant.D, plant.d),  # D + d + L, as ORCA.velocities computes it
        "max_neighbors": -1.0 if p.max_neighbors is None else p.max_neighbors,
        "priority": float(p.priority == "ordered"),
        "deadlock": float(p.deadlock == "right-hand"),
    }
    for c, f in enumerate(OP_FIELDS):
        value = coded[f] if f in coded else getattr(p, f)
        op[:, c] = value if isinstance(value, np.ndarray) else _real(value, f"supervisor {name!r} with {f}")
    return op


def _cbf_args(sup: object) -> Array:
    """The kernel's cbf arguments: the ``CP_FIELDS`` values of the (inner) :class:`CBF` (zeros for another)."""
    from formation.engine._cbf import CP_FIELDS

    inner = sup.inner if type(sup) is SafetyFilter else sup
    if type(inner) is not CBF:
        return np.zeros(len(CP_FIELDS))
    p, name = inner.params, getattr(sup, "name", "cbf")
    codes = {"cubic": p.class_k == "cubic", "ordered": p.priority == "ordered",
             "right_hand": p.deadlock == "right-hand"}
    cp = [float(codes[f]) if f in codes else _real(getattr(p, f), f"supervisor {name!r} with {f}") for f in CP_FIELDS]
    return np.array(cp, dtype=np.float64)


def _cbf_unsupported(plant: Plant, sup: object) -> str | None:
    """What of a cbf supervisor (or one inside a filter) the kernel lacks; ``None`` if it runs it or it is not cbf."""
    from formation.engine._lapack import numpy_dgesv

    inner = sup.inner if type(sup) is SafetyFilter else sup
    if type(inner) is not CBF:
        return None
    name = getattr(sup, "name", "cbf")
    p = inner.params
    if p.solver != "batched":
        return f"supervisor {name!r} with solver {p.solver!r} (it runs solver 'batched')"
    if p.priority == "none" and plant.N > CBF_MAX_ROBOTS:
        return (f"supervisor {name!r} with {plant.N} robots (it runs up to {CBF_MAX_ROBOTS}: larger QPs reach "
                "OpenBLAS's threaded solver)")
    if numpy_dgesv() is None:
        return f"supervisor {name!r} here (numpy's LAPACK dgesv, 64-bit integers, was not found)"
    return None


def unsupported(plant: Plant, sup: object) -> str | None:
    """What of ``plant`` and ``sup`` the numba backend does not implement (``None``: it runs them)."""
    out = []
    if supervisor_code(sup) is None:
        name = getattr(sup, "name", type(sup).__name__)
        runs = ", ".join(SUPPORTED_SUPERVISORS)
        inner = sup.inner if type(sup) is SafetyFilter else sup
        if type(sup) is SafetyFilter and sup.params.prediction not in _PREDICTIONS:
            out.append(f"supervisor {name!r} with prediction {sup.params.prediction!r} "
                       f"(it runs {', '.join(_PREDICTIONS)})")
        elif _refused(inner) is not None:
            out.append(f"supervisor {name!r} with {_refused(inner)}")
        else:
            out.append(f"supervisor {name!r} (it runs {runs}, each also +filter)")
    elif (why := _cbf_unsupported(plant, sup)) is not None:
        out.append(why)
    if type(plant.dynamics) is not Unicycle:
        out.append(f"robot model {getattr(plant.dynamics, 'name', type(plant.dynamics).__name__)!r} (it runs unicycle)")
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


def _f64(x: Array) -> Array:
    return np.ascontiguousarray(x, dtype=np.float64)


def _initial_state(N: int) -> tuple[IntArray, Array]:
    """``LLState.initial`` of one scenario, packed.

    Ints (mode, leader1, leader2, other) and floats (side, t_switch, l1d, l2d), each (4, N).
    """
    si = np.full((4, N), NO_LEADER, dtype=np.int64)  # leaders: none
    si[0] = VR
    si[0, 0] = REF
    si[3] = -1  # other: none
    sf = np.empty((4, N))
    sf[0] = 0.0  # side
    sf[1] = -np.inf  # t_switch: never
    sf[2:] = np.nan  # l1d, l2d
    return si, sf


class _Params(NamedTuple):
    """The kernels' scalar parameters of a plant and supervisor, packed (:func:`formation.engine._loop.run_batch`)."""

    steps: int
    every: int
    llp: Array
    swp: Array
    prediction: int
    fp: Array
    op: Array
    cp: Array


def _params(plant: Plant, sup: object) -> _Params:
    """Pack the parameters of ``plant`` and ``sup`` (supported: :func:`unsupported` is ``None``) for the kernels.

    Every value goes through :func:`_integer` (an ``int64`` argument) or
    :func:`_real` (a ``float64`` entry): an integer they cannot hold exactly
    raises :class:`_UnfitError`, as :func:`unfit` reports.
    """
    from formation.engine import kernels

    k = kernels()
    ll, sw = plant.ll, plant.switch
    llp = [_real(ll.sing_threshold, "ll.sing_threshold"), _real(ll.damping**2, "ll.damping squared"),
           _real(ll.min_length, "ll.min_length"), _real(ll.escape_speed, "ll.escape_speed")]
    swp = [_real(getattr(sw, f), f"switching.{f}") for f in k.SW_FIELDS]
    prediction, fp = _filter_args(sup)
    return _Params(
        _integer(plant.steps, "steps (sim.duration / sim.dt)"), _integer(plant.save_every, "save_every"),
        np.array(llp, dtype=np.float64), np.array(swp, dtype=np.float64), prediction, fp, _orca_args(plant, sup),
        _cbf_args(sup),
    )


def unfit(plant: Plant, sup: object) -> str | None:
    """An integer parameter of ``plant`` or ``sup`` that the kernels cannot hold exactly (``None``: none).

    Python integers are unbounded; the kernels take ``int64`` arguments and
    ``float64`` parameter arrays (:data:`INT64_MAX`, :data:`FLOAT_INT_MAX`),
    where a larger integer would wrap or round. Imports the kernel modules
    (numba must start: :func:`formation.engine.runtime.unusable`); ``sup``
    must be supported (:func:`unsupported`).
    """
    try:
        _params(plant, sup)
    except _UnfitError as err:
        return str(err)
    return None


def _kernel_call(plant: Plant, sup: Supervisor, record: bool, room: int) -> dict[str, Any]:
    """One call of the batch kernel; its output arrays by name."""
    from formation.engine import kernels
    from formation.engine.runtime import call

    k = kernels()
    code, modes = supervisor_code(sup), tuple(sup.modes)
    if code is None:  # pragma: no cover - simulate_batch checks unsupported() first
        raise ValueError(unsupported(plant, sup))
    pp = _params(plant, sup)  # simulate_batch checks unfit() first
    B, N, steps, every = plant.B, plant.N, pp.steps, pp.every
    S = steps // every + 1 + (steps % every != 0) if record else 1
    Bs, Ns = (B, N) if record else (1, 1)
    tally = Tally.new(B, N)
    out: dict[str, Any] = {
        "tally": tally,
        "saved_q": np.empty((S, Bs, Ns, 3)),
        "saved_u": np.empty((S, Bs, Ns, 2)),
        "saved_m": np.empty((S, Bs, Ns), dtype=np.int8),
        "ev_i": np.empty((B, room, 8), dtype=np.int64),
        "ev_f": np.empty((B, room, 4)),
        "ev_n": np.zeros(B, dtype=np.int64),
        "bad": np.full((B, 4), -1, dtype=np.int64),
        "bad_vals": np.full((B, 3), np.nan),
    }
    si0, sf0 = _initial_state(N)
    serial = _serial(B)
    call(
        k.run_batch_serial if serial else k.run_batch,
        int(code), _f64(plant.q0), _f64(plant.offset), _f64(plant.u_ref), _f64(plant.D), _f64(plant.safety),
        _f64(plant.ll_clearance), _f64(plant.delta), _f64(plant.v_max), _f64(plant.omega_max), _f64(plant.k_vr),
        _f64(plant.k_ll), float(plant.dt), steps, every, pp.llp, pp.swp, bool(plant.switch.px_velocity == "zero"),
        bool(record), np.array([m.ll for m in modes], dtype=np.int64),
        np.array([m.case for m in modes], dtype=np.int64), si0, sf0, pp.prediction, pp.fp, pp.op, pp.cp,
        tally.min_distance, tally.t_min_distance, tally.min_distance_at_steps, tally.t_min_distance_at_steps,
        tally.max_ref_distance, tally.last_out, tally.final_error,
        tally.switches, tally.interventions, tally.intervention_episodes, tally.path_length, tally.effort,
        out["saved_q"], out["saved_u"], out["saved_m"], out["ev_i"], out["ev_f"], out["ev_n"], out["bad"],
        out["bad_vals"], parallel=not serial, short=B * steps * N * N < SHORT_BELOW,
    )
    return out


def _rows(ev_i: IntArray, ev_f: Array, counts: IntArray, batch: IntArray) -> tuple[IntArray, Array, IntArray, IntArray]:
    """The kept rows, flat: ints, floats, scenario (``batch[b]``) and place in the scenario's rows."""
    mask = np.arange(ev_i.shape[1])[None, :] < counts[:, None]
    b, seq = np.nonzero(mask)
    return ev_i[mask], ev_f[mask], batch[b], seq


def _first_bad(out: dict[str, Any]) -> int | None:
    """The scenario whose state or input went non-finite first (earliest step, then lowest index)."""
    bad = out["bad"]
    hit = np.flatnonzero(bad[:, 0] >= 0)
    if not len(hit):
        return None
    return int(hit[np.argmin(bad[hit, 0])])  # the first of equal steps


def run(plant: Plant, sup: Supervisor, *, record: bool = False) -> Raw:
    """Simulate ``plant`` under ``sup`` with the compiled kernels (:func:`unsupported` must be ``None``).

    A state or input that went non-finite gives ``Raw.failure``: the robot
    and step for which the numpy engine raises its ``SimulationError``.
    """
    from formation.engine import kernels

    k = kernels()
    room = event_room(plant)
    out = _kernel_call(plant, sup, record, room)
    b = _first_bad(out)
    if b is not None:
        step, i, is_input, mode = (int(v) for v in out["bad"][b])
        values = out["bad_vals"][b, : 2 if is_input else 3]
        failure = Failure(step * plant.dt, b, i, not is_input, values, mode)
        return Raw(out["tally"], EventLog(), None, None, None, None, failure)
    counts = out["ev_n"]
    over = np.flatnonzero(counts > room)
    keep = np.minimum(counts, room)
    keep[over] = 0
    parts = [_rows(out["ev_i"], out["ev_f"], keep, np.arange(plant.B))]
    if len(over):  # scenarios with more events than room: run them again with room for all
        again = _kernel_call(plant.take(over), sup, False, int(counts[over].max()))
        parts.append(_rows(again["ev_i"], again["ev_f"], again["ev_n"], over))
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

    log = EventLog(
        t=(ints[:, k.EV_K].astype(np.float64) * plant.dt).tolist(), batch=batch.tolist(), robot=col(k.EV_ROBOT),
        kind=col(k.EV_KIND), case=col(k.EV_CASE), mode=col(k.EV_MODE), leader1=col(k.EV_LEADER1),
        leader2=col(k.EV_LEADER2), l1d=floats[:, 0].tolist(), l2d=floats[:, 1].tolist(), x=floats[:, 2].tolist(),
        y=floats[:, 3].tolist(), other=col(k.EV_OTHER),
    )
    if not record:
        return Raw(out["tally"], log, None, None, None, None)
    steps, every = plant.steps, plant.save_every
    saved_t = np.array([s * plant.dt for s in range(steps + 1) if s % every == 0 or s == steps], dtype=np.float64)
    return Raw(out["tally"], log, saved_t, out["saved_q"], out["saved_u"], out["saved_m"])
