"""Random scenario batches for Monte Carlo studies.

Randomness comes only from an explicit :class:`numpy.random.Generator`
(an integer seed is refused: pass ``numpy.random.default_rng(seed)``).
Everything is bounded before anything is drawn: at most :data:`MAX_STARTS`
scenarios, an annulus within :data:`formation.schema.MAX_MAGNITUDE`.
"""

from __future__ import annotations

import numbers
from dataclasses import replace
from typing import Any

import numpy as np

from formation.collision import pairwise_distances
from formation.kinematics import vrr_point
from formation.plant import Plant
from formation.scenario import MAX_MAGNITUDE, Scenario

__all__ = ["MAX_STARTS", "STARTS_AROUND", "random_starts", "trial_starts"]

#: What a trial's follower starts are drawn around (:func:`trial_starts`'s ``around``).
STARTS_AROUND = ("reference", "places")

#: Most scenarios :func:`random_starts` draws at once (as many as a sweep's trials, ``formation.sweep.MAX_TRIALS``):
#: about 0.5 kB per scenario of three robots while drawing; change it from Python if you have the memory.
MAX_STARTS = 10_000_000


def random_starts(
    base: Scenario,
    n: int,
    rng: np.random.Generator,
    *,
    radius: tuple[float, float] = (10.0, 40.0),
    min_gap: float | None = None,
    max_draws: int = 10_000,
) -> Plant:
    """``n`` copies of ``base`` with followers started at random around the reference.

    Each follower's start position is uniform (by area) in the annulus
    ``radius`` around the reference's start, its heading uniform in
    ``[-pi, pi)``. Draws in which a follower's body touches one of the
    scenario's obstacles, or in which two robots start closer than ``min_gap``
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
    max_draws : int
        Give up after this many rounds of drawing (each round draws again
        every scenario still overlapping), as :func:`trial_starts` does.

    Returns
    -------
    Plant
        A batch of ``n`` scenarios.

    Raises
    ------
    TypeError
        For a ``base`` that is not a :class:`~formation.scenario.Scenario`,
        an ``rng`` that is not a :class:`numpy.random.Generator`, or an
        ``n`` or ``max_draws`` that is not an integer.
    ValueError
        When some scenario found no draw without overlap in ``max_draws``
        rounds (the annulus is too small for the followers); for ``n`` not
        in ``[1, MAX_STARTS]``, ``max_draws < 1`` or a bad annulus (not
        ``0 <= min < max <= 1e9``).
    """
    r_in, r_out = _check("random_starts", base, rng, radius, max_draws)
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise TypeError(f"random_starts: n must be an int, got {type(n).__name__}")
    if not 1 <= n <= MAX_STARTS:
        raise ValueError(f"random_starts: n: expected 1 to {MAX_STARTS:,} scenarios "
                         f"(formation.sampling.MAX_STARTS), got {n:,}")
    n = int(n)
    plant = base.to_plant()
    N = plant.N
    gap = 2.0 * base.robot.D if min_gap is None else float(min_gap)
    q0 = plant.repeat(n).q0.copy()
    todo = np.arange(n)
    ref = q0[:, 0, :2]
    for _ in range(max_draws):
        if not todo.size:
            break
        m = todo.size
        rr = np.sqrt(rng.uniform(r_in**2, r_out**2, size=(m, N - 1)))
        phi = rng.uniform(-np.pi, np.pi, size=(m, N - 1))
        q0[todo, 1:, 0] = ref[todo, None, 0] + rr * np.cos(phi)
        q0[todo, 1:, 1] = ref[todo, None, 1] + rr * np.sin(phi)
        q0[todo, 1:, 2] = rng.uniform(-np.pi, np.pi, size=(m, N - 1))
        p = q0[todo, :, :2]
        dist = pairwise_distances(p)
        dist[:, np.arange(N), np.arange(N)] = np.inf
        bad = dist.min(axis=(1, 2)) < gap
        if plant.obstacles is not None:  # a follower's body touching an obstacle: drawn again
            bad |= plant.obstacles.signed_distance(p[:, 1:]).min(axis=(1, 2), initial=np.inf) < base.robot.D
        todo = todo[bad]
    if todo.size:
        raise _no_starts(gap, max_draws, r_in, r_out)
    return replace(plant.repeat(n), q0=q0)


def trial_starts(
    base: Scenario,
    rng: np.random.Generator,
    *,
    radius: tuple[float, float] = (10.0, 40.0),
    heading: tuple[float, float] = (-np.pi, np.pi),
    min_gap: float | None = None,
    max_draws: int = 10_000,
    around: str = "reference",
) -> np.ndarray:
    """One trial's follower start poses, drawn from that trial's own generator.

    The same distribution as :func:`random_starts` (position uniform by area
    in the annulus ``radius`` around the reference's start, heading uniform
    in ``heading`` (default ``[-pi, pi)``) relative to the reference's, the
    whole draw repeated while two robots start closer than ``min_gap`` or a
    follower's body touches one of the scenario's obstacles at ``t = 0``), but
    for a single trial: every number comes from
    ``rng``, so a trial's poses depend only on its generator, never on which
    other trials are drawn with it (see :mod:`formation.sweep`).

    Parameters
    ----------
    base : Scenario
        Gives the reference's start, the number of followers and ``D``.
    rng : numpy.random.Generator
        The trial's generator.
    radius : (float, float)
        Inner and outer radius of the annulus [m].
    heading : (float, float)
        Range of the followers' start headings relative to the reference's
        start heading [rad].
    min_gap : float, optional
        Smallest allowed start distance between any two robots [m]
        (default ``2D``).
    max_draws : int
        Give up after this many draws.
    around : {"reference", "places"}
        The centre of each follower's annulus: the reference's start (default), or the follower's own place
        in the formation at ``t = 0`` (its offset from the reference's start pose, :func:`formation.kinematics.
        vrr_point`).

    Returns
    -------
    numpy.ndarray
        Follower poses ``(x, y, theta)``, shape (N - 1, 3), in priority order.

    Raises
    ------
    TypeError, ValueError
        As :func:`random_starts`; ``ValueError`` when no draw without overlap
        was found in ``max_draws`` attempts (the annulus is too small for
        the followers).
    """
    r_in, r_out = _check("trial_starts", base, rng, radius, max_draws)
    n = len(base.followers)
    gap = 2.0 * base.robot.D if min_gap is None else float(min_gap)
    ref = np.asarray(base.reference.pose[:2], dtype=float)
    theta0 = float(base.reference.pose[2])
    if around not in STARTS_AROUND:
        raise ValueError(f"trial_starts: around: expected one of {', '.join(STARTS_AROUND)}, got {around!r}")
    centre = ref if around == "reference" else vrr_point(np.asarray(base.reference.pose, dtype=float)[None],
                                                        np.array([f.offset for f in base.followers], dtype=float))
    h_lo, h_hi = (float(h) for h in heading)
    obs = base.obstacle_set()  # None without obstacles: then the draws are what they were without the test
    for _ in range(max_draws):
        rr = np.sqrt(rng.uniform(r_in**2, r_out**2, size=n))
        phi = rng.uniform(-np.pi, np.pi, size=n)
        theta = theta0 + rng.uniform(h_lo, h_hi, size=n)
        pts = np.vstack([ref, centre + rr[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])])
        dist = pairwise_distances(pts[None])[0]
        dist[np.arange(n + 1), np.arange(n + 1)] = np.inf
        if dist.min() >= gap and (obs is None or obs.signed_distance(pts[1:]).min() >= base.robot.D):
            return np.column_stack([pts[1:], theta])
    raise _no_starts(gap, max_draws, r_in, r_out)


def _check(fn: str, base: Any, rng: Any, radius: Any, max_draws: Any) -> tuple[float, float]:
    """The arguments both samplers (``fn``) share, checked (TypeError, ValueError naming each); the annulus."""
    if not isinstance(base, Scenario):
        raise TypeError(f"{fn}: base must be a formation.Scenario, got {type(base).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{fn}: rng must be a numpy.random.Generator, got {type(rng).__name__}; "
                        "pass numpy.random.default_rng(seed)")
    if isinstance(max_draws, bool) or not isinstance(max_draws, numbers.Integral):
        raise TypeError(f"{fn}: max_draws must be an int, got {type(max_draws).__name__}")
    if max_draws < 1:
        raise ValueError(f"{fn}: max_draws: expected an integer >= 1, got {max_draws}")
    try:
        r_in, r_out = (float(r) for r in radius)
    except (TypeError, ValueError):
        raise TypeError(f"{fn}: radius must be a pair (min, max) of numbers, got {radius!r}") from None
    if not (0.0 <= r_in < r_out <= MAX_MAGNITUDE):
        raise ValueError(f"{fn}: radius: expected 0 <= min < max <= {MAX_MAGNITUDE:g}, got {radius!r}")
    return r_in, r_out


def _no_starts(gap: float, max_draws: int, r_in: float, r_out: float) -> ValueError:
    """The error of a sampling loop that gave up: the annulus cannot hold the robots."""
    return ValueError(
        f"no follower starts at least {gap:g} m apart found in {max_draws} draws "
        f"in the annulus {r_in:g}-{r_out:g} m; widen the annulus"
    )
