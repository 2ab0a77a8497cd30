"""The scenarios and sweep specs that ship with the package, run by name.

``formation/scenarios/NAME.toml`` are the built-in scenarios (``formation run
NAME``, :func:`formation.load_scenario`), ``formation/scenarios/sweeps/NAME.toml``
the built-in sweep specs (``formation sweep NAME``,
:func:`formation.load_sweep_spec`); ``formation scenarios`` lists both. The
first line of each file, a comment, is its one-line description. A built-in
sweep spec names its base scenario by its built-in name.
"""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable

__all__ = ["SWEEPS", "builtin_files", "descriptions", "is_name"]

#: The folder of the built-in sweep specs, under this package.
SWEEPS = "sweeps"


def builtin_files(folder: str = "") -> dict[str, Traversable]:
    """The TOML files shipped in this package (``folder``: ``""`` the scenarios, :data:`SWEEPS` the sweep specs).

    Returns
    -------
    dict of str to Traversable
        By name (the file name without ``.toml``), sorted.
    """
    root = resources.files(__name__)
    if folder:
        root = root.joinpath(folder)
    entries = {e.name[: -len(".toml")]: e for e in root.iterdir() if e.name.endswith(".toml") and e.is_file()}
    return dict(sorted(entries.items()))


def descriptions(folder: str = "") -> dict[str, str]:
    """Names and one-line descriptions (the first comment line) of the files of :func:`builtin_files`."""
    out = {}
    for name, entry in builtin_files(folder).items():
        lines = entry.read_text(encoding="utf-8").splitlines()
        out[name] = lines[0].lstrip("#").strip() if lines else ""
    return out


def is_name(spec: str) -> bool:
    """Whether ``spec`` reads as a built-in name rather than a path (no ``.toml`` suffix, no folder separator).

    A file of that name in the working folder is still a file: callers check that first.
    """
    return bool(spec.strip()) and not spec.endswith(".toml") and "/" not in spec and "\\" not in spec
