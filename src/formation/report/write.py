"""Writing a sweep report: ``report.md``, the self-contained ``report.html`` and the two PNG figures.

:func:`write_report` computes the tables (:mod:`formation.report.tables`) and
the figures (:mod:`formation.report.figures`) of a sweep's folder, then
writes the four files together and atomically: into a new folder through a
staging folder renamed into place (:func:`formation.io.atomic_folder`), into
a sweep's or a report's folder with :func:`formation.io.write_owned_files`
(an existing report file is replaced only if the folder's marker lists it).
A full disk or an interruption leaves the previous report as it was, and no
part of a new one.
"""

from __future__ import annotations

import base64
import html
import math
import os
from pathlib import Path
from typing import Any

from formation.io import OutputError, atomic_folder, check_replaceable, claim_output, read_marker, write_owned_files
from formation.report.figures import _png, figure_levels, figure_min_distance_cdf, figure_start_map
from formation.report.tables import (
    PERCENTILES,
    ReportError,
    _kind,
    breakdown_table,
    load_results,
    report_table,
)

__all__ = ["REPORT_FILES", "write_report"]

#: The files :func:`write_report` writes (``report-levels.png`` only for a sweep with levels).
REPORT_FILES = ("report.md", "report.html", "report-min-distance.png", "report-starts.png", "report-levels.png")


_BREAKDOWN_HEADER = ("group", "supervisor", "runs", "contact (rate [95% CI])", "smallest min distance [m]",
                     "reached (rate)", "mean switches", "final formation error [m], mean [95% CI]")


def _breakdown_cells(table) -> list[list[str]]:
    """Rows of the breakdown; a group of one run shows yes / no instead of rates."""
    out = []
    for _, r in table.iterrows():
        one = int(r["runs"]) == 1
        contact = ("yes" if r["contact_rate"] else "no") if one else (
            f"{r['contact_rate']:.3f} [{r['contact_low']:.3f}, {r['contact_high']:.3f}]")
        reached = ("yes" if r["reach_rate"] else "no") if one else f"{r['reach_rate']:.3f}"
        half = r["formation_error_half"]
        error = _fmt(r["formation_error_mean"], ".2f") + ("" if math.isnan(half) else f" [+-{half:.2f}]")
        out.append([str(r["group"]), str(r["supervisor"]), str(int(r["runs"])), contact,
                    f"{r['min_distance_min']:.2f}", reached, f"{r['mean_switches']:.2f}", error])
    return out


def _breakdown_title(df, meta: dict[str, Any]) -> str:
    if _kind(df, meta) == "scenarios":
        return "Per scenario"
    return "Per level" if "level_name" in df else "Per formation"


def _rate(p: float, low: float, high: float) -> str:
    return "-" if math.isnan(p) else f"{p:.3f} [{low:.3f}, {high:.3f}]"


def _fmt(x: float, spec: str = ".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


_HEADER = (
    "supervisor", "runs", "contact [95% CI]", "min distance p1 / p5 / p50 / p95 [m]", "reached",
    "median time to formation [s]", "mean switches", "mean interventions", "infeasible starts",
    "mean path length [m]", "mean control effort", "compute [s]",
)


def _infeasible(r: Any) -> str:
    """``0``, or ``k (c in contact)``: the infeasible starts and the contacts among them."""
    k = int(r["infeasible"])
    return str(k) if k == 0 else f"{k} ({int(r['contacts']) - int(r['contacts_feasible'])} in contact)"


def _header(table) -> tuple[str, ...]:
    """The columns of the report's table: with obstacles, their contacts and closest clearance after the robots';
    with formation changes, how many a run had; with a communication range, the runs that kept it and the steps
    beyond it."""
    out: tuple[str, ...] = _HEADER
    if "obstacle_contacts" in table:
        out = (*out[:3], "obstacle contact [95% CI]", "min obstacle clearance [m]", *out[3:])
    if "mean_formation_changes" in table:
        out = (*out, "mean formation changes")
    if "range_kept_rate" in table:
        out = (*out, "range kept", "mean steps out of range")
    return out


def _cells(table) -> list[list[str]]:
    rows = []
    for sup, r in table.iterrows():
        pct = " / ".join(_fmt(r[f"min_distance_p{p}"], ".2f") for p in PERCENTILES)
        runs = str(int(r["runs"])) + (f" ({int(r['failed'])} failed)" if r["failed"] else "")
        rows.append([
            str(sup), runs,
            _rate(r["contact_rate"], r["contact_low"], r["contact_high"]),
            pct, _fmt(r["reach_rate"], ".3f"), _fmt(r["median_time_to_formation"], ".2f"),
            _fmt(r["mean_switches"], ".2f"), _fmt(r["mean_interventions"], ".2f"), _infeasible(r),
            _fmt(r["mean_path_length"], ".1f"),
            _fmt(r["mean_control_effort"], ".1f"), _fmt(r["compute_seconds"], ".1f"),
        ])
        if "obstacle_contacts" in table:
            rows[-1][3:3] = [_rate(r["obstacle_contact_rate"], r["obstacle_contact_low"], r["obstacle_contact_high"]),
                             _fmt(r["min_obstacle_clearance_min"], ".2f")]
        if "mean_formation_changes" in table:
            rows[-1].append(_fmt(r["mean_formation_changes"], ".2f"))
        if "range_kept_rate" in table:
            rows[-1] += [_fmt(r["range_kept_rate"], ".3f"), _fmt(r["mean_steps_out_of_range"], ".1f")]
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
        around = "their places" if dr.get("around") == "places" else "the reference"
        drawn = [f"follower starts in the annulus {dr.get('radius')} m around {around}, {headings}"]
        if dr.get("offsets"):
            drawn.append(f"offsets from {len(dr['offsets'])} sets")
        if dr.get("vr"):
            drawn.append(f"VR gains in {dr['vr']}")
        if dr.get("ll"):
            drawn.append(f"l-l gains in {dr['ll']}")
        lines.append("Drawn per trial: " + "; ".join(drawn) + ".")
        if (fd := dr.get("obstacles")):
            fields = df["field"].nunique() if "field" in df else "?"
            lines.append(f"An obstacle field for every {fd['share']} draws ({fields} fields): {fd['circles']} circles "
                         f"(radius {fd['radius']} m) and {fd['polygons']} polygons ({fd['sides']} vertices "
                         f"{fd['size']} m from the centre) with centres in {fd['area']}, {fd['clearance']} m beyond D "
                         f"from the start region and the reference's path, {fd['spacing']} m apart.")
        if dr.get("levels"):
            n = len(dr["levels"])
            names = sorted(set(df["level_name"].astype(str))) if "level_name" in df else []
            lines.append(f"{n} levels, each on the same {int(meta.get('trials', 0)) // n} starts (trial k: level "
                         f"k mod {n}, the start of draw k div {n}): " + ", ".join(f"`{v}`" for v in
                         dict.fromkeys(df["level_name"].astype(str))) + "." if names else f"{n} levels.")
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
    if "obstacle_contact" in df:
        lines.append("Obstacle contact: a robot's control point closer than D to an obstacle (inside one: a negative "
                     "clearance). Both over continuous time, along every step's arc.")
    return lines


def _md_table(header: tuple[str, ...], cells: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in cells)]


def _markdown(table, meta, df, figures: dict[str, str], parts=None) -> str:
    out = ["# Sweep report", ""]
    out += _describe(meta, df)
    out += ["", *_md_table(_header(table), _cells(table))]
    if parts is not None:
        out += ["", f"## {_breakdown_title(df, meta)}", "", *_md_table(_BREAKDOWN_HEADER, _breakdown_cells(parts))]
        if "levels" in figures:
            out += ["", f"![rates against the level]({figures['levels']})"]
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
        if "levels" in images:
            extra += img("levels", "rates against the level")
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Sweep report</title>"
        "<style>body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;font-size:.9em}th,td{border:1px solid #ccc;padding:.3em .6em;"
        "text-align:right}th{background:#f3f3f3}td:first-child{text-align:left}img{max-width:100%}</style>"
        f"</head><body><h1>Sweep report</h1>{desc}{_html_table(_header(table), _cells(table))}{extra}"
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
        Where to write (default: ``folder``); created if missing, with a
        ``report`` marker (:func:`formation.io.claim_output`).

    Returns
    -------
    list of Path
        ``report.md``, ``report.html``, ``report-min-distance.png``, ``report-starts.png`` (and
        ``report-levels.png`` for a sweep with levels: contact, reach and formation error against the level).

    Raises
    ------
    ReportError
        When ``folder`` holds no readable results (missing, damaged, or
        values of the wrong kind). Everything is computed before the first
        file is written, and the files are written together and atomically.
    formation.io.OutputError
        When ``out`` is not new, empty, a report's or a sweep's folder (its
        ``.formation.json`` marker), when a report file there is not one the
        tool wrote (not listed by that marker), or when it cannot be written.
    """
    folder = Path(folder)
    target = Path(out) if out is not None else folder
    if out is not None:
        claim_output(target, "report", also=("sweep",), create=False)  # refused at once, before the work
    check_replaceable(target, REPORT_FILES[:4])
    df, meta = load_results(folder)
    try:
        table = report_table(df, meta)
        images = {
            "cdf": _png(figure_min_distance_cdf(df, meta)[0]),
            "starts": _png(figure_start_map(df, meta)[0]),
        }
        names = {"cdf": "report-min-distance.png", "starts": "report-starts.png"}
        parts = breakdown_table(df, meta)
        if parts is not None and "level_name" in df and _kind(df, meta) == "random":
            images["levels"] = _png(figure_levels(parts, meta)[0])
            names["levels"] = "report-levels.png"
        md = _markdown(table, meta, df, names, parts)
        page = _html(table, meta, df, images, parts)
    except (TypeError, ValueError, KeyError, AttributeError, IndexError, OverflowError) as err:
        # results.parquet or sweep.json edited by hand: values of the wrong kind (names, NaN metrics, a draw of 5)
        raise ReportError(
            f"{folder}: cannot read the sweep's results (damaged results.parquet or sweep.json: "
            f"{type(err).__name__}: {err})"
        ) from None
    files = {
        "report.md": md.encode(),
        "report.html": page.encode(),
        names["cdf"]: images["cdf"],
        names["starts"]: images["starts"],
        **({names["levels"]: images["levels"]} if "levels" in images else {}),
    }
    if "levels" in names:  # a sweep with levels: its figure, refused in a folder where the tool did not write it
        check_replaceable(target, (names["levels"],))
    writers = {name: _writer(data) for name, data in files.items()}

    def fill(tmp: Path) -> None:
        for name, write in writers.items():
            write(str(tmp / name))

    try:
        if out is not None and read_marker(target) is None:  # new or empty (claimed above): all or nothing
            atomic_folder(target, fill, kind="report")
            return [target / name for name in files]
        return write_owned_files(target, writers)
    except OutputError:
        raise
    except OSError as err:
        raise OutputError(f"{target}: cannot write output folder ({err.strerror or err})") from None


def _writer(data: bytes):
    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    return write
