"""``groups``: the paper's three-robot groups (Section 6), the four-case scheme inside and between them.

"[T]he platoon of robot can be divided into multiple three-robot groups. Then each of the three-robot groups can
be treated as an individual unit, with control points being its the reference robot. The safety boundary can
be extended from the reference robot so that it covers all three robots in the group; and the same or another
control framework can be applied to avoid collision between groups in a obstacle-free environment."

The followers, in priority order, are cut into groups of ``size`` robots (``[supervisor.groups]``); the first
robot of a group is its leader, the group's own reference. With ``reference = "leads"`` (the paper's own
three-robot group: R, F1, F2) the platoon's reference leads the first group, with its first ``size - 1``
followers; with ``"apart"`` it leads none and every group is followers only. The last group may be smaller.

Each step runs the paper's scheme (:class:`~formation.supervisor.proposed.Proposed`) twice:

* **between groups**: on the units, the reference and the group leaders, each a body of radius
  ``D_unit = D + max |place of a member - place of its leader|`` (the largest over the scenario's groups: the
  safety boundary of every unit covers its robots when they are at their places). The leaders VR-track their
  own places relative to the reference and yield to higher-priority units with the cases' thresholds
  ``2(D_unit + d)`` and the l-l safety length ``2(D_unit + d) + D_unit + delta``;
* **inside each group**: on the leader and its members, the leader as the reference. A member's place
  relative to its leader is its place relative to the platoon's reference less its leader's
  (``offset_member - offset_leader``, the same place once the leader is at its own), and the leader's
  velocity is its command of this step within the actuator limits (the reference's input for the first group
  under ``"leads"``). Members yield to their leader and to the higher-priority members of their group; with
  ``members_see = "above"`` (the default) also to every robot above them in the priority order, the platoon's
  reference and the robots of the groups before theirs, as robots of higher priority (cases 2 and 3), as one
  chain would; with ``"group"`` to their group only, and between groups the units' boundaries alone act (they
  cover a member only while it is at its place).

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
from formation.supervisor.base import NO_LEADER, REF, VR, Mode, register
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
    members_see: Annotated[Literal["above", "group"], BeforeValidator(string)] = param(
        "above", "",
        "above: members also yield to every robot above them in priority (the reference, the groups before "
        "theirs), as in one chain; group: to their leader and group only (the units' boundaries alone between "
        "groups).",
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
    first; the copy's own robots from column ``first`` (the columns before it, the reference and the robots only
    seen, are another block's); ``pos`` (N,) every robot's column in ``index``; ``D`` (B,) the radius of its
    bodies (``None``: the plant's ``D``)."""

    index: IntArray
    first: int
    pos: IntArray
    D: Array | None = None


def _block(rows: list[list[int]], first: int, n_robots: int, D: Array | None = None) -> _Block:
    """The block of copies ``rows`` (robot indices, reference first, own robots from column ``first``)."""
    index = np.array(rows, dtype=np.int64)
    pos = np.zeros(n_robots, dtype=np.int64)
    for row in index:
        pos[row] = np.arange(len(row))
    return _Block(index, first, pos, D)


#: A row of the state as :meth:`LLState.initial` has it (``mode``: ``REF`` in row 0, ``VR`` in the others).
_FRESH_ROW = (("mode", VR), ("leader1", NO_LEADER), ("leader2", NO_LEADER), ("other", -1), ("side", 0.0),
              ("t_switch", -np.inf), ("l1d", np.nan), ("l2d", np.nan))


def _split(state: LLState, block: _Block) -> LLState:
    """The state of ``block``'s copies (B * G, n): robot codes made local; row 0 a reference's, the rows only
    seen fresh (their decisions are not kept)."""
    B = state.mode.shape[0]
    G, n = block.index.shape
    out = {}
    for f in fields(state):
        x = getattr(state, f.name)[:, block.index].reshape(B * G, n)
        out[f.name] = np.where(x >= 0, block.pos[np.maximum(x, 0)], x) if f.name in _CODES else x
    for name, value in _FRESH_ROW:
        out[name][:, :block.first] = value
    out["mode"][:, 0] = REF
    return LLState(**out)


def _merge(state: dict[str, Array], sub: LLState, block: _Block) -> None:
    """Write the own rows of ``sub`` (from column ``block.first``) into the platoon's fields ``state``, robot
    codes back to the platoon's."""
    B = state["mode"].shape[0]
    G, n = block.index.shape
    index = np.broadcast_to(block.index[None], (B, G, n))
    for f in fields(sub):
        x = getattr(sub, f.name).reshape(B, G, n)
        if f.name in _CODES:
            x = np.where(x >= 0, np.take_along_axis(index, np.maximum(x, 0), axis=2), x)
        state[f.name][:, block.index[:, block.first:]] = x[:, :, block.first:]


def _places(plant: Plant, block: _Block) -> Array:
    """The places (B * G, n, 2) of ``block``'s copies relative to each copy's reference: ``offset -
    offset_reference`` (under the platoon's reference: ``offset``); a robot only seen gets ``(0, 1)``, a place VR
    tracking can compute (its commands are another block's)."""
    G, n = block.index.shape
    lead = block.index[:, 0]
    rel = plant.offset[:, block.index] - np.where(lead[:, None, None] == 0, 0.0, plant.offset[:, lead][:, :, None])
    rel[:, :, 1:block.first] = (0.0, 1.0)
    return np.asarray(rel.reshape(plant.B * G, n, 2))


@register("groups")
class Groups:
    """The platoon in three-robot groups: the four-case scheme between the groups' units and inside each group."""

    params_type: ClassVar[type[GroupsParams]] = GroupsParams
    modes: ClassVar[tuple[Mode, ...]] = Proposed.modes

    def __init__(self, params: GroupsParams = DEFAULT_GROUPS) -> None:
        if not isinstance(params, GroupsParams):
            raise TypeError(f"Groups: params must be GroupsParams, got {type(params).__name__}")
        self.params = params
        self._scheme = Proposed()

    def groups(self, n_robots: int) -> list[list[int]]:
        """The groups of a platoon of ``n_robots`` (:func:`group_members`)."""
        return group_members(n_robots, self.params.size, self.params.reference)

    def init(self, plant: Plant) -> LLState:
        """All followers start under VR tracking.

        Raises
        ------
        ValueError
            One line, for a plant :meth:`refuses` (scenario files are refused with it before they run).
        """
        problem = self.refuses(plant, self.params)
        if problem is not None:
            raise ValueError(f"supervisor 'groups': {problem[0]}: {problem[1]}")
        return LLState.initial(plant)

    def blocks(self, plant: Plant) -> list[_Block]:
        """The copies of the scheme a step runs, in order: the units (the reference and the group leaders, bodies
        of radius :func:`unit_radius`), then the groups with members, each led by its leader and batched by size;
        with ``members_see = "above"`` a group sees every robot above its members (one copy per group)."""
        N = plant.N
        groups = self.groups(N)
        out = []
        if len(groups) > 1:
            out.append(_block([[group[0] for group in groups]], 1, N, unit_radius(plant, groups)))
        if len(groups[0]) > 1:  # led by the platoon's reference
            out.append(_block([groups[0]], 1, N))
        led = [group for group in groups[1:] if len(group) > 1]
        if self.params.members_see == "group":
            for n in sorted({len(group) for group in led}, reverse=True):
                out.append(_block([group for group in led if len(group) == n], 1, N))
            return out
        for group in led:  # "above": one copy per group, the robots above its members seen
            above = list(range(group[0]))
            out.append(_block([[group[0], *above, *group[1:]]], 1 + len(above), N))
        return out

    def step(self, t: float, g: Geometry, state: LLState, plant: Plant) -> tuple[Array, LLState]:
        """The units' decision and commands, then each group's, with its leader's command of this step (within the
        actuator limits) as its reference's input."""
        u = g.u_vr.copy()
        new = {f.name: getattr(state, f.name).copy() for f in fields(state)}
        for block in self.blocks(plant):
            u_sub, st = self._run(t, g, state, plant, block, plant.dynamics.clip(u, plant.v_max, plant.omega_max))
            B, (G, n) = plant.B, block.index.shape
            u[:, block.index[:, block.first:]] = u_sub.reshape(B, G, n, 2)[:, :, block.first:]
            _merge(new, st, block)
        return u, LLState(**new)

    def _run(self, t: float, g: Geometry, state: LLState, plant: Plant, block: _Block, heard: Array
             ) -> tuple[Array, LLState]:
        """The scheme on ``block``'s copies (B * G, n), each copy's reference driving its robot's command in
        ``heard`` (B, N, 2): their commands and state."""
        B, (G, n) = plant.B, block.index.shape
        sub = replace(plant.repeat(G), names=tuple(plant.names[i] for i in block.index[0]),
                      q0=plant.q0[:, block.index].reshape(B * G, n, -1), offset=_places(plant, block),
                      D=plant.D.repeat(G) if block.D is None else np.repeat(block.D, G))
        q, u_prev = (x[:, block.index].reshape(B * G, n, *x.shape[2:]) for x in (g.q, g.u_prev))
        g_sub = Geometry.of(q, u_prev, sub, u_ref=heard[:, block.index[:, 0]].reshape(B * G, 2), offset=sub.offset)
        return self._scheme.step(t, g_sub, _split(state, block), sub)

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
                            f"expected every member behind its leader: reorder the followers or set another "
                            f"[supervisor.groups] size (now {p.size})")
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
