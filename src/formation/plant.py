"""A batch of scenarios as arrays: what the simulator and supervisors compute on.

A :class:`Plant` holds ``B`` scenarios of ``N`` robots each. Robot 0 is the
reference; robots ``1..N-1`` are followers in priority order (1 = highest).
Everything is an array with a leading batch axis, so one step of the
simulator advances all ``B x N`` robots with array operations.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from formation.dynamics import Dynamics, Unicycle
from formation.formation_change import Formations, Plan, plan_changes, same_formations
from formation.kinematics import Array, IntArray, heading, step
from formation.obstacles import Obstacles, same_obstacles
from formation.params import ControlParams, LLParams, SwitchParams
from formation.reference_path import input_at, pieces, same_schedule
from formation.uncertainty import Uncertainty

__all__ = ["Plant"]


@dataclass(frozen=True, eq=False)
class Plant:
    """Arrays of a batch of scenarios (shapes use ``B`` trials, ``N`` robots).

    Attributes
    ----------
    names : tuple of str
        Robot names, reference first.
    q0 : array (B, N, 3)
        Initial poses.
    offset : array (B, N, 2)
        ``(r, l)`` of each follower's VR; row 0 (the reference) is unused.
    u_ref : array (B, 2)
        The reference robot's input ``(v, omega)`` from the start (for the whole
        run without ``schedule``).
    D, d, delta, v_max, omega_max, comm_range : array (B,)
        Robot geometry and limits (:class:`formation.params.RobotParams`).
    k_vr, k_ll : array (B, 2)
        Gains (:class:`formation.params.Gains`).
    dt : float
    steps : int
    save_every : int
    ll : LLParams
    switch : SwitchParams
    dynamics : Dynamics
        The robot model (:mod:`formation.dynamics`), shared by all robots;
        ``q0`` holds the poses, the model's :meth:`~formation.dynamics.Dynamics.initial`
        the full initial states.
    obstacles : Obstacles or None
        The obstacles (:class:`formation.obstacles.Obstacles`), shared by every
        scenario of the batch; ``None``: none.
    schedule : array (M, 3) or None
        Changes of the reference's input ``[t, v, omega]`` (times increasing),
        shared by the batch (:mod:`formation.reference_path`); ``None``: none.
    formations : Formations or None
        Named formations and the rule that changes between them, shared by the batch
        (:mod:`formation.formation_change`; :attr:`plan` the changes of each scenario); ``None``: none,
        ``offset`` for the whole run.
    uncertainty : Uncertainty or None
        Measurement noise and input disturbances (:mod:`formation.uncertainty`), shared by the batch;
        ``None``: none.
    seeds : int array (B,) or None
        The seed of each scenario's noise (``[noise] seed``, or the trial's seed in a sweep).
    control : ControlParams or None
        The sliding-mode VR law's parameters (``[control] vr = "sliding"``), shared by the batch; ``None``:
        the linearising law.

    Raises
    ------
    TypeError, ValueError
        For ``steps`` not an integer ``>= 0``, ``save_every`` not an integer
        ``>= 1`` or ``dt`` not a finite number ``> 0``.
    """

    names: tuple[str, ...]
    q0: Array
    offset: Array
    u_ref: Array
    D: Array
    d: Array
    delta: Array
    v_max: Array
    omega_max: Array
    comm_range: Array
    k_vr: Array
    k_ll: Array
    dt: float
    steps: int
    save_every: int
    ll: LLParams
    switch: SwitchParams
    dynamics: Dynamics = field(default_factory=Unicycle)
    obstacles: Obstacles | None = None
    schedule: Array | None = None
    formations: Formations | None = None
    uncertainty: Uncertainty | None = None
    seeds: Array | None = None
    control: ControlParams | None = None

    def __post_init__(self) -> None:
        for key, low in (("steps", 0), ("save_every", 1)):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, numbers.Integral):
                raise TypeError(f"Plant: {key} must be an int, got {type(x).__name__}")
            if x < low:
                raise ValueError(f"Plant: {key}: expected an integer >= {low}, got {x}")
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, numbers.Real):
            raise TypeError(f"Plant: dt must be a float, got {type(dt).__name__}")
        if not (0.0 < dt and math.isfinite(dt)):
            raise ValueError(f"Plant: dt: expected a finite number > 0, got {dt}")

    @property
    def B(self) -> int:
        """Number of scenarios in the batch."""
        return int(self.q0.shape[0])

    @property
    def N(self) -> int:
        """Robots per scenario (reference included)."""
        return int(self.q0.shape[1])

    @property
    def K(self) -> int:
        """Number of obstacles (0 without)."""
        return 0 if self.obstacles is None else len(self.obstacles)

    @property
    def safety(self) -> Array:
        """Collision threshold ``2(D + d)``, shape (B,)."""
        return 2.0 * (self.D + self.d)

    @property
    def ll_clearance(self) -> Array:
        """``2(D + d) + D + delta``, the l-l safety length of eq. 10-13, shape (B,)."""
        return 2.0 * (self.D + self.d) + self.D + self.delta

    def initial_velocity(self) -> Array:
        """Body velocities ``(v, omega)`` before the first step, (B, N, 2): the reference's input, followers at rest."""
        vel = np.zeros((self.B, self.N, 2))
        vel[:, 0] = self.u_ref
        return vel

    def reference_input(self, k: int | IntArray) -> Array:
        """The reference's input over step ``k`` (an int, or one per scenario (B,)): (B, 2)."""
        return input_at(self.u_ref, self.schedule, self.dt, k)

    @functools.cached_property
    def plan(self) -> Plan | None:
        """The formation changes of every scenario (:func:`formation.formation_change.plan_changes`), computed
        once; ``None`` without :attr:`formations`."""
        if self.formations is None:
            return None
        return plan_changes(self.formations, self.q0, self.offset, self.u_ref, self.D + self.d,
                            obstacles=self.obstacles, schedule=self.schedule, dt=self.dt, steps=self.steps)

    def offset_at(self, k: int | IntArray) -> Array:
        """Every robot's ``(r, l)`` over step ``k`` (an int, or one per scenario (B,)), (B, N, 2): ``offset``,
        or the plan's after its changes."""
        plan = self.plan
        return self.offset if plan is None else plan.offset_at(k)

    def sampled_offsets(self, t: Array) -> Array:
        """Every robot's ``(r, l)`` in the first scenario: (N, 2) without formation changes, else at each saved
        time ``t`` (S,): (S, N, 2)."""
        plan = self.plan
        if plan is None:
            return np.asarray(self.offset[0])
        k = np.rint(np.asarray(t, dtype=float) / self.dt).astype(np.int64)
        return np.asarray(plan.offset[0, np.sum(plan.steps[0][None, :] <= k[:, None], axis=1)])

    def reference_pose(self, t: float | Array) -> Array:
        """Closed-form pose of the reference robot at time ``t`` (a time), shape (B, 3).

        Uses the exact arc solution of eq. 1 for the constant input ``u_ref``,
        piece by piece with a schedule (:func:`formation.reference_path.pieces`).
        """
        if self.schedule is None:
            return step(self.q0[:, 0], self.u_ref, np.asarray(t, dtype=float))
        path = pieces(self.q0[:, 0], self.u_ref, self.schedule, self.dt, self.steps)
        t0, _, q, u = next((p for p in reversed(path) if p[0] <= float(t)), path[0])
        return step(q, u, float(t) - t0)

    def reference_velocity(self, q_ref: Array) -> Array:
        """Velocity of the reference's control point, shape (B, 2)."""
        return self.u_ref[:, 0:1] * heading(q_ref[..., 2])

    @staticmethod
    def stack(plants: Sequence[Plant]) -> Plant:
        """Concatenate plants with the same robot names and time grid along the batch axis."""
        first = plants[0]
        for p in plants[1:]:
            if p.names != first.names or p.N != first.N:
                raise ValueError("plants to stack must have the same robots")
            if (p.dt, p.steps, p.save_every) != (first.dt, first.steps, first.save_every):
                raise ValueError("plants to stack must share dt, steps and save_every")
            if p.ll != first.ll or p.switch != first.switch:
                raise ValueError("plants to stack must share l-l and switching parameters")
            if p.dynamics != first.dynamics:
                raise ValueError("plants to stack must share the robot model")
            if not same_obstacles(p.obstacles, first.obstacles):
                raise ValueError("plants to stack must share the obstacles")
            if not same_schedule(p.schedule, first.schedule):
                raise ValueError("plants to stack must share the reference's schedule")
            if not same_formations(p.formations, first.formations):
                raise ValueError("plants to stack must share the formations and their change rule")
            if p.uncertainty != first.uncertainty or (p.seeds is None) != (first.seeds is None):
                raise ValueError("plants to stack must share the noise, disturbances and [comm]")
            if p.control != first.control:
                raise ValueError("plants to stack must share the VR tracking law")

        def cat(get: Callable[[Plant], Array]) -> Array:
            return np.concatenate([get(p) for p in plants], axis=0)

        return Plant(
            names=first.names,
            q0=cat(lambda p: p.q0),
            offset=cat(lambda p: p.offset),
            u_ref=cat(lambda p: p.u_ref),
            D=cat(lambda p: p.D),
            d=cat(lambda p: p.d),
            delta=cat(lambda p: p.delta),
            v_max=cat(lambda p: p.v_max),
            omega_max=cat(lambda p: p.omega_max),
            comm_range=cat(lambda p: p.comm_range),
            k_vr=cat(lambda p: p.k_vr),
            k_ll=cat(lambda p: p.k_ll),
            dt=first.dt,
            steps=first.steps,
            save_every=first.save_every,
            ll=first.ll,
            switch=first.switch,
            dynamics=first.dynamics,
            obstacles=first.obstacles,
            schedule=first.schedule,
            formations=first.formations,
            uncertainty=first.uncertainty,
            control=first.control,
            seeds=None if first.seeds is None else cat(lambda p: p.seeds if p.seeds is not None else np.zeros(0)),
        )

    def _map_arrays(self, f: Callable[[Array], Array]) -> Plant:
        """A plant with ``f`` applied to every per-scenario array (batch axis first), the rest shared."""
        return Plant(
            names=self.names,
            q0=f(self.q0),
            offset=f(self.offset),
            u_ref=f(self.u_ref),
            D=f(self.D),
            d=f(self.d),
            delta=f(self.delta),
            v_max=f(self.v_max),
            omega_max=f(self.omega_max),
            comm_range=f(self.comm_range),
            k_vr=f(self.k_vr),
            k_ll=f(self.k_ll),
            dt=self.dt,
            steps=self.steps,
            save_every=self.save_every,
            ll=self.ll,
            switch=self.switch,
            dynamics=self.dynamics,
            obstacles=self.obstacles,
            schedule=self.schedule,
            formations=self.formations,
            uncertainty=self.uncertainty,
            control=self.control,
            seeds=None if self.seeds is None else f(self.seeds),
        )

    def repeat(self, n: int) -> Plant:
        """Each scenario of the batch repeated ``n`` times (``B * n`` scenarios)."""
        return self._map_arrays(lambda x: np.repeat(x, n, axis=0))

    def take(self, index: IntArray | slice | int) -> Plant:
        """The sub-batch ``index``: integer indices, a slice or one index (keeps the batch axis)."""
        sub = slice(index, index + 1) if isinstance(index, int) else index
        return self._map_arrays(lambda x: x[sub])
