"""Reports of a sweep: one table per supervisor, a CDF of min distance, a map of start positions.

:func:`write_report` reads ``DIR/results.parquet`` (and ``DIR/sweep.json``
when there) from :func:`formation.sweep.run_sweep` or
:func:`formation.sweep.run_scenarios` and writes, into the same folder:

* ``report.md``: the table and the figures (next to it as PNG files);
* ``report.html``: the same, self-contained (figures inlined), to open or mail;
* ``report-min-distance.png``: the CDF of each trial's min distance per supervisor;
* ``report-starts.png``: follower start positions around the reference's
  start, coloured by the trial's outcome, one panel per supervisor and follower.

::

    from formation.report import report_table, write_report
    paths = write_report("out/sweep")                 # the four files
    table = report_table(pd.read_parquet("out/sweep/results.parquet"))

The statistics, per supervisor: the contact rate with a 95% Wilson score
interval, percentiles of min distance, the reach rate, the median time to
formation of the trials that reach it, and means of switches, path length
and control effort (sums over followers), plus the compute time recorded in
``sweep.json``.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from formation.io import write_file_atomic
from formation.metrics import wilson
from formation.sweep import completed

__all__ = [
    "OUTCOMES",
    "PERCENTILES",
    "ReportError",
    "breakdown_table",
    "figure_min_distance_cdf",
    "figure_start_map",
    "load_results",
    "outcome",
    "report_table",
    "write_report",
]

#: Percentiles of min distance in the table.
PERCENTILES = (1, 5, 50, 95)

#: Outcome of a trial, in drawing order, with its colour.
OUTCOMES = (
    ("reached, no contact", "#2a9d8f"),
    ("not reached, no contact", "#e9a23b"),
    ("contact", "#d62828"),
    ("failed (non-finite)", "#555555"),
)

_NEEDED = ("supervisor", "trial", "contact", "min_distance", "reached", "time_to_formation", "switches",
           "path_length", "control_effort")


class ReportError(ValueError):
    """A folder that holds no readable sweep results (one line for the user)."""


def load_results(folder: str | os.PathLike) -> tuple[Any, dict[str, Any]]:
    """The rows of ``folder/results.parquet`` and the record of ``folder/sweep.json`` (``{}`` if absent).

    Raises
    ------
    ReportError
        When the folder, the table or its columns are missing or unreadable.
    """
    import pandas as pd

    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder (expected the output folder of 'formation sweep')")
    path = folder / "results.parquet"
    if not path.is_file():
        raise ReportError(f"{path}: not found (expected the output folder of a finished 'formation sweep')")
    try:
        df = pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise ReportError(f"{path}: cannot read Parquet ({type(err).__name__}: {err})") from None
    missing = [c for c in _NEEDED if c not in df.columns]
    if missing:
        raise ReportError(f"{path}: missing columns {', '.join(missing)} (not a results table of formation sweep)")
    if df.empty:
        raise ReportError(f"{path}: no rows")
    meta: dict[str, Any] = {}
    mpath = folder / "sweep.json"
    if mpath.is_file():
        try:
            meta = json.loads(mpath.read_text())
        except (ValueError, UnicodeDecodeError) as err:
            raise ReportError(f"{mpath}: not valid JSON ({err})") from None
        if not isinstance(meta, dict):
            raise ReportError(f"{mpath}: expected a JSON object")
    return df, meta


def outcome(df) -> np.ndarray:
    """Index into :data:`OUTCOMES` of each row: 0 reached without contact, 1 not reached, 2 contact, 3 failed."""
    contact = df["contact"].to_numpy(bool)
    reached = df["reached"].to_numpy(bool)
    failed = df["error"].fillna("").to_numpy(str) != "" if "error" in df else np.zeros(len(df), bool)
    return np.where(failed, 3, np.where(contact, 2, np.where(reached, 0, 1)))


def _order(df, meta: dict[str, Any]) -> list[str]:
    """Supervisors in the sweep's order when known, else as they appear."""
    present = list(dict.fromkeys(df["supervisor"]))
    listed = [s for s in meta.get("supervisors", []) if s in present]
    return listed + [s for s in present if s not in listed]


def report_table(df, meta: dict[str, Any] | None = None):
    """One row per supervisor with the report's statistics.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of ``results.parquet``.
    meta : dict, optional
        ``sweep.json``; gives the supervisors' order and their compute time
        (the sum of their chunks' seconds).

    Returns
    -------
    pandas.DataFrame
        Indexed by supervisor: ``runs`` (completed), ``failed`` (runs whose
        simulation went non-finite: no metrics, left out of every statistic),
        ``contacts, contact_rate, contact_low, contact_high`` (95% Wilson interval), ``min_distance_p1 ... _p95``
        [m], ``reach_rate``, ``median_time_to_formation`` [s] (of the runs
        that reach formation; NaN if none), ``mean_switches``,
        ``mean_path_length`` [m], ``mean_control_effort`` (integral of
        v^2 + omega^2, summed over followers), ``compute_seconds`` (NaN when
        not recorded).
    """
    import pandas as pd

    meta = meta or {}
    seconds = meta.get("chunk_seconds", {}) or {}
    rows = []
    for sup in _order(df, meta):
        every = df[df["supervisor"] == sup]
        g = completed(every)
        n = len(g)
        k = int(g["contact"].sum())
        low, high = wilson(k, n) if n else (math.nan, math.nan)
        md = g["min_distance"].to_numpy(float)
        ttf = g.loc[g["reached"].astype(bool), "time_to_formation"]
        secs = [float(v) for key, v in seconds.items() if key.rsplit("-", 1)[0] == sup]
        row = {
            "supervisor": sup,
            "runs": n,
            "failed": len(every) - n,
            "contacts": k,
            "contact_rate": k / n if n else math.nan,
            "contact_low": low,
            "contact_high": high,
            **{f"min_distance_p{p}": float(np.percentile(md, p)) if n else math.nan for p in PERCENTILES},
            "reach_rate": float(g["reached"].mean()) if n else math.nan,
            "median_time_to_formation": float(ttf.median()) if len(ttf) else math.nan,
            "mean_switches": float(g["switches"].mean()),
            "mean_path_length": float(g["path_length"].mean()),
            "mean_control_effort": float(g["control_effort"].mean()),
            "compute_seconds": float(sum(secs)) if secs else math.nan,
        }
        rows.append(row)
    return pd.DataFrame(rows).set_index("supervisor")


def _offset_labels(df) -> np.ndarray | None:
    """A label per row naming its formation (the followers' offsets), or None without offset columns."""
    ks = [k for k in _followers(df) if f"r{k}" in df.columns and f"l{k}" in df.columns]
    if not ks:
        return None
    parts = [
        df[f"r{k}"].map("{:g}".format).radd(f"F{k} (") + ", " + df[f"l{k}"].map("{:g}".format) + ")"
        for k in ks
    ]
    label = parts[0]
    for extra in parts[1:]:
        label = label + ", " + extra
    return label.to_numpy()


def breakdown_table(df, meta: dict[str, Any] | None = None):
    """Contact and reach rates per group of runs and supervisor.

    The groups are the scenarios of a sweep of scenario files (``sweep.json``
    ``kind`` ``scenarios``), else the formations (offset sets) when a random
    sweep drew more than one; ``None`` when there is nothing to break down.

    Returns
    -------
    pandas.DataFrame or None
        Columns ``group, supervisor, runs, contact_rate, contact_low,
        contact_high, min_distance_min, reach_rate, mean_switches``.
    """
    import pandas as pd

    meta = meta or {}
    if _kind(df, meta) == "scenarios":
        groups = df["scenario"].astype(str).to_numpy()
        names = dict(zip(df["trial"], groups, strict=True))
        if len(set(names.values())) < len(names):  # two scenarios of the same name: number them
            groups = np.array([f"{g} (#{t})" for g, t in zip(groups, df["trial"], strict=True)], dtype=object)
    else:
        groups = _offset_labels(df)
        if groups is None or len(set(groups)) < 2:
            return None
    rows = []
    work = df.assign(_group=groups)
    work = completed(work)
    for group in dict.fromkeys(groups):
        for sup in _order(df, meta):
            g = work[(work["_group"] == group) & (work["supervisor"] == sup)]
            if g.empty:
                continue
            k, n = int(g["contact"].sum()), len(g)
            low, high = wilson(k, n) if n else (math.nan, math.nan)
            rows.append({
                "group": group, "supervisor": sup, "runs": n, "contact_rate": k / n, "contact_low": low,
                "contact_high": high, "min_distance_min": float(g["min_distance"].min()),
                "reach_rate": float(g["reached"].mean()), "mean_switches": float(g["switches"].mean()),
            })
    return pd.DataFrame(rows)


_BREAKDOWN_HEADER = ("group", "supervisor", "runs", "contact (rate [95% CI])", "smallest min distance [m]",
                     "reached (rate)", "mean switches")


def _breakdown_cells(table) -> list[list[str]]:
    """Rows of the breakdown; a group of one run shows yes / no instead of rates."""
    out = []
    for _, r in table.iterrows():
        one = int(r["runs"]) == 1
        contact = ("yes" if r["contact_rate"] else "no") if one else (
            f"{r['contact_rate']:.3f} [{r['contact_low']:.3f}, {r['contact_high']:.3f}]")
        reached = ("yes" if r["reach_rate"] else "no") if one else f"{r['reach_rate']:.3f}"
        out.append([str(r["group"]), str(r["supervisor"]), str(int(r["runs"])), contact,
                    f"{r['min_distance_min']:.2f}", reached, f"{r['mean_switches']:.2f}"])
    return out


def _kind(df, meta: dict[str, Any]) -> str:
    """``scenarios`` for a sweep of scenario files, else ``random`` (from sweep.json, or guessed from the rows)."""
    if meta.get("kind") in ("random", "scenarios"):
        return meta["kind"]
    return "scenarios" if "scenario" in df and df["scenario"].nunique() > 1 else "random"


def _breakdown_title(df, meta: dict[str, Any]) -> str:
    return "Per scenario" if _kind(df, meta) == "scenarios" else "Per formation"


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


def _followers(df) -> list[int]:
    ks = []
    k = 1
    while f"x{k}" in df.columns and f"y{k}" in df.columns:
        ks.append(k)
        k += 1
    return ks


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
    ks = _followers(df) or [1]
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


def _rate(p: float, low: float, high: float) -> str:
    return "-" if math.isnan(p) else f"{p:.3f} [{low:.3f}, {high:.3f}]"


def _fmt(x: float, spec: str = ".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


_HEADER = (
    "supervisor", "runs", "contact [95% CI]", "min distance p1 / p5 / p50 / p95 [m]", "reached",
    "median time to formation [s]", "mean switches", "mean path length [m]", "mean control effort",
    "compute [s]",
)


def _cells(table) -> list[list[str]]:
    rows = []
    for sup, r in table.iterrows():
        pct = " / ".join(_fmt(r[f"min_distance_p{p}"], ".2f") for p in PERCENTILES)
        runs = str(int(r["runs"])) + (f" ({int(r['failed'])} failed)" if r["failed"] else "")
        rows.append([
            str(sup), runs,
            _rate(r["contact_rate"], r["contact_low"], r["contact_high"]),
            pct, _fmt(r["reach_rate"], ".3f"), _fmt(r["median_time_to_formation"], ".2f"),
            _fmt(r["mean_switches"], ".2f"), _fmt(r["mean_path_length"], ".1f"),
            _fmt(r["mean_control_effort"], ".1f"), _fmt(r["compute_seconds"], ".1f"),
        ])
    return rows


def _describe(meta: dict[str, Any], df) -> list[str]:
    """Lines saying what was swept."""
    lines = []
    if meta.get("kind") == "random":
        dr = meta.get("draw", {})
        lines.append(
            f"{meta.get('trials')} random trials of scenario `{meta.get('scenario')}`, seed {meta.get('seed')}, "
            f"{meta.get('duration')} s at dt = {meta.get('dt')} s."
        )
        heading = dr.get("heading") or [-math.pi, math.pi]
        if heading[1] - heading[0] >= 2 * math.pi - 1e-9:
            headings = "any heading"
        else:
            headings = f"headings in [{heading[0]:.3g}, {heading[1]:.3g}] rad relative to the reference's"
        drawn = [f"follower starts in the annulus {dr.get('radius')} m around the reference, {headings}"]
        if dr.get("offsets"):
            drawn.append(f"offsets from {len(dr['offsets'])} sets")
        if dr.get("vr"):
            drawn.append(f"VR gains in {dr['vr']}")
        if dr.get("ll"):
            drawn.append(f"l-l gains in {dr['ll']}")
        lines.append("Drawn per trial: " + "; ".join(drawn) + ".")
    elif meta.get("kind") == "scenarios":
        names = meta.get("scenarios", [])
        lines.append(f"{len(names)} scenarios: " + ", ".join(f"`{n}`" for n in names) + ".")
    else:
        lines.append(f"{df['trial'].nunique()} trials (no sweep.json: what was drawn is not recorded).")
    if "wall_seconds" in meta:
        lines.append(
            f"Last run: executor `{meta.get('executor')}`, workers {meta.get('workers') or 'default'}, "
            f"wall time {meta['wall_seconds']:.1f} s. Compute is the sum of each supervisor's chunk times."
        )
    lines.append(
        "Contact: two robots' control points closer than 2D. Reached: every follower within 0.5 m of its "
        "place at the end. Interval: 95% Wilson score."
    )
    return lines


def _md_table(header: tuple[str, ...], cells: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in cells)]


def _markdown(table, meta, df, figures: dict[str, str], parts=None) -> str:
    out = ["# Sweep report", ""]
    out += _describe(meta, df)
    out += ["", *_md_table(_HEADER, _cells(table))]
    if parts is not None:
        out += ["", f"## {_breakdown_title(df, meta)}", "", *_md_table(_BREAKDOWN_HEADER, _breakdown_cells(parts))]
    out += ["", "## Min distance", "", f"![CDF of min distance]({figures['cdf']})", "",
            "## Start positions by outcome", "", f"![start positions]({figures['starts']})", ""]
    return "\n".join(out)


def _html_table(header: tuple[str, ...], cells: list[list[str]]) -> str:
    esc = html.escape
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in cells)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _html(table, meta, df, images: dict[str, bytes], parts=None) -> str:
    esc = html.escape

    def img(key: str, alt: str) -> str:
        data = base64.b64encode(images[key]).decode("ascii")
        return f'<img alt="{esc(alt)}" src="data:image/png;base64,{data}">'

    desc = "".join(f"<p>{esc(line).replace('`', '')}</p>" for line in _describe(meta, df))
    extra = ""
    if parts is not None:
        extra = f"<h2>{esc(_breakdown_title(df, meta))}</h2>" + _html_table(_BREAKDOWN_HEADER, _breakdown_cells(parts))
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Sweep report</title>"
        "<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;font-size:.9em}th,td{border:1px solid #ccc;padding:.3em .6em;"
        "text-align:right}th{background:#f3f3f3}td:first-child{text-align:left}img{max-width:100%}</style>"
        f"</head><body><h1>Sweep report</h1>{desc}{_html_table(_HEADER, _cells(table))}{extra}"
        f"<h2>Min distance</h2>{img('cdf', 'CDF of min distance')}"
        f"<h2>Start positions by outcome</h2>{img('starts', 'start positions')}</body></html>\n"
    )


def write_report(folder: str | os.PathLike, out: str | os.PathLike | None = None) -> list[Path]:
    """Write ``report.md``, ``report.html`` and their two figures for the sweep in ``folder``.

    Parameters
    ----------
    folder : path
        Output folder of a sweep (holds ``results.parquet``, maybe ``sweep.json``).
    out : path, optional
        Where to write (default: ``folder``); created if missing.

    Returns
    -------
    list of Path
        ``report.md``, ``report.html``, ``report-min-distance.png``, ``report-starts.png``.

    Raises
    ------
    ReportError
        When ``folder`` holds no readable results. Everything is computed
        before the first file is written, and each file is written atomically.
    """
    folder = Path(folder)
    df, meta = load_results(folder)
    table = report_table(df, meta)
    images = {
        "cdf": _png(figure_min_distance_cdf(df, meta)[0]),
        "starts": _png(figure_start_map(df, meta)[0]),
    }
    names = {"cdf": "report-min-distance.png", "starts": "report-starts.png"}
    parts = breakdown_table(df, meta)
    md = _markdown(table, meta, df, names, parts)
    page = _html(table, meta, df, images, parts)
    target = Path(out) if out is not None else folder
    target.mkdir(parents=True, exist_ok=True)
    files = {
        "report.md": md.encode(),
        "report.html": page.encode(),
        names["cdf"]: images["cdf"],
        names["starts"]: images["starts"],
    }
    paths = []
    for name, data in files.items():

        def write(tmp: str, data: bytes = data) -> None:
            Path(tmp).write_bytes(data)

        write_file_atomic(target / name, write)
        paths.append(target / name)
    return paths
