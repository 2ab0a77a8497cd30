"""Every parameter and default of the library, declared once.

Each table of a scenario file is a frozen pydantic model: ``[robot]``
:class:`RobotParams`, ``[sim]`` :class:`SimParams`, ``[gains]`` :class:`Gains`,
``[ll]`` :class:`LLParams` and ``[switching]`` :class:`SwitchParams`. Each
field declares its default, bounds (the type: :data:`~formation.schema.Positive`,
:data:`~formation.schema.MinLength`, ...), unit and meaning; the TOML reader,
Python construction (``RobotParams(D=-1)`` raises
:class:`~formation.schema.ScenarioError` ``robot.D: expected a body radius >
0, got -1``), the JSON Schema ``docs/scenario.schema.json`` and the tables of
``docs/scenarios.md`` all come from these declarations (see
:mod:`formation.schema`). ``docs/supervisors.md`` and ``docs/control.md``
explain the values the paper is silent about.

Instances are values: compared with ``==``, hashable, changed by
``p.replace(dt=0.02)`` (validated again) and listed by ``p.as_dict()``.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal, TypeAlias

from pydantic import BeforeValidator

from formation.control.ll import DEFAULT_SINGULARITY
from formation.schema import (
    MAX_MAGNITUDE,
    MIN_LENGTH,
    Count,
    MinLength,
    NonNegative,
    Params,
    Positive,
    PositiveOrInf,
    PositiveTime,
    Says,
    pair_or_scalar,
    param,
    string,
)

__all__ = ["MAX_MAGNITUDE", "MIN_LENGTH", "ControlParams", "Gains", "LLParams", "RobotParams", "SimParams",
           "SwitchParams"]

#: A gain: each number of ``gains.vr`` and ``gains.ll``.
Gain: TypeAlias = Annotated[Positive, Says(below="expected gains > 0, got {vector}", at_vector=True)]
#: ``(kx, ky)``; a TOML file may give one number for both.
VRGains: TypeAlias = Annotated[tuple[Gain, Gain], pair_or_scalar("gains [kx, ky]", Gain)]
#: ``(a1, a2)``; a TOML file may give one number for both.
LLGains: TypeAlias = Annotated[tuple[Gain, Gain], pair_or_scalar("gains [a1, a2]", Gain)]
#: Velocity of the virtual leader P_x of case 3.
PxVelocity: TypeAlias = Annotated[Literal["leader", "zero"], BeforeValidator(string)]
#: The VR tracking law.
VRLaw: TypeAlias = Annotated[Literal["linear", "sliding"], BeforeValidator(string)]
#: The engine of a run (:func:`formation.sim.simulate_batch`).
Backend: TypeAlias = Annotated[Literal["numpy", "numba", "auto"], BeforeValidator(string)]


class RobotParams(Params):
    """Geometry and limits shared by all robots (paper Section 5: D=3, d=1, delta=0.1)."""

    table: ClassVar[str] = "robot"

    D: MinLength = param(
        3.0, "m", "Body radius, also the front-castor offset of l-l control.",
        says=Says("a body radius", small="expected a body radius >= {bound} m (l-l inputs scale as 1/D), got {value}"),
    )
    d: NonNegative = param(
        1.0, "m", "Required clearance between bodies: a collision is rho <= 2(D + d).", says=Says("a clearance")
    )
    delta: Positive = param(0.1, "m", "Margin added to the l-l target lengths.", says=Says("a margin"))
    v_max: PositiveOrInf = param(
        math.inf, "m/s", "Actuator limit: v is clipped to [-v_max, v_max] (inf: no limit).", says=Says("a limit")
    )
    omega_max: PositiveOrInf = param(
        math.inf, "rad/s", "Actuator limit: omega is clipped to [-omega_max, omega_max], independently of v "
        "(inf: no limit).", says=Says("a limit"),
    )
    comm_range: PositiveOrInf = param(
        math.inf, "m", "The radio's range: the largest allowed follower-reference distance, reported (summary.json "
        "and a sweep's rows: comm_range_kept, max_distance_to_reference, steps_out_of_range) and kept on purpose by "
        "+range; with [comm] ranged also the distance within which followers hear each other.",
        says=Says("a limit"),
    )

    @property
    def safety(self) -> float:
        """Collision threshold ``2(D + d)`` of eq. 8-9."""
        return 2.0 * (self.D + self.d)

    @property
    def ll_clearance(self) -> float:
        """The paper's l-l safety length ``2(D + d) + D + delta`` (eq. 10-13)."""
        return 2.0 * (self.D + self.d) + self.D + self.delta


class SimParams(Params):
    """Fixed-step simulation settings."""

    table: ClassVar[str] = "sim"

    duration: PositiveTime = param(40.0, "s", "Simulated time.", says=Says("a duration"))
    dt: PositiveTime = param(
        0.01, "s", "Integration and control step (at most duration); inputs are held over a step and the unicycle "
        "is advanced exactly (formation.kinematics.step).", says=Says("a step"),
    )
    save_every: Count = param(1, "", "Keep every Nth step in trajectory.csv.", says=Says("an integer"))
    backend: Backend = param(
        "numpy", "", "Engine: numpy (the reference), numba (compiled kernels, the same results to the last bit; the "
        "unicycle, unicycle-accel and bicycle models under vr-only, baseline, proposed, cbf or orca, each also inside "
        "the safety filter, +filter, on the unicycle and the backup filter, +backup, on the unicycle and "
        "unicycle-accel; needs the fast extra) or auto (numba where it is "
        "installed and runs the scenario, numpy otherwise). Not written to a run's scenario.toml: it changes no "
        "result.", repr=False,
    )

    @property
    def steps(self) -> int:
        """Number of integration steps, ``round(duration / dt)``."""
        return round(self.duration / self.dt)


class Gains(Params):
    """Feedback gains (each gain x sim.dt < 2: the held-input loop diverges otherwise)."""

    table: ClassVar[str] = "gains"

    vr: VRGains = param(
        (1.0, 1.0), "1/s", "(kx, ky) of VR tracking, K = diag(kx, ky) in the world frame: the VR tracking error "
        "decays as exp(-K t). One number sets both.",
    )
    ll: LLGains = param(
        (1.0, 1.0), "1/s", "(a1, a2) of l-l control: ldot_k = a_k (l_k^d - l_k). One number sets both."
    )


class ControlParams(Params):
    """The VR tracking law (docs/control.md, "Sliding-mode VR tracking")."""

    table: ClassVar[str] = "control"

    vr: VRLaw = param(
        "linear", "", "linear (input-output linearisation: the error decays as exp(-K t)) or sliding (the same "
        "plus eta sat(e / layer): a disturbance of the VR point's velocity below eta leaves an error within the "
        "layer)."
    )
    eta: Positive = param(
        1.0, "m/s", "sliding: the switching gain; choose it above the bound on the disturbance of the VR point's "
        "velocity (docs/control.md)."
    )
    layer: Positive = param(0.2, "m", "sliding: the boundary layer's half-width (against chattering).")


class LLParams(Params):
    """Handling of the l-l singularity ``sin(gamma_1 - gamma_2) = 0`` (docs/control.md).

    The l-l law solves two rows ``(cos g_k, sin g_k) . x = b_k`` for
    ``x = (v, D omega)`` with leader 1 (the safety length) first:
    ``x = b_1 m_1 + alpha t``. Away from the singular line
    (``|sin(g1 - g2)| >= sing_threshold``) ``alpha`` is exact. Closer to it
    ``alpha`` is damped with ``lam^2 = damping^2 (1 - (s / sing_threshold)^2)``
    and a push of up to ``escape_speed`` moves the front point around leader 1
    off the line. Continuous at the threshold, finite and bounded everywhere,
    row 1 always exact.

    The law (:func:`formation.control.ll.ll_control`) reads these fields
    (:class:`formation.control.ll.Singularity`); the defaults are its own
    (:data:`formation.control.ll.DEFAULT_SINGULARITY`).
    """

    table: ClassVar[str] = "ll"

    sing_threshold: Positive = param(
        DEFAULT_SINGULARITY.sing_threshold, "", "|sin(gamma_1 - gamma_2)| below which damping starts."
    )
    damping: MinLength = param(
        DEFAULT_SINGULARITY.damping, "", "Largest damping lam (dimensionless).",
        says=Says(small="expected a value >= {bound} (l-l inputs near the singular line scale as 1/damping), "
                  "got {value}"),
    )
    min_length: Positive = param(
        DEFAULT_SINGULARITY.min_length, "m", "A leader closer than this to the front point is treated as lying "
        "straight ahead (its direction is undefined).",
    )
    escape_speed: Positive = param(
        DEFAULT_SINGULARITY.escape_speed, "m/s", "Largest tangential speed of the front point around leader 1 "
        "that pushes it off the singular line while the second length is unmet.",
    )


class SwitchParams(Params):
    """Rules of the switching supervisors that the paper leaves open (docs/supervisors.md)."""

    table: ClassVar[str] = "switching"

    min_dwell: NonNegative = param(
        0.25, "s", "A robot stays at least this long in a mode before it may switch again (no chattering)."
    )
    hysteresis: NonNegative = param(
        1.0, "m", "proposed only: a case may end while VR tracking would bring the robots closer only if they are "
        "farther apart than 2(D + d) + hysteresis; otherwise the VR command must open the distance (without this "
        "a follower that leaves l-l control right at 2(D + d) is pulled straight back in).",
    )
    exit_tol: Positive = param(
        1.0, "m", "Cases 1, 2 and 4 end once both l-l lengths are within this of their targets (the follower "
        "reached P_x) and the collision is cleared.",
    )
    max_dwell: PositiveOrInf = param(
        20.0, "s", "A case 1, 2 or 4 ends after this long even if the lengths have not converged, provided the "
        "collision is cleared (never a stall; inf: never time out).",
    )
    circle_margin: NonNegative = param(
        0.1, "m", "When the two target circles of an l-l case do not cross at two points (internally tangent or "
        "apart, e.g. eq. 10 with sqrt(r^2 + l^2) < 2(D + d) + D), the second length is moved into "
        "[|s - l1| + circle_margin, s + l1 - circle_margin], s being the distance between the two leaders.",
    )
    px_velocity: PxVelocity = param(
        "leader", "", "Velocity given to the virtual leader P_x of case 3: leader (it moves with the follower it "
        "revolves around) or zero.",
    )
    line_margin: NonNegative = param(
        3.0, "m", "baseline only: the accessible area is the half-plane on the follower's side of the line "
        "through its two leaders, shrunk by this margin.",
    )
