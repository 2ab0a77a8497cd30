"""``events.csv`` both ways: the event log written by :func:`formation.io.write_run` and read back.

Numbers are written with ten decimals (``repr(round(x, 10))``) and empty
cells stand for None, so that a log read back and written again gives the
same bytes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from formation.events import EVENT_COLUMNS

__all__ = ["read_events", "write_events"]


def _fmt(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        if math.isnan(x):
            return ""
        return repr(round(x, 10))
    return str(x)


def write_events(events: list[dict[str, Any]], path: Path) -> None:
    """``events.csv``: a header of :data:`~formation.events.EVENT_COLUMNS` and one row per event."""
    with path.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(EVENT_COLUMNS) + "\n")
        for e in events:
            f.write(",".join(_fmt(e[c]) for c in EVENT_COLUMNS) + "\n")


def _clean(value: Any) -> Any:
    """CSV cell -> plain Python value (NaN -> None, NumPy scalars -> Python scalars)."""
    if value is None:
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_events(path: Path) -> list[dict[str, Any]]:
    """The rows of ``events.csv`` as dictionaries (``case`` an int or None; empty cells of numbers None).

    A missing or empty file has no events; a file of the contract's ten columns gets ``other = ""``.

    Raises
    ------
    ValueError
        If a column is missing or a cell cannot be parsed.
    """
    import pandas as pd

    if not path.exists() or path.stat().st_size == 0:
        return []
    text = {k: str for k in ("robot", "event", "leader1", "leader2", "other")}
    empty_is_na = {k: [""] for k in ("case", "l13d", "l23d", "x", "y")}
    df = pd.read_csv(path, dtype=text, keep_default_na=False, na_values=empty_is_na)
    missing = [c for c in EVENT_COLUMNS if c not in df.columns and c != "other"]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; expected header {','.join(EVENT_COLUMNS)}")
    if "other" not in df.columns:  # the contract's ten columns, without our eleventh
        df["other"] = ""
    for col in ("t", "x", "y", "l13d", "l23d", "case"):
        if col in df.columns:
            values = pd.to_numeric(df[col], errors="coerce")
            bad = (values.isna() & df[col].notna()) | ~np.isfinite(values.fillna(0.0))
            if col == "t":
                bad |= df[col].isna()
            if bad.any():
                first = int(np.flatnonzero(bad.to_numpy())[0])
                raise ValueError(
                    f"{path}: row {first + 1}: {col}: expected a finite number, got {df[col].iloc[first]!r}"
                )
            df[col] = values
    rows = []
    for rec in df.to_dict("records"):
        row = {k: _clean(v) for k, v in rec.items()}
        case = row.get("case")
        row["case"] = None if case in (None, "") else int(float(case))
        for k in ("leader1", "leader2", "other", "robot", "event"):
            row[k] = "" if row.get(k) is None else str(row[k])
        rows.append(row)
    return rows
