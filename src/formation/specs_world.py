"""The declarations of a scenario's world: ``[[obstacle]]``, ``[[formation]]`` and ``[change]`` tables.

:class:`ObstacleSpec` (a circle, a wall or a polygon), :class:`FormationSpec` (a named set of places) and
:class:`ChangeSpec` (when the formation changes); :mod:`formation.specs` puts them in the whole file's
declaration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, TypeAlias

from pydantic import AfterValidator, BeforeValidator, ConfigDict, Field, ValidationInfo

from formation.obstacles import KEYS, KINDS
from formation.schema import Positive, Says, in_toml, integer, invalid, kind, param, string
from formation.spec_types import Offset, Point, robot_name

__all__ = ["OBSTACLE_KEYS", "OBSTACLE_KINDS", "ChangeSpec", "FormationSpec", "ObstacleSpec", "obstacle_problem"]


def _places(value: Any, info: ValidationInfo) -> Any:
    if not isinstance(value, list if in_toml(info) else tuple | list) or not value:
        raise invalid(f"expected one place [r, l] per follower [[r, l], ...], got {kind(value)}")
    return value


def _timed(value: Any, info: ValidationInfo) -> Any:
    if not isinstance(value, list if in_toml(info) else tuple | list):
        raise invalid(f"expected a list of changes [[t, NAME], ...], got {kind(value)}")
    for k, x in enumerate(value):
        if not (isinstance(x, tuple | list) and len(x) == 2):
            raise invalid(f"expected a change [t, NAME] or [K, NAME] (a time or a waypoint, and a formation's "
                          f"name), got {kind(x)} (change {k})")
        if not isinstance(x[1], str):
            raise invalid(f"expected a formation's name (a string) second, got {kind(x[1])} (change {k})")
    return value


def _later(value: tuple[tuple[float, str], ...]) -> tuple[tuple[float, str], ...]:
    for k in range(1, len(value)):
        if not value[k][0] > value[k - 1][0]:
            raise invalid(f"expected increasing times, got t = {value[k][0]} after t = {value[k - 1][0]} "
                          f"(change {k} after change {k - 1})")
    return value


def _assignment(name: str) -> str:
    from formation.formation_change import ASSIGNMENTS

    if name not in ASSIGNMENTS:
        raise invalid(f"expected one of {', '.join(ASSIGNMENTS)}, got {name!r}")
    return name


#: A waypoint's place in ``[reference] waypoints``, from 0.
WaypointIndex: TypeAlias = Annotated[int, Field(ge=0), BeforeValidator(integer)]

#: A formation's name: a robot name's rules.
FormationName: TypeAlias = Annotated[
    str, Field(min_length=1), AfterValidator(robot_name), BeforeValidator(string),
    Says(short="expected a non-empty name"),
]


@dataclass(frozen=True)
class FormationSpec:
    """A named formation: one place ``(r, l)`` per follower, in the followers' order."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    name: Annotated[FormationName, param(..., "", "Its name in [change], events and outputs: unique, a robot "
                                         "name's rules.")]
    offsets: Annotated[
        tuple[Offset, ...], BeforeValidator(_places),
        param(..., "m", "Its places [[r, l], ...], one per follower (l > 0): which follower takes which is "
              "[change] assign's choice."),
    ]


@dataclass(frozen=True)
class ChangeSpec:
    """When the formation changes: at times, and while the free space beside the reference's path is narrow."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    initial: Annotated[
        FormationName, param(..., "", "The name of the formation the followers' own offsets make.")
    ] = "initial"
    at: Annotated[
        tuple[tuple[Positive, FormationName], ...], BeforeValidator(_timed), AfterValidator(_later),
        param(..., "s, name", "Changes of the base formation [[t, NAME], ...], times > 0 and increasing: from "
              "the first step at or after t (default: none)."),
    ] = ()
    at_waypoint: Annotated[
        tuple[tuple[WaypointIndex, FormationName], ...], BeforeValidator(_timed),
        param(..., "index, name", "Changes of the base formation [[K, NAME], ...] as the reference passes its "
              "waypoint K (from 0: the middle of the arc round it, or the waypoint where the path does not "
              "turn); with at, in time order (default: none)."),
    ] = ()
    narrow: Annotated[
        str, BeforeValidator(string),
        param(..., "", "The formation taken while the base one does not fit beside the reference's path "
              "(a column, say; default \"\": none); docs/formations.md."),
    ] = ""
    ahead: Annotated[
        Positive, param(..., "m", "How far ahead of the reference the free space is looked at.")
    ] = 20.0
    assign: Annotated[
        str, AfterValidator(_assignment), BeforeValidator(string),
        param(..., "", "Who takes which place at a change: distance (least total distance, in the reference's "
              "frame) or order (follower k the place k).", schema=lambda js: js.update(enum=["distance", "order"])),
    ] = "distance"


#: The obstacle kinds and the keys each takes (:data:`formation.obstacles.KINDS`, :data:`~formation.obstacles.KEYS`).
OBSTACLE_KINDS, OBSTACLE_KEYS = KINDS, KEYS


_OBSTACLE_FIELDS = tuple(k for kind in KINDS for k in sum(KEYS[kind], ()))


def _obstacle_kind(name: str) -> str:
    if name not in OBSTACLE_KINDS:
        raise invalid(f"expected one of {', '.join(OBSTACLE_KINDS)}, got {name!r}")
    return name


def _obstacle_name(name: str) -> str:
    return name if name == "" else robot_name(name)


def _vertices(value: Any, info: ValidationInfo) -> Any:
    if value is None:
        return value
    if not isinstance(value, list if in_toml(info) else tuple | list) or len(value) < 3:
        raise invalid(f"expected at least 3 points [[x, y], ...], got {kind(value)}")
    return value


def _at_least_3(js: dict[str, Any]) -> None:
    for node in js.get("anyOf", ()):
        if node.get("type") == "array":
            node["minItems"] = 3


@dataclass(frozen=True)
class ObstacleSpec:
    """An obstacle: a circle (static or moving at a constant velocity), a wall segment or a polygon.

    A circle takes ``center`` and ``radius`` (and ``velocity``), a wall
    ``start`` and ``end``, a polygon ``vertices``; a key of another kind is an
    error (:func:`obstacle_problem`).
    """

    __pydantic_config__ = ConfigDict(extra="forbid")

    kind: Annotated[
        str, AfterValidator(_obstacle_kind), BeforeValidator(string),
        param(..., "", "circle, wall (a segment) or polygon (convex or not, its edges not crossing).",
              schema=lambda js: js.update(enum=list(OBSTACLE_KINDS))),
    ]
    name: Annotated[
        str, AfterValidator(_obstacle_name), BeforeValidator(string),
        param(..., "", "Its name in outputs and events (default O1, O2, ... in file order): unique, a robot "
              "name's rules."),
    ] = ""
    center: Annotated[Point | None, param(..., "m", "A circle's centre [x, y] at t = 0.")] = None
    radius: Annotated[Positive | None, param(..., "m", "A circle's radius.")] = None
    velocity: Annotated[
        Point | None,
        param(..., "m/s", "A circle's constant velocity [vx, vy] (default [0, 0]): a non-cooperative robot, "
              "which keeps its course whatever the robots do."),
    ] = None
    start: Annotated[Point | None, param(..., "m", "A wall's first end [x, y].")] = None
    end: Annotated[Point | None, param(..., "m", "A wall's other end [x, y].")] = None
    vertices: Annotated[
        tuple[Point, ...] | None, BeforeValidator(_vertices),
        param(..., "m", "A polygon's vertices [[x, y], ...] in order (at least 3; it closes by itself).",
              schema=_at_least_3),
    ] = None

    def shape(self) -> dict[str, Any]:
        """The dict :meth:`formation.obstacles.Obstacles.from_shapes` takes (its name set by the scenario)."""
        return {k: getattr(self, k) for k in ("kind", "name", *sum(OBSTACLE_KEYS[self.kind], ()))
                if getattr(self, k) is not None}


def obstacle_problem(spec: ObstacleSpec) -> tuple[str, str] | None:
    """The first key of ``spec`` that its kind lacks or does not take: ``(key, message)``, or ``None``."""
    required, optional = OBSTACLE_KEYS[spec.kind]
    for key in required:
        if getattr(spec, key) is None:
            return key, f"a {spec.kind} needs {' and '.join(required)}: missing required key"
    for key in _OBSTACLE_FIELDS:
        if key not in required + optional and getattr(spec, key) is not None:
            return key, (f"a {spec.kind} takes {', '.join(required + optional)}, not {key} "
                         f"({', '.join(k for k in OBSTACLE_KINDS if key in sum(OBSTACLE_KEYS[k], ()))} only)")
    return None



