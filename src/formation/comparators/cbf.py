"""``cbf``: VR tracking filtered by unicycle barrier certificates (Robotarium style).

The nominal command of every follower is VR tracking
(:attr:`formation.supervisor.base.Geometry.u_vr`, clipped to the actuator
limits). It is filtered as the Robotarium's
``create_unicycle_barrier_certificate`` does:

1. each robot's nominal ``(v, omega)`` is mapped to the velocity ``w`` of its
   point ahead ``p~ = p + L e(theta)`` (:mod:`formation.comparators.projection`);
2. for every pair of robots, ``h_ij = |p~_i - p~_j|^2 - s^2`` with
   ``s = 2(D + d) + margin`` must stay ``>= 0``; the certificate is
   ``dh_ij/dt = 2 (p~_i - p~_j) . (w_i - w_j) >= -alpha(h_ij)`` with
   ``alpha(h) = gamma h`` (``class_k = "linear"``, default) or ``gamma h^3``
   (``"cubic"``, the Robotarium's);
3. the followers' velocities solve one QP per scenario::

       minimise   sum_i |w_i - w_i^nom|^2
       subject to the certificates of all follower-follower pairs and of
                  each follower with the reference,
                  -w_bound <= w_i <= w_bound (componentwise)

   The reference does not cooperate: its velocity is known exactly and is a
   constant of the QP, so the whole burden of a follower-reference pair is
   on the follower. Follower-follower pairs share it through the joint QP
   (the Robotarium way: with equal weights the correction splits evenly);
4. back to the unicycle: ``v = e . w``, ``omega = (e_perp . w) / L``, then the
   actuator limits.

Because ``p_i - p_j = p~_i - p~_j - L (e_i - e_j)``,
``|p_i - p_j| >= |p~_i - p~_j| - 2L``: a certified ``h >= 0`` keeps the control
points at ``rho >= s - 2L``, 7 m with the defaults (``L = 1``, ``margin = 1``,
``D = 3``, ``d = 1``): out of contact (``rho > 2D = 6``) but not out of the
paper's collision threshold ``2(D + d) = 8`` (``margin = 2L`` would give that,
at the price of ``s = 10`` m, which forbids formations with a follower 10 m
from the reference: see ``docs/supervisors.md``).

Two variants, off by default (:mod:`formation.comparators.variants`):
``priority = "ordered"`` (one QP per follower in priority order: only the
lower robot of a follower-follower pair is constrained) and ``deadlock =
"right-hand"`` (a stuck follower's nominal is pushed to its right; Wang, Ames &
Egerstedt 2017).

Two solvers (``CBFParams.solver``): ``"batched"`` (default), a dual
active-set method (Lawson-Hanson on the dual of the QP) run over all
scenarios of the batch at once, and ``"qpsolvers"``, one
:func:`qpsolvers.solve_qp` call per scenario (the reference; slow).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator, ValidationInfo, field_validator, model_validator

from formation.comparators.projection import point_ahead, si_to_uni, uni_to_si
from formation.comparators.qp import (
    QPInfo,
    barrier_constraints,
    circles_at,
    joint_constraints,
    segments_of,
    solve_box_qp,
    solve_box_qp_qpsolvers,
)
from formation.comparators.variants import (
    VARIANT_FIELDS,
    DeadlockRule,
    Fraction,
    Priority,
    cbf_velocities,
    deadlock_far_param,
    deadlock_param,
    deadlock_push_param,
    deadlock_ratio_param,
    priority_param,
)
from formation.errors import install_line
from formation.kinematics import Array
from formation.plant import Plant
from formation.schema import Count, NonNegative, Params, Positive, Says, invalid, param, string
from formation.supervisor.base import MODE_REF, MODE_VR, Mode, ModeState, register
from formation.supervisor.geometry import Geometry

__all__ = [
    "CBF",
    "DEFAULT_CBF",
    "CBFParams",
    "QPInfo",
    "barrier_constraints",
    "solve_box_qp",
    "solve_box_qp_qpsolvers",
]


class CBFParams(Params):
    """Parameters of the cbf supervisor: barrier certificates on the points ahead of the followers.

    Defaults in :data:`DEFAULT_CBF`; ``[supervisor.cbf]`` in a scenario file.

    ``L`` is small against the body, as in the Robotarium (0.05 m there);
    but ``omega = (e_perp . w) / L`` grows as ``1 / L`` and at ``dt = 0.01`` s
    the certificate, a continuous-time one, is broken between samples when
    ``omega dt`` is large: 1 m gave far fewer contacts than 0.5 m over random
    starts (docs/supervisors.md). With ``margin`` the control points keep
    ``rho >= s - 2L``: the default 1 m keeps them ``> 2D`` (no contact) for
    ``L < d + margin/2``. The cubic class-K function is the Robotarium's; ``h``
    is in m^2, so its gain must be re-tuned for 10-m robots (about ``1e-5``).
    """

    table: ClassVar[str] = "supervisor.cbf"

    L: Positive = param(1.0, "m", "Projection distance: the certified point is L ahead of the control point.")
    margin: NonNegative = param(
        1.0, "m", "Added to 2(D + d) to give the safety distance s of the points ahead.", says=Says("a margin")
    )
    gamma: Positive = param(
        1.0, "1/s", "Gain of the class-K function (1/s for linear; 1/(m^4 s) for cubic).", says=Says("a gain")
    )
    class_k: Annotated[Literal["linear", "cubic"], BeforeValidator(string)] = param(
        "linear", "", "Class-K function: linear (gamma h) or cubic (gamma h^3, the Robotarium's)."
    )
    solver: Annotated[Literal["batched", "qpsolvers"], BeforeValidator(string)] = param(
        "batched", "", "batched (own dual active-set solver over the batch) or qpsolvers (one solve_qp per "
        "scenario, the reference)."
    )
    qp_solver: Annotated[str, BeforeValidator(string)] = param(
        "osqp", "", "Solver name passed to qpsolvers (clarabel, osqp, ...); with solver = qpsolvers, one that "
        "qpsolvers lists as installed (qpsolvers.available_solvers).",
    )
    max_iter: Count = param(100, "", "Iterations of the batched active-set solver (one linear solve each).")
    tol: Positive = param(1e-9, "m/s", "Constraint tolerance of the batched solver (unit-normal constraints).")
    big_speed: Positive = param(
        1e3, "m/s", "Box bound on the point's velocity components when the plant has no v_max.", says=Says("a limit")
    )
    #: Written to scenario.toml only when not at their defaults (formation.io.toml).
    quiet_defaults: ClassVar[tuple[str, ...]] = VARIANT_FIELDS
    priority: Priority = priority_param()
    deadlock: DeadlockRule = deadlock_param()
    deadlock_ratio: Fraction = deadlock_ratio_param(0.1)
    deadlock_far: Positive = deadlock_far_param(0.5)
    deadlock_push: Positive = deadlock_push_param(1.0)

    @field_validator("solver")
    @classmethod
    def _qpsolvers_installed(cls, value: str) -> str:
        if value == "qpsolvers" and _qpsolvers() is None:
            raise invalid(f"solver 'qpsolvers' needs the qpsolvers package ({install_line('reference')}), "
                          "which is not installed; use solver 'batched'")
        return value

    @field_validator("qp_solver")
    @classmethod
    def _qp_solver_installed(cls, value: str, info: ValidationInfo) -> str:
        installed = _qpsolvers() if info.data.get("solver") == "qpsolvers" else None
        if installed is not None and value not in installed:
            raise invalid(f"expected a solver qpsolvers has installed ({', '.join(installed) or 'none'}), "
                          f"got {value!r}")
        return value

    @model_validator(mode="after")
    def _variants_batched(self) -> CBFParams:
        if self.solver == "qpsolvers" and (self.priority != "none" or self.deadlock != "none"):
            raise invalid("solver 'qpsolvers' supports only priority = 'none' and deadlock = 'none'")
        return self

    def safety_distance(self, D: Array, d: Array) -> Array:
        """``s = 2(D + d) + margin`` for the points ahead [m]."""
        return 2.0 * (np.asarray(D, dtype=float) + np.asarray(d, dtype=float)) + self.margin

    def circle_distance(self, D: Array, d: Array, r: Array) -> Array:
        """``s = r + D + d + margin / 2`` from a point ahead to a circle's centre [m], (B, C): a robot's half of
        a pair's ``s``, the circle's radius for the other half."""
        return np.asarray(r, dtype=float)[None] + (np.asarray(D, dtype=float) + d + 0.5 * self.margin)[:, None]


def _qpsolvers() -> tuple[str, ...] | None:
    """``qpsolvers.available_solvers`` (the QP solvers installed), or ``None`` without the qpsolvers package."""
    try:
        import qpsolvers  # lazy: an optional dependency, imported only when solver = "qpsolvers"
    except ImportError:
        return None
    return tuple(qpsolvers.available_solvers)


#: The documented defaults; ``get_supervisor("cbf")`` uses them.
DEFAULT_CBF = CBFParams()


@register("cbf")
class CBF:
    """VR tracking through a unicycle barrier-certificate QP (see the module docstring)."""

    def __init__(self, params: CBFParams = DEFAULT_CBF) -> None:
        self.params = params

    modes: ClassVar[tuple[Mode, ...]] = (MODE_REF, MODE_VR)
    params_type: ClassVar[type] = CBFParams

    def init(self, plant: Plant) -> ModeState:
        """All followers under VR tracking (the mode never changes)."""
        return ModeState.initial(plant)

    @staticmethod
    def refuses(plant: Plant, params: CBFParams | None = None) -> tuple[str, str] | None:
        """``(key, message)`` for obstacles under ``priority = "ordered"`` (its QPs take robots only), else None."""
        if params is not None and params.priority == "ordered" and plant.obstacles is not None \
                and len(plant.obstacles):
            return ("supervisor.cbf.priority", "priority 'ordered' does not keep clear of obstacles yet; "
                    "use priority 'none' (the joint QP takes them)")
        return None

    def qp(self, q: Array, u_nom: Array, plant: Plant, t: float = 0.0) -> tuple[Array, Array, Array, Array]:
        """The QP of every scenario: nominal ``w0`` (B, V), ``A`` (B, M, V), ``b`` (B, M), ``bound`` (B,).

        ``V = 2(N - 1)`` stacked follower velocities of the points ahead; the
        nominal is clipped to the box. With obstacles each follower also gets
        one row per circle (where it is at ``t``,
        :func:`~formation.comparators.qp.circle_constraints`) and one per wall
        and polygon edge (:func:`~formation.comparators.qp.segment_constraints`).
        """
        prm = self.params
        B, N = plant.B, plant.N
        w = uni_to_si(q, u_nom, prm.L)  # row 0: the reference's exact velocity
        bound = np.where(np.isfinite(plant.v_max), plant.v_max, prm.big_speed)
        w0 = np.clip(w[:, 1:], -bound[:, None, None], bound[:, None, None]).reshape(B, 2 * (N - 1))
        A, b = joint_constraints(point_ahead(q, prm.L), w[:, 0], prm.safety_distance(plant.D, plant.d), prm.gamma,
                                 prm.class_k, circles_at(plant, prm, t), segments_of(plant, prm))
        return w0, A, b, bound

    def filter(self, q: Array, u_nom: Array, plant: Plant, t: float = 0.0) -> tuple[Array, QPInfo | None]:
        """Filtered inputs (B, N, 2) for nominal inputs ``u_nom`` (row 0: the reference's).

        Also returns the batched solver's :class:`QPInfo` (``None`` for qpsolvers
        and for the variants of ``priority`` and ``deadlock``,
        :func:`formation.comparators.variants.cbf_velocities`).
        """
        prm = self.params
        if prm.priority != "none" or prm.deadlock != "none":  # formation.comparators.variants
            u = u_nom.copy()
            u[:, 1:] = si_to_uni(q[:, 1:], cbf_velocities(q, u_nom, plant, prm, t), prm.L)
            return u, None
        w0, A, b, bound = self.qp(q, u_nom, plant, t)
        if prm.solver == "batched":
            ws, info = solve_box_qp(w0, A, b, bound, max_iter=prm.max_iter, tol=prm.tol)
        else:
            ws, info = solve_box_qp_qpsolvers(w0, A, b, bound, prm.qp_solver), None
        u = u_nom.copy()
        u[:, 1:] = si_to_uni(q[:, 1:], ws.reshape(plant.B, plant.N - 1, 2), prm.L)
        return u, info

    def step(self, t: float, g: Geometry, state: ModeState, plant: Plant) -> tuple[Array, ModeState]:
        """Certified inputs (the simulator applies the actuator limits); the state never changes."""
        u_nom = g.u_vr.copy()
        u_nom[:, 1:, 0] = np.clip(u_nom[:, 1:, 0], -plant.v_max[:, None], plant.v_max[:, None])
        u_nom[:, 1:, 1] = np.clip(u_nom[:, 1:, 1], -plant.omega_max[:, None], plant.omega_max[:, None])
        u, _ = self.filter(g.q, u_nom, plant, t)
        return u, state

