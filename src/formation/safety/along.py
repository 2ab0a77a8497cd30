"""Whether a follower's arc over a step keeps its distance to the robots above, all along the step.

The safety filters choose a follower's input by where it ends the step
(``R_ij`` at the endpoint) *and* by the whole arc it drives: a candidate is
accepted only if, at every instant of the step, its distance to each robot
``j`` above (moving on its own arc) stays at or above the pair's *floor*

    ``F_ij = min(rho_ij(k), R_ij) - slack``

the smaller of the distance now and the distance required at the end, less
``FilterParams.slack``. The test is certified: a cheap lower bound from the
ends (:func:`formation.arcs.ends_bound`) clears most pairs, and the others go
to the certified law (:func:`formation.arcs.arc_min_bounds`), whose ``lower``
is at or below the true closest distance. A pair that passes is above its
floor in continuous time, not only at sampled instants.
"""

from __future__ import annotations

import numpy as np

from formation.arcs import arc_min_bounds, ends_bound
from formation.kinematics import Array, BoolArray

__all__ = ["clears_along", "floors"]


def floors(rho: Array, R: Array, slack: float, contact: Array) -> Array:
    """``F_ij = m - min(slack, (m - contact) / 2)``, ``m = min(rho_ij, R_ij)``: the least distance inside the step.

    ``rho`` (b, m) the distances now, ``R`` (b, m) the required distances
    after the step, ``contact`` (b, 1) the contact distance ``2D``. A pair may
    dip ``slack`` below ``m``, but never more than half its way to contact
    (and not at all once closer than ``contact``): the floor stays above
    ``contact`` whenever ``m`` is. NaN stays NaN (the test then fails).
    """
    m = np.minimum(rho, R)
    return m - np.minimum(np.maximum(0.5 * (m - contact), 0.0), slack)


def clears_along(q_i: Array, w_i: Array, e_i: Array, q_j: Array, w_j: Array, e_j: Array, floor: Array,
                 dt: float) -> BoolArray:
    """Followers whose arc stays at or above ``floor`` from every robot above over the whole step.

    Parameters
    ----------
    q_i, e_i : array (b, 3)
        The follower's pose now and at the end of the step (as the
        simulator places it).
    w_i : array (b, 2)
        The velocity ``(v, omega)`` it holds over the step.
    q_j, e_j : array (b, m, 3)
        The robots above: poses now and at the end of the step.
    w_j : array (b, m, 2)
        Their velocities over the step.
    floor : array (b, m)
        Each pair's floor (:func:`floors`).

    Returns
    -------
    bool array (b,)
        ``True`` where every pair's certified lower bound over the step is
        ``>= floor``. A NaN anywhere fails.
    """
    d0 = q_i[:, None, :2] - q_j[..., :2]
    d1 = e_i[:, None, :2] - e_j[..., :2]
    r0 = np.hypot(d0[..., 0], d0[..., 1])
    r1 = np.hypot(d1[..., 0], d1[..., 1])
    speed = np.abs(w_i[:, None, 0]) + np.abs(w_j[..., 0])
    ok = ends_bound(r0, r1, speed, dt) >= floor
    b, k = np.nonzero(~ok)
    if b.size:
        _, _, lower = arc_min_bounds(q_i[b], w_i[b], q_j[b, k], w_j[b, k], dt)
        ok[b, k] = lower >= floor[b, k]
    return np.asarray(ok.all(axis=1))
