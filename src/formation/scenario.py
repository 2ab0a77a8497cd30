"""Scenario files (TOML) -> frozen, validated :class:`Scenario` objects.

The file format is in ``docs/scenarios.md``. Every value is declared once
(:mod:`formation.params`, :mod:`formation.dynamics`, :mod:`formation.specs`:
:class:`ReferenceSpec`, :class:`FollowerSpec` and the declaration of the
whole file, :class:`~formation.specs.ScenarioFile`). A file is validated
against those declarations as it is read, a :class:`Scenario` built in Python
against the same ones when it is built; :meth:`Scenario.validate` adds the
rules that tie values together. Every problem is reported as a
:class:`ScenarioError` whose message is one line naming the file, the key
path (``follower[1].offset``) and what was expected. Unknown keys are errors,
with a "did you mean" suggestion. :func:`scenario_json_schema` is the JSON
Schema of the files (``docs/scenario.schema.json``). Finding, reading and
parsing a file is :mod:`formation.scenario_files`'s part.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from formation import scenarios as builtin
from formation.dynamics import Dynamics, Unicycle, dynamics_names
from formation.errors import count_text
from formation.obstacles import Obstacles
from formation.params import ControlParams, Gains, LLParams, RobotParams, SimParams, SwitchParams
from formation.plant import Plant
from formation.reference_path import WaypointError, waypoint_inputs
from formation.scenario_files import name_of_file, read_dynamics, read_supervisor, scenario_text
from formation.scenario_files import parse_toml as parse_toml
from formation.scenario_formations import formations_of, validate_formations
from formation.scenario_obstacles import validate_obstacles
from formation.schema import (
    MAX_MAGNITUDE,
    MIN_LENGTH,
    Params,
    ScenarioError,
    kind,
)
from formation.schema import one_line as one_line
from formation.schema import validate as _validate
from formation.specs import ChangeSpec as ChangeSpec
from formation.specs import FollowerSpec as FollowerSpec
from formation.specs import FormationSpec as FormationSpec
from formation.specs import ObstacleSpec as ObstacleSpec
from formation.specs import ReferenceSpec as ReferenceSpec
from formation.specs import ScenarioFile
from formation.specs import scenario_json_schema as scenario_json_schema
from formation.specs import scenario_parameter_tables as scenario_parameter_tables
from formation.supervisor.base import Supervisor, build_supervisor, params_types, supervisor_problem
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams, Uncertainty, comm_lag

__all__ = [
    "MAX_MAGNITUDE",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MIN_LENGTH",
    "ChangeSpec",
    "FollowerSpec",
    "FormationSpec",
    "ObstacleSpec",
    "ReferenceSpec",
    "Scenario",
    "ScenarioError",
    "builtin_scenarios",
    "load_scenario",
    "parse_scenario",
    "scenario_json_schema",
    "scenario_parameter_tables",
]

#: Largest number of saved robot samples ((steps / save_every + 1) x robots) a
#: run may hold. A saved sample takes about ``BYTES_PER_SAMPLE`` bytes of memory
#: while the run is simulated and about ``CSV_BYTES_PER_SAMPLE`` bytes of
#: ``trajectory.csv`` plus the robot's name. A run past it is refused; shrink it with ``sim.save_every``,
#: ``sim.dt`` or ``sim.duration``, or change this number from Python.
MAX_SAMPLES = 20_000_000
#: Largest number of integration steps (``duration / dt``) of a run, saved or not
#: (about a day of computing at 1 ms a step).
MAX_STEPS = 100_000_000
#: Rough memory per saved sample while simulating [bytes] (measured: 45; the
#: trajectory is preallocated, positions, inputs and a one-byte mode).
BYTES_PER_SAMPLE = 60
#: Rough size of one row of ``trajectory.csv`` [bytes] without the robot name, counted apart (measured: 44 with
#: two-character names).
CSV_BYTES_PER_SAMPLE = 42
#: Largest scenario file read [bytes].
MAX_FILE_BYTES = 10_000_000


# ---------------------------------------------------------------------------
# The scenario
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Followers are in priority order (first = highest).

    Build one from a file with :func:`load_scenario`, from a dict with
    :func:`parse_scenario`, or directly; :meth:`validate` runs on construction.
    """

    reference: ReferenceSpec
    followers: tuple[FollowerSpec, ...]
    name: str = "scenario"
    supervisor: str = "proposed"
    robot: RobotParams = field(default_factory=RobotParams)
    sim: SimParams = field(default_factory=SimParams)
    gains: Gains = field(default_factory=Gains)
    ll: LLParams = field(default_factory=LLParams)
    switching: SwitchParams = field(default_factory=SwitchParams)
    source: str = "<scenario>"
    dynamics: Dynamics = field(default_factory=Unicycle)
    supervisor_params: tuple[tuple[str, Any], ...] = ()
    obstacles: tuple[ObstacleSpec, ...] = ()
    formations: tuple[FormationSpec, ...] = ()
    change: ChangeSpec = field(default_factory=ChangeSpec)
    noise: NoiseParams = field(default_factory=NoiseParams)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)
    comm: CommParams = field(default_factory=CommParams)
    control: ControlParams = field(default_factory=ControlParams)

    def make_supervisor(self, name: str | None = None) -> Supervisor:
        """The supervisor ``name`` (default: the scenario's) with this scenario's parameter tables.

        ``[supervisor.cbf]`` and the like (:attr:`supervisor_params`) apply to
        the parts of the name they name (``cbf+filter``: ``cbf`` and
        ``filter``); the other parts keep their defaults.
        """
        return build_supervisor(name or self.supervisor, dict(self.supervisor_params))

    def __post_init__(self) -> None:
        self.validate()
        # A table equal to its class's defaults says nothing: dropped, so a scenario read back from the
        # scenario.toml that spells the defaults out equals the one that wrote it.
        types = params_types()
        kept = tuple((k, p) for k, p in self.supervisor_params if p != types[k]())
        if kept != self.supervisor_params:
            object.__setattr__(self, "supervisor_params", kept)

    # -- derived ---------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """Robot names, reference first."""
        return (self.reference.name, *(f.name for f in self.followers))

    @property
    def obstacle_names(self) -> tuple[str, ...]:
        """The obstacles' names: as given, else ``O1``, ``O2``, ... by their place in the file."""
        return tuple(o.name or f"O{k + 1}" for k, o in enumerate(self.obstacles))

    @property
    def formation_names(self) -> tuple[str, ...]:
        """The formations' names: ``[change] initial`` (the followers' own offsets), then the declared ones."""
        return (self.change.initial, *(f.name for f in self.formations))

    def obstacle_set(self) -> Obstacles | None:
        """The obstacles as arrays (:class:`formation.obstacles.Obstacles`), ``None`` without any."""
        if not self.obstacles:
            return None
        return Obstacles.from_shapes([{**o.shape(), "name": n} for o, n in zip(self.obstacles, self.obstacle_names,
                                                                               strict=True)])

    def with_options(
        self,
        *,
        dt: float | None = None,
        duration: float | None = None,
        supervisor: str | None = None,
        backend: str | None = None,
    ) -> Scenario:
        """A copy with simulation options overridden (validated again)."""
        changes: dict[str, float | str] = {
            k: float(v) for k, v in (("dt", dt), ("duration", duration)) if v is not None
        }
        if backend is not None:
            changes["backend"] = backend
        try:
            sim = self.sim.replace(**changes) if changes else self.sim
        except ScenarioError as err:
            raise ScenarioError(self.source, err.key, err.message) from None
        return replace(self, sim=sim, supervisor=supervisor or self.supervisor)

    def reference_inputs(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The reference's input from the start (2,) and its schedule ``[t, v, omega]`` (M, 3) or ``None``: as
        given, or made from its waypoints (:func:`formation.reference_path.waypoint_inputs`) at this ``dt``."""
        ref = self.reference
        if ref.waypoints:
            u0, rows = waypoint_inputs(ref.pose, ref.velocity[0], ref.waypoints, ref.turn_radius, self.sim.dt)
            return u0, rows if len(rows) else None  # a straight path: no schedule
        schedule = np.array(ref.schedule, dtype=float).reshape(-1, 3) if ref.schedule else None
        return np.array(ref.velocity, dtype=float), schedule

    def to_plant(self) -> Plant:
        """This scenario as a batch of one (:class:`formation.plant.Plant`)."""
        rp = self.robot
        u0, schedule = self.reference_inputs()
        q0 = np.array([self.reference.pose, *(f.pose for f in self.followers)], dtype=float)
        offset = np.array([(0.0, 0.0), *(f.offset for f in self.followers)], dtype=float)

        def one(x: float) -> np.ndarray:
            return np.array([x], dtype=float)

        return Plant(
            names=self.names,
            q0=q0[None],
            offset=offset[None],
            u_ref=u0[None],
            D=one(rp.D),
            d=one(rp.d),
            delta=one(rp.delta),
            v_max=one(rp.v_max),
            omega_max=one(rp.omega_max),
            comm_range=one(rp.comm_range),
            k_vr=np.array([self.gains.vr], dtype=float),
            k_ll=np.array([self.gains.ll], dtype=float),
            dt=self.sim.dt,
            steps=self.sim.steps,
            save_every=self.sim.save_every,
            ll=self.ll,
            switch=self.switching,
            dynamics=self.dynamics,
            obstacles=self.obstacle_set(),
            schedule=schedule,
            formations=formations_of(self),
            uncertainty=Uncertainty.of(self.noise, self.disturbance, self.comm),
            seeds=np.array([self.noise.seed], dtype=np.int64),
            control=self.control if self.control.vr == "sliding" else None,
        )

    def warnings(self) -> list[str]:
        """Things that are allowed but worth telling: robots starting inside a safety circle, an infeasible start.

        A start is infeasible when the certificate at ``t = 0``
        (:func:`formation.safety.certify_start`) finds a pair that no backup
        within the actuator limits keeps out of contact; not computed (said
        so) for plans longer than :data:`formation.safety.backup.MAX_PLAN_STEPS`.
        """
        out = self._infeasible_pairs()
        poses = [self.reference.pose, *(f.pose for f in self.followers)]
        names = self.names
        thr = self.robot.safety
        for i in range(len(poses)):
            for j in range(i + 1, len(poses)):
                rho = math.dist(poses[i][:2], poses[j][:2])
                if rho <= thr:
                    out.append(
                        f"{names[i]} and {names[j]} start {rho:.3g} m apart, inside the "
                        f"safety distance 2(D+d) = {thr:.3g} m"
                    )
        c, dt, T = self.comm, self.sim.dt, self.sim.duration
        if 0.0 < c.delay and comm_lag(c.delay, dt) == 0:
            out.append(f"[comm] delay = {c.delay:g} s is under half a step (dt = {dt:g} s): no delay")
        if c.hold != CommParams().hold and not c.ranged:
            out.append(f"[comm] hold without ranged does nothing (hold = {c.hold:g} s)")
        if c.predict and comm_lag(c.delay, dt) == 0:
            out.append("[comm] predict with no delay (under half a step) rolls nothing forward")
        if c.delay >= T:
            out.append(f"[comm] delay = {c.delay:g} s is not shorter than the run ({T:g} s): only the starting "
                       "poses are ever heard")
        return out + self._region_warnings() + self._backend_warnings()

    def _backend_warnings(self) -> list[str]:
        if self.sim.backend != "numba":
            return []
        from formation.engine.batch import unsupported

        why = unsupported(self.to_plant(), self.make_supervisor())
        return [] if why is None else [f'[sim] backend = "numba" does not run {why}: formation run refuses it '
                                       '(backend = "auto" runs it on numpy)']

    def _region_warnings(self) -> list[str]:
        from formation.safety.keep_range import DEFAULT_RANGE, range_warnings
        from formation.safety.params import FilterParams
        from formation.safety.robust import region_warnings
        from formation.supervisor.base import name_parts

        parts, params = name_parts(self.supervisor), dict(self.supervisor_params)
        out = range_warnings(parts, params.get("range", DEFAULT_RANGE), self.to_plant())
        if parts[0] == "groups":
            from formation.supervisor.groups import DEFAULT_GROUPS, group_warnings

            out += group_warnings(params.get("groups", DEFAULT_GROUPS), self.to_plant())
        if "filter" not in parts[1:]:
            return out
        return out + region_warnings(params.get("filter", FilterParams()), self.to_plant())

    def _infeasible_pairs(self) -> list[str]:
        from formation.safety.backup_scope import plant_problem
        from formation.safety.certificate import certify_start

        plant = self.to_plant()
        problem = plant_problem(plant)
        if problem is not None:  # not covered: start_certificate none, said only of plans too long
            long = problem[0] == "supervisor.backup.horizon"
            return [f"no start certificate (start_certificate = none): {problem[1].split('; ')[0]}"] if long else []
        cert = certify_start(plant)
        names, low = self.names, 2.0 * self.robot.D
        return [
            f"the start is infeasible: no backup within the limits keeps {names[i]} out of contact with {names[j]} "
            f"(certificate at t = 0: barrier {cert.barrier[0, i, j]:.3g} m < 2D = {low:.3g} m; docs/safety.md); "
            "runs from it are counted apart (infeasible_start)"
            for i in range(1, len(names)) for j in range(i) if cert.barrier[0, i, j] < low
        ]

    # -- validation ------------------------------------------------------
    def validate(self) -> None:
        """Raise :class:`ScenarioError` on the first problem found.

        Every value is checked against its declaration (the same as when a
        file is read), then the rules that tie values together: ``dt <=
        duration``, gain x dt < 2, unique robot names, no overlap at the
        start, the run size (``MAX_STEPS``, ``MAX_SAMPLES``), and what the
        supervisor cannot run at all (:func:`formation.supervisor.base.supervisor_problem`).
        """
        src = self.source
        _validate(ScenarioFile, self._document(), src)
        types = params_types()
        for i, (key, value) in enumerate(self.supervisor_params):
            where = f"supervisor.{key}" if isinstance(key, str) else f"supervisor_params[{i}]"
            if key not in types:
                raise ScenarioError(src, where, f"no supervisor or wrapper named {key!r} takes parameters; "
                                    f"expected one of {', '.join(types)}")
            if not isinstance(value, types[key]):
                raise ScenarioError(src, where, f"expected a {types[key].__name__}, got {kind(value)}")
        dyn = self.dynamics
        if not (isinstance(dyn, Params) and getattr(type(dyn), "name", None) in dynamics_names()):
            raise ScenarioError(
                src, "dynamics", f"expected a robot model of formation.dynamics ({', '.join(dynamics_names())}), "
                f"got {kind(dyn)}"
            )
        rp, sp = self.robot, self.sim

        def need(ok: bool, key: str, msg: str) -> None:
            if not ok:
                raise ScenarioError(src, key, msg)

        need(sp.dt <= sp.duration, "sim.dt", f"expected dt <= duration ({sp.duration:g}), got {sp.dt:g}")
        for k in ("vr", "ll"):
            g = getattr(self.gains, k)
            need(
                max(g) * sp.dt < 2,
                f"gains.{k}",
                f"expected gain x dt < 2 (with a larger step each correction overshoots and the loop diverges), "
                f"got {max(g):g} x {sp.dt:g} = {max(g) * sp.dt:g}; lower gains.{k} or sim.dt",
            )
        need(not self.comm.ranged or math.isfinite(rp.comm_range), "comm.ranged",
             "expected a finite [robot] comm_range to hear within (ranged = true with no range hears everyone)")
        law = self.control
        if law.vr == "sliding":
            g = max(self.gains.vr) + law.eta / law.layer  # the gain inside the boundary layer
            need(g * sp.dt < 2, "control", f"expected (k + eta / layer) x dt < 2 (inside the layer the sliding law's "
                 f"gain is k + eta / layer), got {g:g} x {sp.dt:g} = {g * sp.dt:g}; raise control.layer, lower "
                 "control.eta or sim.dt")
        seen: dict[str, str] = {self.reference.name: "reference.name"}
        for i, f in enumerate(self.followers):
            key = f"follower[{i}].name"
            if f.name in seen:
                need(False, key, f"name {f.name!r} is already used by {seen[f.name]}")
            seen[f.name] = key
        poses = [self.reference.pose, *(f.pose for f in self.followers)]
        names = self.names
        keys = ["reference.pose", *(f"follower[{i}].pose" for i in range(len(self.followers)))]
        for i in range(len(poses)):
            for j in range(i + 1, len(poses)):
                rho = math.dist(poses[i][:2], poses[j][:2])
                need(
                    rho >= 2 * rp.D,
                    keys[j],
                    f"{names[j]} overlaps {names[i]} at the start ({rho:.3g} m apart, "
                    f"bodies need 2D = {2 * rp.D:g} m)",
                )
        ratio = sp.duration / sp.dt  # inf when it overflows
        need(
            math.isfinite(ratio) and round(ratio) <= MAX_STEPS,
            "sim",
            f"run too large: {count_text(ratio)} steps (sim.duration / sim.dt) exceeds the limit of {MAX_STEPS:,} "
            f"(formation.scenario.MAX_STEPS); raise sim.dt or lower sim.duration",
        )
        steps = sp.steps
        per_robot = steps // sp.save_every + 1
        samples = per_robot * len(poses)
        csv_bytes = samples * CSV_BYTES_PER_SAMPLE + per_robot * sum(len(n.encode("utf-8")) for n in names)
        need(
            samples <= MAX_SAMPLES,
            "sim",
            f"run too large: {samples:,} saved samples ((steps / save_every + 1) x robots = "
            f"({steps:,} / {sp.save_every} + 1) x {len(poses)}; about {_size(samples * BYTES_PER_SAMPLE)} "
            f"of memory and {_size(csv_bytes)} of trajectory.csv) exceeds the limit of "
            f"{MAX_SAMPLES:,} (formation.scenario.MAX_SAMPLES); raise sim.save_every or sim.dt, "
            f"or lower sim.duration",
        )
        self._validate_waypoints()
        validate_obstacles(self, keys)
        validate_formations(self)
        problem = supervisor_problem(self.supervisor, dict(self.supervisor_params), self.to_plant())
        if problem is not None:
            need(False, problem[0], f"supervisor {self.supervisor!r}: {problem[1]}")

    def _validate_waypoints(self) -> None:
        """Waypoints: not with a schedule, omega = 0, a path the turn radius can drive (within omega_max)."""
        ref, src = self.reference, self.source
        if not ref.waypoints:
            return
        if ref.schedule:
            raise ScenarioError(src, "reference.waypoints", "expected waypoints or a schedule, not both (the "
                                "waypoints make the schedule)")
        if ref.velocity[1] != 0.0:
            raise ScenarioError(src, "reference.velocity", f"with waypoints the turns come from turn_radius: "
                                f"expected omega = 0, got {ref.velocity[1]:g}")
        rate = ref.velocity[0] / ref.turn_radius
        if rate > self.robot.omega_max:
            raise ScenarioError(src, "reference.turn_radius", f"turning at v / turn_radius = {rate:.4g} rad/s "
                                f"exceeds omega_max = {self.robot.omega_max:g}; expected turn_radius >= "
                                f"{ref.velocity[0] / self.robot.omega_max:.4g} m")
        try:
            waypoint_inputs(ref.pose, ref.velocity[0], ref.waypoints, ref.turn_radius, self.sim.dt)
        except WaypointError as err:
            raise ScenarioError(src, f"reference.waypoints[{err.index}]", str(err)) from None

    def _document(self) -> dict[str, Any]:
        """This scenario as the tables of a file (Python objects), to check against the declarations."""
        return {
            "name": self.name, "supervisor": self.supervisor, "robot": self.robot, "sim": self.sim,
            "gains": self.gains, "ll": self.ll, "switching": self.switching, "reference": self.reference,
            "follower": self.followers, "obstacle": self.obstacles, "formation": self.formations,
            "change": self.change, "noise": self.noise, "disturbance": self.disturbance, "comm": self.comm,
            "control": self.control,
        }


def _size(n: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


# ---------------------------------------------------------------------------
# Reading files (scenario_files.py finds, reads and parses them)
# ---------------------------------------------------------------------------


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document (a dict); ``source`` (a str, else TypeError) names it."""
    if not isinstance(source, str):
        raise TypeError(f"parse_scenario: source must be a str (the name used in messages), "
                        f"got {type(source).__name__}")
    if not isinstance(data, Mapping):
        raise ScenarioError(source, "", f"expected a table, got {kind(data)}")
    data, sup_params = read_supervisor(data, source)
    doc = _validate(ScenarioFile, data, source, toml=True)
    dynamics = read_dynamics(data.get("dynamics"), source)
    name = doc.name if "name" in data else name_of_file(source)
    return Scenario(
        reference=doc.reference,
        followers=doc.follower,
        name=name,
        supervisor=doc.supervisor,
        robot=doc.robot,
        sim=doc.sim,
        gains=doc.gains,
        ll=doc.ll,
        switching=doc.switching,
        source=source,
        dynamics=dynamics,
        supervisor_params=sup_params,
        obstacles=doc.obstacle,
        formations=doc.formation,
        change=doc.change,
        noise=doc.noise,
        disturbance=doc.disturbance,
        comm=doc.comm,
        control=doc.control,
    )


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names (``formation run NAME``) and their one-line descriptions."""
    return builtin.descriptions()


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario from a TOML file path or a built-in name (``paper``, ``figure6``: :func:`builtin_scenarios`).

    Raises
    ------
    ScenarioError
        With a one-line message for every problem: missing or unreadable
        file, TOML syntax (with line and column), schema and values.
    """
    text, source = scenario_text(spec, MAX_FILE_BYTES)
    return parse_scenario(parse_toml(text, source), source)
