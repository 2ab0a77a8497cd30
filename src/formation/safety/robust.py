"""The uncertainty region the one-step filter needs under stated noise, disturbance and delay bounds.

The filter acts on the poses it is given (:mod:`formation.uncertainty`: measured with noise, heard
``delay`` late) and predicts every robot's arc over the step from them. When every robot's true position
stays within ``eps`` of the arc predicted for it at every instant of every step, and the pose acted on
within ``e_p`` of the true one at the step, a filter whose barriers are widened by a region ``u >= 2 eps +
e_p`` around every robot (``[supervisor.filter] region``) keeps every pair of bodies, and every body and
circle, at least ``margin - slack`` apart at every instant up to the first step where no candidate passes
(``unmet_steps``), for the ``unicycle`` with ``prediction = "filtered"``, ``kappa = 1`` and a start at the
widened barrier or more: docs/safety.md, "Under noise and delay", has the argument and where it stops.

:func:`error_bound` works out ``e_p``, ``e_theta`` and ``eps`` from the stated bounds, per robot and step
(``tau = lag dt`` the delay in whole steps, ``c`` the clips ``[noise] clip``, ``[disturbance] clip``), for a
follower:

* the pose acted on: ``e_p = sqrt(2) c_n sigma_p + v_bar tau``, ``e_theta = c_n sigma_theta + omega_bar tau``,
  where ``v_bar = min(v_max, g_v v_max + c_d sigma_v)`` and ``omega_bar = min(omega_max, g_omega omega_max + c_d
  sigma_omega)`` bound the speeds applied (the simulator clips them to the limits);
* along the step (the command from another pose, applied with its error): ``eps = e_p + v_max dt e_theta + dv dt +
  v_max dw dt^2 / 2``, ``dv = |1 - g_v| v_max + c_d sigma_v``, ``dw = |1 - g_omega| omega_max + c_d sigma_omega``
  (``|e^{ia} - e^{ib}| <= |a - b|`` under the integral of the arc; clipping to the limits only shrinks an
  error);

and for the reference, whose input is exact and never clipped, the same with its own largest ``|v|`` and
``|omega|`` in place of ``v_bar``, ``omega_bar`` and ``v_max``, and ``dv = dw = 0``. The bounds are the larger of
the two. A bound is infinite, with the reason, where the stated tables give none: unclipped Gaussian noise or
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

__all__ = ["ErrorBound", "error_bound", "plant_bound", "region_warnings", "resolve_region"]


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
    if any(v > 0.0 for v in noise.velocity):
        return "[noise] velocity: the region's bound is on the poses only (docs/safety.md)"
    if noise.on and noise.clip == 0.0:
        return "[noise] is Gaussian with no bound: set [noise] clip (every draw clipped at clip standard deviations)"
    if any(s > 0.0 for s in (*disturbance.additive, *disturbance.slip)) and disturbance.clip == 0.0:
        which = "additive" if any(s > 0.0 for s in disturbance.additive) else "slip"
        return (f"[disturbance] {which} is Gaussian with no bound: set [disturbance] clip (every draw clipped at "
                "clip standard deviations)")
    if comm.drop > 0.0:
        return "[comm] drop > 0: a robot's pose can go unheard for any number of steps"
    if comm.ranged:
        return "[comm] ranged: a follower out of range goes unheard for any number of steps"
    return ""


def _robot(noise: NoiseParams, dt: float, tau: float, speed: tuple[float, float], command: float,
           error: tuple[float, float]) -> tuple[float, float, float]:
    """``(e_p, e_theta, eps)`` of a robot whose speeds applied are within ``speed`` = ``(v, omega)``, whose
    commanded speed is within ``command`` and whose applied input is within ``error`` = ``(dv, dw)`` of it."""
    e_p = math.sqrt(2.0) * noise.clip * noise.position + _times(speed[0], tau)
    e_th = noise.clip * noise.heading + _times(speed[1], tau)
    eps = e_p + _times(_times(command, dt), e_th) + error[0] * dt + _times(_times(command, error[1]), dt * dt / 2.0)
    return e_p, e_th, eps


def error_bound(dt: float, v_max: float, omega_max: float, noise: NoiseParams, disturbance: DisturbanceParams,
                comm: CommParams, reference: tuple[float, float] = (0.0, 0.0)) -> ErrorBound:
    """The bounds ``e_p``, ``e_theta``, ``eps`` of every robot over a step of ``dt`` under the limits ``v_max``,
    ``omega_max`` (``inf``: none) and the stated tables (module docstring): the larger of a follower's and the
    reference's, whose input is exact and never clipped, its largest ``(|v|, |omega|)`` being ``reference``.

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
    s_v, s_w = (c_d * s for s in disturbance.slip)  # the gain drawn is within gain -+ these
    tau = comm_lag(comm.delay, dt) * dt
    v_bar = min(v_max, _times(g_v + s_v, v_max) + w_v)  # the simulator clips the applied inputs to the limits
    w_bar = min(omega_max, _times(g_w + s_w, omega_max) + w_w)
    dv = _times(abs(1.0 - g_v) + s_v, v_max) + w_v
    dw = _times(abs(1.0 - g_w) + s_w, omega_max) + w_w
    follower = _robot(noise, dt, tau, (v_bar, w_bar), v_max, (dv, dw))
    ref = _robot(noise, dt, tau, reference, reference[0], (0.0, 0.0))
    e_p, e_th, eps = (max(a, b) for a, b in zip(follower, ref, strict=True))
    if math.isinf(eps):
        return ErrorBound(e_p, e_th, eps, _needs(noise, disturbance, tau, v_max, omega_max))
    return ErrorBound(e_p, e_th, eps)


def _needs(noise: NoiseParams, disturbance: DisturbanceParams, tau: float, v_max: float, omega_max: float) -> str:
    """Which limit an infinite bound lacks, and for what."""
    g_v, g_w = disturbance.gain
    what = [w for w, on in (("a delay", tau > 0.0), ("heading noise", noise.heading > 0.0),
                            ("a gain other than 1", (g_v, g_w) != (1.0, 1.0)),
                            ("wheel slip", any(x > 0.0 for x in disturbance.slip)),
                            ("noise on the inputs", any(x > 0.0 for x in disturbance.additive))) if on]
    missing = [k for k, x in (("v_max", v_max), ("omega_max", omega_max)) if math.isinf(x)]
    return (f"{' and '.join(what) or 'the stated tables'} need{'s' if len(what) == 1 else ''} actuator limits: "
            f"set [robot] {' and '.join(missing)}")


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
    inputs = plant.u_ref if plant.schedule is None else np.concatenate([plant.u_ref, plant.schedule[:, 1:]])
    ref = np.abs(inputs).max(axis=0)
    return error_bound(plant.dt, float(v[0]), float(w[0]), u.noise, u.disturbance, u.comm,
                       reference=(float(ref[0]), float(ref[1])))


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


def region_warnings(params: FilterParams, plant: Plant) -> list[str]:
    """What to tell of a filter's region: below the plant's stated uncertainty, or outside the claim's
    conditions (docs/safety.md, "Under noise and delay"); nothing for a region of 0 without uncertainty."""
    out = []
    if plant.uncertainty is not None and not isinstance(params.region, str):
        try:
            bound = plant_bound(plant)
        except ValueError:
            bound = None
        if bound is not None and bound.why:
            out.append(f"the safety filter's region covers no stated bound ({bound.why}): no guarantee under them")
        elif bound is not None and params.region < bound.region:
            out.append(f"the safety filter's region {params.region:g} m is below the {bound.region:.3g} m the stated "
                       '[noise], [disturbance] and [comm] need (region = "auto" takes it; docs/safety.md, "Under '
                       'noise and delay")')
    if params.region == 0.0 or (isinstance(params.region, str) and plant.uncertainty is None):
        return out
    out += _start_warnings(params, plant)
    outside = [what for what, off in (
        (f"the {plant.dynamics.name} model (the unicycle only)", plant.dynamics.name != "unicycle"),
        ('prediction = "previous"', params.prediction != "filtered"), (f"kappa = {params.kappa:g} (1 only)",
                                                                        params.kappa != 1.0),
        ("walls and polygons", plant.obstacles is not None and len(plant.obstacles.segments()[0]) > 0),
    ) if off]
    if outside:
        out.append(f"the safety filter's region is not covered by its guarantee with {', '.join(outside)} "
                   '(docs/safety.md, "Under noise and delay")')
    return out


def _start_warnings(params: FilterParams, plant: Plant) -> list[str]:
    """The first pair of robots that starts inside its widened barrier: outside the claim's start."""
    try:
        p = resolve_region(params, plant)
    except ValueError:
        return []
    q = plant.q0[0, :, :2]
    iu, ju = np.triu_indices(len(q), 1)
    rho = np.hypot(*(q[iu] - q[ju]).T)
    s = float(p.barrier(plant.D)[0])
    close = np.flatnonzero(rho < s)
    if not close.size:
        return []
    k = int(close[0])
    i, j = int(iu[k]), int(ju[k])
    return [f"{plant.names[i]} and {plant.names[j]} start {rho[k]:.3g} m apart, inside the widened barrier "
            f"2D + margin + 2 region = {s:.3g} m: the region's guarantee covers starts at it or more "
            '(docs/safety.md, "Under noise and delay")']
