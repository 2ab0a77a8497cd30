"""MkDocs hooks of the docs site (mkdocs.yml): the home page is README.md, the tutorial page is tutorial.py.

* ``index.md`` is replaced by the README (one source of truth). Its paths are
  relative to the repository's root: ``docs/NAME`` becomes ``NAME`` in links
  and pictures, a link to a file outside ``docs/`` keeps its text only, and a
  code span naming a page (`` `docs/safety.md` ``) links to it.
* ``tutorial.md`` is made from ``docs/tutorial.py`` (a jupytext percent-format
  notebook): its Markdown cells as they are, its code cells as Python blocks.
  ``tutorial.py`` itself is copied into the site, to be downloaded.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+)([^)]*)\)")
PAGE_SPAN = re.compile(r"`docs/([\w.-]+\.md)`")
FENCE = re.compile(r"^\s*(```|~~~)")


def _is_relative(target: str) -> bool:
    return not re.match(r"^([a-z][a-z0-9+.-]*:|#|/)", target, re.IGNORECASE)


def _link(m: re.Match[str], pages: set[str]) -> str:
    bang, text, target, title = m.groups()
    if not _is_relative(target):
        return m.group(0)
    if target.startswith("docs/"):
        return f"{bang}[{text}]({target.removeprefix('docs/')}{title})"
    return m.group(0) if bang else text


def readme_markdown(text: str, pages: set[str]) -> str:
    """Return README.md's text with its root-relative paths made relative to ``docs/``.

    Parameters
    ----------
    text
        The README's Markdown.
    pages
        The Markdown files of ``docs/`` (``"safety.md"``, ...): a code span
        naming one of them becomes a link to it.

    Returns
    -------
    str
        The Markdown of the site's home page. Code blocks (fenced or indented)
        are left as they are.
    """
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
        if fenced or FENCE.match(line) or line.startswith(("    ", "\t")):
            out.append(line)
            continue
        line = LINK.sub(lambda m: _link(m, pages), line)
        line = PAGE_SPAN.sub(lambda m: f"[`docs/{m[1]}`]({m[1]})" if m[1] in pages else m[0], line)
        out.append(line)
    return "\n".join(out) + "\n"


def tutorial_markdown(source: str) -> str:
    """Return the Markdown page of a jupytext percent-format notebook.

    Parameters
    ----------
    source
        The text of the ``.py`` notebook.

    Returns
    -------
    str
        Its Markdown cells, and its code cells as ``python`` blocks, in order,
        then a line pointing at the file to download.
    """
    import jupytext

    notebook = jupytext.reads(source, fmt="py:percent")
    parts = []
    for cell in notebook.cells:
        body = cell.source.strip("\n")
        if not body:
            continue
        parts.append(body if cell.cell_type == "markdown" else f"```python\n{body}\n```")
    parts.append(
        "This page is [`tutorial.py`](tutorial.py), a notebook in jupytext's percent format: run it with "
        "`python tutorial.py`, or open it in Jupyter with jupytext installed."
    )
    return "\n\n".join(parts) + "\n"


def on_files(files: Files, config: Any) -> Files:
    """Add ``tutorial.md``, made from ``docs/tutorial.py``."""
    source = (Path(config["docs_dir"]) / "tutorial.py").read_text(encoding="utf-8")
    files.append(File.generated(config, "tutorial.md", content=tutorial_markdown(source)))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Put README.md on the home page."""
    if page.file.src_uri != "index.md":
        return markdown
    pages = {f.src_uri for f in files.documentation_pages() if "/" not in f.src_uri}
    return readme_markdown((ROOT / "README.md").read_text(encoding="utf-8"), pages)
