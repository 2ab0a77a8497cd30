"""Per-trial draws: seeds, starts, offsets and gains of each trial, and the columns that record them.

``numpy.random.SeedSequence(seed).spawn(trials)`` gives each trial its own
child; the child's state gives the trial's integer seed (:func:`trial_seeds`)
and the trial's generator is ``numpy.random.default_rng(seed)``, from which
:func:`draw_trial` draws. A trial's draw therefore depends only on
``(spec.seed, trial)``, never on the chunk size or the executor. With
``L`` levels (``draw.levels``) trial ``k`` takes draw ``k // L`` (drawn from
that trial's generator) at level ``k % L``, and its own seed for its noise.
With a drawn obstacle field (``draw.obstacles``), draw ``d`` runs among the
obstacles of field ``d // share`` (:mod:`formation.sweep.field`), which keep
clear of the region its starts are drawn in.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from formation.plant import Plant
from formation.sampling import trial_starts
from formation.scenario import Scenario
from formation.specs_world import ObstacleSpec
from formation.sweep.levels import Level
from formation.sweep.spec import Draw, SweepSpec, trial_seeds

__all__ = ["TrialDraw", "apply_draws", "draw_columns", "draw_starts", "draw_trial", "draw_trials", "trial_seeds"]

@dataclass(frozen=True)
class TrialDraw:
    """One trial's draw: follower start poses, offsets and gains.

    Attributes
    ----------
    starts : array (N - 1, 3)
        Follower start poses, priority order.
    offsets : array (N - 1, 2)
        Follower ``(r, l)``.
    k_vr, k_ll : array (2,)
        Gains.
    level : int
        The index of its level in ``draw.levels`` (``-1``: the spec has none).
    setting : Level or None
        That level.
    field : int
        The index of its obstacle field (``-1``: the spec draws none).
    obstacles : tuple of ObstacleSpec
        That field's obstacles (they come after the base scenario's own).
    """

    starts: np.ndarray
    offsets: np.ndarray
    k_vr: np.ndarray
    k_ll: np.ndarray
    level: int = -1
    setting: Level | None = None
    field: int = -1
    obstacles: tuple[ObstacleSpec, ...] = ()

    def world(self, base: Scenario) -> Scenario:
        """``base`` as this trial's batch runs it: its field's obstacles added (the followers at this trial's
        starts, which keep clear of them), its level's tables set."""
        from formation.sweep.field import field_world

        sc = field_world(base, self.obstacles, self.starts)
        return sc if self.setting is None else self.setting.apply(sc)


def draw_trial(base: Scenario, draw: Draw, rng: np.random.Generator) -> TrialDraw:
    """Draw one trial from its own generator.

    In this order: the starts (:func:`formation.sampling.trial_starts`), then,
    only if they are drawn, the offset set (``rng.integers``), the VR gains
    and the l-l gains (``rng.uniform``, two each). A spec that draws only
    starts therefore gives the same starts as one that draws more.

    Parameters
    ----------
    base : Scenario
        Gives what is not drawn.
    draw : Draw
        What is drawn.
    rng : numpy.random.Generator
        The trial's generator, ``numpy.random.default_rng(seed)``.

    Returns
    -------
    TrialDraw
    """
    starts = trial_starts(base, rng, radius=draw.radius, heading=draw.heading, around=draw.around)
    offsets = np.array([f.offset for f in base.followers], dtype=float)
    if draw.offsets:
        offsets = np.array(draw.offsets[int(rng.integers(len(draw.offsets)))], dtype=float)
    k_vr = np.array(base.gains.vr, dtype=float)
    if draw.vr is not None:
        k_vr = rng.uniform(draw.vr[0], draw.vr[1], size=2)
    k_ll = np.array(base.gains.ll, dtype=float)
    if draw.ll is not None:
        k_ll = rng.uniform(draw.ll[0], draw.ll[1], size=2)
    return TrialDraw(starts, offsets, k_vr, k_ll)


def draw_trials(spec: SweepSpec, trials: Iterable[int] | None = None) -> list[TrialDraw]:
    """The draws of the given trials (all by default), each from its own generator.

    Trial ``k`` uses only ``numpy.random.default_rng(trial_seeds(...)[k])``,
    so any subset gives the same draw for the same trial; with levels, trial
    ``k`` is draw ``k // L`` at level ``k % L`` (:meth:`Draw.level_of`); with a
    drawn field, draw ``d`` runs among the obstacles of field ``d // share``
    (:meth:`SweepSpec.field`), its starts drawn as without it.
    """
    idx = range(spec.trials) if trials is None else list(trials)
    field = spec.draw.obstacles
    if not spec.draw.levels and field is None:
        return [draw_trial(spec.base, spec.draw, np.random.default_rng(int(s))) for s in trial_seeds(spec.seed, idx)]
    where = [spec.draw.level_of(k) for k in idx]
    seeds = trial_seeds(spec.seed, [d for d, _ in where])
    fields: dict[int, tuple[ObstacleSpec, ...]] = {}
    out = []
    for s, (d, lv) in zip(seeds, where, strict=True):
        at = -1 if field is None else field.field_of(d)
        if at not in fields:
            fields[at] = spec.field(at) if at >= 0 else ()
        out.append(replace(draw_trial(spec.base, spec.draw, np.random.default_rng(int(s))), level=lv,
                           setting=spec.draw.levels[lv] if lv >= 0 else None, field=at, obstacles=fields[at]))
    return out


def draw_starts(spec: SweepSpec, trials: Iterable[int] | None = None) -> np.ndarray:
    """Follower start poses of the given trials (all by default), shape (T, N - 1, 3)."""
    out = [d.starts for d in draw_trials(spec, trials)]
    return np.stack(out) if out else np.empty((0, len(spec.base.followers), 3))


def apply_draws(plant: Plant, draws: list[TrialDraw]) -> Plant:
    """A batch of ``len(draws)`` copies of a one-scenario ``plant`` with the draws put in."""
    batch = plant.repeat(len(draws))
    q0, offset = batch.q0.copy(), batch.offset.copy()
    q0[:, 1:] = np.stack([d.starts for d in draws])
    offset[:, 1:] = np.stack([d.offsets for d in draws])
    k_vr = np.stack([d.k_vr for d in draws])
    k_ll = np.stack([d.k_ll for d in draws])
    return replace(batch, q0=q0, offset=offset, k_vr=k_vr, k_ll=k_ll)


def draw_columns(plant: Plant) -> dict[str, np.ndarray]:
    """The draw of each scenario of a batch, as result columns.

    Start poses ``x0, y0, theta0`` (the reference), ``x1, y1, theta1, ...``
    (the followers), offsets ``r1, l1, ...`` and gains ``kx, ky, a1, a2``.
    """
    cols: dict[str, np.ndarray] = {}
    for k in range(plant.N):
        cols[f"x{k}"] = plant.q0[:, k, 0]
        cols[f"y{k}"] = plant.q0[:, k, 1]
        cols[f"theta{k}"] = plant.q0[:, k, 2]
    for k in range(1, plant.N):
        cols[f"r{k}"] = plant.offset[:, k, 0]
        cols[f"l{k}"] = plant.offset[:, k, 1]
    cols["kx"], cols["ky"] = plant.k_vr[:, 0], plant.k_vr[:, 1]
    cols["a1"], cols["a2"] = plant.k_ll[:, 0], plant.k_ll[:, 1]
    return cols
