"""Sweep spec files (TOML; format in ``docs/sweeps.md``) and the scenario files of ``formation sweep PATH...``.

:func:`load_sweep_spec` reads a spec into a :class:`~formation.sweep.spec.SweepSpec`;
every problem is one :class:`formation.ScenarioError` line naming the file
and the key. A spec file is at most :data:`MAX_SPEC_BYTES` (checked before
it is parsed), may start with a UTF-8 byte order mark, and is parsed as
scenario files are (:func:`formation.scenario.parse_toml`: nesting too deep or
a huge integer is one line). :func:`is_sweep_spec` tells a spec from a
scenario file and :func:`scenario_paths` expands folders of scenario files.
A spec is a file or the name of a built-in spec (:func:`builtin_sweeps`,
shipped in ``formation/scenarios/sweeps/``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

from formation import scenarios as builtin
from formation.params import Gains
from formation.scenario import Scenario, ScenarioError, load_scenario, parse_toml
from formation.scenario_files import read_supervisor
from formation.schema.reader import Reader
from formation.sweep.field import FieldDraw
from formation.sweep.levels import LEVEL_TABLES, Level, plain_values
from formation.sweep.spec import Draw, SweepSpec

__all__ = ["MAX_SPEC_BYTES", "builtin_sweeps", "is_sweep_spec", "load_sweep_spec", "read_toml", "scenario_paths"]

#: Largest sweep spec file read [bytes]; a larger file is refused before it is parsed.
MAX_SPEC_BYTES = 1_000_000

#: How much of a larger file is looked at to tell a spec from a scenario file [bytes].
_SNIFF_BYTES = 65_536

_SPEC_KEYS = ("scenario", "trials", "seed", "supervisors", "chunk", "duration", "dt", "gains", "supervisor", "draw")
_DRAW_KEYS = ("radius", "heading", "offsets", "vr", "ll", "levels", "obstacles", "around")
#: The keys of ``[draw.obstacles]`` (:class:`~formation.sweep.field.FieldDraw`): ranges, then counts, then distances.
_FIELD_KEYS = {"area": (4, "a box [x0, y0, x1, y1]"), "radius": (2, "a range [min, max]"),
               "size": (2, "a range [min, max]")}
_FIELD_COUNTS = ("circles", "polygons", "sides", "share")
_FIELD_DISTANCES = ("clearance", "spacing")
#: Tables only scenario files have: a document with one of them is a scenario file, whatever else it sets.
_SCENARIO_TABLES = ("robot", "sim", "reference", "follower")


def builtin_sweeps() -> dict[str, str]:
    """Built-in sweep spec names (``formation sweep NAME``) and their one-line descriptions."""
    return builtin.descriptions(builtin.SWEEPS)


def _builtin_text(path: str | os.PathLike[str]) -> str | None:
    """The text of the built-in spec named ``path`` (a name, not a file that exists), else ``None``."""
    name = str(path)
    if not builtin.is_name(name):
        return None
    try:
        if Path(name).exists():
            return None
    except (OSError, ValueError):  # a name too long, a NUL byte: not a built-in either
        return None
    entry = builtin.builtin_files(builtin.SWEEPS).get(name)
    return None if entry is None else entry.read_text(encoding="utf-8")


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The TOML document of the sweep spec ``path`` (a UTF-8 byte order mark is skipped).

    Raises
    ------
    formation.ScenarioError
        One line: the file is missing, a folder, not a regular file, larger
        than :data:`MAX_SPEC_BYTES`, not UTF-8 or not TOML (syntax, nesting
        too deep, an integer of more than 4300 digits).
    """
    source = str(path)
    p = Path(path)
    if not p.is_file():
        what = ("is a directory, expected a sweep spec (.toml)" if p.is_dir()
                else "not a regular file, expected a sweep spec (.toml)" if p.exists() else "file not found")
        raise ScenarioError(source, "", what)
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_SPEC_BYTES + 1)
    except OSError as err:
        raise ScenarioError(source, "", f"cannot read file ({err.strerror or err})") from None
    if len(raw) > MAX_SPEC_BYTES:
        raise ScenarioError(source, "", f"file too large for a sweep spec (more than {MAX_SPEC_BYTES:,} bytes)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ScenarioError(source, "", "not a text file (expected UTF-8 TOML)") from None
    return parse_toml(text, source)


#: A line setting a top-level key only sweep specs have (before any [table] header).
_SPEC_LINE = re.compile(rb"^[ \t]*(scenario|trials|seed|supervisors|chunk|duration|dt|draw)[ \t]*=", re.MULTILINE)


def is_sweep_spec(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a TOML file with a top-level key only sweep specs have (``trials``, ``scenario``, ...).

    Scenario files have none of them (their name key is ``name``), so a
    spec with a typo or a missing key is still read, and reported, as a spec;
    a document with a scenario file's tables (``[robot]``, ``[sim]``,
    ``[reference]``, ``[[follower]]``) is a scenario file, a stray key and all.
    A file larger than :data:`MAX_SPEC_BYTES` is a spec (to be refused as
    too large) when its first lines set such a key before any table.
    """
    p = Path(path)
    if _builtin_text(path) is not None:
        return True
    try:
        if not p.is_file():
            return False
        if p.stat().st_size > MAX_SPEC_BYTES:
            with p.open("rb") as fh:
                head = fh.read(_SNIFF_BYTES).removeprefix(b"\xef\xbb\xbf")
            head = re.split(rb"^[ \t]*\[", head, maxsplit=1, flags=re.MULTILINE)[0]
            return _SPEC_LINE.search(head) is not None
        data = read_toml(path)
    except (ScenarioError, OSError):
        return False
    if any(k in data for k in _SCENARIO_TABLES):  # a scenario file with a stray key: read and reported as one
        return False
    return any(k in data for k in _SPEC_KEYS if k not in ("gains", "supervisor"))  # scenario files have those


def _read_supervisor_tables(rd: Reader, data: Any) -> tuple[tuple[str, Any], ...]:
    """The ``[supervisor.<name>]`` tables of a spec (as a scenario file's; errors named ``supervisor.<name>.KEY``).

    A spec names its supervisors in ``supervisors``, so ``supervisor.name``
    is refused.
    """
    if not isinstance(data, dict):
        raise rd.fail("supervisor", "expected parameter tables ([supervisor.cbf], [supervisor.orca], ...)")
    if "name" in data:
        raise rd.fail("supervisor.name", "a sweep spec names its supervisors in supervisors = [...]")
    return read_supervisor({"supervisor": data}, rd.source)[1]


def _read_levels(rd: Reader, data: Any, base: Scenario) -> tuple[Level, ...]:
    """``[[draw.levels]]``: each a ``name`` and tables put over the base's (errors ``draw.levels[K].TABLE.KEY``)."""
    if not isinstance(data, list) or not data:
        raise rd.fail("draw.levels", "expected a non-empty list of level tables ([[draw.levels]] with [noise], "
                      "[disturbance], [comm] or [control] keys)")
    out = []
    for k, item in enumerate(data):
        key = f"draw.levels[{k}]"
        tbl = rd.table(item, key, ("name", *LEVEL_TABLES))
        tables = {}
        for name, cls in LEVEL_TABLES.items():
            if name in tbl:
                given = rd.table(tbl[name], f"{key}.{name}", tuple(cls.model_fields))
                merged = {**getattr(base, name).as_dict(), **given}
                tables[name] = rd.params(plain_values(merged), f"{key}.{name}", cls)
        out.append(Level(name=rd.string(tbl["name"], f"{key}.name") if "name" in tbl else "", **tables))
    return tuple(out)


def _read_field(rd: Reader, data: Any) -> FieldDraw:
    """``[draw.obstacles]``: an obstacle field (errors ``draw.obstacles.KEY``)."""
    tbl = rd.table(data, "draw.obstacles", (*_FIELD_KEYS, *_FIELD_COUNTS, *_FIELD_DISTANCES))
    if "area" not in tbl:
        raise rd.fail("draw.obstacles.area", "missing required key (the box [x0, y0, x1, y1] of the centres)")
    kw: dict[str, Any] = {}
    for key, (n, what) in _FIELD_KEYS.items():
        if key in tbl:
            kw[key] = rd.vector(tbl[key], f"draw.obstacles.{key}", n, what)
    for key in _FIELD_COUNTS:
        if key in tbl:
            kw[key] = rd.integer(tbl[key], f"draw.obstacles.{key}")
    for key in _FIELD_DISTANCES:
        if key in tbl:
            kw[key] = rd.number(tbl[key], f"draw.obstacles.{key}")
    try:
        return FieldDraw(**kw)
    except ValueError as err:
        key, _, msg = str(err).partition(": ")
        raise rd.fail(f"draw.obstacles.{key}", msg) from None


def _read_draw(rd: Reader, data: Any, base: Scenario) -> Draw:
    """The ``[draw]`` table; its errors are named ``draw.KEY``."""
    tbl = rd.table(data, "draw", _DRAW_KEYS)
    kw: dict[str, Any] = {}
    if "levels" in tbl:
        kw["levels"] = _read_levels(rd, tbl["levels"], base)
    if "obstacles" in tbl:
        kw["obstacles"] = _read_field(rd, tbl["obstacles"])
    if "around" in tbl:
        kw["around"] = rd.string(tbl["around"], "draw.around")
    for key, what in (("radius", "an annulus [min, max]"), ("heading", "a range [min, max]"),
                      ("vr", "a gain range [min, max]"), ("ll", "a gain range [min, max]")):
        if key in tbl:
            kw[key] = rd.vector(tbl[key], f"draw.{key}", 2, what)
    if "offsets" in tbl:
        sets = tbl["offsets"]
        if not isinstance(sets, list) or not sets:
            raise rd.fail("draw.offsets", "expected a non-empty list of offset sets [[r1, l1], [r2, l2], ...]")
        groups = []
        for k, group in enumerate(sets):
            if not isinstance(group, list) or not group:
                raise rd.fail(f"draw.offsets[{k}]", "expected a list of [r, l] pairs, one per follower")
            groups.append(tuple(rd.vector(o, f"draw.offsets[{k}][{i}]", 2, "clearances [r, l]")
                                for i, o in enumerate(group)))
        kw["offsets"] = tuple(groups)
    try:
        return Draw(**kw)
    except ValueError as err:
        key, _, msg = str(err).partition(": ")
        raise rd.fail(f"draw.{key}", msg) from None


def load_sweep_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read a sweep spec file (TOML; format in ``docs/sweeps.md``).

    ``path`` is a file or the name of a built-in spec (:func:`builtin_sweeps`).
    ``scenario`` is a built-in name or a scenario file, relative to the spec's
    folder (a built-in spec names a built-in scenario); ``duration`` and ``dt`` optionally override the scenario's; the
    optional ``[gains]`` table overrides its gains; the optional
    ``[supervisor.<name>]`` tables (``[supervisor.cbf]``, ...) set the
    parameters of those supervisors, over the scenario's own tables of the
    same names; the optional ``[draw]``
    table is a :class:`~formation.sweep.spec.Draw`.

    Parameters
    ----------
    path : path or str
        The spec file, or a built-in spec's name (``paper-10k``).

    Returns
    -------
    SweepSpec

    Raises
    ------
    formation.ScenarioError
        One line naming the file, the key and what was expected.
    """
    source = str(path)
    p = Path(path)
    text = _builtin_text(path)
    data = read_toml(p) if text is None else parse_toml(text, source)
    rd = Reader(source)
    for key in _DRAW_KEYS:
        if key in data and key not in _SPEC_KEYS:
            raise rd.fail(key, f"unknown key at the top level; it belongs in the [draw] table (draw.{key})")
    top = rd.table(data, "", _SPEC_KEYS)
    for key in ("scenario", "trials", "seed"):
        if key not in top:
            raise rd.fail(key, "missing required key")
    name = rd.string(top["scenario"], "scenario")
    local = p.parent / name
    base = load_scenario(local if text is None and local.is_file() else name)
    overrides = {k: rd.number(top[k], k) for k in ("duration", "dt") if k in top}
    try:
        if overrides:
            base = base.with_options(dt=overrides.get("dt"), duration=overrides.get("duration"))
        if "gains" in top:
            base = replace(base, gains=rd.params(top["gains"], "gains", Gains))
        if "supervisor" in top:
            tables = dict(base.supervisor_params) | dict(_read_supervisor_tables(rd, top["supervisor"]))
            base = replace(base, supervisor_params=tuple(tables.items()))
    except ScenarioError as err:  # the scenario's own rules (e.g. gain x dt < 2), named as spec keys
        raise ScenarioError(source, err.key.removeprefix("sim."), err.message) from None
    kw: dict[str, Any] = {"trials": rd.integer(top["trials"], "trials"), "seed": rd.integer(top["seed"], "seed")}
    if "chunk" in top:
        kw["chunk"] = rd.integer(top["chunk"], "chunk")
    if "draw" in top:
        kw["draw"] = _read_draw(rd, top["draw"], base)
    if "supervisors" in top:
        sups = top["supervisors"]
        if not isinstance(sups, list):
            raise rd.fail("supervisors", "expected a list of supervisor names")
        kw["supervisors"] = tuple(rd.string(s, f"supervisors[{i}]") for i, s in enumerate(sups))
    try:
        return SweepSpec(base, **kw)
    except ValueError as err:
        key, _, msg = str(err).partition(": ")
        raise ScenarioError(source, key, msg) from None


def scenario_paths(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Scenario files of ``paths``: files and built-in scenario names as given, folders as their ``*.toml`` (sorted).

    Raises
    ------
    formation.ScenarioError
        On a folder without ``.toml`` files, or a name that is neither a
        file, a built-in scenario nor (alone) a built-in sweep spec.
    """
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in p.glob("*.toml") if q.is_file())
            if not found:
                raise ScenarioError(str(p), "", "folder holds no scenario files (*.toml)")
            out.extend(found)
        else:
            _check_name(str(raw))
            out.append(p)
    return out


def _check_name(name: str) -> None:
    """Refuse a name that is no file, no built-in scenario and no built-in sweep spec, listing both kinds."""
    try:
        if not builtin.is_name(name) or Path(name).exists():
            return
        if name in builtin.builtin_files() or name in builtin.builtin_files(builtin.SWEEPS):
            return  # a spec among other paths is refused by its caller (give one spec alone)
    except (OSError, ValueError):
        return  # load_scenario says what is wrong with such a path
    raise ScenarioError(
        name, "", f"no such file, built-in sweep spec or built-in scenario of that name; sweep specs: "
        f"{', '.join(builtin.builtin_files(builtin.SWEEPS))}; scenarios: {', '.join(builtin.builtin_files())} "
        "(formation scenarios lists them)",
    )
