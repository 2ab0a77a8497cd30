"""A resolved scenario as TOML: ``scenario.toml`` of a run folder."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from formation.supervisor.base import name_parts, params_types

if TYPE_CHECKING:
    from formation.scenario import Scenario

__all__ = ["scenario_to_toml"]


def _params_dict(p: Any) -> dict[str, Any]:
    """The fields of a parameter object (a ``Params`` model or a dataclass), in order."""
    return p.as_dict() if hasattr(p, "as_dict") else asdict(p)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def scenario_to_toml(sc: Scenario) -> str:
    """The scenario as a TOML document that :func:`formation.load_scenario` reads back.

    Every value is spelled out (defaults included), so the file repeats the run
    on its own; the text depends only on the scenario (byte-identical for equal
    scenarios). The one exception: the fields a parameter class names in
    ``quiet_defaults`` (the comparators' variant switches, whose defaults are
    the plain methods) are written only when they differ from their defaults,
    so a plain ``cbf`` or ``orca`` run's file reads as before the variants
    existed; reading it back gives the same defaults.
    """
    types = params_types()
    given = dict(sc.supervisor_params)
    used = [k for k in name_parts(sc.supervisor) if k in types]
    tables = {k: given.get(k) or types[k]() for k in (*used, *(k for k in given if k not in used))}
    lines = [f"name = {_toml_value(sc.name)}"]
    if not tables:
        lines.append(f"supervisor = {_toml_value(sc.supervisor)}")
    for table in ("robot", "sim", "gains", "ll", "switching"):
        lines += ["", f"[{table}]"]
        values = getattr(sc, table).as_dict()
        if table == "sim":  # the engine changes no result (formation.engine): the file is the same whichever ran
            values.pop("backend", None)
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    if tables:  # the supervisor's parameters, defaults spelled out, then any other table the scenario gave
        lines += ["", "[supervisor]", f"name = {_toml_value(sc.supervisor)}"]
        for key, p in tables.items():
            lines += ["", f"[supervisor.{key}]"]
            quiet, fields = getattr(p, "quiet_defaults", ()), getattr(type(p), "model_fields", {})
            lines += [f"{k} = {_toml_value(v)}" for k, v in _params_dict(p).items()
                      if v is not None and not (k in quiet and v == fields[k].default)]
    for table in ("control", "noise", "disturbance", "comm"):  # written only when given: a file without reads as before
        values = getattr(sc, table)
        if values != type(values)():
            lines += ["", f"[{table}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in values.as_dict().items()]
    dyn = sc.dynamics
    lines += ["", "[dynamics]", f"model = {_toml_value(dyn.name)}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in dyn.as_dict().items()]
    lines += ["", "[reference]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(sc.reference).items()]
    for f in sc.followers:
        lines += ["", "[[follower]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(f).items()]
    for o in sc.obstacles:  # the keys given (a circle's velocity only when given), the name only when given
        lines += ["", "[[obstacle]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(o).items() if v is not None and v != ""]
    for shape in sc.formations:
        lines += ["", "[[formation]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(shape).items()]
    if sc.change != type(sc.change)():  # written only when given: a file without it reads as before
        lines += ["", "[change]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(sc.change).items()]
    return "\n".join(lines) + "\n"
