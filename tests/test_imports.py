"""The modules of ``formation`` import each other without cycles.

How the graph is built
----------------------
Every ``.py`` file under ``src/formation`` is a module (``pkg/__init__.py`` is
the package ``pkg``). Its edges are all its ``import`` and ``from ... import``
statements that name a module of ``formation``, wherever they are: at module
level *and* inside functions, methods and ``try`` blocks (a function-level
import is still a dependency, only a later one). Statements under
``if TYPE_CHECKING:`` are left out: they never run.

* ``import formation.x.y`` and ``from formation.x.y import name`` are edges to
  the module ``formation.x.y`` (the longest prefix that is a module), not to
  the packages ``formation`` and ``formation.x`` Python also loads on the way.
* ``from formation.x import name`` where ``formation.x.name`` is a submodule
  is an edge to that submodule (``from . import name`` likewise); any other
  name is an edge to the package ``formation.x`` itself, its ``__init__``.

The rule
--------
The graph must have no cycle, except cycles through a package ``__init__``
that re-exports its own submodules: ``formation.supervisor`` imports
``formation.supervisor.baseline``, which may import names from
``formation.supervisor``. Such a cycle closes with an edge from a module to
the ``__init__`` of a package it is inside; those edges (and only those) are
left out before looking for cycles. Python runs a package's ``__init__``
before any of its submodules anyway, so that edge adds no order between two
pieces of code. Everything else counts: a module *outside* a package that
imports the package's ``__init__`` depends on all the ``__init__`` imports.

Besides:

* nothing inside the package imports the package root ``formation/__init__.py``
  (it re-exports everything, so importing it from inside would be a cycle in
  disguise; the rule above would excuse it);
* the one lazy edge that points up the layers, ``formation.run`` ->
  ``formation.plot`` inside ``Run.plot()``, stays harmless only because
  ``formation.plot`` reaches none of ``formation.run``, ``formation.sim`` and
  ``formation.io`` at run time (it names them under ``TYPE_CHECKING`` only);
  ``formation.io`` reaches neither ``formation.sim`` nor the root.

And no module is over 500 code lines (non-blank lines; :data:`OVERSIZED` lists
the exceptions, none today).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

SRC = Path(__file__).parents[1] / "src"

#: Cycles in files this branch does not own, listed here (and reported) rather than fixed.
KNOWN_CYCLES: set[frozenset[str]] = set()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _runtime_imports(node: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every Import/ImportFrom under ``node`` outside ``if TYPE_CHECKING:`` bodies (their ``else`` counts)."""
    if isinstance(node, ast.If) and _is_type_checking(node.test):
        for child in node.orelse:
            yield from _runtime_imports(child)
        return
    if isinstance(node, ast.Import | ast.ImportFrom):
        yield node
    for child in ast.iter_child_nodes(node):
        yield from _runtime_imports(child)


class ImportGraph:
    """The run-time import graph of the package ``src/NAME`` (see the module docstring)."""

    def __init__(self, src: Path, name: str) -> None:
        self.root = name
        self.files: dict[str, Path] = {}
        for p in sorted((src / name).rglob("*.py")):
            parts = list(p.relative_to(src).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            self.files[".".join(parts)] = p
        self.packages = {m for m, p in self.files.items() if p.name == "__init__.py"}
        self.edges = {m: self._edges_of(m) for m in self.files}

    def _as_module(self, name: str) -> str | None:
        """The longest prefix of the dotted ``name`` that is a module here (None: not ours)."""
        parts = name.split(".")
        while parts:
            if ".".join(parts) in self.files:
                return ".".join(parts)
            parts.pop()
        return None

    def _edges_of(self, module: str) -> set[str]:
        tree = ast.parse(self.files[module].read_text(encoding="utf-8"))
        base = module.split(".") if module in self.packages else module.split(".")[:-1]
        out: set[str] = set()
        for node in _runtime_imports(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    source = ".".join([*base[: len(base) - node.level + 1], *([node.module] if node.module else [])])
                else:
                    source = node.module or ""
                targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in self.files else source for a in node.names]
            for t in targets:
                m = self._as_module(t)
                if m is not None and m != module:
                    out.add(m)
        return out

    @staticmethod
    def inside(module: str, package: str) -> bool:
        return module.startswith(package + ".")

    def cycle_graph(self) -> dict[str, set[str]]:
        """The edges that count for cycles: all but those from a module to a package ``__init__`` it is inside."""
        return {
            m: {t for t in ts if not (t in self.packages and self.inside(m, t))} for m, ts in self.edges.items()
        }

    def cycles(self) -> list[list[str]]:
        """Groups of modules that import each other (strongly connected components of more than one module)."""
        graph = self.cycle_graph()
        index: dict[str, int] = {}
        low: dict[str, int] = {}
        stack: list[str] = []
        on: set[str] = set()
        out: list[list[str]] = []

        def visit(v: str) -> None:  # Tarjan
            index[v] = low[v] = len(index)
            stack.append(v)
            on.add(v)
            for w in sorted(graph[v]):
                if w not in index:
                    visit(w)
                    low[v] = min(low[v], low[w])
                elif w in on:
                    low[v] = min(low[v], index[w])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))

        for v in sorted(graph):
            if v not in index:
                visit(v)
        return sorted(out)

    def reachable(self, start: str) -> set[str]:
        """Every module that importing ``start`` (and its submodules) runs, through the counted edges."""
        graph = self.cycle_graph()
        todo = [m for m in self.files if m == start or self.inside(m, start)]
        seen = set(todo)
        while todo:
            for w in graph[todo.pop()]:
                if w not in seen:
                    seen.add(w)
                    todo.append(w)
        return seen


GRAPH = ImportGraph(SRC, "formation")


def _describe(cycles: list[list[str]]) -> str:
    return "\n".join(" <-> ".join(c) for c in cycles)


def test_found_the_modules_and_their_imports():
    assert {"formation", "formation.run", "formation.plot", "formation.io", "formation.io.run"} <= set(GRAPH.files)
    assert "formation.plot" in GRAPH.edges["formation.run"]  # the function-level import of Run.plot() is seen
    assert "formation.supervisor.base" in GRAPH.edges["formation.run"]
    assert "formation.comparators" in GRAPH.edges["formation.registry"]  # `from formation import comparators`


def test_edge_rules_on_a_made_up_package(tmp_path):
    files = {
        "__init__.py": "from pkg import a\n",
        "a.py": (
            "from typing import TYPE_CHECKING\n"
            "import pkg.sub.c\n"
            "if TYPE_CHECKING:\n    from pkg import b\nelse:\n    pass\n"
            "def f():\n    from pkg.sub import d\n"
        ),
        "b.py": "from pkg.sub.c import name\n",
        "sub/__init__.py": "from . import c\nfrom .d import x\n",
        "sub/c.py": "from pkg.sub import x\n",  # a name from its own package's __init__: excused
        "sub/d.py": "from ..b import name\n",
        "e.py": "from pkg.sub import x\n",  # an outsider importing the __init__: depends on c and d
        "f.py": "import pkg.e\n",
    }
    for rel, text in files.items():
        (tmp_path / "pkg" / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "pkg" / rel).write_text(text)
    g = ImportGraph(tmp_path, "pkg")
    assert g.edges["pkg"] == {"pkg.a"}
    assert g.edges["pkg.a"] == {"pkg.sub.c", "pkg.sub.d"}  # not b: TYPE_CHECKING only
    assert g.edges["pkg.b"] == {"pkg.sub.c"}
    assert g.edges["pkg.sub"] == {"pkg.sub.c", "pkg.sub.d"}
    assert g.edges["pkg.sub.c"] == {"pkg.sub"}
    assert g.edges["pkg.sub.d"] == {"pkg.b"}
    assert g.edges["pkg.e"] == {"pkg.sub"}
    assert g.cycles() == []
    assert g.reachable("pkg.f") == {"pkg.f", "pkg.e", "pkg.sub", "pkg.sub.c", "pkg.sub.d", "pkg.b"}
    # A real cycle through a package __init__: b -> sub (outsider) -> d -> b.
    (tmp_path / "pkg" / "b.py").write_text("def g():\n    from pkg.sub import x\n")
    assert ImportGraph(tmp_path, "pkg").cycles() == [["pkg.b", "pkg.sub", "pkg.sub.d"]]


def test_no_import_cycles():
    cycles = [c for c in GRAPH.cycles() if frozenset(c) not in KNOWN_CYCLES]
    assert cycles == [], "import cycles (modules that import each other):\n" + _describe(cycles)


def test_known_cycles_are_still_there():
    """A listed cycle that got fixed must leave the list."""
    assert {frozenset(c) for c in GRAPH.cycles()} >= KNOWN_CYCLES


def test_nobody_imports_the_package_root():
    assert sorted(m for m, ts in GRAPH.edges.items() if GRAPH.root in ts) == []


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("formation.plot", ("formation.run", "formation.sim", "formation.io")),
        ("formation.io", ("formation.sim", "formation")),
        ("formation.run", ("formation.sim", "formation.io")),
    ],
)
def test_layers(module, forbidden):
    """What each module may reach at run time: plot none of run/sim/io (so Run.plot's lazy import is no cycle).

    But :mod:`formation.io.atomic`, :mod:`formation.io.markers` and :mod:`formation.io.files`, which import
    nothing else of formation: every file is written through them (docs/outputs.md, principles 1 and 2), the
    figures too.
    """
    reached = GRAPH.reachable(module) - {"formation.io.atomic", "formation.io.markers", "formation.io.files"}
    bad = sorted(m for m in reached if any(m == f or (f != GRAPH.root and GRAPH.inside(m, f)) for f in forbidden))
    assert bad == [], f"{module} reaches {bad}"


def test_the_simulator_knows_no_particular_wrapper():
    """sim.py reaches the backup filter only through the supervisor protocol (its ``start_certificate`` hook)."""
    assert "formation.safety.backup_filter" not in GRAPH.edges["formation.sim"]
    assert "formation.safety.filter" not in GRAPH.edges["formation.sim"]


def test_laws_import_no_parameter_module():
    """The laws (``control/``) take their parameters as arguments: no edge to ``formation.params``."""
    bad = sorted(m for m in GRAPH.files if (m == "formation.control" or GRAPH.inside(m, "formation.control"))
                 and "formation.params" in GRAPH.reachable(m))
    assert bad == [], f"{bad} reach formation.params"


def test_the_schema_package_imports_nothing_above_it():
    """``formation.schema`` (the lowest package: declarations, checks, errors) imports only itself."""
    inside = {m for m in GRAPH.files if m == "formation.schema" or GRAPH.inside(m, "formation.schema")}
    bad = sorted({f"{m} -> {t}" for m in inside for t in GRAPH.edges[m] if t not in inside})
    assert bad == [], "formation.schema imports modules above it:\n" + "\n".join(bad)


def test_the_built_in_parts_are_registered_in_one_module():
    """The root imports no part for its registration alone: ``formation.registry`` imports them all, and only them."""
    parts = {"formation.dynamics", "formation.supervisor", "formation.comparators", "formation.safety"}
    assert "formation.registry" in GRAPH.edges["formation"]
    assert GRAPH.edges["formation.registry"] == parts
    assert not GRAPH.edges["formation"] & {"formation.comparators", "formation.safety"}
    import formation.registry
    from formation.dynamics import dynamics_names, get_dynamics
    from formation.supervisor.base import supervisor_class, supervisor_names, wrapper_suffixes

    assert {p.__name__ for p in formation.registry.PARTS} == parts
    classes = [supervisor_class(n) for n in supervisor_names()] + [supervisor_class(f"vr-only+{w}")
                                                                    for w in wrapper_suffixes()]
    classes += [type(get_dynamics(n)) for n in dynamics_names()]
    outside = sorted(c.__module__ for c in classes if not any(GRAPH.inside(c.__module__, p) for p in parts))
    assert outside == [], f"built-in parts registered outside formation.registry's packages: {outside}"


def test_the_kernels_import_only_the_engine_and_the_contract():
    """A kernel module (``engine/_*.py``) imports only the engine, :mod:`formation.contract`, numba, numpy, math.

    Besides the standard library's typing helpers; so the files numba's cache key covers
    (``engine.cache.KERNEL_SOURCES``) are all the files the kernels are built from.
    """
    from formation.engine.cache import KERNEL_SOURCES

    allowed = {"numba", "numpy", "math", "llvmlite", "ctypes", "functools", "collections", "typing", "__future__",
               "contextlib", "glob", "sys", "warnings", "pathlib"}
    kernels = sorted(m for m in GRAPH.files if GRAPH.inside(m, "formation.engine") and m.split(".")[-1].startswith("_"))
    assert kernels, "no kernel module found"
    bad = []
    for m in kernels:
        for node in _runtime_imports(ast.parse(GRAPH.files[m].read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for name in names:
                top = name.split(".")[0]
                if top == "formation":
                    ok = name == "formation" and isinstance(node, ast.ImportFrom) and all(
                        a.name == "contract" for a in node.names)
                    ok = ok or name == "formation.contract" or name.startswith("formation.engine")
                elif not top:
                    ok = True
                else:
                    ok = top in allowed
                if not ok:
                    bad.append(f"{m}: {name}")
    assert bad == [], "kernel modules import beyond the engine and the contract:\n" + "\n".join(bad)
    sources = {f"engine/{m.split('.')[-1]}.py" for m in kernels} | {"contract.py"}
    assert sources - {"engine/_loads.py"} == set(KERNEL_SOURCES), "a kernel module not in the cache key"


# -- module size -------------------------------------------------------------------------------------------

#: Most code lines (non-blank lines, docstrings and comments included) of a module of ``src/formation``.
MAX_MODULE_LINES = 500
#: Modules allowed over it for now, each with the reason (none today; a listed module must still be over).
OVERSIZED: dict[str, str] = {}


def code_lines(path: Path) -> int:
    """Non-blank lines of a file."""
    return sum(1 for line in path.read_text(encoding="utf-8").splitlines() if line.strip())


def oversized(src: Path, name: str, limit: int = MAX_MODULE_LINES) -> dict[str, int]:
    """``{module: code lines}`` of the modules of the package ``src/NAME`` over ``limit``."""
    graph = ImportGraph(src, name)
    return {m: n for m, p in graph.files.items() if (n := code_lines(p)) > limit}


def test_module_size_rule_on_a_made_up_package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "small.py").write_text("x = 1\n" * 500 + "\n   \n" * 300)  # 500 code lines: blank ones do not count
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "big.py").write_text("# one\n" * 501)
    assert oversized(tmp_path, "pkg") == {"pkg.sub.big": 501}


def test_no_module_over_500_code_lines():
    """A module past about 500 lines does several jobs: split it by responsibility (docs/architecture.md)."""
    big = {m: n for m, n in oversized(SRC, "formation").items() if m not in OVERSIZED}
    assert big == {}, f"modules over {MAX_MODULE_LINES} code lines (non-blank): {big}"


def test_oversized_modules_listed_are_still_over():
    """A listed module that got split must leave the list."""
    assert set(OVERSIZED) <= set(oversized(SRC, "formation"))


def test_the_geometry_laws_import_only_kinematics():
    """``collision.py`` and ``obstacles.py`` are laws over arrays: of the package they import the other laws alone."""
    for law in ("formation.collision", "formation.obstacles"):
        assert GRAPH.edges[law] <= {"formation.kinematics", "formation.arcs"}, (law, GRAPH.edges[law])
