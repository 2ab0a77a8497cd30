"""A sweep's report tables (and figures) as a data file for the docs.

    formation sweep NAME ... --out out/sweep-NAME
    formation report out/sweep-NAME
    python benchmarks/sweep_table.py out/sweep-NAME [--figures PREFIX] --json docs/data/sweep-NAME.json

Reads the tables of ``DIR/report.md`` (what ``formation report DIR`` wrote:
the one-row-per-supervisor table and, if the sweep has one, the breakdown by
formation or scenario) and the report's wall-time line. ``--figures PREFIX``
copies the report's figures to ``docs/figures/PREFIX-min-distance.png``,
``PREFIX-starts.png`` and, for a sweep with levels, ``PREFIX-levels.png``.
docs/evaluation.md shows the tables as printed (views ``None``: the results,
``breakdown``, ``figures``, ``levels``); nothing is simulated here.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any

from _docdata import ROOT, add_json_option, save, table, views

FIGURES = {"min-distance": "report-min-distance.png", "starts": "report-starts.png", "levels": "report-levels.png"}
_check_view = views(None, "breakdown", "figures", "levels")


def tables(md: str) -> list[dict[str, Any]]:
    """The Markdown tables of a text: header and rows of cells."""
    out: list[dict[str, Any]] = []
    rows: list[list[str]] = []
    for line in [*md.splitlines(), ""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            out.append({"header": rows[0], "rows": rows[2:]})
            rows = []
    return out


def render(results: dict[str, Any], view: str | None) -> str:
    """The report's table (``None``), its breakdown, the figures, or the figure against the levels."""
    _check_view(view)
    if view == "levels":
        return f"![contact, reach and formation error against the level](figures/{results['figures']}-levels.png)"
    if view == "figures":
        p = results["figures"]
        return (f"![CDF of min distance](figures/{p}-min-distance.png)\n\n"
                f"![start positions by outcome](figures/{p}-starts.png)")
    t = results["tables"][1 if view == "breakdown" else 0]
    return table(t["header"], t["rows"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="a sweep's output folder, after formation report")
    ap.add_argument("--figures", metavar="PREFIX", help="copy the report's figures to docs/figures/PREFIX-*.png")
    add_json_option(ap)
    args = ap.parse_args()
    if not (args.folder / "report.md").is_file():
        print(f"{args.folder / 'report.md'}: no report; run `formation report {args.folder}` first", file=sys.stderr)
        sys.exit(2)
    md = (args.folder / "report.md").read_text(encoding="utf-8")
    wall = [line for line in md.splitlines() if line.startswith("Last run:")]
    results: dict[str, Any] = {"tables": tables(md), "run": wall[0] if wall else None, "figures": args.figures}
    for t in results["tables"]:
        print(table(t["header"], t["rows"]), end="\n\n")
    files = []
    if args.figures and args.json is not None:
        for name, src in FIGURES.items():
            if not (args.folder / src).is_file():  # report-levels.png: a sweep with levels only
                continue
            files.append(ROOT / "docs" / "figures" / f"{args.figures}-{name}.png")
            shutil.copyfile(args.folder / src, files[-1])
    if args.json is not None:
        save(args.json, results, files)


if __name__ == "__main__":
    main()
