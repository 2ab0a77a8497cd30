"""What a sweep runs: :class:`Draw` (what is drawn per trial) and :class:`SweepSpec`.

Every rule a drawn value must obey is the base scenario's own
(:meth:`formation.scenario.Scenario.validate`): a spec is checked by building
the base scenario with each offset set and with the extremes of each gain
range, and the scenario's message is reported under the spec's key
(``draw.offsets[K]``, ``draw.vr``, ``draw.ll``).
"""

from __future__ import annotations

import hashlib
import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from formation.sampling import STARTS_AROUND, trial_starts
from formation.scenario import MAX_MAGNITUDE, Scenario, ScenarioError
from formation.specs_world import ObstacleSpec
from formation.supervisor import supervisor_class
from formation.supervisor.base import UnknownSupervisorError, supervisor_problem
from formation.sweep.field import FieldDraw, draw_field, field_rng, field_world, start_region
from formation.sweep.levels import Level

__all__ = ["DEFAULT_SUPERVISORS", "MAX_TRIALS", "Draw", "SweepSpec", "check_supervisors", "trial_seeds"]

_SEED_MASK = (1 << 63) - 1  # trial seeds fit a signed 64-bit Parquet column

#: Most trials a sweep may have (``trials``, ``--trials``); checked before anything is drawn or written.
MAX_TRIALS = 10_000_000

#: The supervisors of a sweep that names none: the paper's three (VR tracking alone, its baseline, its scheme).
DEFAULT_SUPERVISORS = ("vr-only", "baseline", "proposed")


@dataclass(frozen=True)
class Draw:
    """What is drawn per trial of a sweep (``[draw]`` of a sweep spec).

    Parameters
    ----------
    radius : (float, float)
        Inner and outer radius [m] of the annulus around the reference's start
        in which each follower starts (uniform by area; no two robots closer
        than ``2D``, else the whole draw is repeated).
    heading : (float, float)
        Range [rad] of the followers' start headings, relative to the
        reference's start heading (uniform). Default: all headings.
    offsets : tuple of offset sets
        Each set holds one ``(r, l)`` per follower (priority order); each
        trial takes one set, uniformly at random. Empty (default): the base
        scenario's offsets.
    vr, ll : (float, float), optional
        Ranges of the gains: each component of ``gains.vr`` (``kx, ky``),
        respectively ``gains.ll`` (``a1, a2``), is drawn uniformly in
        ``[min, max]``, independently. ``None`` (default): the base's gains.
    levels : tuple of Level
        Settings of noise, disturbance, communication and control
        (:class:`~formation.sweep.levels.Level`); with ``L`` of them trial ``k``
        runs level ``k % L`` from the start of draw ``k // L``, so every level
        runs on the same starts. Empty (default): the base scenario's tables.
    around : {"reference", "places"}
        What ``radius`` is measured from: the reference's start (default; every follower in one
        annulus), or each follower's own place in the formation at ``t = 0`` (a team starting near its
        formation; :func:`formation.sampling.trial_starts`). ``"places"`` takes the base scenario's
        offsets, so it cannot be used with ``offsets``.
    obstacles : FieldDraw, optional
        An obstacle field drawn for every ``share`` draws (``[draw.obstacles]``,
        :mod:`formation.sweep.field`); the starts are drawn among its obstacles. ``None``
        (default): the base scenario's obstacles only.

    Raises
    ------
    ValueError
        On a bad range (``min > max``, not finite, beyond ``1e9`` in
        magnitude (:data:`formation.schema.MAX_MAGNITUDE`), a negative radius
        or a non-positive gain), or an offset set that is not a list of pairs.
    """

    radius: tuple[float, float] = (10.0, 40.0)
    heading: tuple[float, float] = (-math.pi, math.pi)
    offsets: tuple[tuple[tuple[float, float], ...], ...] = ()
    vr: tuple[float, float] | None = None
    ll: tuple[float, float] | None = None
    levels: tuple[Level, ...] = field(default=(), repr=False)  # in the fingerprint only when given
    obstacles: FieldDraw | None = field(default=None, repr=False)  # likewise
    around: str = field(default="reference", repr=False)  # likewise, when not the default

    def __post_init__(self) -> None:
        def pair(key: str, x: Any) -> tuple[float, float]:
            try:
                lo, hi = (float(v) for v in x)
            except (TypeError, ValueError):
                raise ValueError(f"{key}: expected a range (min, max), got {x!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"{key}: expected finite min <= max, got {x!r}")
            if max(abs(lo), abs(hi)) > MAX_MAGNITUDE:  # squares and differences of the draws stay finite
                raise ValueError(f"{key}: expected values of magnitude at most {MAX_MAGNITUDE:g} "
                                 f"(formation.schema.MAX_MAGNITUDE), got {x!r}")
            return lo, hi

        r_in, r_out = pair("radius", self.radius)
        if not (0.0 <= r_in < r_out):
            raise ValueError(f"radius: expected 0 <= min < max (finite), got {self.radius!r}")
        object.__setattr__(self, "radius", (r_in, r_out))
        object.__setattr__(self, "heading", pair("heading", self.heading))
        for key in ("vr", "ll"):
            x = getattr(self, key)
            if x is not None:
                lo, hi = pair(key, x)
                if lo <= 0:
                    raise ValueError(f"{key}: expected gains > 0, got {x!r}")
                object.__setattr__(self, key, (lo, hi))
        sets = []
        for k, group in enumerate(self.offsets):
            try:
                sets.append(tuple((float(r), float(l)) for r, l in group))
            except (TypeError, ValueError):
                raise ValueError(f"offsets[{k}]: expected a list of [r, l] pairs, got {group!r}") from None
            if not sets[-1]:
                raise ValueError(f"offsets[{k}]: expected a list of [r, l] pairs, got an empty list")
        object.__setattr__(self, "offsets", tuple(sets))
        if isinstance(self.levels, Level) or not isinstance(self.levels, tuple | list):
            raise ValueError(f"levels: expected a tuple of formation.sweep.Level, got {type(self.levels).__name__}")
        levels = tuple(self.levels)
        for k, level in enumerate(levels):
            if not isinstance(level, Level):
                raise ValueError(f"levels[{k}]: expected a formation.sweep.Level, got {type(level).__name__}")
            same = [j for j in range(k) if levels[j].label == level.label]
            if same:
                raise ValueError(f"levels[{k}]: the same label as levels[{same[0]}] ({level.label!r}); give each "
                                 "level its own settings or name")
        object.__setattr__(self, "levels", levels)
        if self.around not in STARTS_AROUND:
            raise ValueError(f"around: expected one of {', '.join(STARTS_AROUND)}, got {self.around!r}")
        if self.around == "places" and self.offsets:
            raise ValueError("around: places draws each start around its place from the base scenario's offsets; "
                             "it cannot be used with offsets (drawn offset sets)")
        if self.obstacles is not None and not isinstance(self.obstacles, FieldDraw):
            raise ValueError(f"obstacles: expected a formation.sweep.FieldDraw or None, got "
                             f"{type(self.obstacles).__name__}")

    def level_of(self, trial: int) -> tuple[int, int]:
        """``(draw, level)`` of trial ``trial``: the draw whose start it runs and its level (``-1``: none)."""
        n = len(self.levels)
        return (trial // n, trial % n) if n else (trial, -1)


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep runs.

    Parameters
    ----------
    base : Scenario
        Robots, reference motion, time grid and everything :class:`Draw` does
        not draw.
    trials : int
        Number of random trials, at most :data:`MAX_TRIALS` (10,000,000).
    seed : int
        Root of ``numpy.random.SeedSequence(seed).spawn(trials)``.
    supervisors : tuple of str
        Registered supervisor names; every trial runs under each.
    draw : Draw
        What is drawn per trial (default: follower starts in the annulus
        10-40 m, any heading).
    chunk : int
        Trials per batched call (and per chunk file).

    Raises
    ------
    ValueError
        On a non-positive ``trials`` or ``chunk``, more than
        :data:`MAX_TRIALS` trials, a negative ``seed``, an unknown or
        repeated supervisor, one that cannot run the base scenario (the
        backup filter on a ``bicycle``:
        :func:`~formation.supervisor.base.supervisor_problem`), or drawn values the base scenario refuses:
        offset sets that do not fit its followers or break its rules
        (``l > 0``), gain ranges whose largest value breaks its rules
        (``gain x dt < 2``), or an annulus that cannot hold the followers
        (trial 0's starts are drawn: ``draw.radius: no follower starts ...``).
    """

    base: Scenario
    trials: int
    seed: int
    supervisors: tuple[str, ...] = DEFAULT_SUPERVISORS
    draw: Draw = Draw()
    chunk: int = 250

    def __post_init__(self) -> None:
        object.__setattr__(self, "supervisors", tuple(self.supervisors))
        for key, low in (("trials", 1), ("chunk", 1), ("seed", 0)):
            x = getattr(self, key)
            if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < low:
                what = "a positive" if low else "a non-negative"
                raise ValueError(f"{key}: expected {what} integer, got {x!r}")
            object.__setattr__(self, key, int(x))
        if self.trials > MAX_TRIALS:
            raise ValueError(f"trials: expected at most {MAX_TRIALS:,} trials, got {self.trials:,}")
        if self.draw.levels and self.trials % len(self.draw.levels):
            raise ValueError(f"trials: expected a multiple of the {len(self.draw.levels)} levels of draw.levels "
                             f"(each level runs the same starts), got {self.trials}")
        check_supervisors(self.supervisors)
        _check_drawn_starts(self)
        for key, base in self.bases():  # every level takes every draw: each is checked as a scenario of its own
            _check_runnable(base, self.supervisors, key)
            try:
                _check_drawn_offsets(base, self.draw, self.supervisors)
                _check_drawn_gains(base, self.draw)
            except ValueError as err:
                raise ValueError(f"{err} (at {key})" if key else str(err)) from None

    def field(self, index: int) -> tuple[ObstacleSpec, ...]:
        """The obstacles of field ``index`` (``draw.obstacles``; none without), clear of the starts' region.

        Raises
        ------
        ValueError
            ``draw.obstacles: MESSAGE`` when the field cannot be drawn.
        """
        if self.draw.obstacles is None:
            return ()
        region = start_region(self.base, self.draw.radius[1], self.draw.around)
        try:
            return draw_field(self.base, self.draw.obstacles, field_rng(self.seed, index), index, region=region)
        except ValueError as err:
            raise ValueError(f"draw.{err}") from None

    def world(self, index: int) -> Scenario:
        """The base scenario with field ``index``'s obstacles, its followers at the starts of the field's first
        draw (the base itself without a field).

        Raises
        ------
        ValueError
            ``draw.obstacles: MESSAGE`` when the field cannot be drawn or the scenario refuses it.
        """
        if self.draw.obstacles is None:
            return self.base
        first = index * self.draw.obstacles.share  # its starts as formation.sweep.draw_trial draws them first
        rng = np.random.default_rng(int(trial_seeds(self.seed, [first])[0]))
        starts = trial_starts(self.base, rng, radius=self.draw.radius, heading=self.draw.heading,
                              around=self.draw.around)
        try:
            return field_world(self.base, self.field(index), starts)
        except ScenarioError as err:
            raise ValueError(f"draw.obstacles: field {index}: {err.key}: {err.message}") from None

    def check_fields(self) -> None:
        """Draw every field of the sweep (``draw.obstacles``; a few hundredths of a second each): the first that
        cannot be drawn raises ``ValueError`` (``draw.obstacles: field F: ...``). :func:`run_sweep` calls it
        before it writes anything; reading the spec draws field 0 only."""
        if self.draw.obstacles is None:
            return
        draws = -(-self.trials // max(len(self.draw.levels), 1))
        for f in range(-(-draws // self.draw.obstacles.share)):
            self.field(f)

    def bases(self) -> list[tuple[str, Scenario]]:
        """The base scenario at each level (``draw.levels[K]``), or the base alone (key ``""``); with a drawn
        field, with field 0's obstacles (what a supervisor or an engine refuses of obstacles is seen).

        Raises
        ------
        ValueError
            ``draw.levels[K].TABLE.KEY: MESSAGE`` for a level the scenario's rules refuse.
        """
        base = self.world(0)
        if not self.draw.levels:
            return [("", base)]
        out = []
        for k, level in enumerate(self.draw.levels):
            try:
                out.append((f"draw.levels[{k}]", level.apply(base)))
            except ScenarioError as err:
                raise ValueError(f"draw.levels[{k}].{err.key}: {err.message}") from None
        return out

    @property
    def chunks(self) -> int:
        """Number of chunks, ``ceil(trials / chunk)``."""
        return -(-self.trials // self.chunk)

    def chunk_trials(self, index: int) -> range:
        """Trial numbers of chunk ``index``."""
        return range(index * self.chunk, min((index + 1) * self.chunk, self.trials))

    def fingerprint(self) -> str:
        """A hash of everything that determines the rows (not of how they are computed).

        Of the resolved spec: the base scenario's values, not the path its
        file was given by (``source``), so ``sub/s.toml`` and ``$PWD/sub/s.toml``
        are the same sweep.
        """
        text = repr((replace(self.base, source=""), self.trials, self.seed, self.draw, self.chunk)
                    + ((self.draw.levels,) if self.draw.levels else ())
                    + ((self.draw.obstacles,) if self.draw.obstacles is not None else ())
                    + ((self.draw.around,) if self.draw.around != "reference" else ()))
        return hashlib.sha256(text.encode()).hexdigest()


def check_supervisors(names: tuple[str, ...]) -> None:
    """Refuse an empty list, an unregistered name or a repeated one (key ``supervisors``).

    The one place sweep code says ``unknown supervisor``.

    Raises
    ------
    ValueError
        ``supervisors: MESSAGE``.
    """
    if not names:
        raise ValueError("supervisors: expected at least one supervisor name")
    for s in names:
        try:
            supervisor_class(s)
        except UnknownSupervisorError as err:
            raise ValueError(f"supervisors: {err}") from None
    if len(set(names)) != len(names):
        raise ValueError(f"supervisors: names repeat in {list(names)}")


def _check_runnable(base: Scenario, names: tuple[str, ...], level: str = "") -> None:
    """Each supervisor must run the base scenario (:func:`~formation.supervisor.base.supervisor_problem`), at
    each level (``level``: its key, ``draw.levels[K]``).

    Draws change starts, offsets and gains only, never what a supervisor
    refuses (the robot model, the reference's motion, the limits, ``dt``).
    """
    plant, params = base.to_plant(), dict(base.supervisor_params)
    at = f" at {level}" if level else ""
    for s in names:
        problem = supervisor_problem(s, params, plant)
        if problem is not None:
            raise ValueError(f"supervisors: {s!r} cannot run scenario {base.name!r}{at} ({problem[0]}: {problem[1]})")


def trial_seeds(seed: int, trials: int | Iterable[int]) -> np.ndarray:
    """Integer seed of each trial, from ``SeedSequence(seed).spawn``: of ``range(trials)``, or of the given trials.

    Each is 63 bits of the trial's child sequence's state; the trial's
    generator is ``numpy.random.default_rng(seed)``. Child ``k`` of
    ``SeedSequence(seed).spawn(n)`` is ``SeedSequence(seed, spawn_key=(k,))``,
    which is what is computed here: a chunk's seeds never need the children
    of the other trials (``trial_seeds(s, range(a, b))`` equals
    ``trial_seeds(s, b)[a:]``), so no sweep spawns all its trials up front.
    """
    idx = range(trials) if isinstance(trials, int) else trials
    return np.array(
        [int(np.random.SeedSequence(seed, spawn_key=(k,)).generate_state(1, np.uint64)[0]) & _SEED_MASK for k in idx],
        dtype=np.int64,
    )


def _check_drawn_starts(spec: SweepSpec) -> None:
    """Trial 0's follower starts must be found (``draw.radius``): an annulus too small for the robots fails here.

    :func:`formation.sampling.trial_starts` gives up after ``max_draws``; its
    message is said of ``draw.radius``, before anything runs or is written.
    """
    rng = np.random.default_rng(int(trial_seeds(spec.seed, range(1))[0]))
    try:
        trial_starts(spec.base, rng, radius=spec.draw.radius, heading=spec.draw.heading, around=spec.draw.around)
    except ValueError as err:
        raise ValueError(f"draw.radius: {err}") from None


def _check_drawn_offsets(base: Scenario, draw: Draw, supervisors: tuple[str, ...] = ()) -> None:
    """Each offset set must fit the base's followers and pass its rules (``draw.offsets[K]``), and every one of
    ``supervisors`` must run it (``groups``: each member behind its leader)."""
    n = len(base.followers)
    for k, group in enumerate(draw.offsets):
        if len(group) != n:
            raise ValueError(
                f"draw.offsets[{k}]: expected {n} [r, l] pairs (one per follower of {base.name!r}), "
                f"got {len(group)}"
            )
        followers = tuple(replace(f, offset=o) for f, o in zip(base.followers, group, strict=True))
        for name in supervisors or (base.supervisor,):  # the scenario's rules, and what each supervisor refuses
            try:
                replace(base, supervisor=name, followers=followers)
            except ScenarioError as err:
                raise ValueError(f"draw.offsets[{k}]: {err.message}") from None


def _check_drawn_gains(base: Scenario, draw: Draw) -> None:
    """Each gain range must pass the base's rules at its extremes (``draw.vr``, ``draw.ll``).

    The base scenario is built with the range's ``(min, max)`` as its gains;
    the rules (gains > 0, ``gain x dt < 2``) are the scenario's alone, whose
    message is said of the range (:func:`_range_message`).
    """
    for key in ("vr", "ll"):
        extremes = getattr(draw, key)
        if extremes is None:
            continue
        try:
            replace(base, gains=base.gains.replace(**{key: extremes}))
        except ScenarioError as err:
            raise ValueError(f"draw.{key}: {_range_message(key, err.message)}") from None


def _range_message(key: str, message: str) -> str:
    """The scenario's message on ``gains.KEY`` said of the drawn range ``draw.KEY``.

    ``expected gain x dt < 2 (...), got K x DT = V; lower gains.vr or sim.dt``
    becomes ``expected max gain x dt < 2 (...), got K x DT = V; lower the max
    of draw.vr or dt`` (``K``: the range's max, the gain that breaks the rule).
    """
    return message.replace("expected gain x dt", "expected max gain x dt", 1).replace(
        f"lower gains.{key} or sim.dt", f"lower the max of draw.{key} or dt"
    )
