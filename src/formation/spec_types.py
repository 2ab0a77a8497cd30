"""The value types the declarations of a scenario file share: names, poses, inputs, offsets, points.

:mod:`formation.specs` (robots and the whole file) and :mod:`formation.specs_world`
(obstacles and formations) declare their keys with them.
"""

from __future__ import annotations

from typing import Annotated, TypeAlias

from pydantic import AfterValidator, BeforeValidator, Field

from formation.schema import Coordinate, MinLength, Positive, Says, invalid, string, vector

__all__ = ["FORMULA_STARTS", "MAX_NAME_LENGTH", "Clearance", "ForwardSpeed", "Offset", "Point", "Pose", "RobotName",
           "Velocity", "robot_name"]

#: Longest robot name [characters]: every saved sample repeats it in trajectory.csv.
MAX_NAME_LENGTH = 64
#: First characters a spreadsheet reads as a formula (CSV injection): refused at the start of a robot name.
FORMULA_STARTS = ("=", "+", "-", "@")


def robot_name(name: str) -> str:
    """Robot names go unquoted into CSV rows: no commas, quotes or control characters; short; no formula."""
    if len(name) > MAX_NAME_LENGTH:
        raise invalid(
            f"expected a name of at most {MAX_NAME_LENGTH} characters (formation.specs.MAX_NAME_LENGTH; every saved "
            f"sample repeats it in trajectory.csv), got {len(name):,} characters"
        )
    if not (name.isprintable() and name == name.strip() and "," not in name and '"' not in name):
        raise invalid(f"expected a name without commas, double quotes, control characters or edge spaces, got {name!r}")
    if name.startswith(FORMULA_STARTS):
        raise invalid(
            f"expected a name that does not start with =, +, - or @ (a spreadsheet would run it as a formula), "
            f"got {name!r}"
        )
    return name


#: A robot name: a non-empty string without commas, double quotes, control characters or edge spaces.
RobotName: TypeAlias = Annotated[
    str, Field(min_length=1), AfterValidator(robot_name), BeforeValidator(string),
    Says(short="expected a non-empty name"),
]
#: ``(x, y, theta)`` [m, m, rad].
Pose: TypeAlias = Annotated[tuple[Coordinate, Coordinate, Coordinate], vector(3, "a pose [x, y, theta]")]
#: The reference's forward speed ``v`` (> 0, the paper's assumption iii).
ForwardSpeed: TypeAlias = Annotated[
    Positive, Says(below="expected v > 0 (paper assumption iii), got {value}", at_vector=True)
]
#: ``(v, omega)`` [m/s, rad/s].
Velocity: TypeAlias = Annotated[tuple[ForwardSpeed, Coordinate], vector(2, "an input [v, omega]")]
#: The ``l`` of an offset: VR tracking divides by it.
Clearance: TypeAlias = Annotated[
    MinLength,
    Says(
        below="expected l > 0 in (r, l) (VR tracking is unstable for l <= 0: a follower cannot trail abreast or "
              "ahead; see docs/control.md), got l = {value}",
        small="expected l >= {bound} m in (r, l) (VR tracking inputs scale as 1/l), got l = {value}",
        at_vector=True,
    ),
]
#: ``(r, l)`` [m]: the clearances of a follower's virtual robot.
Offset: TypeAlias = Annotated[tuple[Coordinate, Clearance], vector(2, "clearances [r, l]")]

#: ``(x, y)`` [m].
Point: TypeAlias = Annotated[tuple[Coordinate, Coordinate], vector(2, "a point [x, y]")]


