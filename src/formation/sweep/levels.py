"""Levels of a sweep: the same starts under several settings of noise, disturbance, communication and control.

A sweep spec's ``[[draw.levels]]`` tables (docs/sweeps.md, "Levels") each set
any of the scenario tables in :data:`LEVEL_TABLES`, over the base scenario's
own (a key not given keeps the base's value), and optionally a ``name``. With
``L`` levels, trial ``k`` runs level ``k % L`` from the start of draw ``k //
L``: every level runs on the same starts (the first ``trials / L`` draws of
the spec's seed), each trial with its own seed for its noise. The rows have
the columns ``level`` (the index) and ``level_name``; ``formation report``
breaks the rates down per level and plots them against it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from formation.params import ControlParams
from formation.scenario import Scenario
from formation.schema import Params
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams

__all__ = ["LEVEL_TABLES", "Level", "level_from_record", "plain_values"]

#: The scenario tables a level may set, and their declarations.
LEVEL_TABLES: dict[str, type[Params]] = {
    "noise": NoiseParams, "disturbance": DisturbanceParams, "comm": CommParams, "control": ControlParams,
}


@dataclass(frozen=True)
class Level:
    """One setting of a sweep's levels: the tables it sets (whole: each replaces the base's) and its name.

    Parameters
    ----------
    name : str
        Its label in rows, reports and figures; ``""`` (default): made from the values
        that differ from the tables' defaults (:attr:`label`).
    noise, disturbance, comm, control : Params, optional
        The scenario's ``[noise]``, ``[disturbance]``, ``[comm]`` and ``[control]`` tables at this
        level (``None``: the base scenario's). A sweep spec's file gives only the keys that change;
        they are put over the base's table when it is read.
    """

    name: str = ""
    noise: NoiseParams | None = None
    disturbance: DisturbanceParams | None = None
    comm: CommParams | None = None
    control: ControlParams | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ValueError(f"name: expected a string, got {type(self.name).__name__}")
        for key, cls in LEVEL_TABLES.items():
            value = getattr(self, key)
            if value is not None and not isinstance(value, cls):
                raise ValueError(f"{key}: expected a {cls.__name__} or None, got {type(value).__name__}")

    def tables(self) -> dict[str, Params]:
        """The tables this level sets, by name."""
        return {k: getattr(self, k) for k in LEVEL_TABLES if getattr(self, k) is not None}

    def apply(self, base: Scenario) -> Scenario:
        """``base`` with this level's tables (validated as a scenario: :class:`formation.ScenarioError`)."""
        tables: dict[str, Any] = self.tables()
        return replace(base, **tables) if tables else base

    @property
    def label(self) -> str:
        """:attr:`name`, or the values set that differ from their defaults: ``noise position=0.05, clip=3``."""
        if self.name:
            return self.name
        parts = []
        for key, table in self.tables().items():
            default = type(table)()
            changed = [f"{k}={_text(v)}" for k, v in table.as_dict().items()
                       if k != "seed" and v != getattr(default, k)]
            parts.append(f"{key} " + ", ".join(changed) if changed else f"{key} off")
        return "; ".join(parts) if parts else "as the scenario"

    def record(self) -> dict[str, Any]:
        """What ``sweep.json`` keeps of it (:func:`level_from_record` rebuilds it)."""
        out: dict[str, Any] = {"name": self.name}
        for key, table in self.tables().items():
            out[key] = plain_values(table.as_dict())
        return out


def plain_values(values: dict[str, Any]) -> dict[str, Any]:
    """A table's values as TOML and JSON give them: tuples as lists."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}


def level_from_record(data: dict[str, Any]) -> Level:
    """The :class:`Level` of :meth:`Level.record`."""
    tables = {k: LEVEL_TABLES[k](**v) for k, v in data.items() if k in LEVEL_TABLES}
    return Level(name=str(data.get("name", "")), **tables)  # type: ignore[arg-type]


def _text(v: Any) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return format(v, ".15g") if isinstance(v, float) else str(v)
