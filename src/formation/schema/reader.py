"""Typed reading of TOML tables with key paths for messages (:class:`Reader`): scenario files and sweep specs.

Each method checks a value against the declarations' own types
(:mod:`formation.schema.types`) and raises the one-line
:class:`~formation.schema.ScenarioError` of the first problem.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any

from formation.schema.errors import ScenarioError, kind, unknown_key
from formation.schema.types import BoundedOrInf, Coordinate, Finite, Integer, Number, Text, table, vector
from formation.schema.validation import validate as _validate

__all__ = ["Reader"]

_NUMBERS = {(True, True): Coordinate, (True, False): Finite, (False, True): BoundedOrInf, (False, False): Number}
_VECTORS: dict[tuple[int, str], Any] = {}
_TABLES: dict[type, Any] = {}


class Reader:
    """Typed access to a TOML table with key paths for messages (sweep specs read theirs with it).

    Each method checks a value with the declarations' own types and raises
    the :class:`ScenarioError` of the first problem.
    """

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, msg: str) -> ScenarioError:
        return ScenarioError(self.source, key, msg)

    def table(self, data: Any, key: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
        if not isinstance(data, Mapping):
            raise self.fail(key, f"expected a table, got {kind(data)}")
        for k in data:
            if k not in allowed:
                raise ScenarioError(self.source, *unknown_key(key, k, allowed))
        return data

    def _check(self, tp: Any, value: Any, key: str) -> Any:
        return _validate(tp, value, self.source, key, toml=True)

    def number(self, value: Any, key: str, *, finite: bool = True, bounded: bool = True) -> float:
        return float(self._check(_NUMBERS[finite, bounded], value, key))

    def integer(self, value: Any, key: str) -> int:
        return int(self._check(Integer, value, key))

    def string(self, value: Any, key: str) -> str:
        return str(self._check(Text, value, key))

    def vector(self, value: Any, key: str, n: int, what: str) -> tuple[float, ...]:
        if (n, what) not in _VECTORS:
            _VECTORS[n, what] = Annotated[tuple[(Coordinate,) * n], vector(n, what)]  # type: ignore[misc]
        return tuple(self._check(_VECTORS[n, what], value, key))

    def params(self, data: Any, key: str, cls: type, infinite_ok: tuple[str, ...] = ()) -> Any:
        """The table ``data`` as ``cls`` (``infinite_ok`` is ignored: where ``inf`` is allowed is declared)."""
        if cls not in _TABLES:
            _TABLES[cls] = Annotated[cls, table(cls)]
        return self._check(_TABLES[cls], data, key)
