"""Fixed-step simulation: a batch of scenarios + a supervisor -> results.

One loop advances ``B`` scenarios of ``N`` robots with array operations::

    g          = Geometry.of(pose_k, velocity_{k-1}, plant)   # once per step
    u_k, state = supervisor.step(t_k, g, state, plant)        # commands
    u_k        = dynamics.clip(u_k)                           # actuator limits
    x_{k+1}    = dynamics.step(x_k, u_k, dt)                  # the robot model

Events (collision detections and switches) come from
:func:`formation.events.detect_events`; metrics are accumulated at every step
(:class:`formation.metrics.Tally`), the pairs' smallest distance also along
each step's arcs (:class:`formation.arc_tally.ArcTally`) for a model that
moves on them. :func:`simulate_batch` returns a :class:`BatchResult`;
:func:`simulate` one scenario's :class:`formation.run.Run`.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, replace

import numpy as np

from formation.arc_tally import ArcTally
from formation.dynamics import moves_on_arcs
from formation.errors import SimulationError, expect, expect_supervisor, install_line
from formation.events import EventLog, change_rows, detect_events
from formation.hearing import own_views, predicted
from formation.kinematics import Array, IntArray
from formation.metrics import Metrics, Tally
from formation.obstacle_tally import ObstacleTally
from formation.plant import Plant
from formation.run import Run
from formation.safety.certificate import start_status
from formation.scenario import Scenario
from formation.supervisor import get_supervisor
from formation.supervisor.base import Mode, ModeState, Supervisor, start_certificate
from formation.supervisor.geometry import Geometry
from formation.uncertainty import Streams, comm_lag

__all__ = [
    "BackendError",
    "BatchResult",
    "SimulationError",
    "resolve_backend",
    "simulate",
    "simulate_batch",
]


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Outcome of a batch run: the tally and event log of every scenario.

    Attributes
    ----------
    plant : Plant
    supervisor : str
    modes : tuple of Mode
        The supervisor's modes (``mode`` holds codes into it).
    tally : Tally
    events : EventLog
    start : (B,) str array
        What the certificate at ``t = 0`` says of each start
        (:func:`formation.safety.start_status`: ``certified``, ``lowered``,
        ``infeasible`` or ``none``), whatever the supervisor.
    t, q, u, mode : arrays or None
        Saved samples, shapes (S,), (S, B, N, X) states, (S, B, N, U)
        commands, (S, B, N), when the run was recorded.
    dropped : (B, N) int array or None
        Each robot's broadcasts lost (``[comm] drop``), when the scenario has a ``[comm]`` table.
    unheard : (B, N) int array or None
        With ``[comm] ranged``: the followers' broadcasts each robot did not hear, out of its range.
    """

    plant: Plant
    supervisor: str
    modes: tuple[Mode, ...]
    tally: Tally
    events: EventLog
    start: np.ndarray
    t: Array | None = None
    q: Array | None = None
    u: Array | None = None
    mode: IntArray | None = None
    dropped: IntArray | None = None
    unheard: IntArray | None = None

    @functools.cached_property
    def metrics(self) -> Metrics:
        """Every metric of every scenario of the batch (:class:`formation.metrics.Metrics`), computed once."""
        p = self.plant
        metrics = self._metrics()
        if self.dropped is not None:
            metrics = replace(metrics, messages_dropped=self.dropped)
        if self.unheard is not None:
            metrics = replace(metrics, messages_out_of_range=self.unheard)
        if p.plan is None or p.formations is None:
            return metrics
        names = np.asarray(p.formations.names, dtype=object)
        return replace(metrics, formations=p.formations.names, formation_changes=p.plan.count(),
                       final_formation=names[p.plan.which[:, -1]])

    def _metrics(self) -> Metrics:
        p = self.plant
        return Metrics.of(
            self.tally, p.names, D=p.D, dt=p.dt, events=self.events.counts(p.B), comm_range=p.comm_range,
            start=self.start, along_arcs=moves_on_arcs(p.dynamics),
            obstacles=() if p.obstacles is None else p.obstacles.names,
        )


def _check_finite(t: float, x: Array, u: Array, state: ModeState, plant: Plant, modes: tuple[Mode, ...]) -> None:
    """Raise :class:`SimulationError` naming the first robot whose state or input is not finite."""
    if np.isfinite(x).all() and np.isfinite(u).all():  # the usual case: one pass over each array
        return
    ok_q = np.asarray(np.isfinite(x).all(axis=-1))  # (B, N): an array, not the scalar of a 1-D ``all``
    ok_u = np.asarray(np.isfinite(u).all(axis=-1))
    bad = ~(ok_q & ok_u)
    b, i = (int(k[0]) for k in np.nonzero(bad))
    state_bad = not ok_q[b, i]
    raise nonfinite_error(t, b, i, state_bad, x[b, i] if state_bad else u[b, i], int(state.mode[b, i]), plant, modes)


def nonfinite_error(
    t: float, b: int, i: int, state_bad: bool, values: Array, mode_code: int, plant: Plant, modes: tuple[Mode, ...]
) -> SimulationError:
    """The error for robot ``i`` of scenario ``b`` whose state (``state_bad``) or input ``values`` are not finite.

    ``mode_code`` is the robot's mode after the step's decision. Both engines
    (numpy and :mod:`formation.engine`) raise it.
    """
    dyn = plant.dynamics
    what = f"state ({', '.join(dyn.states)})" if state_bad else f"input ({', '.join(dyn.inputs)})"
    shown = ", ".join(f"{float(v):.6g}" for v in values)
    mode = modes[mode_code]
    where = f" (scenario {b} of the batch)" if plant.B > 1 else ""
    detail = (
        f"robot {plant.names[i]}: non-finite {what} = ({shown}) at t = {t:.6g} s "
        f"under {mode.controller} (mode {mode.name})"
    )
    return SimulationError(detail + where, robot=plant.names[i], t=float(t), mode=mode.name, batch=b, detail=detail)


def _check_models(sup: Supervisor, plant: Plant) -> None:
    dyn = plant.dynamics
    inputs = getattr(sup, "inputs", None)
    if inputs is not None and tuple(inputs) != tuple(dyn.inputs):
        name = getattr(sup, "name", type(sup).__name__)
        raise ValueError(
            f"supervisor {name!r} commands ({', '.join(inputs)}) but the robot model {dyn.name!r} "
            f"takes ({', '.join(dyn.inputs)})"
        )


def start_of(plant: Plant, supervisor: Supervisor, state: ModeState | None = None) -> np.ndarray:
    """The certificate at ``t = 0`` of each start (B,): the supervisor's own words, else the default certificate's.

    ``state``: the supervisor's initial state, if known. A supervisor with a
    certificate of its own (the backup filter, its parameters) gives its words
    through the protocol's hook (:func:`formation.supervisor.base.start_certificate`,
    read from ``state`` where it holds them); the others get
    :func:`formation.safety.start_status` with the default parameters.
    """
    words = start_certificate(supervisor, plant, state)
    return start_status(plant) if words is None else words


class BackendError(ValueError):
    """A ``backend`` that is not known, or ``numba`` for what the compiled engine does not run."""


def _refused(what: str) -> BackendError:
    return BackendError(f"{what}; use backend 'numpy' (or 'auto' to fall back to it)")


def _numpy_instead(backend: str, why: str) -> str:
    """``numpy`` for ``backend="auto"`` where numba cannot start (one warning a process), else the BackendError."""
    if backend != "auto":
        raise _refused(f"backend 'numba': {why}")
    _warn_numpy(why)
    return "numpy"


@functools.cache
def _warn_numpy(why: str) -> None:
    warnings.warn(f"backend 'auto' runs numpy: {why}", RuntimeWarning, stacklevel=4)


def resolve_backend(backend: str, plant: Plant, supervisor: str | Supervisor) -> str:
    """The engine that runs ``plant`` under ``supervisor`` for ``backend``: ``numpy`` or ``numba``.

    ``auto`` is numba where it is installed, can start and runs them
    (:mod:`formation.engine`), numpy otherwise (with one warning a process
    where numba is installed but cannot start: an invalid ``NUMBA_*``
    environment variable, ``NUMBA_DISABLE_JIT``).

    Raises
    ------
    BackendError
        For an unknown name, or ``numba`` where numba is not installed or
        cannot start, or does not run the plant's robot model, the supervisor
        or one of their integers (the message names which).
    """
    from formation import engine
    from formation.engine.batch import unfit, unsupported
    from formation.engine.runtime import unusable

    if backend == "numpy":
        return backend
    if backend not in engine.BACKENDS:
        raise BackendError(f"backend: expected one of {', '.join(engine.BACKENDS)}, got {backend!r}")
    sup = get_supervisor(supervisor) if isinstance(supervisor, str) else supervisor
    if not engine.available():
        if backend == "auto":
            return "numpy"
        raise _refused(f"backend 'numba': numba is not installed ({install_line('fast')})")
    why = unsupported(plant, sup)
    if why is None:
        if (cannot := unusable()) is not None:
            return _numpy_instead(backend, cannot)
        why = unfit(plant, sup)
    if why is None:
        return "numba"
    if backend == "auto":
        return "numpy"
    raise _refused(f"backend 'numba' does not run {why}")


def _compiled(plant: Plant, sup: Supervisor, record: bool, backend: str) -> BatchResult | None:
    """The batch on the compiled engine; ``None`` for ``backend="auto"`` where numba's threads do not start."""
    from formation.engine.batch import run
    from formation.engine.runtime import UnavailableError

    try:
        raw = run(plant, sup, record=record)
    except UnavailableError as err:  # as resolve_backend where numba cannot start
        _numpy_instead(backend, str(err))
        return None
    if raw.failure is not None:
        raise nonfinite_error(*raw.failure, plant, tuple(sup.modes))
    return BatchResult(
        plant, getattr(sup, "name", type(sup).__name__), tuple(sup.modes), raw.tally, raw.events,
        start_of(plant, sup, raw.state0), t=raw.t, q=raw.q, u=raw.u, mode=raw.mode,
    )


def simulate_batch(
    plant: Plant, supervisor: str | Supervisor, *, record: bool = False, backend: str = "numpy"
) -> BatchResult:
    """Simulate a batch of scenarios under one supervisor.

    Parameters
    ----------
    plant : Plant
        ``B`` scenarios with the same robots, robot model and time grid.
    supervisor : str or Supervisor
        A registered name (``proposed``, ``baseline``, ``vr-only``, ...) or an
        instance.
    record : bool
        Keep every ``save_every``-th sample of states, commands and modes.
    backend : {"numpy", "numba", "auto"}
        The engine: this module's numpy loop (the reference), the compiled
        kernels of :mod:`formation.engine` (the same results to the last bit,
        for the ``unicycle``, ``unicycle-accel`` and ``bicycle`` models under
        ``vr-only``, ``proposed``, ``baseline``, ``cbf`` and ``orca``, each
        also as ``<name>+filter`` on the unicycle and ``<name>+backup`` on the unicycle and
        unicycle-accel), or numba where it is installed and
        runs the plant and supervisor, numpy otherwise.

    Raises
    ------
    SimulationError
        As soon as a state or input becomes non-finite.
    ValueError
        If the supervisor's commands are not the robot model's inputs, or
        ``backend="numba"`` cannot run them (:class:`BackendError`, naming what it lacks).
    """
    expect(plant, Plant, "simulate_batch: plant", "a formation.Plant (Scenario.to_plant())")
    expect_supervisor(supervisor, "simulate_batch: supervisor")
    sup = get_supervisor(supervisor) if isinstance(supervisor, str) else supervisor
    _check_models(sup, plant)
    if resolve_backend(backend, plant, sup) == "numba":
        compiled = _compiled(plant, sup, record, backend)
        if compiled is not None:
            return compiled
    dyn, modes = plant.dynamics, tuple(sup.modes)
    B, N, dt = plant.B, plant.N, plant.dt
    tally = Tally.new(B, N, plant.K)
    arcs = ArcTally(tally, dt) if moves_on_arcs(dyn) else None
    near = ObstacleTally(tally, plant.obstacles, dt, plant.D) if plant.obstacles is not None and plant.K else None
    x = dyn.initial(plant.q0, plant.u_ref)
    vel = plant.initial_velocity()
    state = sup.init(plant)
    start = start_of(plant, sup, state)
    log = EventLog()
    guard = np.full((B, N, N), np.inf)
    thr = plant.safety[:, None]
    plan = plant.plan
    streams = None if plant.uncertainty is None else Streams(plant.uncertainty, _seeds(plant))
    lag = 0 if plant.uncertainty is None else comm_lag(plant.uncertainty.comm.delay, dt)
    ears = own_views(plant, state, lag)
    every, steps = plant.save_every, plant.steps
    S = steps // every + 1 + (steps % every != 0)  # every save_every-th step and the last
    if record:
        saved_t = np.empty(S)
        saved_q = np.empty((S, B, N, len(dyn.states)))
        saved_u = np.empty((S, B, N, len(dyn.inputs)))
        saved_m = np.empty((S, B, N), dtype=np.int8)
    s = 0
    flagged = np.zeros((B, N), dtype=bool)  # commands a safety filter changed at the last step
    for k in range(steps + 1):
        t = k * dt
        pose = x[..., :3]
        offset = plant.offset_at(k)
        if streams is None:  # one Geometry for the supervisor and the metrics
            g = Geometry.of(pose, vel, plant, plant.reference_input(k), offset)
            rho = tally.observe(t, pose, offset, rho=g.rho, place=g.vrr, comm_range=plant.comm_range)
        elif ears is None:  # the supervisor acts on the poses heard (noisy, late, some lost); the metrics, on the
            seen, heard = streams.hear(k, streams.measure(pose), streams.measure_velocity(vel), lag)  # true ones
            g = Geometry.of(seen, heard, plant, plant.reference_input(k), offset)
            rho = tally.observe(t, pose, offset, comm_range=plant.comm_range)
        else:  # every follower on its own view (formation.hearing)
            got, lost = streams.receive(k, streams.measure(pose), streams.measure_velocity(vel), lag)
            seen, heard = ears.hearing.views(k, pose, got, lost, offset)
            if ears.own is not None:  # [comm] predict
                seen = predicted(seen, heard, ears.own, dt)
            g = ears.geometry(k, seen, heard)
            rho = tally.observe(t, pose, offset, comm_range=plant.comm_range)
        if plan is not None and (now := plan.steps == k).any():
            log.extend(change_rows(t, pose, plan.which[np.arange(B), plan.index_at(k)], now.any(axis=1), state.mode))
        if near is not None:
            near.observe(k, t, pose, state.mode)
        if ears is None:
            u, new_state = sup.step(t, g, state, plant)
        else:
            u, new_state = ears.step(sup, t, g)
        u = dyn.clip(u, plant.v_max, plant.omega_max)
        if ears is not None and ears.own is not None:
            ears.own.append(u)
        _check_finite(t, x, u, new_state, plant, modes)
        flags = new_state.intervened()
        started = None
        if flags is not None:
            started = flags & ~flagged
            flagged = flags
            tally.interventions += flags
            tally.intervention_episodes += started
        rows, guard, switched = detect_events(t, pose, rho, thr, guard, state, new_state, modes, started)
        if rows:
            log.extend(rows)
        state = new_state
        if record and (k % every == 0 or k == steps):
            saved_t[s], saved_q[s], saved_u[s], saved_m[s] = t, x, u, state.mode
            s += 1
        if k < steps:
            applied = u if streams is None else dyn.clip(streams.disturb(u), plant.v_max, plant.omega_max)
            vel = dyn.velocity(x, applied, dt)
            tally.add_motion(vel, dt, switched)
            x_next = dyn.step(x, applied, dt)
            if arcs is not None:  # the pairs' closest distance along this step's arcs
                arcs.add(t, pose, vel, x_next[..., :3])
                if near is not None:  # and each robot's to each obstacle
                    near.add(k, t, pose, vel, x_next[..., :3], state.mode)
            x = x_next
        else:
            tally.switches += switched
    if arcs is not None:
        arcs.finish()
    if near is not None:
        near.finish()
        if rows := near.events():
            log.merge(rows)
    name = getattr(sup, "name", type(sup).__name__)
    dropped = streams.dropped if streams is not None and streams.u.comm.on else None
    unheard = None if ears is None or not ears.ranged else ears.hearing.unheard
    if not record:
        return BatchResult(plant, name, modes, tally, log, start, dropped=dropped, unheard=unheard)
    return BatchResult(
        plant, name, modes, tally, log, start,
        t=saved_t, q=saved_q, u=saved_u, mode=saved_m, dropped=dropped, unheard=unheard,
    )


def _seeds(plant: Plant) -> Array:
    """The seed of each scenario's noise (0 where the plant gives none)."""
    return np.zeros(plant.B, dtype=np.int64) if plant.seeds is None else np.asarray(plant.seeds, dtype=np.int64)


def simulate(
    scenario: Scenario,
    supervisor: str | Supervisor | None = None,
    *,
    dt: float | None = None,
    duration: float | None = None,
    backend: str | None = None,
) -> Run:
    """Simulate one scenario and keep its trajectory.

    Parameters
    ----------
    scenario : Scenario
    supervisor : str or Supervisor, optional
        Defaults to the scenario's ``supervisor`` (``proposed``). A name is
        built with the scenario's parameter tables (``[supervisor.cbf]``, ...:
        :meth:`~formation.scenario.Scenario.make_supervisor`).
    dt, duration : float, optional
        Override the scenario's ``[sim]`` values.
    backend : {"numpy", "numba", "auto"}, optional
        Overrides the scenario's ``[sim] backend`` (:func:`simulate_batch`).
    """
    expect(scenario, Scenario, "simulate: scenario", "a formation.Scenario (formation.load_scenario(...))")
    if supervisor is not None:
        expect_supervisor(supervisor, "simulate: supervisor")
    name = supervisor if isinstance(supervisor, str) else None
    sc = scenario.with_options(dt=dt, duration=duration, supervisor=name, backend=backend)
    sup = supervisor if supervisor is not None and not isinstance(supervisor, str) else sc.make_supervisor()
    plant = sc.to_plant()
    br = simulate_batch(plant, sup, record=True, backend=sc.sim.backend)
    names = sc.names
    assert br.t is not None and br.q is not None and br.u is not None and br.mode is not None
    summ = br.metrics.summary(0, scenario=sc.name, supervisor=br.supervisor, duration=sc.sim.duration, dt=plant.dt)
    return Run(
        names=names, t=br.t, q=br.q[:, 0], u=br.u[:, 0], mode=br.mode[:, 0], modes=br.modes,
        events=br.events.rows(0, names, br.modes, sc.obstacle_names, sc.formation_names), summary=summ,
        supervisor=br.supervisor, scenario=sc,
        D=sc.robot.D, d=sc.robot.d, offset=plant.sampled_offsets(br.t), states=plant.dynamics.states,
        inputs=plant.dynamics.inputs,
    )
