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

The modules: :mod:`formation.report.tables` (reading the results and the
statistics), :mod:`formation.report.figures` (the two figures) and
:mod:`formation.report.write` (Markdown, HTML and :func:`write_report`);
every name here is importable from :mod:`formation.report` itself.
"""

from __future__ import annotations

from formation.report.figures import figure_min_distance_cdf, figure_start_map
from formation.report.tables import (
    OUTCOMES,
    PERCENTILES,
    ReportError,
    breakdown_table,
    load_results,
    outcome,
    report_lines,
    report_table,
)
from formation.report.write import write_report

__all__ = [
    "OUTCOMES",
    "PERCENTILES",
    "ReportError",
    "breakdown_table",
    "figure_min_distance_cdf",
    "figure_start_map",
    "load_results",
    "outcome",
    "report_lines",
    "report_table",
    "write_report",
]
