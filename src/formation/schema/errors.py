"""The error users see and the wording of its messages.

:class:`ScenarioError` is the one-line ``FILE: KEY: what was expected`` of a
scenario that cannot be used; :func:`one_line` keeps any text on one line,
:func:`kind` says what a wrong value is (``a string ('3')``), :func:`invalid`
wraps a finished message as a pydantic error and :func:`unknown_key` words
an unknown key with its "did you mean". The lowest layer of
:mod:`formation.schema`: it imports nothing else of the package.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic_core import PydanticCustomError

__all__ = ["ScenarioError", "invalid", "kind", "one_line", "unknown_key"]


def one_line(text: str) -> str:
    """``text`` with every non-printable character (newline, tab, NUL ...) escaped; a byte of a file name that
    is not UTF-8 (a surrogate escape, U+DC80-U+DCFF) as ``\\xNN``, as the command line shows paths."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else f"\\x{ord(c) - 0xDC00:02x}" if 0xDC80 <= ord(c) <= 0xDCFF
                   else repr(c)[1:-1] for c in text)


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str(err)`` is one line for the user.

    Attributes
    ----------
    source : str
        The file (or built-in name) the scenario came from.
    key : str
        The key path, e.g. ``follower[1].offset`` (empty for file-level problems).
    message : str
        What was expected.
    """

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        self.message = message
        where = f"{source}: {key}: " if key else f"{source}: "
        super().__init__(one_line(where + message))


def kind(value: Any) -> str:
    """What ``value`` is, for a message: ``a string ('3')``, ``a list of 2``, ``a table``."""
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string ({value!r})" if len(value) < 40 else "a string"
    if isinstance(value, int | float):
        text = str(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
        return f"a number ({text})"
    if isinstance(value, tuple):
        return f"a tuple of {len(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


def invalid(message: str) -> PydanticCustomError:
    """A validation error whose text is ``message`` as it is (no ``{}`` formatting of it)."""
    return PydanticCustomError("formation", "{message}", {"message": message})


def unknown_key(key: str, name: Any, allowed: Sequence[str]) -> tuple[str, str]:
    """Key path and message of an unknown key ``name`` in the table at ``key``, with a "did you mean"."""
    hint = difflib.get_close_matches(str(name)[:100], list(allowed), n=1)
    more = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(allowed)}"
    shown = str(name) if len(str(name)) <= 60 else str(name)[:60] + "..."
    message = f"unknown key{more}"
    return (f"{key}.{shown}" if key else shown), message


def _g(x: Any) -> str:
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x) if abs(x) < 10**16 else f"{float(x):g}" if abs(x) < 10**300 else "a huge integer"
    return f"{x:g}" if isinstance(x, float) else str(x)
