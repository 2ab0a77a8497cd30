"""Obstacle fields drawn for a sweep: ``[draw.obstacles]`` (:class:`FieldDraw`).

A sweep spec's ``[draw.obstacles]`` table draws a field of circles and
polygons in a box (``area``) for every trial, or for every ``share``
consecutive draws. Field ``f`` has a generator of its own,
``default_rng(SeedSequence(seed, spawn_key=(FIELD_KEY, f)))``, so a field
depends only on ``(spec.seed, f)`` and the base scenario, never on the chunk
or on the trials drawn with it. The trial's starts are then drawn from the
trial's own generator as without a field, among the field's obstacles (a
follower's body touching one at ``t = 0`` redraws the start,
:func:`formation.sampling.trial_starts`).

Each obstacle is drawn until it is placed (at most :data:`MAX_TRIES` tries):
polygons first, then circles; its centre uniform in ``area``. A circle's
radius is uniform in ``radius``. A polygon has ``sides`` vertices at evenly
spaced bearings from its centre, each bearing moved by up to a quarter of
the spacing and each vertex at a distance uniform in ``size``: a polygon
star-shaped from its centre (its edges never cross), convex or not. An
obstacle is placed when its enclosing circle (the circle's own, a polygon's
about its centre with its farthest vertex's distance) keeps

* ``D + clearance`` from the region the starts are drawn from (the
  ``region`` discs: the annulus's outer disc round the reference's start, or
  one round each follower's place, :func:`start_region`), from the
  reference's start and from the reference's path over the whole run
  (exactly, as :func:`formation.scenario_obstacles.reference_clearance` gives
  it);
* ``spacing`` from the enclosing circles of the obstacles placed before and
  from the base scenario's own obstacles (at ``t = 0``).

The enclosing circle is a bound: the obstacle itself keeps at least as much.
No start is drawn near an obstacle, so a trial's starts are those of the same
spec without the field. The obstacles are named ``polygon1``, ... then
``circle1``, ... (a name the base scenario already uses is skipped) and come
after the base scenario's own.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.obstacles import Obstacles
from formation.scenario_obstacles import reference_clearance
from formation.specs_world import ObstacleSpec

if TYPE_CHECKING:
    from formation.scenario import Scenario

__all__ = ["FIELD_KEY", "MAX_TRIES", "MIN_SIZE", "FieldDraw", "draw_field", "field_rng", "field_world", "start_region"]

#: The first word of a field's spawn key: trials' keys have one word, so no field shares a trial's stream.
FIELD_KEY = 0x6669656C64
#: Tries per obstacle before the field is given up (the message names what to change).
MAX_TRIES = 1000
#: Most obstacles a field may draw.
MAX_OBSTACLES = 1000
#: Most vertices of a drawn polygon.
MAX_SIDES = 64
#: Smallest radius or vertex distance [m]: a polygon smaller than this may round to no area.
MIN_SIZE = 1e-3


def _pair(key: str, x: Any, positive: bool) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in x)
    except (TypeError, ValueError):
        raise ValueError(f"{key}: expected a range [min, max], got {x!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi and abs(lo) <= 1e9 and abs(hi) <= 1e9):
        raise ValueError(f"{key}: expected finite min <= max of magnitude at most 1e9, got {x!r}")
    if positive and not lo >= MIN_SIZE:
        raise ValueError(f"{key}: expected sizes of at least {MIN_SIZE:g} m, got {x!r}")
    return lo, hi


def _count(key: str, x: Any, low: int, high: int) -> int:
    if isinstance(x, bool) or not isinstance(x, numbers.Integral) or not low <= int(x) <= high:
        raise ValueError(f"{key}: expected an integer from {low} to {high:,}, got {x!r}")
    return int(x)


@dataclass(frozen=True)
class FieldDraw:
    """An obstacle field drawn per trial of a sweep (``[draw.obstacles]``; the module's docstring says how).

    Parameters
    ----------
    area : (x0, y0, x1, y1)
        The box in which the obstacles' centres are drawn [m].
    circles, polygons : int
        How many of each (at least one obstacle in all).
    radius : (float, float)
        Range of a circle's radius [m].
    size : (float, float)
        Range of a polygon vertex's distance from the polygon's centre [m].
    sides : int
        Vertices of each polygon (3 to 64).
    clearance : float
        Kept beyond ``D`` from every robot's start in the base scenario and from the reference's path [m].
    spacing : float
        Kept between the enclosing circles of two obstacles [m].
    share : int
        Consecutive draws that share one field: draw ``d`` (trial ``d`` without levels) has field ``d // share``.

    Raises
    ------
    ValueError
        ``KEY: MESSAGE`` on a value out of its range.
    """

    area: tuple[float, float, float, float]
    circles: int = 0
    polygons: int = 0
    radius: tuple[float, float] = (1.0, 3.0)
    size: tuple[float, float] = (3.0, 6.0)
    sides: int = 6
    clearance: float = 1.0
    spacing: float = 0.0
    share: int = 1

    def __post_init__(self) -> None:
        try:
            x0, y0, x1, y1 = (float(v) for v in self.area)
        except (TypeError, ValueError):
            raise ValueError(f"area: expected a box [x0, y0, x1, y1], got {self.area!r}") from None
        if not (all(math.isfinite(v) and abs(v) <= 1e9 for v in (x0, y0, x1, y1)) and x0 < x1 and y0 < y1):
            raise ValueError(f"area: expected a box [x0, y0, x1, y1] with x0 < x1 and y0 < y1 (finite, of "
                             f"magnitude at most 1e9), got {self.area!r}")
        object.__setattr__(self, "area", (x0, y0, x1, y1))
        for key in ("circles", "polygons"):
            object.__setattr__(self, key, _count(key, getattr(self, key), 0, MAX_OBSTACLES))
        if not 1 <= self.circles + self.polygons <= MAX_OBSTACLES:
            raise ValueError(f"circles: expected circles + polygons from 1 to {MAX_OBSTACLES:,}, got "
                             f"{self.circles} + {self.polygons}")
        object.__setattr__(self, "radius", _pair("radius", self.radius, True))
        object.__setattr__(self, "size", _pair("size", self.size, True))
        object.__setattr__(self, "sides", _count("sides", self.sides, 3, MAX_SIDES))
        object.__setattr__(self, "share", _count("share", self.share, 1, 10_000_000))
        for key in ("clearance", "spacing"):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, numbers.Real) or not 0.0 <= float(x) <= 1e9:
                raise ValueError(f"{key}: expected a distance from 0 to 1e9 m, got {x!r}")
            object.__setattr__(self, key, float(x))

    def field_of(self, draw: int) -> int:
        """The field of draw ``draw``: ``draw // share``."""
        return draw // self.share

    def record(self) -> dict[str, Any]:
        """Its values as ``sweep.json`` keeps them (``FieldDraw(**record)`` rebuilds it)."""
        return {"area": list(self.area), "circles": self.circles, "polygons": self.polygons,
                "radius": list(self.radius), "size": list(self.size), "sides": self.sides,
                "clearance": self.clearance, "spacing": self.spacing, "share": self.share}


def field_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of field ``index`` of a sweep of seed ``seed`` (its own stream, see the module)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(FIELD_KEY, index)))


def start_region(base: Scenario, radius: float, around: str = "reference") -> tuple[np.ndarray, float]:
    """The discs the starts are drawn in: centres (M, 2) and their radius ``radius`` (the annulus's outer one).

    ``around = "reference"``: the disc round the reference's start; ``"places"``: one round each follower's
    place at ``t = 0`` (:func:`formation.sampling.trial_starts`).
    """
    from formation.kinematics import vrr_point

    ref = np.asarray(base.reference.pose, dtype=float)
    if around == "places":
        return np.asarray(vrr_point(ref[None], np.array([f.offset for f in base.followers], dtype=float))), radius
    return ref[None, :2], radius


def draw_field(base: Scenario, spec: FieldDraw, rng: np.random.Generator, index: int = 0, *,
               region: tuple[np.ndarray, float] | None = None) -> tuple[ObstacleSpec, ...]:
    """The obstacles of one field, drawn from ``rng`` clear of ``region`` (:func:`start_region`; default: the
    reference's start alone) and of the reference's start and path.

    Raises
    ------
    ValueError
        ``obstacles: MESSAGE`` when an obstacle finds no place in :data:`MAX_TRIES` tries (field ``index``).
    """
    clear = base.robot.D + spec.clearance
    centres, reach = region if region is not None else (np.empty((0, 2)), 0.0)
    keep = np.vstack([np.asarray(base.reference.pose, dtype=float)[None, :2], centres])  # (M + 1, 2)
    keep_r = np.r_[0.0, np.full(len(centres), float(reach))]
    own = base.obstacle_set()
    u0, schedule = base.reference_inputs()
    path = None
    if schedule is not None:
        from formation.reference_path import pieces

        path = pieces(np.asarray(base.reference.pose, dtype=float), u0, schedule, base.sim.dt, base.sim.steps)
    used = set(base.names) | set(base.obstacle_names)
    placed: list[tuple[float, float, float]] = []
    out: list[ObstacleSpec] = []
    x0, y0, x1, y1 = spec.area
    for kind, count in (("polygon", spec.polygons), ("circle", spec.circles)):
        number = 0
        for j in range(count):
            number += 1
            while f"{kind}{number}" in used:
                number += 1
            name = f"{kind}{number}"
            for _ in range(MAX_TRIES):
                c = rng.uniform((x0, y0), (x1, y1))
                if kind == "circle":
                    r = float(rng.uniform(*spec.radius))
                    shape = ObstacleSpec(kind="circle", name=name, center=(float(c[0]), float(c[1])), radius=r)
                else:
                    shape, r = _polygon(rng, c, spec, name)
                if _fits(c, r, placed, (keep, keep_r), own, clear, spec.spacing, base, u0, path):
                    placed.append((float(c[0]), float(c[1]), r))
                    out.append(shape)
                    break
            else:
                raise ValueError(f"obstacles: field {index}: {kind} {j + 1} found no place in {MAX_TRIES:,} tries "
                                 f"(its enclosing circle {clear:g} m from the starts' region and from the "
                                 f"reference's path, {spec.spacing:g} m from the others); enlarge area, or lower "
                                 "circles, polygons, radius, size, clearance or spacing")
    return tuple(out)


def _polygon(rng: np.random.Generator, c: np.ndarray, spec: FieldDraw, name: str) -> tuple[ObstacleSpec, float]:
    """A polygon star-shaped from ``c``: its vertices at jittered even bearings, distances uniform in ``size``."""
    n = spec.sides
    step = 2.0 * np.pi / n
    bearing = rng.uniform(-np.pi, np.pi) + step * (np.arange(n) + rng.uniform(-0.25, 0.25, size=n))
    dist = rng.uniform(spec.size[0], spec.size[1], size=n)
    vertices = tuple((float(c[0] + d * np.cos(b)), float(c[1] + d * np.sin(b))) for b, d in zip(bearing, dist,
                                                                                              strict=True))
    return ObstacleSpec(kind="polygon", name=name, vertices=vertices), float(dist.max())


def _fits(c: np.ndarray, r: float, placed: list[tuple[float, float, float]], keep: tuple[np.ndarray, np.ndarray],
          own: Obstacles | None, clear: float, spacing: float, base: Scenario, u0: np.ndarray,
          path: Any) -> bool:
    """Whether the enclosing circle ``(c, r)`` keeps its distances (the module's docstring); ``keep`` the discs
    (centres, radii) of the starts."""
    if np.any(np.hypot(*(keep[0] - c).T) - keep[1] - r < clear):
        return False
    if placed:
        other = np.asarray(placed)  # (P, 3): centre x, y and the enclosing radius last
        if np.any(np.hypot(*(other[:, :-1] - c).T) - other[:, -1] - r < spacing):
            return False
    if own is not None and np.any(own.signed_distance(c, 0.0) - r < spacing):
        return False
    disc = Obstacles.from_shapes([{"kind": "circle", "name": "disc", "center": [float(c[0]), float(c[1])],
                                   "radius": r}])
    d, _ = reference_clearance(disc, base.reference.pose, u0.tolist(), base.sim.duration, path)
    return bool(d[0] >= clear)


def field_world(base: Scenario, obstacles: tuple[ObstacleSpec, ...], starts: np.ndarray | None = None) -> Scenario:
    """``base`` with a field's obstacles after its own, its followers at ``starts`` (N - 1, 3) if given
    (validated as a scenario: no body may touch an obstacle at the start)."""
    if not obstacles:
        return base
    followers = base.followers if starts is None else tuple(
        replace(f, pose=(float(p[0]), float(p[1]), float(p[2]))) for f, p in zip(base.followers, starts, strict=True))
    return replace(base, followers=followers, obstacles=base.obstacles + obstacles)
