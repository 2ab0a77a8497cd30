"""The docs site (``make docs``): ``mkdocs build --strict`` passes, and the pages hold what they should.

The build runs once into a temporary folder (about 10 s of CPU). Each page is
checked against an independent source: the API page against the names
``formation`` exports at run time, the home page against README.md, the
tutorial page against the cells of ``docs/tutorial.py``.
"""

from __future__ import annotations

import html
import importlib.util
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

import formation as fm
from formation import arcs

ROOT = Path(__file__).resolve().parents[1]
for _name in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python", "jupytext"):
    pytest.importorskip(_name, reason=f"the docs site needs {_name}: pip install 'formation-control[docs]'")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("docs") / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


def hooks() -> ModuleType:
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def anchors(page: Path) -> set[str]:
    return set(re.findall(r'id="([^"]+)"', page.read_text(encoding="utf-8")))


def text_of(page: Path) -> str:
    return html.unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8")))


def test_api_page_documents_the_public_api(site: Path):
    ids = anchors(site / "api.html")
    missing = []
    for name in fm.__all__:
        obj = getattr(fm, name)
        # one anchor per object: an alias (``Result = Run``) is documented under the other name
        names = [n for n in fm.__all__ if getattr(fm, n) is obj]
        if not any(f"formation.{n}" in ids for n in names):
            missing.append(name)
    assert not missing, f"api.html documents none of {missing}"
    for module in ("supervisor", "safety", "arcs", "sweep", "envs"):
        assert f"formation.{module}" in ids
    public = [n for n, f in inspect.getmembers(arcs, inspect.isfunction)
              if f.__module__ == arcs.__name__ and not n.startswith("_") and f.__doc__]
    assert public
    assert {f"formation.arcs.{n}" for n in public} <= ids


def test_api_page_shows_the_docstrings(site: Path):
    def words(text: str) -> str:
        return " ".join(re.findall(r"\w+", text))

    text = words(text_of(site / "api.html"))
    for obj in (fm.simulate, fm.Run, fm.write_view, fm.export_mcap, fm.run_sweep):
        summary = words(inspect.getdoc(obj).split("\n\n")[0])  # type: ignore[union-attr]
        assert summary and summary in text, f"the summary of {obj.__name__} is not on the API page"


def test_home_page_is_the_readme(site: Path):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    page = (site / "index.html").read_text(encoding="utf-8")
    headings = re.findall(r"^##\s+(.+)$", readme, re.MULTILINE)
    assert headings
    shown = {html.unescape(re.sub(r"<[^>]+>", "", h)).strip() for h in re.findall(r"<h2[^>]*>(.*?)</h2>", page)}
    for heading in headings:
        assert any(s.startswith(heading.strip()) for s in shown), heading
    for name in re.findall(r"`docs/([\w-]+\.md)`", readme):
        assert f'href="{name[:-3]}.html"' in page, f"README's docs/{name} is not a link on the home page"


def test_every_picture_and_page_link_resolves(site: Path):
    pictures = 0
    for page in site.glob("*.html"):
        body = page.read_text(encoding="utf-8")
        for src in re.findall(r'<img[^>]+src="([^"]+)"', body):
            if not re.match(r"^(https?:|data:)", src):
                pictures += 1
                assert (page.parent / src).is_file(), f"{page.name}: picture {src} is not in the site"
        for href in re.findall(r'href="([^"#:/][^"#:]*\.html)(?:#[^"]*)?"', body):
            assert (page.parent / href).is_file(), f"{page.name}: link {href} is not in the site"
    sources = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    written = sum(len(re.findall(r"!\[[^\]]*\]\((?!https?:)", p.read_text(encoding="utf-8"))) for p in sources)
    assert written and pictures >= written  # every picture of the Markdown is drawn


def test_readme_paths_are_made_relative_to_docs():
    text = "\n".join([
        "![the view](docs/figures/view.png) and [safety](docs/safety.md#the-filter), [LICENSE](LICENSE),",
        "[a site](https://example.org/x.md), `docs/safety.md`, `docs/nope.md`",
        "",
        "    formation view out/paper   # ![not](docs/a.png) `docs/safety.md`",
        "```",
        "[x](docs/b.md)",
        "```",
    ])
    out = hooks().readme_markdown(text, {"safety.md"}).splitlines()
    assert out[0] == "![the view](figures/view.png) and [safety](safety.md#the-filter), LICENSE,"
    assert out[1] == "[a site](https://example.org/x.md), [`docs/safety.md`](safety.md), `docs/nope.md`"
    assert out[3:] == text.splitlines()[3:]


def test_tutorial_page_has_every_cell(site: Path):
    source = (ROOT / "docs" / "tutorial.py").read_text(encoding="utf-8")
    cells = re.split(r"^# %%.*$", source, flags=re.MULTILINE)[1:]
    code = [c.strip() for c, head in zip(cells, re.findall(r"^# %%.*$", source, re.MULTILINE), strict=True)
            if "[markdown]" not in head and c.strip()]
    assert len(code) >= 4
    text = text_of(site / "tutorial.html")
    for cell in code:
        for line in cell.splitlines():
            assert line.strip() in text, f"tutorial.html lacks {line!r}"
    assert (site / "tutorial.py").read_text(encoding="utf-8") == source


def test_sphinx_roles_become_links(site: Path):
    spec = importlib.util.spec_from_file_location("griffe_roles", ROOT / "docs" / "griffe_roles.py")
    assert spec is not None and spec.loader is not None
    roles = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(roles)
    out = roles.cross_references("See :func:`run_sweep` and :class:`~formation.run.Run`.", "formation.sweep")
    assert out == ('See <autoref identifier="formation.sweep.run_sweep" optional><code>run_sweep</code></autoref>'
                   ' and <autoref identifier="formation.run.Run" optional><code>Run</code></autoref>.')
    page = (site / "api.html").read_text(encoding="utf-8")
    assert not re.search(r":(func|class|mod|data|meth|attr):", text_of(site / "api.html"))
    assert 'href="#formation.safety.SafetyFilter"' in page  # a role naming an object of the page links to it
