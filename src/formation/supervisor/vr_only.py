"""``vr-only``: every follower VR-tracks the reference; nothing avoids anything.

This is the problem the paper starts from (Section 2.5): on the paper's
scenario follower F2 runs into follower F1.
"""

from __future__ import annotations

import numpy as np

from formation.kinematics import Array
from formation.plant import Plant
from formation.supervisor.base import (
    Geometry,
    SupervisorState,
    commands,
    register,
    with_inputs,
)

__all__ = ["VROnly"]


@register("vr-only")
class VROnly:
    """VR tracking for every follower, no switching."""

    def init(self, plant: Plant) -> SupervisorState:
        """All followers in VR mode."""
        return SupervisorState.initial(plant)

    def step(
        self, t: float, q: Array, state: SupervisorState, plant: Plant, *, geometry: Geometry | None = None
    ) -> tuple[Array, SupervisorState]:
        """VR-tracking inputs; the state only carries the inputs forward."""
        g = Geometry.of(q, state, plant) if geometry is None else geometry
        nowhere = np.zeros_like(g.p)
        u = commands(g, state, plant, nowhere, nowhere, nowhere, nowhere)
        return u, with_inputs(state, u)
