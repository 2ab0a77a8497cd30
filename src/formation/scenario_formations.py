"""The rules that tie a scenario's ``[[formation]]`` tables and ``[change]`` table to it.

:func:`validate_formations` raises a one-line
:class:`~formation.schema.ScenarioError` naming the file, the key and what
was expected: a formation name used twice (``[change] initial`` included) or
a robot's or an obstacle's, a formation without one place per follower, a
change to a formation not declared, two changes on one step. :func:`formations_of` turns the tables into the arrays of
:class:`formation.formation_change.Formations`.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from formation.formation_change import Formations
from formation.reference_path import change_steps, waypoint_passes
from formation.schema import ScenarioError

if TYPE_CHECKING:
    from formation.scenario import Scenario

__all__ = ["formations_of", "validate_formations"]


def validate_formations(sc: Scenario) -> None:
    """Raise :class:`ScenarioError` on the first problem of ``sc``'s formations (module docstring)."""
    src, ch = sc.source, sc.change
    if not sc.formations and ch == type(ch)():
        return  # no formation, no rule: nothing to tie
    taken = {n: "a robot's name" for n in sc.names} | {n: "an obstacle's name" for n in sc.obstacle_names}
    for key, name in (("change.initial", ch.initial), *((f"formation[{k}].name", f.name)
                                                         for k, f in enumerate(sc.formations))):
        if name in taken:  # events.csv's column other names robots, obstacles and formations
            raise ScenarioError(src, key, f"name {name!r} is already {taken[name]} (events name both in one "
                                "column); expected another name")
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
    for k, (w, name) in enumerate(ch.at_waypoint):
        if name not in seen:
            raise ScenarioError(src, "change.at_waypoint", f"change {k}: no formation named {name!r}; expected one "
                                f"of {names}")
        if w >= len(sc.reference.waypoints):
            have = len(sc.reference.waypoints)
            raise ScenarioError(src, "change.at_waypoint", f"change {k}: no waypoint {w}: the reference has "
                                f"{have} ([reference] waypoints, numbered from 0)")
    steps = change_steps([t for t, _ in ch.at], sc.sim.dt)
    for k in range(1, len(steps)):
        if steps[k] == steps[k - 1]:
            raise ScenarioError(src, "change.at", f"changes {k - 1} and {k} (t = {ch.at[k - 1][0]:g} and "
                                f"{ch.at[k][0]:g} s) fall on one step (dt = {sc.sim.dt:g} s): the first would "
                                "never be taken; expected times at least a step apart")
    timed = _timed(sc)
    for (k0, _), (k1, _) in itertools.pairwise(timed):
        if k0 == k1:
            raise ScenarioError(src, "change.at_waypoint", f"two changes fall on step {k0} (t = {k0 * sc.sim.dt:g} "
                                "s): a change at a waypoint and another; expected one change a step")


def _timed(sc: Scenario) -> list[tuple[int, str]]:
    """Every change of the base formation, at times and at waypoints, as ``(step, name)`` in step order."""
    ch, dt = sc.change, sc.sim.dt
    out = [(int(k), n) for k, (_, n) in zip(change_steps([t for t, _ in ch.at], dt), ch.at, strict=True)]
    if ch.at_waypoint:
        ref = sc.reference
        passes = waypoint_passes(ref.pose, ref.velocity[0], ref.waypoints, ref.turn_radius, dt)
        out += [(int(passes[w]), n) for w, n in ch.at_waypoint]
    return sorted(out, key=lambda x: x[0])


def formations_of(sc: Scenario) -> Formations | None:
    """The scenario's formations and change rule as arrays, ``None`` when it never changes formation."""
    ch = sc.change
    if not ch.at and not ch.at_waypoint and not ch.narrow:
        return None
    names = (ch.initial, *(f.name for f in sc.formations))
    M = len(sc.followers)
    places = np.array([f.offsets for f in sc.formations], dtype=float).reshape(-1, M, 2)
    timed = _timed(sc)
    return Formations(
        names=names, places=places, at=np.array([k * sc.sim.dt for k, _ in timed], dtype=float),
        to=np.array([names.index(n) for _, n in timed], dtype=np.int64),
        narrow=names.index(ch.narrow) if ch.narrow else -1, ahead=float(ch.ahead), assign=ch.assign,
    )
