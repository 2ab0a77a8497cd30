"""The figures of a sweep report: the CDF of min distance, the map of start positions by outcome and, for a sweep with
levels, the rates against the level."""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from formation.report.tables import OUTCOMES, _order, follower_columns, outcome
from formation.sweep import completed

__all__ = ["figure_levels", "figure_min_distance_cdf", "figure_start_map"]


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


def figure_levels(parts, meta: dict[str, Any] | None = None):
    """Contact rate, reach rate and final formation error against the level, one line per supervisor.

    ``parts`` is :func:`formation.report.tables.breakdown_table` of a sweep with levels (its groups are the
    levels, in their order); the bars are 95% intervals (Wilson for the contact rate, 1.96 standard errors for
    the mean formation error).

    Returns
    -------
    (matplotlib.figure.Figure, numpy.ndarray of Axes)
    """
    from matplotlib.figure import Figure

    levels = list(dict.fromkeys(parts["group"]))
    x = {g: k for k, g in enumerate(levels)}
    fig = Figure(figsize=(min(16.0, max(7.0, 0.55 * len(levels) + 4.0)), 7.6), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    sups = list(dict.fromkeys(parts["supervisor"]))
    for i, sup in enumerate(sups):
        g = parts[parts["supervisor"] == sup]
        dodge = (i - (len(sups) - 1) / 2) * min(0.1, 0.5 / len(sups))  # side by side, not on top of each other
        xs = np.array([x[v] for v in g["group"]], dtype=float) + dodge
        rate, low, high = (g[c].to_numpy(float) for c in ("contact_rate", "contact_low", "contact_high"))
        line = axes[0].errorbar(xs, rate, yerr=[rate - low, high - rate], marker="o", capsize=3, label=sup)
        axes[1].plot(xs, g["reach_rate"].to_numpy(float), marker="o", color=line[0].get_color())
        axes[2].errorbar(xs, g["formation_error_mean"].to_numpy(float),
                         yerr=g["formation_error_half"].to_numpy(float), marker="o", capsize=3,
                         color=line[0].get_color())
    for ax, label in zip(axes, ("contact rate [95% CI]", "reached (rate)", "final formation error [m],\nmean [95% CI]"),
                         strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(bottom=0.0)
    axes[1].set_ylim(-0.02, 1.02)
    axes[2].set_ylim(bottom=0.0)
    axes[2].set_xticks(range(len(levels)), [str(v) for v in levels], rotation=20 if len(levels) <= 8 else 40,
                       ha="right", fontsize=8 if len(levels) <= 12 else 7)
    axes[0].legend(fontsize=8, loc="upper left")
    axes[0].set_title("against the level (each on the same starts)")
    return fig, axes


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()
