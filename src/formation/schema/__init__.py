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

``python -m formation.scenario_docs`` (:mod:`formation.scenario_docs`, above
this package: the scenario's declarations are built on it) rewrites both
documents; ``--check`` only compares them with what the declarations give
(exit code 1 if stale). This package imports nothing of ``formation``
outside itself.

The declarations themselves are in :mod:`formation.params` (the tables
``[robot]``, ``[sim]``, ``[gains]``, ``[ll]``, ``[switching]``) and
:mod:`formation.scenario` (``name``, ``supervisor``, ``[reference]``,
``[[follower]]``). Rules that tie several values together (``dt <=
duration``, gain x dt < 2, unique names, no overlap at the start, run size)
are checked by :meth:`formation.scenario.Scenario.validate`.

The package is split by job; every name above is importable from
:mod:`formation.schema` itself:

* :mod:`formation.schema.errors`: :class:`ScenarioError`, :func:`one_line`,
  :func:`kind`, :func:`invalid`, :func:`unknown_key` (the wording of messages);
* :mod:`formation.schema.types`: the bound types, the value checks,
  :class:`Says` and :func:`param`;
* :mod:`formation.schema.validation`: :func:`error_from`, :func:`validate` and
  the :class:`Params` base model;
* :mod:`formation.schema.jsonschema`: :func:`json_schema`,
  :func:`parameter_tables` and :func:`raw_schema`;
* :mod:`formation.schema.reader`: typed reading of TOML tables (:class:`Reader`).
"""

from __future__ import annotations

from formation.schema.errors import ScenarioError, invalid, kind, one_line, unknown_key
from formation.schema.jsonschema import json_schema, parameter_tables, raw_schema
from formation.schema.types import (
    MAX_MAGNITUDE,
    MIN_LENGTH,
    TOML,
    BoundedOrInf,
    Coordinate,
    Count,
    Finite,
    Flag,
    Floats,
    Integer,
    MinLength,
    NonNegative,
    NonNegativeOrAuto,
    NonNegativeOrInf,
    Number,
    Positive,
    PositiveOrInf,
    PositiveTime,
    Says,
    Text,
    in_toml,
    integer,
    number,
    pair_or_scalar,
    param,
    string,
    table,
    vector,
)
from formation.schema.validation import Params, error_from, validate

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
