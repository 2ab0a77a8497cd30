"""The parameter types and declarations: bounds, value checks, :func:`param`, :class:`Says`.

A parameter is declared as a pydantic field whose type alias carries the
bounds (:data:`Coordinate`, :data:`Positive`, :data:`MinLength`, ...) and whose
:func:`param` gives its default, unit and text, with an optional
:class:`Says` saying how its failures read. The value checks here
(:func:`number`, :func:`integer`, :func:`string`, :func:`vector`,
:func:`pair_or_scalar`, :func:`table`) raise their messages in final wording;
:mod:`formation.schema.validation` words the problems pydantic finds itself.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from numbers import Integral, Real
from typing import Annotated, Any, Literal, TypeAlias

from pydantic import AfterValidator, BaseModel, BeforeValidator, Field, ValidationError, ValidationInfo

from formation.schema.errors import invalid, kind

__all__ = [
    "MAX_MAGNITUDE",
    "MIN_LENGTH",
    "TOML",
    "BoundedOrInf",
    "Coordinate",
    "Count",
    "Finite",
    "Flag",
    "Floats",
    "Integer",
    "MinLength",
    "NonNegative",
    "NonNegativeOrAuto",
    "NonNegativeOrInf",
    "Number",
    "Positive",
    "PositiveOrInf",
    "PositiveTime",
    "Says",
    "Text",
    "in_toml",
    "integer",
    "number",
    "pair_or_scalar",
    "param",
    "string",
    "table",
    "vector",
]

#: Largest magnitude of any finite number in a scenario except ``sim.duration``
#: and ``sim.dt`` (those are bounded through ``formation.scenario.MAX_STEPS``).
#: Positions of 1e9 m still resolve 1e-7 m in double precision; beyond, squares
#: of distances and gains times errors head for overflow. A bound of the
#: declarations (and of the JSON Schema), fixed when they are built.
MAX_MAGNITUDE = 1e9
#: Smallest body radius ``D``, VR clearance ``l`` [m] and l-l ``damping``:
#: inputs scale as ``1 / D``, ``1 / l`` and ``1 / damping``.
MIN_LENGTH = 1e-6

#: Validation context of values read from a TOML file: tables are dicts,
#: vectors are lists, and a scalar stands for a pair of gains.
TOML: dict[str, Any] = {"toml": True}


def _too_big(x: float) -> str:
    return (
        f"expected a number between {-MAX_MAGNITUDE:g} and {MAX_MAGNITUDE:g} "
        f"(formation.scenario.MAX_MAGNITUDE), got {x:g}"
    )


# ---------------------------------------------------------------------------
# Value checks shared by every declaration (they raise the final wording)
# ---------------------------------------------------------------------------


def in_toml(info: ValidationInfo) -> bool:
    """Whether a validator runs for a TOML file (``context=TOML``) rather than for Python values."""
    return bool(info.context and info.context.get("toml"))


def number(value: Any) -> float:
    """``value`` as a float: a real number (never a boolean), not NaN, not an integer beyond a float."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise invalid(f"expected a number, got {kind(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise invalid("expected a number, got an integer too large for a float") from None
    if math.isnan(x):
        raise invalid("expected a finite number, got nan")
    return x


def integer(value: Any) -> int:
    """``value`` as an int: an integer (never a boolean, never a float such as ``2.0``)."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise invalid(f"expected an integer, got {kind(value)}")
    return int(value)


def flag(value: Any) -> bool:
    """``value`` itself if it is a boolean (``true`` / ``false`` in TOML; never ``1`` or ``"yes"``)."""
    if not isinstance(value, bool):
        raise invalid(f"expected true or false, got {kind(value)}")
    return value


def floats(value: Any, info: ValidationInfo) -> tuple[float, ...]:
    """A non-empty list (TOML) or tuple/list (Python) of finite numbers, as a tuple of floats."""
    if not isinstance(value, list | tuple) or (in_toml(info) and not isinstance(value, list)):
        raise invalid(f"expected a non-empty list of numbers, got {kind(value)}")
    if not value:
        raise invalid("expected a non-empty list of numbers, got an empty list")
    out = tuple(number(x) for x in value)
    for x in out:
        if not math.isfinite(x) or abs(x) > MAX_MAGNITUDE:
            raise invalid(_too_big(x) if math.isfinite(x) else f"expected finite numbers, got {x}")
    return out


def string(value: Any) -> str:
    """``value`` itself if it is a string."""
    if not isinstance(value, str):
        raise invalid(f"expected a string, got {kind(value)}")
    return value


def _bounded_if_finite(x: float) -> float:
    if math.isfinite(x) and abs(x) > MAX_MAGNITUDE:
        raise invalid(_too_big(x))
    return x


_NUMBER = BeforeValidator(number)

#: A finite number within ``MAX_MAGNITUDE``: positions, angles, offsets ``r``.
Coordinate: TypeAlias = Annotated[
    float, Field(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE, allow_inf_nan=False), _NUMBER
]
#: A finite number in ``(0, MAX_MAGNITUDE]``.
Positive: TypeAlias = Annotated[float, Field(gt=0, le=MAX_MAGNITUDE, allow_inf_nan=False), _NUMBER]
#: A finite number in ``[0, MAX_MAGNITUDE]``.
NonNegative: TypeAlias = Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False), _NUMBER]
#: A finite number in ``[MIN_LENGTH, MAX_MAGNITUDE]``: something a control law divides by.
MinLength: TypeAlias = Annotated[
    float, Field(ge=MIN_LENGTH, le=MAX_MAGNITUDE, allow_inf_nan=False), _NUMBER
]
#: A number > 0 that may be ``inf`` (no limit); finite values within ``MAX_MAGNITUDE``. JSON has no
#: infinity, so its schema says so with ``"x-allow-inf": true`` and has no maximum.
PositiveOrInf: TypeAlias = Annotated[
    float,
    Field(gt=0, allow_inf_nan=True, json_schema_extra={"x-allow-inf": True}),
    AfterValidator(_bounded_if_finite),
    _NUMBER,
]
#: A number >= 0 that may be ``inf`` (no bound); finite values within ``MAX_MAGNITUDE`` (as :data:`PositiveOrInf`).
NonNegativeOrInf: TypeAlias = Annotated[
    float,
    Field(ge=0, allow_inf_nan=True, json_schema_extra={"x-allow-inf": True}),
    AfterValidator(_bounded_if_finite),
    _NUMBER,
]


def _number_or_auto(value: Any) -> float | str:
    expected = f'expected a number from 0 to {MAX_MAGNITUDE:g} or "auto"'
    if value == "auto" and isinstance(value, str):
        return value
    if isinstance(value, bool) or not isinstance(value, Real):
        raise invalid(f"{expected}, got {kind(value)}")
    x = number(value)
    if not 0.0 <= x <= MAX_MAGNITUDE:
        raise invalid(f"{expected}, got {x:g}")
    return x


#: A finite number in ``[0, MAX_MAGNITUDE]``, or ``"auto"`` (a value the scenario works out).
NonNegativeOrAuto: TypeAlias = Annotated[
    Annotated[float, Field(ge=0, le=MAX_MAGNITUDE, allow_inf_nan=False)] | Literal["auto"],
    BeforeValidator(_number_or_auto),
]
#: A finite number > 0 of any size (``sim.duration``, ``sim.dt``: bounded through ``MAX_STEPS``).
PositiveTime: TypeAlias = Annotated[float, Field(gt=0, allow_inf_nan=False), _NUMBER]
#: Any finite number.
Finite: TypeAlias = Annotated[float, Field(allow_inf_nan=False), _NUMBER]
#: Any number but NaN; finite values within ``MAX_MAGNITUDE``.
BoundedOrInf: TypeAlias = Annotated[float, AfterValidator(_bounded_if_finite), _NUMBER]
#: Any number but NaN.
Number: TypeAlias = Annotated[float, _NUMBER]
#: An integer.
Integer: TypeAlias = Annotated[int, BeforeValidator(integer)]
#: An integer >= 1.
Count: TypeAlias = Annotated[int, Field(ge=1), BeforeValidator(integer)]
#: ``true`` or ``false``.
Flag: TypeAlias = Annotated[bool, BeforeValidator(flag)]
#: A non-empty tuple of finite numbers (a list in TOML).
Floats: TypeAlias = Annotated[tuple[float, ...], BeforeValidator(floats)]
#: A string.
Text: TypeAlias = Annotated[str, BeforeValidator(string)]


def vector(n: int, what: str) -> BeforeValidator:
    """The shape check of an ``n``-vector (a list in TOML, a tuple or list in Python).

    Parameters
    ----------
    n : int
        Its length.
    what : str
        What it is, for the message: ``"a pose [x, y, theta]"``.
    """

    def shape(value: Any, info: ValidationInfo) -> Any:
        if in_toml(info):
            if not isinstance(value, list) or len(value) != n:
                raise invalid(f"expected {what} (a list of {n} numbers), got {kind(value)}")
        elif not isinstance(value, tuple | list) or len(value) != n:
            raise invalid(f"expected {what} ({n} numbers), got {kind(value)}")
        return value

    return BeforeValidator(shape)


def pair_or_scalar(what: str, element: Any) -> BeforeValidator:
    """The shape check of a pair that a TOML file may give as one number (``vr = 0.2``: both 0.2).

    Parameters
    ----------
    what : str
        What it is, for the message of a Python value: ``"gains [kx, ky]"``.
    element : type
        The type of each number (for the JSON Schema: a number or a pair).
    """

    def shape(value: Any, info: ValidationInfo) -> Any:
        if in_toml(info):
            if not isinstance(value, list):
                return (value, value)
            if len(value) != 2:
                raise invalid(f"expected a number or [x, y] (a list of 2 numbers), got {kind(value)}")
        elif not isinstance(value, tuple | list) or len(value) != 2:
            raise invalid(f"expected {what} (2 numbers), got {kind(value)}")
        return value

    return BeforeValidator(shape, json_schema_input_type=element | tuple[element, element])


def table(cls: type, required: Sequence[str] = ()) -> BeforeValidator:
    """The check that a value is a table of ``cls``: a dict in TOML, an instance of ``cls`` in Python.

    A Python instance is checked again field by field (the same declarations),
    so that its problems are reported with the scenario's source and key.

    Parameters
    ----------
    cls : type
        A :class:`Params` model or a dataclass whose fields are declared.
    required : sequence of str
        Keys a file must give although Python has defaults for them.
    """

    def check(value: Any, info: ValidationInfo) -> Any:
        if in_toml(info):
            if not isinstance(value, Mapping):
                raise invalid(f"expected a table, got {kind(value)}")
            missing = [k for k in required if k not in value]
            if missing:  # reported with the unknown keys, which read better when there are both
                names = _field_names(cls)
                extra = [k for k in value if k not in names]
                raise ValidationError.from_exception_data(
                    cls.__name__,
                    [{"type": "extra_forbidden", "loc": (k,), "input": value[k]} for k in extra]
                    + [{"type": "missing", "loc": (k,), "input": value} for k in missing],
                )
            return value
        if not isinstance(value, cls):
            raise invalid(f"expected a {cls.__name__}, got {kind(value)}")
        return {k: getattr(value, k) for k in _field_names(cls)}

    return BeforeValidator(check)


# ---------------------------------------------------------------------------
# Declarations
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Says:
    """How the failures of one declaration read (kept in its pydantic metadata).

    Templates are :meth:`str.format` strings with ``{noun}``, ``{op}``,
    ``{bound}``, ``{value}`` (the value and the bound formatted with ``g``) and
    ``{vector}`` (the whole vector the value belongs to).

    Attributes
    ----------
    noun : str
        What the value is: ``"a body radius"`` gives ``expected a body radius > 0, got -1``.
    below : str
        Template of a value under the lower bound; default
        ``"expected {noun} {op} {bound}, got {value}"``.
    small : str
        Template of a value above 0 but under a ``MIN_LENGTH`` bound (the
        values <= 0 read as ``below`` with ``> 0``).
    at_vector : bool
        Report a bound of this element of a vector at the vector's key
        (``follower[0].offset``, not ``follower[0].offset[1]``).
    missing : str
        The message when it is missing (default ``missing required key``).
    short : str
        The message of a list shorter than its ``min_length``.
    """

    noun: str = "a value"
    below: str = ""
    small: str = ""
    at_vector: bool = False
    missing: str = ""
    short: str = ""


def param(
    default: Any,
    unit: str,
    doc: str,
    *,
    says: Says | None = None,
    schema: Callable[[dict[str, Any]], None] | None = None,
    repr: bool = True,
) -> Any:
    """A field declaration: default, unit, description and wording (bounds are in the type).

    Parameters
    ----------
    default : object
        The default; ``...`` for a required field.
    unit : str
        Unit, e.g. ``"m"`` (empty for none); in the JSON Schema as ``"unit"``.
    doc : str
        What the parameter means (the JSON Schema's and the docs' description).
    says : Says, optional
        How its failures read.
    schema : callable, optional
        Called with the field's JSON Schema to complete it (e.g. an ``enum``).
    repr : bool
        Whether ``repr`` of the parameters shows it (sweep fingerprints hash
        ``repr``: a setting that changes no result leaves it out).

    Returns
    -------
    pydantic.fields.FieldInfo
    """

    def extra(js: dict[str, Any]) -> None:
        if unit:
            js["unit"] = unit
        if schema is not None:
            schema(js)

    # a dict where it can be: pydantic merges dicts (with those of the type), not a dict and a function
    info: Any = Field(
        default, description=doc, json_schema_extra=extra if schema else {"unit": unit} if unit else None, repr=repr
    )
    if says is not None:
        info.metadata.append(says)
    return info


def _field_names(cls: Any) -> list[str]:
    if isinstance(cls, type) and issubclass(cls, BaseModel):
        return list(cls.model_fields)
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    return []
