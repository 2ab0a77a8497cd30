"""How parameters are declared, checked, reported and documented.

A parameter is declared once, as a pydantic field: its type alias carries the
bounds (:data:`Positive`, :data:`MinLength`, ...), :func:`param` its default,
unit and text, and an optional :class:`Says` how its failures read. From that
one declaration

* pydantic checks values built in Python (``RobotParams(D=-1)``) and read
  from TOML files (the file reader validates with ``context=TOML``, which
  also lets a scalar stand for a pair: ``vr = 0.2``);
* :func:`error_from` turns the first problem of a
  :class:`pydantic.ValidationError` into the one-line :class:`ScenarioError`
  ``FILE: KEY: what was expected``, with ``KEY`` the path in the file
  (``robot.D``, ``gains.vr[1]``, ``follower[0].offset``);
* :func:`json_schema` writes the JSON Schema of the scenario file
  (``docs/scenario.schema.json``) and :func:`parameter_tables` the reference
  tables of ``docs/scenarios.md``.

``python -m formation.schema`` rewrites both documents; ``--check`` only
compares them with what the declarations give (exit code 1 if stale).

The declarations themselves are in :mod:`formation.params` (the tables
``[robot]``, ``[sim]``, ``[gains]``, ``[ll]``, ``[switching]``) and
:mod:`formation.scenario` (``name``, ``supervisor``, ``[reference]``,
``[[follower]]``). Rules that tie several values together (``dt <=
duration``, gain x dt < 2, unique names, no overlap at the start, run size)
are checked by :meth:`formation.scenario.Scenario.validate`.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from numbers import Integral, Real
from typing import Annotated, Any, ClassVar, Self, TypeAlias, get_args, get_origin, get_type_hints

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, ValidationInfo
from pydantic.json_schema import GenerateJsonSchema
from pydantic_core import PydanticCustomError

__all__ = [
    "MAX_MAGNITUDE",
    "MIN_LENGTH",
    "TOML",
    "BoundedOrInf",
    "Coordinate",
    "Count",
    "Finite",
    "Integer",
    "MinLength",
    "NonNegative",
    "Number",
    "Params",
    "Positive",
    "PositiveOrInf",
    "PositiveTime",
    "Says",
    "ScenarioError",
    "Text",
    "error_from",
    "in_toml",
    "integer",
    "invalid",
    "json_schema",
    "kind",
    "number",
    "one_line",
    "pair_or_scalar",
    "param",
    "parameter_tables",
    "raw_schema",
    "string",
    "table",
    "unknown_key",
    "validate",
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


# ---------------------------------------------------------------------------
# The error users see
# ---------------------------------------------------------------------------


def one_line(text: str) -> str:
    """``text`` with every non-printable character (newline, tab, NUL ...) escaped."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str(err)`` is one line for the user.

    Attributes
    ----------
    source : str
        The file (or built-in name) the scenario came from.
    key : str
        The key path, e.g. ``follower[1].offset`` (empty for file-level problems).
    message : str
        What was expected.
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        self.message = message
        where = f"{source}: {key}: " if key else f"{source}: "
        super().__init__(one_line(where + message))


def kind(value: Any) -> str:
    """What ``value`` is, for a message: ``a string ('3')``, ``a list of 2``, ``a table``."""
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string ({value!r})" if len(value) < 40 else "a string"
    if isinstance(value, int | float):
        text = str(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
        return f"a number ({text})"
    if isinstance(value, tuple):
        return f"a tuple of {len(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


def invalid(message: str) -> PydanticCustomError:
    """A validation error whose text is ``message`` as it is (no ``{}`` formatting of it)."""
    return PydanticCustomError("formation", "{message}", {"message": message})


def _too_big(x: float) -> str:
    return (
        f"expected a number between {-MAX_MAGNITUDE:g} and {MAX_MAGNITUDE:g} "
        f"(formation.scenario.MAX_MAGNITUDE), got {x:g}"
    )


def unknown_key(key: str, name: Any, allowed: Sequence[str]) -> tuple[str, str]:
    """Key path and message of an unknown key ``name`` in the table at ``key``, with a "did you mean"."""
    hint = difflib.get_close_matches(str(name)[:100], list(allowed), n=1)
    more = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(allowed)}"
    shown = str(name) if len(str(name)) <= 60 else str(name)[:60] + "..."
    message = f"unknown key{more}"
    return (f"{key}.{shown}" if key else shown), message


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
    info: Any = Field(default, description=doc, json_schema_extra=extra if schema else {"unit": unit} if unit else None)
    if says is not None:
        info.metadata.append(says)
    return info


def _field_names(cls: Any) -> list[str]:
    if isinstance(cls, type) and issubclass(cls, BaseModel):
        return list(cls.model_fields)
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    return []


class Params(BaseModel):
    """Base of the parameter tables: frozen values, validated when built, unknown keys refused.

    Instances compare and hash by value. Build them with keywords (or
    positionally, in field order, like the dataclasses they replace); a
    problem raises :class:`ScenarioError` naming ``TABLE.KEY``. Copies with
    changes go through :meth:`replace`, which validates them again
    (``model_copy(update=...)`` would not).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: The TOML table of the class, for key paths (``robot`` for ``robot.D``).
    table: ClassVar[str] = ""

    def __init__(self, *args: Any, **data: Any) -> None:
        names = list(type(self).model_fields)
        if len(args) > len(names):
            raise TypeError(f"{type(self).__name__} takes at most {len(names)} positional arguments")
        for name, value in zip(names, args, strict=False):
            if name in data:
                raise TypeError(f"{type(self).__name__} got multiple values for argument {name!r}")
            data[name] = value
        try:
            super().__init__(**data)
        except ValidationError as err:
            raise error_from(err, "<scenario>", type(self), data, type(self).table) from None

    # Tell pydantic this __init__ only wraps BaseModel's: nested validation (a
    # table inside a scenario file) keeps going through pydantic-core directly.
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]

    def __str__(self) -> str:
        return repr(self)  # as the dataclasses did: RobotParams(D=3.0, ...)

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes``, validated (the ``dataclasses.replace`` of these classes)."""
        return type(self)(**{**self.as_dict(), **changes})

    def as_dict(self) -> dict[str, Any]:
        """The fields and their values, in declaration order (like ``dataclasses.asdict``)."""
        return {k: getattr(self, k) for k in type(self).model_fields}


# ---------------------------------------------------------------------------
# ValidationError -> ScenarioError
# ---------------------------------------------------------------------------

_UNKNOWN = ("extra_forbidden", "unexpected_keyword_argument")
_BOUNDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}


def _split(tp: Any) -> tuple[Any, list[Any]]:
    """A type without its ``Annotated`` layers, and their metadata."""
    meta: list[Any] = []
    while get_origin(tp) is Annotated:
        meta.extend(tp.__metadata__)
        tp = get_args(tp)[0]
    return tp, meta


def _child(tp: Any, part: str | int) -> tuple[Any, list[Any]] | None:
    """Type and metadata of the field or element ``part`` of the type ``tp``."""
    tp, _ = _split(tp)
    if isinstance(part, str):
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            info = tp.model_fields.get(part)
            if info is None:
                return None
            base, meta = _split(info.annotation)
            return base, [*info.metadata, *meta]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            hint = get_type_hints(tp, include_extras=True).get(part)
            return None if hint is None else _split(hint)
        return None
    args = get_args(tp)
    if get_origin(tp) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return _split(args[0])
        return _split(args[part]) if part < len(args) else None
    if get_origin(tp) is list and args:
        return _split(args[0])
    return None


def _node(root: Any, loc: Sequence[str | int]) -> tuple[Any, list[Any]]:
    """Type and metadata at ``loc`` in the type ``root`` (``(None, [])`` where the declarations end)."""
    node: tuple[Any, list[Any]] | None = _split(root)
    for part in loc:
        node = _child(node[0], part) if node else None
    return node or (None, [])


def _at(data: Any, loc: Sequence[str | int]) -> tuple[Any, int]:
    """The raw value at ``loc`` and how many parts of ``loc`` lead to a container.

    Walking stops early where an index meets a number: a TOML scalar that stands for a pair.
    """
    value = data
    for i, part in enumerate(loc):
        if isinstance(part, int):
            if not isinstance(value, list | tuple):
                return value, i
            if part >= len(value):
                return None, len(loc)
            value = value[part]
        elif isinstance(value, Mapping):
            if part not in value:
                return None, len(loc)
            value = value[part]
        else:
            value = getattr(value, part, None)
    return value, len(loc)


def _key(prefix: str, loc: Sequence[str | int]) -> str:
    key = prefix
    for part in loc:
        key = f"{key}[{part}]" if isinstance(part, int) else (f"{key}.{part}" if key else str(part))
    return key


def _g(x: Any) -> str:
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x) if abs(x) < 10**16 else f"{float(x):g}" if abs(x) < 10**300 else "a huge integer"
    return f"{x:g}" if isinstance(x, float) else str(x)


def _floats(vector: Any) -> Any:
    """A vector (or the scalar given for a pair) as a list of floats, for a message."""
    try:
        return [float(x) for x in vector] if isinstance(vector, list | tuple) else [float(vector)] * 2
    except (TypeError, ValueError, OverflowError):
        return vector


def error_from(err: ValidationError, source: str, root: Any, data: Any, prefix: str = "") -> ScenarioError:
    """The :class:`ScenarioError` of the first problem in ``err`` (an unknown key first, if any).

    Parameters
    ----------
    err : pydantic.ValidationError
        What pydantic found validating ``data`` as ``root``.
    source : str
        The file (or built-in name, or ``<scenario>``) for the message.
    root : type
        The type that was validated (its declarations give keys and wording).
    data : object
        The value that was validated: a TOML document or table, or a Python
        object with the fields as attributes.
    prefix : str
        Key path of ``data`` in the file, e.g. ``"robot"``.

    Returns
    -------
    ScenarioError
    """
    errors = err.errors(include_url=False)
    first = next((e for e in errors if e["type"] in _UNKNOWN), errors[0])
    loc: tuple[str | int, ...] = tuple(first["loc"])
    says = next((m for m in _node(root, loc)[1] if isinstance(m, Says)), Says())
    _, reached = _at(data, loc)
    cut = reached < len(loc)  # a scalar given for a pair: report at the pair's key
    loc = loc[:reached]
    kind_ = first["type"]
    ctx = first.get("ctx") or {}
    value = first.get("input")
    if kind_ == "formation":
        message = str(ctx["message"])
    elif kind_ in _UNKNOWN:
        key, message = unknown_key(_key(prefix, loc[:-1]), loc[-1], _field_names(_node(root, loc[:-1])[0]))
        return ScenarioError(source, key, message)
    elif kind_ == "missing":
        message = says.missing or "missing required key"
    elif kind_ == "literal_error":
        name, loc = loc[-1], loc[:-1]
        message = f"{name} must be {ctx['expected']}, got {value!r}"
    elif kind_ == "finite_number":
        message = f"expected a finite number, got {value}"
    elif kind_ in ("too_short", "string_too_short") and says.short:
        message = says.short
    elif kind_ in _BOUNDS:
        bound = next(iter(ctx.values()))
        op = _BOUNDS[kind_]
        if op in ("<=", ">=") and abs(bound) == MAX_MAGNITUDE:
            message = _too_big(value)
        elif op in (">", ">="):
            if says.at_vector and not cut and loc and isinstance(loc[-1], int):
                loc = loc[:-1]  # the element's rule reads as the vector's
            vector, _ = _at(data, loc)
            fill = {"noun": says.noun, "op": op, "bound": _g(bound), "value": _g(value), "vector": _floats(vector)}
            if says.small and value > 0:
                message = says.small.format(**fill)
            else:
                if says.small:  # a MIN_LENGTH bound: what is wrong with values <= 0 is their sign
                    fill.update(op=">", bound="0")
                message = (says.below or "expected {noun} {op} {bound}, got {value}").format(**fill)
        else:
            message = f"expected {says.noun} {op} {_g(bound)}, got {_g(value)}"
    else:  # not produced by the declarations as they are; kept readable all the same
        message = f"expected a valid value, got {kind(value)} ({first['msg']})"
    return ScenarioError(source, _key(prefix, loc), message)


def validate(tp: Any, data: Any, source: str, prefix: str = "", *, toml: bool = False) -> Any:
    """``data`` validated as ``tp`` (a model or dataclass), or the :class:`ScenarioError` of its first problem.

    Parameters
    ----------
    tp : type
        What ``data`` should be.
    data : object
        A dict (a TOML table, ``toml=True``) or Python values.
    source : str
        For the message.
    prefix : str
        Key path of ``data`` in the file.
    toml : bool
        Read as a TOML file is (dicts, lists, scalars standing for pairs).

    Returns
    -------
    object
        The validated value, an instance of ``tp``.
    """
    try:
        return _adapter(tp).validate_python(data, context=TOML if toml else None)
    except ValidationError as err:
        raise error_from(err, source, tp, data, prefix) from None


_ADAPTERS: dict[Any, Any] = {}


def _adapter(tp: Any) -> Any:
    from pydantic import TypeAdapter

    if tp not in _ADAPTERS:
        _ADAPTERS[tp] = TypeAdapter(tp)
    return _ADAPTERS[tp]


# ---------------------------------------------------------------------------
# JSON Schema and the parameter reference
# ---------------------------------------------------------------------------


class _Generator(GenerateJsonSchema):
    """Pydantic's JSON Schema without the titles it makes up from field names."""

    def field_title_should_be_set(self, schema: Any) -> bool:
        return False


def _first_paragraph(text: str) -> str:
    return " ".join(text.strip().split("\n\n")[0].split())


def raw_schema(model: type[BaseModel]) -> dict[str, Any]:
    """Pydantic's JSON Schema of ``model`` (validation mode), defaults kept as Python values (``inf``)."""
    out = model.model_json_schema(schema_generator=_Generator, mode="validation")
    for sub in out.get("$defs", {}).values():
        if "description" in sub:
            sub["description"] = _first_paragraph(sub["description"])
    return out


def _jsonable(node: Any) -> Any:
    """``node`` without what JSON cannot hold: non-finite defaults (``inf``: no limit) are left out."""
    if isinstance(node, dict):
        return {
            k: _jsonable(v) for k, v in node.items()
            if not (k == "default" and isinstance(v, float) and not math.isfinite(v))
        }
    if isinstance(node, list):
        return [_jsonable(v) for v in node]
    return node


def json_schema(model: type[BaseModel], title: str, description: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of files validated by ``model``.

    Parameters
    ----------
    model : type
        The declaration of the whole file.
    title, description : str
        Of the schema.

    Returns
    -------
    dict
        Plain JSON data (``json.dumps`` writes it).
    """
    raw = raw_schema(model)
    raw.pop("title", None)
    raw.pop("description", None)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        **_jsonable(raw),
    }


def _num(x: Any) -> str:
    if isinstance(x, float):
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    return json.dumps(x)


def _range(node: Mapping[str, Any]) -> str:
    """The allowed values of a number, integer or string node, in words."""
    if "enum" in node:
        return ", ".join(f"`{json.dumps(v)}`" for v in node["enum"])
    if "x-text" in node:  # a pattern, in words
        return str(node["x-text"])
    parts = []
    lo = [f"> {_g(node['exclusiveMinimum'])}"] if "exclusiveMinimum" in node else []
    lo += [f">= {_g(node['minimum'])}"] if "minimum" in node else []
    hi = [f"<= {_g(node['maximum'])}"] if "maximum" in node else []
    hi += [f"< {_g(node['exclusiveMaximum'])}"] if "exclusiveMaximum" in node else []
    if node.get("x-allow-inf"):
        hi = [f"finite <= {_g(MAX_MAGNITUDE)} or inf"]
    if lo and hi and node.get("minimum") == -node.get("maximum", math.nan):
        parts.append(f"-{_g(node['maximum'])} to {_g(node['maximum'])}")
    else:
        parts += lo + hi
    what = {"integer": "integer", "string": "string"}.get(node.get("type", ""), "")
    if what == "string" and node.get("minLength") == 1:
        what = "non-empty string"
    return " ".join(x for x in (what, ", ".join(parts)) if x) or "any"


def _allowed(node: Mapping[str, Any], defs: Mapping[str, Any]) -> str:
    if "$ref" in node:
        return "table"
    if "anyOf" in node:  # a number or a pair of numbers
        return " or ".join(
            _allowed(n, defs) if n.get("type") != "array" else f"[{_allowed(n, defs)}]" for n in node["anyOf"]
        )
    if node.get("type") == "array":
        items = node.get("prefixItems") or [node.get("items", {})]
        texts = [_range(n) for n in items]
        if len(set(texts)) == 1:
            return f"{len(items)} numbers, each {texts[0]}" if "prefixItems" in node else f"list, each {texts[0]}"
        return f"{len(items)} numbers: " + "; ".join(texts)
    return _range(node)


def parameter_tables(model: type[BaseModel], tables: Sequence[str], names: Mapping[str, str]) -> str:
    """Markdown reference of the file's tables: key, default, allowed values, unit, meaning.

    Parameters
    ----------
    model : type
        The declaration of the whole file.
    tables : sequence of str
        The top-level keys to describe, in order (``""`` for the top-level scalars).
    names : mapping
        Heading of each table (``robot`` -> ``[robot]``).

    Returns
    -------
    str
    """
    raw = raw_schema(model)
    defs = raw.get("$defs", {})
    out: list[str] = []
    for top in tables:
        if top:
            node = raw["properties"][top]
            node = node.get("items", node)  # [[follower]]
            ref = node.get("$ref") or node.get("items", {}).get("$ref")
            sub = defs[ref.rsplit("/", 1)[1]]
            props, required = sub["properties"], sub.get("required", [])
            lead = sub.get("description", "")
        else:
            props = {k: v for k, v in raw["properties"].items() if "$ref" not in v and v.get("type") != "array"}
            required, lead = [], ""
        out += [f"### {names[top]}", ""]
        if lead:
            out += [lead, ""]
        out += ["| Key | Default | Allowed | Unit | Meaning |", "|---|---|---|---|---|"]
        for k, p in props.items():
            default = "required" if k in required else f"`{_default(p['default'])}`" if "default" in p else "-"
            desc = " ".join(p.get("description", "").split()).replace("|", "\\|")
            out.append(f"| `{k}` | {default} | {_allowed(p, defs)} | {p.get('unit', '')} | {desc} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _default(v: Any) -> str:
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_default(x) for x in v) + "]"
    return _num(v)
