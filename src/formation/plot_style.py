"""What the figures and the animation share: colours, labels, l-l spans, titles, axes, limits.

:mod:`formation.plot` re-exports the public names. Like it, this module
imports neither :mod:`formation.run` nor :mod:`formation.io` nor
:mod:`formation.sim` at run time (only for type hints).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from formation.kinematics import Array, norm

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from formation.run import Run
    from formation.supervisor import Mode

__all__ = [
    "MAX_LABELS",
    "MAX_PAIRS_DRAWN",
    "MAX_ROBOTS_DETAILED",
    "ROBOT_COLORS",
    "case_label",
    "is_ll",
    "ll_intervals",
    "mode_colors",
    "robot_colors",
]


#: Colour of each robot by position (reference first), cycled for large teams: eleven distinct ones, so that a
#: team of up to eleven (the ten-robot scenarios) repeats none.
ROBOT_COLORS = ("#222222", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#ff7f0e",
                "#17becf", "#bcbd22", "#7f7f7f")

#: Above this many switches of one robot, switch points are marked but not labelled.
MAX_LABELS = 12

#: Above this many robots (reference included) the figures are simplified so that
#: drawing them stays bounded (issue 12, H3): ``trajectories.png`` draws the paths
#: only (no robot discs, safety circles or per-robot legend entries) and
#: ``distances.png`` shades one band for "a follower under l-l" instead of one per
#: follower. The title says so. See docs/outputs.md.
MAX_ROBOTS_DETAILED = 30

#: Above this many pairs ``distances.png`` draws only the ``MAX_PAIRS_DRAWN`` pairs
#: that come closest, plus the minimum over all pairs at each instant (the
#: envelope); the title says so.
MAX_PAIRS_DRAWN = 20


# ---------------------------------------------------------------------------
# Helpers shared with the animation
# ---------------------------------------------------------------------------


def _check_run(run: Any) -> Run:
    """``run`` if it looks like a :class:`formation.run.Run`; a clear TypeError for a folder path."""
    if isinstance(run, str | os.PathLike):
        raise TypeError(
            f"expected a formation.run.Run, got the path {os.fspath(run)!r}; "
            "read a saved run with formation.io.read_run(folder)"
        )
    if not hasattr(run, "modes") or not hasattr(run, "pose"):
        raise TypeError(f"expected a formation.run.Run, got {type(run).__name__}")
    return run


def robot_colors(n: int) -> list[str]:
    """Colours of ``n`` robots, reference first."""
    return [ROBOT_COLORS[i % len(ROBOT_COLORS)] for i in range(n)]


def mode_colors(run: Run) -> dict[str, str]:
    """Colour of each mode of the run, by name (:attr:`formation.supervisor.Mode.color`)."""
    return {m.name: m.color for m in run.modes}


def is_ll(run: Run) -> np.ndarray:
    """Boolean mask (S, N): the robot is in an l-l mode (:attr:`formation.supervisor.Mode.ll`)."""
    return np.array([m.ll for m in run.modes], dtype=bool)[run.mode]


def case_label(mode: Mode | None = None, case: int | None = None) -> str:
    """Short label of an l-l mode or of a case number: ``c1`` ... ``c4``; for a mode without a case its
    :attr:`~formation.supervisor.Mode.short` (``ob``), or ``ll`` (baseline).

    ``case`` (an event's) wins over the mode's :attr:`~formation.supervisor.Mode.case`.
    """
    if not case and mode is not None:
        case = mode.case
    return f"c{int(case)}" if case else (mode.short if mode is not None and mode.short else "ll")


def _ll_spans(run: Run, robot: int) -> list[tuple[float, float, Mode]]:
    """``(t0, t1, mode)`` of each stretch of ``robot`` in one l-l mode (see :func:`ll_intervals`)."""
    m = np.asarray(run.mode[:, robot])
    out = []
    k, S = 0, len(m)
    while k < S:
        j = k + 1
        while j < S and m[j] == m[k]:
            j += 1
        mode = run.modes[int(m[k])]
        if mode.ll:
            out.append((float(run.t[k]), float(run.t[min(j, S - 1)]), mode))
        k = j
    return out


def ll_intervals(run: Run, robot: int) -> list[tuple[float, float, str]]:
    """Intervals during which ``robot`` was under one l-l mode: ``(t0, t1, mode name)``.

    An interval starts at the first saved sample in that mode and ends at the
    first sample in another mode (or the last sample).
    """
    return [(t0, t1, mode.name) for t0, t1, mode in _ll_spans(_check_run(run), robot)]


def _figure_of(ax: Axes) -> Figure:
    """The figure the given axes belong to."""
    return cast("Figure", ax.figure)


def _title(r: Run, note: str = "") -> str:
    parts = [p for p in (r.scenario_name, r.supervisor and f"{r.supervisor} supervisor") if p]
    title = " — ".join(parts)
    return f"{title}\n{note}" if note and title else (note or title)


def _pair_distances(xy: Array) -> tuple[list[tuple[int, int]], Array, Array]:
    """All pairs ``(i, j)``, each pair's minimum distance over time, and the envelope.

    The envelope is the minimum over all pairs at each sample. Memory stays
    O(samples x robots): one robot's row of pairs at a time.
    """
    S, N = xy.shape[0], xy.shape[1]
    pairs: list[tuple[int, int]] = []
    mins: list[Array] = []
    env = np.full(S, np.inf)
    for i in range(N - 1):
        rows = norm(xy[:, i + 1:] - xy[:, i : i + 1])  # (S, N - 1 - i)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
            mins.append(np.nanmin(rows, axis=0))
            env = np.fmin(env, np.nanmin(rows, axis=1))
        pairs.extend((i, j) for j in range(i + 1, N))
    pair_min = np.concatenate(mins) if mins else np.zeros(0)
    return pairs, pair_min, np.where(np.isinf(env), np.nan, env)


def _instant_indices(t: Array, instants: Sequence[float] | None) -> list[int]:
    if instants is None and len(t) == 0:
        return []
    inst = np.linspace(t[0], t[-1], 5) if instants is None else np.asarray(instants, dtype=float)
    idx = np.clip(np.searchsorted(t, inst), 0, len(t) - 1)
    # Pick the nearer neighbour.
    prev = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[prev] - inst) < np.abs(t[idx] - inst), prev, idx)
    return sorted(set(int(i) for i in idx))


def _new_axes(r: Run, width: float = 9.0) -> tuple[Figure, Axes]:
    import matplotlib.pyplot as plt

    pad = (r.D or 0.0) + (r.d or 0.0) + 2.0
    x, y = r.pose[..., 0], r.pose[..., 1]
    xr = max(float(np.nanmax(x) - np.nanmin(x)) + 2 * pad, 1.0)
    yr = max(float(np.nanmax(y) - np.nanmin(y)) + 2 * pad, 1.0)
    # The legend takes ~2.4 in on the right; axes labels and title ~1 in.
    h = float(np.clip((width - 3.2) * yr / xr + 1.1, 3.0, 9.0))
    fig, ax = plt.subplots(figsize=(width, h), layout="constrained")
    return fig, ax


# ---------------------------------------------------------------------------
# Figure 10: trajectories
# ---------------------------------------------------------------------------
