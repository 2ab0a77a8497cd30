"""The documents made from the declarations: the JSON Schema and the Markdown parameter tables.

:func:`json_schema` gives the JSON Schema (draft 2020-12) of the scenario file
(``docs/scenario.schema.json``), :func:`parameter_tables` the reference tables
of ``docs/scenarios.md`` (key, default, allowed values, unit, meaning), both
from :func:`raw_schema`, pydantic's schema of the declarations.
:mod:`formation.scenario_docs` writes the scenario's to the files.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import BaseModel
from pydantic.json_schema import GenerateJsonSchema

from formation.schema.errors import _g
from formation.schema.types import MAX_MAGNITUDE

__all__ = ["json_schema", "parameter_tables", "raw_schema"]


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
    if "const" in node:
        return f"`{json.dumps(node['const'])}`"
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
    what = {"integer": "integer", "string": "string", "boolean": "true or false"}.get(node.get("type", ""), "")
    if what == "string" and node.get("minLength") == 1:
        what = "non-empty string"
    return " ".join(x for x in (what, ", ".join(parts)) if x) or "any"


def _allowed(node: Mapping[str, Any], defs: Mapping[str, Any]) -> str:
    if "$ref" in node:
        return "table"
    if "anyOf" in node:  # a number or a pair of numbers; a value or nothing (null: leave the key out)
        return " or ".join(
            _allowed(n, defs) if n.get("type") != "array" else f"[{_allowed(n, defs)}]"
            for n in node["anyOf"] if n.get("type") != "null"
        )
    if node.get("type") == "array":
        items = node.get("prefixItems") or [node.get("items", {})]
        texts = [f"[{_allowed(n, defs)}]" if n.get("type") == "array" else _range(n) for n in items]
        if len(set(texts)) == 1:
            if "prefixItems" in node:
                return f"{len(items)} numbers, each {texts[0]}"
            at_least = f"at least {node['minItems']} " if "minItems" in node else ""
            return f"list of {at_least}items, each {texts[0]}" if at_least else f"list, each {texts[0]}"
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
            default = (
                "required" if k in required else "omitted" if "default" in p and p["default"] is None
                else f"`{_default(p['default'])}`" if "default" in p else "-"
            )
            desc = " ".join(p.get("description", "").split()).replace("|", "\\|")
            out.append(f"| `{k}` | {default} | {_allowed(p, defs)} | {p.get('unit', '')} | {desc} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _default(v: Any) -> str:
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_default(x) for x in v) + "]"
    return _num(v)
