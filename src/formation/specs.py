"""The declarations of a scenario file: its robots, its robot model, the whole file.

Every key of a scenario file is declared once: the tables ``[robot]``,
``[sim]``, ``[gains]``, ``[ll]`` and ``[switching]`` in :mod:`formation.params`,
the robot model's parameters in its module of :mod:`formation.dynamics`,
``[noise]`` and ``[disturbance]`` in :mod:`formation.uncertainty`, the world's
tables (``[[obstacle]]``, ``[[formation]]``, ``[change]``) in
:mod:`formation.specs_world` (the value types both share in
:mod:`formation.spec_types`), and ``name``, ``supervisor``, ``[dynamics]``,
``[reference]`` and ``[[follower]]`` here (:class:`ReferenceSpec`,
:class:`FollowerSpec`, :class:`ScenarioFile`).
:mod:`formation.scenario` validates files and :class:`~formation.scenario.Scenario`
objects against them; :func:`scenario_json_schema` and
:func:`scenario_parameter_tables` turn them into ``docs/scenario.schema.json``
and the tables of ``docs/scenarios.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, TypeAlias

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationInfo,
    create_model,
)

from formation.dynamics import dynamics_names, get_dynamics_class
from formation.params import ControlParams, Gains, LLParams, RobotParams, SimParams, SwitchParams
from formation.schema import (
    Coordinate,
    Positive,
    Says,
    in_toml,
    invalid,
    json_schema,
    kind,
    param,
    parameter_tables,
    raw_schema,
    string,
    table,
    vector,
)
from formation.spec_types import FORMULA_STARTS as FORMULA_STARTS
from formation.spec_types import MAX_NAME_LENGTH as MAX_NAME_LENGTH
from formation.spec_types import (
    ForwardSpeed,
    Offset,
    Point,
    Pose,
    RobotName,
    Velocity,
)
from formation.specs_world import OBSTACLE_KEYS as OBSTACLE_KEYS
from formation.specs_world import OBSTACLE_KINDS as OBSTACLE_KINDS
from formation.specs_world import ChangeSpec, FormationSpec, ObstacleSpec, obstacle_problem
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams

__all__ = [
    "ChangeSpec",
    "DynamicsTable",
    "FollowerSpec",
    "FormationSpec",
    "ObstacleSpec",
    "ReferenceSpec",
    "ScenarioFile",
    "dynamics_model",
    "obstacle_problem",
    "scenario_json_schema",
    "scenario_parameter_tables",
]

# ---------------------------------------------------------------------------
# Declarations of the robots and of the whole file
# ---------------------------------------------------------------------------

_NAME_RULE = "(not empty, not '.' or '..', no '/' or '\\', no control characters or edge spaces)"


#: Longest scenario name in bytes (UTF-8): ``out/<name>`` and its staging folder beside it must fit the
#: file system's 255-byte names (formation.io.atomic keeps 40 bytes for the staging suffix).
MAX_SCENARIO_NAME_BYTES = 200


def _folder_name(name: str) -> str:
    """A scenario name that ``out/<name>`` can use without leaving ``out/``."""
    if name in ("", ".", "..") or not name.isprintable() or name != name.strip() or "/" in name or "\\" in name:
        raise invalid(f"expected a name usable as a folder name {_NAME_RULE}, got {name!r}")
    if len(name.encode("utf-8", "surrogatepass")) > MAX_SCENARIO_NAME_BYTES:
        raise invalid(
            f"expected a name of at most {MAX_SCENARIO_NAME_BYTES} bytes (it names the output folder out/NAME), "
            f"got {len(name.encode('utf-8', 'surrogatepass'))}"
        )
    return name


def _registered(name: str) -> str:
    from formation.supervisor.base import is_supervisor_name, unknown_supervisor

    if not is_supervisor_name(name):
        raise invalid(str(unknown_supervisor(name)))
    return name


def _supervisor_enum(js: dict[str, Any]) -> None:
    """Registered names (completion) or a wrapped one such as ``proposed+filter`` (a pattern)."""
    import re

    from formation.supervisor.base import MAX_WRAPPERS, supervisor_names, wrapper_suffixes

    names = list(supervisor_names())
    js.pop("type", None)  # a name (a string) or a table: each branch says which
    js["anyOf"] = [{"type": "string", "enum": names}]
    if wrapper_suffixes():
        plain = "|".join(re.escape(n) for n in names)
        wrap = "|".join(re.escape(w) for w in wrapper_suffixes())
        text = " or ".join(f"`<name>+{w}`" for w in wrapper_suffixes())
        js["anyOf"].append({"type": "string", "pattern": f"^({plain})(\\+({wrap})){{1,{MAX_WRAPPERS}}}$",
                            "x-text": text})
    tables = _supervisor_tables_model()
    sub = TypeAdapter(tables).json_schema(mode="validation")
    defs = sub.get("$defs", {})
    props = {k: defs[v["$ref"].rsplit("/", 1)[1]] if "$ref" in v else v for k, v in sub["properties"].items()}
    js["anyOf"].append({
        "type": "object", "x-text": "a table: `name` and the `[supervisor.KEY]` tables below",
        "properties": {"name": {"type": "string", "description": "The supervisor's name, as above."}, **props},
        "additionalProperties": False,
    })


def _supervisor_tables_model() -> type[BaseModel]:
    """A model with one field per ``[supervisor.KEY]`` table (for the schema and the docs' tables)."""
    from formation.supervisor.base import params_types

    fields: dict[str, Any] = {
        key: (cls, Field(default=None, description=f"Parameters of {key} ({cls.__name__})."))
        for key, cls in params_types().items()
    }
    return create_model("SupervisorTables", **fields)


def _no_default(js: dict[str, Any]) -> None:
    js.pop("default", None)


#: Keys of ``[reference]`` a file must give (Python has defaults for them).
_REFERENCE_REQUIRED = ("pose", "velocity")


#: One change of the reference's input: from time ``t`` [s] on, ``(v, omega)``.
Change: TypeAlias = Annotated[tuple[Positive, ForwardSpeed, Coordinate], vector(3, "a change [t, v, omega]")]


def _changes(value: Any, info: ValidationInfo) -> Any:
    if not isinstance(value, list if in_toml(info) else tuple | list):
        raise invalid(f"expected a list of changes [[t, v, omega], ...], got {kind(value)}")
    return value


def _points(value: Any, info: ValidationInfo) -> Any:
    if not isinstance(value, list if in_toml(info) else tuple | list):
        raise invalid(f"expected a list of points [[x, y], ...], got {kind(value)}")
    return value


def _increasing(value: tuple[tuple[float, float, float], ...]) -> tuple[tuple[float, float, float], ...]:
    for k in range(1, len(value)):
        if not value[k][0] > value[k - 1][0]:
            raise invalid(f"expected increasing times, got t = {value[k][0]} after t = {value[k - 1][0]} "
                          f"(change {k} after change {k - 1})")
    return value


def _reference_schema(js: dict[str, Any]) -> None:
    js["required"] = list(_REFERENCE_REQUIRED)
    for k in _REFERENCE_REQUIRED:
        js["properties"][k].pop("default", None)


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference robot: its name, initial pose and input (constant, or changed on a schedule)."""

    __pydantic_config__ = ConfigDict(extra="forbid", json_schema_extra=_reference_schema)

    name: Annotated[
        RobotName,
        param(..., "", "Name of the reference robot: at most 64 characters; no commas, double quotes, control "
              "characters or edge spaces (robot names go unquoted into the CSV files); not starting with "
              "=, +, - or @ (spreadsheet formulas)."),
    ] = "R"
    pose: Annotated[Pose, param(..., "m, m, rad", "Initial pose [x, y, theta].")] = (0.0, 0.0, 0.0)
    velocity: Annotated[
        Velocity, param(..., "m/s, rad/s", "Input [v, omega] from t = 0 (for the whole run without a schedule); "
                        "v > 0 (the paper's assumption iii).")
    ] = (1.0, 0.0)
    schedule: Annotated[
        tuple[Change, ...], BeforeValidator(_changes), AfterValidator(_increasing),
        param(..., "s, m/s, rad/s", "Changes of its input [[t, v, omega], ...], times > 0 and increasing: from "
              "the first step at or after t it drives (v, omega), v > 0 (default: none). A path of straight and "
              "circular pieces, e.g. round a block."),
    ] = ()
    waypoints: Annotated[
        tuple[Point, ...], BeforeValidator(_points),
        param(..., "m", "Points [[x, y], ...] it drives by at speed v (velocity's; omega = 0): it turns "
              "towards the first, then follows the polyline, each corner rounded by an arc of radius turn_radius "
              "(passing R (1 / cos(delta / 2) - 1) from it, delta the turn), and drives on straight through the "
              "last (default: none; not with a schedule)."),
    ] = ()
    turn_radius: Annotated[
        Positive, param(..., "m", "The radius of the reference's turns through its waypoints (at least "
                        "v / omega_max under actuator limits).")
    ] = 10.0


@dataclass(frozen=True)
class FollowerSpec:
    """A follower: name, initial pose and the ``(r, l)`` clearances of its VR."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    name: Annotated[RobotName, param(..., "", "Name of the follower: unique, the same rules as the reference's.")]
    pose: Annotated[Pose, param(..., "m, m, rad", "Initial pose [x, y, theta].")]
    offset: Annotated[
        Offset, param(..., "m", "(r, l): clearances of its virtual robot, l > 0 (docs/control.md).")
    ]


def _array_of_tables(key: str, cls: str) -> Callable[[Any, ValidationInfo], Any]:
    """The shape check of ``[[key]]`` tables: a list in TOML, a tuple (or list) of ``cls`` in Python."""

    def check(value: Any, info: ValidationInfo) -> Any:
        if in_toml(info):
            if not isinstance(value, list):
                raise invalid(f"expected an array of tables [[{key}]], got {kind(value)}")
        elif not isinstance(value, tuple | list):
            raise invalid(f"expected a tuple of {cls}, got {kind(value)}")
        return value

    return check


_followers = _array_of_tables("follower", "FollowerSpec")


_FOLLOWER_SAYS = Says(
    missing="missing required [[follower]] tables (at least one)", short="expected at least one [[follower]] table"
)


_obstacles = _array_of_tables("obstacle", "ObstacleSpec")
_formations = _array_of_tables("formation", "FormationSpec")


def dynamics_model(name: Any) -> str:
    """``name`` if it is a registered robot model (:func:`formation.dynamics.dynamics_names`)."""
    string(name)
    if name not in dynamics_names():
        raise invalid(f"unknown robot model {name!r}; expected one of {', '.join(dynamics_names())}")
    return str(name)


def _dynamics_schema(js: dict[str, Any]) -> None:
    """Every registered model's parameters, each under its own key (they are the models' declarations)."""
    js["properties"]["model"]["enum"] = list(dynamics_names())
    for name in dynamics_names():
        props = raw_schema(get_dynamics_class(name)).get("properties", {})
        for key, node in props.items():
            js["properties"].setdefault(key, node)
    js["additionalProperties"] = False


class DynamicsTable(BaseModel):
    """The robot model of every robot and its parameters.

    Only ``model`` is checked here; the other keys are the chosen model's
    parameters, read by :func:`formation.scenario.parse_scenario` against the
    model's own declaration (``dynamics.accel``, ...).
    """

    model_config = ConfigDict(extra="allow", json_schema_extra=_dynamics_schema)

    model: Annotated[str, AfterValidator(dynamics_model), BeforeValidator(string)] = param(
        "unicycle", "", "Robot model (formation.dynamics): unicycle (the paper's), unicycle-accel (bounded "
        "accelerations), bicycle (bounded steering); the other keys are its parameters."
    )


class ScenarioFile(BaseModel):
    """A scenario file: the declaration behind its checks, its JSON Schema and its reference tables."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, AfterValidator(_folder_name), BeforeValidator(string)] = param(
        "scenario", "", "Scenario name, also the default output folder out/NAME (default: the file name).",
        schema=_no_default,
    )
    supervisor: Annotated[str, AfterValidator(_registered), BeforeValidator(string)] = param(
        "proposed", "", "Supervisor of formation run (the CLI's --supervisor wins).", schema=_supervisor_enum
    )
    robot: Annotated[RobotParams, table(RobotParams)] = Field(
        default_factory=RobotParams, description="Geometry and limits shared by all robots."
    )
    sim: Annotated[SimParams, table(SimParams)] = Field(default_factory=SimParams, description="Simulation settings.")
    gains: Annotated[Gains, table(Gains)] = Field(default_factory=Gains, description="Feedback gains.")
    ll: Annotated[LLParams, table(LLParams)] = Field(
        default_factory=LLParams, description="Singularity handling of l-l control."
    )
    switching: Annotated[SwitchParams, table(SwitchParams)] = Field(
        default_factory=SwitchParams, description="Rules of the switching supervisors that the paper leaves open."
    )
    dynamics: Annotated[DynamicsTable, table(DynamicsTable)] = Field(
        default_factory=DynamicsTable, description="The robot model of every robot and its parameters."
    )
    control: Annotated[ControlParams, table(ControlParams)] = Field(
        default_factory=ControlParams, description="The VR tracking law (linearising by default)."
    )
    noise: Annotated[NoiseParams, table(NoiseParams)] = Field(
        default_factory=NoiseParams, description="Measurement noise on the poses robots see (none by default)."
    )
    disturbance: Annotated[DisturbanceParams, table(DisturbanceParams)] = Field(
        default_factory=DisturbanceParams, description="Disturbances on the followers' inputs (none by default)."
    )
    comm: Annotated[CommParams, table(CommParams)] = Field(
        default_factory=CommParams, description="Delayed and lost broadcasts of the poses (none by default)."
    )
    reference: Annotated[ReferenceSpec, table(ReferenceSpec, _REFERENCE_REQUIRED)] = param(
        ..., "", "The reference robot.", says=Says(missing="missing required table [reference]")
    )
    follower: Annotated[
        tuple[Annotated[FollowerSpec, table(FollowerSpec)], ...], Field(min_length=1), BeforeValidator(_followers)
    ] = param(..., "", "The followers, in priority order (first = highest).", says=_FOLLOWER_SAYS)
    obstacle: Annotated[
        tuple[Annotated[ObstacleSpec, table(ObstacleSpec, ("kind",))], ...], BeforeValidator(_obstacles)
    ] = param((), "", "The obstacles (none by default): circles, walls, polygons.")
    formation: Annotated[
        tuple[Annotated[FormationSpec, table(FormationSpec, ("name", "offsets"))], ...],
        BeforeValidator(_formations),
    ] = param((), "", "Named formations (none by default), taken as [change] says.")
    change: Annotated[ChangeSpec, table(ChangeSpec)] = Field(
        default_factory=ChangeSpec, description="When the formation changes (never by default)."
    )


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of scenario files, from the declarations.

    ``docs/scenario.schema.json`` is a copy (``python -m formation.scenario_docs``
    rewrites it). Non-finite defaults (``inf``: no limit) are left out, JSON
    having no infinity; the supervisor names are those registered now.

    Returns
    -------
    dict
    """
    return json_schema(
        ScenarioFile,
        "formation scenario",
        "A scenario file of formation (docs/scenarios.md): tables [robot], [sim], [gains], [ll], [switching], "
        "[reference], [[follower]], [[obstacle]], [[formation]] and [change]; units metres, seconds, radians.",
    )


def scenario_parameter_tables() -> str:
    """The parameter reference of ``docs/scenarios.md`` (Markdown), from the declarations."""
    return parameter_tables(
        ScenarioFile,
        ("", "robot", "sim", "gains", "ll", "switching", "dynamics", "control", "noise", "disturbance", "comm",
         "reference", "follower", "obstacle", "formation", "change"),
        {"": "Top-level keys", "robot": "`[robot]`", "sim": "`[sim]`", "gains": "`[gains]`", "ll": "`[ll]`",
         "switching": "`[switching]`", "dynamics": "`[dynamics]`", "control": "`[control]`", "noise": "`[noise]`",
         "disturbance": "`[disturbance]`", "comm": "`[comm]`", "reference": "`[reference]`",
         "follower": "`[[follower]]`", "obstacle": "`[[obstacle]]`", "formation": "`[[formation]]`",
         "change": "`[change]`"},
    ) + "\n" + supervisor_parameter_tables()


def supervisor_parameter_tables() -> str:
    """The ``[supervisor.KEY]`` tables of ``docs/scenarios.md`` (Markdown), from the parameter classes."""
    from formation.supervisor.base import params_types

    keys = tuple(params_types())
    return parameter_tables(_supervisor_tables_model(), keys, {k: f"`[supervisor.{k}]`" for k in keys})
