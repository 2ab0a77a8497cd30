"""Optional packages: each feature's missing package is one line naming its extra (exit 2); the rest runs without.

A package is made missing in this process with ``sys.modules[NAME] = None``
(``import NAME`` then fails and ``importlib.util.find_spec`` finds nothing),
and in a subprocess, workers included, by a folder put first on
``PYTHONPATH`` whose ``NAME/__init__.py`` raises ``ImportError``.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import formation as fm
from _main import run_main as run
from formation.io import write_run

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "formation"
EXTRAS = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]

SPEC = """scenario = "paper"
trials = 3
seed = 3
supervisors = ["proposed"]
chunk = 2
duration = 2.0
dt = 0.05
"""


def _line(extra: str) -> str:
    return f"pip install 'formation-control[{extra}]'"


def _hide(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)


def _one_line(code: int, err: str) -> str:
    assert code == 2 and err.startswith("formation: ") and err.count("\n") == 1, (code, err)
    assert "internal error" not in err
    return err


@pytest.fixture
def spec(tmp_path: Path) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(SPEC)
    return path


def test_sweep_without_pyarrow_names_the_parquet_extra(spec, tmp_path, monkeypatch, capsys):
    _hide(monkeypatch, "pyarrow", "pyarrow.parquet")
    err = _one_line(*run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)[::2])
    assert err.endswith(f"needs pyarrow, which is not installed: {_line('parquet')}\n")
    assert not (tmp_path / "o").exists()
    assert "pyarrow" in " ".join(EXTRAS["parquet"]) and not any("dask" in r for r in EXTRAS["parquet"])


def test_report_without_pyarrow_names_the_parquet_extra(spec, tmp_path, monkeypatch, capsys):
    code, _, err = run(["sweep", str(spec), "--out", str(tmp_path / "o"), "--no-progress"], capsys)
    assert code == 0, err
    _hide(monkeypatch, "pyarrow", "pyarrow.parquet")
    err = _one_line(*run(["report", str(tmp_path / "o")], capsys)[::2])
    assert err.endswith(f"reading Parquet needs pyarrow, which is not installed: {_line('parquet')}\n")
    assert not (tmp_path / "o" / "report.md").exists()


def test_dask_executor_without_dask_names_the_sweep_extra(spec, tmp_path, monkeypatch, capsys):
    _hide(monkeypatch, "distributed", "dask")
    err = _one_line(*run(["sweep", str(spec), "--executor", "dask", "--out", str(tmp_path / "o"), "--no-progress"],
                         capsys)[::2])
    assert err == f"formation: executor 'dask' needs distributed, which is not installed: {_line('sweep')}\n"
    assert not (tmp_path / "o").exists()
    assert any(r.startswith("dask[distributed]") for r in EXTRAS["sweep"])


def test_mp4_without_imageio_ffmpeg_names_the_video_extra(paper, tmp_path, monkeypatch, capsys):
    run_dir = write_run(fm.simulate(paper.with_options(duration=1.0)), tmp_path / "r", figures=False)
    _hide(monkeypatch, "imageio_ffmpeg")
    err = _one_line(*run(["animate", str(run_dir), "--out", str(tmp_path / "a.mp4"), "--no-progress"], capsys)[::2])
    assert f"writing MP4 needs imageio-ffmpeg, which is not installed: {_line('video')} (or write a .gif)" in err
    assert not (tmp_path / "a.mp4").exists()


def test_numba_backend_without_numba_names_the_fast_extra(tmp_path, monkeypatch, capsys):
    _hide(monkeypatch, "numba")
    err = _one_line(*run(["run", "paper", "--backend", "numba", "--out", str(tmp_path / "o")], capsys)[::2])
    assert f"numba is not installed ({_line('fast')})" in err and not (tmp_path / "o").exists()


def test_pyrvo_solver_without_pyrvo_names_the_reference_extra(monkeypatch):
    from formation.comparators.orca import ORCAParams

    _hide(monkeypatch, "pyrvo")
    with pytest.raises(ValueError, match=re.escape(f"solver 'pyrvo' needs the pyrvo package ({_line('reference')})")):
        ORCAParams(solver="pyrvo")


def test_every_install_hint_names_the_distribution_and_a_real_extra():
    """No hint installs another project (`formation` on the index is not this one) or an extra that is not there."""
    hints = []
    for path in sorted(SRC.rglob("*.py")):
        if path == SRC / "errors.py":  # where install_line and require are defined
            continue
        text = path.read_text(encoding="utf-8")
        hints += [(path.name, m) for m in re.findall(r"pip install [^\n`)]*", text)]
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") in ("install_line", "require"):
                extra = node.args[0 if node.func.id == "install_line" else 1]  # type: ignore[attr-defined]
                assert isinstance(extra, ast.Constant) and extra.value in EXTRAS, (path.name, ast.dump(extra))
    assert hints
    for where, hint in hints:
        m = re.fullmatch(r"pip install '?formation-control\[(\w+)\]'?", hint.strip().rstrip('.,;"'))
        assert m and m[1] in EXTRAS, (where, hint)


def _blocked(tmp_path: Path, *names: str) -> dict[str, str]:
    """An environment in which ``import NAME`` fails in every process (a package that raises ImportError)."""
    folder = tmp_path / "blocked"
    for name in names:
        (folder / name).mkdir(parents=True)
        (folder / name / "__init__.py").write_text(f"raise ImportError('{name} is blocked in this test')\n")
    path = os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return {**os.environ, "PYTHONPATH": path, "MPLBACKEND": "Agg"}


def test_import_formation_needs_no_optional_package_nor_fcntl(tmp_path):
    """The core imports without scipy, pyarrow, Dask, numba or fcntl (POSIX's flock, locked only by sweeps)."""
    optional = ("fcntl", "scipy", "pyarrow", "dask", "distributed", "numba", "imageio_ffmpeg", "qpsolvers", "pyrvo")
    code = (f"import sys\noptional = {optional!r}\nsys.modules.update(dict.fromkeys(optional))\n"
            "import formation as fm\n"
            "r = fm.simulate(fm.load_scenario('paper').with_options(duration=1.0))\n"
            "print(sorted(k for k, m in sys.modules.items() if m is not None and k.split('.')[0] in optional))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env=_blocked(tmp_path), cwd=tmp_path)
    assert (r.returncode, r.stderr, r.stdout) == (0, "", "[]\n")


def test_processes_sweep_runs_without_dask(spec, tmp_path):
    """Parquet without Dask: the processes executor, its workers included, never imports dask or distributed."""
    r = subprocess.run(
        [sys.executable, "-m", "formation", "sweep", str(spec), "--executor", "processes", "--workers", "2",
         "--out", str(tmp_path / "o"), "--no-progress"],
        capture_output=True, text=True, timeout=300, env=_blocked(tmp_path, "dask", "distributed"), cwd=tmp_path,
    )
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "3 rows -> " in r.stdout and (tmp_path / "o" / "results.parquet").is_file()
