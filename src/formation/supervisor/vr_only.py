"""``vr-only``: every follower VR-tracks the reference; nothing avoids anything.

This is the problem the paper starts from (Section 2.5): on the paper's
scenario follower F2 runs into follower F1.
"""

from __future__ import annotations

from typing import ClassVar

from formation.kinematics import Array
from formation.plant import Plant
from formation.supervisor.base import MODE_REF, MODE_VR, Mode, ModeState, register
from formation.supervisor.geometry import Geometry

__all__ = ["VROnly"]


@register("vr-only")
class VROnly:
    """VR tracking for every follower, no switching."""

    modes: ClassVar[tuple[Mode, ...]] = (MODE_REF, MODE_VR)

    def init(self, plant: Plant) -> ModeState:
        """All followers in VR mode."""
        return ModeState.initial(plant)

    def step(self, t: float, g: Geometry, state: ModeState, plant: Plant) -> tuple[Array, ModeState]:
        """VR-tracking inputs; the state never changes."""
        return g.u_vr.copy(), state
