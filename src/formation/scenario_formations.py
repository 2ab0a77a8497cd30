"""The rules that tie a scenario's ``[[formation]]`` tables and ``[change]`` table to it.

:func:`validate_formations` raises a one-line
:class:`~formation.schema.ScenarioError` naming the file, the key and what
was expected: a formation name used twice (``[change] initial`` included), a
formation without one place per follower, a change to a formation not
declared. :func:`formations_of` turns the tables into the arrays of
:class:`formation.formation_change.Formations`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from formation.formation_change import Formations
from formation.schema import ScenarioError

if TYPE_CHECKING:
    from formation.scenario import Scenario

__all__ = ["formations_of", "validate_formations"]


def validate_formations(sc: Scenario) -> None:
    """Raise :class:`ScenarioError` on the first problem of ``sc``'s formations (module docstring)."""
    src, ch = sc.source, sc.change
    seen = {ch.initial: "change.initial"}
    M = len(sc.followers)
    for k, f in enumerate(sc.formations):
        if f.name in seen:
            raise ScenarioError(src, f"formation[{k}].name", f"name {f.name!r} is already used by {seen[f.name]}")
        seen[f.name] = f"formation[{k}].name"
        if len(f.offsets) != M:
            raise ScenarioError(src, f"formation[{k}].offsets",
                                f"expected one place [r, l] per follower ({M}), got {len(f.offsets)}")
    names = ", ".join(seen)
    for k, (_, name) in enumerate(ch.at):
        if name not in seen:
            raise ScenarioError(src, "change.at", f"change {k}: no formation named {name!r}; expected one of {names}")
    if ch.narrow and ch.narrow not in seen:
        raise ScenarioError(src, "change.narrow", f"no formation named {ch.narrow!r}; expected one of {names}")


def formations_of(sc: Scenario) -> Formations | None:
    """The scenario's formations and change rule as arrays, ``None`` when it never changes formation."""
    ch = sc.change
    if not ch.at and not ch.narrow:
        return None
    names = (ch.initial, *(f.name for f in sc.formations))
    M = len(sc.followers)
    places = np.array([f.offsets for f in sc.formations], dtype=float).reshape(-1, M, 2)
    return Formations(
        names=names, places=places, at=np.array([t for t, _ in ch.at], dtype=float),
        to=np.array([names.index(n) for _, n in ch.at], dtype=np.int64),
        narrow=names.index(ch.narrow) if ch.narrow else -1, ahead=float(ch.ahead), assign=ch.assign,
    )
