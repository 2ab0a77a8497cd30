"""``groups``: the paper's three-robot groups (Section 6), the four-case scheme inside and between them.

"The platoon of robot can be divided into multiple three-robot groups. Then each of the three-robot groups can
be treated as an individual unit, with control points being its the reference robot. The safety boundary can
be extended from the reference robot so that it covers all three robots in the group; and the same or another
control framework can be applied to avoid collision between groups."

The followers, in priority order, are cut into groups of ``size`` robots (``[supervisor.groups]``); the first
robot of a group is its leader, the group's own reference. With ``reference = "leads"`` (the paper's own
three-robot group: R, F1, F2) the platoon's reference leads the first group, with its first ``size - 1``
followers; with ``"apart"`` it leads none and every group is followers only. The last group may be smaller.

Each step runs the paper's scheme (:class:`~formation.supervisor.proposed.Proposed`) twice:

* **between groups**: on the units, the reference and the group leaders, each a body of radius
  ``D_unit = D + max |place of a member - place of its leader|`` (the largest over the scenario's groups: the
  safety boundary of every unit covers its robots when they are at their places). The leaders VR-track their
  own places relative to the reference and yield to higher-priority units with the cases' thresholds
  ``2(D_unit + d)`` and l-l lengths of ``D_unit``;
* **inside each group**: on the leader and its members, the leader as the reference. A member's place
  relative to its leader is its place relative to the platoon's reference less its leader's
  (``offset_member - offset_leader``, the same place once the leader is at its own), and the leader's
  velocity is its command of this step within the actuator limits (the reference's input for the first group
  under ``"leads"``). Members yield to their leader and to higher-priority members of their group only:
  between groups the units' boundaries keep them apart while they are at their places.

With one group that holds the whole platoon (``size >= N`` and ``"leads"``), or groups of one robot
(``size = 1``, every follower its own unit of radius ``D``), this is ``proposed`` bit for bit. The state is
``proposed``'s (:class:`~formation.supervisor.switching.LLState`) over the whole platoon, with every leader
code a robot of the platoon, so events, figures and wrappers read it as they read ``proposed``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator

from formation.kinematics import Array, IntArray, norm
from formation.plant import Plant
from formation.schema import Count, Params, param
from formation.schema.types import MIN_LENGTH, string
from formation.supervisor.base import NO_LEADER, REF, Mode, register
from formation.supervisor.geometry import Geometry
from formation.supervisor.proposed import Proposed
from formation.supervisor.switching import LLState

__all__ = ["DEFAULT_GROUPS", "Groups", "GroupsParams", "group_members", "group_warnings", "unit_radius"]

_CODES = ("leader1", "leader2", "other")  # LLState's fields that hold robot indices


class GroupsParams(Params):
    """The parameters of ``groups`` (``[supervisor.groups]``)."""

    table: ClassVar[str] = "groups"

    size: Count = param(
        3, "", "Robots per group, its leader included; the followers in priority order fill the groups in turn."
    )
    reference: Annotated[Literal["leads", "apart"], BeforeValidator(string)] = param(
        "leads", "",
        "leads: the platoon's reference leads the first group (the paper's R, F1, F2); apart: it leads none.",
    )


#: ``groups``' parameters by default.
DEFAULT_GROUPS = GroupsParams()


def group_members(n_robots: int, size: int, reference: str = "leads") -> list[list[int]]:
    """The groups of a platoon of ``n_robots`` (reference included): robot indices, each group's leader first.

    >>> group_members(10, 3, "apart")
    [[0], [1, 2, 3], [4, 5, 6], [7, 8, 9]]
    >>> group_members(10, 3, "leads")
    [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
    """
    if reference == "apart":
        rest = list(range(1, n_robots))
        return [[0], *(rest[k:k + size] for k in range(0, len(rest), size))]
    robots = list(range(n_robots))
    return [robots[k:k + size] for k in range(0, n_robots, size)]


def _relative(offset: Array, group: list[int]) -> Array:
    """The places (B, n, 2) of a group's robots relative to its leader (the first; row 0 unused)."""
    rel = offset[:, group]
    return rel if group[0] == 0 else rel - offset[:, group[:1]]


def unit_radius(plant: Plant, groups: list[list[int]]) -> Array:
    """``D_unit`` (B,): ``D`` plus the largest distance of a member's place from its leader's, over the groups."""
    reach = np.zeros(plant.B)
    for group in groups:
        if len(group) > 1:
            reach = np.maximum(reach, norm(_relative(plant.offset, group)[:, 1:]).max(axis=1))
    return np.asarray(plant.D + reach)


@dataclass(frozen=True)
class _Block:
    """Robots that run copies of the scheme together: ``index`` (G, n) into the platoon, each copy's reference
    first (its commands and state are another block's, or the platoon's reference); ``pos`` (N,) every robot's
    column in ``index``; ``D`` (B,) the radius of its bodies (``None``: the plant's ``D``)."""

    index: IntArray
    pos: IntArray
    D: Array | None = None


def _block(rows: list[list[int]], n_robots: int, D: Array | None = None) -> _Block:
    """The block of copies ``rows`` (robot indices, reference first)."""
    index = np.array(rows, dtype=np.int64)
    pos = np.zeros(n_robots, dtype=np.int64)
    for row in index:
        pos[row] = np.arange(len(row))
    return _Block(index, pos, D)


#: A reference's row of the state, as :meth:`LLState.initial` has it.
_REFERENCE_ROW = (("mode", REF), ("leader1", NO_LEADER), ("leader2", NO_LEADER), ("other", -1), ("side", 0.0),
                  ("t_switch", -np.inf), ("l1d", np.nan), ("l2d", np.nan))


def _split(state: LLState, block: _Block) -> LLState:
    """The state of ``block``'s copies (B * G, n): robot codes made local, row 0 a reference's."""
    B = state.mode.shape[0]
    G, n = block.index.shape
    out = {}
    for f in fields(state):
        x = getattr(state, f.name)[:, block.index].reshape(B * G, n)
        out[f.name] = np.where(x >= 0, block.pos[np.maximum(x, 0)], x) if f.name in _CODES else x
    for name, value in _REFERENCE_ROW:
        out[name][:, 0] = value
    return LLState(**out)


def _merge(state: dict[str, Array], sub: LLState, block: _Block) -> None:
    """Write the rows after the first of ``sub`` into the platoon's fields ``state``, robot codes back to the
    platoon's."""
    B = state["mode"].shape[0]
    G, n = block.index.shape
    index = np.broadcast_to(block.index[None], (B, G, n))
    for f in fields(sub):
        x = getattr(sub, f.name).reshape(B, G, n)
        if f.name in _CODES:
            x = np.where(x >= 0, np.take_along_axis(index, np.maximum(x, 0), axis=2), x)
        state[f.name][:, block.index[:, 1:]] = x[:, :, 1:]


def _places(plant: Plant, block: _Block) -> Array:
    """The places (B * G, n, 2) of ``block``'s copies relative to each copy's reference: ``offset -
    offset_reference`` (under the platoon's reference: ``offset``)."""
    G, n = block.index.shape
    lead = block.index[:, 0]
    rel = plant.offset[:, block.index] - np.where(lead[:, None, None] == 0, 0.0, plant.offset[:, lead][:, :, None])
    return np.asarray(rel.reshape(plant.B * G, n, 2))


@register("groups")
class Groups:
    """The platoon in three-robot groups: the four-case scheme between the groups' units and inside each group."""

    params_type: ClassVar[type[GroupsParams]] = GroupsParams
    modes: ClassVar[tuple[Mode, ...]] = Proposed.modes

    def __init__(self, params: GroupsParams = DEFAULT_GROUPS) -> None:
        self.params = params
        self._scheme = Proposed()

    def groups(self, n_robots: int) -> list[list[int]]:
        """The groups of a platoon of ``n_robots`` (:func:`group_members`)."""
        return group_members(n_robots, self.params.size, self.params.reference)

    def init(self, plant: Plant) -> LLState:
        """All followers start under VR tracking."""
        return LLState.initial(plant)

    def blocks(self, plant: Plant) -> list[_Block]:
        """The copies of the scheme a step runs, in order: the units (the reference and the group leaders, bodies
        of radius :func:`unit_radius`), then the groups with members, each led by its leader, batched by size."""
        N = plant.N
        groups = self.groups(N)
        out = []
        if len(groups) > 1:
            out.append(_block([[group[0] for group in groups]], N, unit_radius(plant, groups)))
        led = [group for group in groups if len(group) > 1]
        for n in sorted({len(group) for group in led}, reverse=True):
            out.append(_block([group for group in led if len(group) == n], N))
        return out

    def step(self, t: float, g: Geometry, state: LLState, plant: Plant) -> tuple[Array, LLState]:
        """The units' decision and commands, then each group's, with its leader's command of this step (within the
        actuator limits) as its reference's input."""
        u = g.u_vr.copy()
        new = {f.name: getattr(state, f.name).copy() for f in fields(state)}
        B = plant.B
        for block in self.blocks(plant):
            G, n = block.index.shape
            u_ref = plant.dynamics.clip(u, plant.v_max, plant.omega_max)[:, block.index[:, 0]].reshape(B * G, 2)
            sub = replace(plant.repeat(G), names=tuple(plant.names[i] for i in block.index[0]),
                          q0=plant.q0[:, block.index].reshape(B * G, n, -1), offset=_places(plant, block),
                          D=plant.D.repeat(G) if block.D is None else np.repeat(block.D, G))

            def take(x: Array) -> Array:
                return x[:, block.index].reshape(B * G, n, *x.shape[2:])  # noqa: B023 - used at once

            g_sub = Geometry.of(take(g.q), take(g.u_prev), sub, u_ref=u_ref, offset=sub.offset)
            u_sub, st = self._scheme.step(t, g_sub, _split(state, block), sub)
            u[:, block.index[:, 1:]] = u_sub.reshape(B, G, n, 2)[:, :, 1:]
            _merge(new, st, block)
        return u, LLState(**new)

    @staticmethod
    def refuses(plant: Plant, params: GroupsParams | None = None) -> tuple[str, str] | None:
        """Places that stay (a group's boundary is drawn around them; formation changes move them), and every
        member's place behind its leader's (VR tracking of the leader needs ``l >= MIN_LENGTH`` relative to it)."""
        if plant.formations is not None:
            return "change", "expected no formation changes under groups (a group's boundary covers fixed places)"
        p = params or DEFAULT_GROUPS
        for group in group_members(plant.N, p.size, p.reference):
            if group[0] == 0:
                continue
            rel = _relative(plant.offset, group)[:, 1:, 1].min(axis=0)
            for member, l_rel in zip(group[1:], rel, strict=True):
                if not l_rel >= MIN_LENGTH:
                    m, lead = plant.names[member], plant.names[group[0]]
                    return ("supervisor.groups.size",
                            f"the place of {m} is not behind its group leader {lead}'s (l - l_leader = {l_rel:g} m); "
                            "expected every member behind its leader: reorder the followers or change size")
        return None


def group_warnings(params: GroupsParams, plant: Plant) -> list[str]:
    """Units whose places are within the units' collision threshold ``2(D_unit + d)`` of each other: their
    leaders keep yielding at their own places and never settle there."""
    groups = group_members(plant.N, params.size, params.reference)
    leaders = [group[0] for group in groups]
    place = plant.offset[0].copy()
    place[0] = 0.0
    limit = float(2.0 * (unit_radius(plant.take(0), groups)[0] + plant.d[0]))
    out = []
    for a, i in enumerate(leaders):
        for j in leaders[a + 1:]:
            gap = float(np.hypot(*(place[i] - place[j])))
            if gap <= limit:
                out.append(f"the places of the group leaders {plant.names[i]} and {plant.names[j]} are {gap:.3g} m "
                           f"apart, within the units' threshold 2(D_unit + d) = {limit:.3g} m: they yield to each "
                           "other there; space the groups or make them smaller")
    return out
