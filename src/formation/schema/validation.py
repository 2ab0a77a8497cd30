"""Checking values against the declarations, and the :class:`ScenarioError` of what fails.

:func:`error_from` turns the first problem of a :class:`pydantic.ValidationError`
into the one-line :class:`~formation.schema.errors.ScenarioError`
``FILE: KEY: what was expected``, with ``KEY`` the path in the file
(``robot.D``, ``gains.vr[1]``, ``follower[0].offset``) and the wording of the
declaration's :class:`~formation.schema.types.Says`. :func:`validate` checks a
value (a TOML table or Python values) against a type and reports through it;
so does :class:`Params`, the base model of the parameter tables, when built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, ClassVar, Self, get_args, get_origin, get_type_hints

from pydantic import BaseModel, ConfigDict, ValidationError

from formation.schema.errors import ScenarioError, _g, kind, unknown_key
from formation.schema.types import MAX_MAGNITUDE, TOML, Says, _field_names, _too_big

__all__ = ["Params", "error_from", "validate"]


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
