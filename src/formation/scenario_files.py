"""Scenario files: a path or built-in name to its TOML text, the TOML document, the tables read apart.

:func:`scenario_text` finds and reads the file (a regular file only, of at
most a given size, UTF-8), :func:`parse_toml` parses it, and
:func:`read_supervisor` and :func:`read_dynamics` read the ``[supervisor]``
and ``[dynamics]`` tables, whose declarations depend on the names in them.
:mod:`formation.scenario` builds the :class:`~formation.scenario.Scenario`
(and holds the limits, ``MAX_FILE_BYTES`` among them).
"""

from __future__ import annotations

import os
import stat
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from formation import scenarios as builtin
from formation.dynamics import Dynamics, Unicycle, get_dynamics_class
from formation.schema import Params, ScenarioError, table, unknown_key
from formation.schema import validate as _validate
from formation.specs import dynamics_model as _dynamics_model
from formation.supervisor.base import params_types

__all__ = ["name_of_file", "parse_toml", "read_dynamics", "read_regular_file", "read_supervisor", "scenario_text"]


def scenario_text(spec: str | Path, limit: int) -> tuple[str, str]:
    """The TOML text of a scenario file path or built-in name, and the source that names it in messages.

    Raises
    ------
    ScenarioError
        One line: an empty name, a file missing, unreadable, not a regular
        file, larger than ``limit`` bytes or not UTF-8, an unknown built-in.
    """
    spec_s = str(spec)
    if not spec_s.strip():
        raise ScenarioError("''", "", "expected a scenario file (.toml) or a built-in name")
    path = Path(spec_s)
    try:
        exists = path.exists()
    except (OSError, ValueError) as err:  # a name too long, a NUL byte
        raise ScenarioError(spec_s, "", f"cannot read file ({getattr(err, 'strerror', None) or err})") from None
    if not exists and builtin.is_name(spec_s):
        known = builtin.builtin_files()
        if spec_s not in known:
            raise ScenarioError(
                spec_s, "", f"no such file and no built-in scenario of that name; built-ins: {', '.join(known)}"
            )
        text = known[spec_s].read_text("utf-8")
        source = spec_s
    else:
        source = spec_s
        if not exists:
            if os.path.lexists(path):  # a symbolic link to nothing, or a loop of them
                raise ScenarioError(source, "", "a broken symbolic link or a loop of symbolic links")
            raise ScenarioError(source, "", "file not found")
        if path.is_dir():
            raise ScenarioError(source, "", "is a directory, expected a scenario file (.toml)")
        raw = read_regular_file(path, source, limit)
        if len(raw) > limit:
            raise ScenarioError(
                source, "", f"file too large for a scenario (more than {limit:,} bytes); expected a TOML file"
            )
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ScenarioError(source, "", "not a text file (expected UTF-8 TOML)") from None
    return text, source


def read_regular_file(path: Path, source: str, limit: int) -> bytes:
    """At most ``limit + 1`` bytes of a regular file; a FIFO, device or socket is refused at once.

    Opened without blocking (a FIFO without a writer would wait forever), then
    checked with ``fstat`` on the open file, so nothing can swap it in between.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        raise ScenarioError(source, "", f"cannot read file ({err.strerror or err})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ScenarioError(
                source, "", "not a regular file (a FIFO, a device or a socket); expected a scenario file (.toml)"
            )
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(limit + 1)
    except OSError as err:
        raise ScenarioError(source, "", f"cannot read file ({err.strerror or err})") from None
    finally:
        os.close(fd)



def parse_toml(text: str, source: str) -> dict[str, Any]:
    """The TOML document ``text`` of the file ``source`` (scenario files, sweep specs).

    Raises
    ------
    ScenarioError
        One line for a syntax error (with line and column), nesting too deep
        or an integer of more than 4300 digits.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(source, "", f"TOML syntax error: {err}") from None
    except RecursionError:
        raise ScenarioError(source, "", "TOML syntax error: arrays or tables nested too deep") from None
    except ValueError as err:  # an integer of more than 4300 digits
        what = "an integer has too many digits" if "digits" in str(err) else str(err)
        raise ScenarioError(source, "", f"TOML syntax error: {what}") from None


def name_of_file(source: str) -> str:
    """The scenario name of a file without a ``name`` key: its file name less ``.toml``."""
    if not source.endswith(".toml"):
        return "scenario"
    stem = Path(source).stem
    try:
        stem.encode("utf-8")
    except UnicodeEncodeError:  # bytes that are not UTF-8 (legal in a Linux file name): no name of a folder out/NAME
        shown = os.fsencode(stem).decode("utf-8", "backslashreplace")
        raise ScenarioError(
            source, "name", f"missing, and the file name '{shown}' is not valid UTF-8, so it cannot name the "
            f"scenario; add name = \"...\" to the file"
        ) from None
    return stem



def read_supervisor(data: Mapping[str, Any], source: str) -> tuple[Mapping[str, Any], tuple[tuple[str, Any], ...]]:
    """``supervisor = "name"`` as it is, or a ``[supervisor]`` table: ``name`` and ``[supervisor.<x>]`` tables.

    Returns the document with ``supervisor`` as its name, and the parameter
    objects of the tables (each read against its class's declaration).
    """
    sup = data.get("supervisor")
    if not isinstance(sup, Mapping):
        return data, ()
    types = params_types()
    allowed = ("name", *types)
    out = []
    for key, value in sup.items():
        if key == "name":
            continue
        if key not in types:
            raise ScenarioError(source, *unknown_key("supervisor", key, allowed))
        cls = types[key]
        out.append((key, _validate(Annotated[cls, table(cls)], value, source, f"supervisor.{key}", toml=True)))
    return {**data, "supervisor": sup.get("name", "proposed")}, tuple(out)



def read_dynamics(data: Mapping[str, Any] | None, source: str) -> Dynamics:
    """The ``[dynamics]`` table (already checked to be a table with a registered ``model``) as a model instance."""
    if data is None:
        return Unicycle()
    name = _dynamics_model(data.get("model", "unicycle"))
    cls: type[Params] = get_dynamics_class(name)
    rest = {k: v for k, v in data.items() if k != "model"}
    fields = tuple(cls.model_fields)
    for k in rest:
        if k not in fields:
            if not fields:
                raise ScenarioError(source, f"dynamics.{k}", f"unknown key: the robot model {name!r} has no parameters")
            raise ScenarioError(source, *unknown_key("dynamics", k, fields))
    dyn: Dynamics = _validate(Annotated[cls, table(cls)], rest, source, "dynamics", toml=True)
    return dyn
