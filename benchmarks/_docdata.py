"""What the scripts behind the docs' generated blocks share: their data files and Markdown tables.

A script whose results appear in README.md or docs/*.md takes ``--json PATH``
(:func:`add_json_option`) and, after measuring, writes them there with
:func:`save`: ``{"command": ..., "results": ..., "files": ...}``, the command
line that made them (``python benchmarks/NAME.py ...``), the results as plain
JSON, and the SHA-256 of every file it wrote beside them (figures). Its
``render(results, view)`` turns the results into the block's Markdown;
``benchmarks/docs_tables.py`` calls it for every block, and
``tests/test_docs_tables.py`` checks that the docs hold what it returns.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shlex
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def add_json_option(ap: argparse.ArgumentParser) -> None:
    """The ``--json PATH`` option of a script whose results feed a generated block of the docs."""
    ap.add_argument("--json", type=Path, default=None, metavar="PATH",
                    help="also write the results to PATH (docs/data/NAME.json, rendered into the docs by "
                         "benchmarks/docs_tables.py)")


def command(argv: Sequence[str] | None = None) -> str:
    """This process's command line as the docs write it: ``python benchmarks/NAME.py ARGS``."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]).resolve()
    name = script.relative_to(ROOT).as_posix() if script.is_relative_to(ROOT) else argv[0]
    return shlex.join(["python", name, *argv[1:]])


def sha256(path: Path) -> str:
    """The hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save(path: Path, results: Any, files: Iterable[Path] = (), argv: Sequence[str] | None = None) -> None:
    """Write ``results`` (plain JSON), the command line and the hashes of ``files`` to ``path``, atomically."""
    record = {
        "command": command(argv),
        "results": results,
        "files": {Path(os.path.relpath(f, ROOT)).as_posix(): sha256(Path(f)) for f in files},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(record, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    print(f"wrote {path}")


def number(x: float | None) -> float | None:
    """``x`` as a float for JSON, ``None`` for NaN or infinity (JSON has neither)."""
    return None if x is None or not math.isfinite(x) else float(x)


def fmt(x: float | None, spec: str) -> str:
    """``x`` formatted, ``-`` for ``None``."""
    return "-" if x is None else format(x, spec)


def runs_cell(row: Mapping[str, Any], n: int) -> str:
    """A row's contact runs of ``n`` with their 95% interval: ``3 of 1000 [0.001, 0.009]``."""
    lo, hi = row["ci"]
    return f"{row['contacts']} of {n} [{lo:.3f}, {hi:.3f}]"


def table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def views(*names: str | None) -> Any:
    """A check that a block's view is one the script renders (``None``: the default view)."""
    def check(view: str | None) -> None:
        if view not in names:
            shown = ", ".join("(default)" if n is None else n for n in names)
            raise ValueError(f"unknown view {view!r} (this script renders: {shown})")
    return check
