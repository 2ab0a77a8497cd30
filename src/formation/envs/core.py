"""The batched engine of the environments: ``B`` episodes stepped at once, learners' commands in.

:class:`Episodes` runs the loop of :func:`formation.sim.simulate_batch`, one
step per call, with the learners' rows of the command replaced by theirs::

    g           = Geometry.of(pose_k, velocity_{k-1}, plant)
    u_k, state  = supervisor.step(t_k, g, state, plant)      # computed ahead: info's supervisor_action
    u_k         = dynamics.clip(u_k)
    u_k[learn]  = the learners' commands                      # (through the shield, if any)
    x_{k+1}     = dynamics.step(x_k, u_k, dt)

so learners that send the supervisor's own commands reproduce the plain run
to the last bit. Episodes of one batch may be at different steps (one ended
and started again): the supervisor is then called once per group of
episodes at the same step, with that step's time. Nothing here imports
Gymnasium.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from formation.envs.config import Setup
from formation.envs.observe import learner_facts, observe, step_terms
from formation.errors import SimulationError
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.safety.filter import NOMINAL, filter_inputs
from formation.sim import nonfinite_error
from formation.supervisor.base import ModeState, merge_state, take_state
from formation.supervisor.geometry import Geometry
from formation.sweep.draws import draw_trial

__all__ = ["Episodes", "Outcome"]


@dataclass(frozen=True, eq=False)
class Outcome:
    """What one step of some episodes gives, for those episodes (``R`` of them, ``L`` learners each).

    Attributes
    ----------
    reward : (R, L)
    contact : bool (R, L)
        The learner is in contact (closer than ``2D`` to a robot) after the step.
    any_contact : bool (R,)
        Some pair of robots is in contact after the step.
    terminated, truncated : bool (R,)
    applied : (R, L, 2)
        The learners' commands ``(v, omega)`` applied over the step (after the shield and the robots' limits).
    shielded : bool (R, L)
        The shield changed the learner's command.
    """

    reward: Array
    contact: BoolArray
    any_contact: BoolArray
    terminated: BoolArray
    truncated: BoolArray
    applied: Array
    shielded: BoolArray

    def facts(self) -> dict[str, np.ndarray]:
        """What ``info`` says of a step beyond :meth:`Episodes.facts`: ``applied``, ``shielded``, ``contact``,
        ``any_contact``."""
        return {"applied": self.applied, "shielded": self.shielded, "contact": self.contact,
                "any_contact": self.any_contact}


class Episodes:
    """``B`` episodes of one :class:`~formation.envs.config.Setup`, stepped together.

    Parameters
    ----------
    setup : Setup
    B : int
        Episodes (one Gymnasium environment: 1; a vector environment: ``num_envs``).

    Attributes
    ----------
    plant : Plant
        The batch as it is now (each episode's drawn start, offsets and gains).
    k : int array (B,)
        Steps done in each episode.
    g : Geometry
        The geometry of the current step.
    """

    def __init__(self, setup: Setup, B: int) -> None:
        self.setup = setup
        self.B = B
        self.plant: Plant = setup.plant.repeat(B)
        dyn = self.plant.dynamics
        self.x = dyn.initial(self.plant.q0, self.plant.u_ref)
        self.vel = self.plant.initial_velocity()
        self.k: IntArray = np.zeros(B, dtype=np.int64)
        self.state: ModeState = setup.supervisor.init(self.plant)
        self.g = Geometry.of(self.x[..., :3], self.vel, self.plant, self.plant.reference_input(self.k),
                             self.plant.offset_at(self.k))
        self._u_sup, self._next = self._decide()
        self._learners = np.array(setup.learners, dtype=np.int64)

    # -- episodes in and out ------------------------------------------------------------------
    def reset(self, rows: IntArray, rngs: list[np.random.Generator]) -> None:
        """Start the episodes ``rows`` again, each drawing its start from its generator (``rngs``, one a row)."""
        p, s = self.plant, self.setup
        if s.draw is not None:
            q0, offset, k_vr, k_ll = p.q0.copy(), p.offset.copy(), p.k_vr.copy(), p.k_ll.copy()
            for b, rng in zip(rows, rngs, strict=True):
                d = draw_trial(s.scenario, s.draw, rng)
                q0[b, 1:], offset[b, 1:], k_vr[b], k_ll[b] = d.starts, d.offsets, d.k_vr, d.k_ll
            old, p = p, replace(p, q0=q0, offset=offset, k_vr=k_vr, k_ll=k_ll)
            if len(rows) < self.B and p.formations is not None:  # re-plan the changes of the rows drawn only
                was, drawn = old.plan, p.take(rows).plan
                if was is not None and drawn is not None:
                    p.__dict__["plan"] = was.with_rows(rows, drawn)  # Plant.plan's cache
            self.plant = p
        if len(rows) == self.B:
            self.x = p.dynamics.initial(p.q0, p.u_ref)
            self.vel = p.initial_velocity()
            self.state = s.supervisor.init(p)
        else:
            sub = p.take(rows)
            self.x[rows] = p.dynamics.initial(sub.q0, sub.u_ref)
            self.vel[rows] = sub.initial_velocity()
            self.state = merge_state(self.state, rows, s.supervisor.init(sub))
        self.k[rows] = 0
        self._refresh()

    def step(self, rows: IntArray, commands: Array) -> Outcome:
        """Advance the episodes ``rows`` by one step, the learners commanding ``commands`` (R, L, 2) ``(v, omega)``.

        The other episodes stay where they are.
        """
        every = len(rows) == self.B
        p = self.plant if every else self.plant.take(rows)
        g = self.g if every else self.g.take(rows)
        dyn, dt = p.dynamics, p.dt
        u = self._u_sup[rows]
        u[:, self._learners] = commands
        u = dyn.clip(u, p.v_max, p.omega_max)
        shielded = np.zeros((len(rows), len(self._learners)), dtype=bool)
        if self.setup.shield is not None:
            only = None if len(self._learners) == p.N - 1 else self.setup.learners  # None: the whole chain
            u, stage, _ = filter_inputs(g, u, p, self.setup.shield, only=only, t=self.k[rows] * p.dt)
            u = dyn.clip(u, p.v_max, p.omega_max)
            shielded = stage[:, self._learners] != NOMINAL
        x = self.x[rows]
        _check_finite(self.k[rows], x, u, p, self.setup, self._next.mode[rows])
        self.vel[rows] = dyn.velocity(x, u, dt)
        self.x[rows] = dyn.step(x, u, dt)
        self.state = self._next if every else merge_state(self.state, rows, take_state(self._next, rows))
        self.k[rows] += 1
        self._refresh()
        g1 = self.g if every else self.g.take(rows)
        reward, contact, any_contact = step_terms(g1, u, p, self._learners, self.setup.config.reward)
        terminated = np.asarray(contact.any(axis=1)) & self.setup.config.terminate_on_contact
        truncated = self.k[rows] >= p.steps
        return Outcome(reward, contact, any_contact, terminated, truncated & ~terminated,
                       u[:, self._learners].copy(), shielded)

    # -- what the learners see ----------------------------------------------------------------
    def observations(self) -> Array:
        """Every learner's observation now, (B, L, D) (``docs/envs.md``, "Observations")."""
        return observe(self.g, self._learners, self.setup.radius, self.setup.slots)

    def supervisor_commands(self) -> Array:
        """The supervisor's commands ``(v, omega)`` for every learner now, (B, L, 2), within the robots' limits."""
        return self._u_sup[:, self._learners].copy()

    def facts(self) -> dict[str, Array]:
        """What ``info`` says of every episode now: ``t`` (B,), ``supervisor_action`` (B, L, 2) in action units,
        ``formation_error`` and ``min_distance`` (B, L)."""
        error, nearest = learner_facts(self.g, self._learners)
        return {"t": self.times(), "supervisor_action": self.setup.action(self.supervisor_commands()),
                "formation_error": error, "min_distance": nearest}

    def times(self) -> Array:
        """Each episode's time now [s], (B,)."""
        return np.array([int(k) * self.plant.dt for k in self.k])

    # -- internals ----------------------------------------------------------------------------
    def _refresh(self) -> None:
        """The geometry of the current step and the supervisor's decision for it."""
        self.g = Geometry.of(self.x[..., :3], self.vel, self.plant, self.plant.reference_input(self.k),
                             self.plant.offset_at(self.k))
        self._u_sup, self._next = self._decide()

    def _decide(self) -> tuple[Array, ModeState]:
        """The supervisor's clipped commands and next state of every episode at its own step."""
        p, sup, dyn = self.plant, self.setup.supervisor, self.plant.dynamics
        steps = np.unique(self.k)
        if steps.size == 1:
            u, nxt = sup.step(int(steps[0]) * p.dt, self.g, self.state, p)
            return dyn.clip(u, p.v_max, p.omega_max), nxt
        u = np.empty((self.B, p.N, len(dyn.inputs)))
        nxt = self.state
        for k in steps:
            idx = np.flatnonzero(self.k == k)
            sub = p.take(idx)
            u_k, s_k = sup.step(int(k) * p.dt, self.g.take(idx), take_state(self.state, idx), sub)
            u[idx] = dyn.clip(u_k, sub.v_max, sub.omega_max)
            nxt = merge_state(nxt, idx, s_k)
        return u, nxt


def _check_finite(k: IntArray, x: Array, u: Array, plant: Plant, setup: Setup, mode: IntArray) -> None:
    """Raise :class:`SimulationError` for the first robot whose state or command is not finite."""
    if np.isfinite(x).all() and np.isfinite(u).all():
        return
    bad_x = ~np.asarray(np.isfinite(x).all(axis=-1))
    bad = bad_x | ~np.asarray(np.isfinite(u).all(axis=-1))
    b, i = (int(n[0]) for n in np.nonzero(bad))
    err: SimulationError = nonfinite_error(int(k[b]) * plant.dt, b, i, bool(bad_x[b, i]),
                                           x[b, i] if bad_x[b, i] else u[b, i], int(mode[b, i]), plant,
                                           tuple(setup.supervisor.modes))
    raise err
