"""docs/errors.md documents every message: each literal piece of every message in the source appears there."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOC = " ".join((ROOT / "docs" / "errors.md").read_text(encoding="utf-8").split())

# call name -> index of the message argument
CALLS = {"need": 2, "fail": 1, "ScenarioError": 2, "BadInputError": 0, "OutputError": 0, "SimulationError": 0,
         "_fail": 1}
# file -> more calls whose message is user-facing there (sweep specs raise ValueError, read as KEY: MESSAGE)
FILES = {"scenario.py": (), "cli.py": (), "sim.py": (), "report.py": ("ReportError",), "errors.py": (),
         **{f"sweep/{p.name}": ("ValueError",) for p in sorted((ROOT / "src" / "formation" / "sweep").glob("*.py"))},
         **{f"io/{p.name}": () for p in sorted((ROOT / "src" / "formation" / "io").glob("*.py"))}}


def _name(func: ast.expr) -> str:
    return func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""


def message_pieces(path: Path, extra: tuple[str, ...] = ()) -> list[tuple[int, str]]:
    """``(line, text)`` of the literal parts of every message built in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    helpers = {  # functions that return a message (e.g. _too_big)
        node.name: node for node in tree.body if isinstance(node, ast.FunctionDef) and node.name.startswith("_too")
    }
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        idx = CALLS.get(_name(node.func), 0 if _name(node.func) in extra else None)
        if idx is None or len(node.args) <= idx:
            continue
        arg = node.args[idx]
        if isinstance(arg, ast.Call) and _name(arg.func) in helpers:
            arg = next(n for n in ast.walk(helpers[_name(arg.func)]) if isinstance(n, ast.Return)).value
        for text in literals(arg):
            for piece in re.split(r"\s{2,}", text):
                piece = " ".join(piece.split()).strip(" ,;:")
                if len(piece) >= 4:
                    out.append((node.lineno, piece))
    return out


def literals(node: ast.expr) -> list[str]:
    """String constants of a message expression (f-string parts, both sides of ``a if c else b``, ``a + b``)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.JoinedStr):
        return [t for v in node.values for t in literals(v)]
    if isinstance(node, ast.FormattedValue):
        return literals(node.value)  # not the format spec
    if isinstance(node, ast.IfExp):
        return literals(node.body) + literals(node.orelse)
    if isinstance(node, ast.BinOp):
        return literals(node.left) + literals(node.right)
    return []


PIECES = [
    (f, line, piece) for f, extra in FILES.items()
    for line, piece in message_pieces(ROOT / "src" / "formation" / f, extra)
]


def test_found_the_messages():
    assert len(PIECES) > 80
    assert any("run too large" in p for _, _, p in PIECES)


@pytest.mark.parametrize(("source", "line", "piece"), PIECES, ids=[f"{f}:{n}" for f, n, _ in PIECES])
def test_message_is_documented(source, line, piece):
    assert piece in DOC, f"{source}:{line}: {piece!r} is not in docs/errors.md"
