"""The first compile of the engine says so on stderr, once; a kernel loaded from the cache says nothing.

The engine's kernels take about a minute to compile, so the notice is checked
on a one-line kernel given the engine's cache (:func:`formation.engine._loads.checked_loads`)
in a fresh folder: the first process compiles it (a cache miss) and must say
so, the second loads it and must not.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

from formation.engine._loads import COMPILING

SCRIPT = """
import sys
from pathlib import Path

from numba import njit
from numba.core import config

from formation.engine._loads import checked_loads

folder = Path(sys.argv[1])
config.CACHE_DIR = str(folder)
with checked_loads(folder):
    @njit(cache=True)
    def plus_one(x):
        return x + 1

    @njit(cache=True)
    def twice(x):
        return 2 * x

print(plus_one(1), twice(2), plus_one(2.5))
"""


def _run(script: Path, folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), str(folder)], capture_output=True, text=True, timeout=300)


def test_compiling_is_said_once_and_loading_is_silent(tmp_path):
    script = tmp_path / "kernel.py"
    script.write_text(SCRIPT)
    folder = tmp_path / "cache"
    first = _run(script, folder)
    assert (first.returncode, first.stdout) == (0, "2 4 3.5\n"), first.stderr
    assert first.stderr == COMPILING + "\n"  # three compiles (two functions, two signatures of one), one line
    assert COMPILING == "formation: compiling the engine (about a minute, once)..."
    assert list(folder.rglob("*.nbi"))  # compiled into the cache
    again = _run(script, folder)
    assert (again.returncode, again.stdout, again.stderr) == (0, "2 4 3.5\n", "")
