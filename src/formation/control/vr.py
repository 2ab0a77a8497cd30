"""Virtual Robot (VR) tracking (Jongusuk and Mita 2001, as the paper uses it).

The 2001 paper is not available; the paper's remark that ``B_v`` must be
non-singular points to input-output linearisation of the VR point (eq. 4-5)::

    u = B_v^-1 (pdot_r + K (p_r - p_v)),   K = diag(kx, ky) > 0,

so that the VR error ``e = p_r - p_v`` obeys ``edot = -K e`` and decays as
``exp(-K t)``. Once tracking is exact, the heading obeys
``thetadot = (v_r / l) sin(theta_r - theta)``: stable only for ``l > 0`` with
``v_r > 0`` (docs/control.md).

:func:`vr_sliding` adds a sliding-mode term (a variable-structure law, as
the paper's conclusion plans)::

    u = B_v^-1 (pdot_r + K e + eta sat(e / phi)),   sat = clip to [-1, 1] per component,

so that under a disturbance ``d`` of the VR point's velocity with
``|d_i| <= Delta < eta``, ``e_i edot_i <= -k_i e_i^2 - (eta - Delta) |e_i|``
outside the layer ``|e_i| <= phi``: the error reaches it in finite time and
stays within ``Delta / (k_i + eta / phi) < phi`` (docs/control.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from formation.kinematics import Array, vr_inverse, vr_point

__all__ = ["vr_sliding", "vr_tracking"]


def vr_tracking(
    q: ArrayLike,
    offset: ArrayLike,
    p_ref: ArrayLike,
    pdot_ref: ArrayLike,
    gain: ArrayLike,
    *,
    e: Array | None = None,
    en: Array | None = None,
) -> Array:
    """Input that drives the VR point of ``q`` onto the moving point ``p_ref``.

    Parameters
    ----------
    q : array, shape (..., 3)
        Follower poses.
    offset : array, shape (..., 2)
        ``(r, l)`` clearances of each follower's VR; ``l`` must be non-zero.
    p_ref, pdot_ref : array, shape (..., 2)
        Position and velocity of the point to track (the reference robot).
    gain : array, shape (..., 2)
        ``(kx, ky)``.
    e, en : array, shape (..., 2), optional
        ``heading`` and ``normal`` of ``q[..., 2]``, if already computed.

    Returns
    -------
    u : array, shape (..., 2)
        ``(v, omega)``.
    """
    q = np.asarray(q, dtype=float)
    err = np.asarray(p_ref, dtype=float) - vr_point(q, offset, e=e, en=en)
    w = np.asarray(pdot_ref, dtype=float) + np.asarray(gain, dtype=float) * err
    return vr_inverse(q, offset, w, e=e, en=en)


def vr_sliding(
    q: ArrayLike, offset: ArrayLike, p_ref: ArrayLike, pdot_ref: ArrayLike, gain: ArrayLike, eta: float, layer: float,
    *, e: Array | None = None, en: Array | None = None,
) -> Array:
    """:func:`vr_tracking` with the sliding-mode term ``eta sat(err / layer)`` added to ``pdot_ref`` (the module
    docstring); ``eta`` [m/s] the switching gain, ``layer`` [m] the boundary layer's half-width."""
    err = np.asarray(p_ref, dtype=float) - vr_point(np.asarray(q, dtype=float), offset, e=e, en=en)
    push = np.asarray(pdot_ref, dtype=float) + eta * np.clip(err / layer, -1.0, 1.0)
    return vr_tracking(q, offset, p_ref, push, gain, e=e, en=en)
