"""The paper's three-robot groups in the trajectory figure: each unit's boundary and its members at the end.

A run under ``groups`` (or a wrapper around it) gets, at its last saved pose, a dashed circle of radius
``D_unit`` round the reference and every group leader (the boundary the units keep apart,
:func:`formation.supervisor.groups.unit_radius`) and a thin line from each member to its leader.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formation.supervisor.groups import DEFAULT_GROUPS, group_members, unit_radius

__all__ = ["GROUP_COLOR", "draw_groups", "groups_of"]

#: The colour of the units' boundaries and of the members' links.
GROUP_COLOR = "0.35"


def groups_of(run: Any) -> tuple[list[list[int]], float] | None:
    """The groups (robot indices, leader first) of a run under ``groups`` and ``D_unit``; ``None`` for another
    supervisor, a run without its scenario or ``D``, or places that change."""
    sc, D = getattr(run, "scenario", None), getattr(run, "D", None)
    offset = None if getattr(run, "offset", None) is None else np.asarray(run.offset)
    if sc is None or D is None or offset is None or offset.ndim != 2 or run.supervisor.split("+")[0] != "groups":
        return None
    params = dict(sc.supervisor_params).get("groups", DEFAULT_GROUPS)
    groups = group_members(len(run.names), params.size, params.reference)
    return groups, float(unit_radius(sc.to_plant().take(0), groups)[0])


def draw_groups(ax: Any, run: Any, groups: list[list[int]], radius: float) -> Any:
    """Draw the units' boundaries (radius ``radius``) and the members' links at ``run``'s last pose into ``ax``;
    returns a legend handle."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    xy = np.asarray(run.pose[-1, :, :2])
    links = []
    for group in groups:
        lead = xy[group[0]]
        ax.add_patch(Circle((float(lead[0]), float(lead[1])), radius, facecolor="none", edgecolor=GROUP_COLOR,
                            lw=1.0, ls=(0, (6, 3)), zorder=2.5))
        links += [[tuple(lead), tuple(xy[m])] for m in group[1:]]
    if links:
        ax.add_collection(LineCollection(links, colors=GROUP_COLOR, linewidths=0.8, zorder=2.5))
    return Line2D([], [], ls=(0, (6, 3)), color=GROUP_COLOR, lw=1.0,
                  label=f"unit boundary D_unit = {radius:.3g} m, members linked to their leader (end)")
