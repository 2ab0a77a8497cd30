"""Parameters of the priority safety filter (:class:`FilterParams`, defaults in :data:`DEFAULT_FILTER`).

Every default is the design that was measured (``docs/safety.md``).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator, Field

from formation.kinematics import Array
from formation.schema import (
    NonNegative,
    NonNegativeOrAuto,
    NonNegativeOrInf,
    Params,
    Positive,
    Says,
    number,
    param,
    string,
)

__all__ = ["CLEAR_BELOW", "DEFAULT_FILTER", "PREDICTIONS", "FilterParams"]

#: How the filter predicts where the robots above a follower are after the step.
PREDICTIONS = ("filtered", "previous")
#: Which followers below a follower its input keeps clear of (``FilterParams.clear_below``).
CLEAR_BELOW = ("cornered", "always", "never")


class FilterParams(Params):
    """Parameters of :class:`formation.safety.SafetyFilter` (``[supervisor.filter]`` in a scenario file).

    Every default is the design that was measured (``docs/safety.md``); each
    field's text is in the parameter tables of ``docs/scenarios.md``.
    """

    table: ClassVar[str] = "supervisor.filter"

    margin: NonNegative = param(
        1.0, "m", "Added to the contact distance 2D: the barrier is s = 2D + margin + 2 region between control "
        "points (7 m for the paper's D = 3 and no region): 1 m of free space between the bodies, below eq. 9's "
        "2(D + d) = 8 m, so that proposed's switching acts first.", says=Says("a margin"),
    )
    region: NonNegativeOrAuto = param(
        0.0, "m", "Radius of the uncertainty region around every robot (Ogren and Leonard 2003): every barrier is "
        "widened by it, 2 region between robots and region to an obstacle. Under bounded noise, disturbances and "
        "delays a region of 2 eps + e_p keeps the bodies margin - slack apart until a step has no passing input "
        "(the unicycle, prediction filtered, kappa 1, robots and circles, not walls: docs/safety.md, \"Under noise "
        "and delay\"); \"auto\": that value, from the scenario's [noise], [disturbance], [comm] and limits.",
    )
    kappa: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False), BeforeValidator(number)] = param(
        1.0, "", "Discrete barrier rate in (0, 1]: the distance required after the step is R_ij = s + (1 - kappa)"
        "(rho_ij - s) (h(k+1) >= (1 - kappa) h(k), h = rho - s; Agrawal and Sreenath 2017). 1 lets a pair come "
        "straight to s and acts only at the barrier; smaller values act earlier, further out.",
    )
    L: Positive = param(
        0.5, "m", "Distance of the point ahead p + L e(theta) that the smooth candidate drives as a single "
        "integrator.",
    )
    max_turn_change: NonNegativeOrInf = param(
        0.5, "rad", "Largest change of the turn over one step, |omega - omega_nom| dt, for which the smooth "
        "candidate is accepted (inf: any).",
    )
    max_speed_change: NonNegativeOrInf = param(
        1.0, "m", "Largest change of the distance driven over one step, |v - v_nom| dt, for which the smooth "
        "candidate is accepted (inf: any). Without these two guards one run of the prototype reached 1e5 m/s.",
    )
    prediction: Annotated[Literal["filtered", "previous"], BeforeValidator(string)] = param(
        "filtered", "", "filtered: robots above move with their filtered inputs of this step, passed down the "
        "priority chain (certified); previous: followers above move with the inputs they applied over the "
        "previous step, as a radio would tell (not certified: a robot above may change its input).",
    )
    tol: Positive = param(
        1e-6, "m", "The exact fallback aims this far outside the discs, so that the rounding of the arc that "
        "reaches the point never lands it inside.",
    )

    slack: NonNegative = param(
        0.1, "m", "How far inside a step a pair may come below the smaller of its distance now and R_ij: a "
        "candidate is accepted only if its arc stays at or above that floor less slack from every robot above, "
        "at every instant of the step (certified). 0.1 m of the 1 m margin: the bodies stay 0.9 m apart.",
    )
    clear_below: Annotated[Literal["cornered", "always", "never"], BeforeValidator(string)] = param(
        "cornered", "", "Which followers below a follower its input keeps clear of, standing where they are (their "
        "floor along the step, the smaller of the distance now and R_ij at the end), so that standing still answers "
        "every follower above them. cornered: a follower for which no candidate passes; the chain is then filtered "
        "again, the robots above keeping clear of it (at most N - 1 times a step). always: every follower below. "
        "never: robots below are not looked at (they yield). A follower still left with no input (by the reference "
        "or a moving circle, which never yield) is then filtered first, right below the reference, and the others "
        "yield to it, if then every follower has an input (cornered and always).",
    )

    def barrier(self, D: Array) -> Array:
        """``s = 2D + margin + 2 region`` [m] between robots of body radii ``D`` (B,)."""
        return 2.0 * np.asarray(D, dtype=float) + (self.margin + 2.0 * self._region())

    @property
    def obstacle_margin(self) -> float:
        """``margin + region`` [m]: added to the contact distance of a robot and an obstacle (only the robot's
        pose is uncertain)."""
        return self.margin + self._region()

    def _region(self) -> float:
        if isinstance(self.region, str):
            raise ValueError('[supervisor.filter] region = "auto" is worked out from a plant '
                             "(formation.safety.robust.resolve_region) before its barriers are")
        return self.region

    def required(self, rho: Array, s: Array) -> Array:
        """``R = s + (1 - kappa)(rho - s)``: the distance a pair must keep after the step.

        ``rho`` (B, M) distances now, ``s`` (B,) barriers.
        """
        s = np.asarray(s, dtype=float)[:, None]
        if self.kappa == 1.0:
            return np.broadcast_to(s, rho.shape).copy()
        return s + (1.0 - self.kappa) * (rho - s)


#: The documented defaults; ``get_supervisor("proposed+filter")`` uses them.
DEFAULT_FILTER = FilterParams()
