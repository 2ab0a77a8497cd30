"""``+range``: every follower keeps within ``[robot] comm_range`` of the reference on purpose.

The paper asks for "a overall motion that satisfies the limitation of communication range" (problem statement
3) and expects its scheme to keep it by keeping the detours short; nothing in the paper enforces it, and on its
own scenario F2 goes 34.8 m from the reference. The wrapper ``range`` (``proposed+range``, and
``proposed+range+filter`` with the safety filter outside it, so that avoiding contact comes first) changes
every follower's speed only, so that the distance ``r`` from the reference obeys the barrier condition

    dr/dt = n . (v e(theta) - v_ref) <= rate (R - margin - r),     n = (p - p_ref) / r,

the reference's velocity ``v_ref`` known (its path is planned). With ``a = n . e(theta)`` the condition is
``a v <= c``: a speed above ``c / a`` heading away (``a > 0``) is lowered to it, one below it heading back
(``a < 0``, outside the kept radius) raised to it, but never beyond the inner supervisor's own speed ``|v|``
(the wrapper asks no speed the inner supervisor did not: ``-|v|`` at most, a reversal, heading away; ``|v|``
heading back); a follower broadside to the reference (``a = 0``) is left to its turn. The turn rate is the inner
supervisor's. Held over a step the condition holds at the steps only up to
the step's own motion, and the actuator limits may cut the speed it asks: ``steps_out_of_range`` counts what
is left (docs/supervisors.md, "Keeping the communication range").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from formation.dynamics import UNICYCLE_INPUTS
from formation.kinematics import Array, BoolArray, IntArray
from formation.plant import Plant
from formation.schema import NonNegative, Params, Positive, param
from formation.supervisor.base import MODE_REF, MODE_VR, Mode, ModeState, Supervisor
from formation.supervisor.base import start_certificate as inner_start_certificate
from formation.supervisor.geometry import Geometry

from .filter import WrappedState, wrap

__all__ = ["DEFAULT_RANGE", "RangeKeeper", "RangeParams", "RangeState", "range_speeds", "range_warnings"]


class RangeParams(Params):
    """The parameters of ``+range`` (``[supervisor.range]``)."""

    table: ClassVar[str] = "range"

    margin: NonNegative = param(
        1.0, "m", "Keep every follower within comm_range - margin of the reference (the barrier's radius)."
    )
    rate: Positive = param(
        1.0, "1/s", "How fast a follower may close on the kept radius: dr/dt <= rate (comm_range - margin - r)."
    )


#: ``+range``'s parameters by default.
DEFAULT_RANGE = RangeParams()


def range_speeds(q: Array, v: Array, p_ref: Array, vel_ref: Array, radius: Array, rate: float) -> tuple[Array, Array]:
    """The followers' speeds with the barrier condition of the module docstring (no faster than given), and which
    were changed.

    Parameters
    ----------
    q : (B, F, 3) the followers' poses
    v : (B, F) their speeds
    p_ref, vel_ref : (B, 2) the reference's position and velocity
    radius : (B,) the kept radius ``comm_range - margin``
    rate : the barrier's rate [1/s]
    """
    rel = q[..., :2] - p_ref[:, None]
    r = np.hypot(rel[..., 0], rel[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        n = rel / r[..., None]
        a = n[..., 0] * np.cos(q[..., 2]) + n[..., 1] * np.sin(q[..., 2])
        c = (n * vel_ref[:, None]).sum(axis=-1) + rate * (radius[:, None] - r)
        bound = c / a
    over = (a * v > c) & (r > 0.0) & (a != 0.0) & np.isfinite(bound)
    fast = np.abs(v)
    out = np.where(over, np.clip(bound, -fast, fast), v)
    return out, out != v


def range_warnings(parts: tuple[str, ...], params: RangeParams, plant: Plant) -> list[str]:
    """What to tell of ``+range`` in the supervisor made of ``parts``: a safety filter inside it (its speed changes
    come after the filter's), and followers whose place lies beyond the kept radius (held inside it for good)."""
    out: list[str] = []
    if "range" not in parts or not np.isfinite(plant.comm_range).all():
        return out
    after = [w for w in parts[parts.index("range") + 1:] if w in ("filter", "backup")]
    if any(w in ("filter", "backup") for w in parts[1:parts.index("range")]) and not after:
        out.append("+range is outside the safety filter: its speed changes come after the filter's; put it inside "
                   "(proposed+range+filter)")
    radius = float(np.min(plant.comm_range)) - params.margin
    far = [plant.names[i] for i in range(1, plant.N) if float(np.hypot(*plant.offset[0, i])) >= radius]
    if far:
        out.append(f"the place of {', '.join(far)} is beyond +range's kept radius comm_range - margin = {radius:g} m "
                   "from the reference: +range only slows a follower there, never brings it in")
    return out


@dataclass(frozen=True, eq=False)
class RangeState(ModeState):
    """The state of ``+range``: the inner supervisor's (``mode`` its modes, ``inner`` its state), and the followers
    whose speed it changed at the last step (``active``) with their count ``range_steps`` (B, N)."""

    inner: ModeState
    active: BoolArray
    range_steps: IntArray

    def details(self, b: IntArray, i: IntArray) -> tuple[IntArray, IntArray, Array, Array, IntArray]:
        """The inner state's event details (leaders, target lengths, other robot)."""
        return self.inner.details(b, i)

    def intervened(self) -> BoolArray | None:
        """The inner state's (a safety filter inside): the speed bounds are not interventions (``range_steps``)."""
        return self.inner.intervened()


class RangeKeeper:
    """The wrapper ``range`` around a supervisor (module docstring).

    Parameters
    ----------
    inner : Supervisor or str
        The supervisor whose speeds are bounded (an instance or a registered name).
    params : RangeParams
    """

    name: ClassVar[str] = "range"
    modes: ClassVar[tuple[Mode, ...]] = (MODE_REF, MODE_VR)
    inputs: ClassVar[tuple[str, ...]] = UNICYCLE_INPUTS
    params_type: ClassVar[type] = RangeParams

    inner: Supervisor
    params: RangeParams

    def __init__(self, inner: Supervisor | str, params: RangeParams = DEFAULT_RANGE) -> None:
        wrap(self, inner, params, RangeParams, "range keeper", "range")

    def __repr__(self) -> str:
        return f"RangeKeeper({self.inner!r}, {self.params!r})"

    @staticmethod
    def refuses(plant: Plant, params: RangeParams | None = None) -> tuple[str, str] | None:
        """A range to keep: ``[robot] comm_range`` finite, and above ``margin``."""
        if not np.isfinite(plant.comm_range).all():
            return "robot.comm_range", "expected a finite comm_range to keep (it is inf: no range)"
        margin, reach = (params or DEFAULT_RANGE).margin, float(np.min(plant.comm_range))
        if margin >= reach:
            return ("supervisor.range.margin", f"expected a margin below comm_range ({reach:g} m), got {margin:g} m "
                    "(the kept radius comm_range - margin must be positive)")
        return None

    def start_certificate(self, plant: Plant, state: Any = None) -> np.ndarray | None:
        """The inner supervisor's words: none of its own."""
        inner = state.inner if isinstance(state, (WrappedState, RangeState)) else None
        return inner_start_certificate(self.inner, plant, inner)

    def init(self, plant: Plant) -> RangeState:
        """The inner supervisor's initial state, nothing changed yet."""
        inner = self.inner.init(plant)
        shape = (plant.B, plant.N)
        return RangeState(mode=inner.mode, inner=inner, active=np.zeros(shape, dtype=bool),
                          range_steps=np.zeros(shape, dtype=np.int64))

    def step(self, t: float, g: Geometry, state: RangeState, plant: Plant) -> tuple[Array, RangeState]:
        """The inner supervisor's commands, every follower's speed bounded by the barrier; the new state."""
        u, inner = self.inner.step(t, g, state.inner, plant)
        radius = plant.comm_range - self.params.margin
        v, over = range_speeds(g.q[:, 1:], u[:, 1:, 0], g.p[:, 0], g.vel[:, 0], radius, self.params.rate)
        u = u.copy()
        u[:, 1:, 0] = v
        active = np.zeros((over.shape[0], over.shape[1] + 1), dtype=bool)
        active[:, 1:] = over
        return u, RangeState(mode=inner.mode, inner=inner, active=active, range_steps=state.range_steps + active)
