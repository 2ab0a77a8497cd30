"""The uncertainty region the one-step filter needs under stated noise, disturbance and delay bounds.

The filter acts on the poses it is given (:mod:`formation.uncertainty`: measured with noise, heard
``delay`` late) and predicts every robot's arc over the step from them. When every robot's true position
stays within ``eps`` of the arc predicted for it at every instant of every step, and the pose acted on
within ``e_p`` of the true one at the step, a filter whose barriers are widened by a region ``u >= 2 eps +
e_p`` around every robot (``[supervisor.filter] region``) keeps every pair of bodies at least
``margin - slack`` apart at every instant, at every step where a candidate passes (``unmet_steps`` counts
the others): docs/safety.md, "Under noise and delay", has the argument.

:func:`error_bound` works out ``e_p``, ``e_theta`` and ``eps`` from the stated bounds, per robot and step
(``tau = lag dt`` the delay in whole steps, ``c`` the truncations ``[noise] clip``, ``[disturbance] clip``):

* the pose acted on: ``e_p = sqrt(2) c_n sigma_p + v_bar tau``, ``e_theta = c_n sigma_theta + omega_bar tau``,
  where ``v_bar = min(v_max, g_v v_max + c_d sigma_v)`` and ``omega_bar = min(omega_max, g_omega omega_max + c_d
  sigma_omega)`` bound the speeds applied (the simulator clips them to the limits);
* along the step (the command from another pose, applied with its error): ``eps = e_p + v_max dt e_theta + dv dt +
  v_max dw dt^2 / 2``, ``dv = |1 - g_v| v_max + c_d sigma_v``, ``dw = |1 - g_omega| omega_max + c_d sigma_omega``
  (``|e^{ia} - e^{ib}| <= |a - b|`` under the integral of the arc; clipping to the limits only shrinks an
  error).

A bound is infinite, with the reason, where the stated tables give none: untruncated Gaussian noise or
disturbances, lost messages (a pose may go unheard for any number of steps), and a term that multiplies a
speed without an actuator limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from formation.safety.params import FilterParams
from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams, Uncertainty, comm_lag

if TYPE_CHECKING:
    from formation.plant import Plant

__all__ = ["ErrorBound", "error_bound", "plant_bound", "region_warning", "resolve_region"]


@dataclass(frozen=True)
class ErrorBound:
    """Bounds on one robot's pose errors, per step (module docstring).

    Attributes
    ----------
    position : float
        ``e_p`` [m]: the distance from the position acted on to the true one, at the step.
    heading : float
        ``e_theta`` [rad]: the same of the heading.
    arc : float
        ``eps`` [m]: the distance from the arc predicted to the true path, at every instant of the step.
    why : str
        Why the bounds are infinite (empty when they are finite).
    """

    position: float
    heading: float
    arc: float
    why: str = ""

    @property
    def region(self) -> float:
        """``2 eps + e_p`` [m]: the region ``[supervisor.filter] region = "auto"`` takes."""
        return 2.0 * self.arc + self.position


def _times(a: float, b: float) -> float:
    """``a b`` with ``0 inf = 0`` (a term that is off stays off without a limit)."""
    return 0.0 if a == 0.0 or b == 0.0 else a * b


def _unbounded(noise: NoiseParams, disturbance: DisturbanceParams, comm: CommParams) -> str:
    if noise.on and noise.clip == 0.0:
        return "[noise] is Gaussian with no bound: set [noise] clip (every draw clipped at clip standard deviations)"
    if any(s > 0.0 for s in disturbance.additive) and disturbance.clip == 0.0:
        return ("[disturbance] additive is Gaussian with no bound: set [disturbance] clip (every draw clipped at "
                "clip standard deviations)")
    if comm.drop > 0.0:
        return "[comm] drop > 0: a robot's pose can go unheard for any number of steps"
    return ""


def error_bound(dt: float, v_max: float, omega_max: float, noise: NoiseParams, disturbance: DisturbanceParams,
                comm: CommParams) -> ErrorBound:
    """The bounds ``e_p``, ``e_theta``, ``eps`` of one robot over a step of ``dt`` under the limits ``v_max``,
    ``omega_max`` (``inf``: none) and the stated tables (module docstring).

    Examples
    --------
    >>> from formation.uncertainty import CommParams, DisturbanceParams, NoiseParams
    >>> b = error_bound(0.01, 5.0, 2.0, NoiseParams(position=0.1, clip=3.0), DisturbanceParams(), CommParams())
    >>> round(b.position, 4), round(b.region, 4)
    (0.4243, 1.2728)
    """
    why = _unbounded(noise, disturbance, comm)
    if why:
        return ErrorBound(math.inf, math.inf, math.inf, why)
    g_v, g_w = disturbance.gain
    c_d = disturbance.clip
    w_v, w_w = (c_d * s for s in disturbance.additive)
    tau = comm_lag(comm.delay, dt) * dt
    v_bar = min(v_max, _times(g_v, v_max) + w_v)  # the simulator clips the applied inputs to the limits
    w_bar = min(omega_max, _times(g_w, omega_max) + w_w)
    e_p = math.sqrt(2.0) * noise.clip * noise.position + _times(v_bar, tau)
    e_th = noise.clip * noise.heading + _times(w_bar, tau)
    dv = _times(abs(1.0 - g_v), v_max) + w_v
    dw = _times(abs(1.0 - g_w), omega_max) + w_w
    eps = e_p + _times(_times(v_max, dt), e_th) + dv * dt + _times(_times(v_max, dw), dt * dt / 2.0)
    if math.isinf(eps):
        return ErrorBound(e_p, e_th, eps, "a speed or turn rate without an actuator limit ([robot] v_max, "
                          "omega_max) multiplies a delay, a heading error or a gain error")
    return ErrorBound(e_p, e_th, eps)


def plant_bound(plant: Plant) -> ErrorBound:
    """:func:`error_bound` of a plant's ``dt``, limits and uncertainty tables (none: every bound 0).

    Raises
    ------
    ValueError
        When the batch's scenarios have different limits (one region serves one batch).
    """
    u = plant.uncertainty or Uncertainty(NoiseParams(), DisturbanceParams(), CommParams())
    v, w = np.unique(plant.v_max), np.unique(plant.omega_max)
    if v.size > 1 or w.size > 1:
        raise ValueError('[supervisor.filter] region = "auto" takes one v_max and one omega_max for the batch; '
                         "give the region as a number")
    return error_bound(plant.dt, float(v[0]), float(w[0]), u.noise, u.disturbance, u.comm)


def resolve_region(params: FilterParams, plant: Plant) -> FilterParams:
    """``params`` with ``region = "auto"`` replaced by :attr:`ErrorBound.region` of ``plant``; as given otherwise.

    Raises
    ------
    ValueError
        When the bound is infinite (its reason) or the batch's limits differ.
    """
    if not isinstance(params.region, str):
        return params
    bound = plant_bound(plant)
    if bound.why:
        raise ValueError(f'[supervisor.filter] region = "auto": {bound.why}')
    return params.replace(region=bound.region)


def region_warning(params: FilterParams, plant: Plant) -> str | None:
    """What to tell of a filter whose region does not cover the plant's stated uncertainty; ``None`` if it does
    (or nothing is uncertain, or ``region = "auto"``, which covers it or is refused)."""
    if plant.uncertainty is None or isinstance(params.region, str):
        return None
    try:
        bound = plant_bound(plant)
    except ValueError:
        return None
    if bound.why:
        return f"the safety filter's region covers no stated bound ({bound.why}): no guarantee under them"
    if params.region < bound.region:
        return (f"the safety filter's region {params.region:g} m is below the {bound.region:.3g} m the stated "
                '[noise], [disturbance] and [comm] need (region = "auto" takes it; docs/safety.md, "Under noise '
                'and delay")')
    return None
