"""Parameters of the priority safety filter (:class:`FilterParams`, defaults in :data:`DEFAULT_FILTER`).

Every default is the design that was measured (``docs/safety.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation.kinematics import Array

__all__ = ["DEFAULT_FILTER", "PREDICTIONS", "FilterParams"]

#: How the filter predicts where the robots above a follower are after the step.
PREDICTIONS = ("filtered", "previous")


@dataclass(frozen=True)
class FilterParams:
    """Parameters of :class:`formation.safety.SafetyFilter`.

    Attributes
    ----------
    margin : float
        Added to the contact distance ``2D``: the barrier is
        ``s = 2D + margin`` between control points [m] (7 m for the paper's
        ``D = 3``). 1 m keeps 1 m of free space between the bodies and is
        below eq. 9's ``2(D + d) = 8`` m, so the filter acts only after
        ``proposed``'s switching has had its chance (the paper run never
        reaches 7 m: 7.27 m is its closest pair).
    kappa : float
        Discrete barrier rate in ``(0, 1]``: the required distance after the
        step is ``R_ij = s + (1 - kappa)(rho_ij - s)``
        (``h(k+1) >= (1 - kappa) h(k)`` with ``h = rho - s``, Agrawal and
        Sreenath 2017). ``1`` (default) lets a pair come straight to ``s``
        and acts only at the barrier; smaller values act earlier, further out
        (``0.1`` changed the paper run: cases 2 and 1 disappeared).
    L : float
        Distance of the point ahead ``p + L e(theta)`` driven as a single
        integrator by the smooth candidate [m]
        (:mod:`formation.comparators.projection`).
    max_turn_change : float
        Largest change of the turn over one step, ``|omega - omega_nom| dt``,
        for which the smooth candidate is accepted [rad per step].
    max_speed_change : float
        Largest change of the distance driven over one step,
        ``|v - v_nom| dt``, for which the smooth candidate is accepted
        [m per step]. Without these two guards one run of the prototype
        reached 1e5 m/s (``omega = (e_perp . w) / L`` grows without bound
        when ``w`` turns).
    prediction : str
        ``"filtered"`` (default): robots above move with their *filtered*
        inputs of this step, passed down the priority chain (the reference
        with its own input); the certificate holds. ``"previous"``: followers
        above are predicted with the inputs they applied over the previous
        step (what a radio gives, ``Geometry.u_prev``); not certified, since
        a robot above may change its input (docs/safety.md).
    tol : float
        The exact fallback aims this far outside the discs, so the rounding
        of the arc that reaches the point never lands it inside [m].
    """

    margin: float = 1.0
    kappa: float = 1.0
    L: float = 0.5
    max_turn_change: float = 0.5
    max_speed_change: float = 1.0
    prediction: str = "filtered"
    tol: float = 1e-6

    def __post_init__(self) -> None:
        def number(key: str) -> float:
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, int | float) or math.isnan(x):
                raise ValueError(f"{key}: expected a number, got {x!r}")
            object.__setattr__(self, key, float(x))
            return float(x)

        if not (number("margin") >= 0 and math.isfinite(self.margin)):
            raise ValueError(f"margin: expected a finite value >= 0, got {self.margin}")
        if not 0 < number("kappa") <= 1:
            raise ValueError(f"kappa: expected a value in (0, 1], got {self.kappa}")
        if not (number("L") > 0 and math.isfinite(self.L)):
            raise ValueError(f"L: expected a finite value > 0, got {self.L}")
        for key in ("max_turn_change", "max_speed_change"):
            if not number(key) >= 0:
                raise ValueError(f"{key}: expected a value >= 0 (inf allowed), got {getattr(self, key)}")
        if not (number("tol") > 0 and math.isfinite(self.tol)):
            raise ValueError(f"tol: expected a finite value > 0, got {self.tol}")
        if self.prediction not in PREDICTIONS:
            raise ValueError(f"prediction: expected one of {', '.join(PREDICTIONS)}, got {self.prediction!r}")

    def barrier(self, D: Array) -> Array:
        """``s = 2D + margin`` [m] for body radii ``D`` (B,)."""
        return 2.0 * np.asarray(D, dtype=float) + self.margin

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
