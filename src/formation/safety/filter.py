"""The priority safety filter: a supervisor around any supervisor that keeps every pair at ``s``.

At every step the wrapped (*inner*) supervisor computes its commands
``u_nom``; the filter then goes down the priority chain, follower 1 first.
Follower ``i`` is checked against every robot ``j < i`` (the reference
included) at the end of the step, with the required distance
``R_ij = s + (1 - kappa)(rho_ij - s)``, ``s = 2D + margin + 2 region``, and all along the
step, with the floor ``F_ij = min(rho_ij, R_ij) - slack``
(:mod:`formation.safety.along`: both robots on their arcs, certified in
continuous time). Robots above are
predicted exactly (:mod:`formation.safety.predict`): the reference with its
own input, followers above with their *filtered* inputs of this step
(``prediction = "filtered"``) or with last step's inputs
(``"previous"``). Follower ``i`` keeps the first input that passes both
tests of:

0. **nominal**: ``u_nom`` itself (then nothing changes: a run the filter
   never touches is bit-identical to the inner supervisor's);
1. **smooth**: the QP on the point ``L`` ahead
   (:func:`smooth_candidate`), if it changes the turn by at most
   ``max_turn_change`` and the distance driven by at most
   ``max_speed_change`` over the step;
2. **fallback**: the one-step arc to the point nearest to the nominal
   endpoint outside every disc ``(p_j+, R_ij)``
   (:func:`formation.safety.discs.nearest_outside`,
   :func:`~formation.safety.discs.arc_to_point`);
then the rescues (:data:`RESCUES`):

6. **turn**: the nominal turn rate on the spot (``v = 0``: standing
   still's path, facing a new way);
3. **escape**: the arc to the point nearest to where the follower is now
   outside every disc;
4. **short**: the nominal input scaled by 1/2, 1/4, ..., 1/64, then 0
   (standing still);
5. **dash**: straight ahead, then straight back, at 1, 2, 4, 8, 16 times
   the speed of the fastest robot above.

When none passes, of the candidates (fallback and rescues) that keep every
``R_ij`` at the end, the one whose arc comes least below its floors (the
largest ``min_j (lower_ij - F_ij)``, the arcs' law on every pair) is applied
and the step counted in ``unmet_steps``; the certificate at the steps stays
whole.

When a follower has no passing candidate (it is *cornered*), the chain is
filtered again from the top with ``clear_below = "cornered"`` (the
default): every follower above it must now also keep clear of it standing
where it is (its floor along the step, ``min(rho_ij, R_ij)`` at the end), so
that standing still passes every follower above it; ``"always"`` keeps clear
of every follower below, ``"never"`` of none. Only the reference (or a moving
circle), whose input is never filtered, can then still leave a follower no
input: such a follower is *promoted* (with ``"cornered"`` and ``"always"``):
a last pass filters it first, right below the reference, and every other
follower yields to its arc as to a robot above (:func:`_promote`), kept only
when every follower then has a passing input. A
follower's correction never changes the inputs of a robot above it in the
step's order (at a cornered step it may change where a robot above goes:
around it), and robots after it see its filtered endpoint. The certificate
and its limits are in ``docs/safety.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from formation.dynamics import UNICYCLE_INPUTS
from formation.kinematics import Array, ArrayLike, BoolArray, IntArray
from formation.plant import Plant
from formation.safety.along import clears_along, floors
from formation.safety.candidates import (
    DASH,
    ESCAPE,
    FALLBACK,
    NOMINAL,
    RESCUES,
    SHORT,
    SMOOTH,
    STAGES,
    TURN,
    Above,
    correct,
    misses,
    smooth_candidate,
)
from formation.safety.circles import Circles, circles_at
from formation.safety.params import DEFAULT_FILTER, FilterParams
from formation.safety.predict import check_model, endpoints, model_state, velocities
from formation.safety.robust import plant_bound, resolve_region
from formation.safety.walls import walls_at, walls_of
from formation.supervisor.base import MAX_WRAPPERS, MODE_REF, MODE_VR, Mode, ModeState, Supervisor, get_supervisor
from formation.supervisor.base import start_certificate as inner_start_certificate
from formation.supervisor.geometry import Geometry

__all__ = ["DASH", "ESCAPE", "FALLBACK", "NOMINAL", "RESCUES", "SHORT", "SMOOTH", "STAGES", "TURN", "FilterState",
           "SafetyFilter", "WrappedState", "filter_inputs",
           "smooth_candidate"]

@dataclass(frozen=True, eq=False)
class WrappedState(ModeState):
    """The state of a filter around a supervisor: the inner supervisor's state and what the filter changed.

    Attributes
    ----------
    mode : int array (B, N)
        The inner supervisor's mode: figures, events and switch counts are its.
    inner : ModeState
        The inner supervisor's own state.
    active : bool array (B, N)
        Filtered at the last step (the command is not the inner supervisor's).
    """

    inner: ModeState
    active: BoolArray

    def details(self, b: IntArray, i: IntArray) -> tuple[IntArray, IntArray, Array, Array, IntArray]:
        """The inner state's event details (leaders, target lengths, other robot)."""
        return self.inner.details(b, i)

    def intervened(self) -> BoolArray:
        """``active``: the robots whose command of this step the filter changed."""
        return self.active


@dataclass(frozen=True, eq=False)
class FilterState(WrappedState):
    """The safety filter's state: the inner supervisor's, and what the filter did.

    All arrays are (B, N); row 0, the reference, is never filtered.

    Attributes
    ----------
    mode : int array
        The inner supervisor's mode (codes into its ``modes``): figures,
        events and switch counts are those of the inner supervisor.
    inner : ModeState
        The inner supervisor's own state.
    active : bool array
        Filtered at the last step (its input is not the nominal one).
    stage : int8 array
        Which stage gave the last step's input: 0 nominal, 1 smooth,
        2 fallback, 3 escape, 4 short, 5 dash, 6 turn (:data:`STAGES`).
    interventions : int array
        Steps filtered so far (``smooth_steps + fallback_steps + rescue_steps``).
    smooth_steps, fallback_steps : int arrays
        Steps given by the smooth candidate, by the exact fallback.
    rescue_steps : int array
        Steps given by a rescue (:data:`RESCUES`: the fallback's arc came too
        close inside the step).
    episodes : int array
        Runs of consecutive filtered steps (interventions that started).
    unmet_steps : int array
        Steps where no candidate passed: the applied fallback misses some
        ``R_ij`` at its predicted endpoint (never for the unicycle with
        unbounded inputs: the certificate at the steps) or some floor along
        the step. A run with none kept every pair at or above its floor at
        every instant.
    """

    stage: IntArray
    interventions: IntArray
    smooth_steps: IntArray
    fallback_steps: IntArray
    rescue_steps: IntArray
    episodes: IntArray
    unmet_steps: IntArray


def wrap(sup: Any, inner: Supervisor | str, params: Any, params_type: type, what: str, suffix: str) -> None:
    """Set up a filter ``sup`` around ``inner``: checks, ``inner``, ``params``, and its per-instance name and modes.

    ``inner`` is an instance or a registered name; it must command
    ``(v, omega)``. ``name`` becomes ``"<inner name>+<suffix>"`` and ``modes``
    the inner supervisor's (per instance, over the class defaults).

    Raises
    ------
    TypeError
        For an ``inner`` that is not a supervisor, or ``params`` not of ``params_type``.
    ValueError
        For an ``inner`` that commands other inputs, or already wrapped
        :data:`~formation.supervisor.base.MAX_WRAPPERS` times.
    """
    if isinstance(inner, str):
        inner = get_supervisor(inner)
    if not all(hasattr(inner, a) for a in ("modes", "init", "step")):
        raise TypeError(f"{what}: inner must be a supervisor (an instance with modes, init and step, or a "
                        f"registered name), got {type(inner).__name__}")
    inner_name = str(getattr(inner, "name", type(inner).__name__))
    if inner_name.count("+") >= MAX_WRAPPERS:
        raise ValueError(f"{what}: {inner_name.count('+') + 1:,} wrappers around {inner_name.partition('+')[0]!r}; "
                         f"expected at most {MAX_WRAPPERS} (formation.supervisor.base.MAX_WRAPPERS)")
    if not isinstance(params, params_type):
        raise TypeError(f"{what}: params must be {params_type.__name__}, got {type(params).__name__}")
    inputs = tuple(getattr(inner, "inputs", UNICYCLE_INPUTS))
    if inputs != UNICYCLE_INPUTS:
        raise ValueError(f"{what}: the inner supervisor commands ({', '.join(inputs)}), "
                         f"not ({', '.join(UNICYCLE_INPUTS)})")
    sup.inner = inner
    sup.params = params
    sup.__dict__["name"] = f"{inner_name}+{suffix}"
    sup.__dict__["modes"] = tuple(inner.modes)


class SafetyFilter:
    """A priority safety filter around a supervisor (module docstring, ``docs/safety.md``).

    Parameters
    ----------
    inner : Supervisor or str
        The supervisor whose commands are filtered (an instance or a
        registered name).
    params : FilterParams
        Defaults: :data:`formation.safety.DEFAULT_FILTER`.

    Attributes
    ----------
    name : str
        ``"<inner name>+filter"``.
    modes : tuple of Mode
        The inner supervisor's.
    inputs : tuple of str
        ``("v", "omega")``.

    Notes
    -----
    ``name`` and ``modes`` are per instance (they are the inner
    supervisor's); they are declared as class variables, with the plain
    filter's values as class defaults, because the :class:`Supervisor`
    protocol declares them so.

    Examples
    --------
    >>> import formation as fm
    >>> sup = fm.get_supervisor("proposed+filter")       # SafetyFilter(get_supervisor("proposed"))
    >>> sup = SafetyFilter("vr-only", FilterParams(margin=2.0))
    """

    name: ClassVar[str] = "filter"
    modes: ClassVar[tuple[Mode, ...]] = (MODE_REF, MODE_VR)
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS
    params_type: ClassVar[type] = FilterParams

    inner: Supervisor
    params: FilterParams

    def __init__(self, inner: Supervisor | str, params: FilterParams = DEFAULT_FILTER) -> None:
        wrap(self, inner, params, FilterParams, "safety filter", "filter")

    def __repr__(self) -> str:
        return f"SafetyFilter({self.inner!r}, {self.params!r})"

    @staticmethod
    def refuses(plant: Plant, params: FilterParams | None = None) -> tuple[str, str] | None:
        """``region = "auto"`` where the plant's tables give no bound (:func:`formation.safety.robust.plant_bound`)."""
        if params is None or not isinstance(params.region, str):
            return None
        try:
            why = plant_bound(plant).why
        except ValueError as err:
            return "supervisor.filter.region", str(err)
        return None if not why else ("supervisor.filter.region", f'region = "auto": {why}')

    def start_certificate(self, plant: Plant, state: Any = None) -> np.ndarray | None:
        """The inner supervisor's words (:func:`formation.supervisor.base.start_certificate`): none of its own."""
        return inner_start_certificate(self.inner, plant, state.inner if isinstance(state, WrappedState) else None)

    def init(self, plant: Plant) -> FilterState:
        """The inner supervisor's initial state, nothing filtered yet."""
        check_model(plant.dynamics)
        inner = self.inner.init(plant)
        shape = (plant.B, plant.N)

        def zeros() -> IntArray:
            return np.zeros(shape, dtype=np.int64)

        return FilterState(
            mode=inner.mode, inner=inner, active=np.zeros(shape, dtype=bool), stage=np.zeros(shape, dtype=np.int8),
            interventions=zeros(), smooth_steps=zeros(), fallback_steps=zeros(), rescue_steps=zeros(),
            episodes=zeros(), unmet_steps=zeros(),
        )

    def step(self, t: float, g: Geometry, state: FilterState, plant: Plant) -> tuple[Array, FilterState]:
        """The inner supervisor's commands, filtered; the new state."""
        u_nom, inner = self.inner.step(t, g, state.inner, plant)
        u, stage, unmet = filter_inputs(g, u_nom, plant, resolve_region(self.params, plant), t=t)
        active = stage != NOMINAL
        new = FilterState(
            mode=inner.mode,
            inner=inner,
            active=active,
            stage=stage,
            interventions=state.interventions + active,
            smooth_steps=state.smooth_steps + (stage == SMOOTH),
            fallback_steps=state.fallback_steps + (stage == FALLBACK),
            rescue_steps=state.rescue_steps + (stage >= ESCAPE),
            episodes=state.episodes + (active & ~state.active),
            unmet_steps=state.unmet_steps + unmet,
        )
        return u, new


def filter_inputs(g: Geometry, u_nom: Array, plant: Plant, params: FilterParams = DEFAULT_FILTER,
                  *, only: Sequence[int] | None = None, t: ArrayLike = 0.0) -> tuple[Array, IntArray, BoolArray]:
    """Filter the commands ``u_nom`` (B, N, 2) of one step down the priority chain.

    A follower's input is accepted when its endpoint keeps every ``R_ij`` and
    its arc keeps every floor ``F_ij`` along the step
    (:mod:`formation.safety.along`) from every robot above, and
    ``min(rho_ij, R_ij)`` and the floor from the filtered followers below that
    ``params.clear_below`` keeps clear of, standing where they are (with
    ``"cornered"``, those a previous pass of this step left with no passing
    input).

    Every follower also keeps clear of every circular obstacle
    (:mod:`formation.safety.circles`: a robot above on a straight line that
    never yields) with ``s = D + r + margin + region``, and of every wall and polygon
    edge (:mod:`formation.safety.walls`: a segment standing still) with
    ``s = D + margin + region``.

    Parameters
    ----------
    t : float or array (B,)
        The step's time (per scenario): where the moving circles are.
    only : sequence of int, optional
        The followers whose commands are filtered (default: every follower).
        The others' commands are kept as given, so their endpoints are final:
        a follower of ``only`` yields to every robot above it and to every
        robot not in ``only``, and each pair with a robot of ``only`` is
        handled by one of its robots (the one of ``only``, the lower one if
        both are). The certificate of ``docs/safety.md`` then holds for every
        such pair. Used by the shield of :mod:`formation.envs`.

    Returns
    -------
    u : (B, N, 2)
        The filtered commands (``u_nom`` itself, not a copy, when no follower
        is corrected).
    stage : int8 (B, N)
        0 nominal, 1 smooth, 2 fallback, 3 escape, 4 short, 5 dash, 6 turn (:data:`STAGES`).
    unmet : bool (B, N)
        The chosen input misses some ``R_ij`` at its endpoint or some floor
        along the step.
    """
    B, N = u_nom.shape[:2]
    scene = _Scene(g.q, g.u_prev, g.rho, plant.v_max, plant.omega_max, np.asarray(plant.D, dtype=float),
                   circles_at(plant.obstacles, t, plant.dt, B), walls_of(plant.obstacles))
    chain = _chain(N, only)
    mode = params.clear_below
    protect = np.full(N, mode == "always")
    u, stage, unmet = _pass(scene, u_nom, plant, params, chain, protect)
    if mode == "never":
        return u, stage, unmet
    guarded = np.broadcast_to(protect, (B, N)).copy()  # the followers the robots above keep clear of, row by row
    todo = np.flatnonzero(unmet.any(axis=1)) if mode == "cornered" else np.zeros(0, dtype=np.int64)
    while todo.size:  # a cornered follower: the chain again, the robots above keeping clear of where it stands
        guarded[todo] |= unmet[todo]
        if u is u_nom:
            u = u_nom.copy()
        masks, group = np.unique(guarded[todo], axis=0, return_inverse=True)
        for k, mask in enumerate(masks):
            rows = todo[group.ravel() == k]
            u[rows], stage[rows], unmet[rows] = _pass(scene.take(rows), u_nom[rows], plant, params,
                                                      chain, mask)
        todo = todo[(unmet[todo] & ~guarded[todo]).any(axis=1)]
    return _promote(scene, (u, stage, unmet), u_nom, plant, params, (only, guarded))


def _promote(sc: _Scene, out: tuple[Array, IntArray, BoolArray], u_nom: Array, plant: Plant, params: FilterParams,
             kept: tuple[Sequence[int] | None, BoolArray]) -> tuple[Array, IntArray, BoolArray]:
    """The last pass of a step: a follower still cornered while every robot above keeps clear of it standing
    (so by the reference, or a moving circle, which never yield) is filtered first, right below the reference,
    and the others keep clear of its arc as of a robot above; ``kept`` is ``(only, guarded)``. A row keeps that
    pass only if it leaves no follower without a passing input (else the last pass's inputs stay)."""
    u, stage, unmet = out
    only, guarded = kept
    stuck = unmet & guarded
    todo = np.flatnonzero(stuck.any(axis=1))
    if todo.size == 0:
        return u, stage, unmet
    if u is u_nom:
        u = u_nom.copy()
    N = u_nom.shape[1]
    keys, group = np.unique(np.concatenate([guarded[todo], stuck[todo]], axis=1), axis=0, return_inverse=True)
    for k, key in enumerate(keys):
        rows = todo[group.ravel() == k]
        first = [int(i) for i in np.flatnonzero(key[N:])]
        u_p, stage_p, unmet_p = _pass(sc.take(rows), u_nom[rows], plant, params, _chain(N, only, first), key[:N])
        met = ~unmet_p.any(axis=1)
        u[rows[met]], stage[rows[met]], unmet[rows[met]] = u_p[met], stage_p[met], unmet_p[met]
    return u, stage, unmet


class _Scene(NamedTuple):
    """What the filter reads of the step's geometry and the plant, for some rows of the batch."""

    q: Array
    u_prev: Array
    rho: Array
    v_max: Array
    omega_max: Array
    D: Array
    circles: Circles | None = None
    walls: Array | None = None  # every wall and polygon edge (S, 4), shared by the rows

    def take(self, rows: IntArray) -> _Scene:
        """The rows ``rows``."""
        return _Scene(self.q[rows], self.u_prev[rows], self.rho[rows], self.v_max[rows], self.omega_max[rows],
                      self.D[rows], None if self.circles is None else self.circles.take(rows), self.walls)


def _pass(sc: _Scene, u_nom: Array, plant: Plant, params: FilterParams, chain: list[tuple[int, Any, IntArray]],
          protect: BoolArray) -> tuple[Array, IntArray, BoolArray]:
    """One pass down the priority chain: every follower's test takes the robots above and the followers below it
    with ``protect`` (N,) standing where they are. ``plant`` gives the robot model and ``dt`` only."""
    dyn, dt = plant.dynamics, plant.dt
    B, N = u_nom.shape[:2]
    x = model_state(dyn, sc.q, sc.u_prev)
    lim = (sc.v_max, sc.omega_max)
    E = endpoints(dyn, x, u_nom, *lim, dt)  # nominal endpoints (B, N, 3)
    W = velocities(dyn, x, u_nom, *lim, dt)  # and velocities (B, N, 2)
    if params.prediction == "previous":
        heard = sc.u_prev.copy()
        heard[:, 0] = u_nom[:, 0]  # the reference's own input
        P, V = endpoints(dyn, x, heard, *lim, dt), velocities(dyn, x, heard, *lim, dt)
    else:
        P, V = E.copy(), W.copy()  # robots above: their filtered arcs, filled in down the chain
    s = params.barrier(sc.D)
    u = u_nom
    stage = np.zeros((B, N), dtype=np.int8)
    unmet = np.zeros((B, N), dtype=bool)
    contact = 2.0 * sc.D[:, None]
    for i, others, lower in chain:
        rho_i = sc.rho[:, i][:, others]  # (B, M): the robots follower i yields to
        R = params.required(rho_i, s)
        F = floors(rho_i, R, params.slack, contact)
        q_o, P_o, V_o = sc.q[:, others], P[:, others], V[:, others]
        below = lower[protect[lower]]
        if below.size:  # and the followers below, standing where they are
            q_o, P_o, V_o, R, F = _with_below(sc, i, below, (q_o, P_o, V_o, R, F), params, s, contact)
        if sc.circles is not None:  # and the circles, robots above that never yield
            c = sc.circles
            _, R_c, F_c = c.constraints(sc.q[:, i, :2], sc.D, params)
            q_o, P_o, V_o, R, F = (np.concatenate(pair, axis=1) for pair in ((q_o, c.q), (P_o, c.P), (V_o, c.V),
                                                                              (R, R_c), (F, F_c)))
        walls = None if sc.walls is None else walls_at(sc.walls, sc.q[:, i, :2], sc.D, params)
        ok = ~misses(E[:, i], P_o, R)
        idx = np.flatnonzero(ok)
        ok[idx] = clears_along(sc.q[idx, i], W[idx, i], E[idx, i], q_o[idx], V_o[idx], P_o[idx], F[idx], dt)
        if walls is not None and (idx := np.flatnonzero(ok)).size:  # and the walls and polygons
            ok[idx] = walls.take(idx).passes(sc.q[idx, i], W[idx, i], E[idx, i], dt)
        bad = np.flatnonzero(~ok)
        if bad.size == 0:
            continue
        if u is u_nom:
            u = u_nom.copy()
        above = Above(q_o[bad], P_o[bad], V_o[bad], R[bad], F[bad], None if walls is None else walls.take(bad))
        u_i, e_i, w_i, st, miss = correct(dyn, dt, params, sc.q[bad, i], x[bad, i], u_nom[bad, i], E[bad, i],
                                           above, sc.v_max[bad], sc.omega_max[bad])
        u[bad, i], stage[bad, i], unmet[bad, i] = u_i, st, miss
        if params.prediction == "filtered":
            P[bad, i], V[bad, i] = e_i, w_i
    return u, stage, unmet


def _chain(N: int, only: Sequence[int] | None,
           first: Sequence[int] = ()) -> list[tuple[int, slice | IntArray, IntArray]]:
    """Each filtered follower, in the order filtered, the robots it yields to (a slice ``:i`` for the full chain),
    and the filtered followers after it. ``first``: followers filtered first (in that order, right below the
    reference), the others after them in priority order; the robots a follower yields to are then the robots not
    filtered, then those filtered before it, in that order."""
    if only is None and not first:
        return [(i, slice(0, i), np.arange(i + 1, N, dtype=np.int64)) for i in range(1, N)]
    chosen = list(range(1, N)) if only is None else sorted({int(i) for i in only})
    if any(not 1 <= i < N for i in chosen):
        raise ValueError(f"filter_inputs: only: expected followers 1 to {N - 1}, got {list(chosen)!r}")
    if not first:
        return [(i, np.array([j for j in range(N) if j < i or (j != i and j not in chosen)], dtype=np.int64),
                 np.array([j for j in chosen if j > i], dtype=np.int64)) for i in chosen]
    order = [*first, *(i for i in chosen if i not in first)]
    fixed = [j for j in range(N) if j not in chosen]
    return [(i, np.array([*fixed, *order[:k]], dtype=np.int64), np.array(order[k + 1:], dtype=np.int64))
            for k, i in enumerate(order)]


def _with_below(sc: _Scene, i: int, below: IntArray, above: tuple[Array, Array, Array, Array, Array],
                params: FilterParams, s: Array, contact: Array) -> tuple[Array, Array, Array, Array, Array]:
    """The robots follower ``i`` keeps clear of: those above (``above``: poses, endpoints, velocities, ``R``,
    floors), then those ``below`` standing where they are, at ``min(rho, R)`` at the end and their floor along."""
    q_o, P_o, V_o, R, F = above
    q_b = sc.q[:, below]
    rho_b = sc.rho[:, i][:, below]
    R_b = np.minimum(rho_b, params.required(rho_b, s))
    F_b = floors(rho_b, R_b, params.slack, contact)
    return (np.concatenate([q_o, q_b], axis=1), np.concatenate([P_o, q_b], axis=1),
            np.concatenate([V_o, np.zeros((*q_b.shape[:2], 2))], axis=1), np.concatenate([R, R_b], axis=1),
            np.concatenate([F, F_b], axis=1))
