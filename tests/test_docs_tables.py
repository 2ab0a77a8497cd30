"""The measured tables and figures of README.md and docs/*.md are what their scripts last wrote.

Every generated block (``<!-- generated: COMMAND -->`` ... ``<!-- end generated -->``,
``benchmarks/docs_tables.py``) must hold its script's rendering of the data file
its command wrote; re-rendering simulates nothing. Also here: the docs name no
project history, and the lists of what the compiled engine runs are derived
from ``formation.engine.batch.SUPPORTED_SUPERVISORS``.
"""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

from formation.dynamics import dynamics_names
from formation.engine.batch import SUPPORTED_SUPERVISORS
from formation.engine.registry import MODELS, WRAPPERS
from formation.scenario import scenario_json_schema
from formation.supervisor import supervisor_names

ROOT = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "benchmarks" / "docs_tables.py")
assert _spec is not None and _spec.loader is not None
dt = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("docs_tables", dt)
_spec.loader.exec_module(dt)

MARKDOWN = dt.markdown_files(ROOT)


def _all_blocks() -> list[tuple[Path, object]]:
    return [(p, b) for p in MARKDOWN for b in dt.blocks(p.read_text(encoding="utf-8"), p.name)]


def test_there_are_generated_blocks():
    names = {p.name for p, _ in _all_blocks()}
    assert {"reproduction.md", "supervisors.md"} <= names


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: p.name)
def test_every_generated_block_is_its_scripts_rendering(path):
    """A number that differs from what its script last wrote fails here: run make docs-tables (or the command)."""
    assert path.read_text(encoding="utf-8") == dt.fresh(path, ROOT), "run: make docs-tables"


def test_every_blocks_command_is_run_by_make():
    """``make docs-data`` or ``make evaluate`` re-measures every block, with the block's own command."""
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    missing = sorted({b.command for _, b in _all_blocks()
                      if b.command.replace("python ", "$(PY) ", 1) not in makefile})
    assert not missing, missing


def test_every_figure_is_one_a_script_wrote():
    """Images of the docs sit in generated blocks, whose data files hold the figures' hashes."""
    loose = []
    for path in MARKDOWN:
        text = path.read_text(encoding="utf-8")
        spans = [(b.start, b.end) for b in dt.blocks(text, path.name)]
        for m in re.finditer(r"!\[[^\]]*\]\(([^)]+)\)", text):
            if not any(a <= m.start() < b for a, b in spans):
                loose.append(f"{path.name}: {m[1]}")
    assert not loose, loose
    hashed = set()
    for _, b in _all_blocks():
        record = json.loads((ROOT / b.script_and_data()[1]).read_text(encoding="utf-8"))
        hashed |= set(record["files"])
    shown = {f"docs/{m}" for p in MARKDOWN for m in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", p.read_text("utf-8"))}
    assert shown <= hashed, shown - hashed


# -- the mechanism, on a small checkout of its own ------------------------------------------------------------

TINY = '''
def render(results, view):
    if view not in (None, "sum"):
        raise ValueError(f"unknown view {view!r}")
    if view == "sum":
        return f"total {sum(results['x'])}"
    return "| x |\\n|---|\\n" + "\\n".join(f"| {x} |" for x in results["x"])
'''
COMMAND = "python benchmarks/tiny.py --json docs/data/tiny.json"
DOC = f"""# Title

Some text.

<!-- generated: {COMMAND} -->

| x |
|---|
| 1 |
| 2 |

<!-- end generated -->

and the sum:

<!-- generated (sum): {COMMAND} -->

total 3

<!-- end generated -->
"""


def _checkout(tmp_path: Path, doc: str = DOC, command: str = COMMAND, files: dict[str, str] | None = None) -> Path:
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "tiny.py").write_text(TINY, encoding="utf-8")
    (tmp_path / "docs" / "data").mkdir(parents=True)
    (tmp_path / "docs" / "page.md").write_text(doc, encoding="utf-8")
    record = {"command": command, "results": {"x": [1, 2]}, "files": files or {}}
    (tmp_path / "docs" / "data" / "tiny.json").write_text(json.dumps(record), encoding="utf-8")
    return tmp_path


def test_check_mode_finds_a_changed_number_and_the_tool_puts_it_back(tmp_path, capsys):
    root = _checkout(tmp_path)
    page = root / "docs" / "page.md"
    assert dt.main(["--root", str(root), "--check"]) == 0
    page.write_text(DOC.replace("| 2 |", "| 3 |"), encoding="utf-8")
    assert dt.main(["--root", str(root), "--check"]) == 1
    assert "docs/page.md: out of date" in capsys.readouterr().out
    assert page.read_text(encoding="utf-8") == DOC.replace("| 2 |", "| 3 |")
    assert dt.main(["--root", str(root)]) == 0
    assert page.read_text(encoding="utf-8") == DOC
    assert dt.main(["--root", str(root), "--check"]) == 0


def test_the_view_picks_another_rendering(tmp_path):
    root = _checkout(tmp_path, DOC.replace("total 3", "total 4"))
    assert dt.main(["--root", str(root), "--check"]) == 1
    dt.main(["--root", str(root)])
    assert "total 3" in (root / "docs" / "page.md").read_text(encoding="utf-8")


@pytest.mark.parametrize("case", ["no data file", "another command", "a figure changed", "no end", "no --json",
                                  "unknown view", "data not JSON", "data not a record"])
def test_a_block_that_cannot_be_rendered_fails(tmp_path, capsys, case):
    doc, command, files = DOC, COMMAND, None
    if case == "another command":
        command = COMMAND.replace("--json", "--trials 5 --json")
    elif case == "no end":
        doc = DOC.replace("<!-- end generated -->\n\nand the sum", "and the sum", 1)
    elif case == "no --json":
        doc = DOC.replace(f"generated: {COMMAND}", "generated: python benchmarks/tiny.py")
    elif case == "unknown view":
        doc = DOC.replace("(sum)", "(mean)")
    elif case == "a figure changed":
        files = {"docs/figure.png": "0" * 64}
    root = _checkout(tmp_path, doc, command, files)
    if case == "no data file":
        (root / "docs" / "data" / "tiny.json").unlink()
    if case == "data not JSON":
        (root / "docs" / "data" / "tiny.json").write_text("{not json", encoding="utf-8")
    if case == "data not a record":
        (root / "docs" / "data" / "tiny.json").write_text("[1, 2]", encoding="utf-8")
    if case == "a figure changed":
        (root / "docs" / "figure.png").write_bytes(b"not the figure")
    before = (root / "docs" / "page.md").read_text(encoding="utf-8")
    assert dt.main(["--root", str(root)]) == 2
    assert capsys.readouterr().err.startswith("docs_tables: ")
    assert (root / "docs" / "page.md").read_text(encoding="utf-8") == before


def test_a_script_records_its_own_command(tmp_path):
    """``_docdata.save`` writes the command line as the docs write it, and the hashes of its files."""
    import _docdata  # on the path: benchmarks/docs_tables.py puts its folder there
    fig = ROOT / "docs" / "figures" / "paper-proposed-distances.png"
    out = tmp_path / "x.json"
    _docdata.save(out, {"a": 1.5}, [fig], argv=[str(ROOT / "benchmarks" / "paper_run.py"), "--json", "a b.json"])
    record = json.loads(out.read_text(encoding="utf-8"))
    assert record["command"] == "python benchmarks/paper_run.py --json 'a b.json'"
    assert record["results"] == {"a": 1.5}
    assert record["files"] == {"docs/figures/paper-proposed-distances.png": _docdata.sha256(fig)}
    with pytest.raises(ValueError):
        _docdata.save(out, {"a": float("nan")})
    assert json.loads(out.read_text(encoding="utf-8")) == record


# -- no project history in the user docs -----------------------------------------------------------------------

HISTORY = re.compile(r"\b[Ii]ssues?\b|\b[Ii]ssue's\b|\b[Tt]he contract\b|\bcontract\.md\b|"
                     r"\bcommit `?[0-9a-f]{7,40}\b|`[0-9a-f]{7,40}`|"
                     r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: p.name)
def test_the_docs_name_no_issues_or_commits(path):
    """User docs describe the tool as it is: no issue numbers, no commits to compare with."""
    hits = [f"{path.name}:{n}: {line.strip()[:100]}"
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if HISTORY.search(line)]
    assert not hits, hits


def test_the_history_check_catches_what_it_should():
    for line in ("Until issue 9 the dwell rule", "Issue 10's targets", "after b69a421", "as of commit `dddf29c`",
                 "Against the issue's targets", "as the contract says", "shared/design/contract.md"):
        assert HISTORY.search(line), line
    for line in ("dt = 0.001 gives 4.625 s", "1e-9 m/s", "seed 10, 3.60e7 robot-steps/s", "the baseline"):
        assert not HISTORY.search(line), line


# -- the lists of what the compiled engine runs ----------------------------------------------------------------

def _named(text: str) -> set[str]:
    """The registered supervisor names a text mentions (as words, not inside another name)."""
    return {n for n in supervisor_names() if re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", text)}


def _models(text: str) -> set[str]:
    """The registered robot model names a text mentions (as words, not inside another name)."""
    return {n for n in dynamics_names() if re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", text)}


def _wrapped(text: str) -> dict[str, set[str]]:
    """Each wrapper suffix a text names (``+filter``) and the robot models named in the same clause after it."""
    out = {}
    for m in re.finditer(r"\+(\w+)[^;.)+]*", text):
        if m.group(1) in WRAPPERS:
            out[m.group(1)] = _models(m.group(0))
    return out


def _wrappers_of_the_registry() -> dict[str, set[str]]:
    return {w.suffix: set(w.models) for w in WRAPPERS.values()}


def test_the_backend_help_lists_what_the_compiled_engine_runs():
    from formation.cli import _BACKEND_HELP

    assert _named(_BACKEND_HELP) == set(SUPPORTED_SUPERVISORS)
    assert _models(_BACKEND_HELP) == set(MODELS)
    assert _wrapped(_BACKEND_HELP) == _wrappers_of_the_registry(), _BACKEND_HELP


def test_the_backend_parameter_and_the_readme_list_what_the_compiled_engine_runs():
    text = scenario_json_schema()["$defs"]
    sim = next(v for v in text.values() if "backend" in v.get("properties", {}))
    assert _named(sim["properties"]["backend"]["description"]) == set(SUPPORTED_SUPERVISORS)
    assert _models(sim["properties"]["backend"]["description"]) == set(MODELS)
    assert _wrapped(sim["properties"]["backend"]["description"]) == _wrappers_of_the_registry()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    sentence = readme[readme.index("A compiled engine"):].split("\n\n")[0]
    assert _named(sentence) == set(SUPPORTED_SUPERVISORS)
    assert _models(sentence) == set(MODELS)
    assert _wrapped(sentence) == _wrappers_of_the_registry(), sentence
