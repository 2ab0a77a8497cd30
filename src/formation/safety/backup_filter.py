"""The backup filter: a safety filter certified under actuator and acceleration limits (``"<name>+backup"``).

Every follower keeps a *committed plan*: ``K`` steps of commands within its
limits (:mod:`formation.safety.backup`), ending matched with the reference,
that stays clear of the committed plans of **all** other robots (mutual:
robots above respect the committed backups of robots below, as those respect
theirs) and of the reference's motion, at every instant, by the pair's
barrier. At every step the filter goes down the priority chain; follower
``i`` keeps the first of

0. **nominal**: the inner supervisor's command for one step, then a backup
   from where it ends (first its current backup, then the whole family), if
   that plan clears every other plan;
4. **slide** (:func:`~formation.safety.backup_chain.slide_candidate`): the nominal turn rate with the speed
   nearest the nominal's that the linearised distances of the next step
   allow, within the limits, then a backup;
1. **smooth**: the same with the one-step filter's smooth candidate as the
   first step (:func:`formation.safety.filter.smooth_candidate`, clipped);
2. **fallback**: the same with the one-step filter's exact fallback arc
   (clipped to the limits);
3. **backup**: its committed plan, one step further.

(in this order; the numbers are the codes of :attr:`BackupState.stage`).

An accepted candidate becomes the follower's committed plan, checked against
the plans of robots above as they are after their own choice this step, and
of robots below as they were committed. By induction every pair of
committed plans stays clear for ever, and the robots move along the first
steps of their plans: ``docs/safety.md`` ("Under actuator and acceleration
limits") gives the certificate, its assumptions and the measurements.
The chain itself, one step for every follower, is
:func:`~formation.safety.backup_chain.backup_inputs`; this module keeps the
wrapper, its state and its counters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from formation.dynamics import UNICYCLE_INPUTS
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.safety.backup import DEFAULT_BACKUP, BackupParams
from formation.safety.backup_chain import (
    BACKUP,
    BACKUP_STAGES,
    FALLBACK,
    NOMINAL,
    SLIDE,
    SMOOTH,
    backup_inputs,
)
from formation.safety.backup_scope import check_plant, plant_problem
from formation.safety.certificate import certify_start, start_status, status_words
from formation.safety.filter import WrappedState, wrap
from formation.supervisor.base import MODE_REF, MODE_VR, Mode, Supervisor
from formation.supervisor.geometry import Geometry

__all__ = ["BACKUP", "BACKUP_STAGES", "BackupFilter", "BackupState", "backup_inputs"]


@dataclass(frozen=True, eq=False)
class BackupState(WrappedState):
    """The backup filter's state: the inner supervisor's, the committed plans, the barriers, what it did.

    Arrays are (B, N) unless said; row 0, the reference, is never filtered.

    Attributes
    ----------
    mode, inner :
        The inner supervisor's mode codes and state.
    active : bool array
        Filtered at the last step (``stage != 0``).
    stage : int8 array
        0 nominal, 1 smooth, 2 fallback, 3 backup, 4 slide (:data:`BACKUP_STAGES`).
    interventions : int array
        Steps filtered so far (``slide + smooth + fallback + backup`` steps).
    smooth_steps, fallback_steps, backup_steps, slide_steps : int arrays
        Steps given by each correcting stage.
    episodes : int array
        Runs of consecutive filtered steps.
    unmet_steps : int array
        Steps whose applied input ends closer than the barrier to a robot
        above, or away from its own plan (0 under the certificate; a
        diagnostic).
    parked : int array
        Consecutive steps on the committed backup.
    stalled : int array
        Filtered steps (any stage but nominal) since the last improvement
        (consecutive ones, or any while no progress is made).
    best, since : arrays
        The smallest distance to its place so far (reset by an escape), and
        steps since it last shrank by 0.1 m.
    escape : int array
        Steps left of the escape rule (:class:`BackupParams`): while
        positive the nominal command is VR tracking's.
    escapes : int array
        Times the escape rule started.
    infeasible : bool (B,)
        The certificate could not exclude a contact from the start
        (:func:`formation.safety.certificate.certify_start`): count these apart.
    lowered : bool (B,)
        Some pair started with a barrier below ``s``.
    barrier0 : (B, N, N)
        Each pair's barrier at the start, ``s_ij(0)``: the filter keeps
        ``rho_ij(t) >= s_ij(0)`` at every instant.
    barrier : (B, N, N)
        Each pair's barrier now (never below ``barrier0``; raised back
        towards ``s`` as accepted plans allow).
    plan_p, plan_u, plan_vb, plan_b, plan_vm :
        The committed plans as of the next step: positions (B, N, K + 1, 2)
        from the next step on, commands (B, N, K, 2), speed bounds,
        family index and matched speed (B, N).
    obstacle_barrier : (B, N, K)
        The clearance each robot's plan keeps from each obstacle (``D +
        margin``, lower for a start closer than that; raised back as accepted
        plans allow); (B, N, 0) without obstacles.
    """

    stage: IntArray
    interventions: IntArray
    smooth_steps: IntArray
    fallback_steps: IntArray
    backup_steps: IntArray
    slide_steps: IntArray
    episodes: IntArray
    unmet_steps: IntArray
    parked: IntArray
    stalled: IntArray
    best: Array
    since: IntArray
    escape: IntArray
    escapes: IntArray
    infeasible: BoolArray
    lowered: BoolArray
    barrier0: Array
    barrier: Array
    plan_p: Array
    plan_u: Array
    plan_vb: Array
    plan_b: IntArray
    plan_vm: Array
    obstacle_barrier: Array


class BackupFilter:
    """The backup filter around a supervisor (module docstring, ``docs/safety.md``).

    Parameters
    ----------
    inner : Supervisor or str
        The supervisor whose commands are filtered.
    params : BackupParams
        Defaults: :data:`formation.safety.DEFAULT_BACKUP`.

    Attributes
    ----------
    name : str
        ``"<inner name>+backup"``.
    modes : tuple of Mode
        The inner supervisor's.

    Examples
    --------
    >>> import formation as fm
    >>> sup = fm.get_supervisor("proposed+backup")
    >>> sup = BackupFilter("vr-only", BackupParams(margin=2.0))
    """

    name: ClassVar[str] = "backup"
    modes: ClassVar[tuple[Mode, ...]] = (MODE_REF, MODE_VR)
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS
    params_type: ClassVar[type] = BackupParams

    inner: Supervisor
    params: BackupParams

    def __init__(self, inner: Supervisor | str, params: BackupParams = DEFAULT_BACKUP) -> None:
        wrap(self, inner, params, BackupParams, "backup filter", "backup")

    def __repr__(self) -> str:
        return f"BackupFilter({self.inner!r}, {self.params!r})"

    @staticmethod
    def refuses(plant: Plant, params: BackupParams | None = None) -> tuple[str, str] | None:
        """``(key, message)`` of a plant it cannot run, else None (:func:`.backup_scope.plant_problem`).

        The hook of :func:`formation.supervisor.base.supervisor_problem` (scenarios refused when validated).
        """
        return plant_problem(plant, DEFAULT_BACKUP if params is None else params)

    def start_certificate(self, plant: Plant, state: Any = None) -> np.ndarray:
        """The certificate at ``t = 0`` of each start (B,), with this filter's parameters.

        The hook of :func:`formation.supervisor.base.start_certificate`: read from
        its initial ``state`` when given (:meth:`init` certified the starts),
        else :func:`~formation.safety.certificate.start_status`.
        """
        if isinstance(state, BackupState):
            return status_words(state.infeasible, state.lowered)
        return start_status(plant, self.params)

    def init(self, plant: Plant) -> BackupState:
        """The inner supervisor's initial state and the certificate at the start (:func:`certify_start`)."""
        check_plant(plant)
        cert = certify_start(plant, self.params)
        inner = self.inner.init(plant)
        shape = (plant.B, plant.N)

        def zeros() -> IntArray:
            return np.zeros(shape, dtype=np.int64)

        return BackupState(
            mode=inner.mode, inner=inner, active=np.zeros(shape, dtype=bool), stage=np.zeros(shape, dtype=np.int8),
            interventions=zeros(), smooth_steps=zeros(), fallback_steps=zeros(), backup_steps=zeros(),
            slide_steps=zeros(), episodes=zeros(), unmet_steps=zeros(), parked=zeros(), stalled=zeros(),
            best=np.full(shape, np.inf), since=zeros(), escape=zeros(),
            escapes=zeros(), infeasible=cert.infeasible,
            lowered=cert.lowered, barrier0=cert.barrier, barrier=cert.barrier.copy(), plan_p=cert.plan_p,
            plan_u=cert.plan_u, plan_vb=cert.plan_vb, plan_b=cert.plan_b, plan_vm=cert.plan_vm,
            obstacle_barrier=cert.obstacle_barrier,
        )

    def step(self, t: float, g: Geometry, state: BackupState, plant: Plant) -> tuple[Array, BackupState]:
        """The inner supervisor's commands, filtered; the new state."""
        u_nom, inner = self.inner.step(t, g, state.inner, plant)
        p = self.params
        err = np.hypot(*np.moveaxis(g.p - g.vrr, -1, 0))
        better = err < state.best - 0.1
        best = np.where(better, err, state.best)
        since = np.where(better, 0, state.since + 1)
        stuck = (since >= p.escape_after / plant.dt - 1e-9) & (state.stalled > 0) & (err > 0.5)
        start = ((state.stalled >= p.escape_after / plant.dt - 1e-9) | stuck) & (state.escape == 0)
        n_for = 2**62 if math.isinf(p.escape_for) else math.ceil(p.escape_for / plant.dt - 1e-9)
        escape = np.where(start, n_for, state.escape)
        escaping = escape > 0
        escaping[:, 0] = False
        if escaping.any():
            u_nom = np.where(escaping[..., None], g.u_vr, u_nom)
        u, stage, unmet, plans = backup_inputs(g, u_nom, plant, state, p, k=round(t / plant.dt))
        active = stage != NOMINAL
        stalled = np.where(active, state.stalled + 1, np.where(better | start, 0, state.stalled))
        return u, BackupState(
            mode=inner.mode, inner=inner, active=active, stage=stage,
            interventions=state.interventions + active,
            smooth_steps=state.smooth_steps + (stage == SMOOTH),
            fallback_steps=state.fallback_steps + (stage == FALLBACK),
            backup_steps=state.backup_steps + (stage == BACKUP),
            slide_steps=state.slide_steps + (stage == SLIDE),
            episodes=state.episodes + (active & ~state.active),
            unmet_steps=state.unmet_steps + unmet,
            parked=np.where(stage == BACKUP, state.parked + 1, 0),
            stalled=np.where(escaping, 0, stalled), escape=np.maximum(escape - 1, 0),
            best=np.where(start, err, best), since=np.where(start | escaping, 0, since),
            escapes=state.escapes + (start & escaping),
            infeasible=state.infeasible, lowered=state.lowered, barrier0=state.barrier0,
            **plans,
        )
