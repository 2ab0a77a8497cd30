"""Every parameter and default of the library, in one documented place.

Each group is a frozen dataclass. Scenario files set them by table
(``[robot]``, ``[sim]``, ``[gains]``, ``[ll]``, ``[supervisor]``); Python users
build them directly. ``docs/parameters.md`` explains each value and where the
paper is silent about it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Gains", "LLParams", "RobotParams", "SimParams", "SwitchParams"]


@dataclass(frozen=True)
class RobotParams:
    """Geometry and limits shared by all robots (paper Section 5: D=3, d=1, delta=0.1).

    Attributes
    ----------
    D : float
        Body radius, also the front-castor offset used by l-l control [m].
    d : float
        Required clearance between bodies; collision test is ``rho <= 2(D + d)`` [m].
    delta : float
        Margin added to l-l target lengths [m].
    v_max, omega_max : float
        Actuator limits; inputs are clipped to ``[-v_max, v_max]`` and
        ``[-omega_max, omega_max]`` independently (``inf`` = none).
    comm_range : float
        Largest allowed follower-reference distance; only reported [m].
    """

    D: float = 3.0
    d: float = 1.0
    delta: float = 0.1
    v_max: float = math.inf
    omega_max: float = math.inf
    comm_range: float = math.inf

    @property
    def safety(self) -> float:
        """Collision threshold ``2(D + d)`` of eq. 8-9."""
        return 2.0 * (self.D + self.d)

    @property
    def ll_clearance(self) -> float:
        """The paper's l-l safety length ``2(D + d) + D + delta`` (eq. 10-13)."""
        return 2.0 * (self.D + self.d) + self.D + self.delta


@dataclass(frozen=True)
class SimParams:
    """Fixed-step simulation settings.

    Attributes
    ----------
    duration : float
        Simulated time [s].
    dt : float
        Integration and control step [s]; inputs are held over a step and the
        unicycle is advanced exactly (see :func:`formation.kinematics.step`).
    save_every : int
        Keep every Nth step in the trajectory.
    """

    duration: float = 40.0
    dt: float = 0.01
    save_every: int = 1

    @property
    def steps(self) -> int:
        """Number of integration steps, ``round(duration / dt)``."""
        return round(self.duration / self.dt)


@dataclass(frozen=True)
class Gains:
    """Feedback gains.

    Attributes
    ----------
    vr : tuple of float
        ``(kx, ky)`` of VR tracking, ``K = diag(kx, ky)`` in the world frame;
        the VR tracking error decays as ``exp(-K t)`` [1/s].
    ll : tuple of float
        ``(a1, a2)`` of l-l control: ``ldot_k = a_k (l_k^d - l_k)`` [1/s].
    """

    vr: tuple[float, float] = (1.0, 1.0)
    ll: tuple[float, float] = (1.0, 1.0)


@dataclass(frozen=True)
class LLParams:
    """Handling of the l-l singularity ``sin(gamma_1 - gamma_2) = 0``.

    The l-l law solves two rows ``(cos g_k, sin g_k) . x = b_k`` for
    ``x = (v, D omega)`` with leader 1 (the safety length) first:
    ``x = b_1 m_1 + alpha t``. Away from the singular line
    (``|sin(g1 - g2)| >= sing_threshold``) ``alpha`` is exact. Closer to it
    ``alpha`` is damped with ``lam^2 = damping^2 (1 - (s / sing_threshold)^2)``
    and a push of up to ``escape_speed`` moves the front point around leader 1
    off the line. Continuous at the threshold, finite and bounded everywhere,
    row 1 always exact (docs/control.md).

    Attributes
    ----------
    sing_threshold : float
        ``|sin(gamma_1 - gamma_2)|`` below which damping starts.
    damping : float
        Largest damping ``lam`` (dimensionless).
    min_length : float
        A leader closer than this to the front point is treated as lying
        straight ahead (its direction is undefined) [m].
    escape_speed : float
        Largest tangential speed of the front point around leader 1 that
        pushes it off the singular line while the second length is unmet [m/s].
    """

    sing_threshold: float = 0.1
    damping: float = 0.1
    min_length: float = 1e-6
    escape_speed: float = 1.0

    def __post_init__(self) -> None:
        for name in ("sing_threshold", "damping", "min_length", "escape_speed"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name}: expected a finite value > 0, got {value}")


@dataclass(frozen=True)
class SwitchParams:
    """Rules of the switching supervisors that the paper leaves open.

    See ``docs/supervisors.md`` for the reading behind each default.

    Attributes
    ----------
    min_dwell : float
        A robot stays at least this long in a mode before it may switch again
        (no chattering) [s].
    hysteresis : float
        ``proposed`` only: a case may end while VR tracking would bring the
        robots closer only if they are farther apart than
        ``2(D + d) + hysteresis``; otherwise the VR command must open the
        distance. Without this a follower that leaves l-l control right at
        ``2(D + d)`` is pulled straight back in [m].
    exit_tol : float
        Cases 1, 2 and 4 end once both l-l lengths are within this of their
        targets (the follower reached P_x) and the collision is cleared [m].
    max_dwell : float
        A case 1, 2 or 4 ends after this long even if the lengths have not
        converged, provided the collision is cleared (never a stall) [s].
    circle_margin : float
        When the two target circles of an l-l case do not cross at two points
        (internally tangent or apart, e.g. eq. 10 with
        ``sqrt(r^2 + l^2) < 2(D + d) + D``), the second length is moved into
        ``[|s - l1| + circle_margin, s + l1 - circle_margin]``, ``s`` being the
        distance between the two leaders [m].
    px_velocity : str
        Velocity given to the virtual leader P_x of case 3: ``"leader"`` (it
        moves with the follower it revolves around) or ``"zero"``.
    line_margin : float
        Baseline only: the accessible area is the half-plane on the follower's
        side of the line through its two leaders, shrunk by this margin [m].
    """

    min_dwell: float = 0.25
    hysteresis: float = 1.0
    exit_tol: float = 1.0
    max_dwell: float = 20.0
    circle_margin: float = 0.1
    px_velocity: str = "leader"
    line_margin: float = 3.0

    def __post_init__(self) -> None:
        if self.px_velocity not in ("leader", "zero"):
            raise ValueError(f"px_velocity must be 'leader' or 'zero', got {self.px_velocity!r}")

