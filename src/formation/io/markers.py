"""The ``.formation.json`` marker: how the tool tells the folders and files it wrote from a user's.

Every folder the tool creates carries a marker (``docs/outputs.md``,
principle 1): the kind of folder (``run``, ``sweep``, ``report`` or
``staging``), a random id and the ``files`` the tool wrote there (a run's
marker always lists them; :func:`record_files` adds what ``plot``,
``animate`` and ``report`` write later). :func:`read_marker` accepts only a
marker of exactly that shape, parsed strictly, so a damaged or hand-made one
marks nothing. :func:`check_replaceable` and :func:`write_owned_files` are
the rule for files written into a folder the user may share: a new file may
be created, an existing one is replaced only if it is a regular file the
folder's marker lists.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import stat
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from formation.io.files import write_file_atomic, write_files_atomic

__all__ = [
    "KINDS",
    "MARKER",
    "OutputError",
    "check_replaceable",
    "read_marker",
    "record_files",
    "write_marker",
    "write_owned_files",
]


class OutputError(OSError):
    """The output folder cannot be written (one line for the user)."""


#: The marker file of every folder the tool creates.
MARKER = ".formation.json"
#: The kinds of folder a marker names.
KINDS = ("run", "sweep", "report", "staging")
_MARKER_TAG = "formation output folder"
_MARKER_MAX_BYTES = 1 << 20
_ID = re.compile(r"[0-9a-f]{32}")


def write_marker(folder: str | Path, kind: str, *, files: Iterable[str] | None = None, **extra: Any) -> dict[str, Any]:
    """Write ``folder/.formation.json`` (atomically): ``kind``, a new random id, ``files`` and ``extra``; return it."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    marker: dict[str, Any] = {"formation": _MARKER_TAG, "kind": kind, "id": secrets.token_hex(16)}
    if files is not None:
        marker["files"] = sorted(set(files) - {MARKER})
    marker.update(extra)
    _write_json(Path(folder) / MARKER, marker)
    return marker


def _write_json(path: Path, data: dict[str, Any]) -> None:
    # ASCII: a name that is not UTF-8 (surrogate escapes of its bytes) is kept as a \udcXX escape
    text = json.dumps(data, indent=1, ensure_ascii=True, allow_nan=False) + "\n"
    write_file_atomic(path, lambda tmp: Path(tmp).write_text(text, encoding="ascii"))


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj = dict(pairs)
    if len(obj) != len(pairs):
        raise ValueError("a key repeats")
    return obj


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def _plain_names(files: Any) -> bool:
    """Whether ``files`` is a list of distinct names of entries of one folder."""
    return (
        isinstance(files, list)
        and all(isinstance(f, str) and f not in ("", ".", "..", MARKER) and "/" not in f and "\0" not in f
                for f in files)
        and len(set(files)) == len(files)
    )


def read_marker(folder: str | Path) -> dict[str, Any] | None:
    """The marker of ``folder`` if it holds a valid one (a regular file the tool wrote), else None.

    Valid: a small regular file (not a symlink) holding strict JSON (no
    repeated keys, no ``NaN`` or ``Infinity``): an object with the tool's
    tag, a known ``kind`` and a 32-hex-digit ``id``; ``files`` a list of
    distinct plain names, required for a run (a run folder is replaced only
    if everything in it is listed).
    """
    path = Path(folder) / MARKER
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MARKER_MAX_BYTES:
            return None
        data = json.loads(
            path.read_bytes().decode("utf-8"), object_pairs_hook=_unique_keys, parse_constant=_no_constant
        )
    except (OSError, ValueError, RecursionError):
        return None
    if not (
        isinstance(data, dict)
        and data.get("formation") == _MARKER_TAG
        and data.get("kind") in KINDS
        and isinstance(data.get("id"), str)
        and _ID.fullmatch(data["id"])
    ):
        return None
    if ("files" in data or data["kind"] == "run") and not _plain_names(data.get("files")):
        return None
    return data


def record_files(folder: str | Path, *names: str) -> bool:
    """Add ``names`` to the files listed by the marker of ``folder`` (a run's, a sweep's or a report's).

    Returns False (and writes nothing) when ``folder`` has no such marker;
    raises OSError when the marker cannot be written.
    """
    marker = read_marker(folder)
    if marker is None or marker["kind"] == "staging":
        return False
    listed = set(marker.get("files") or ())
    if set(names) <= listed:
        return True
    marker["files"] = sorted(listed | set(names))
    _write_json(Path(folder) / MARKER, marker)
    return True


def check_replaceable(
    folder: str | os.PathLike[str], names: Iterable[str], *, kinds: tuple[str, ...] = ()
) -> dict[str, Any] | None:
    """Raise :class:`OutputError` unless the tool may write each of ``names`` into ``folder``; its marker.

    A name that does not exist may be created; one that exists may be
    replaced only if it is a regular file (not a folder, a link or a device)
    that the marker of ``folder`` lists. With ``kinds``, ``folder`` must also
    hold a marker of one of them.
    """
    folder = Path(folder)
    marker = read_marker(folder)
    if kinds and (marker is None or marker["kind"] not in kinds):
        what = kinds[0]
        raise OutputError(
            f"{folder}: is not the output folder of a {what} (no {MARKER} marker of a {what}); "
            f"nothing is written into it"
        )
    listed = set(marker.get("files") or ()) if marker is not None and marker["kind"] != "staging" else set()
    for name in names:
        path = folder / name
        try:
            st = os.lstat(path)
        except (FileNotFoundError, NotADirectoryError):
            continue  # new (a folder that is not one is reported by whoever reads or writes it)
        except OSError as err:
            raise OutputError(f"{folder}: cannot read the existing folder ({err.strerror or err})") from None
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(
                f"{path}: exists and is not a file formation wrote (a folder, a link or another kind of file); "
                f"move it or choose another name"
            )
        if name not in listed:
            raise OutputError(
                f"{path}: exists and formation did not write it (no {MARKER} marker of its folder lists it); "
                f"move it or choose another name"
            )
    return marker


def write_owned_files(
    folder: str | os.PathLike[str], files: dict[str, Callable[[str], object]], *, suffix: str = ""
) -> list[Path]:
    """:func:`formation.io.files.write_files_atomic` under the rule of :func:`check_replaceable`.

    Checked before anything is written and again once every file is written;
    then the files are renamed into place, then their names are recorded in
    the folder's marker (if it has one): a marker never lists a name before
    the tool's file is there (a failure in between leaves a file of the tool
    unlisted, which is only ever refused, never a user's file taken for the
    tool's). Raises :class:`OutputError` (nothing written) for a file the
    tool may not replace, OSError when writing fails.
    """
    folder = Path(folder)
    check_replaceable(folder, files)
    return write_files_atomic(
        folder, files, suffix=suffix,
        before_replace=lambda: check_replaceable(folder, files),  # nothing appeared there meanwhile
        after_replace=lambda: record_files(folder, *files),
    )
