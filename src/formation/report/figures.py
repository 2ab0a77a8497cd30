"""The figures of a sweep report: the CDF of min distance and the map of start positions by outcome."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from formation.report.tables import OUTCOMES, _order, follower_columns, outcome
from formation.sweep import completed

__all__ = ["figure_min_distance_cdf", "figure_start_map"]


def _thresholds(meta: dict[str, Any]) -> tuple[float | None, float | None]:
    D, d = meta.get("D"), meta.get("d")
    if isinstance(D, int | float) and isinstance(d, int | float):
        return 2.0 * D, 2.0 * (D + d)
    return None, None


def figure_min_distance_cdf(df, meta: dict[str, Any] | None = None, ax=None):
    """Empirical CDF of each run's min distance, one line per supervisor.

    Vertical lines mark contact (``2D``) and the safety distance
    ``2(D + d)`` when ``meta`` (``sweep.json``) gives ``D`` and ``d``.

    Returns
    -------
    (matplotlib.figure.Figure, matplotlib.axes.Axes)
    """
    from matplotlib.figure import Figure

    meta = meta or {}
    if ax is None:
        fig = Figure(figsize=(7.0, 4.2), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    done = completed(df)
    for sup in _order(df, meta):
        x = np.sort(done.loc[done["supervisor"] == sup, "min_distance"].to_numpy(float))
        y = np.arange(1, x.size + 1) / max(x.size, 1)
        ax.step(x, y, where="post", label=sup, lw=1.6)
    contact, safety = _thresholds(meta)
    if contact is not None:
        ax.axvline(contact, color="k", ls="--", lw=1.0, label=f"contact 2D = {contact:g} m")
        ax.axvline(safety, color="0.4", ls=":", lw=1.0, label=f"safety 2(D+d) = {safety:g} m")
    hi = float(np.percentile(done["min_distance"].to_numpy(float), 99)) if len(done) else 1.0
    ax.set_xlim(0.0, max(hi, safety or 0.0) * 1.1 or 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("min distance between any two robots over the run [m]")
    ax.set_ylabel("fraction of runs")
    ax.set_title("CDF of min distance")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return fig, ax


def figure_start_map(df, meta: dict[str, Any] | None = None):
    """Follower start positions relative to the reference's start, coloured by outcome.

    One column per supervisor, one row per follower; each dot is one run
    (:data:`OUTCOMES`: reached without contact, not reached, contact).
    Positions are ``(x_k - x0, y_k - y0)`` when the reference's start
    ``x0, y0`` is in the rows, else absolute.

    Returns
    -------
    (matplotlib.figure.Figure, numpy.ndarray of Axes)
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    meta = meta or {}
    sups = _order(df, meta)
    ks = follower_columns(df) or [1]
    fig = Figure(figsize=(2.9 * len(sups) + 0.6, 2.9 * len(ks) + 0.8), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(ks), len(sups), squeeze=False, sharex=True, sharey=True))
    rel = "x0" in df.columns and "y0" in df.columns
    for c, sup in enumerate(sups):
        g = df[df["supervisor"] == sup]
        out = outcome(g)
        for r, k in enumerate(ks):
            ax = axes[r, c]
            if f"x{k}" not in g.columns:
                ax.set_axis_off()
                continue
            x = g[f"x{k}"].to_numpy(float) - (g["x0"].to_numpy(float) if rel else 0.0)
            y = g[f"y{k}"].to_numpy(float) - (g["y0"].to_numpy(float) if rel else 0.0)
            for code, (_, colour) in enumerate(OUTCOMES):
                m = out == code
                if not m.any():
                    continue
                ax.scatter(x[m], y[m], s=3 if len(g) > 2000 else 8, c=colour, lw=0, rasterized=True)
            if rel:
                ax.plot([0.0], [0.0], marker=(3, 0, -90), ms=9, color="k")
            ax.set_aspect("equal", adjustable="box")
            ax.grid(alpha=0.3)
            if r == 0:
                ax.set_title(f"{sup}\n{(out == 2).mean():.1%} contact", fontsize=9)
            if c == 0:
                ax.set_ylabel(f"F{k} start, y [m]" if rel else f"F{k} y [m]")
            if r == len(ks) - 1:
                ax.set_xlabel("x [m]")
    shown = set(outcome(df).tolist()) | {0, 1, 2}  # "failed" only when some run failed
    handles = [Line2D([], [], ls="", marker="o", color=colour, label=name)
               for code, (name, colour) in enumerate(OUTCOMES) if code in shown]
    if rel:
        handles.append(Line2D([], [], ls="", marker=(3, 0, -90), color="k", label="reference start"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    fig.suptitle("start positions relative to the reference, by outcome", fontsize=10)
    return fig, axes


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()
