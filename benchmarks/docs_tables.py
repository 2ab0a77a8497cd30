"""Rewrite (``--check``: only compare) the generated blocks of README.md and docs/*.md from their data files.

    python benchmarks/docs_tables.py [--check]        # or: make docs-tables

A generated block sits between two comment lines::

    <!-- generated: python benchmarks/random_starts.py --json docs/data/random-starts.json -->
    ...
    <!-- end generated -->

The first names the command that measured the numbers: a script of
``benchmarks/`` run with ``--json FILE``, which wrote them to ``FILE``
(``docs/data/NAME.json``, committed; :mod:`_docdata`). The block holds what
that script's ``render(results, view)`` makes of ``FILE``; ``generated
(VIEW):`` picks one of several views of the same file. Re-rendering is cheap
(nothing is simulated) and is what ``tests/test_docs_tables.py`` does: a block
that differs from its rendering, whose data file is missing or was written by
another command, or a file (a figure) that is not the one its script wrote,
fails it. Re-measuring is running the commands (``make docs-data``, and for
the expensive ones ``make evaluate``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from _docdata import ROOT, sha256  # noqa: E402

OPEN = re.compile(r"^<!-- generated(?: \((?P<view>[\w-]+)\))?: (?P<command>.+?) -->\n", re.MULTILINE)
END = "<!-- end generated -->"


class DocsTableError(Exception):
    """A block that cannot be rendered: no data file, another command's data, a broken marker."""


@dataclass(frozen=True)
class Block:
    """One generated block of a Markdown file: its command, view and the span of its content."""

    command: str
    view: str | None
    start: int
    end: int

    def script_and_data(self) -> tuple[Path, Path]:
        """The script the command runs and the file it names with ``--json``."""
        words = shlex.split(self.command)
        if len(words) < 2 or words[0] != "python" or not words[1].endswith(".py") or "--json" not in words[1:-1]:
            raise DocsTableError(f"{self.command!r}: expected 'python benchmarks/NAME.py ... --json FILE'")
        return Path(words[1]), Path(words[words.index("--json") + 1])


def markdown_files(root: Path = ROOT) -> list[Path]:
    """The files that may hold generated blocks: README.md and docs/*.md."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def blocks(text: str, name: str = "") -> list[Block]:
    """The generated blocks of a Markdown text, in order."""
    out = []
    for m in OPEN.finditer(text):
        end = text.find(END, m.end())
        nxt = OPEN.search(text, m.end())
        if end < 0 or (nxt is not None and nxt.start() < end):
            line = text.count("\n", 0, m.start()) + 1
            raise DocsTableError(f"{name}:{line}: generated block without {END!r}")
        out.append(Block(m["command"], m["view"], m.end(), end))
    return out


@cache
def _script(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"docs_script_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise DocsTableError(f"{path}: not a Python script")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def render(block: Block, root: Path = ROOT) -> str:
    """The content the block should hold: its script's rendering of its data file."""
    script, data = block.script_and_data()
    if not (root / data).is_file():
        raise DocsTableError(f"{data}: no data file for {block.command!r} (run the command)")
    try:
        record = json.loads((root / data).read_text(encoding="utf-8"))
    except ValueError as err:
        raise DocsTableError(f"{data}: not JSON ({err})") from None
    if not isinstance(record, dict) or not isinstance(record.get("results"), (dict, list)):
        raise DocsTableError(f"{data}: expected an object with 'command' and 'results' (run the command again)")
    if record.get("command") != block.command:
        raise DocsTableError(f"{data}: written by {record.get('command')!r}, not by the block's {block.command!r}")
    for name, digest in record.get("files", {}).items():
        if not (root / name).is_file() or sha256(root / name) != digest:
            raise DocsTableError(f"{name}: not the file {block.command!r} wrote (run it again)")
    try:
        body = _script((root / script).resolve()).render(record["results"], block.view)
    except ValueError as err:
        raise DocsTableError(f"{data}: {err}") from None
    return "\n" + body.strip("\n") + "\n\n"


def fresh(path: Path, root: Path = ROOT) -> str:
    """The text of ``path`` with every generated block re-rendered."""
    text = path.read_text(encoding="utf-8")
    parts, pos = [], 0
    for b in blocks(text, str(path.relative_to(root))):
        parts += [text[pos:b.start], render(b, root)]
        pos = b.end
    return "".join(parts) + text[pos:]


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite (``--check``: compare) every generated block; 1 if one was stale, 2 if one cannot be rendered."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout (default: this script's)")
    ap.add_argument("--check", action="store_true", help="only check that every block is up to date")
    args = ap.parse_args(argv)
    root = args.root.resolve()
    stale = []
    try:
        texts = {path: fresh(path, root) for path in markdown_files(root) if path.is_file()}
    except DocsTableError as err:
        print(f"docs_tables: {err}", file=sys.stderr)
        return 2
    for path, text in texts.items():
        if path.read_text(encoding="utf-8") != text:
            stale.append(path)
            if not args.check:
                path.write_text(text, encoding="utf-8")
    for path in stale:
        print(f"{path.relative_to(root)}: {'out of date' if args.check else 'rewritten'}")
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
