"""Random scenario batches for Monte Carlo studies.

Randomness comes only from an explicit :class:`numpy.random.Generator`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from formation.collision import pairwise_distances
from formation.plant import Plant
from formation.scenario import Scenario

__all__ = ["random_starts"]


def random_starts(
    base: Scenario,
    n: int,
    rng: np.random.Generator,
    *,
    radius: tuple[float, float] = (10.0, 40.0),
    min_gap: float | None = None,
) -> Plant:
    """``n`` copies of ``base`` with followers started at random around the reference.

    Each follower's start position is uniform (by area) in the annulus
    ``radius`` around the reference's start, its heading uniform in
    ``[-pi, pi)``. Draws in which two robots start closer than ``min_gap``
    (default ``2D``: no initial overlap) are drawn again.

    Parameters
    ----------
    base : Scenario
        Gives robots, offsets, gains, reference motion and time grid.
    n : int
        Number of scenarios.
    rng : numpy.random.Generator
    radius : (float, float)
        Inner and outer radius of the annulus [m].
    min_gap : float, optional
        Smallest allowed start distance between any two robots [m].

    Returns
    -------
    Plant
        A batch of ``n`` scenarios.
    """
    plant = base.to_plant()
    N = plant.N
    gap = 2.0 * base.robot.D if min_gap is None else float(min_gap)
    r_in, r_out = radius
    q0 = plant.repeat(n).q0.copy()
    todo = np.arange(n)
    ref = q0[:, 0, :2]
    while todo.size:
        m = todo.size
        rr = np.sqrt(rng.uniform(r_in**2, r_out**2, size=(m, N - 1)))
        phi = rng.uniform(-np.pi, np.pi, size=(m, N - 1))
        q0[todo, 1:, 0] = ref[todo, None, 0] + rr * np.cos(phi)
        q0[todo, 1:, 1] = ref[todo, None, 1] + rr * np.sin(phi)
        q0[todo, 1:, 2] = rng.uniform(-np.pi, np.pi, size=(m, N - 1))
        p = q0[todo, :, :2]
        dist = pairwise_distances(p)
        dist[:, np.arange(N), np.arange(N)] = np.inf
        todo = todo[dist.min(axis=(1, 2)) < gap]
    return replace(plant.repeat(n), q0=q0)
