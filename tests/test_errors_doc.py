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
         "_fail": 1, "invalid": 0, "MissingPackageError": 0}
# file -> more calls whose message is user-facing there (sweep specs raise ValueError, read as KEY: MESSAGE)
FILES = {"scenario.py": (), "scenario_obstacles.py": (), "scenario_formations.py": (), "specs.py": (),
         "spec_types.py": (), "specs_world.py": (),
         "obstacles.py": ("ValueError",),
         "scenario_files.py": (), "cli.py": (), "cli_runs.py": (), "cli_help.py": (),
         "cli_check.py": (), "cli_export.py": (), "cli_view.py": (), "cli_sweep.py": (), "cli_options.py": (),
         "sim.py": (),
         "errors.py": (), "params.py": (), "cli_live.py": (), "live.py": ("NoDisplayError", "ValueError"),
         **{f"view/{p.name}": ("ValueError",) for p in sorted((ROOT / "src" / "formation" / "view").glob("*.py"))},
         **{f"schema/{p.name}": () for p in sorted((ROOT / "src" / "formation" / "schema").glob("*.py"))},
         **{f"report/{p.name}": ("ReportError",) for p in sorted((ROOT / "src" / "formation" / "report").glob("*.py"))},
         **{f"sweep/{p.name}": ("ValueError",) for p in sorted((ROOT / "src" / "formation" / "sweep").glob("*.py"))},
         **{f"io/{p.name}": () for p in sorted((ROOT / "src" / "formation" / "io").glob("*.py"))}}
# Besides calls: the wording templates of declarations, Says(noun, below=..., small=..., ...), with their
# {fields} left out, and the messages formation.schema.error_from builds (assigned to ``message``).
TEMPLATE = re.compile(r"\{[a-z]*\}")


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
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "message" for t in node.targets):
            out += [(node.lineno, p) for text in literals(node.value) for p in _pieces(text)]
            continue
        if isinstance(node, ast.Call) and _name(node.func) == "Says":
            args = [*node.args[1:], *(k.value for k in node.keywords if k.arg != "noun")]  # the noun is no message
            out += [(node.lineno, p) for a in args for text in literals(a) for t in TEMPLATE.split(text)
                    for p in _pieces(t)]
            continue
        if not isinstance(node, ast.Call):
            continue
        idx = CALLS.get(_name(node.func), 0 if _name(node.func) in extra else None)
        if idx is None or len(node.args) <= idx:
            continue
        arg = node.args[idx]
        if isinstance(arg, ast.Call) and _name(arg.func) in helpers:
            arg = next(n for n in ast.walk(helpers[_name(arg.func)]) if isinstance(n, ast.Return)).value
        out += [(node.lineno, piece) for text in literals(arg) for piece in _pieces(text)]
    return out


def _pieces(text: str) -> list[str]:
    pieces = (" ".join(piece.split()).strip(" ,;:") for piece in re.split(r"\s{2,}", text))
    return [p for p in pieces if len(p) >= 4]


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
    assert any("expected a body radius >=" in p for f, _, p in PIECES if f == "params.py")  # a Says template
    assert any("unknown key" in p for f, _, p in PIECES if f.startswith("schema/"))  # a message of error_from
    assert any("expected a number, got an integer too large" in p for f, _, p in PIECES if f.startswith("schema/"))
    assert any("no such folder" in p for f, _, p in PIECES if f.startswith("report/"))  # a ReportError


@pytest.mark.parametrize(("source", "line", "piece"), PIECES, ids=[f"{f}:{n}" for f, n, _ in PIECES])
def test_message_is_documented(source, line, piece):
    assert piece in DOC, f"{source}:{line}: {piece!r} is not in docs/errors.md"
