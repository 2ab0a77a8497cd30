"""Figures of a run: paths with robot snapshots (Figure 10) and distances (Figure 11).

Every function takes a *run*: a :class:`formation.Result`, a :class:`RunData`
(what :func:`load_run` reads back from a saved run folder) or the path of such
a folder. Functions return the matplotlib ``(figure, axes)`` and never call
``plt.show()``::

    import formation as fm
    from formation import plot

    res = fm.simulate(fm.load_scenario("paper"))
    fig, ax = plot.trajectories(res)
    plot.save_figures(plot.load_run("out/paper"), "out/paper")

Geometry follows the paper (Sec. 2.4): a robot is a disc of radius ``D``
around its control point, and its safety circle has radius ``D + d``, so two
safety circles touch exactly at the collision threshold ``rho = 2(D + d)``.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from formation.kinematics import Array, norm, vrr_point
from formation.supervisor import known_modes

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from formation.sim import Result

__all__ = [
    "RunData",
    "as_run",
    "case_label",
    "distances",
    "is_ll",
    "ll_intervals",
    "load_run",
    "mode_colors",
    "robot_colors",
    "save_figures",
    "trajectories",
]

#: Colour of each robot by position (reference first), cycled for large teams.
ROBOT_COLORS = ("#222222", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")

#: Above this many switches of one robot, switch points are marked but not labelled.
MAX_LABELS = 12

TRAJECTORY_FILE = "trajectory.csv"
EVENTS_FILE = "events.csv"
SUMMARY_FILE = "summary.json"


# ---------------------------------------------------------------------------
# Run data: what the figures need, from a Result or from a saved folder
# ---------------------------------------------------------------------------


@dataclass(eq=False)
class RunData:
    """The parts of a run that figures and animations need.

    Attributes
    ----------
    names : tuple of str
        Robot names, reference first.
    t : (S,) saved times [s]
    q : (S, N, 3) poses ``x, y, theta`` of the control points
    u : (S, N, 2) inputs ``v, omega``
    modes : (S, N) object array of mode names (``VR``, ``LL-case3``, ...)
    events : list of dict
        Rows of ``events.csv`` (keys ``t, robot, event, case, leader1,
        leader2, l13d, l23d, x, y, other``); ``case`` is an int or None.
    summary : dict
        The contents of ``summary.json`` (may be empty).
    D, d : float or None
        Body radius and clearance; None when the saved run does not say.
    offset : (N, 2) array or None
        ``(r, l)`` clearances of each robot (zeros for the reference); None
        when unknown (desired places are then not drawn).
    scenario_name, supervisor : str
    """

    names: tuple[str, ...]
    t: Array
    q: Array
    u: Array
    modes: np.ndarray
    events: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    D: float | None = None
    d: float | None = None
    offset: Array | None = None
    scenario_name: str = ""
    supervisor: str = ""

    @property
    def mode(self) -> np.ndarray:
        """Mode codes (S, N) in the order of :func:`formation.supervisor.known_modes` (-1 if unknown)."""
        lut = {n: i for i, n in enumerate(known_modes())}
        return np.vectorize(lambda m: lut.get(m, -1), otypes=[np.int64])(self.modes)

    def mode_names(self) -> np.ndarray:
        """Mode names, shape (S, N) (same as :meth:`formation.Result.mode_names`)."""
        return self.modes

    def desired_places(self) -> Array | None:
        """Each robot's desired place (its VRR) at each saved time, (S, N, 2), or None."""
        if self.offset is None:
            return None
        return vrr_point(self.q[:, 0:1, :], self.offset)

    def formation_error(self) -> Array:
        """Distance of each robot to its desired place, (S, N) (0 for the reference).

        Raises
        ------
        ValueError
            If the offsets are unknown.
        """
        place = self.desired_places()
        if place is None:
            raise ValueError("the offsets of the followers are unknown for this run")
        err = norm(self.q[..., :2] - place)
        err[:, 0] = 0.0
        return err

    @property
    def safety(self) -> float | None:
        """Collision threshold ``2(D + d)`` [m], or None if unknown."""
        if self.D is None or self.d is None:
            return None
        return 2.0 * (self.D + self.d)

    @staticmethod
    def from_result(result: Result) -> RunData:
        """The run data of a :class:`formation.Result`."""
        return as_run(result)


def as_run(run: Any) -> RunData:
    """Turn a :class:`formation.Result`, a :class:`RunData` or a run folder into a RunData.

    Anything with the attributes ``names``, ``t``, ``q``, ``events`` and a
    ``mode_names()`` method (or a ``modes`` array) is accepted (duck typing);
    ``D``/``d`` and ``offset`` are taken from the object or its ``scenario``.
    """
    if isinstance(run, RunData):
        return run
    if isinstance(run, (str, Path)):
        return load_run(run)
    names = tuple(run.names)
    q = np.asarray(run.q, dtype=float)
    t = np.asarray(run.t, dtype=float)
    u = getattr(run, "u", None)
    u = np.full((*q.shape[:2], 2), np.nan) if u is None else np.asarray(u, dtype=float)
    if hasattr(run, "mode_names"):
        modes = np.asarray(run.mode_names(), dtype=object)
    else:
        modes = np.asarray(run.modes, dtype=object)
    sc = getattr(run, "scenario", None)
    robot = getattr(sc, "robot", None)
    D = getattr(run, "D", getattr(robot, "D", None))
    d = getattr(run, "d", getattr(robot, "d", None))
    offset = getattr(run, "offset", None)
    summary = dict(getattr(run, "summary", {}) or {})
    name = getattr(sc, "name", None) or getattr(run, "scenario_name", "")
    name = name or summary.get("scenario", "")
    sup = getattr(run, "supervisor", "") or summary.get("supervisor", "")
    return RunData(
        names=names,
        t=t,
        q=q,
        u=u,
        modes=modes,
        events=list(getattr(run, "events", []) or []),
        summary=summary,
        D=None if D is None else float(D),
        d=None if d is None else float(d),
        offset=None if offset is None else np.asarray(offset, dtype=float),
        scenario_name=str(name),
        supervisor=str(sup),
    )


def _clean(value: Any) -> Any:
    """CSV cell -> plain Python value (NaN -> None, NumPy scalars -> Python scalars)."""
    if value is None:
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_events(path: Path) -> list[dict[str, Any]]:
    import pandas as pd

    if not path.exists() or path.stat().st_size == 0:
        return []
    df = pd.read_csv(path, dtype={"robot": str, "event": str, "leader1": str,
                                  "leader2": str, "other": str},
                     keep_default_na=False, na_values={"case": [""], "l13d": [""],
                                                       "l23d": [""], "x": [""], "y": [""]})
    rows = []
    for rec in df.to_dict("records"):
        row = {k: _clean(v) for k, v in rec.items()}
        case = row.get("case")
        row["case"] = None if case in (None, "") else int(float(case))
        for k in ("leader1", "leader2", "other", "robot", "event"):
            row[k] = "" if row.get(k) is None else str(row[k])
        rows.append(row)
    return rows


def _robot_params(summary: dict[str, Any], folder: Path) -> tuple[Any, Any, Any]:
    """``(D, d, offsets)`` from summary.json, else from a scenario.toml in the folder."""
    robot = summary.get("robot") if isinstance(summary.get("robot"), dict) else {}
    D = robot.get("D", summary.get("D"))
    d = robot.get("d", summary.get("d"))
    offsets = summary.get("offsets")
    if (D is None or d is None or offsets is None) and (folder / "scenario.toml").exists():
        from formation.scenario import load_scenario

        try:
            sc = load_scenario(folder / "scenario.toml")
        except Exception as err:  # a broken copy must not stop the figures
            warnings.warn(f"{folder / 'scenario.toml'}: not used ({err})", stacklevel=3)
        else:
            D = sc.robot.D if D is None else D
            d = sc.robot.d if d is None else d
            if offsets is None:
                offsets = {f.name: list(f.offset) for f in sc.followers}
    return D, d, offsets


def load_run(folder: str | Path) -> RunData:
    """Read a saved run folder (``trajectory.csv``, ``events.csv``, ``summary.json``).

    Parameters
    ----------
    folder : str or Path
        What ``formation run --out`` wrote.

    Returns
    -------
    RunData
        ``D``/``d`` come from ``summary.json`` (``robot: {D, d}`` or top-level
        ``D``, ``d``), offsets from its ``offsets`` object (``{name: [r, l]}``);
        a ``scenario.toml`` in the folder is used for whatever is missing.

    Raises
    ------
    FileNotFoundError
        If the folder or its ``trajectory.csv`` is missing.
    ValueError
        If ``trajectory.csv`` lacks columns, has no rows, or robots have
        different time grids.
    """
    import pandas as pd

    folder = Path(folder)
    traj = folder / TRAJECTORY_FILE
    if not traj.exists():
        raise FileNotFoundError(f"{traj}: no such file (is {folder} a saved run folder?)")
    df = pd.read_csv(traj, dtype={"robot": str, "mode": str}, keep_default_na=False)
    need = ["t", "robot", "x", "y", "theta", "v", "omega", "mode"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise ValueError(
            f"{traj}: missing column(s) {', '.join(missing)}; expected header {','.join(need)}"
        )
    if df.empty:
        raise ValueError(f"{traj}: no samples (only a header)")
    summary: dict[str, Any] = {}
    if (folder / SUMMARY_FILE).exists():
        summary = json.loads((folder / SUMMARY_FILE).read_text(encoding="utf-8"))
    in_file = list(dict.fromkeys(df["robot"]))
    names = [n for n in summary.get("robots", []) if n in in_file]
    names += [n for n in in_file if n not in names]
    groups = {n: g.sort_values("t", kind="stable") for n, g in df.groupby("robot", sort=False)}
    t = groups[names[0]]["t"].to_numpy(dtype=float)
    for n in names[1:]:
        tn = groups[n]["t"].to_numpy(dtype=float)
        if tn.shape != t.shape or not np.allclose(tn, t):
            raise ValueError(f"{traj}: robot {n} has a different time grid from {names[0]}")
    q = np.stack([groups[n][["x", "y", "theta"]].to_numpy(dtype=float) for n in names], axis=1)
    u = np.stack([groups[n][["v", "omega"]].to_numpy(dtype=float) for n in names], axis=1)
    modes = np.stack([groups[n]["mode"].to_numpy(dtype=object) for n in names], axis=1)
    D, d, offsets = _robot_params(summary, folder)
    offset = None
    if isinstance(offsets, dict) and all(n in offsets for n in names[1:]):
        offset = np.array([[0.0, 0.0]] + [list(offsets[n]) for n in names[1:]], dtype=float)
    return RunData(
        names=tuple(names),
        t=t,
        q=q,
        u=u,
        modes=modes,
        events=_read_events(folder / EVENTS_FILE),
        summary=summary,
        D=None if D is None else float(D),
        d=None if d is None else float(d),
        offset=offset,
        scenario_name=str(summary.get("scenario", folder.name)),
        supervisor=str(summary.get("supervisor", "")),
    )


# ---------------------------------------------------------------------------
# Helpers shared with the animation
# ---------------------------------------------------------------------------


def robot_colors(n: int) -> list[str]:
    """Colours of ``n`` robots, reference first."""
    return [ROBOT_COLORS[i % len(ROBOT_COLORS)] for i in range(n)]


def mode_colors() -> dict[str, str]:
    """Colour of each mode name of every registered supervisor (:attr:`formation.supervisor.Mode.color`)."""
    return {name: m.color for name, m in known_modes().items()}


def is_ll(modes: np.ndarray) -> np.ndarray:
    """Boolean mask: the mode is an l-l mode (``LL-...``)."""
    return np.char.startswith(np.asarray(modes, dtype=str), "LL")


def case_label(mode: str | None = None, case: int | None = None) -> str:
    """Short label of an l-l mode or case: ``c1`` ... ``c4``, ``ll`` for the baseline."""
    if case is not None:
        return f"c{int(case)}"
    if mode and mode.startswith("LL-case"):
        return "c" + mode[len("LL-case"):]
    return "ll"


def ll_intervals(run: Any, robot: int) -> list[tuple[float, float, str]]:
    """Intervals during which ``robot`` was under one l-l mode: ``(t0, t1, mode)``.

    An interval starts at the first saved sample in that mode and ends at the
    first sample in another mode (or the last sample).
    """
    r = as_run(run)
    m = np.asarray(r.mode_names()[:, robot], dtype=str)
    out = []
    k, S = 0, len(m)
    while k < S:
        j = k + 1
        while j < S and m[j] == m[k]:
            j += 1
        if m[k].startswith("LL"):
            out.append((float(r.t[k]), float(r.t[min(j, S - 1)]), str(m[k])))
        k = j
    return out


def _title(r: RunData) -> str:
    parts = [p for p in (r.scenario_name, r.supervisor and f"{r.supervisor} supervisor") if p]
    return " — ".join(parts)


def _instant_indices(t: Array, instants: Sequence[float] | None) -> list[int]:
    if instants is None:
        if len(t) == 0:
            return []
        instants = np.linspace(t[0], t[-1], 5)
    idx = np.clip(np.searchsorted(t, np.asarray(instants, dtype=float)), 0, len(t) - 1)
    # Pick the nearer neighbour.
    prev = np.clip(idx - 1, 0, len(t) - 1)
    inst = np.asarray(instants, dtype=float)
    idx = np.where(np.abs(t[prev] - inst) < np.abs(t[idx] - inst), prev, idx)
    return sorted(set(int(i) for i in idx))


def _new_axes(r: RunData, width: float = 9.0) -> tuple[Figure, Axes]:
    import matplotlib.pyplot as plt

    pad = (r.D or 0.0) + (r.d or 0.0) + 2.0
    x, y = r.q[..., 0], r.q[..., 1]
    xr = max(float(np.nanmax(x) - np.nanmin(x)) + 2 * pad, 1.0)
    yr = max(float(np.nanmax(y) - np.nanmin(y)) + 2 * pad, 1.0)
    # The legend takes ~2.4 in on the right; axes labels and title ~1 in.
    h = float(np.clip((width - 3.2) * yr / xr + 1.1, 3.0, 9.0))
    fig, ax = plt.subplots(figsize=(width, h), layout="constrained")
    return fig, ax


# ---------------------------------------------------------------------------
# Figure 10: trajectories
# ---------------------------------------------------------------------------


def trajectories(
    run: Any,
    ax: Axes | None = None,
    instants: Sequence[float] | None = None,
    *,
    legend: bool = True,
) -> tuple[Figure, Axes]:
    """Paths of all robots with snapshots of the robots (the paper's Figure 10).

    Draws each robot's control-point path (thicker where a follower is under
    l-l control), the robots at a few instants (disc of radius ``D`` with a
    heading tick, dashed safety circle of radius ``D + d``, labelled with the
    time), switch points labelled by case (``c1`` ... ``c4``, ``ll`` for the
    baseline, ``VR`` for a switch back), collision detections, and each
    follower's desired place at the end.

    Parameters
    ----------
    run : Result, RunData or path of a saved run
    ax : matplotlib Axes, optional
        Draw into these axes (a new figure otherwise).
    instants : sequence of float, optional
        Times [s] of the snapshots; default the start, the end and three
        evenly spaced times in between.
    legend : bool
        Add a legend.

    Returns
    -------
    (Figure, Axes)
        ``ax.lines`` holds exactly one line per robot (the paths), labelled
        with the robot names.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    r = as_run(run)
    fig, ax = _new_axes(r) if ax is None else (ax.figure, ax)
    N = len(r.names)
    colors = robot_colors(N)
    modes = r.mode_names()
    ll = is_ll(modes)
    xy = r.q[..., :2]

    for i, name in enumerate(r.names):
        ax.plot(xy[:, i, 0], xy[:, i, 1], color=colors[i], lw=1.2, label=name, zorder=3)
        seg_mask = ll[:-1, i]
        if seg_mask.any():
            segs = np.stack([xy[:-1, i], xy[1:, i]], axis=1)[seg_mask]
            ax.add_collection(
                LineCollection(segs, colors=colors[i], linewidths=3.2, alpha=0.45,
                               capstyle="round", zorder=2)
            )

    # Snapshots at a few instants.
    idx = _instant_indices(r.t, instants)
    D, d = r.D, r.d
    ticks = []
    for k in idx:
        for i in range(N):
            x, y, th = r.q[k, i]
            if D is not None:
                ax.add_patch(Circle((x, y), D, facecolor=colors[i], alpha=0.18,
                                    edgecolor="none", zorder=1))
                ax.add_patch(Circle((x, y), D, facecolor="none", edgecolor=colors[i],
                                    lw=0.9, zorder=4))
                ticks.append([(x, y), (x + D * math.cos(th), y + D * math.sin(th))])
                if d is not None:
                    ax.add_patch(Circle((x, y), D + d, facecolor="none", edgecolor=colors[i],
                                        lw=0.7, ls=(0, (4, 3)), alpha=0.8, zorder=4))
        top = float(np.max(r.q[k, :, 1])) + (D or 0.0) + (d or 0.0) + 0.8
        ax.text(float(np.mean(r.q[k, :, 0])), top, f"t = {r.t[k]:.4g} s", ha="center",
                va="bottom", fontsize=8, color="0.25", zorder=6)
    if ticks:
        ax.add_collection(LineCollection(ticks, colors="k", linewidths=1.0, zorder=5))

    handles: list[Any] = []
    # Desired places at the end.
    place = r.desired_places()
    if place is not None and N > 1:
        for i in range(1, N):
            ax.scatter(place[-1, i, 0], place[-1, i, 1], marker="x", s=45, color=colors[i],
                       linewidths=1.6, zorder=7)
        handles.append(Line2D([], [], ls="none", marker="x", color="0.3", mew=1.6,
                              label="desired place (end)"))

    # Events. A robot that switches more than MAX_LABELS times (chattering)
    # gets small markers and no labels, so the paths stay readable.
    index = {n: i for i, n in enumerate(r.names)}
    col = [e for e in r.events if e.get("event") == "collision"]
    to_ll = [e for e in r.events if e.get("event") == "switch-to-ll"]
    to_vr = [e for e in r.events if e.get("event") == "switch-to-vr"]
    n_switch = {n: sum(e["robot"] == n for e in to_ll + to_vr) for n in r.names}

    def sizes(evs: list[dict[str, Any]], big: float, small: float) -> list[float]:
        return [big if n_switch.get(e["robot"], 0) <= MAX_LABELS else small for e in evs]

    if col:
        ax.scatter([e["x"] for e in col], [e["y"] for e in col], s=sizes(col, 70, 12),
                   facecolors="none", edgecolors="#d62728", linewidths=1.2, zorder=8)
        handles.append(Line2D([], [], ls="none", marker="o", mfc="none", mec="#d62728",
                              mew=1.4, ms=8, label="collision detected"))
    for evs, marker, label, tag in (
        (to_ll, "^", "switch to l-l (case)", None),
        (to_vr, "s", "switch to VR", "VR"),
    ):
        if not evs:
            continue
        ec = [colors[index.get(e["robot"], 0)] for e in evs]
        face = ec if tag is None else ["white"] * len(evs)
        ax.scatter([e["x"] for e in evs], [e["y"] for e in evs], marker=marker,
                   s=sizes(evs, 30, 5), c=face, edgecolors="k" if tag is None else ec,
                   linewidths=0.9 if tag is None else 0.7, zorder=9)
        handles.append(Line2D([], [], ls="none", marker=marker, mfc="0.5" if tag is None
                              else "white", mec="k" if tag is None else "0.3", ms=6, label=label))
    for name in r.names:
        if n_switch[name] > MAX_LABELS:
            continue
        mine = [e for e in to_ll + to_vr if e["robot"] == name]
        for e in mine:
            if e["event"] == "switch-to-vr":
                text = "VR"
            else:
                text = case_label(e.get("mode"), e.get("case"))
            ax.annotate(text, (e["x"], e["y"]), xytext=(4, 4), textcoords="offset points",
                        fontsize=8, fontweight="bold", color="0.15", zorder=10)
    if ll[:, 1:].any():
        handles.append(Line2D([], [], color="0.4", lw=3.2, alpha=0.45,
                              label="under l-l control"))
    if D is not None and idx:
        handles.append(Line2D([], [], ls="none", marker="o", mfc="0.85", mec="0.3", ms=8,
                              label="robot (radius D)"))
        if d is not None:
            handles.append(Line2D([], [], ls=(0, (4, 3)), color="0.3", lw=0.8,
                                  label="safety circle (D + d)"))

    # Limits: paths and circles, plus room above for the time labels.
    reach = (D or 0.0) + (d or 0.0) + 1.0
    pts = xy.reshape(-1, 2)
    if place is not None and N > 1:
        pts = np.concatenate([pts, place[-1, 1:]])
    lo, hi = np.nanmin(pts, axis=0) - reach, np.nanmax(pts, axis=0) + reach
    hi[1] += 3.0 if idx else 0.0
    ax.update_datalim([lo, hi])
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(r), fontsize=11)
    ax.grid(True, lw=0.4, alpha=0.4)
    if legend:
        path_handles = list(ax.lines)
        ax.legend(handles=path_handles + handles, fontsize=8, loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), frameon=False, borderaxespad=0.0)
    return fig, ax


# ---------------------------------------------------------------------------
# Figure 11: distances
# ---------------------------------------------------------------------------


def distances(run: Any, ax: Axes | None = None, *, legend: bool = True) -> tuple[Figure, Axes]:
    """Control-point distance of every pair over time (the paper's Figure 11).

    Draws one line per pair (labelled ``R-F2`` etc.), the collision threshold
    ``2(D + d)`` and the contact distance ``2D`` as horizontal lines, shaded
    intervals while each follower is under l-l control (labelled by case) and
    collision detections on the affected pair's curve.

    Parameters
    ----------
    run : Result, RunData or path of a saved run
    ax : matplotlib Axes, optional
    legend : bool

    Returns
    -------
    (Figure, Axes)
        ``ax.lines`` holds one line per pair, then the threshold line and the
        contact line (when ``D`` and ``d`` are known).
    """
    import matplotlib.pyplot as plt

    r = as_run(run)
    if ax is None:
        fig, ax = plt.subplots(figsize=(9.0, 4.0), layout="constrained")
    else:
        fig = ax.figure
    N = len(r.names)
    colors = robot_colors(N)
    xy = r.q[..., :2]
    pair_colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf", "#bcbd22"]
    pairs = [(i, j) for i in range(N) for j in range(i + 1, N)]
    rho = {}
    for k, (i, j) in enumerate(pairs):
        rho[i, j] = norm(xy[:, i] - xy[:, j])
        ax.plot(r.t, rho[i, j], color=pair_colors[k % len(pair_colors)], lw=1.4,
                label=f"{r.names[i]}-{r.names[j]}", zorder=3)
    if r.D is not None and r.d is not None:
        thr = 2.0 * (r.D + r.d)
        ax.axhline(thr, color="#d62728", ls="--", lw=1.1, zorder=2,
                   label=f"collision threshold 2(D+d) = {thr:g} m")
    if r.D is not None:
        ax.axhline(2.0 * r.D, color="k", ls=":", lw=1.1, zorder=2,
                   label=f"contact 2D = {2.0 * r.D:g} m")

    # l-l intervals per follower.
    for i in range(1, N):
        spans = ll_intervals(r, i)
        for n, (t0, t1, _mode) in enumerate(spans):
            ax.axvspan(t0, t1, color=colors[i], alpha=0.12, lw=0, zorder=0,
                       label=f"{r.names[i]} under l-l" if n == 0 else None)
        if 0 < len(spans) <= MAX_LABELS:
            for t0, t1, mode in spans:
                ax.text(0.5 * (t0 + t1), 0.98, case_label(mode), transform=ax.get_xaxis_transform(),
                        ha="center", va="top", fontsize=8, color=colors[i], fontweight="bold")

    # Collision detections on the affected pair.
    index = {n: i for i, n in enumerate(r.names)}
    cx, cy = [], []
    for e in r.events:
        if e.get("event") != "collision":
            continue
        i, j = index.get(e.get("other", "")), index.get(e.get("robot", ""))
        if i is None or j is None or i == j:
            continue
        key = (min(i, j), max(i, j))
        k = int(np.clip(np.searchsorted(r.t, e["t"]), 0, len(r.t) - 1))
        cx.append(e["t"])
        cy.append(rho[key][k])
    if cx:
        ax.scatter(cx, cy, s=40, facecolors="none", edgecolors="#d62728", linewidths=1.3,
                   zorder=5, label="collision detected")

    ax.set_xlim(float(r.t[0]), float(r.t[-1]))
    top = max((float(np.nanmax(v)) for v in rho.values()), default=1.0)
    ax.set_ylim(0.0, 1.1 * max(top, 2.0 * (r.D or 0.0) + 2.0 * (r.d or 0.0), 1.0))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title(_title(r), fontsize=11)
    ax.grid(True, lw=0.4, alpha=0.4)
    if legend:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                  borderaxespad=0.0)
    return fig, ax


# ---------------------------------------------------------------------------
# Saving
# ---------------------------------------------------------------------------


def save_figures(run: Any, out_dir: str | Path, *, dpi: int = 150) -> list[Path]:
    """Write ``trajectories.png`` and ``distances.png`` into ``out_dir``.

    Parameters
    ----------
    run : Result, RunData or path of a saved run
    out_dir : str or Path
        Created if needed.
    dpi : int

    Returns
    -------
    list of Path
        The two files written, trajectories first.
    """
    import matplotlib.pyplot as plt

    r = as_run(run)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if r.D is None or r.d is None:
        warnings.warn(
            "robot size D, d unknown for this run: robot discs, safety circles and thresholds "
            "are not drawn", stacklevel=2,
        )
    paths = []
    for name, fn in (("trajectories.png", trajectories), ("distances.png", distances)):
        fig, _ = fn(r)
        try:
            p = out / name
            fig.savefig(p, dpi=dpi)
            paths.append(p)
        finally:
            plt.close(fig)
    return paths
