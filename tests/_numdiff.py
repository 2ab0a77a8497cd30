"""Numerical differentiation shared by the equation tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def ddt(f: Callable[[float], Array], t: float, h: float) -> Array:
    """Fourth-order central difference ``f'(t)`` (truncation ``h**4 f^(5) / 30``).

    Parameters
    ----------
    f : callable
        Function of one scalar returning an array.
    t : float
        Where to differentiate.
    h : float
        Difference step.

    Returns
    -------
    ndarray
        Approximate derivative, same shape as ``f(t)``.
    """
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)
