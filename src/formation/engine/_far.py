"""Whether the safety filter can keep a step's nominal commands without looking further (``far_apart``).

A shortcut of :func:`formation.engine._filter.filter_step`, not a stage of the numpy filter: it answers
``True`` only where :func:`formation.safety.filter.filter_inputs` surely corrects nothing, so both
engines decide alike (any doubt falls to the filter).
"""

from __future__ import annotations

import math

from numba import njit

from formation.engine._pairs import distance
from formation.engine._scalar import beyond, clip, maximum

_inline = njit(inline="always", cache=True, error_model="numpy")

#: Codes of ``FilterParams.prediction`` (0: no filter).
FILTERED, PREVIOUS = 1, 2


@_inline
def _moves(x, u, vel_prev, vmax: float, dt: float, prediction: int) -> tuple[float, float]:
    """The largest ``|v| dt`` a robot's nominal arc (or prediction) can move it, and ``max |x| + |y|`` (for sizes).

    As :func:`far_apart` takes them: the reference's input unclipped, a
    follower's clipped, a robot above with ``prediction = "previous"`` its
    last input. NaN gives NaN (every test that uses it then fails).
    """
    sp = abs(u[0, 0]) * dt
    ext = abs(x[0, 0]) + abs(x[0, 1])
    for i in range(1, x.shape[0]):
        sp = maximum(sp, abs(clip(u[i, 0], -vmax, vmax)) * dt)
        if prediction == PREVIOUS:
            sp = maximum(sp, abs(clip(vel_prev[i, 0], -vmax, vmax)) * dt)
        ext = maximum(ext, abs(x[i, 0]) + abs(x[i, 1]))
    return sp, ext


@_inline
def far_apart(x, u, vel_prev, rho, mv: tuple[float, float, int, bool], sk: tuple[float, float], cut: float,
              near) -> bool:
    """Whether no follower's nominal endpoint can come within ``R_ij`` of a robot above (the filter keeps ``u``).

    A robot's exact arc over the step moves it at most ``|v| dt`` (``|sinc| <= 1``), so a pair whose
    distance now, less both robots' moves, exceeds ``R_ij`` by more than any rounding (``1e-9`` of the
    coordinates, speeds and ``R_ij``) passes :func:`filter_step`'s test; when every pair passes, nothing
    is corrected and the predictions are never read. NaN fails every comparison: such a step is filtered.
    With ``kappa = 1``, where every pair off the near list (surely farther than ``cut``,
    :mod:`formation.engine._pairs`) passes the test at the largest moves (margins ``1e-12``, ``1e-9``),
    only the near pairs are tested; otherwise every pair is, one whose squared distance is surely above its
    bound (``1e-6`` margin) without its ``hypot``. (Only a shortcut: any doubt falls to the filter.)
    ``mv`` is ``(vmax, dt, prediction, below)``, ``sk`` ``(s, kappa)``; ``below``: the robots below stand still
    in the tests of the robots above (``clear_below = "always"``), so a robot above is also bounded by its own
    nominal speed where ``prediction = "previous"`` predicts it by its last input.
    """
    vmax, dt, prediction, _ = mv
    s, kappa = sk
    N = x.shape[0]
    if kappa == 1.0:
        sp, ext = _moves(x, u, vel_prev, vmax, dt, prediction)
        if cut * (1.0 - 1e-12) - 2.0 * sp > (s + 1e-9 * (1.0 + 2.0 * ext + abs(s) + 2.0 * sp)) * (1.0 + 1e-9):
            P0 = N * (N - 1) // 2
            for i in range(1, N):
                sp_i = abs(clip(u[i, 0], -vmax, vmax)) * dt
                for k in range(near[P0 + i], near[P0 + i + 1]):
                    j = near[k]
                    if not _pair_passes(x, u, vel_prev, rho, mv, sk, i, j, sp_i):
                        return False
            return True
    for i in range(1, N):
        sp_i = abs(clip(u[i, 0], -vmax, vmax)) * dt
        for j in range(i):
            if not _pair_passes(x, u, vel_prev, rho, mv, sk, i, j, sp_i):
                return False
    return True


@_inline
def _pair_passes(x, u, vel_prev, rho, mv: tuple[float, float, int, bool], sk: tuple[float, float], i: int, j: int,
                 sp_i: float) -> bool:
    """:func:`far_apart`'s test of one pair ``j < i`` (``sp_i``: follower ``i``'s move; ``mv``, ``sk`` as there)."""
    vmax, dt, prediction, below = mv
    s, kappa = sk
    if j == 0:
        sp_j = abs(u[0, 0]) * dt
    elif prediction == PREVIOUS:
        sp_j = abs(clip(vel_prev[j, 0], -vmax, vmax)) * dt
        if below:
            sp_j = maximum(sp_j, abs(clip(u[j, 0], -vmax, vmax)) * dt)
    else:
        sp_j = abs(clip(u[j, 0], -vmax, vmax)) * dt
    ax = abs(x[i, 0]) + abs(x[i, 1]) + abs(x[j, 0]) + abs(x[j, 1])
    if kappa == 1.0:
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        bound = s + 1e-9 * (1.0 + ax + abs(s) + sp_i + sp_j) + sp_i + sp_j
        if beyond(dx * dx + dy * dy, bound * (1.0 + 1e-6)):
            return True
    r = rho[i, j]
    if r == math.inf:
        r = distance(x, i, j)
    R = s if kappa == 1.0 else s + (1.0 - kappa) * (r - s)
    size = 1.0 + ax + abs(R) + sp_i + sp_j
    return r - sp_i - sp_j > R + 1e-9 * size
